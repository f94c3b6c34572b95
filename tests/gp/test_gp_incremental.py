"""O(N^2) incremental updates equal a full refactorisation with the same hyperparameters."""

import numpy as np
import pytest
from _gp_data import ELL, SF, SN, fixed_gp, smooth_data

from drake_phri.gp import CholeskyError
from drake_phri.gp.linalg import GrowingCholesky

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


def test_one_by_one_adds_across_buffer_growth_equal_full_refit_and_sklearn():
    """Adds of one and of several points, past several capacity growths of the factor's
    buffer, equal a full refactorisation and scikit-learn with the same hyperparameters."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, WhiteKernel
    from sklearn.gaussian_process.kernels import ConstantKernel as C

    X, y = smooth_data(90, 3, seed=25)
    Xs = np.random.default_rng(26).normal(size=(8, 3))
    gp = fixed_gp(X[:4], y[:4])
    capacities = {gp._chol.capacity}
    for i in range(4, 60):
        gp.add_points(X[i : i + 1], y[i : i + 1])
        capacities.add(gp._chol.capacity)
    gp.add_points(X[60:75], y[60:75])
    gp.add_points(X[75:], y[75:])
    assert len(capacities) >= 5  # the buffer grew several times
    assert_same(gp, fixed_gp(X, y), Xs)
    np.testing.assert_array_equal(np.triu(gp.L_, 1), 0.0)
    kernel = C(SF**2, "fixed") * RBF(ELL, "fixed") + WhiteKernel(SN**2, "fixed")
    sk = GaussianProcessRegressor(kernel, alpha=0.0, optimizer=None).fit(X, y)
    m_sk, s_sk = sk.predict(Xs, return_std=True)
    m, s = gp.predict(Xs, return_std=True, include_noise=True)
    np.testing.assert_allclose(m, m_sk, rtol=TOL, atol=1e-12)
    np.testing.assert_allclose(s, s_sk, rtol=TOL)
    np.testing.assert_allclose(gp.alpha_, sk.alpha_, rtol=TOL, atol=1e-12)
    assert gp.log_marginal_likelihood_ == pytest.approx(sk.log_marginal_likelihood(), rel=TOL)


def test_factor_view_stays_valid_after_adds_and_is_read_only(data):
    X, y, _ = data
    gp = fixed_gp(X[:30], y[:30])
    gp.add_points(X[30:31], y[30:31])  # grows the buffer
    view = gp.L_
    copy = view.copy()
    gp.add_points(X[31:], y[31:])  # in place, past the view's rows
    np.testing.assert_array_equal(view, copy)
    np.testing.assert_array_equal(gp.L_[:31, :31], copy)
    with pytest.raises(ValueError, match="read-only"):
        view[0, 0] = 1.0


def test_growing_cholesky_against_numpy_and_a_failed_append_changes_nothing():
    rng = np.random.default_rng(27)
    A = rng.normal(size=(12, 12))
    K = A @ A.T + 12 * np.eye(12)
    f = GrowingCholesky(np.linalg.cholesky(K[:5, :5]))
    f.append(K[:5, 5:6], K[5:6, 5:6])
    f.append(K[:6, 6:12], K[6:12, 6:12])
    np.testing.assert_allclose(f.L, np.linalg.cholesky(K), rtol=1e-12, atol=1e-13)
    b = rng.normal(size=(12, 2))
    np.testing.assert_allclose(f.cho_solve(b), np.linalg.solve(K, b), rtol=1e-10)
    np.testing.assert_allclose(f.solve(b), np.linalg.solve(f.L, b), rtol=1e-10)
    before, n = f.L.copy(), f.n
    B = rng.normal(size=(12, 1))
    with pytest.raises(CholeskyError):  # Schur complement C - |L^-1 B|^2 < 0
        f.append(B, np.array([[1e-3]]))
    assert f.n == n
    np.testing.assert_array_equal(f.L, before)
