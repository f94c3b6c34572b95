"""Marginal-likelihood fitting: restarts keep the best, bounds hold, ARD relevance, seeds."""

import warnings

import numpy as np
import pytest
from _gp_data import smooth_data
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C

from drake_phri.gp import GaussianProcess, HyperparameterBoundWarning


def two_mode_data():
    """1-D data whose LML has a 'signal' mode and an 'everything is noise' mode."""
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 5, size=(25, 1))
    return X, 0.5 * np.sin(3 * X[:, 0]) + 0.1 * rng.normal(size=25)


def test_restarts_keep_the_best_run():
    """First run starts in the noise mode and stays there; a middle restart finds the signal
    mode, the last one does not: the fitted GP must hold the middle run's optimum."""
    X, y = two_mode_data()
    gp = GaussianProcess(n_restarts=4, seed=0)
    gp.set_hyperparameters([50.0], 0.3, 0.5)  # first start: long lengthscale, high noise
    gp.fit(X, y)
    lmls = np.array([r["log_marginal_likelihood"] for r in gp.optimizer_runs_])
    assert len(lmls) == 5
    best = int(np.argmax(lmls))
    # the constructed case: best is neither the first nor the last run, and it matters
    assert 0 < best < 4
    assert lmls[0] < lmls[best] - 5 and lmls[-1] < lmls[best] - 5
    assert gp.log_marginal_likelihood_ == pytest.approx(lmls[best], abs=1e-9)
    np.testing.assert_allclose(gp.log_theta_, gp.optimizer_runs_[best]["log_theta"], rtol=1e-12)
    # the stored factorisation belongs to those hyperparameters
    assert gp.log_marginal_likelihood() == pytest.approx(
        gp.log_marginal_likelihood(gp.log_theta_), abs=1e-9
    )
    assert gp.noise_std_ < 0.2 and gp.lengthscales_[0] < 2.0

    stuck = GaussianProcess(n_restarts=0, seed=0)
    stuck.set_hyperparameters([50.0], 0.3, 0.5)
    with pytest.warns(HyperparameterBoundWarning, match=r"lengthscales\[0\] = 1e\+03 at its upper"):
        stuck.fit(X, y)  # "everything is noise": an infinitely long lengthscale
    assert stuck.log_marginal_likelihood_ < gp.log_marginal_likelihood_ - 5


def test_fit_reaches_sklearn_optimum_and_is_seeded():
    X, y = smooth_data(60, 3, seed=1)
    gp = GaussianProcess(n_restarts=2, seed=3).fit(X, y)
    kernel = C(1.0, (1e-6, 1e6)) * RBF(np.ones(3), (1e-2, 1e3)) + WhiteKernel(1.0, (1e-8, 1e4))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        sk = GaussianProcessRegressor(kernel, alpha=0.0, n_restarts_optimizer=2, random_state=0)
        sk.fit(X, y)
    assert gp.log_marginal_likelihood_ >= sk.log_marginal_likelihood_value_ - 1e-3
    # its own LML at its optimum is consistent and the gradient there is ~0 (unless at a bound)
    _, grad = gp.log_marginal_likelihood(eval_gradient=True)
    assert np.max(np.abs(grad)) < 1e-2
    again = GaussianProcess(n_restarts=2, seed=3).fit(X, y)
    np.testing.assert_array_equal(again.log_theta_, gp.log_theta_)


def test_bounds_hold_and_ard_relevance():
    """An irrelevant input gets a long lengthscale (low relevance), clipped at its bound."""
    rng = np.random.default_rng(2)
    X = rng.uniform(-2, 2, size=(80, 3))
    y = np.sin(2 * X[:, 0]) + 0.3 * X[:, 1] + 0.02 * rng.normal(size=80)
    bounds = (0.05, 20.0)
    gp = GaussianProcess(n_restarts=1, seed=0, lengthscale_bounds=bounds).fit(X, y)
    assert np.all(gp.lengthscales_ >= bounds[0] - 1e-12)
    assert np.all(gp.lengthscales_ <= bounds[1] * (1 + 1e-12))
    assert gp.lengthscales_[2] == pytest.approx(bounds[1], rel=1e-6)
    rel = gp.relevance()
    np.testing.assert_allclose(rel, 1.0 / gp.lengthscales_)
    assert rel[0] > rel[1] > rel[2]
    lo, hi = gp.noise_std_bounds_
    assert lo <= gp.noise_std_ <= hi


def test_noise_floor_is_the_lower_noise_bound():
    X = np.linspace(0, 1, 12)[:, None]
    y = np.sin(3 * X[:, 0])  # noiseless: the optimiser pushes sn to its floor
    gp = GaussianProcess(n_restarts=0, noise_std_bounds=(1e-3, 1.0)).fit(X, y)
    assert gp.noise_std_ == pytest.approx(1e-3, rel=1e-6)


def test_optimize_false_and_set_data_keep_given_hyperparameters():
    X, y = smooth_data(20, 3, seed=4)
    gp = GaussianProcess(optimize=False)
    gp.set_hyperparameters([0.5, 1.0, 2.0], 1.3, 0.2)
    gp.fit(X, y)
    np.testing.assert_allclose(gp.lengthscales_, [0.5, 1.0, 2.0])
    assert (gp.signal_std_, gp.noise_std_) == (1.3, 0.2)
    assert not hasattr(gp, "optimizer_runs_")
    other = GaussianProcess()
    other.set_hyperparameters(0.7, 1.0, 0.1)  # scalar lengthscale broadcasts to D
    other.set_data(X, y)
    np.testing.assert_allclose(other.lengthscales_, [0.7] * 3)
    # set_hyperparameters on a GP with data refactorises
    lml = other.log_marginal_likelihood_
    other.set_hyperparameters([0.5, 1.0, 2.0], 1.3, 0.2)
    assert other.log_marginal_likelihood_ == pytest.approx(gp.log_marginal_likelihood_, 1e-12)
    assert other.log_marginal_likelihood_ != lml
