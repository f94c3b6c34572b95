"""Incremental data for GaussianProcess: points added, replaced or removed and targets
changed in O(N^2), without a refactorisation.

IncrementalData is GaussianProcess's base class: its methods work on the GP's fitted state
(the growing Cholesky factor _chol, _z = L^-1 y, X_train_, y_train_ in the GP's
coordinates) through the GP's own _factorize, _update_alpha, _inputs and _cross, and fall
back to a full factorisation with the jitter ladder where an update would create a pivot
below the ladder's first rung, so incremental results stay equal to a full refit. Inputs
and targets are in data units, like every GaussianProcess method.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_triangular

from ._validation import check_y
from .kernels import _se_ard
from .linalg import JITTER_LADDER, CholeskyError, cholesky_delete, cholesky_insert


class IncrementalData:
    """add_points, update_targets, update_target, remove_point, replace_point (module
    docstring); mixed into GaussianProcess."""

    def _noise_diag(self) -> float:
        return self.noise_std_**2 + self.jitter_

    def _min_pivot2(self) -> float:
        """Smallest squared pivot an O(N^2) update may create: the first jitter rung times the
        diagonal. Below it the update falls back to a full factorisation with the ladder, so
        incremental results stay equal to a full refit."""
        return JITTER_LADDER[1] * (self.signal_std_**2 + self.noise_std_**2)

    def _new_targets(self, Z: np.ndarray, y, name: str) -> np.ndarray:
        """Targets in the GP's coordinates for new inputs Z (M, D): y (M,) mapped, or, with
        y None, the posterior mean at Z (the points then leave the mean there unchanged)."""
        if y is None:
            return self._cross(Z) @ self.alpha_
        return self.coordinates_.to_targets(check_y(name, y, Z.shape[0], "X_new"))

    def add_points(self, X_new, y_new=None) -> IncrementalData:
        """Append points (data units; y_new None: targets at the posterior mean), keep
        hyperparameters; O(N^2 M): the factor is extended in place (GrowingCholesky) and
        alpha_ takes one triangular solve (L^-1 y is extended)."""
        self._check_fitted()
        Z_new = self._inputs("X_new", X_new)
        t_new = self._new_targets(Z_new, y_new, "y_new")
        B = self._cross(Z_new).T
        C = _se_ard(Z_new, Z_new, self.lengthscales_, self.signal_std_)
        C[np.diag_indices_from(C)] += self._noise_diag()
        X = np.vstack([self.X_train_, Z_new])
        y = np.concatenate([self.y_train_, t_new])
        try:
            L21, L22 = self._chol.append(B, C, self._min_pivot2())
        except CholeskyError:
            self._factorize(X, y)
            return self
        z_new = solve_triangular(L22, t_new - L21 @ self._z, lower=True, check_finite=False)
        self.X_train_, self.y_train_ = X, y
        self._update_alpha(np.concatenate([self._z, z_new]))
        return self

    def update_targets(self, y_new_all) -> IncrementalData:
        """Replace all targets (N,) (data units); O(N^2) triangular solves, no
        refactorisation."""
        self._check_fitted()
        y = check_y("y_new_all", y_new_all, self.X_train_.shape[0], "X_train_")
        self.y_train_ = self.coordinates_.to_targets(y)
        self._update_alpha()
        return self

    def update_target(self, i: int, value: float) -> IncrementalData:
        """Replace target i (data units); O(N^2)."""
        self._check_fitted()
        i = self._check_index(i)
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"value for target {i} is not finite: {value!r}")
        self.y_train_ = self.y_train_.copy()
        self.y_train_[i] = self.coordinates_.to_targets(value)
        self._update_alpha()
        return self

    def _check_index(self, i: int) -> int:
        n = self.X_train_.shape[0]
        if int(i) != i or not -n <= i < n:
            raise ValueError(f"index {i!r} out of range for {n} training points")
        return int(i) % n

    def remove_point(self, i: int) -> IncrementalData:
        """Remove training point i (later points shift down by one); O(N^2)."""
        self._check_fitted()
        i = self._check_index(i)
        if self.X_train_.shape[0] == 1:
            raise ValueError("cannot remove the only training point")
        self._set_factor(cholesky_delete(self.L_, i))
        self.X_train_ = np.delete(self.X_train_, i, axis=0)
        self.y_train_ = np.delete(self.y_train_, i)
        self._update_alpha()
        return self

    def replace_point(self, i: int, x, y: float | None = None) -> IncrementalData:
        """Replace training point i by (x (D,), y) (data units; y None: the posterior mean
        at x) at the same index; O(N^2)."""
        self._check_fitted()
        i = self._check_index(i)
        z = self._inputs("x", np.atleast_2d(np.asarray(x, dtype=float)))
        if z.shape[0] != 1:
            raise ValueError(f"x must be a single point of shape (D,), got {z.shape}")
        if y is not None and not math.isfinite(float(y)):
            raise ValueError(f"y for point {i} is not finite: {float(y)!r}")
        t = float(self._new_targets(z, None if y is None else [float(y)], "y")[0])
        X = self.X_train_.copy()
        X[i] = z[0]
        yv = self.y_train_.copy()
        yv[i] = t
        if self.X_train_.shape[0] == 1:
            self._factorize(X, yv)
            return self
        try:
            L = cholesky_delete(self.L_, i)
            rest = np.delete(self.X_train_, i, axis=0)
            b = _se_ard(z, rest, self.lengthscales_, self.signal_std_)[0]
            c = self.signal_std_**2 + self._noise_diag()
            L = cholesky_insert(L, i, b, c, self._min_pivot2())
        except CholeskyError:
            self._factorize(X, yv)
            return self
        self.X_train_, self.y_train_ = X, yv
        self._set_factor(L)
        self._update_alpha()
        return self


