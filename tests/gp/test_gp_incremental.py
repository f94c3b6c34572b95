"""O(N^2) incremental updates equal a full refactorisation with the same hyperparameters."""

import numpy as np
import pytest
from _gp_data import fixed_gp, smooth_data

TOL = 1e-8


def assert_same(gp, ref, Xs):
    np.testing.assert_allclose(gp.X_train_, ref.X_train_, rtol=0, atol=0)
    np.testing.assert_allclose(gp.y_train_, ref.y_train_, rtol=0, atol=0)
    np.testing.assert_allclose(gp.L_, ref.L_, rtol=TOL, atol=TOL * 1e-3)
    np.testing.assert_allclose(gp.alpha_, ref.alpha_, rtol=TOL, atol=TOL * 1e-3)
    assert gp.log_marginal_likelihood_ == pytest.approx(ref.log_marginal_likelihood_, rel=TOL)
    m, s = gp.predict(Xs, return_std=True)
    m_ref, s_ref = ref.predict(Xs, return_std=True)
    np.testing.assert_allclose(m, m_ref, rtol=TOL, atol=1e-12)
    np.testing.assert_allclose(s, s_ref, rtol=TOL, atol=1e-12)
    mu, S = Xs[0], 0.1 * np.eye(Xs.shape[1])
    np.testing.assert_allclose(gp.predict_uncertain(mu, S), ref.predict_uncertain(mu, S), TOL)


@pytest.fixture
def data():
    X, y = smooth_data(40, 3, seed=21)
    Xs = np.random.default_rng(22).normal(size=(8, 3))
    return X, y, Xs


def test_add_points_one_and_many(data):
    X, y, Xs = data
    gp = fixed_gp(X[:25], y[:25])
    hyper = gp.log_theta_.copy()
    gp.predict_uncertain(Xs[0], 0.1 * np.eye(3))  # fills the K^-1 cache, must be refreshed
    gp.add_points(X[25:26], y[25:26])
    gp.add_points(X[26:], y[26:])
    np.testing.assert_array_equal(gp.log_theta_, hyper)
    assert_same(gp, fixed_gp(X, y), Xs)


def test_add_points_to_single_point(data):
    X, y, Xs = data
    gp = fixed_gp(X[:1], y[:1])
    gp.add_points(X[1:5], y[1:5])
    assert_same(gp, fixed_gp(X[:5], y[:5]), Xs)


def test_update_targets_and_update_target(data):
    X, y, Xs = data
    gp = fixed_gp(X, y)
    L_before = gp.L_.copy()
    y2 = np.random.default_rng(23).normal(size=y.size)
    gp.update_targets(y2)
    np.testing.assert_array_equal(gp.L_, L_before)  # no refactorisation
    assert_same(gp, fixed_gp(X, y2), Xs)
    gp.update_target(7, 3.5)
    gp.update_target(-1, -2.0)
    y2[7], y2[-1] = 3.5, -2.0
    assert_same(gp, fixed_gp(X, y2), Xs)


@pytest.mark.parametrize("i", [0, 17, 39])
def test_remove_point(data, i):
    X, y, Xs = data
    gp = fixed_gp(X, y)
    gp.remove_point(i)
    assert_same(gp, fixed_gp(np.delete(X, i, 0), np.delete(y, i)), Xs)


@pytest.mark.parametrize("i", [0, 17, 39])
def test_replace_point_keeps_index(data, i):
    X, y, Xs = data
    gp = fixed_gp(X, y)
    x_new = np.array([0.3, -1.2, 0.8])
    gp.replace_point(i, x_new, 1.7)
    X2, y2 = X.copy(), y.copy()
    X2[i], y2[i] = x_new, 1.7
    assert_same(gp, fixed_gp(X2, y2), Xs)


def test_sequence_of_updates_stays_exact(data):
    """A bounded-budget style sequence: add, replace, remove, retarget, many times."""
    X, y, Xs = data
    rng = np.random.default_rng(24)
    gp = fixed_gp(X[:20], y[:20])
    Xr, yr = X[:20].copy(), y[:20].copy()
    for k in range(30):
        x, t = rng.normal(size=3), float(rng.normal())
        op = k % 3
        if op == 0:
            gp.add_points(x[None], np.array([t]))
            Xr, yr = np.vstack([Xr, x]), np.append(yr, t)
        elif op == 1:
            i = int(rng.integers(len(yr)))
            gp.replace_point(i, x, t)
            Xr[i], yr[i] = x, t
        else:
            i = int(rng.integers(len(yr)))
            gp.remove_point(i)
            Xr, yr = np.delete(Xr, i, 0), np.delete(yr, i)
    assert_same(gp, fixed_gp(Xr, yr), Xs)


@pytest.mark.parametrize("op", ["replace", "add"])
def test_exact_duplicate_with_tiny_noise_falls_back_to_full_refit(data, op):
    """A duplicate point with sn^2 far below the jitter ladder: the O(N^2) path would create a
    near-zero pivot, so it refactorises with the ladder and still equals a full refit."""
    X, y, Xs = data
    gp = fixed_gp(X, y, sn=1e-9)
    assert gp.jitter_ == 0.0
    X2, y2 = X.copy(), y.copy()
    if op == "replace":
        gp.replace_point(3, X[10], y[10])
        X2[3], y2[3] = X[10], y[10]
    else:
        gp.add_points(X[10:11], y[10:11])
        X2, y2 = np.vstack([X, X[10]]), np.append(y, y[10])
    ref = fixed_gp(X2, y2, sn=1e-9)
    assert ref.jitter_ > 0 and gp.jitter_ == ref.jitter_
    assert_same(gp, ref, Xs)


def test_cannot_remove_last_point_and_index_checked(data):
    X, y, _ = data
    gp = fixed_gp(X[:1], y[:1])
    with pytest.raises(ValueError, match="only training point"):
        gp.remove_point(0)
    gp = fixed_gp(X, y)
    with pytest.raises(ValueError, match="index 40 out of range for 40"):
        gp.update_target(40, 1.0)
    with pytest.raises(ValueError, match="y_new has 2 entries but X_new has 1 rows"):
        gp.add_points(X[:1], y[:2])
    with pytest.raises(ValueError, match="y_new_all has 3 entries but X_train_ has 40 rows"):
        gp.update_targets(y[:3])
