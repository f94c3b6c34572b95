"""Exact moments of GP predictions at a Gaussian input x ~ N(mu, S) (SE-ARD kernel).

Girard et al. 2003 / Kuss & Rasmussen for one GP, Deisenroth's PILCO (exact moment matching)
for several GPs sharing the training inputs. S may be singular, e.g. diag(S_state, 0) for a
deterministic action block: only S + Lambda and I + S Lambda^-1 are inverted.
The D x D algebra and the products here use NumPy only (no SciPy calls between them), see
linalg.matmul for why the two BLAS pools should not alternate.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ._validation import check_mu_S

if TYPE_CHECKING:  # pragma: no cover
    from .gaussian_process import GaussianProcess


def _check_gps(gps: Sequence[GaussianProcess]) -> np.ndarray:
    if len(gps) == 0:
        raise ValueError("gps must contain at least one GaussianProcess")
    for gp in gps:
        gp._check_fitted()
    X = gps[0].X_train_
    for e, gp in enumerate(gps[1:], start=1):
        if gp.X_train_.shape != X.shape or not np.array_equal(gp.X_train_, X):
            raise ValueError(f"gps[{e}].X_train_ differs from gps[0].X_train_ (must be shared)")
    return X


def _mean_terms(gp: GaussianProcess, inp: np.ndarray, S: np.ndarray):
    """q (N,) with E[k(x, x_i)] = q_i and t = (x_i - mu)^T (S + Lambda)^-1 rows (N, D)."""
    ell2 = gp.lengthscales_**2
    B = S + np.diag(ell2)
    t = inp @ np.linalg.inv(B)  # D x D inverse, then one small product
    il = 1.0 / gp.lengthscales_
    _, logdet = np.linalg.slogdet(np.eye(S.shape[0]) + il[:, None] * S * il[None, :])
    q = gp.signal_std_**2 * np.exp(-0.5 * logdet - 0.5 * np.einsum("ij,ij->i", inp, t))
    return q, t


def expected_mean_and_gradient(gp: GaussianProcess, mu, S) -> tuple[float, np.ndarray]:
    """E[m(x)] for x ~ N(mu, S) and d E[m(x)] / d mu (D,), O(N D^2)."""
    gp._check_fitted()
    mu, S = check_mu_S(mu, S, gp.X_train_.shape[1])
    inp = gp.X_train_ - mu
    q, t = _mean_terms(gp, inp, S)
    bq = gp.alpha_ * q
    return float(bq.sum()), t.T @ bq


def predict_uncertain_multi(
    gps: Sequence[GaussianProcess], mu, S, include_noise: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Moments of f(x) = [f_1(x), ..., f_E(x)] for x ~ N(mu, S), GPs sharing X_train_.

    Returns mean (E,), cov (E, E) and cross_cov (D, E) = cov[x, f(x)] (the input-output
    covariance itself; PILCO's V is S^-1 times it). Variances are of the latent f_e; with
    include_noise the noise variance of each GP is added to the diagonal.
    """
    X = _check_gps(gps)
    n, d = X.shape
    mu, S = check_mu_S(mu, S, d)
    E = len(gps)
    inp = X - mu
    mean = np.empty(E)
    cross = np.empty((d, E))
    logk = []
    for a, gp in enumerate(gps):
        q, t = _mean_terms(gp, inp, S)
        bq = gp.alpha_ * q
        mean[a] = bq.sum()
        cross[:, a] = S @ (t.T @ bq)
        logk.append(2.0 * np.log(gp.signal_std_) - 0.5 * np.sum(inp**2 / gp.lengthscales_**2, 1))
    cov = np.empty((E, E))
    eye = np.eye(d)
    for a in range(E):
        ga = gps[a]
        ia = 1.0 / ga.lengthscales_**2
        za = inp * ia
        for b in range(a + 1):
            gb = gps[b]
            ib = 1.0 / gb.lengthscales_**2
            zb = inp * ib
            s = np.sqrt(ia + ib)
            # R = S diag(ia + ib) + I; its determinant from the symmetric form.
            _, logdet_r = np.linalg.slogdet(eye + s[:, None] * S * s[None, :])
            R = S * (ia + ib)[None, :] + eye
            T = np.linalg.solve(R, S)
            T = 0.25 * (T + T.T)  # R^-1 S / 2, symmetrised
            zaT = za @ T
            maha = (
                np.einsum("ij,ij->i", zaT, za)[:, None]
                + np.einsum("ij,ij->i", zb @ T, zb)[None, :]
                + 2.0 * (zaT @ zb.T)
            )
            Q = np.exp(logk[a][:, None] + logk[b][None, :] + maha - 0.5 * logdet_r)
            c = ga.alpha_ @ Q @ gb.alpha_ - mean[a] * mean[b]
            if a == b:
                c += ga.signal_std_**2 - np.sum(ga._kinv() * Q)
                if include_noise:
                    c += ga.noise_std_**2
            cov[a, b] = cov[b, a] = c
    return mean, cov, cross
