"""A sparse SE-ARD GP: Titsias' variational approximation (VFE) with M inducing inputs.

fit(X, y) chooses inducing inputs among the training inputs (k-means++ in the kernel's
metric, inducing.py, seeded), learns the hyperparameters by maximising the collapsed bound
(sparse_bound.py) on a seeded subset of `fit_points` rows with `fit_inducing` inducing
inputs, then chooses the `inducing_points` inducing inputs again with the learned
lengthscales and conditions on every row: O(N M^2) time, O(N M) memory, nothing N x N.
What a prediction needs afterwards is M x M (the inducing inputs Z, beta, W), so a saved
GP is rebuilt without its data (set_posterior). Predictions are those of an exact GP with Z
in place of the data and beta, W in place of alpha, (K + sn^2 I)^-1; with Z = X they are
the exact GP's. The posterior() is a gp.Posterior, so the uncertain-input moments
(uncertain.py) apply unchanged.

The first optimiser run starts from the hyperparameters given to set_hyperparameters if
any, else from COLD_START: long lengthscales (3 x each input column's std), sf = RMS(y),
sn = RMS(y) / 2. From the exact GP's data-scaled start (lengthscales = 1 x std, sn =
sf / 10) the bound's trace term drove every fit on collected transitions to the white-noise
optimum (sf at its lower bound, lengthscales at their upper bound); from COLD_START none
(docs/decisions.md, 2026-12-24). Coordinates as in GaussianProcess: data units in and out.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from ._validation import check_positive, check_X, check_y
from .coordinates import Coordinates
from .gaussian_process import NotFittedError, _optional_bounds
from .inducing import kmeanspp_inducing
from .kernels import _se_ard
from .likelihood import data_bounds, optimiser_starts, warn_at_bounds
from .linalg import CholeskyError, matmul
from .posterior import Posterior
from .sparse_bound import VariationalBound
from .uncertain import expected_mean_and_gradient, predict_uncertain_multi

#: The first optimiser start without given hyperparameters: lengthscales and sn in units of
#: each input column's std and of RMS(y) (sf = RMS(y)).
COLD_START = (3.0, 0.5)
#: L-BFGS-B's relative tolerance on the bound's change per iteration (scipy's ftol).
FTOL = 1e-6


class SparseGaussianProcess:
    """VFE regression y = f(x) + eps, f ~ GP(0, SE-ARD), eps ~ N(0, sn^2) (module docstring).

    inducing_points: M of the posterior; fit_points, fit_inducing: the rows and the inducing
    inputs of the hyperparameters' fit (None: M / 2); n_restarts random starts besides the
    first run (the run with the highest bound is kept). Bounds as in GaussianProcess.
    """

    #: What posterior_arrays holds and set_posterior takes (besides the hyperparameters).
    POSTERIOR_ARRAYS = ("inducing_inputs", "beta", "precision", "jitter")

    def __init__(
        self,
        inducing_points: int = 512,
        fit_points: int = 2000,
        fit_inducing: int | None = None,
        n_restarts: int = 0,
        seed: int | None = 0,
        lengthscale_bounds: tuple[float, float] | None = None,
        signal_std_bounds: tuple[float, float] | None = None,
        noise_std_bounds: tuple[float, float] | None = None,
        optimize: bool = True,
        max_iter: int = 200,
        warn_at_bounds: bool | None = None,
    ) -> None:
        if fit_inducing is None:
            fit_inducing = max(1, inducing_points // 2)
        for name, v, low in (("inducing_points", inducing_points, 1),
                             ("fit_points", fit_points, 2), ("fit_inducing", fit_inducing, 1),
                             ("n_restarts", n_restarts, 0), ("max_iter", max_iter, 1)):
            if int(v) != v or v < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
        self.inducing_points, self.fit_points = int(inducing_points), int(fit_points)
        self.fit_inducing, self.n_restarts = int(fit_inducing), int(n_restarts)
        self.seed = seed
        self.lengthscale_bounds = _optional_bounds("lengthscale_bounds", lengthscale_bounds)
        self.signal_std_bounds = _optional_bounds("signal_std_bounds", signal_std_bounds)
        self.noise_std_bounds = _optional_bounds("noise_std_bounds", noise_std_bounds)
        self.optimize, self.max_iter = bool(optimize), int(max_iter)
        self.warn_at_bounds = None if warn_at_bounds is None else bool(warn_at_bounds)
        self._hyper_set = False
        self.coordinates_ = Coordinates()
        self._posterior: Posterior | None = None

    # ------------------------------------------------------------------ hyperparameters
    def set_hyperparameters(self, lengthscales, signal_std: float, noise_std: float) -> None:
        """ell (scalar or (D,)), sf, sn in the GP's coordinates: fit(optimize=False)'s, or the
        first optimiser start."""
        d = self.inducing_inputs_.shape[1] if hasattr(self, "inducing_inputs_") else None
        self.lengthscales_ = check_positive("lengthscales", lengthscales, d).copy()
        self.signal_std_ = float(check_positive("signal_std", signal_std, 1)[0])
        self.noise_std_ = float(check_positive("noise_std", noise_std, 1)[0])
        self._hyper_set = True

    @property
    def log_theta_(self) -> np.ndarray:
        """Current log([ell..., sf, sn])."""
        return np.log(np.concatenate([self.lengthscales_, [self.signal_std_, self.noise_std_]]))

    def relevance(self) -> np.ndarray:
        """ARD relevance 1 / lengthscales_ (D,), per unit of the GP's input coordinates."""
        self._check_hyper()
        return 1.0 / self.lengthscales_

    def _check_hyper(self) -> None:
        if not self._hyper_set:
            raise NotFittedError("SparseGaussianProcess has no hyperparameters: call fit first")

    def _check_fitted(self) -> None:
        if not hasattr(self, "beta_"):
            raise NotFittedError("SparseGaussianProcess is not fitted: call fit(X, y) first")

    # ------------------------------------------------------------------ fitting
    def fit(self, X, y, coordinates: Coordinates | None = None, inducing=None
            ) -> SparseGaussianProcess:
        """Learn from X (N, D), y (N,) (data units; module docstring); `inducing` (M, D), data
        units: the posterior's inducing inputs instead of the chosen ones. Returns self."""
        X = check_X("X", X)
        y = check_y("y", y, X.shape[0])
        c = coordinates or Coordinates()
        c.check_input_dim(X.shape[1])
        Z, t = c.to_inputs(X), c.to_targets(y)
        if self.optimize:
            self._optimize(Z, t)
        elif not self._hyper_set:
            raise NotFittedError("optimize=False needs hyperparameters: call "
                                 "set_hyperparameters first")
        ell = self._full_lengthscales(Z.shape[1])
        if inducing is None:
            U = Z[kmeanspp_inducing(Z, self.inducing_points, ell, self._seed(1))]
        else:
            U = c.to_inputs(check_X("inducing", inducing, X.shape[1]))
        terms = VariationalBound(Z, t, U).evaluate(self.log_theta_, eval_gradient=False)
        self.coordinates_ = c
        self._set(U, terms.beta, terms.precision, terms.jitter)
        self.bound_ = terms.bound
        self.n_train_ = Z.shape[0]
        return self

    def _seed(self, k: int) -> int | None:
        return None if self.seed is None else int(self.seed) + 104729 * k

    def _full_lengthscales(self, d: int) -> np.ndarray:
        ell = self.lengthscales_
        if ell.shape[0] == 1 and d > 1:
            self.lengthscales_ = ell = np.full(d, ell[0])
        if ell.shape[0] != d:
            raise ValueError(f"lengthscales has {ell.shape[0]} entries but X has {d} columns")
        return ell

    def _optimize(self, Z: np.ndarray, t: np.ndarray) -> None:
        """The hyperparameters maximising the bound on a seeded subset of the rows."""
        n, d = Z.shape
        rng = np.random.default_rng(self._seed(0))
        if n > self.fit_points:
            rows = np.sort(rng.choice(n, size=self.fit_points, replace=False))
            Z, t = Z[rows], t[rows]
        ell_b, sf_b, sn_b = data_bounds(Z, t, self.lengthscale_bounds, self.signal_std_bounds,
                                        self.noise_std_bounds)
        bounds = [(math.log(lo), math.log(hi)) for lo, hi in [*ell_b, sf_b, sn_b]]
        base = _cold_start(Z, t)
        first = np.log(np.concatenate([self._full_lengthscales(d), [self.signal_std_,
                                       self.noise_std_]])) if self._hyper_set else base
        lo, hi = np.array(bounds).T
        runs = []
        for k, x0 in enumerate(optimiser_starts(first, base, self.n_restarts, self._seed(2))):
            x0 = np.clip(x0, lo, hi)
            U = Z[kmeanspp_inducing(Z, self.fit_inducing, np.exp(x0[:d]), self._seed(3 + k))]
            res = minimize(VariationalBound(Z, t, U), x0, jac=True, method="L-BFGS-B",
                           bounds=bounds, options={"maxiter": self.max_iter, "ftol": FTOL})
            runs.append({"initial_log_theta": x0, "log_theta": np.asarray(res.x, dtype=float),
                         "bound": float(-res.fun), "n_iterations": int(res.nit),
                         "converged": bool(res.success)})
        best = max(runs, key=lambda r: r["bound"])
        if not best["bound"] > -VariationalBound.FAIL:
            raise CholeskyError("every optimiser run failed to factorise K(Z, Z)")
        self.optimizer_runs_ = runs
        theta = np.exp(best["log_theta"])
        self.lengthscales_ = theta[:d].copy()
        self.signal_std_, self.noise_std_ = float(theta[d]), float(theta[d + 1])
        self._hyper_set = True
        given = [self.lengthscale_bounds] * d + [self.signal_std_bounds, self.noise_std_bounds]
        warn_at_bounds(best["log_theta"], bounds, given, self.warn_at_bounds)

    def _set(self, U: np.ndarray, beta: np.ndarray, precision: np.ndarray, jitter: float) -> None:
        self.inducing_inputs_ = U
        self.beta_ = beta
        self.precision_ = precision
        self.jitter_ = float(jitter)
        self._posterior = None

    def posterior_arrays(self) -> dict[str, np.ndarray]:
        """The fitted posterior's arrays (POSTERIOR_ARRAYS, the GP's coordinates)."""
        self._check_fitted()
        return {"inducing_inputs": self.inducing_inputs_, "beta": self.beta_,
                "precision": self.precision_, "jitter": np.array(self.jitter_)}

    def set_posterior(self, inducing_inputs, beta, precision, lengthscales, signal_std: float,
                      noise_std: float, coordinates: Coordinates | None = None,
                      jitter: float = 0.0) -> SparseGaussianProcess:
        """A fitted GP from its saved posterior (the GP's coordinates: Z (M, D), beta (M,),
        W (M, M), the hyperparameters), no data and no factorisation; ValueError naming a
        bad array."""
        U = check_X("inducing_inputs", inducing_inputs)
        m, d = U.shape
        beta = check_y("beta", beta, m, "inducing_inputs")
        W = np.asarray(precision, dtype=float)
        if W.shape != (m, m) or not np.all(np.isfinite(W)):
            raise ValueError(f"precision must be a finite ({m}, {m}) matrix, got {W.shape}")
        if not np.allclose(W, W.T, rtol=1e-12, atol=1e-12 * max(1.0, float(np.abs(W).max()))):
            raise ValueError("precision must be symmetric")
        self.set_hyperparameters(check_positive("lengthscales", lengthscales, d),
                                 signal_std, noise_std)
        self.coordinates_ = coordinates or Coordinates()
        self.coordinates_.check_input_dim(d)
        jitter = float(np.asarray(jitter, dtype=float))
        if not (math.isfinite(jitter) and jitter >= 0.0):
            raise ValueError(f"jitter must be finite and >= 0, got {jitter!r}")
        self._set(U, beta, W, jitter)
        return self

    # ------------------------------------------------------------------ prediction
    def predict(self, Xs, return_std: bool = False, return_cov: bool = False,
                include_noise: bool = False):
        """Posterior mean (M,) at Xs (M, D); with return_std the std, with return_cov the
        covariance; latent f unless include_noise (as GaussianProcess.predict)."""
        self._check_fitted()
        if return_std and return_cov:
            raise ValueError("at most one of return_std and return_cov may be True")
        c = self.coordinates_
        Zs = c.to_inputs(check_X("Xs", Xs, self.inducing_inputs_.shape[1]))
        Ks = _se_ard(Zs, self.inducing_inputs_, self.lengthscales_, self.signal_std_)
        mean = c.from_targets(Ks @ self.beta_)
        if not (return_std or return_cov):
            return mean
        KW = matmul(Ks, self.precision_)
        noise = self.noise_std_**2 if include_noise else 0.0
        if return_std:
            var = self.signal_std_**2 + noise - np.einsum("ij,ij->i", KW, Ks)
            return mean, c.target_spread(np.sqrt(np.maximum(var, 0.0)))
        cov = _se_ard(Zs, Zs, self.lengthscales_, self.signal_std_) - matmul(KW, Ks.T)
        cov[np.diag_indices_from(cov)] += noise
        return mean, c.target_spread(c.target_spread(cov))

    def posterior(self) -> Posterior:
        """The posterior, frozen, with the inducing inputs as its X, beta as its alpha and W
        as its precision (gp.Posterior); the same object until the GP changes."""
        self._check_fitted()
        if self._posterior is None:
            self._posterior = Posterior(
                self.inducing_inputs_, self.beta_, self.lengthscales_, self.signal_std_,
                self.noise_std_, 0.0, None, self.coordinates_, self.precision_,
            )
        return self._posterior

    def predict_uncertain(self, mu, S, include_noise: bool = False) -> tuple[float, float]:
        """Mean and variance of f(x) for x ~ N(mu, S) in closed form (uncertain.py)."""
        mean, cov, _ = predict_uncertain_multi([self.posterior()], mu, S, include_noise)
        return float(mean[0]), float(cov[0, 0])

    def expected_mean_and_gradient(self, mu, S) -> tuple[float, np.ndarray]:
        """E[m(x)] for x ~ N(mu, S) and its gradient with respect to mu (D,)."""
        return expected_mean_and_gradient(self.posterior(), mu, S)

    @property
    def prior_mean(self) -> float:
        """The prediction far from the data, in data units (the target offset, or 0)."""
        offset = self.coordinates_.y_offset
        return 0.0 if offset is None else offset

    def data_noise_std(self) -> float:
        """sn in data units."""
        self._check_hyper()
        return self.coordinates_.target_spread(self.noise_std_)


def _cold_start(Z: np.ndarray, t: np.ndarray) -> np.ndarray:
    """log([ell..., sf, sn]) of COLD_START for data Z, t in the GP's coordinates."""
    std = Z.std(axis=0)
    rms = float(np.sqrt(np.mean(t * t)))
    sf = rms if rms > 0 else 1.0
    ell = COLD_START[0] * np.where(std > 0, std, 1.0)
    return np.log(np.concatenate([ell, [sf, COLD_START[1] * sf]]))
