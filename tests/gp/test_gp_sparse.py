"""SparseGaussianProcess: Titsias' bound and its gradients against finite differences and the
exact marginal likelihood, the fit against the exact GP, the inducing inputs' selection,
the saved posterior."""

import numpy as np
import pytest
from _gp_data import smooth_data

from drake_phri.gp import GaussianProcess, NotFittedError, SparseGaussianProcess
from drake_phri.gp.inducing import kmeanspp_inducing
from drake_phri.gp.sparse_bound import VariationalBound

LOG_THETA = np.log([0.9, 1.4, 2.0, 1.1, 0.3])


def _data(n=60, seed=0):
    X, y = smooth_data(n, 3, seed=seed)
    rng = np.random.default_rng(seed + 100)
    Z = X[rng.choice(n, 15, replace=False)] + 0.1 * rng.normal(size=(15, 3))
    return X, y, Z


def _central(f, x, h=1e-6):
    g = np.zeros_like(x)
    for i in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[i] = h
        g[i] = (f(x + e) - f(x - e)) / (2 * h)
    return g


def test_bound_gradients_match_finite_differences():
    X, y, Z = _data()
    for log_theta in (LOG_THETA, np.log([3.0, 0.2, 8.0, 0.7, 1.2])):
        terms = VariationalBound(X, y, Z).evaluate(log_theta, True)
        assert terms.jitter == 0.0
        fd = _central(lambda lt: VariationalBound(X, y, Z).evaluate(lt, False).bound, log_theta)
        np.testing.assert_allclose(terms.gradient, fd, rtol=1e-6, atol=1e-6)


def test_bound_is_below_the_evidence_and_equals_it_with_the_data_as_inducing_inputs():
    X, y, Z = _data()
    gp = GaussianProcess(optimize=False)
    gp.set_hyperparameters(np.exp(LOG_THETA[:3]), *np.exp(LOG_THETA[3:]))
    gp.fit(X, y)
    lml, grad = gp.log_marginal_likelihood(LOG_THETA, eval_gradient=True)
    assert VariationalBound(X, y, Z).evaluate(LOG_THETA, False).bound < lml - 1.0
    full = VariationalBound(X, y, X).evaluate(LOG_THETA, True)
    assert full.bound == pytest.approx(lml, rel=1e-12)
    np.testing.assert_allclose(full.gradient, grad, rtol=1e-9, atol=1e-9)


def test_a_failed_factorisation_is_a_large_value_for_the_optimiser():
    X, y, Z = _data()
    value, grad = VariationalBound(X, y, Z)(np.array([0, 0, 0, 0, np.nan]))
    assert value == VariationalBound.FAIL and not np.any(grad)


def test_fit_is_close_to_the_exact_gp_and_deterministic():
    """600 noisy points of a smooth function: 64 inducing inputs predict held-out points
    within 5 % of the exact GP's RMSE, and a refit with the same seed is identical."""
    X, y = smooth_data(600, 3, seed=4)
    Xt, yt = smooth_data(300, 3, seed=5)
    exact = GaussianProcess(n_restarts=0).fit(X, y)
    kw = dict(inducing_points=64, fit_points=600, fit_inducing=64)
    sparse = SparseGaussianProcess(**kw).fit(X, y)
    assert sparse.inducing_inputs_.shape == (64, 3)
    assert sparse.bound_ <= exact.log_marginal_likelihood_
    rmse = [np.sqrt(np.mean((g.predict(Xt) - yt) ** 2)) for g in (exact, sparse)]
    assert rmse[1] <= 1.05 * rmse[0], rmse
    assert sparse.noise_std_ == pytest.approx(0.05, rel=0.3)  # smooth_data's noise
    again = SparseGaussianProcess(**kw).fit(X, y)
    np.testing.assert_array_equal(again.inducing_inputs_, sparse.inducing_inputs_)
    np.testing.assert_array_equal(again.predict(Xt), sparse.predict(Xt))
    other = SparseGaussianProcess(**kw, seed=1).fit(X, y)
    assert not np.array_equal(other.inducing_inputs_, sparse.inducing_inputs_)


def test_the_fit_subset_and_restarts_keep_the_best_bound():
    X, y = smooth_data(400, 3, seed=6)
    gp = SparseGaussianProcess(inducing_points=50, fit_points=200, fit_inducing=30,
                               n_restarts=2).fit(X, y)
    runs = gp.optimizer_runs_
    assert len(runs) == 3
    best = max(runs, key=lambda r: r["bound"])
    np.testing.assert_allclose(gp.log_theta_, best["log_theta"], rtol=1e-12)
    assert gp.n_train_ == 400


def test_predictions_std_cov_and_noise_agree():
    X, y = smooth_data(200, 3, seed=7)
    gp = SparseGaussianProcess(inducing_points=40, fit_points=200, fit_inducing=40).fit(X, y)
    Xs = X[:7] + 0.3
    m, s = gp.predict(Xs, return_std=True)
    m2, cov = gp.predict(Xs, return_cov=True)
    np.testing.assert_array_equal(m, m2)
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), s, rtol=1e-9)
    _, sn = gp.predict(Xs, return_std=True, include_noise=True)
    np.testing.assert_allclose(sn**2 - s**2, gp.noise_std_**2, rtol=1e-9)
    with pytest.raises(ValueError, match="at most one"):
        gp.predict(Xs, return_std=True, return_cov=True)
    # far from the data: the prior
    mf, sf = gp.predict(np.full((1, 3), 50.0), return_std=True)
    assert mf[0] == pytest.approx(0.0, abs=1e-12)
    assert sf[0] == pytest.approx(gp.signal_std_, rel=1e-9)


def test_set_posterior_rebuilds_the_predictions_without_data():
    X, y = smooth_data(150, 3, seed=8)
    gp = SparseGaussianProcess(inducing_points=30, fit_points=150, fit_inducing=30).fit(X, y)
    back = SparseGaussianProcess().set_posterior(
        **gp.posterior_arrays(), lengthscales=gp.lengthscales_, signal_std=gp.signal_std_,
        noise_std=gp.noise_std_, coordinates=gp.coordinates_)
    Xs = X[:5] - 0.2
    for a, b in zip(gp.predict(Xs, return_std=True), back.predict(Xs, return_std=True),
                    strict=True):
        np.testing.assert_array_equal(a, b)
    arrays = gp.posterior_arrays()
    with pytest.raises(ValueError, match="precision must be a finite"):
        SparseGaussianProcess().set_posterior(
            arrays["inducing_inputs"], arrays["beta"], arrays["precision"][:-1], 1.0, 1.0, 0.1)
    with pytest.raises(ValueError, match="symmetric"):
        W = arrays["precision"].copy()
        W[0, 1] += 1.0
        SparseGaussianProcess().set_posterior(arrays["inducing_inputs"], arrays["beta"], W,
                                              1.0, 1.0, 0.1)
    with pytest.raises(ValueError, match="beta has 29 entries"):
        SparseGaussianProcess().set_posterior(arrays["inducing_inputs"], arrays["beta"][:-1],
                                              arrays["precision"], 1.0, 1.0, 0.1)


def test_unfitted_and_bad_settings_are_refused():
    with pytest.raises(NotFittedError):
        SparseGaussianProcess().predict(np.zeros((1, 2)))
    with pytest.raises(NotFittedError, match="set_hyperparameters"):
        SparseGaussianProcess(optimize=False).fit(np.zeros((3, 1)), np.zeros(3))
    with pytest.raises(ValueError, match="inducing_points must be an integer >= 1"):
        SparseGaussianProcess(inducing_points=0)
    with pytest.raises(ValueError, match="fit_points"):
        SparseGaussianProcess(fit_points=1.5)


def test_kmeanspp_selection_is_seeded_distinct_and_spread():
    rng = np.random.default_rng(0)
    X = np.vstack([rng.normal(size=(500, 2)), rng.normal(size=(20, 2)) + [8.0, 0.0]])
    ell = np.ones(2)
    idx = kmeanspp_inducing(X, 30, ell, seed=3)
    np.testing.assert_array_equal(idx, kmeanspp_inducing(X, 30, ell, seed=3))
    assert len(set(idx.tolist())) == 30 and np.all(np.diff(idx) > 0)
    assert np.any(idx >= 500)  # the far cluster (4 % of the points) is covered
    # in the metric of the lengthscales: a column with a huge lengthscale does not count
    wide = kmeanspp_inducing(X, 30, np.array([1e6, 1.0]), seed=3)
    assert not np.array_equal(wide, idx)
    np.testing.assert_array_equal(kmeanspp_inducing(X[:10], 30, ell, 0), np.arange(10))
    dup = np.repeat(X[:4], 5, axis=0)  # 4 distinct inputs, 20 rows
    assert len(kmeanspp_inducing(dup, 10, ell, 0)) == 4
