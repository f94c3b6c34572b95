"""Gaussian-process regression with an SE-ARD kernel, zero prior mean and learned noise.

Hyperparameters in log space: log_theta = log([ell_1, ..., ell_D, sf, sn]) where ell are the
lengthscales, sf the signal std and sn the noise std. K = k(X, X) + sn^2 I (+ jitter I).
All predictive variances are of the latent function f unless `include_noise=True` (adds sn^2).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.linalg import solve_triangular
from scipy.optimize import minimize

from ._validation import check_bounds, check_positive, check_X, check_y
from .kernels import _se_ard, scaled_sqdist
from .linalg import (
    JITTER_LADDER,
    CholeskyError,
    GrowingCholesky,
    cho_solve_lower,
    cholesky_delete,
    cholesky_insert,
    cholesky_inverse,
    jittered_cholesky,
    matmul,
)
from .uncertain import expected_mean_and_gradient, predict_uncertain_multi

_LOG_2PI = math.log(2.0 * math.pi)

#: Default hyperparameter bounds, in units of the data's order of magnitude (GaussianProcess).
DEFAULT_LENGTHSCALE_BOUNDS = (1e-2, 1e3)
DEFAULT_SIGNAL_STD_BOUNDS = (1e-3, 1e3)
DEFAULT_NOISE_STD_BOUNDS = (1e-4, 1e2)
#: A fitted log hyperparameter this close to a log bound counts as on it.
AT_BOUND_TOL = 1e-5


class NotFittedError(RuntimeError):
    """The GP has no training data yet (call fit or set_data first)."""


class HyperparameterBoundWarning(UserWarning):
    """GaussianProcess.fit found an optimum with a hyperparameter on a bound of its range."""


def order_of_magnitude(s) -> np.ndarray:
    """10^round(log10 s) per entry (1 where s <= 0): the data unit of the default bounds."""
    s = np.asarray(s, dtype=float)
    return 10.0 ** np.round(np.log10(np.where(s > 0, s, 1.0)))


class GaussianProcess:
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
    data-scaled defaults, given bounds being constraints the caller chose.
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
        self._Kinv = None

    # ------------------------------------------------------------------ hyperparameters
    def set_hyperparameters(self, lengthscales, signal_std: float, noise_std: float) -> None:
        """Set ell (scalar or (D,)), sf, sn; used by fit(optimize=False), set_data, or as the
        first optimiser start. Refactorises if the GP already holds data."""
        d = self.X_train_.shape[1] if hasattr(self, "X_train_") else None
        ell = check_positive("lengthscales", lengthscales, d)
        self.lengthscales_ = ell.copy()
        self.signal_std_ = float(check_positive("signal_std", signal_std, 1)[0])
        self.noise_std_ = float(check_positive("noise_std", noise_std, 1)[0])
        self._hyper_set = True
        if hasattr(self, "X_train_"):
            self.set_data(self.X_train_, self.y_train_)

    @property
    def log_theta_(self) -> np.ndarray:
        """Current log([ell..., sf, sn])."""
        return np.log(np.concatenate([self.lengthscales_, [self.signal_std_, self.noise_std_]]))

    def _log_bounds(self, X: np.ndarray, y: np.ndarray) -> list[tuple[float, float]]:
        """The optimiser's bounds on log_theta (D + 2 pairs) for data X, y; stores them as
        lengthscale_bounds_ (D, 2), signal_std_bounds_ and noise_std_bounds_."""
        if self.lengthscale_bounds is None:
            unit = order_of_magnitude(X.std(axis=0))
            ell = [(DEFAULT_LENGTHSCALE_BOUNDS[0] * u, DEFAULT_LENGTHSCALE_BOUNDS[1] * u)
                   for u in unit.tolist()]
        else:
            ell = [self.lengthscale_bounds] * X.shape[1]
        y_unit = float(order_of_magnitude(math.sqrt(float(np.mean(y * y)))))
        sf = self.signal_std_bounds or tuple(b * y_unit for b in DEFAULT_SIGNAL_STD_BOUNDS)
        sn = self.noise_std_bounds or tuple(b * y_unit for b in DEFAULT_NOISE_STD_BOUNDS)
        self.lengthscale_bounds_ = np.array(ell)
        self.signal_std_bounds_, self.noise_std_bounds_ = sf, sn
        return [(math.log(lo), math.log(hi)) for lo, hi in [*ell, sf, sn]]

    def _warn_at_bounds(self, log_theta: np.ndarray, bounds: list[tuple[float, float]]) -> None:
        """HyperparameterBoundWarning naming the hyperparameters of log_theta on a bound
        (of those warn_at_bounds asks about)."""
        d = log_theta.shape[0] - 2
        names = [f"lengthscales[{j}]" for j in range(d)] + ["signal_std", "noise_std"]
        given = [self.lengthscale_bounds] * d + [self.signal_std_bounds, self.noise_std_bounds]
        found = []
        for name, g, value, (lo, hi) in zip(names, given, log_theta, bounds, strict=True):
            if not (self.warn_at_bounds or (self.warn_at_bounds is None and g is None)):
                continue
            for side, bound in (("lower", lo), ("upper", hi)):
                if abs(value - bound) <= AT_BOUND_TOL:
                    found.append(f"{name} = {math.exp(value):.3g} at its {side} bound")
        if found:
            warnings.warn(
                "GaussianProcess.fit: the optimum has " + ", ".join(found) + " (the data do "
                "not determine it inside the range, e.g. an irrelevant input or noiseless "
                "targets, or the bounds do not suit the data's scale)",
                HyperparameterBoundWarning,
                stacklevel=4,  # the caller of fit
            )

    def relevance(self) -> np.ndarray:
        """ARD relevance 1 / lengthscales_ (D,)."""
        self._check_hyper()
        return 1.0 / self.lengthscales_

    # ------------------------------------------------------------------ fitting
    def fit(self, X, y) -> GaussianProcess:
        """Learn from X (N, D) and y (N,): maximise the log marginal likelihood (if optimize)
        and factorise K. Returns self."""
        X = check_X("X", X)
        y = check_y("y", y, X.shape[0])
        if self.optimize:
            self._optimize(X, y)
        elif not self._hyper_set:
            raise NotFittedError(
                "optimize=False needs hyperparameters: call set_hyperparameters first"
            )
        self._factorize(X, y)
        return self

    def set_data(self, X, y) -> GaussianProcess:
        """Factorise K for X (N, D), y (N,) with the current hyperparameters (no optimisation)."""
        X = check_X("X", X)
        y = check_y("y", y, X.shape[0])
        if not self._hyper_set:
            raise NotFittedError("set_data needs hyperparameters: call set_hyperparameters first")
        self._factorize(X, y)
        return self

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

    def _factorize(self, X: np.ndarray, y: np.ndarray) -> None:
        ell, sf, sn = self._hyper_for(X.shape[1])
        K = _se_ard(X, X, ell, sf)
        K[np.diag_indices_from(K)] += sn * sn
        L, jitter = jittered_cholesky(K, "K(X, X) + noise")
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
            - 0.5 * n * _LOG_2PI
        )
        self._Kinv = None

    def _initial_log_theta(self, X: np.ndarray, y: np.ndarray) -> np.ndarray:
        std = X.std(axis=0)
        ell = np.where(std > 0, std, 1.0)
        rms = float(np.sqrt(np.mean(y * y)))
        sf = rms if rms > 0 else 1.0
        return np.log(np.concatenate([ell, [sf, 0.1 * sf]]))

    def _optimize(self, X: np.ndarray, y: np.ndarray) -> None:
        n, d = X.shape
        bounds = self._log_bounds(X, y)
        lo = np.array([b[0] for b in bounds])
        hi = np.array([b[1] for b in bounds])
        base = self._initial_log_theta(X, y)
        if self._hyper_set:
            ell, sf, sn = self._hyper_for(d)
            first = np.log(np.concatenate([ell, [sf, sn]]))
        else:
            first = base
        rng = np.random.default_rng(self.seed)
        starts = [first]
        for _ in range(self.n_restarts):
            offset = np.concatenate(
                [
                    rng.uniform(-1.0, 2.3, d),  # lengthscale 0.37 .. 10 x column std
                    rng.uniform(-1.0, 1.0, 1),  # sf 0.37 .. 2.7 x RMS(y)
                    rng.uniform(math.log(1e-3), math.log(0.5), 1) - math.log(0.1),  # sn
                ]
            )
            starts.append(base + offset)
        objective = _NegLogMarginalLikelihood(X, y)
        runs = []
        for x0 in starts:
            x0 = np.clip(x0, lo, hi)
            res = minimize(
                objective,
                x0,
                jac=True,
                method="L-BFGS-B",
                bounds=bounds,
                options={"maxiter": self.max_iter},
            )
            runs.append(
                {
                    "initial_log_theta": x0,
                    "log_theta": np.asarray(res.x, dtype=float),
                    "log_marginal_likelihood": float(-res.fun),
                    "n_iterations": int(res.nit),
                    "converged": bool(res.success),
                }
            )
        best = max(runs, key=lambda r: r["log_marginal_likelihood"])
        if not np.isfinite(best["log_marginal_likelihood"]) or best[
            "log_marginal_likelihood"
        ] <= -_NegLogMarginalLikelihood.FAIL:
            raise CholeskyError("every optimiser run failed to factorise K")
        self.optimizer_runs_ = runs
        theta = np.exp(best["log_theta"])
        self.lengthscales_ = theta[:d].copy()
        self.signal_std_ = float(theta[d])
        self.noise_std_ = float(theta[d + 1])
        self._hyper_set = True
        self._warn_at_bounds(best["log_theta"], bounds)

    def log_marginal_likelihood(self, log_theta=None, eval_gradient: bool = False):
        """log p(y | X, theta) on the training data; log_theta = log([ell..., sf, sn]).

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
        objective = _NegLogMarginalLikelihood(self.X_train_, self.y_train_)
        value, grad = objective.evaluate(log_theta, eval_gradient)
        return (value, grad) if eval_gradient else value

    # ------------------------------------------------------------------ prediction
    def _cross(self, Xs: np.ndarray) -> np.ndarray:
        return _se_ard(Xs, self.X_train_, self.lengthscales_, self.signal_std_)

    def predict(
        self, Xs, return_std: bool = False, return_cov: bool = False, include_noise: bool = False
    ):
        """Posterior mean (M,) at Xs (M, D); with return_std also the std (M,), with return_cov
        the covariance (M, M). Latent f unless include_noise (scikit-learn with a WhiteKernel
        includes the noise)."""
        self._check_fitted()
        if return_std and return_cov:
            raise ValueError("at most one of return_std and return_cov may be True")
        Xs = check_X("Xs", Xs, self.X_train_.shape[1])
        Ks = self._cross(Xs)
        mean = Ks @ self.alpha_
        if not (return_std or return_cov):
            return mean
        V = self._chol.solve(Ks.T)
        noise = self.noise_std_**2 if include_noise else 0.0
        if return_std:
            var = self.signal_std_**2 + noise - np.einsum("ij,ij->j", V, V)
            return mean, np.sqrt(np.maximum(var, 0.0))
        cov = _se_ard(Xs, Xs, self.lengthscales_, self.signal_std_) - matmul(V.T, V)
        cov[np.diag_indices_from(cov)] += noise
        return mean, cov

    def predict_with_gradients(self, Xs, include_noise: bool = False):
        """Mean (M,), std (M,), dmean/dx (M, D), dstd/dx (M, D) at Xs (M, D).

        dstd/dx is 0 where std is 0 (a noiseless training point)."""
        self._check_fitted()
        X = self.X_train_
        Xs = check_X("Xs", Xs, X.shape[1])
        center = X.mean(axis=0)
        Xc, Xsc = X - center, Xs - center
        ell2 = self.lengthscales_**2
        Ks = self._cross(Xs)
        Ka = Ks @ self.alpha_
        mean = Ka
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
        return mean, std, dmean, dstd

    def _kinv(self) -> np.ndarray:
        """Cached K^-1 (N, N), recomputed after any data change."""
        self._check_fitted()
        if self._Kinv is None:
            self._Kinv = cholesky_inverse(self.L_)
        return self._Kinv

    def predict_uncertain(self, mu, S, include_noise: bool = False) -> tuple[float, float]:
        """Exact mean and variance of f(x) for x ~ N(mu, S) (S may be singular)."""
        mean, cov, _ = predict_uncertain_multi([self], mu, S, include_noise=include_noise)
        return float(mean[0]), float(cov[0, 0])

    def expected_mean_and_gradient(self, mu, S) -> tuple[float, np.ndarray]:
        """E[m(x)] for x ~ N(mu, S) and its gradient with respect to mu (D,)."""
        return expected_mean_and_gradient(self, mu, S)

    # ------------------------------------------------------------------ incremental data
    def _noise_diag(self) -> float:
        return self.noise_std_**2 + self.jitter_

    def _min_pivot2(self) -> float:
        """Smallest squared pivot an O(N^2) update may create: the first jitter rung times the
        diagonal. Below it the update falls back to a full factorisation with the ladder, so
        incremental results stay equal to a full refit."""
        return JITTER_LADDER[1] * (self.signal_std_**2 + self.noise_std_**2)

    def add_points(self, X_new, y_new) -> GaussianProcess:
        """Append points, keep hyperparameters; O(N^2 M): the factor is extended in place
        (GrowingCholesky) and alpha_ takes one triangular solve (L^-1 y is extended)."""
        self._check_fitted()
        X_new = check_X("X_new", X_new, self.X_train_.shape[1])
        y_new = check_y("y_new", y_new, X_new.shape[0], "X_new")
        B = self._cross(X_new).T
        C = _se_ard(X_new, X_new, self.lengthscales_, self.signal_std_)
        C[np.diag_indices_from(C)] += self._noise_diag()
        X = np.vstack([self.X_train_, X_new])
        y = np.concatenate([self.y_train_, y_new])
        try:
            L21, L22 = self._chol.append(B, C, self._min_pivot2())
        except CholeskyError:
            self._factorize(X, y)
            return self
        z_new = solve_triangular(L22, y_new - L21 @ self._z, lower=True, check_finite=False)
        self.X_train_, self.y_train_ = X, y
        self._update_alpha(np.concatenate([self._z, z_new]))
        return self

    def update_targets(self, y_new_all) -> GaussianProcess:
        """Replace all targets (N,); O(N^2) triangular solves, no refactorisation."""
        self._check_fitted()
        self.y_train_ = check_y("y_new_all", y_new_all, self.X_train_.shape[0], "X_train_")
        self._update_alpha()
        return self

    def update_target(self, i: int, value: float) -> GaussianProcess:
        """Replace target i; O(N^2)."""
        self._check_fitted()
        i = self._check_index(i)
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"value for target {i} is not finite: {value!r}")
        self.y_train_ = self.y_train_.copy()
        self.y_train_[i] = value
        self._update_alpha()
        return self

    def _check_index(self, i: int) -> int:
        n = self.X_train_.shape[0]
        if int(i) != i or not -n <= i < n:
            raise ValueError(f"index {i!r} out of range for {n} training points")
        return int(i) % n

    def remove_point(self, i: int) -> GaussianProcess:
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

    def replace_point(self, i: int, x, y: float) -> GaussianProcess:
        """Replace training point i by (x (D,), y) at the same index; O(N^2)."""
        self._check_fitted()
        i = self._check_index(i)
        x = check_X("x", np.atleast_2d(np.asarray(x, dtype=float)), self.X_train_.shape[1])
        if x.shape[0] != 1:
            raise ValueError(f"x must be a single point of shape (D,), got {x.shape}")
        y = float(y)
        if not math.isfinite(y):
            raise ValueError(f"y for point {i} is not finite: {y!r}")
        X = self.X_train_.copy()
        X[i] = x[0]
        yv = self.y_train_.copy()
        yv[i] = y
        if self.X_train_.shape[0] == 1:
            self._factorize(X, yv)
            return self
        try:
            L = cholesky_delete(self.L_, i)
            rest = np.delete(self.X_train_, i, axis=0)
            b = _se_ard(x, rest, self.lengthscales_, self.signal_std_)[0]
            c = self.signal_std_**2 + self._noise_diag()
            L = cholesky_insert(L, i, b, c, self._min_pivot2())
        except CholeskyError:
            self._factorize(X, yv)
            return self
        self.X_train_, self.y_train_ = X, yv
        self._set_factor(L)
        self._update_alpha()
        return self


def _optional_bounds(name: str, bounds) -> tuple[float, float] | None:
    return None if bounds is None else check_bounds(name, bounds)


class _NegLogMarginalLikelihood:
    """-log p(y | X, theta) and its gradient in log_theta, for L-BFGS-B.

    The lengthscale gradient 1/2 tr(W dK/dlog ell_d), W = alpha alpha^T - K^-1, is contracted
    as (r . x_d^2 - x_d^T M x_d) / ell_d^2 with M = W o K_f, r = M 1: O(N^2 D), no N x N x D
    tensor. Inputs are centred once.
    """

    FAIL = 1e25

    def __init__(self, X: np.ndarray, y: np.ndarray) -> None:
        self.Xc = X - X.mean(axis=0)
        self.Xc2 = self.Xc**2
        self.y = y
        self.n, self.d = X.shape

    def evaluate(self, log_theta: np.ndarray, eval_gradient: bool = True):
        d = self.d
        theta = np.exp(log_theta)
        ell, sf, sn = theta[:d], theta[d], theta[d + 1]
        Kf = scaled_sqdist(self.Xc / ell, self.Xc / ell)
        Kf *= -0.5
        np.exp(Kf, out=Kf)
        Kf *= sf * sf
        K = Kf.copy()
        K[np.diag_indices_from(K)] += sn * sn
        L, _ = jittered_cholesky(K, "K(X, X) + noise")
        del K
        alpha = cho_solve_lower(L, self.y)
        lml = -0.5 * self.y @ alpha - np.sum(np.log(np.diag(L))) - 0.5 * self.n * _LOG_2PI
        if not eval_gradient:
            return float(lml), None
        W = cholesky_inverse(L)
        W *= -1.0
        W += np.outer(alpha, alpha)
        trace_w = float(np.trace(W))
        W *= Kf  # M = W o K_f
        r = W.sum(axis=1)
        g_ell = (r @ self.Xc2 - np.einsum("ij,ij->j", self.Xc, matmul(W, self.Xc))) / ell**2
        grad = np.concatenate([g_ell, [r.sum(), sn * sn * trace_w]])
        return float(lml), grad

    def __call__(self, log_theta: np.ndarray):
        try:
            lml, grad = self.evaluate(log_theta, True)
        except CholeskyError:
            return self.FAIL, np.zeros_like(log_theta)
        if not (np.isfinite(lml) and np.all(np.isfinite(grad))):
            return self.FAIL, np.zeros_like(log_theta)
        return -lml, -grad
