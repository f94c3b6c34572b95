"""SensorimotorState: s is assembled exactly as docs/architecture.md says; NaN never raises."""

import numpy as np
import pytest

from drake_phri.systems.sensorimotor_state import STATE_NAMES, SensorimotorState


def _evaluate(ee_pose, wrench, ball, goal):
    system = SensorimotorState()
    context = system.CreateDefaultContext()
    system.GetInputPort("ee_pose").FixValue(context, ee_pose)
    system.GetInputPort("wrist_wrench").FixValue(context, wrench)
    system.GetInputPort("ball_measurement").FixValue(context, ball)
    system.GetInputPort("goal").FixValue(context, [goal])
    state = system.GetOutputPort("state").Eval(context)
    valid = system.GetOutputPort("valid").Eval(context)[0]
    return np.asarray(state), valid


def test_ports_and_names():
    system = SensorimotorState()
    sizes = {
        system.get_input_port(i).get_name(): system.get_input_port(i).size()
        for i in range(system.num_input_ports())
    }
    assert sizes == {"ee_pose": 3, "wrist_wrench": 6, "ball_measurement": 3, "goal": 1}
    assert system.GetOutputPort("state").size() == 7 == len(STATE_NAMES)


@pytest.mark.parametrize("seed", range(5))
def test_state_matches_the_definition(seed):
    rng = np.random.default_rng(seed)
    ee_pose = rng.normal(size=3)
    wrench = rng.normal(scale=5.0, size=6)
    d, d_dot, goal = rng.uniform(0, 1), rng.normal(), rng.uniform(0, 1)
    state, valid = _evaluate(ee_pose, wrench, [d, d_dot, 1.0], goal)
    # Written out entry by entry from docs/architecture.md, not with the module's helper.
    expected = [
        ee_pose[0],
        ee_pose[1],
        ee_pose[2],
        d - goal,
        d,
        d_dot,
        abs(wrench[0]) + abs(wrench[1]) + abs(wrench[2]),
    ]
    np.testing.assert_allclose(state, expected, rtol=0, atol=1e-12)
    assert valid == 1.0


def test_forces_do_not_enter_tau():
    state, _ = _evaluate([0, 0, 0], [1.0, -2.0, 0.5, 100.0, -50.0, 30.0], [0.5, 0, 1], 0.5)
    assert state[6] == pytest.approx(3.5)


def test_invalid_ball_flag_keeps_the_held_estimate_and_clears_valid():
    state, valid = _evaluate([0.5, 1.0, 0.0], np.zeros(6), [0.4, -0.1, 0.0], 0.3)
    assert valid == 0.0
    np.testing.assert_allclose(state[3:6], [0.1, 0.4, -0.1])


@pytest.mark.parametrize(
    "port, nan_entries",
    [("ee_pose", [0, 1, 2]), ("wrist_wrench", [6]), ("ball_measurement", [3, 4, 5]), ("goal", [3])],
)
def test_nan_in_any_port_gives_nan_only_where_it_enters(port, nan_entries):
    inputs = {
        "ee_pose": [0.5, 1.0, 0.1],
        "wrist_wrench": np.ones(6),
        "ball_measurement": [0.4, 0.0, 1.0],
        "goal": 0.5,
    }
    if port == "goal":
        inputs["goal"] = np.nan
    else:
        inputs[port] = np.full(len(inputs[port]), np.nan)
    state, valid = _evaluate(
        inputs["ee_pose"], inputs["wrist_wrench"], inputs["ball_measurement"], inputs["goal"]
    )
    assert valid == 0.0
    assert sorted(np.flatnonzero(np.isnan(state)).tolist()) == nan_entries
