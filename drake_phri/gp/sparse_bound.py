"""Titsias' collapsed variational lower bound (VFE) of an SE-ARD GP with inducing inputs, its
analytic gradient in the log hyperparameters, and the sparse posterior it gives.

With Kuu = k(Z, Z) (+ jitter I), Kuf = k(Z, X), Q = Kfu Kuu^-1 Kuf and noise sn^2:
  F = log N(y | 0, Q + sn^2 I) - tr(Kff - Q) / (2 sn^2)  (Titsias 2009, eq. 9).
Computed as in GPflow's SGPR: Luu = chol(Kuu), V = Luu^-1 Kuf, A = V / sn,
B = I + A A^T = LB LB^T, c = LB^-1 A y / sn; O(N M^2), nothing N x N.

The posterior of the bound's optimal q(u) predicts like an exact GP with the inducing
inputs in place of the data: mean k(x, Z) beta, latent variance sf^2 - k(x, Z) W k(Z, x),
with beta = Sigma Kuf y / sn^2 and W = Kuu^-1 - Sigma, Sigma = (Kuu + Kuf Kfu / sn^2)^-1
(the exact GP's alpha and (K + sn^2 I)^-1, which they equal when Z = X).

Gradient: with alpha = (y - Kfu beta) / sn^2 = (Q + sn^2 I)^-1 y and u = Kuu^-1 Kuf alpha,
  dF/dKuf = u alpha^T + W Kuf / sn^2,  dF/dKuu = -(u u^T + Luu^-T (B - 2 I + B^-1) Luu^-1) / 2,
  dF/d(sn^2) = (alpha^T alpha - tr (Q + sn^2 I)^-1) / 2 + tr(Kff - Q) / (2 sn^4),
contracted with the SE kernel's derivatives as NegLogMarginalLikelihood does (O(N M D)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular

from .likelihood import LOG_2PI
from .linalg import (
    CholeskyError,
    _potrf,
    cholesky_inverse,
    jittered_cholesky,
    matmul,
    solve_lower,
)


def _kernel(A: np.ndarray, B: np.ndarray, sf: float) -> np.ndarray:
    """sf^2 exp(-|a - b|^2 / 2) for inputs already divided by the lengthscales."""
    d = matmul(A, B.T)
    d *= -2.0
    d += np.einsum("ij,ij->i", A, A)[:, None]
    d += np.einsum("ij,ij->i", B, B)[None, :]
    np.maximum(d, 0.0, out=d)
    d *= -0.5
    np.exp(d, out=d)
    d *= sf * sf
    return d


def _solve_upper(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """L^-T b for lower-triangular L."""
    return solve_triangular(L, b, lower=True, trans="T", check_finite=False)


@dataclass
class SparseTerms:
    """What one evaluation of the bound computes (the GP's coordinates)."""

    bound: float
    beta: np.ndarray  # (M,) the predictive weights
    precision: np.ndarray  # (M, M) W = Kuu^-1 - Sigma
    jitter: float  # added to Kuu's diagonal by the factorisation
    gradient: np.ndarray | None = None  # dF / dlog([ell..., sf, sn]) (D + 2,)


class VariationalBound:
    """F(log_theta) for fixed data X (N, D), y (N,) and inducing inputs Z (M, D), in the GP's
    coordinates; `__call__` is -F and its gradient for L-BFGS-B."""

    FAIL = 1e25

    def __init__(self, X: np.ndarray, y: np.ndarray, Z: np.ndarray) -> None:
        center = X.mean(axis=0)
        self.Xc, self.Zc = X - center, Z - center
        self.y = y
        self.yy = float(y @ y)
        self.n, self.d = X.shape
        self.m = Z.shape[0]

    def evaluate(self, log_theta: np.ndarray, eval_gradient: bool = True) -> SparseTerms:
        """The bound, the posterior's beta and W, and (eval_gradient) its gradient."""
        d, n, m = self.d, self.n, self.m
        theta = np.exp(log_theta)
        ell, sf, sn = theta[:d], float(theta[d]), float(theta[d + 1])
        sn2 = sn * sn
        Xs, Zs = self.Xc / ell, self.Zc / ell
        Kuf = _kernel(Zs, Xs, sf)
        Kuu = _kernel(Zs, Zs, sf)
        Luu, jitter = jittered_cholesky(Kuu, "K(Z, Z)")
        V = solve_lower(Luu, Kuf)
        B = matmul(V, V.T)
        trQ = float(np.trace(B))
        B /= sn2
        B[np.diag_indices_from(B)] += 1.0
        LB, info = _potrf(B)
        if info != 0 or not np.all(np.isfinite(LB)):
            raise CholeskyError("I + A A^T is not positive definite")
        c = solve_lower(LB, V @ self.y) / sn2
        bound = (-0.5 * n * LOG_2PI - n * math.log(sn) - float(np.sum(np.log(np.diag(LB))))
                 - 0.5 * self.yy / sn2 + 0.5 * float(c @ c) - 0.5 * (n * sf * sf - trQ) / sn2)
        beta = _solve_upper(Luu, _solve_upper(LB, c))
        Luu_inv = solve_lower(Luu, np.eye(m))
        Binv = cholesky_inverse(LB)
        W = matmul(Luu_inv.T, matmul(np.eye(m) - Binv, Luu_inv))
        W = 0.5 * (W + W.T)
        terms = SparseTerms(bound, beta, W, jitter)
        if not eval_gradient:
            return terms
        alpha = (self.y - Kuf.T @ beta) / sn2
        u = _solve_upper(Luu, solve_lower(Luu, Kuf @ alpha))
        E_uf = matmul(W, Kuf)
        E_uf /= sn2
        E_uf += np.outer(u, alpha)
        E_uf *= Kuf
        G_uu = B - 2.0 * np.eye(m) + Binv
        G_uu = matmul(Luu_inv.T, matmul(G_uu, Luu_inv))
        G_uu += np.outer(u, u)
        G_uu *= -0.5
        E_uu = G_uu * Kuu  # the kernel's part: the jitter does not depend on theta
        g_ell = _lengthscale_contraction(E_uf, Zs, Xs) + _lengthscale_contraction(E_uu, Zs, Zs)
        g_sf = 2.0 * float(E_uf.sum() + E_uu.sum()) - n * sf * sf / sn2
        tr_cinv = (n - m + float(np.trace(Binv))) / sn2
        dsn2 = 0.5 * (float(alpha @ alpha) - tr_cinv) + 0.5 * (n * sf * sf - trQ) / (sn2 * sn2)
        terms.gradient = np.concatenate([g_ell, [g_sf, 2.0 * sn2 * dsn2]])
        return terms

    def __call__(self, log_theta: np.ndarray):
        try:
            t = self.evaluate(log_theta, True)
        except CholeskyError:
            return self.FAIL, np.zeros_like(log_theta)
        if not (np.isfinite(t.bound) and np.all(np.isfinite(t.gradient))):
            return self.FAIL, np.zeros_like(log_theta)
        return -t.bound, -t.gradient


def _lengthscale_contraction(E: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """sum_ij E_ij (a_id - b_jd)^2 per column d (D,), for scaled inputs A (M, D), B (N, D)."""
    r, s = E.sum(axis=1), E.sum(axis=0)
    return r @ (A * A) + s @ (B * B) - 2.0 * np.einsum("id,id->d", A, matmul(E, B))
