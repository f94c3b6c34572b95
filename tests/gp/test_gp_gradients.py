"""Analytic gradients against central finite differences."""

import numpy as np
import pytest
from _gp_data import ELL, SF, fixed_gp, smooth_data

from drake_phri.gp import (
    se_ard_kernel,
    se_ard_kernel_gradient,
    se_ard_kernel_input_gradient,
)

H = 1e-6


def central_diff(f, x: np.ndarray, h: float = H) -> np.ndarray:
    """d f / d x for f: R^n -> R^m (returns (m, n), or (n,) for scalar f)."""
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


def test_kernel_hyperparameter_gradient():
    X, _ = smooth_data(12, 3, seed=0)
    grad = se_ard_kernel_gradient(X, ELL, SF)
    log_theta = np.log(np.concatenate([ELL, [SF]]))

    def k(lt):
        return se_ard_kernel(X, None, np.exp(lt[:3]), np.exp(lt[3])).ravel()

    fd = central_diff(k, log_theta).reshape(12, 12, 4)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-9)


def test_kernel_input_gradient():
    X, _ = smooth_data(10, 3, seed=1)
    Xs = np.random.default_rng(2).normal(size=(4, 3))
    grad = se_ard_kernel_input_gradient(Xs, X, ELL, SF)  # (M, N, D)
    for m in range(4):
        fd = central_diff(lambda x: se_ard_kernel(x[None], X, ELL, SF)[0], Xs[m])  # (N, D)
        np.testing.assert_allclose(grad[m], fd, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("sn", [0.15, 0.01])
def test_log_marginal_likelihood_gradient(sn):
    X, y = smooth_data(30, 3, seed=3)
    gp = fixed_gp(X, y, sn=sn)
    log_theta = np.log(np.concatenate([[0.5, 1.7, 3.0], [0.8, 2 * sn]]))
    _, grad = gp.log_marginal_likelihood(log_theta, eval_gradient=True)
    fd = central_diff(lambda lt: gp.log_marginal_likelihood(lt), log_theta)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6)


def test_log_marginal_likelihood_gradient_with_offset_inputs():
    """Inputs far from the origin: the centred contraction keeps the gradient accurate."""
    X, y = smooth_data(25, 3, seed=4)
    gp = fixed_gp(X + 1e3, y)
    _, grad = gp.log_marginal_likelihood(eval_gradient=True)
    _, grad_ref = fixed_gp(X, y).log_marginal_likelihood(eval_gradient=True)
    np.testing.assert_allclose(grad, grad_ref, rtol=1e-7, atol=1e-8)


def test_mean_and_std_input_gradients():
    X, y = smooth_data(30, 3, seed=5)
    gp = fixed_gp(X, y)
    Xs = np.random.default_rng(6).normal(size=(5, 3))
    for include_noise in (False, True):
        mean, std, dmean, dstd = gp.predict_with_gradients(Xs, include_noise=include_noise)
        m_ref, s_ref = gp.predict(Xs, return_std=True, include_noise=include_noise)
        np.testing.assert_allclose(mean, m_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(std, s_ref, rtol=1e-12, atol=1e-14)
        for i in range(5):
            fd_m = central_diff(lambda x: gp.predict(x[None])[0], Xs[i])
            fd_s = central_diff(
                lambda x, n=include_noise: gp.predict(x[None], True, include_noise=n)[1][0], Xs[i]
            )
            np.testing.assert_allclose(dmean[i], fd_m, rtol=1e-6, atol=1e-8)
            np.testing.assert_allclose(dstd[i], fd_s, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("singular", [False, True])
def test_expected_mean_gradient_wrt_mu(singular):
    X, y = smooth_data(30, 4, seed=7)
    gp = fixed_gp(X, y, ell=np.array([0.7, 1.3, 2.0, 0.9]))
    rng = np.random.default_rng(8)
    A = 0.4 * rng.normal(size=(4, 4))
    S = A @ A.T
    if singular:  # deterministic last two dims (an action block)
        S[2:, :] = 0.0
        S[:, 2:] = 0.0
    mu = np.array([0.2, -0.4, 0.5, 0.1])
    mean, grad = gp.expected_mean_and_gradient(mu, S)
    assert mean == pytest.approx(gp.predict_uncertain(mu, S)[0], rel=1e-12)
    fd = central_diff(lambda m: gp.expected_mean_and_gradient(m, S)[0], mu)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-8)


def test_expected_mean_gradient_at_zero_covariance_is_mean_gradient():
    X, y = smooth_data(30, 3, seed=9)
    gp = fixed_gp(X, y)
    mu = np.array([0.3, 0.1, -0.2])
    mean, grad = gp.expected_mean_and_gradient(mu, np.zeros((3, 3)))
    m, _, dm, _ = gp.predict_with_gradients(mu[None])
    assert mean == pytest.approx(m[0], rel=1e-12)
    np.testing.assert_allclose(grad, dm[0], rtol=1e-10, atol=1e-12)
