"""ActionSlice against scikit-learn, finite differences and Monte Carlo."""

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from drake_phri.gp import Posterior
from drake_phri.learning.action_slice import ActionSlice


def _problem(seed=0, n=60, d=10):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, d))
    y = np.sin(X[:, 0]) + 0.5 * X[:, 8] ** 2 - X[:, 9] + 0.1 * rng.normal(size=n)
    ls = rng.uniform(0.8, 2.5, size=d)
    sf, sn = 1.3, 0.1
    kern = ConstantKernel(sf**2, "fixed") * RBF(ls, "fixed")
    gpr = GaussianProcessRegressor(kern, alpha=sn**2, optimizer=None).fit(X, y)
    K = kern(X) + sn**2 * np.eye(n)
    model = Posterior(X=X, alpha=np.linalg.solve(K, y), lengthscales=ls, signal_std=sf,
                      noise_std=sn)
    return rng, X, gpr, model


def test_mean_and_std_match_sklearn():
    rng, X, gpr, model = _problem()
    s = X[3, :7] + 0.3 * rng.normal(size=7)
    sl = ActionSlice(model, s, with_variance=True, prune=0.0)
    a = rng.normal(size=(9, 3))
    m, sd, _, _ = sl.mean_std(a)
    ref_m, ref_sd = gpr.predict(np.hstack([np.tile(s, (9, 1)), a]), return_std=True)
    np.testing.assert_allclose(m, ref_m, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(sd, ref_sd, rtol=1e-6, atol=1e-9)
    m2, _ = sl.mean(a)
    np.testing.assert_allclose(m2, ref_m, rtol=1e-9, atol=1e-10)


def test_gradients_match_finite_differences():
    rng, X, _, model = _problem(seed=1)
    s = X[5, :7]
    sl = ActionSlice(model, s, with_variance=True, prune=0.0)
    a = X[5, 7:] + 0.2 * rng.normal(size=(4, 3))
    _, _, gm, gs = sl.mean_std(a)
    h = 1e-6
    for j in range(3):
        ap, am = a.copy(), a.copy()
        ap[:, j] += h
        am[:, j] -= h
        mp, sp, _, _ = sl.mean_std(ap)
        mm, sm, _, _ = sl.mean_std(am)
        np.testing.assert_allclose(gm[:, j], (mp - mm) / (2 * h), rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(gs[:, j], (sp - sm) / (2 * h), rtol=1e-5, atol=1e-7)


def test_expected_mean_matches_monte_carlo_with_singular_state_cov():
    rng, X, gpr, model = _problem(seed=2)
    mu = X[7, :7]
    # A singular covariance: entries 3 and 4 move together (delta_d follows d).
    G = 0.4 * rng.normal(size=(7, 7))
    S = G @ G.T
    S[3, :] = S[4, :]
    S[:, 3] = S[:, 4]
    S[3, 3] = S[4, 4]
    a = rng.normal(size=(3, 3))
    sl = ActionSlice(model, mu, S, prune=0.0)
    m, g = sl.mean(a)
    w, V = np.linalg.eigh(S)
    root = V * np.sqrt(np.clip(w, 0, None))
    n_mc = 200_000
    z = rng.normal(size=(n_mc, 7)) @ root.T + mu
    for k in range(3):
        pred = gpr.predict(np.hstack([z, np.tile(a[k], (n_mc, 1))]))
        se = pred.std() / np.sqrt(n_mc)
        assert abs(m[k] - pred.mean()) < 5 * se + 1e-6, (m[k], pred.mean(), se)
    h = 1e-6
    for j in range(3):
        ap, am = a.copy(), a.copy()
        ap[:, j] += h
        am[:, j] -= h
        np.testing.assert_allclose(
            g[:, j], (sl.mean(ap)[0] - sl.mean(am)[0]) / (2 * h), rtol=1e-5, atol=1e-8
        )


def test_pruning_error_is_within_its_bound():
    rng, X, gpr, model = _problem(seed=3, n=200)
    s = X[0, :7]
    prune = 1e-3
    sl = ActionSlice(model, s, prune=prune)
    assert sl.n_active < sl.n_total  # something was dropped at this level
    a = rng.normal(size=(5, 3))
    m, _ = sl.mean(a)
    ref = gpr.predict(np.hstack([np.tile(s, (5, 1)), a]))
    bound = prune * model.signal_std**2 * np.abs(model.alpha).sum()
    assert np.all(np.abs(m - ref) <= bound)


def test_variance_on_nearest_points_is_an_upper_bound_that_tightens():
    rng, X, gpr, model = _problem(seed=4, n=150)
    s = X[10, :7] + 0.1 * rng.normal(size=7)
    a = rng.normal(size=(20, 3))
    _, ref_sd = gpr.predict(np.hstack([np.tile(s, (20, 1)), a]), return_std=True)
    prev = None
    for m in (10, 40, 100, 150):
        _, sd, _, _ = ActionSlice(model, s, with_variance=True, max_variance_points=m).mean_std(a)
        assert np.all(sd >= ref_sd - 1e-9)
        if prev is not None:  # more points: never a larger variance
            assert np.all(sd <= prev + 1e-9)
        prev = sd
    np.testing.assert_allclose(prev, ref_sd, rtol=1e-6, atol=1e-9)  # all points: exact


def test_variance_needs_a_fixed_state():
    _, X, _, model = _problem()
    with pytest.raises(ValueError, match="fixed state"):
        ActionSlice(model, X[0, :7], np.eye(7), with_variance=True)


def test_a_slice_of_a_gp_in_its_own_coordinates_takes_data_units():
    """A GP in scaled coordinates (inputs / their std, targets / their RMS, as Q's): the
    slice takes the data-unit state, state covariance and actions; its values are the
    GP's in its target units (data units / target scale), its gradients with respect to
    the data-unit action; ucb's gradient is that of m - delta sigma."""
    from drake_phri.gp import GaussianProcess, scaled_coordinates

    rng, X, _, model = _problem(seed=5)
    scale = np.array([0.05, 0.05, 0.05, 0.3, 0.3, 0.3, 0.5, 0.1, 0.1, 0.2])
    Xr = X * scale
    y = np.sin(X[:, 0]) - X[:, 9] + 0.1 * rng.normal(size=X.shape[0])
    gp = GaussianProcess(optimize=False)
    gp.set_hyperparameters(model.lengthscales, model.signal_std, model.noise_std)
    gp.set_data(Xr, 3.0 * y, scaled_coordinates(Xr, 3.0 * y))
    ts = gp.coordinates_.y_scale
    s, a = Xr[4, :7], Xr[4, 7:] + 0.3 * scale[7:] * rng.normal(size=(4, 3))
    sl = ActionSlice(gp.posterior(), s, with_variance=True, prune=0.0)
    m, sd, gm, gs = sl.mean_std(a)
    ref_m, ref_sd = gp.predict(np.hstack([np.tile(s, (4, 1)), a]), return_std=True)
    np.testing.assert_allclose(m * ts, ref_m, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(sd * ts, ref_sd, rtol=1e-6)
    h = 1e-7
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        mp, sp, _, _ = sl.mean_std(a + e)
        mm, sm, _, _ = sl.mean_std(a - e)
        np.testing.assert_allclose(gm[:, j], (mp - mm) / (2 * h), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(gs[:, j], (sp - sm) / (2 * h), rtol=1e-5, atol=1e-6)
    m2, sd2, g = sl.ucb(a, -0.5)
    np.testing.assert_array_equal(m2, m)
    np.testing.assert_array_equal(sd2, sd)
    np.testing.assert_allclose(g, gm + 0.5 * gs, rtol=1e-12, atol=1e-12)
    S = np.diag(scale[:7] ** 2) * 0.2  # a data-unit state covariance
    full = np.zeros((10, 10))
    full[:7, :7] = S
    expected = ActionSlice(gp.posterior(), s, S, prune=0.0).mean(a[:1])[0][0]
    want, _ = gp.expected_mean_and_gradient(np.concatenate([s, a[0]]), full)
    assert expected * ts == pytest.approx(want, rel=1e-9)
