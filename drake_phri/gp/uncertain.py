"""Exact moments of GP predictions at a Gaussian input x ~ N(mu, S) (SE-ARD kernel).

Girard et al. 2003 / Kuss & Rasmussen for one GP, Deisenroth's PILCO (exact moment matching)
for several GPs sharing the training inputs. S may be singular, e.g. diag(S_state, 0) for a
deterministic action block: only S + Lambda and I + S Lambda^-1 are inverted.
The functions take frozen posteriors (posterior.py) and data-unit mu and S, and compute in
the GPs' coordinates (their shared input map; each GP's own target map). A sparse GP's
posterior (its inducing inputs as X, beta as alpha, W as kinv) gives its moments by the
same formulas.
The D x D algebra and the products here use NumPy only (no SciPy calls between them), see
linalg.matmul for why the two BLAS pools should not alternate.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ._validation import check_mu_S
from .posterior import Posterior


def _check_shared(posteriors: Sequence[Posterior]) -> np.ndarray:
    if len(posteriors) == 0:
        raise ValueError("posteriors must contain at least one GP posterior")
    X = posteriors[0].X
    c = posteriors[0].coordinates
    for e, p in enumerate(posteriors[1:], start=1):
        if p.X.shape != X.shape or not np.array_equal(p.X, X):
            raise ValueError(f"posteriors[{e}].X differs from posteriors[0].X (must be shared)")
        if not p.coordinates.same_inputs(c):
            raise ValueError(f"posteriors[{e}] maps its inputs unlike posteriors[0] "
                             "(the input coordinates must be shared)")
    return X


def _gp_input(p: Posterior, mu, S) -> tuple[np.ndarray, np.ndarray]:
    """mu (D,), S (D, D) checked, in the GP's input coordinates."""
    mu, S = check_mu_S(mu, S, p.X.shape[1])
    return p.coordinates.to_inputs(mu), p.coordinates.to_input_cov(S)


def _mean_terms(p: Posterior, inp: np.ndarray, S: np.ndarray):
    """q (N,) with E[k(x, x_i)] = q_i and t = (x_i - mu)^T (S + Lambda)^-1 rows (N, D)."""
    ell2 = p.lengthscales**2
    B = S + np.diag(ell2)
    t = inp @ np.linalg.inv(B)  # D x D inverse, then one small product
    il = 1.0 / p.lengthscales
    _, logdet = np.linalg.slogdet(np.eye(S.shape[0]) + il[:, None] * S * il[None, :])
    q = p.signal_std**2 * np.exp(-0.5 * logdet - 0.5 * np.einsum("ij,ij->i", inp, t))
    return q, t


def expected_mean_and_gradient(p: Posterior, mu, S) -> tuple[float, np.ndarray]:
    """E[m(x)] for x ~ N(mu, S) and d E[m(x)] / d mu (D,), O(N D^2), data units."""
    mu, S = _gp_input(p, mu, S)
    q, t = _mean_terms(p, p.X - mu, S)
    bq = p.alpha * q
    c = p.coordinates
    return float(c.from_targets(bq.sum())), c.input_gradient(c.target_spread(t.T @ bq))


def _output_cov(pa: Posterior, pb: Posterior, inp: np.ndarray, S: np.ndarray, logk: list,
                mean: np.ndarray, a: int, b: int) -> float:
    """cov[f_a, f_b] (latent) for x ~ N(mu, S) in the GPs' coordinates (inp = X - mu)."""
    eye = np.eye(S.shape[0])
    ia = 1.0 / pa.lengthscales**2
    ib = 1.0 / pb.lengthscales**2
    za, zb = inp * ia, inp * ib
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
    c = pa.alpha @ Q @ pb.alpha - mean[a] * mean[b]
    if a == b:
        c += pa.signal_std**2 - np.sum(pa.kinv * Q)
    return float(c)


def predict_uncertain_multi(
    posteriors: Sequence[Posterior], mu, S, include_noise: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Moments of f(x) = [f_1(x), ..., f_E(x)] for x ~ N(mu, S), GPs sharing their training
    inputs and input coordinates; mu, S and the moments in data units.

    Returns mean (E,), cov (E, E) and cross_cov (D, E) = cov[x, f(x)] (the input-output
    covariance itself; PILCO's V is S^-1 times it). Variances are of the latent f_e; with
    include_noise the noise variance of each GP is added to the diagonal.
    """
    X = _check_shared(posteriors)
    mu, S = _gp_input(posteriors[0], mu, S)
    E = len(posteriors)
    inp = X - mu
    mean = np.empty(E)
    cross = np.empty((X.shape[1], E))
    logk = []
    for a, p in enumerate(posteriors):
        q, t = _mean_terms(p, inp, S)
        bq = p.alpha * q
        mean[a] = bq.sum()
        cross[:, a] = S @ (t.T @ bq)
        logk.append(2.0 * np.log(p.signal_std) - 0.5 * np.sum(inp**2 / p.lengthscales**2, 1))
    cov = np.empty((E, E))
    for a in range(E):
        for b in range(a + 1):
            c = _output_cov(posteriors[a], posteriors[b], inp, S, logk, mean, a, b)
            if a == b and include_noise:
                c += posteriors[a].noise_std**2
            cov[a, b] = cov[b, a] = c
    # back to data units: each output by its target map, the inputs by theirs
    x_map = posteriors[0].coordinates
    for a, pa in enumerate(posteriors):
        ca = pa.coordinates
        mean[a] = ca.from_targets(mean[a])
        cross[:, a] = x_map.input_spread(ca.target_spread(cross[:, a]))
        for b in range(a + 1):
            cov[a, b] = cov[b, a] = ca.target_spread(posteriors[b].coordinates.target_spread(
                cov[a, b]))
    return mean, cov, cross
