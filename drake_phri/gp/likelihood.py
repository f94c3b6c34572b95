"""Hyperparameters by marginal likelihood: the objective, its bounds and the multi-start
L-BFGS-B runs that GaussianProcess.fit makes.

log_theta = log([ell_1, ..., ell_D, sf, sn]). The bounds left to the data scale with it:
the DEFAULT_*_BOUNDS times the order of magnitude (a power of ten) of each input column's
std for the lengthscales, of the RMS of y for sf and sn (GaussianProcess says why).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.optimize import minimize

from .kernels import scaled_sqdist
from .linalg import CholeskyError, cho_solve_lower, cholesky_inverse, jittered_cholesky, matmul

LOG_2PI = math.log(2.0 * math.pi)

#: Default hyperparameter bounds, in units of the data's order of magnitude (GaussianProcess).
DEFAULT_LENGTHSCALE_BOUNDS = (1e-2, 1e3)
DEFAULT_SIGNAL_STD_BOUNDS = (1e-3, 1e3)
DEFAULT_NOISE_STD_BOUNDS = (1e-4, 1e2)
#: A fitted log hyperparameter this close to a log bound counts as on it.
AT_BOUND_TOL = 1e-5


class HyperparameterBoundWarning(UserWarning):
    """GaussianProcess.fit found an optimum with a hyperparameter on a bound of its range."""


def order_of_magnitude(s) -> np.ndarray:
    """10^round(log10 s) per entry (1 where s <= 0): the data unit of the default bounds."""
    s = np.asarray(s, dtype=float)
    return 10.0 ** np.round(np.log10(np.where(s > 0, s, 1.0)))


def data_bounds(X: np.ndarray, y: np.ndarray, lengthscale_bounds, signal_std_bounds,
                noise_std_bounds) -> tuple[list, tuple, tuple]:
    """(lengthscale bounds per column (D pairs), sf bounds, sn bounds) for data X, y: the
    given ones, or (left at None) the defaults scaled to the data (module docstring)."""
    if lengthscale_bounds is None:
        unit = order_of_magnitude(X.std(axis=0))
        ell = [(DEFAULT_LENGTHSCALE_BOUNDS[0] * u, DEFAULT_LENGTHSCALE_BOUNDS[1] * u)
               for u in unit.tolist()]
    else:
        ell = [lengthscale_bounds] * X.shape[1]
    y_unit = float(order_of_magnitude(math.sqrt(float(np.mean(y * y)))))
    sf = signal_std_bounds or tuple(b * y_unit for b in DEFAULT_SIGNAL_STD_BOUNDS)
    sn = noise_std_bounds or tuple(b * y_unit for b in DEFAULT_NOISE_STD_BOUNDS)
    return ell, sf, sn


def warn_at_bounds(log_theta: np.ndarray, bounds: list[tuple[float, float]], given: list,
                   warn: bool | None) -> None:
    """HyperparameterBoundWarning naming the hyperparameters of log_theta on a bound: all of
    them with `warn`, those whose bounds were not given (None in `given`) with warn None.
    Called from GaussianProcess._optimize: the warning points at the caller of fit."""
    d = log_theta.shape[0] - 2
    names = [f"lengthscales[{j}]" for j in range(d)] + ["signal_std", "noise_std"]
    found = []
    for name, g, value, (lo, hi) in zip(names, given, log_theta, bounds, strict=True):
        if not (warn or (warn is None and g is None)):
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
            stacklevel=4,  # warn_at_bounds <- _optimize <- fit <- the caller of fit
        )


def initial_log_theta(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The data-scaled start: lengthscales = per-column std of X, sf = RMS of y, sn = sf / 10."""
    std = X.std(axis=0)
    ell = np.where(std > 0, std, 1.0)
    rms = float(np.sqrt(np.mean(y * y)))
    sf = rms if rms > 0 else 1.0
    return np.log(np.concatenate([ell, [sf, 0.1 * sf]]))


def optimiser_starts(first: np.ndarray, base: np.ndarray, n_restarts: int, seed) -> list:
    """`first`, then n_restarts random starts about the data-scaled `base` (seeded)."""
    d = base.shape[0] - 2
    rng = np.random.default_rng(seed)
    starts = [first]
    for _ in range(n_restarts):
        offset = np.concatenate(
            [
                rng.uniform(-1.0, 2.3, d),  # lengthscale 0.37 .. 10 x column std
                rng.uniform(-1.0, 1.0, 1),  # sf 0.37 .. 2.7 x RMS(y)
                rng.uniform(math.log(1e-3), math.log(0.5), 1) - math.log(0.1),  # sn
            ]
        )
        starts.append(base + offset)
    return starts


def maximise_likelihood(X: np.ndarray, y: np.ndarray, bounds: list[tuple[float, float]],
                        starts: list, max_iter: int) -> tuple[list[dict], dict]:
    """One L-BFGS-B run from each start (clipped to the bounds); returns (the runs, the one
    with the highest log marginal likelihood). CholeskyError when every run failed."""
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    objective = NegLogMarginalLikelihood(X, y)
    runs = []
    for x0 in starts:
        x0 = np.clip(x0, lo, hi)
        res = minimize(objective, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": max_iter})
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
    lml = best["log_marginal_likelihood"]
    if not np.isfinite(lml) or lml <= -NegLogMarginalLikelihood.FAIL:
        raise CholeskyError("every optimiser run failed to factorise K")
    return runs, best


class NegLogMarginalLikelihood:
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
        """(log p(y | X, theta), its gradient (D + 2,) or None)."""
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
        lml = -0.5 * self.y @ alpha - np.sum(np.log(np.diag(L))) - 0.5 * self.n * LOG_2PI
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
