"""The sparse GP's moments under a Gaussian input: with the data as inducing inputs (M = N)
and the same hyperparameters, the exact GP's to round-off (deterministic and uncertain
inputs); with M < N shared inducing inputs, against Monte Carlo on the sparse GP's own
predictions (the same estimator and tolerance as test_gp_uncertain_inputs.py)."""

import numpy as np
import pytest
from _gp_data import fixed_gp, smooth_data
from test_gp_uncertain_inputs import HYPER, MU, N_MC, covariances, mc_check

from drake_phri.gp import SparseGaussianProcess, predict_uncertain_multi, standardised_coordinates

ROUND_OFF = 1e-10


def _targets(X):
    return np.column_stack([
        np.sin(X[:, 0]) + 0.5 * X[:, 1] ** 2,
        np.cos(X[:, 2]) * X[:, 0] + X[:, 4],
        np.tanh(X[:, 1] - X[:, 3]),
    ])


def _sparse(X, y, Z, hyper, coordinates=None):
    gp = SparseGaussianProcess(optimize=False)
    gp.set_hyperparameters(*hyper)
    return gp.fit(X, y, coordinates, inducing=Z)


def _pairs():
    """(exact, sparse with Z = X) for each output, in standardised coordinates (data units
    in and out), as the forward model's GPs."""
    X, _ = smooth_data(40, 5, seed=11)
    Y = _targets(X)
    cs = standardised_coordinates(X, Y)
    pairs = []
    for e in range(3):
        exact = fixed_gp(X, Y[:, e], *HYPER[e])
        exact.fit(X, Y[:, e], cs[e])
        pairs.append((exact, _sparse(X, Y[:, e], X, HYPER[e], cs[e])))
    return X, pairs


def test_with_the_data_as_inducing_inputs_it_is_the_exact_gp():
    X, pairs = _pairs()
    Xs = np.random.default_rng(1).normal(size=(25, 5))
    for exact, sparse in pairs:
        assert sparse.jitter_ == 0.0
        assert sparse.bound_ == pytest.approx(exact.log_marginal_likelihood_, rel=ROUND_OFF)
        for noise in (False, True):
            m1, s1 = exact.predict(Xs, return_std=True, include_noise=noise)
            m2, s2 = sparse.predict(Xs, return_std=True, include_noise=noise)
            np.testing.assert_allclose(m2, m1, rtol=ROUND_OFF, atol=ROUND_OFF * np.abs(m1).max())
            np.testing.assert_allclose(s2, s1, rtol=ROUND_OFF, atol=0)
        _, c1 = exact.predict(Xs[:6], return_cov=True)
        _, c2 = sparse.predict(Xs[:6], return_cov=True)
        np.testing.assert_allclose(c2, c1, rtol=0, atol=ROUND_OFF * np.abs(c1).max())
        np.testing.assert_allclose(sparse.posterior().kinv, exact.posterior().kinv,
                                   rtol=0, atol=ROUND_OFF * np.abs(exact.posterior().kinv).max())
    for name, S in covariances().items():
        S = S * np.outer(X.std(0), X.std(0))  # in data units
        mu = X.mean(0) + MU * X.std(0)
        exact = predict_uncertain_multi([p[0].posterior() for p in pairs], mu, S, True)
        sparse = predict_uncertain_multi([p[1].posterior() for p in pairs], mu, S, True)
        for a, b in zip(exact, sparse, strict=True):
            np.testing.assert_allclose(b, a, rtol=ROUND_OFF, atol=ROUND_OFF * np.abs(a).max(),
                                       err_msg=name)
        e, g = pairs[0][0].expected_mean_and_gradient(mu, S)
        e2, g2 = pairs[0][1].expected_mean_and_gradient(mu, S)
        assert e2 == pytest.approx(e, rel=ROUND_OFF)
        np.testing.assert_allclose(g2, g, rtol=ROUND_OFF, atol=ROUND_OFF * np.abs(g).max())
        m, v = pairs[1][1].predict_uncertain(mu, S)
        assert (m, v) == pytest.approx(tuple(pairs[1][0].predict_uncertain(mu, S)), rel=ROUND_OFF)


def _sparse_gps():
    """Three sparse GPs on 300 points sharing 25 inducing inputs (M < N)."""
    X, _ = smooth_data(300, 5, seed=11)
    Y = _targets(X) + 0.05 * np.random.default_rng(2).normal(size=(300, 3))
    Z = X[np.random.default_rng(3).choice(300, 25, replace=False)]
    return [_sparse(X, Y[:, e], Z, HYPER[e]) for e in range(3)]


@pytest.mark.parametrize("which", ["full", "block_zero_action"])
def test_sparse_moments_against_monte_carlo(which):
    gps = _sparse_gps()
    S = covariances()[which]
    mean, cov, cross = predict_uncertain_multi([gp.posterior() for gp in gps], MU, S)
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
            if S[i, i] == 0.0:
                assert cross[i, a] == 0.0
            else:
                mc_check(cross[i, a], (xs[:, i] - MU[i]) * dev[a], f"cross_cov[{i},{a}]")
    m1, v1 = gps[0].predict_uncertain(MU, S, include_noise=True)
    assert m1 == pytest.approx(mean[0], rel=1e-12)
    assert v1 == pytest.approx(cov[0, 0] + gps[0].noise_std_**2, rel=1e-12)


def test_the_sparse_gps_must_share_their_inducing_inputs():
    gps = _sparse_gps()
    X, y = smooth_data(300, 5, seed=12)
    other = _sparse(X, y, X[:25], HYPER[0])
    with pytest.raises(ValueError, match=r"posteriors\[1\]\.X differs"):
        predict_uncertain_multi([gps[0].posterior(), other.posterior()], MU, np.eye(5))
