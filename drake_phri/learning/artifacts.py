"""Artifacts on disk: .npz arrays (allow_pickle=False) with a JSON header, and JSON files.

Every .npz written here holds the named numeric arrays plus one entry `__header__`: the
UTF-8 bytes of a JSON object
  {"format": "drake_phri-artifact", "version": 1, "kind": <kind>, "meta": {...},
   "arrays": {name: {"shape": [...], "dtype": "float64", "sha256": hex}}, "header_sha256": hex}
where header_sha256 is the SHA-256 of the canonical JSON of the other fields. Loading checks
the format tag, version, kind, the set of arrays, each array's shape, dtype and checksum,
and the header's checksum; a corrupted, truncated, edited or foreign file fails with an
ArtifactError that names the file and what was wrong. The content of a policy (and the
Q-model arrays of a Q-function) is checked as well, since a file edited with its checksums
recomputed passes the checksums: every array's shape, dtype, finiteness and range, and
every setting's type and range (check_policy_content), one line naming the field. Nothing
is unpickled, so loading never executes code. JSON files carry the same format/version/kind
and a checksum. Files are written atomically: a temporary file in the same folder, fsync,
os.replace.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from drake_phri.learning.vectors import INPUT_DIM

FORMAT = "drake_phri-artifact"
VERSION = 3  # 3: physics mean of the forward model, quadratic mean and cost of Q
_HEADER = "__header__"
_ALLOWED_KINDS = "biuf"  # bool, int, uint, float numpy dtype kinds


class ArtifactError(ValueError):
    """An artifact file is missing, corrupted, edited, foreign or of the wrong kind."""


def _canonical(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _array_sha(a: np.ndarray) -> str:
    return _sha(a.tobytes(order="C"))


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Writes `data` to `path` atomically (tmp file in the same folder + os.replace)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def save_npz(
    path: str | Path, kind: str, arrays: Mapping[str, np.ndarray], meta: Mapping | None = None
) -> None:
    """Writes numeric arrays and JSON-able `meta` as a checked .npz artifact of `kind`."""
    import io

    entries: dict[str, np.ndarray] = {}
    manifest: dict[str, dict] = {}
    for name, value in arrays.items():
        if name == _HEADER or not name.isidentifier():
            raise ArtifactError(f"{path}: bad array name {name!r}")
        a = np.asarray(value)
        if not a.flags.c_contiguous:  # (np.ascontiguousarray would turn 0-d into 1-d)
            a = a.copy(order="C")
        if a.dtype.kind not in _ALLOWED_KINDS:
            raise ArtifactError(f"{path}: array {name!r} has non-numeric dtype {a.dtype}")
        entries[name] = a
        manifest[name] = {"shape": list(a.shape), "dtype": a.dtype.str, "sha256": _array_sha(a)}
    header = {
        "format": FORMAT,
        "version": VERSION,
        "kind": kind,
        "meta": dict(meta or {}),
        "arrays": manifest,
    }
    header["header_sha256"] = _sha(_canonical(header))
    entries[_HEADER] = np.frombuffer(_canonical(header), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **entries)
    atomic_write_bytes(path, buf.getvalue())


def load_npz(path: str | Path, kind: str) -> tuple[dict[str, np.ndarray], dict]:
    """Reads a .npz artifact of `kind`; returns (arrays, meta). Raises ArtifactError."""
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: artifact file not found")
    try:
        _check_member_sizes(path)
        with np.load(path, allow_pickle=False) as z:
            names = list(z.files)
            if _HEADER not in names:
                raise ArtifactError(f"{path}: not a drake_phri artifact (no {_HEADER} entry)")
            raw = z[_HEADER]
            data = {n: z[n] for n in names if n != _HEADER}
    except ArtifactError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as err:
        why = f"{type(err).__name__}: {err}"
        raise ArtifactError(f"{path}: unreadable or corrupted .npz ({why})") from None
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise ArtifactError(f"{path}: malformed {_HEADER} entry")
    try:
        header = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ArtifactError(f"{path}: header is not valid JSON ({err})") from None
    _check_header(path, header, kind)
    manifest = header["arrays"]
    if not isinstance(manifest, dict) or set(manifest) != set(data):
        missing = sorted(set(manifest) - set(data)) if isinstance(manifest, dict) else []
        extra = sorted(set(data) - set(manifest)) if isinstance(manifest, dict) else []
        raise ArtifactError(
            f"{path}: array set differs from header (missing {missing}, extra {extra})"
        )
    for name, a in data.items():
        m = manifest[name]
        if not isinstance(m, dict):
            raise ArtifactError(f"{path}: header entry for array {name!r} is malformed")
        if list(a.shape) != m.get("shape") or a.dtype.str != m.get("dtype"):
            raise ArtifactError(
                f"{path}: array {name!r} has shape {list(a.shape)} dtype {a.dtype.str}, "
                f"header says {m.get('shape')} {m.get('dtype')}"
            )
        if _array_sha(a) != m.get("sha256"):
            raise ArtifactError(
                f"{path}: array {name!r} fails its checksum (file edited or corrupted)"
            )
        if a.dtype.kind not in _ALLOWED_KINDS:
            raise ArtifactError(f"{path}: array {name!r} has non-numeric dtype {a.dtype}")
    if kind in _CONTENT_CHECKS:
        _CONTENT_CHECKS[kind](path, data, header["meta"])
    return data, header["meta"]


def _check_member_sizes(path: Path) -> None:
    """ArtifactError when an .npy member's header declares more data than the member holds
    (read before anything is allocated: a shape of 2^43 would otherwise be a MemoryError)."""
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            with zf.open(info) as f:
                try:
                    version = np.lib.format.read_magic(f)
                    read = {(1, 0): np.lib.format.read_array_header_1_0,
                            (2, 0): np.lib.format.read_array_header_2_0}.get(version)
                    if read is None:
                        raise ValueError(f"unsupported .npy version {version}")
                    shape, _, dtype = read(f, max_header_size=10_000)
                except (ValueError, TypeError, SyntaxError) as err:
                    raise ArtifactError(f"{path}: member {info.filename!r} is not an .npy "
                                        f"array ({err})") from None
                data_bytes = info.file_size - f.tell()
            name = info.filename.removesuffix(".npy")
            if dtype.hasobject:
                raise ArtifactError(f"{path}: unreadable or corrupted .npz (array {name!r} "
                                    "holds pickled objects, refused)")
            declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if declared != data_bytes:
                raise ArtifactError(
                    f"{path}: array {name!r} declares shape "
                    f"{list(shape)} ({declared} bytes) but holds {data_bytes} bytes")


def _check_header(path: Path, header: Any, kind: str) -> None:
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ArtifactError(f"{path}: foreign file (format tag is not {FORMAT!r})")
    if header.get("version") != VERSION:
        raise ArtifactError(
            f"{path}: unsupported artifact version {header.get('version')!r} (expected {VERSION})"
        )
    if header.get("kind") != kind:
        raise ArtifactError(f"{path}: artifact kind is {header.get('kind')!r}, expected {kind!r}")
    body = {k: v for k, v in header.items() if k != "header_sha256"}
    try:
        ok = _sha(_canonical(body)) == header.get("header_sha256")
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ArtifactError(f"{path}: header fails its checksum (file edited or corrupted)")
    if not isinstance(header.get("meta"), dict):
        raise ArtifactError(f"{path}: header 'meta' is not an object")


# ------------------------------------------------------------------ policy content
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

# Ranges of the policy's settings (meta "settings", a UCBSettings) beyond their types:
# dotted name -> (low, high, low included, high included).
POLICY_SETTING_RANGES: dict[str, tuple[float, float, bool, bool]] = {
    "delta": (-1e3, 1e3, True, True),
    "xi": (0.0, 1.0, False, True),  # m/s, m/s, rad/s; the scenario's xi clamps it further
    "prune": (0.0, 1.0, True, False),
    "max_variance_points": (1, 100_000, True, True),
    "search.grid_levels": (-100.0, 100.0, True, True),
    "search.n_grid_starts": (0, 1000, True, True),
    "search.pivot_arm": (0.0, 100.0, True, True),
    "search.deviation_fraction": (0.0, 1.0, True, True),
    "search.rprop.eta_plus": (1.0, 100.0, False, True),
    "search.rprop.eta_minus": (0.0, 1.0, False, False),
    "search.rprop.step0": (0.0, MAX_MAGNITUDE, False, True),
    "search.rprop.step_min": (0.0, MAX_MAGNITUDE, True, True),
    "search.rprop.step_max": (0.0, MAX_MAGNITUDE, False, True),
    "search.rprop.max_iter": (1, 100_000, True, True),
    "search.rprop.step_tol": (0.0, MAX_MAGNITUDE, True, True),
    "search.rprop.f_tol": (0.0, MAX_MAGNITUDE, True, True),
}


def check_q_model_content(path: str | Path, arrays: Mapping[str, np.ndarray]) -> None:
    """ArtifactError naming the file and the array unless the Q-model arrays (a policy's,
    or a Q-function's) have their shapes, dtypes, finite values and ranges."""
    dims: dict[str, int] = {}

    def fail(name: str, why: str) -> None:
        raise ArtifactError(f"{path}: array {name!r} {why}")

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


def check_policy_xi(path: str | Path, xi, max_velocity, key: str = "command_limits.max_velocity"
                    ) -> None:
    """ArtifactError naming the file and setting 'xi' when the policy's action bounds xi
    (the ones it was trained with) differ from the scenario's (`key`) in any entry: above,
    it would choose actions that the SafetyFilter clamps at run time; below, its Q was
    learned for other bounds than the task's. Either is refused at load."""
    xi = np.asarray(xi, dtype=float).reshape(-1)
    limit = np.asarray(max_velocity, dtype=float).reshape(-1)
    names = ("x_dot", "z_dot", "theta_dot")
    for i, (value, bound) in enumerate(zip(xi, limit, strict=True)):
        if not np.isclose(value, bound, rtol=1e-9, atol=0.0):
            side = "above" if value > bound else "below"
            raise ArtifactError(
                f"{path}: setting 'xi' entry {i} ({names[i]}) is {value:g}, {side} the "
                f"scenario's {key} {bound:g} (xi {xi.tolist()} against {limit.tolist()})"
            )


def check_policy_content(path: str | Path, arrays: Mapping[str, np.ndarray], meta: dict) -> None:
    """ArtifactError naming the file and the field unless a policy file holds exactly the
    Q-model arrays, each valid (check_q_model_content), and settings of UCBSettings' types
    within POLICY_SETTING_RANGES (and, where present, valid cost_weights, seed, iteration,
    scenario_path)."""
    from drake_phri.learning.policy import UCBSettings  # (policy imports this module)

    extra = sorted(set(arrays) - set(Q_MODEL_ARRAYS))
    if extra:
        raise ArtifactError(f"{path}: array {extra[0]!r} is not part of a policy")
    check_q_model_content(path, arrays)
    if "settings" not in meta:
        raise ArtifactError(f"{path}: setting 'settings' is missing (the policy's settings)")
    _check_settings(path, meta["settings"], UCBSettings, "")
    for key in ("seed", "iteration"):
        if key in meta and not (_is_int(meta[key]) and meta[key] >= 0):
            raise ArtifactError(f"{path}: meta {key!r} must be an integer >= 0, got {meta[key]!r}")
    if "scenario_path" in meta and not isinstance(meta["scenario_path"], str):
        raise ArtifactError(f"{path}: meta 'scenario_path' must be a string, "
                            f"got {meta['scenario_path']!r}")
    if "cost_weights" in meta:
        w = meta["cost_weights"]
        if not (isinstance(w, list) and len(w) == 3
                and all(_is_real(v) and 0.0 <= v <= MAX_MAGNITUDE for v in w)):
            raise ArtifactError(f"{path}: meta 'cost_weights' must be 3 numbers in [0, 1e+06], "
                                f"got {w!r}")


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_real(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_settings(path, data, cls, prefix: str) -> None:
    """The settings dict `data` against the dataclass `cls` (its fields' types: float, int,
    fixed or variable tuples of floats, nested dataclasses) and POLICY_SETTING_RANGES."""
    import dataclasses
    import typing

    def fail(key: str, why: str, value) -> None:
        raise ArtifactError(f"{path}: setting {key!r} {why}, got {value!r}")

    if not isinstance(data, dict):
        fail(prefix.rstrip(".") or "settings", "must be a mapping", data)
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    for name in data:
        if name not in names:
            fail(prefix + str(name), f"is not a setting of {cls.__name__}", data[name])
    for name in names:
        key = prefix + name
        if name not in data:
            raise ArtifactError(f"{path}: setting {key!r} is missing")
        value, typ = data[name], hints[name]
        if dataclasses.is_dataclass(typ):
            _check_settings(path, value, typ, key + ".")
            continue
        if typing.get_origin(typ) is tuple:
            args = typing.get_args(typ)
            fixed = not (len(args) == 2 and args[1] is Ellipsis)
            if not isinstance(value, list) or (fixed and len(value) != len(args)):
                size = f"{len(args)} numbers" if fixed else "numbers"
                fail(key, f"must be a list of {size}", value)
            values = value
        elif typ is float:
            values = [value]
        elif typ is int:
            if not _is_int(value):
                fail(key, "must be an integer", value)
            values = [value]
        else:  # (no other setting types today)
            continue
        if not all(_is_real(v) for v in values):
            fail(key, "must hold finite numbers", value)
        if key in POLICY_SETTING_RANGES:
            low, high, low_in, high_in = POLICY_SETTING_RANGES[key]
            for v in values:
                if not ((v >= low if low_in else v > low) and (v <= high if high_in else v < high)):
                    interval = f"{'[' if low_in else '('}{low:g}, {high:g}{']' if high_in else ')'}"
                    fail(key, f"must be in {interval}", value)
    if prefix == "search.rprop." and data["step_min"] > data["step_max"]:
        fail("search.rprop.step_min", f"must be <= step_max ({data['step_max']})",
             data["step_min"])


def _check_q_function_content(path: str | Path, arrays: Mapping[str, np.ndarray],
                              meta: dict) -> None:
    check_q_model_content(path, arrays)


_CONTENT_CHECKS = {"policy": check_policy_content, "q_function": _check_q_function_content}


def save_json(path: str | Path, kind: str, data: Mapping) -> None:
    """Writes a JSON artifact {format, version, kind, data, sha256} atomically."""
    body = {"format": FORMAT, "version": VERSION, "kind": kind, "data": dict(data)}
    body["sha256"] = _sha(_canonical(body))
    text = json.dumps(body, indent=2, sort_keys=True, allow_nan=False) + "\n"
    atomic_write_bytes(path, text.encode())


def load_json(path: str | Path, kind: str) -> dict:
    """Reads a JSON artifact of `kind` written by save_json; returns its data."""
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: artifact file not found")
    try:
        body = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ArtifactError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(body, dict) or body.get("format") != FORMAT:
        raise ArtifactError(f"{path}: foreign file (format tag is not {FORMAT!r})")
    if body.get("version") != VERSION:
        raise ArtifactError(f"{path}: unsupported artifact version {body.get('version')!r}")
    if body.get("kind") != kind:
        raise ArtifactError(f"{path}: artifact kind is {body.get('kind')!r}, expected {kind!r}")
    rest = {k: v for k, v in body.items() if k != "sha256"}
    if _sha(_canonical(rest)) != body.get("sha256"):
        raise ArtifactError(f"{path}: fails its checksum (file edited or corrupted)")
    if not isinstance(body.get("data"), dict):
        raise ArtifactError(f"{path}: 'data' is not an object")
    return body["data"]


def require(arrays: Mapping[str, np.ndarray], name: str, path: str | Path, ndim: int | None = None):
    """Returns arrays[name], or raises ArtifactError naming the file and missing array."""
    if name not in arrays:
        raise ArtifactError(f"{path}: missing array {name!r}")
    a = arrays[name]
    if ndim is not None and a.ndim != ndim:
        raise ArtifactError(f"{path}: array {name!r} must be {ndim}-D, got shape {a.shape}")
    return a
