"""Costs (Monte Carlo), the action map (finite differences, bounds) and iRprop+."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from drake_phri.learning.actions import action_from_alpha, action_jacobian, alpha_from_action
from drake_phri.learning.costs import FORCE_WEIGHTS, QuadraticCost
from drake_phri.learning.rprop import RpropSettings, irprop_plus


def test_cost_of_a_state_is_the_weighted_square():
    c = QuadraticCost(FORCE_WEIGHTS)
    s = np.array([0.5, 0.9, 0.1, -0.2, 0.3, 0.4, 2.0])
    assert c(s) == pytest.approx(1.0 * 0.04 + 0.2 * 0.16 + 0.01 * 4.0)
    np.testing.assert_allclose(c(np.vstack([s, 2 * s])), [c(s), c(2 * s)])


@pytest.mark.parametrize(
    "cost",
    [
        QuadraticCost(FORCE_WEIGHTS),
        QuadraticCost(FORCE_WEIGHTS, (10.0, 20.0, 5.0), (0.8, 0.95, 0.0)),
    ],
    ids=["task", "with_pose_term"],
)
def test_expected_cost_matches_monte_carlo(cost):
    rng = np.random.default_rng(0)
    mu = rng.normal(size=7)
    G = 0.3 * rng.normal(size=(7, 7))
    S = G @ G.T
    samples = rng.multivariate_normal(mu, S, size=400_000)
    vals = cost(samples)
    assert abs(cost.expected(mu, S) - vals.mean()) < 5 * vals.std() / np.sqrt(len(vals))
    batch = cost.expected(np.vstack([mu, mu + 0.1]), np.stack([S, S]))
    assert batch[0] == pytest.approx(cost.expected(mu, S))


def test_pose_term_adds_the_weighted_squared_pose_offset():
    ref = np.array([0.8, 0.95, 0.01])
    c = QuadraticCost(FORCE_WEIGHTS, (10.0, 20.0, 5.0), ref)
    s = np.array([0.5, 0.9, 0.1, -0.2, 0.3, 0.4, 2.0])
    task = QuadraticCost(FORCE_WEIGHTS)(s)
    assert c(s) == pytest.approx(task + 10.0 * 0.09 + 20.0 * 0.0025 + 5.0 * 0.0081)
    # at the reference pose the pose term vanishes
    at_ref = s.copy()
    at_ref[:3] = ref
    assert c(at_ref) == pytest.approx(QuadraticCost(FORCE_WEIGHTS)(at_ref))


def test_cost_arrays_round_trip():
    c = QuadraticCost(FORCE_WEIGHTS, (10.0, 20.0, 0.0), (0.8, 0.95, -0.01))
    back = QuadraticCost.from_arrays(c.to_arrays("prior_"), "prior_")
    s = np.array([0.5, 0.9, 0.1, -0.2, 0.3, 0.4, 2.0])
    assert back(s) == c(s)
    with pytest.raises(KeyError):
        QuadraticCost.from_arrays({"prior_weights": c.weights}, "prior_")


def test_cost_rejects_bad_weights_and_states():
    with pytest.raises(ValueError, match="weights"):
        QuadraticCost([1.0, -1.0, 0.0])
    with pytest.raises(ValueError, match="7 entries"):
        QuadraticCost()(np.zeros(6))
    with pytest.raises(ValueError, match="pose_weights"):
        QuadraticCost(FORCE_WEIGHTS, (1.0, -2.0, 0.0))
    with pytest.raises(ValueError, match="pose_reference"):
        QuadraticCost(FORCE_WEIGHTS, (1.0, 1.0, 0.0), (0.0, np.nan, 0.0))


XI = np.array([0.1, 0.1, 0.2])


@given(st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3))
def test_action_map_stays_inside_bounds(alpha):
    a = action_from_alpha(np.array(alpha), XI)
    assert np.all(np.abs(a) <= XI)


def test_action_map_formula_derivative_and_inverse():
    alpha = np.linspace(-4, 4, 9)[:, None] * np.ones(3)
    a = action_from_alpha(alpha, XI)
    np.testing.assert_allclose(a, XI * (1 - np.exp(-alpha)) / (1 + np.exp(-alpha)), rtol=1e-12)
    h = 1e-6
    fd = (action_from_alpha(alpha + h, XI) - action_from_alpha(alpha - h, XI)) / (2 * h)
    np.testing.assert_allclose(action_jacobian(alpha, XI), fd, rtol=1e-7)
    np.testing.assert_allclose(alpha_from_action(a, XI), alpha, atol=1e-9)


def _rosenbrock(x):
    f = (1 - x[:, 0]) ** 2 + 10 * (x[:, 1] - x[:, 0] ** 2) ** 2
    g = np.stack(
        [
            -2 * (1 - x[:, 0]) - 40 * x[:, 0] * (x[:, 1] - x[:, 0] ** 2),
            20 * (x[:, 1] - x[:, 0] ** 2),
        ],
        axis=1,
    )
    return f, g


def test_irprop_reaches_the_scipy_minimum_from_several_starts():
    x0 = np.array([[-1.0, 1.0], [0.0, 0.0], [2.0, 2.0]])
    res = irprop_plus(_rosenbrock, x0, RpropSettings(max_iter=3000, step_tol=1e-12))
    ref = minimize(lambda x: _rosenbrock(x[None])[0][0], x0[0], method="BFGS").x
    np.testing.assert_allclose(res.x, np.tile(ref, (3, 1)), atol=1e-3)
    assert np.all(res.f < 1e-6)


def test_irprop_never_returns_worse_than_the_start():
    rng = np.random.default_rng(1)
    x0 = rng.normal(size=(20, 2)) * 3
    f0, _ = _rosenbrock(x0)
    res = irprop_plus(_rosenbrock, x0, RpropSettings(max_iter=5))
    assert np.all(res.f <= f0)


def test_irprop_undoes_a_worse_move_on_sign_change():
    calls = []

    def f(x):
        calls.append(x[0, 0])
        return (x[:, 0] - 0.25) ** 2, 2 * (x[:, 0:1] - 0.25)

    irprop_plus(f, np.zeros((1, 1)), RpropSettings(step0=0.6, max_iter=3, step_tol=0.0))
    # 0 -> 0.6 overshoots and is worse (0.1225 > 0.0625): undone -> 0, then half step 0.3.
    assert calls == pytest.approx([0.0, 0.6, 0.0, 0.3])


def test_irprop_keeps_a_better_move_on_sign_change():
    calls = []

    def f(x):
        calls.append(x[0, 0])
        return (x[:, 0] - 0.25) ** 2, 2 * (x[:, 0:1] - 0.25)

    irprop_plus(f, np.zeros((1, 1)), RpropSettings(step0=0.3, max_iter=3, step_tol=0.0))
    # 0 -> 0.3 overshoots but is better: kept, no move, then half step back to 0.15.
    assert calls == pytest.approx([0.0, 0.3, 0.3, 0.15])


@settings(max_examples=20, deadline=None)
@given(st.floats(0.01, 10.0))
def test_irprop_steps_stay_within_bounds(scale):
    seen = []

    def f(x):
        seen.append(x.copy())
        return scale * np.sum(x**2, axis=1), 2 * scale * x

    irprop_plus(f, np.full((1, 2), 3.0), RpropSettings(max_iter=60, step_tol=0.0))
    steps = np.abs(np.diff(np.array(seen)[:, 0, :], axis=0))
    assert np.all(steps <= 50.0 + 1e-12)


@pytest.mark.parametrize("bad", [[0.1, 0.1], [0.1, 0.0, 0.2], [0.1, -0.1, 0.2],
                                 [0.1, float("inf"), 0.2], [0.1, float("nan"), 0.2]])
def test_check_max_velocity_is_the_one_check_of_every_system_that_clamps_by_xi(bad):
    from drake_phri.learning.actions import check_max_velocity
    from drake_phri.systems.ball_pd_controller import BallPDController
    from drake_phri.systems.safety_filter import SafetyFilter

    np.testing.assert_array_equal(check_max_velocity((0.1, 0.1, 0.2)), [0.1, 0.1, 0.2])
    with pytest.raises(ValueError, match=r"^SafetyFilter: max_velocity: needs 3 finite"):
        check_max_velocity(bad, "SafetyFilter")
    with pytest.raises(ValueError, match=r"^BallPDController: max_velocity"):
        BallPDController(0.25, max_velocity=bad)
    with pytest.raises(ValueError, match=r"^SafetyFilter: max_velocity"):
        SafetyFilter(bad, 0.25, 60.0)
