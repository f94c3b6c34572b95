"""Hyperparameter bounds scale with the data, and an optimum on a bound is warned about.

The references: the same fit on unscaled data (the problem is the same in the data's units),
and scikit-learn's log marginal likelihood and its gradient at our fitted hyperparameters.
"""

import warnings

import numpy as np
import pytest
from _gp_data import smooth_data
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C

from drake_phri.gp import GaussianProcess, HyperparameterBoundWarning, order_of_magnitude
from drake_phri.gp.likelihood import (
    DEFAULT_LENGTHSCALE_BOUNDS,
    DEFAULT_NOISE_STD_BOUNDS,
    DEFAULT_SIGNAL_STD_BOUNDS,
)

FIXED = {  # the defaults as absolute numbers: what every fit used before bounds scaled
    "lengthscale_bounds": DEFAULT_LENGTHSCALE_BOUNDS,
    "signal_std_bounds": DEFAULT_SIGNAL_STD_BOUNDS,
    "noise_std_bounds": DEFAULT_NOISE_STD_BOUNDS,
}
SCALINGS = [  # (input scale per column, target scale)
    (np.array([1e6, 1e6, 1e6]), 1e-6),
    (np.array([1e-6, 1e-6, 1e-6]), 1e6),
    (np.array([1e6, 1.0, 1e-3]), 1e-6),
]


@pytest.fixture(scope="module")
def unscaled():
    X, y = smooth_data(60, 3, seed=1)
    Xs = np.random.default_rng(2).normal(size=(10, 3))
    gp = GaussianProcess(n_restarts=2, seed=3).fit(X, y)
    return X, y, Xs, gp


def test_order_of_magnitude():
    np.testing.assert_array_equal(
        order_of_magnitude([1.0, 0.4, 3.1, 3.3, 2.5e6, 1.2e-6, 0.0]),
        [1.0, 1.0, 1.0, 10.0, 1e6, 1e-6, 1.0],
    )


def test_default_bounds_are_the_fixed_numbers_for_unit_scale_data(unscaled):
    X, y, _, gp = unscaled
    fixed = GaussianProcess(n_restarts=2, seed=3, **FIXED).fit(X, y)
    np.testing.assert_array_equal(gp.lengthscale_bounds_, [DEFAULT_LENGTHSCALE_BOUNDS] * 3)
    assert gp.signal_std_bounds_ == DEFAULT_SIGNAL_STD_BOUNDS
    assert gp.noise_std_bounds_ == DEFAULT_NOISE_STD_BOUNDS
    np.testing.assert_array_equal(gp.log_theta_, fixed.log_theta_)  # the same fit, bit for bit


@pytest.mark.parametrize("sx, sy", SCALINGS)
def test_fit_on_scaled_data_equals_the_fit_on_unscaled_data(unscaled, sx, sy):
    X, y, Xs, gp0 = unscaled
    gp = GaussianProcess(n_restarts=2, seed=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", HyperparameterBoundWarning)  # an interior optimum
        gp.fit(X * sx, y * sy)
    np.testing.assert_allclose(gp.lengthscale_bounds_, np.outer(sx, DEFAULT_LENGTHSCALE_BOUNDS))
    np.testing.assert_allclose(gp.noise_std_bounds_, np.multiply(DEFAULT_NOISE_STD_BOUNDS, sy))
    np.testing.assert_allclose(gp.lengthscales_ / sx, gp0.lengthscales_, rtol=1e-4)
    np.testing.assert_allclose(gp.signal_std_ / sy, gp0.signal_std_, rtol=1e-4)
    np.testing.assert_allclose(gp.noise_std_ / sy, gp0.noise_std_, rtol=1e-4)
    # log p(y s) = log p(y) - N log s
    assert gp.log_marginal_likelihood_ + len(y) * np.log(sy) == pytest.approx(
        gp0.log_marginal_likelihood_, abs=1e-6
    )
    m, s = gp.predict(Xs * sx, return_std=True)
    m0, s0 = gp0.predict(Xs, return_std=True)
    np.testing.assert_allclose(m / sy, m0, rtol=1e-4, atol=1e-4 * np.max(np.abs(m0)))
    np.testing.assert_allclose(s / sy, s0, rtol=1e-4)

    # scikit-learn at our hyperparameters on the scaled data: the same LML and predictions,
    # and a zero gradient (our optimum is its optimum)
    kernel = C(gp.signal_std_**2, "fixed") * RBF(gp.lengthscales_, "fixed") + WhiteKernel(
        gp.noise_std_**2, "fixed"
    )
    sk = GaussianProcessRegressor(kernel, alpha=0.0, optimizer=None).fit(X * sx, y * sy)
    free = C(gp.signal_std_**2) * RBF(gp.lengthscales_) + WhiteKernel(gp.noise_std_**2)
    sk_free = GaussianProcessRegressor(free, alpha=0.0, optimizer=None).fit(X * sx, y * sy)
    lml_sk, grad_sk = sk_free.log_marginal_likelihood(sk_free.kernel_.theta, eval_gradient=True)
    assert gp.log_marginal_likelihood_ == pytest.approx(lml_sk, rel=1e-9)
    assert np.max(np.abs(grad_sk)) < 1e-2
    m_sk, s_sk = sk.predict(Xs * sx, return_std=True)
    m1, s1 = gp.predict(Xs * sx, return_std=True, include_noise=True)
    np.testing.assert_allclose(m1, m_sk, rtol=1e-8, atol=1e-10 * np.max(np.abs(m_sk)))
    np.testing.assert_allclose(s1, s_sk, rtol=1e-8)


def test_fixed_bounds_on_scaled_data_fit_to_nothing_and_warn(unscaled):
    """The issue's case: with the bounds as absolute numbers, X x 1e6 and y x 1e-6 put every
    hyperparameter on a bound (the GP predicts zero); warn_at_bounds says which, and where."""
    X, y, Xs, gp0 = unscaled
    gp = GaussianProcess(n_restarts=2, seed=3, warn_at_bounds=True, **FIXED)
    with pytest.warns(HyperparameterBoundWarning) as record:
        gp.fit(X * 1e6, y * 1e-6)
    assert len(record) == 1 and record[0].filename == __file__
    message = str(record[0].message)
    for part in ["lengthscales[0] = 1e+03 at its upper bound",
                 "lengthscales[1] = 1e+03 at its upper bound",
                 "lengthscales[2] = 1e+03 at its upper bound",
                 "signal_std = 0.001 at its lower bound",
                 "noise_std = 0.0001 at its lower bound"]:
        assert part in message
    m0 = gp0.predict(Xs)
    assert np.max(np.abs(gp.predict(Xs * 1e6) / 1e-6 - m0)) > 0.5 * np.max(np.abs(m0))
    # given bounds are the caller's constraints: no warning unless asked
    quiet = GaussianProcess(n_restarts=2, seed=3, **FIXED)
    with warnings.catch_warnings():
        warnings.simplefilter("error", HyperparameterBoundWarning)
        quiet.fit(X * 1e6, y * 1e-6)
    np.testing.assert_array_equal(quiet.log_theta_, gp.log_theta_)


def test_optimum_on_a_default_bound_warns_naming_it():
    """An irrelevant input's lengthscale runs to the upper bound, noiseless targets' noise
    to the lower one; each is named. warn_at_bounds=False silences it."""
    rng = np.random.default_rng(2)
    X = rng.uniform(-2, 2, size=(80, 3)) * np.array([1.0, 1.0, 1e6])
    y = np.sin(2 * X[:, 0]) + 0.3 * X[:, 1]  # no noise, x_2 irrelevant
    with pytest.warns(HyperparameterBoundWarning) as record:
        gp = GaussianProcess(n_restarts=1, seed=0).fit(X, y)
    message = str(record[0].message)
    assert "lengthscales[2] = 1e+09 at its upper bound" in message  # 1e3 x the column's 1e6
    assert "noise_std = 0.0001 at its lower bound" in message
    assert "lengthscales[0]" not in message and "signal_std" not in message
    assert gp.lengthscales_[2] == pytest.approx(1e9, rel=1e-5)
    # only the bounds left to the defaults are checked by default
    with pytest.warns(HyperparameterBoundWarning) as record:
        given = GaussianProcess(n_restarts=1, seed=0, lengthscale_bounds=(1e-2, 1e9)).fit(X, y)
    assert given.lengthscales_[2] == pytest.approx(1e9, rel=1e-5)
    assert "lengthscales" not in str(record[0].message)
    assert "noise_std = 0.0001 at its lower bound" in str(record[0].message)
    with warnings.catch_warnings():
        warnings.simplefilter("error", HyperparameterBoundWarning)
        GaussianProcess(n_restarts=1, seed=0, warn_at_bounds=False).fit(X, y)
