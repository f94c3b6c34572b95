"""Moments under a Gaussian input x ~ N(mu, S) against Monte Carlo (seeded, 2e5 samples).

For GPs f_e with posterior mean m_e and latent variance v_e (independent across e):
E[f_e] = E_x[m_e], cov[f_a, f_b] = cov_x[m_a, m_b] + delta_ab E_x[v_a],
cov[x, f_e] = cov_x[x, m_e]. Each estimate is checked within 4 standard errors, the standard
error taken from the per-sample terms of the estimator.
"""

import numpy as np
import pytest
from _gp_data import fixed_gp, smooth_data

from drake_phri.gp import predict_uncertain_multi

N_MC = 200_000
HYPER = [
    (np.array([0.7, 1.3, 2.0, 1.1, 0.8]), 1.2, 0.1),
    (np.array([1.1, 0.6, 0.9, 2.0, 1.5]), 0.8, 0.2),
    (np.array([0.5, 2.0, 1.5, 0.7, 3.0]), 1.5, 0.05),
]


def make_gps():
    X, _ = smooth_data(40, 5, seed=11)
    Y = np.column_stack(
        [
            np.sin(X[:, 0]) + 0.5 * X[:, 1] ** 2,
            np.cos(X[:, 2]) * X[:, 0] + X[:, 4],
            np.tanh(X[:, 1] - X[:, 3]),
        ]
    )
    return [fixed_gp(X, Y[:, e], *HYPER[e]) for e in range(3)]


def posteriors(gps):
    return [gp.posterior() for gp in gps]


def covariances():
    rng = np.random.default_rng(12)
    A = 0.5 * rng.normal(size=(5, 5))
    full = A @ A.T + 0.01 * np.eye(5)
    block = full.copy()  # state block random, action block (last 2 dims) deterministic
    block[3:, :] = 0.0
    block[:, 3:] = 0.0
    return {"full": full, "block_zero_action": block}


MU = np.array([0.2, -0.3, 0.5, 0.1, -0.4])


def mc_check(estimate, terms, name):
    """estimate vs the mean of per-sample terms, within 4 standard errors."""
    mc = terms.mean()
    se = terms.std(ddof=1) / np.sqrt(terms.size)
    assert abs(estimate - mc) <= 4 * se + 1e-12, f"{name}: {estimate} vs MC {mc} +- {se}"


@pytest.mark.parametrize("which", ["full", "block_zero_action"])
def test_multi_output_moments_against_monte_carlo(which):
    gps = make_gps()
    S = covariances()[which]
    mean, cov, cross = predict_uncertain_multi(posteriors(gps), MU, S)
    assert mean.shape == (3,) and cov.shape == (3, 3) and cross.shape == (5, 3)
    np.testing.assert_allclose(cov, cov.T, rtol=0, atol=1e-14)
    assert np.all(np.linalg.eigvalsh(cov) > 0)

    xs = np.random.default_rng(13).multivariate_normal(MU, S, size=N_MC, method="eigh")
    ms, vs = [], []
    for gp in gps:
        m, s = gp.predict(xs, return_std=True)
        ms.append(m)
        vs.append(s**2)
    ms, vs = np.array(ms), np.array(vs)
    dev = ms - ms.mean(axis=1, keepdims=True)
    for a in range(3):
        mc_check(mean[a], ms[a], f"mean[{a}]")
        for b in range(3):
            terms = dev[a] * dev[b] + (vs[a] if a == b else 0.0)
            mc_check(cov[a, b], terms * N_MC / (N_MC - 1), f"cov[{a},{b}]")
        for i in range(5):
            terms = (xs[:, i] - MU[i]) * dev[a]
            if S[i, i] == 0.0:
                assert cross[i, a] == 0.0
            else:
                mc_check(cross[i, a], terms, f"cross_cov[{i},{a}]")

    # the single-GP interface agrees with the multi-output one
    for a, gp in enumerate(gps):
        m1, v1 = gp.predict_uncertain(MU, S)
        assert m1 == pytest.approx(mean[a], rel=1e-12)
        assert v1 == pytest.approx(cov[a, a], rel=1e-12)


def test_zero_input_covariance_equals_point_prediction():
    gps = make_gps()
    mean, cov, cross = predict_uncertain_multi(posteriors(gps), MU, np.zeros((5, 5)))
    for a, gp in enumerate(gps):
        m, s = gp.predict(MU[None], return_std=True)
        assert mean[a] == pytest.approx(m[0], rel=1e-12)
        assert cov[a, a] == pytest.approx(s[0] ** 2, rel=1e-9)
    off = cov[~np.eye(3, dtype=bool)]
    np.testing.assert_allclose(off, 0.0, atol=1e-12)
    np.testing.assert_array_equal(cross, 0.0)


def test_include_noise_adds_noise_variance():
    gps = make_gps()
    S = covariances()["full"]
    _, cov = predict_uncertain_multi(posteriors(gps), MU, S)[:2]
    _, cov_n = predict_uncertain_multi(posteriors(gps), MU, S, include_noise=True)[:2]
    np.testing.assert_allclose(np.diag(cov_n - cov), [gp.noise_std_**2 for gp in gps], rtol=1e-9)
    m, v = gps[0].predict_uncertain(MU, S, include_noise=True)
    assert v == pytest.approx(cov_n[0, 0], rel=1e-12)


def test_gps_must_share_training_inputs():
    gps = make_gps()
    X, y = smooth_data(40, 5, seed=99)
    other = fixed_gp(X, y, *HYPER[0])
    with pytest.raises(ValueError, match=r"posteriors\[1\]\.X differs"):
        predict_uncertain_multi(posteriors([gps[0], other]), MU, np.eye(5))
    with pytest.raises(ValueError, match="at least one"):
        predict_uncertain_multi([], MU, np.eye(5))
