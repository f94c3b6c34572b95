"""The arrays of a Q model (q_model.QModel.to_arrays) as a policy file and a Q-function file
hold them, and their check at load (artifacts.load_npz): shapes, dtypes, finite values,
ranges. NumPy only, so that reading an artifact does not import the GP.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from drake_phri.learning.vectors import INPUT_DIM

# Every finite value of a Q model is within +-MAX_MAGNITUDE and every scale within
# [MIN_SCALE, MAX_MAGNITUDE]: trained models stay within 1e3 (Z up to about 320 scaled
# units, scales 2e-4 to 100), and beyond these bounds the kernel and the quadratic mean
# overflow or divide to inf in the middle of a decision.
MAX_MAGNITUDE = 1e6
MIN_SCALE = 1e-9

# name -> (shape: ints, or "N" / "k" shared between arrays; "float" or "int"; rule)
# rule: "finite" (|v| <= MAX_MAGNITUDE), "scale" (in [MIN_SCALE, MAX_MAGNITUDE]), "column"
# (input columns, strictly increasing in [0, 10)).
Q_MODEL_ARRAYS: dict[str, tuple[tuple, str, str]] = {
    "Z": (("N", INPUT_DIM), "float", "finite"),
    "y": (("N",), "float", "finite"),
    "input_scale": ((INPUT_DIM,), "float", "scale"),
    "target_scale": ((), "float", "scale"),
    "lengthscales": ((INPUT_DIM,), "float", "scale"),
    "signal_std": ((), "float", "scale"),
    "noise_std": ((), "float", "scale"),
    "mean_cols": (("k",), "int", "column"),
    "mean_mu": (("k",), "float", "finite"),
    "mean_sd": (("k",), "float", "scale"),
    "mean_b": ((), "float", "finite"),
    "mean_H": (("k", "k"), "float", "finite"),
}


def check_q_model_content(arrays: Mapping[str, np.ndarray]) -> None:
    """ValueError naming the array (one line, for artifacts to prefix with the file) unless
    the Q-model arrays of a file have their shapes, dtypes, finite values and ranges."""
    dims: dict[str, int] = {}

    def fail(name: str, why: str) -> None:
        raise ValueError(f"array {name!r} {why}")

    for name, (shape, kind, rule) in Q_MODEL_ARRAYS.items():
        if name not in arrays:
            fail(name, "is missing")
        a = arrays[name]
        if kind == "float" and a.dtype.kind != "f":
            fail(name, f"must hold floats, got dtype {a.dtype}")
        if kind == "int" and a.dtype.kind not in "iu":
            fail(name, f"must hold integers, got dtype {a.dtype}")
        if a.ndim != len(shape):
            fail(name, f"must have shape {_shape_text(shape)}, got {list(a.shape)}")
        for size, want in zip(a.shape, shape, strict=True):
            named = isinstance(want, str)
            if named:
                want = dims.setdefault(want, size)
            if size != want:
                known = " with " + ", ".join(f"{d} = {n}" for d, n in dims.items()) if named else ""
                fail(name, f"must have shape {_shape_text(shape)}{known}, got {list(a.shape)}")
        if rule == "column":
            cols = a.astype(np.int64)
            if np.any(cols < 0) or np.any(cols >= INPUT_DIM) or np.any(np.diff(cols) <= 0):
                fail(name, f"must be increasing input columns in [0, {INPUT_DIM}), got "
                           f"{cols.tolist()}")
            continue
        bad = np.flatnonzero(~np.isfinite(a.reshape(-1)))
        if bad.size:
            fail(name, f"must be finite, entry {_entry(a, bad[0])} is {a.reshape(-1)[bad[0]]}")
        low = MIN_SCALE if rule == "scale" else -MAX_MAGNITUDE
        out = np.flatnonzero((a.reshape(-1) < low) | (a.reshape(-1) > MAX_MAGNITUDE))
        if out.size:
            what = "in [1e-09, 1e+06] (> 0)" if rule == "scale" else "within +-1e+06"
            fail(name, f"must be {what}, entry {_entry(a, out[0])} is {a.reshape(-1)[out[0]]}")
    if dims["N"] < 1:
        fail("Z", "must hold at least one point, got 0 rows")
    H = arrays["mean_H"]
    if H.size:
        if not np.allclose(H, H.T, rtol=1e-9, atol=1e-12):
            fail("mean_H", "must be symmetric")
        lowest = float(np.linalg.eigvalsh(H).min())
        if lowest < -1e-9 * max(1.0, float(np.abs(H).max())):
            fail("mean_H", f"must be positive semi-definite, has eigenvalue {lowest:.3g}")


def _shape_text(shape: tuple) -> str:
    return "(" + ", ".join(str(d) for d in shape) + ("," if len(shape) == 1 else "") + ")"


def _entry(a: np.ndarray, flat: int) -> str:
    return str([int(i) for i in np.unravel_index(flat, a.shape)]) if a.ndim else "()"
