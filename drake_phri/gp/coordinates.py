"""A GP's coordinates: the affine maps between the data's units and the units the GP works in.

  z = (x - x_offset) / x_scale   per input column,
  t = (y - y_offset) / y_scale   for the target,

with no shift where an offset is None and no scaling where a scale is None (`Coordinates()`
is the identity and computes nothing). A GaussianProcess stores its training data in its
coordinates (X_train_, y_train_), its hyperparameters are in them, and it maps inputs and
predictions itself: callers pass and get data units. Like scikit-learn's `normalize_y`
(which keeps `_y_train_mean` and `_y_train_std`), extended to the inputs; the caller picks
the maps from the data:
  - standardised_coordinates: shift and scale by the mean and std (the forward model's
    GPs, one set per output column, the statistics taken over the whole matrix so that
    the GPs of one model share their input map);
  - scaled_coordinates: scale only, the inputs by their std and the target by its RMS (the
    Q-function's GP: a shift would move its zero prior mean, and its novelty radius is a
    distance in these units).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: A column whose std is at most this keeps the scale 1 (a constant input or target).
MIN_STD = 1e-9
#: A target whose RMS is at most this keeps the scale 1 (scaled_coordinates).
MIN_RMS = 1e-12


def _frozen(name: str, a, positive: bool) -> np.ndarray:
    arr = np.array(a, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"coordinates: {name} must be a non-empty 1-D array, got shape "
                         f"{arr.shape}")
    bad = ~np.isfinite(arr) | (arr <= 0 if positive else False)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        rule = "finite and > 0" if positive else "finite"
        raise ValueError(f"coordinates: {name} must be {rule}, entry {i} is {float(arr[i])!r}")
    arr.flags.writeable = False
    return arr


def _scalar(name: str, v, positive: bool) -> float:
    v = float(v)
    if not np.isfinite(v) or (positive and not v > 0):
        raise ValueError(f"coordinates: {name} must be finite{' and > 0' if positive else ''}, "
                         f"got {v!r}")
    return v


@dataclass(frozen=True, eq=False)
class Coordinates:
    """z = (x - x_offset) / x_scale (D,), t = (y - y_offset) / y_scale (module docstring)."""

    x_scale: np.ndarray | None = None
    y_scale: float | None = None
    x_offset: np.ndarray | None = None
    y_offset: float | None = None

    def __post_init__(self) -> None:
        fields = {}
        if self.x_scale is not None:
            fields["x_scale"] = _frozen("x_scale", self.x_scale, True)
        if self.x_offset is not None:
            fields["x_offset"] = _frozen("x_offset", self.x_offset, False)
        if self.y_scale is not None:
            fields["y_scale"] = _scalar("y_scale", self.y_scale, True)
        if self.y_offset is not None:
            fields["y_offset"] = _scalar("y_offset", self.y_offset, False)
        for name, value in fields.items():
            object.__setattr__(self, name, value)
        sizes = {a.shape[0] for a in (self.x_scale, self.x_offset) if a is not None}
        if len(sizes) > 1:
            raise ValueError(f"coordinates: x_scale and x_offset differ in length "
                             f"({sorted(sizes)})")

    @property
    def input_dim(self) -> int | None:
        """D, or None when the input map is the identity (any D)."""
        for a in (self.x_scale, self.x_offset):
            if a is not None:
                return int(a.shape[0])
        return None

    def check_input_dim(self, d: int) -> None:
        """ValueError unless the input maps fit D = d columns."""
        if self.input_dim not in (None, d):
            raise ValueError(f"coordinates have {self.input_dim} input columns but X has {d}")

    # ------------------------------------------------------------------ inputs
    def to_inputs(self, X: np.ndarray) -> np.ndarray:
        """z from data-unit inputs x (..., D)."""
        if self.x_offset is not None:
            X = X - self.x_offset
        if self.x_scale is not None:
            X = X / self.x_scale
        return X

    def from_inputs(self, Z: np.ndarray) -> np.ndarray:
        """x (..., D) from z."""
        if self.x_scale is not None:
            Z = Z * self.x_scale
        if self.x_offset is not None:
            Z = Z + self.x_offset
        return Z

    def to_input_cov(self, S: np.ndarray) -> np.ndarray:
        """cov[z] (..., D, D) from cov[x]."""
        return S if self.x_scale is None else S / np.outer(self.x_scale, self.x_scale)

    def input_gradient(self, g: np.ndarray) -> np.ndarray:
        """d/dx (..., D) from d/dz."""
        return g if self.x_scale is None else g / self.x_scale

    def input_spread(self, v: np.ndarray) -> np.ndarray:
        """A covariance of each input with a scalar (..., D), in data units: x_scale v."""
        return v if self.x_scale is None else v * self.x_scale

    def columns(self, cols) -> Coordinates:
        """The coordinates of the input columns `cols` (a slice or indices) alone, the
        target maps kept."""
        return Coordinates(
            None if self.x_scale is None else self.x_scale[cols], self.y_scale,
            None if self.x_offset is None else self.x_offset[cols], self.y_offset,
        )

    def same_inputs(self, other: Coordinates) -> bool:
        """Whether the input maps are equal (the target maps may differ)."""
        def same(a, b) -> bool:
            return (a is None and b is None) or (
                a is not None and b is not None and np.array_equal(a, b))
        return same(self.x_scale, other.x_scale) and same(self.x_offset, other.x_offset)

    # ------------------------------------------------------------------ targets
    def to_targets(self, y):
        """t from data-unit targets y."""
        if self.y_offset is not None:
            y = y - self.y_offset
        if self.y_scale is not None:
            y = y / self.y_scale
        return y

    def from_targets(self, t):
        """y from t: y_offset + y_scale t."""
        if self.y_scale is not None:
            t = self.y_scale * t
        if self.y_offset is not None:
            t = self.y_offset + t
        return t

    def target_spread(self, v):
        """A std, a derivative or a covariance with an input of the target, in data units:
        y_scale v."""
        return v if self.y_scale is None else self.y_scale * v


def _safe_std(a: np.ndarray) -> np.ndarray:
    s = a.std(axis=0)
    return np.where(s > MIN_STD, s, 1.0)


def standardised_coordinates(X: np.ndarray, Y: np.ndarray) -> list[Coordinates]:
    """One Coordinates per column of Y (N, E): inputs X (N, D) and each target column
    shifted by their mean and divided by their std (1 where it is <= MIN_STD), the
    statistics taken over the matrices (all E share the input map)."""
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if X.ndim != 2 or Y.ndim != 2 or Y.shape[0] != X.shape[0]:
        raise ValueError(f"standardised_coordinates: X must be (N, D) and Y (N, E), got "
                         f"{X.shape} and {Y.shape}")
    x_mean, x_std = X.mean(axis=0), _safe_std(X)
    y_mean, y_std = Y.mean(axis=0), _safe_std(Y)
    return [Coordinates(x_std, float(s), x_mean, float(m))
            for m, s in zip(y_mean, y_std, strict=True)]


def scaled_coordinates(X: np.ndarray, y: np.ndarray) -> Coordinates:
    """Inputs X (N, D) divided by their std per column (1 where it is <= MIN_STD), the
    target y (N,) by its RMS (1 where it is <= MIN_RMS); no shifts."""
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    if X.ndim != 2 or y.shape != (X.shape[0],):
        raise ValueError(f"scaled_coordinates: X must be (N, D) and y (N,), got {X.shape} and "
                         f"{y.shape}")
    rms = float(np.sqrt(np.mean(y * y)))
    return Coordinates(x_scale=_safe_std(X), y_scale=rms if rms > MIN_RMS else 1.0)
