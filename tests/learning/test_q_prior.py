"""QPrior: Q's prior mean m0(s, a) against its definition, Monte Carlo and finite differences."""

import numpy as np
import pytest

from drake_phri.learning.costs import FORCE_WEIGHTS, QuadraticCost
from drake_phri.learning.q_prior import QPrior

COST = QuadraticCost(FORCE_WEIGHTS, (20.0, 30.0, 5.0), (0.8, 0.95, 0.01))
PRIOR = QPrior(COST, 1.0 / 0.8, 0.25)
STATE = np.array([0.83, 0.93, -0.04, 0.1, 0.6, -0.2, 1.5])


def _gaussian(seed: int):
    rng = np.random.default_rng(seed)
    G = 0.05 * rng.normal(size=(7, 7))
    return STATE + 0.01 * rng.normal(size=7), G @ G.T


def test_prior_is_the_cost_at_the_pose_the_command_reaches():
    a = np.array([0.05, -0.08, 0.15])
    moved = STATE.copy()
    moved[:3] += 0.25 * a
    assert PRIOR(np.r_[STATE, a]) == pytest.approx(COST(moved) / 0.8, rel=1e-12)
    batch = PRIOR(np.vstack([np.r_[STATE, a], np.r_[STATE, 0 * a]]))
    assert batch[1] == pytest.approx(COST(STATE) / 0.8, rel=1e-12)
    # period 0: the cost of staying in s, whatever the action
    assert QPrior(COST, 1.25, 0.0)(np.r_[STATE, a]) == pytest.approx(1.25 * COST(STATE))


def test_expected_prior_over_actions_matches_monte_carlo():
    mean, cov = _gaussian(0)
    f = PRIOR.over_actions(mean, cov)
    rng = np.random.default_rng(1)
    n = 200_000
    samples = rng.multivariate_normal(mean, cov, size=n)
    for a in (np.zeros(3), np.array([0.1, -0.1, 0.2]), np.array([-0.03, 0.07, -0.11])):
        vals = PRIOR(np.hstack([samples, np.tile(a, (n, 1))]))
        value, _ = f(a[None])
        assert abs(value[0] - vals.mean()) < 5 * vals.std() / np.sqrt(n)


def test_prior_gradient_matches_finite_differences():
    mean, cov = _gaussian(2)
    for state_cov in (None, cov):
        f = PRIOR.over_actions(mean, state_cov)
        a = np.array([[0.02, -0.05, 0.12], [-0.09, 0.01, -0.15]])
        _, grad = f(a)
        h = 1e-6
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            fd = (f(a + e)[0] - f(a - e)[0]) / (2 * h)
            np.testing.assert_allclose(grad[:, j], fd, rtol=1e-6, atol=1e-9)


def test_zero_prior_and_round_trip():
    zero = QPrior(COST, 0.0, 0.25)
    assert zero(np.r_[STATE, 0.1, 0.1, 0.1]) == 0.0
    value, grad = zero.over_actions(STATE)(np.ones((2, 3)))
    np.testing.assert_array_equal(value, 0.0)
    np.testing.assert_array_equal(grad, 0.0)
    back = QPrior.from_arrays(PRIOR.to_arrays())
    x = np.r_[STATE, 0.05, -0.02, 0.1]
    assert back(x) == PRIOR(x)
    with pytest.raises(KeyError):
        QPrior.from_arrays({k: v for k, v in PRIOR.to_arrays().items() if k != "prior_period"})
    with pytest.raises(ValueError, match="period"):
        QPrior(COST, 1.0, -0.25)
