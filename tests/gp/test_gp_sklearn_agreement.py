"""Same data and hyperparameters as scikit-learn's GaussianProcessRegressor (the oracle).

scikit-learn: ConstantKernel(c) * RBF(ell) + WhiteKernel(w), theta = log([c, ell..., w]) with
c = sf^2 and w = sn^2, so d/dlog sf = 2 d/dlog c and d/dlog sn = 2 d/dlog w. Its predictive
std and covariance include the white noise, so ours are compared with include_noise=True.
"""

import numpy as np
import pytest
from _gp_data import fixed_gp, smooth_data
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C

RTOL = 1e-8


def sklearn_gp(X, y, ell, sf, sn):
    kernel = C(sf**2, (1e-10, 1e10)) * RBF(ell, (1e-10, 1e10)) + WhiteKernel(sn**2, (1e-12, 1e10))
    return GaussianProcessRegressor(kernel, alpha=0.0, optimizer=None).fit(X, y)


def ours_to_sklearn_grad(g: np.ndarray) -> np.ndarray:
    """Our gradient in log([ell..., sf, sn]) mapped to scikit-learn's log([c, ell..., w])."""
    return np.concatenate([[g[-2] / 2.0], g[:-2], [g[-1] / 2.0]])


CASES = [
    (np.array([0.7, 1.3, 2.0]), 1.2, 0.15),
    (np.array([0.3, 5.0, 0.9]), 0.4, 0.02),
    (np.array([2.5, 2.5, 0.2]), 3.0, 0.8),
]


@pytest.mark.parametrize("ell, sf, sn", CASES)
def test_lml_gradient_and_predictions_match_sklearn(ell, sf, sn):
    X, y = smooth_data(40, 3, seed=1)
    Xs = np.random.default_rng(2).normal(size=(15, 3))
    gp = fixed_gp(X, y, ell, sf, sn)
    sk = sklearn_gp(X, y, ell, sf, sn)

    lml_sk, grad_sk = sk.log_marginal_likelihood(sk.kernel_.theta, eval_gradient=True)
    lml, grad = gp.log_marginal_likelihood(eval_gradient=True)
    assert gp.jitter_ == 0.0
    np.testing.assert_allclose(lml, lml_sk, rtol=RTOL)
    np.testing.assert_allclose(gp.log_marginal_likelihood_, lml_sk, rtol=RTOL)
    np.testing.assert_allclose(ours_to_sklearn_grad(grad), grad_sk, rtol=RTOL, atol=1e-12)

    m_sk, s_sk = sk.predict(Xs, return_std=True)
    m, s = gp.predict(Xs, return_std=True, include_noise=True)
    np.testing.assert_allclose(m, m_sk, rtol=RTOL, atol=1e-12)
    np.testing.assert_allclose(s, s_sk, rtol=RTOL)
    _, cov_sk = sk.predict(Xs, return_cov=True)
    _, cov = gp.predict(Xs, return_cov=True, include_noise=True)
    np.testing.assert_allclose(cov, cov_sk, rtol=RTOL, atol=1e-12)
    np.testing.assert_allclose(gp.alpha_, sk.alpha_, rtol=RTOL, atol=1e-12)


def test_lml_at_other_log_theta_matches_sklearn():
    X, y = smooth_data(30, 3, seed=3)
    gp = fixed_gp(X, y)
    sk = sklearn_gp(X, y, np.ones(3), 1.0, 0.1)
    ell, sf, sn = np.array([0.5, 1.7, 3.0]), 0.8, 0.3
    log_theta = np.log(np.concatenate([ell, [sf, sn]]))
    theta_sk = np.log(np.concatenate([[sf**2], ell, [sn**2]]))
    lml_sk, grad_sk = sk.log_marginal_likelihood(theta_sk, eval_gradient=True)
    lml, grad = gp.log_marginal_likelihood(log_theta, eval_gradient=True)
    np.testing.assert_allclose(lml, lml_sk, rtol=RTOL)
    np.testing.assert_allclose(ours_to_sklearn_grad(grad), grad_sk, rtol=RTOL, atol=1e-12)
    assert gp.log_marginal_likelihood(log_theta) == pytest.approx(lml, rel=1e-14)


def test_one_regressor_per_output():
    """Several outputs: each our GP equals its own scikit-learn regressor (own ARD lengthscales)."""
    X, _ = smooth_data(35, 3, seed=4)
    Y = np.column_stack([np.sin(X[:, 0]), X[:, 1] * X[:, 2], np.cos(X[:, 2])])
    Xs = np.random.default_rng(5).normal(size=(10, 3))
    for j, (ell, sf, sn) in enumerate(CASES):
        gp = fixed_gp(X, Y[:, j], ell, sf, sn)
        sk = sklearn_gp(X, Y[:, j], ell, sf, sn)
        np.testing.assert_allclose(gp.log_marginal_likelihood_, sk.log_marginal_likelihood(), RTOL)
        m_sk, s_sk = sk.predict(Xs, return_std=True)
        m, s = gp.predict(Xs, return_std=True, include_noise=True)
        np.testing.assert_allclose(m, m_sk, rtol=RTOL, atol=1e-12)
        np.testing.assert_allclose(s, s_sk, rtol=RTOL)


def test_single_training_point_matches_sklearn():
    X, y = np.array([[0.3, -0.2, 1.0]]), np.array([0.7])
    Xs = np.random.default_rng(6).normal(size=(4, 3))
    ell, sf, sn = CASES[0]
    gp = fixed_gp(X, y, ell, sf, sn)
    sk = sklearn_gp(X, y, ell, sf, sn)
    np.testing.assert_allclose(gp.log_marginal_likelihood_, sk.log_marginal_likelihood(), RTOL)
    m_sk, s_sk = sk.predict(Xs, return_std=True)
    m, s = gp.predict(Xs, return_std=True, include_noise=True)
    np.testing.assert_allclose(m, m_sk, rtol=RTOL, atol=1e-14)
    np.testing.assert_allclose(s, s_sk, rtol=RTOL)


def test_latent_std_excludes_noise():
    X, y = smooth_data(20, 3, seed=7)
    gp = fixed_gp(X, y)
    Xs = np.random.default_rng(8).normal(size=(6, 3))
    _, s_latent = gp.predict(Xs, return_std=True)
    _, s_noisy = gp.predict(Xs, return_std=True, include_noise=True)
    np.testing.assert_allclose(s_noisy**2 - s_latent**2, gp.noise_std_**2, rtol=1e-10)
