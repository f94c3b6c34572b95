"""The closed loop on the simulated station: who brings the ball to the goal, and logs."""

import dataclasses
import shutil

import numpy as np
import pytest

from drake_phri import cli
from drake_phri.experiments.closed_loop import (
    build_closed_loop,
    goal_trajectory,
    parse_goal_steps,
    save_log,
    simulate_closed_loop,
)
from drake_phri.station.scenario import HumanPartnerConfig, Scenario, VisionConfig
from drake_phri.systems.ball_pd_controller import BallPDController
from drake_phri.systems.configs import EqualPartner, PassivePartner

GOAL, BAND, START = 0.7, 0.05, 0.3
DURATION = 12.0  # the goal is new at t = 0; reaching it by 10 s leaves >= 2 s of staying


def _scenario(role: str, seed: int = 1, **human) -> Scenario:
    scenario = Scenario()
    role = {"equal": EqualPartner(), "passive": PassivePartner()}[role]
    scenario.human = dataclasses.replace(HumanPartnerConfig(role=role, seed=seed), **human)
    scenario.vision = VisionConfig(noise_std=0.01, seed=seed)
    scenario.ball = dataclasses.replace(scenario.ball, initial_d=START)
    scenario.goal_steps = [[0.0, GOAL]]
    return scenario


def _settle_time(log) -> float:
    """The first control tick after which the true d stays within +-BAND of the goal."""
    outside = np.flatnonzero(np.abs(log["true_ball_state"][:, 0] - GOAL) > BAND)
    if outside.size == 0:
        return 0.0
    if outside[-1] == len(log["t"]) - 1:
        return np.inf
    return float(log["t"][outside[-1] + 1])


def _run(scenario, controller, duration=DURATION):
    loop = build_closed_loop(scenario, controller)
    simulator, log = simulate_closed_loop(loop, duration)
    return loop, simulator, log


@pytest.fixture(scope="module")
def pd_equal():
    return _run(_scenario("equal"), "pd")


@pytest.mark.slow
def test_pd_robot_and_equal_partner_reach_and_hold_a_new_goal(pd_equal):
    _, _, log = pd_equal
    assert _settle_time(log) <= 10.0
    assert np.all(np.isfinite(log["s"]))
    assert np.all(log["safety_status"] < 2)  # never zeroed for a bad value, stale or force
    # The partner really acted: it pushed the plank with more than its weight support.
    assert np.max(np.abs(log["human_force"][:, 5] - log["human_force"][0, 5])) > 1.0


@pytest.mark.slow
def test_equal_partner_alone_brings_the_ball_to_the_goal_itself():
    """With a robot that holds still, the equal partner's rest point is the goal: nothing
    in the station biases its hands' height (a feed-forward weight support on top of the
    arm's own compensation of the plank used to lift them 9 mm and leave the ball 0.05
    short of the goal)."""
    _, _, log = _run(_scenario("equal"), "passive", duration=20.0)
    tail = log["t"] >= 15.0
    error = log["true_ball_state"][tail, 0] - GOAL
    assert abs(np.mean(error)) < 0.02, np.mean(error)
    assert np.max(np.abs(error)) < BAND


@pytest.mark.slow
def test_passive_robot_and_passive_partner_do_not():
    _, _, log = _run(_scenario("passive"), "passive")
    assert _settle_time(log) > 10.0
    np.testing.assert_array_equal(log["a"], 0.0)


@pytest.mark.slow
def test_pd_robot_brings_the_ball_while_the_partner_looks_away():
    loop, simulator, log = _run(_scenario("equal", look_away=[[0.0, 100.0]]), "pd")
    assert _settle_time(log) <= 10.0
    human = loop.station.GetSubsystemByName("human_partner")
    context = human.GetMyContextFromRoot(simulator.get_context())
    assert human.GetOutputPort("reference").Eval(context)[2] == 0.0  # it never tilted


@pytest.mark.slow
def test_lost_vision_stops_the_robot_and_never_raises():
    scenario = _scenario("equal")
    scenario.vision = VisionConfig(dropout_probability=1.0, seed=4, hold_time=0.75)
    _, _, log = _run(scenario, "pd", duration=2.0)
    assert np.all(log["ball_measurement"][:, 2] == 0.0)  # every image dropped
    held = log["t"] <= 0.75  # the station's initial ball state, held as the estimate
    np.testing.assert_allclose(log["s"][held, 4], START)
    assert np.all(np.isnan(log["s"][~held, 3:6]))  # then no estimate: NaN in s
    np.testing.assert_array_equal(log["a"][~held], 0.0)  # and the PD stops
    assert np.all(np.isfinite(log["true_ball_state"]))


def test_log_rows_pair_each_state_with_the_decision_made_from_it(pd_equal):
    loop, _, log = pd_equal
    np.testing.assert_allclose(log["t"], np.arange(0.0, DURATION + 0.125, 0.25))
    assert log["a"].shape == (len(log["t"]), 3)
    replay = BallPDController(control_period=0.25, max_velocity=[0.1, 0.1, 0.2], plank_travel=1.0)
    context = replay.CreateDefaultContext()
    for s, a in zip(log["s"], log["a"], strict=True):
        replay.GetInputPort("state").FixValue(context, s)
        context.SetDiscreteState(replay.EvalUniquePeriodicDiscreteUpdate(context))
        np.testing.assert_allclose(replay.GetOutputPort("action").Eval(context), a, atol=1e-12)


def test_log_file_has_the_arrays_and_no_pickles(pd_equal, tmp_path):
    _, _, log = pd_equal
    path = tmp_path / "out" / "sim.npz"
    save_log(log, path)
    with np.load(path, allow_pickle=False) as data:
        assert set(data.files) >= {"t", "s", "a", "true_ball_state", "human_force"}
        np.testing.assert_array_equal(data["s"], log["s"])
    assert [p.name for p in path.parent.iterdir()] == ["sim.npz"]


def test_goal_steps_parse_and_hold():
    assert parse_goal_steps("0:0.3, 10:0.7") == [[0.0, 0.3], [10.0, 0.7]]
    goal = goal_trajectory([[0.0, 0.3], [10.0, 0.7]])
    assert [goal.value(t)[0, 0] for t in (0.0, 9.99, 10.0, 100.0)] == [0.3, 0.3, 0.7, 0.7]
    for bad, where in (("0:0.3,x", "entry 1"), ("0:1.5", r"\[0\]"), ("5:0.3,1:0.2", r"\[1\]")):
        with pytest.raises(ValueError, match=where):
            parse_goal_steps(bad)


def test_simulate_cli_runs_the_pd_loop_with_goal_steps_and_logs(tmp_path, capsys):
    log_path = tmp_path / "out" / "sim.npz"
    argv = ["simulate", "--scenario", "diagrams/sim_equal_partner.yaml", "--controller", "pd"]
    argv += ["--goal-steps", "0:0.3,1:0.6", "--duration", "2", "--log", str(log_path)]
    assert cli.main(argv) == 0
    assert "x real time" in capsys.readouterr().out
    with np.load(log_path, allow_pickle=False) as log:
        np.testing.assert_allclose(log["t"], np.arange(0.0, 2.125, 0.25))
        goal = log["s"][:, 4] - log["s"][:, 3]  # d - delta_d
        np.testing.assert_allclose(goal, np.where(log["t"] < 1.0, 0.3, 0.6), atol=1e-12)
        assert log["human_force"].shape == (9, 6) and log["a"].shape == (9, 3)
        assert np.any(log["a"] != 0.0)
    assert cli.main(argv[:-2] + ["--goal-steps", "0:0.3,x"]) == 2
    assert "--goal-steps entry 1" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz 'dot' not installed")
def test_render_closed_loop_diagram(tmp_path):
    svg = tmp_path / "closed_loop.svg"
    argv = ["render-diagram", "--diagram", "closed_loop", "--output", str(svg)]
    assert cli.main(argv + ["--scenario", "diagrams/sim_equal_partner.yaml"]) == 0
    text = svg.read_text()
    for name in ("sensorimotor_state", "controller", "safety_filter", "sim_goal", "goal_source"):
        assert name in text


@pytest.mark.parametrize("text,message", [
    ("-5:0.5", r"--goal-steps\[0\]: the time t must be finite and >= 0 s, got -5.0"),
    ("nan:0.5", r"--goal-steps\[0\]: the time t must be finite"),
    ("0:0.3,inf:0.5", r"--goal-steps\[1\]: the time t must be finite"),
    ("0:1.5", r"--goal-steps\[0\]: d_star must be in \[0, 1\], got 1.5"),
    ("0:0.3,0:0.5", r"--goal-steps\[1\]: times must increase"),
])
def test_goal_steps_errors_say_which_entry_and_what(text, message):
    from drake_phri.experiments.closed_loop import parse_goal_steps

    with pytest.raises(ValueError, match=message):
        parse_goal_steps(text)
