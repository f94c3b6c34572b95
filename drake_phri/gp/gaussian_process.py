"""Gaussian-process regression with an SE-ARD kernel, zero prior mean and learned noise.

Hyperparameters in log space: log_theta = log([ell_1, ..., ell_D, sf, sn]) where ell are the
lengthscales, sf the signal std and sn the noise std. K = k(X, X) + sn^2 I (+ jitter I).
All predictive variances are of the latent function f unless `include_noise=True` (adds sn^2).
The GP works in its own coordinates (coordinates.py): it maps inputs and predictions itself.
"""

from __future__ import annotations

import math

import numpy as np

from ._validation import check_bounds, check_positive, check_X, check_y
from .coordinates import Coordinates
from .incremental import IncrementalData
from .kernels import _se_ard
from .likelihood import (
    LOG_2PI,
    NegLogMarginalLikelihood,
    data_bounds,
    initial_log_theta,
    maximise_likelihood,
    optimiser_starts,
    warn_at_bounds,
)
from .linalg import GrowingCholesky, jittered_cholesky, matmul
from .posterior import Posterior
from .uncertain import expected_mean_and_gradient, predict_uncertain_multi


class NotFittedError(RuntimeError):
    """The GP has no training data yet (call fit or set_data first)."""


class GaussianProcess(IncrementalData):
    """GP regression y = f(x) + eps, f ~ GP(0, SE-ARD), eps ~ N(0, sn^2).

    Settings go in the constructor; `fit(X, y)` learns. `n_restarts` optimiser runs start from
    random points in addition to the first run (like scikit-learn's n_restarts_optimizer), and
    the run with the highest log marginal likelihood is kept. The first run starts from the
    hyperparameters given to `set_hyperparameters` if any, else from data-scaled values
    (lengthscales = per-column std of X, sf = RMS of y, sn = sf / 10), clipped to the bounds.
    The lower noise bound is the noise floor.

    Bounds left at None scale with the data: the DEFAULT_*_BOUNDS times the order of
    magnitude (order_of_magnitude, a power of ten) of each input column's std for the
    lengthscales, of the RMS of y for sf and sn. Data already O(1) (std and RMS within
    0.32..3.2) get the default numbers themselves; X x 1e6 or y x 1e-6 get them shifted by
    the same factor, so the fit is the same in the data's units. Bounds given are absolute
    (`lengthscale_bounds_` etc. hold the ones of the last fit). With `warn_at_bounds` fit
    warns (HyperparameterBoundWarning, naming each hyperparameter and the bound) when the
    optimum has a hyperparameter on a bound; None warns only about the bounds left to the
    data-scaled defaults, given bounds being constraints the caller chose. Points and
    targets change in O(N^2) (incremental.py).

    Coordinates: fit and set_data take data in data units and the maps into the GP's
    coordinates (a Coordinates; None is the identity). X_train_, y_train_, alpha_, the
    hyperparameters, bounds and the log marginal likelihood are in those coordinates
    (coordinates_); every method that takes inputs or targets takes data units, every
    prediction is in data units.
    """

    def __init__(
        self,
        n_restarts: int = 3,
        seed: int | None = 0,
        lengthscale_bounds: tuple[float, float] | None = None,
        signal_std_bounds: tuple[float, float] | None = None,
        noise_std_bounds: tuple[float, float] | None = None,
        optimize: bool = True,
        max_iter: int = 500,
        warn_at_bounds: bool | None = None,
    ) -> None:
        if int(n_restarts) != n_restarts or n_restarts < 0:
            raise ValueError(f"n_restarts must be a non-negative integer, got {n_restarts!r}")
        if int(max_iter) != max_iter or max_iter < 1:
            raise ValueError(f"max_iter must be a positive integer, got {max_iter!r}")
        self.n_restarts = int(n_restarts)
        self.seed = seed
        self.lengthscale_bounds = _optional_bounds("lengthscale_bounds", lengthscale_bounds)
        self.signal_std_bounds = _optional_bounds("signal_std_bounds", signal_std_bounds)
        self.noise_std_bounds = _optional_bounds("noise_std_bounds", noise_std_bounds)
        self.optimize = bool(optimize)
        self.max_iter = int(max_iter)
        self.warn_at_bounds = None if warn_at_bounds is None else bool(warn_at_bounds)
        self._hyper_set = False
        self.coordinates_ = Coordinates()
        self._posterior: Posterior | None = None

    # ------------------------------------------------------------------ hyperparameters
    def set_hyperparameters(self, lengthscales, signal_std: float, noise_std: float) -> None:
        """Set ell (scalar or (D,)), sf, sn in the GP's coordinates; used by
        fit(optimize=False), set_data, or as the first optimiser start. Refactorises if the
        GP already holds data."""
        d = self.X_train_.shape[1] if hasattr(self, "X_train_") else None
        ell = check_positive("lengthscales", lengthscales, d)
        self.lengthscales_ = ell.copy()
        self.signal_std_ = float(check_positive("signal_std", signal_std, 1)[0])
        self.noise_std_ = float(check_positive("noise_std", noise_std, 1)[0])
        self._hyper_set = True
        if hasattr(self, "X_train_"):
            self._factorize(self.X_train_, self.y_train_)

    def warm_start_hyperparameters(
        self, coordinates: Coordinates
    ) -> tuple[np.ndarray, float, float]:
        """(lengthscales, sf, sn) for a fit in other `coordinates` to start from: the
        lengthscales kept the same in data units, sf and sn as they are."""
        self._check_hyper()
        ell = self.lengthscales_
        if self.coordinates_.x_scale is not None:
            ell = ell * self.coordinates_.x_scale
        if coordinates.x_scale is not None:
            ell = ell / coordinates.x_scale
        return ell, self.signal_std_, self.noise_std_

    @property
    def log_theta_(self) -> np.ndarray:
        """Current log([ell..., sf, sn])."""
        return np.log(np.concatenate([self.lengthscales_, [self.signal_std_, self.noise_std_]]))

    def relevance(self) -> np.ndarray:
        """ARD relevance 1 / lengthscales_ (D,), per unit of the GP's input coordinates."""
        self._check_hyper()
        return 1.0 / self.lengthscales_

    # ------------------------------------------------------------------ fitting
    def fit(self, X, y, coordinates: Coordinates | None = None, fit_rows=None) -> GaussianProcess:
        """Learn from X (N, D) and y (N,) (data units): maximise the log marginal likelihood
        (if optimize) of the rows `fit_rows` (indices; all rows if None: a subset bounds
        the O(N^3) optimisation) and factorise K of all rows. Returns self."""
        Z, t, c = self._mapped(X, y, coordinates)
        if self.optimize:
            rows = _check_rows(fit_rows, Z.shape[0])
            self._optimize(Z if rows is None else Z[rows], t if rows is None else t[rows])
        elif not self._hyper_set:
            raise NotFittedError(
                "optimize=False needs hyperparameters: call set_hyperparameters first"
            )
        self._factorize(Z, t, c)
        return self

    def set_data(self, X, y, coordinates: Coordinates | None = None) -> GaussianProcess:
        """Factorise K for X (N, D), y (N,) (data units) with the current hyperparameters
        (no optimisation)."""
        Z, t, c = self._mapped(X, y, coordinates)
        return self.set_mapped_data(Z, t, c)

    def set_mapped_data(self, Z, t, coordinates: Coordinates | None = None) -> GaussianProcess:
        """set_data for data already in `coordinates` (Z (N, D), t (N,), e.g. a saved
        X_train_ and y_train_: no round trip through data units)."""
        Z = check_X("X", Z)
        t = check_y("y", t, Z.shape[0])
        if not self._hyper_set:
            raise NotFittedError("set_data needs hyperparameters: call set_hyperparameters first")
        c = coordinates or Coordinates()
        c.check_input_dim(Z.shape[1])
        self._factorize(Z, t, c)
        return self

    def _mapped(self, X, y, coordinates: Coordinates | None):
        """(Z, t, the coordinates) for data-unit X (N, D), y (N,), checked."""
        X = check_X("X", X)
        y = check_y("y", y, X.shape[0])
        c = coordinates or Coordinates()
        c.check_input_dim(X.shape[1])
        return c.to_inputs(X), c.to_targets(y), c

    def _check_hyper(self) -> None:
        if not self._hyper_set:
            raise NotFittedError("GaussianProcess has no hyperparameters: call fit first")

    def _check_fitted(self) -> None:
        if not hasattr(self, "_chol"):
            raise NotFittedError(
                "GaussianProcess is not fitted: call fit(X, y) or set_data(X, y) first"
            )

    def _hyper_for(self, d: int) -> tuple[np.ndarray, float, float]:
        ell = self.lengthscales_
        if ell.shape[0] == 1 and d > 1:
            ell = np.full(d, ell[0])
        if ell.shape[0] != d:
            raise ValueError(f"lengthscales has {ell.shape[0]} entries but X has {d} columns")
        self.lengthscales_ = ell
        return ell, self.signal_std_, self.noise_std_

    def _factorize(self, X: np.ndarray, y: np.ndarray, coordinates: Coordinates | None = None
                   ) -> None:
        """Factorise K for X, y in the GP's coordinates: `coordinates` from now on, or the
        current ones (None: a refactorisation of the GP's own data)."""
        ell, sf, sn = self._hyper_for(X.shape[1])
        K = _se_ard(X, X, ell, sf)
        K[np.diag_indices_from(K)] += sn * sn
        L, jitter = jittered_cholesky(K, "K(X, X) + noise")
        if coordinates is not None:
            self.coordinates_ = coordinates
        self.X_train_ = X.copy()
        self.y_train_ = y.copy()
        self._set_factor(L)
        self.jitter_ = jitter
        self._update_alpha()

    @property
    def L_(self) -> np.ndarray:
        """Lower Cholesky factor of K (N, N), read-only (a view of the growing factor)."""
        return self._chol.L

    def _set_factor(self, L: np.ndarray) -> None:
        self._chol = GrowingCholesky(L)

    def _update_alpha(self, z: np.ndarray | None = None) -> None:
        """alpha_ = K^-1 y and the log marginal likelihood from the factor, O(N^2); z = L^-1 y
        when the caller has it (add_points extends the previous one), else solved here."""
        self._z = self._chol.solve(self.y_train_) if z is None else z
        self.alpha_ = self._chol.solve_transposed(self._z)
        n = self.y_train_.shape[0]
        self.log_marginal_likelihood_ = float(
            -0.5 * self.y_train_ @ self.alpha_
            - np.sum(np.log(np.diag(self.L_)))
            - 0.5 * n * LOG_2PI
        )
        self._posterior = None

    def _optimize(self, X: np.ndarray, y: np.ndarray) -> None:
        d = X.shape[1]
        ell_b, sf_b, sn_b = data_bounds(X, y, self.lengthscale_bounds, self.signal_std_bounds,
                                        self.noise_std_bounds)
        self.lengthscale_bounds_ = np.array(ell_b)
        self.signal_std_bounds_, self.noise_std_bounds_ = sf_b, sn_b
        bounds = [(math.log(lo), math.log(hi)) for lo, hi in [*ell_b, sf_b, sn_b]]
        base = initial_log_theta(X, y)
        if self._hyper_set:
            ell, sf, sn = self._hyper_for(d)
            first = np.log(np.concatenate([ell, [sf, sn]]))
        else:
            first = base
        starts = optimiser_starts(first, base, self.n_restarts, self.seed)
        runs, best = maximise_likelihood(X, y, bounds, starts, self.max_iter)
        self.optimizer_runs_ = runs
        theta = np.exp(best["log_theta"])
        self.lengthscales_ = theta[:d].copy()
        self.signal_std_ = float(theta[d])
        self.noise_std_ = float(theta[d + 1])
        self._hyper_set = True
        given = [self.lengthscale_bounds] * d + [self.signal_std_bounds, self.noise_std_bounds]
        warn_at_bounds(best["log_theta"], bounds, given, self.warn_at_bounds)

    def log_marginal_likelihood(self, log_theta=None, eval_gradient: bool = False):
        """log p(y | X, theta) on the training data (the GP's coordinates); log_theta =
        log([ell..., sf, sn]).

        With eval_gradient, returns (lml, d lml / d log_theta of shape (D + 2,)).
        Raises CholeskyError if K cannot be factorised even with the jitter ladder.
        """
        self._check_fitted()
        d = self.X_train_.shape[1]
        if log_theta is None:
            if not eval_gradient:
                return self.log_marginal_likelihood_
            log_theta = self.log_theta_
        log_theta = np.asarray(log_theta, dtype=float)
        if log_theta.shape != (d + 2,) or not np.all(np.isfinite(log_theta)):
            raise ValueError(f"log_theta must be a finite vector of length {d + 2}")
        objective = NegLogMarginalLikelihood(self.X_train_, self.y_train_)
        value, grad = objective.evaluate(log_theta, eval_gradient)
        return (value, grad) if eval_gradient else value

    # ------------------------------------------------------------------ prediction
    def _inputs(self, name: str, Xs) -> np.ndarray:
        """Data-unit inputs (M, D), checked, in the GP's coordinates."""
        return self.coordinates_.to_inputs(check_X(name, Xs, self.X_train_.shape[1]))

    def _cross(self, Zs: np.ndarray) -> np.ndarray:
        return _se_ard(Zs, self.X_train_, self.lengthscales_, self.signal_std_)

    def predict(
        self, Xs, return_std: bool = False, return_cov: bool = False, include_noise: bool = False
    ):
        """Posterior mean (M,) at Xs (M, D); with return_std also the std (M,), with return_cov
        the covariance (M, M). Latent f unless include_noise (scikit-learn with a WhiteKernel
        includes the noise)."""
        self._check_fitted()
        if return_std and return_cov:
            raise ValueError("at most one of return_std and return_cov may be True")
        Zs = self._inputs("Xs", Xs)
        c = self.coordinates_
        Ks = self._cross(Zs)
        mean = c.from_targets(Ks @ self.alpha_)
        if not (return_std or return_cov):
            return mean
        V = self._chol.solve(Ks.T)
        noise = self.noise_std_**2 if include_noise else 0.0
        if return_std:
            var = self.signal_std_**2 + noise - np.einsum("ij,ij->j", V, V)
            return mean, c.target_spread(np.sqrt(np.maximum(var, 0.0)))
        cov = _se_ard(Zs, Zs, self.lengthscales_, self.signal_std_) - matmul(V.T, V)
        cov[np.diag_indices_from(cov)] += noise
        return mean, c.target_spread(c.target_spread(cov))

    def predict_with_gradients(self, Xs, include_noise: bool = False):
        """Mean (M,), std (M,), dmean/dx (M, D), dstd/dx (M, D) at Xs (M, D).

        dstd/dx is 0 where std is 0 (a noiseless training point)."""
        self._check_fitted()
        X = self.X_train_
        Zs = self._inputs("Xs", Xs)
        center = X.mean(axis=0)
        Xc, Xsc = X - center, Zs - center
        ell2 = self.lengthscales_**2
        Ks = self._cross(Zs)
        Ka = Ks @ self.alpha_
        dmean = -(Xsc * Ka[:, None] - matmul(Ks, self.alpha_[:, None] * Xc)) / ell2
        beta = self._chol.cho_solve(Ks.T)  # (N, M)
        P = Ks * beta.T
        noise = self.noise_std_**2 if include_noise else 0.0
        var = self.signal_std_**2 + noise - P.sum(axis=1)
        dvar = 2.0 * (Xsc * P.sum(axis=1)[:, None] - matmul(P, Xc)) / ell2
        std = np.sqrt(np.maximum(var, 0.0))
        tiny = 1e-150
        safe = np.where(std > tiny, std, 1.0)
        dstd = np.where((std > tiny)[:, None], dvar / (2.0 * safe[:, None]), 0.0)
        c = self.coordinates_
        return (c.from_targets(Ka), c.target_spread(std),
                c.input_gradient(c.target_spread(dmean)), c.input_gradient(c.target_spread(dstd)))

    def posterior(self) -> Posterior:
        """The current posterior, frozen (posterior.py); the same object until the data or
        the hyperparameters change."""
        self._check_fitted()
        if self._posterior is None:
            self._posterior = Posterior(
                self.X_train_, self.alpha_, self.lengthscales_, self.signal_std_,
                self.noise_std_, self.jitter_, self.L_, self.coordinates_,
            )
        return self._posterior

    def predict_uncertain(self, mu, S, include_noise: bool = False) -> tuple[float, float]:
        """Exact mean and variance of f(x) for x ~ N(mu, S) (S may be singular)."""
        mean, cov, _ = predict_uncertain_multi([self.posterior()], mu, S, include_noise)
        return float(mean[0]), float(cov[0, 0])

    def expected_mean_and_gradient(self, mu, S) -> tuple[float, np.ndarray]:
        """E[m(x)] for x ~ N(mu, S) and its gradient with respect to mu (D,)."""
        return expected_mean_and_gradient(self.posterior(), mu, S)

    # ------------------------------------------------------------------ data units
    def training_inputs(self) -> np.ndarray:
        """The training inputs (N, D) in data units (X_train_ mapped back)."""
        self._check_fitted()
        return self.coordinates_.from_inputs(self.X_train_)

    def training_targets(self) -> np.ndarray:
        """The training targets (N,) in data units (y_train_ mapped back)."""
        self._check_fitted()
        return self.coordinates_.from_targets(self.y_train_)

    def squared_distances(self, x) -> np.ndarray:
        """Squared distances (N,) from one data-unit input x (D,) to the training inputs,
        measured in the GP's coordinates."""
        self._check_fitted()
        z = self.coordinates_.to_inputs(np.asarray(x, dtype=float).reshape(self.X_train_.shape[1]))
        return np.sum((self.X_train_ - z) ** 2, axis=1)

    @property
    def prior_mean(self) -> float:
        """The prediction far from the data, in data units: the target offset (0 without one)."""
        offset = self.coordinates_.y_offset
        return 0.0 if offset is None else offset

    def data_noise_std(self) -> float:
        """sn in data units."""
        self._check_hyper()
        return self.coordinates_.target_spread(self.noise_std_)


def _optional_bounds(name: str, bounds) -> tuple[float, float] | None:
    return None if bounds is None else check_bounds(name, bounds)


def _check_rows(rows, n: int) -> np.ndarray | None:
    """fit_rows as an index array into n rows (None stays None)."""
    if rows is None:
        return None
    r = np.asarray(rows)
    if r.ndim != 1 or r.size == 0 or r.dtype.kind not in "iu" or r.min() < 0 or r.max() >= n:
        raise ValueError(f"fit_rows must be a non-empty 1-D array of row indices in [0, {n})")
    return r
