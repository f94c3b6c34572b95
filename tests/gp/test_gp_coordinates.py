"""A GP in its own coordinates equals a GP on data mapped by hand, with its predictions
mapped back; the maps, the fit on a subset of rows, the posterior and its checks."""

import numpy as np
import pytest
from _gp_data import ELL, SF, SN, fixed_gp, smooth_data

from drake_phri.gp import (
    Coordinates,
    GaussianProcess,
    predict_uncertain_multi,
    scaled_coordinates,
    standardised_coordinates,
)

TOL = 1e-9


@pytest.fixture
def problem():
    X, y = smooth_data(40, 3, seed=31)
    X = X * np.array([3.0, 0.01, 50.0]) + np.array([10.0, -2.0, 0.0])
    y = 4.0 * y + 7.0
    Xs = X[:6] + np.random.default_rng(32).normal(size=(6, 3)) * np.array([1.0, 0.005, 20.0])
    return X, y, Xs


def _pair(X, y, c):
    """(GP in coordinates c, GP with identity coordinates on the data mapped by hand)."""
    gp = GaussianProcess(optimize=False)
    gp.set_hyperparameters(ELL, SF, SN)
    gp.set_data(X, y, c)
    ref = fixed_gp(c.to_inputs(X), c.to_targets(y))
    return gp, ref


@pytest.mark.parametrize("kind", ["standardised", "scaled"])
def test_predictions_are_the_mapped_gps_mapped_back(problem, kind):
    X, y, Xs = problem
    c = (standardised_coordinates(X, y[:, None])[0] if kind == "standardised"
         else scaled_coordinates(X, y))
    gp, ref = _pair(X, y, c)
    ys, sy = c.y_scale, c.y_scale
    m, s = gp.predict(Xs, return_std=True, include_noise=True)
    m_ref, s_ref = ref.predict(c.to_inputs(Xs), return_std=True, include_noise=True)
    np.testing.assert_allclose(m, c.from_targets(m_ref), rtol=TOL)
    np.testing.assert_allclose(s, sy * s_ref, rtol=TOL)
    _, cov = gp.predict(Xs, return_cov=True)
    np.testing.assert_allclose(cov, ys**2 * ref.predict(c.to_inputs(Xs), return_cov=True)[1],
                               rtol=TOL, atol=1e-12)
    m, s, dm, ds = gp.predict_with_gradients(Xs)
    r = ref.predict_with_gradients(c.to_inputs(Xs))
    np.testing.assert_allclose(dm, ys * r[2] / c.x_scale, rtol=TOL)
    np.testing.assert_allclose(ds, ys * r[3] / c.x_scale, rtol=TOL)
    np.testing.assert_allclose(gp.training_inputs(), X, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(gp.training_targets(), y, rtol=1e-12)
    assert gp.prior_mean == (0.0 if kind == "scaled" else pytest.approx(y.mean()))
    assert gp.data_noise_std() == pytest.approx(ys * SN, rel=1e-15)


def test_uncertain_moments_in_data_units(problem):
    """x ~ N(mu, S) in data units is z ~ N(to_inputs(mu), S / (s s^T)): the moments of two
    GPs sharing inputs equal those of the hand-mapped GPs, mapped back."""
    X, y, _ = problem
    Y = np.column_stack([y, np.sin(X[:, 0]) * 3.0 - 1.0])
    cs = standardised_coordinates(X, Y)
    gps = [_pair(X, Y[:, e], cs[e]) for e in range(2)]
    mu = X[3] + 0.1 * cs[0].x_scale
    A = np.random.default_rng(33).normal(size=(3, 3)) * cs[0].x_scale
    S = 0.05 * A @ A.T
    mean, cov, cross = predict_uncertain_multi([g.posterior() for g, _ in gps], mu, S, True)
    c0 = cs[0]
    m_r, cov_r, cross_r = predict_uncertain_multi(
        [r.posterior() for _, r in gps], c0.to_inputs(mu), c0.to_input_cov(S), True)
    ys = np.array([c.y_scale for c in cs])
    np.testing.assert_allclose(mean, [cs[e].from_targets(m_r[e]) for e in range(2)], rtol=TOL)
    np.testing.assert_allclose(cov, np.outer(ys, ys) * cov_r, rtol=TOL)
    np.testing.assert_allclose(cross, c0.x_scale[:, None] * cross_r * ys, rtol=TOL, atol=1e-14)
    m1, v1 = gps[1][0].predict_uncertain(mu, S, include_noise=True)
    assert (m1, v1) == (pytest.approx(mean[1], rel=1e-12), pytest.approx(cov[1, 1], rel=1e-12))
    e, g = gps[0][0].expected_mean_and_gradient(mu, S)
    e_r, g_r = gps[0][1].expected_mean_and_gradient(c0.to_inputs(mu), c0.to_input_cov(S))
    assert e == pytest.approx(cs[0].from_targets(e_r), rel=TOL)
    np.testing.assert_allclose(g, ys[0] * g_r / c0.x_scale, rtol=TOL)
    other = GaussianProcess(optimize=False)
    other.set_hyperparameters(ELL, SF, SN)
    g0 = gps[0][0]  # the same points in the GP's coordinates, mapped from other units
    other.set_mapped_data(g0.X_train_, g0.y_train_, Coordinates(2.0 * c0.x_scale, 1.0))
    with pytest.raises(ValueError, match=r"posteriors\[1\] maps its inputs unlike"):
        predict_uncertain_multi([gps[0][0].posterior(), other.posterior()], mu, S)


def test_incremental_data_in_coordinates_equals_a_full_refit(problem):
    """Points added at given targets or at the posterior mean, replaced, and new targets:
    the same as a factorisation of the final data (data units throughout)."""
    X, y, Xs = problem
    c = scaled_coordinates(X, y)
    gp, _ = _pair(X[:30], y[:30], c)
    gp.add_points(X[30:35], y[30:35])
    at_mean = gp.predict(X[35:36])
    gp.add_points(X[35:36])  # target: the posterior mean there
    gp.replace_point(2, X[36], y[36])
    gp.update_target(5, 1.5)
    want_y = np.concatenate([y[:30], y[30:35], at_mean])
    want_y[2], want_y[5] = y[36], 1.5
    want_X = np.vstack([X[:36]])
    want_X[2] = X[36]
    ref, _ = _pair(want_X, want_y, c)
    np.testing.assert_allclose(gp.training_targets(), want_y, rtol=1e-12)
    np.testing.assert_allclose(gp.predict(Xs), ref.predict(Xs), rtol=1e-8)
    d2 = gp.squared_distances(X[36])
    assert int(np.argmin(d2)) == 2 and d2[2] < 1e-24
    np.testing.assert_allclose(d2, np.sum((c.to_inputs(want_X) - c.to_inputs(X[36])) ** 2, 1),
                               rtol=1e-12, atol=1e-24)
    gp.update_targets(2.0 * want_y)
    np.testing.assert_allclose(gp.training_targets(), 2.0 * want_y, rtol=1e-12)


def test_fit_rows_are_the_subset_fit_then_all_data(problem):
    """fit(X, y, c, fit_rows) = hyperparameters from the rows, the posterior on all rows."""
    X, y, Xs = problem
    c = standardised_coordinates(X, y[:, None])[0]
    rows = np.arange(0, 40, 2)
    gp = GaussianProcess(n_restarts=1, seed=4).fit(X, y, c, fit_rows=rows)
    sub = GaussianProcess(n_restarts=1, seed=4).fit(c.to_inputs(X)[rows], c.to_targets(y)[rows])
    np.testing.assert_array_equal(gp.log_theta_, sub.log_theta_)
    assert gp.X_train_.shape == (40, 3)
    full = GaussianProcess(optimize=False)
    full.set_hyperparameters(sub.lengthscales_, sub.signal_std_, sub.noise_std_)
    full.set_data(X, y, c)
    np.testing.assert_array_equal(gp.predict(Xs), full.predict(Xs))
    with pytest.raises(ValueError, match=r"fit_rows must be a non-empty 1-D array of row"):
        GaussianProcess().fit(X, y, c, fit_rows=[40])


def test_warm_start_keeps_the_lengthscales_in_data_units(problem):
    X, y, _ = problem
    old = scaled_coordinates(X, y)
    gp, _ = _pair(X, y, old)
    new = scaled_coordinates(2.0 * X, y)
    ell, sf, sn = gp.warm_start_hyperparameters(new)
    np.testing.assert_allclose(ell * new.x_scale, ELL * old.x_scale, rtol=1e-15)
    assert (sf, sn) == (SF, SN)


def test_posterior_is_frozen_and_follows_the_data(problem):
    X, y, _ = problem
    gp, _ = _pair(X, y, scaled_coordinates(X, y))
    p = gp.posterior()
    assert gp.posterior() is p
    alpha = p.alpha.copy()
    with pytest.raises(AttributeError):
        p.alpha = None
    gp.update_targets(2.0 * y)
    q = gp.posterior()
    assert q is not p
    np.testing.assert_array_equal(p.alpha, alpha)  # the old posterior is what it was
    np.testing.assert_allclose(q.alpha, 2.0 * alpha, rtol=1e-12)
    assert q.noise_var == SN**2 + gp.jitter_
    np.testing.assert_allclose(q.kinv @ (q.L @ q.L.T), np.eye(40), atol=1e-8)


def test_coordinates_refuse_bad_maps_and_identity_maps_nothing():
    X = np.arange(6.0).reshape(3, 2)
    assert Coordinates().to_inputs(X) is X and Coordinates().from_targets(X) is X
    with pytest.raises(ValueError, match=r"x_scale must be finite and > 0, entry 1 is 0.0"):
        Coordinates(x_scale=[1.0, 0.0])
    with pytest.raises(ValueError, match="y_offset must be finite, got nan"):
        Coordinates(y_offset=np.nan)
    with pytest.raises(ValueError, match=r"x_scale and x_offset differ in length \(\[2, 3\]\)"):
        Coordinates(x_scale=[1.0, 2.0], x_offset=[0.0, 0.0, 0.0])
    c = Coordinates(x_scale=[1.0, 2.0, 4.0])
    with pytest.raises(ValueError, match="coordinates have 3 input columns but X has 2"):
        GaussianProcess(optimize=False).fit(X, np.ones(3), c)
    with pytest.raises(ValueError, match="read-only"):
        c.x_scale[0] = 5.0
    np.testing.assert_array_equal(c.columns(slice(1, None)).x_scale, [2.0, 4.0])
    flat = scaled_coordinates(np.ones((4, 2)), np.zeros(4))  # constant data: unit scales
    np.testing.assert_array_equal(flat.x_scale, [1.0, 1.0])
    assert flat.y_scale == 1.0
