"""Input checks at the public boundary of drake_phri.gp.

Every check raises ValueError whose message names the array and, for non-finite values,
the first bad row (and column).
"""

from __future__ import annotations

import numpy as np


def _first_bad(a: np.ndarray) -> tuple[int, ...]:
    """Index of the first non-finite entry of `a` (C order)."""
    return tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])


def as_float_array(name: str, a, ndim: int) -> np.ndarray:
    """Convert `a` to a float64 array of exactly `ndim` dimensions with finite values
    (complex input is refused: converting it would silently drop the imaginary part)."""
    if np.iscomplexobj(a):
        raise ValueError(f"{name} must be real, got a complex array")
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be a numeric array: {err}") from None
    if arr.ndim != ndim:
        shape = {1: "(N,)", 2: "(N, D)"}.get(ndim, f"{ndim}-D")
        raise ValueError(f"{name} must be {ndim}-D with shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        idx = _first_bad(arr)
        where = f"row {idx[0]}" if ndim == 1 else f"row {idx[0]}, column {idx[1]}"
        if ndim > 2:
            where = f"index {idx}"
        raise ValueError(f"{name} has a non-finite value at {where}")
    return arr


def check_X(name: str, X, n_features: int | None = None) -> np.ndarray:
    """Check an input matrix of shape (N, D) with N >= 1 (and D == n_features if given)."""
    X = as_float_array(name, X, 2)
    if X.shape[0] < 1 or X.shape[1] < 1:
        raise ValueError(f"{name} must have at least one row and one column, got {X.shape}")
    if n_features is not None and X.shape[1] != n_features:
        raise ValueError(
            f"{name} has {X.shape[1]} columns but the GP was trained with {n_features}"
        )
    return X


def check_y(name: str, y, n_samples: int | None = None, x_name: str = "X") -> np.ndarray:
    """Check a target vector of shape (N,) (and N == n_samples if given)."""
    y = as_float_array(name, y, 1)
    if n_samples is not None and y.shape[0] != n_samples:
        raise ValueError(
            f"{name} has {y.shape[0]} entries but {x_name} has {n_samples} rows"
        )
    return y


def check_mu_S(mu, S, n_features: int) -> tuple[np.ndarray, np.ndarray]:
    """Check a Gaussian input N(mu, S): mu (D,), S (D, D) symmetric positive semi-definite."""
    mu = as_float_array("mu", mu, 1)
    if mu.shape[0] != n_features:
        raise ValueError(f"mu has {mu.shape[0]} entries but the GP input has {n_features}")
    S = as_float_array("S", S, 2)
    if S.shape != (n_features, n_features):
        raise ValueError(f"S must have shape ({n_features}, {n_features}), got {S.shape}")
    scale = max(float(np.max(np.abs(S))), 1e-300)
    asym = np.abs(S - S.T)
    if np.max(asym) > 1e-9 * scale:
        i, j = (int(v) for v in np.unravel_index(np.argmax(asym), asym.shape))
        raise ValueError(f"S is not symmetric: S[{i}, {j}] != S[{j}, {i}]")
    S = 0.5 * (S + S.T)
    min_eig = float(np.linalg.eigvalsh(S)[0]) if np.any(S) else 0.0
    if min_eig < -1e-9 * scale:
        raise ValueError(
            f"S is not positive semi-definite: smallest eigenvalue {min_eig:.3g}"
        )
    return mu, S


def check_positive(name: str, value, size: int | None = None) -> np.ndarray:
    """Check a positive, finite hyperparameter (scalar or vector of `size`)."""
    arr = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a scalar or a 1-D array, got shape {arr.shape}")
    if size is not None and arr.shape[0] not in (1, size):
        raise ValueError(f"{name} must have {size} entries, got {arr.shape[0]}")
    bad = np.flatnonzero(~(np.isfinite(arr) & (arr > 0)))
    if bad.size:
        raise ValueError(
            f"{name} must be positive and finite, entry {int(bad[0])} is {arr[bad[0]]!r}"
        )
    if size is not None and arr.shape[0] == 1:
        arr = np.full(size, arr[0])
    return arr


def check_bounds(name: str, bounds) -> tuple[float, float]:
    """Check a (low, high) pair with 0 < low <= high < inf."""
    try:
        low, high = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (low, high) pair, got {bounds!r}") from None
    if not (0.0 < low <= high < np.inf):
        raise ValueError(f"{name} must satisfy 0 < low <= high < inf, got {bounds!r}")
    return low, high
