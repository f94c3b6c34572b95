"""BallPDController: LQR gains against independent references, signs, clipping, NaN."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from drake_phri.systems.ball_pd_controller import (
    BallPDController,
    lqr_gains,
    roll_gain,
    sampled_ball_model,
)

T = 0.25
XI = (0.1, 0.1, 0.2)  # the scenario's command_limits.max_velocity
C = 5.0 / 7.0 * 9.81  # plank travel 1 m


def _decide(controller, context, s):
    """One decision from state s (what the Simulator does at each control tick)."""
    controller.GetInputPort("state").FixValue(context, np.asarray(s, dtype=float))
    context.SetDiscreteState(controller.EvalUniquePeriodicDiscreteUpdate(context))
    action = np.asarray(controller.GetOutputPort("action").Eval(context)).copy()
    return action, controller.GetOutputPort("invalid_input").Eval(context)[0]


def test_sampled_model_matches_ode_integration():
    ad, bd = sampled_ball_model(C, T)
    rng = np.random.default_rng(0)
    for _ in range(3):
        x0, u = rng.normal(size=3), rng.normal()
        sol = solve_ivp(lambda t, x, u=u: [x[1], C * x[2], u], (0, T), x0, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(ad @ x0 + bd[:, 0] * u, sol.y[:, -1], atol=1e-8)


def test_lqr_gains_match_riccati_value_iteration():
    q, r = np.diag([1.0, 1.0, 1.0]), 3.0
    ad, bd = sampled_ball_model(C, T)
    p = q.copy()
    for _ in range(5000):  # the Riccati difference equation, iterated to its fixed point
        k = np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)
        p = q + ad.T @ p @ (ad - bd @ k)
    np.testing.assert_allclose(lqr_gains(C, T, (1.0, 1.0, 1.0), r), k[0], rtol=1e-6)
    assert np.max(np.abs(np.linalg.eigvals(ad - bd @ k))) < 1.0


def test_roll_gain_solid_and_hollow():
    assert roll_gain(2.0) == pytest.approx(5 / 7 * 9.81 / 2.0)
    assert roll_gain(1.0, hollow=True) == pytest.approx(3 / 5 * 9.81)
    with pytest.raises(ValueError, match="plank_travel"):
        roll_gain(0.0)


@pytest.mark.parametrize("step", [0.1, 0.4])
def test_tuning_claims_on_the_nonlinear_sampled_model(step):
    """The docstring's numbers: no overshoot, in the +-5 % band of the step within 3.5 s."""
    controller = BallPDController(control_period=T, max_velocity=XI)
    context = controller.CreateDefaultContext()
    goal = 0.3 + step
    y = np.array([0.3, 0.0, 0.0])  # d, d_dot, theta (a level plank, ball at rest)
    errors, times = [], []
    for k in range(60):
        s = [0.5, 1.0, y[2], y[0] - goal, y[0], y[1], 0.0]
        action, _ = _decide(controller, context, s)
        theta_dot = action[2]
        assert abs(theta_dot) <= 0.1 + 1e-12  # z_dot = L theta_dot must fit 0.1 m/s
        sol = solve_ivp(
            lambda t, y, u=theta_dot: [y[1], C * np.sin(y[2]), u], (0, T), y, rtol=1e-9, atol=1e-11
        )
        y = sol.y[:, -1]
        errors.append(y[0] - goal)
        times.append((k + 1) * T)
    errors = np.array(errors)
    overshoot = max(0.0, errors.max()) / step
    outside = np.flatnonzero(np.abs(errors) > 0.05 * step)
    settle = times[outside[-1]] if outside.size else 0.0
    assert overshoot < 0.01
    assert settle <= 3.5
    assert abs(errors[-1]) < 1e-3


def test_signs_ball_beyond_goal_raises_the_human_end():
    controller = BallPDController(control_period=T, max_velocity=XI)
    context = controller.CreateDefaultContext()
    action, invalid = _decide(controller, context, [0.5, 1.0, 0.0, 0.2, 0.7, 0.0, 0.0])
    assert invalid == 0.0
    assert action[2] < 0.0  # negative pitch about Y lifts the +x (human) end
    # The plank turns about the human's grip (pivot 1): the robot's end goes down.
    assert action[1] == pytest.approx(1.0 * action[2])
    controller = BallPDController(control_period=T, max_velocity=XI, pivot=0.5)
    context = controller.CreateDefaultContext()
    half, _ = _decide(controller, context, [0.5, 1.0, 0.0, 0.2, 0.7, 0.0, 0.0])
    assert half[1] == pytest.approx(0.5 * half[2])
    assert action[0] == 0.0


def test_clipped_to_xi_and_holds_the_latched_position():
    controller = BallPDController(control_period=T, max_velocity=XI)
    context = controller.CreateDefaultContext()
    _decide(controller, context, [0.5, 1.0, 0.0, 0.0, 0.5, 0.0, 0.0])  # latch x0, z0
    action, _ = _decide(controller, context, [0.9, 1.0, 0.0, -5.0, 0.5, -5.0, 0.0])
    np.testing.assert_allclose(action, [-0.1, 0.1, 0.1])  # pitch rate: 0.1 m/s / 1 m
    controller = BallPDController(control_period=T, max_velocity=XI, pivot=0.0)
    context = controller.CreateDefaultContext()
    _decide(controller, context, [0.5, 1.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    action, _ = _decide(controller, context, [0.5, 1.2, 0.0, -5.0, 0.5, -5.0, 0.0])
    np.testing.assert_allclose(action, [0.0, -0.1, 0.2])  # no pivot motion: full xi


@pytest.mark.parametrize("entry", range(7))
def test_nan_state_gives_zero_action_then_recovers(entry):
    controller = BallPDController(control_period=T, max_velocity=XI)
    context = controller.CreateDefaultContext()
    s = np.array([0.5, 1.0, 0.0, 0.3, 0.8, 0.0, 1.0])
    good, _ = _decide(controller, context, s)
    bad = s.copy()
    bad[entry] = np.inf if entry % 2 else np.nan
    action, invalid = _decide(controller, context, bad)
    np.testing.assert_array_equal(action, np.zeros(3))
    assert invalid == 1.0
    again, invalid = _decide(controller, context, s)
    assert invalid == 0.0
    np.testing.assert_allclose(again, good)


def test_bad_constructor_arguments_name_the_argument():
    with pytest.raises(ValueError, match="max_velocity"):
        BallPDController(control_period=T, max_velocity=(0.1, 0.1))
    with pytest.raises(ValueError, match="pivot"):
        BallPDController(control_period=T, max_velocity=XI, pivot=1.5)
    with pytest.raises(ValueError, match="control_period"):
        BallPDController(control_period=0.0, max_velocity=XI)
