"""The forward model in the simulated closed loop: nothing else changes (bit for bit), the
logged prediction is the model's from the previous state and the command sent, the
monitor's share is its rule's, it notices the leader partner, and evaluate finds, uses and
reports a policy's own model.

One training run (train's defaults, one iteration on the equal partner: an exploration of
160 periods, its forward model and policy) serves every test.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix

from drake_phri import cli
from drake_phri.experiments.closed_loop import (
    FORWARD_MODEL_LOG_FIELDS,
    build_closed_loop,
    simulate_closed_loop,
)
from drake_phri.experiments.collection import executed_actions
from drake_phri.experiments.controllers import LearnedPolicy, controller_system
from drake_phri.experiments.scene_check import animation_tracks, object_paths
from drake_phri.experiments.train import TrainingRun
from drake_phri.learning.artifacts import load_npz
from drake_phri.learning.config import LearningConfig
from drake_phri.learning.forward_model import ForwardModel
from drake_phri.station.forward_model_side import (
    forward_model_for_policy,
    resolve_forward_model,
)
from drake_phri.station.scenario import load_scenario
from drake_phri.systems import model_monitor as mm
from drake_phri.systems.predicted_ball_band import BALL, BAND
from drake_phri.systems.predicted_ball_band import DEFAULT_PREFIX as PREFIX

EQUAL = "diagrams/sim_equal_partner.yaml"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("train") / "equal"
    training = TrainingRun(out, load_scenario(EQUAL), EQUAL, LearningConfig())
    training.run(1, training.start_or_resume(False))
    return out


def _loop(run, scenario_path, duration, with_model=True, goal_steps=None):
    scenario = load_scenario(scenario_path)
    model = ForwardModel.load(run / "iter_000" / "forward_model.npz", scenario.control_period)
    system = controller_system(LearnedPolicy(str(run / "policy.npz")), scenario, 0)
    loop = build_closed_loop(scenario, system, goal_steps=goal_steps,
                             forward_model=model if with_model else None)
    return model, simulate_closed_loop(loop, duration)[1]


def test_the_trajectory_is_bit_identical_with_and_without_the_model(run):
    goals = [[0.0, 0.3], [1.0, 0.7]]
    _, plain = _loop(run, EQUAL, 6.0, with_model=False, goal_steps=goals)
    _, wired = _loop(run, EQUAL, 6.0, goal_steps=goals)
    assert set(wired) == set(plain) | set(FORWARD_MODEL_LOG_FIELDS)
    for name in plain:
        assert plain[name].shape == wired[name].shape, name
        assert np.array_equal(plain[name], wired[name], equal_nan=True), name


def test_row_k_holds_the_prediction_of_s_k_from_s_k_minus_1_and_the_command_sent(run):
    model, log = _loop(run, EQUAL, 5.0, goal_steps=[[0.0, 0.35], [1.0, 0.65]])
    s, status = log["s"], log["safety_status"].reshape(-1)
    assert np.all(np.isnan(log["predicted_mean"][0]))  # no prediction before the first tick
    xi = load_scenario(EQUAL).command_limits.max_velocity
    commands = executed_actions(log["a"][:-1], status, xi)
    mean, cov = model.predict_batch(s[:-1], commands)
    np.testing.assert_allclose(log["predicted_mean"][1:], mean, rtol=1e-12, atol=1e-15)
    std = np.sqrt(np.einsum("kii->ki", cov))
    np.testing.assert_allclose(log["predicted_std"][1:], std, rtol=1e-12, atol=1e-15)
    # The monitor's share: the pose entries' misses over the periods so far (< WINDOW).
    misses = np.abs(s[1:, :3] - mean[:, :3]) > 2 * std[:, :3]
    expected = np.cumsum(misses.mean(axis=1)) / np.arange(1, len(misses) + 1)
    np.testing.assert_allclose(log["miss_share"][1:, 0], expected, rtol=0, atol=1e-12)
    assert np.isnan(log["miss_share"][0, 0]) and not log["partner_changed"].any()


def test_the_equal_partner_s_model_notices_the_leader_from_the_first_full_window(run):
    _, leader = _loop(run, "diagrams/sim_leader_partner.yaml", 20.0)
    flag, t = leader["partner_changed"][:, 0], leader["t"]
    fired = t[np.flatnonzero(flag)[0]]
    assert mm.WINDOW * 0.25 <= fired <= 20.0  # the window is full at t = 10 s
    assert np.all(flag[t >= fired] == 1.0) and not flag[t < fired].any()
    _, equal = _loop(run, EQUAL, 20.0)
    # The leader's outcomes leave the band far more often than the partner's own (measured
    # 0.29 against 0.14).
    assert np.nanmean(leader["miss_share"]) > 1.5 * np.nanmean(equal["miss_share"])


def test_a_policy_s_own_model_is_its_iteration_s(run, tmp_path):
    assert forward_model_for_policy(run / "policy.npz") == run / "iter_000" / "forward_model.npz"
    assert forward_model_for_policy(run / "iter_000" / "policy.npz") == (
        run / "iter_000" / "forward_model.npz"
    )
    assert resolve_forward_model("none", run / "policy.npz") is None
    assert resolve_forward_model("x.npz", run / "policy.npz").name == "x.npz"
    assert resolve_forward_model(None, None) is None
    lone = tmp_path / "policy.npz"
    lone.write_bytes((run / "policy.npz").read_bytes())
    assert forward_model_for_policy(lone) is None  # no run folder beside it


def test_evaluate_prints_and_writes_the_calibration_and_the_monitor(run, tmp_path, capsys):
    out = tmp_path / "eval.json"
    argv = ["evaluate", "--policy", str(run / "policy.npz"), "--trials", "1", "--duration",
            "3", "--baselines", "pd", "--no-progress", "--out", str(out)]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    assert "iter_000/forward_model.npz" in printed and "within 1 / 2 sigma" in printed
    assert "fired in 0 of 1 trials" in printed
    data, _ = load_npz_json(out)
    fm = data["forward_model"]
    assert set(fm["calibration"]) == {"learned", "pd"}
    learned = fm["calibration"]["learned"]
    assert learned["overall"]["n"] == 6 * 12  # 12 rows with a prediction, 6 entries
    assert 0.0 <= learned["entries"]["d"]["within_2_sigma"] <= 1.0
    assert fm["monitor"]["rule"]["window_periods"] == mm.WINDOW
    assert cli.main(argv + ["--forward-model", "none"]) == 0
    assert "forward model: none" in capsys.readouterr().out
    assert load_npz_json(out)[0]["forward_model"] is None
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a model")
    assert cli.main(argv + ["--forward-model", str(bad)]) == 2
    assert "bad.npz" in capsys.readouterr().err


def load_npz_json(path):
    """(data, header) of a save_json artifact."""
    doc = json.loads(path.read_text())
    return doc["data"], {k: v for k, v in doc.items() if k != "data"}


def test_the_policy_file_records_the_iteration_the_mapping_reads(run):
    assert load_npz(run / "policy.npz", "policy")[1]["iteration"] == 0


def test_simulate_records_the_predicted_ball_and_its_band_on_the_plank(run, tmp_path):
    """`simulate --policy --record --log` (a child process: its Meshcat ends with it): the
    policy's model is used, and at every decision t_k the recording's band spans the
    logged prediction of s_k's d +- 2 sigma on the plank as the visualizer drew it."""
    html, log_path = tmp_path / "sim.html", tmp_path / "sim.npz"
    done = subprocess.run(
        [sys.executable, "-m", "drake_phri.cli", "simulate", "--scenario", EQUAL, "--policy",
         str(run / "policy.npz"), "--duration", "2.5", "--goal-steps", "0:0.3,1:0.7",
         "--record", str(html), "--log", str(log_path)],
        capture_output=True, text=True, timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "iter_000/forward_model.npz" in done.stdout and "partner monitor" in done.stdout
    text, log = html.read_text(), np.load(log_path)
    band, ball = (f"{PREFIX}/{name}" for name in (BAND, BALL))
    assert {band, ball} <= object_paths(text)
    tracks = animation_tracks(text)
    plank = tracks["/drake/visualizer/plank/plank"]
    assert tracks[band][".visible"].values[0] == 0.0  # t = 0: no prediction yet
    sc = load_scenario(EQUAL)
    L, zc = sc.plank.length, sc.plank.thickness / 2 + sc.ball.radius
    def at(track, t):  # the keyframe of track at time t
        return track.values[int(np.flatnonzero(np.isclose(track.times, t))[0])]

    for k in range(1, len(log["t"])):
        t = log["t"][k]
        d, sd = log["predicted_mean"][k, 4], log["predicted_std"][k, 4]
        low, high = np.clip([d - 2 * sd, d + 2 * sd], 0.0, 1.0)
        x, y, z, w = at(plank[".quaternion"], t)
        R, p_WP = RotationMatrix(Quaternion(w, x, y, z)).matrix(), at(plank[".position"], t)
        centre = p_WP + R @ [0.5 * (low + high) * L, 0.0, zc]
        np.testing.assert_allclose(at(tracks[band][".position"], t), centre, atol=1e-9)
        assert at(tracks[band][".scale"], t)[0] == pytest.approx((high - low) * L)
        assert at(tracks[ball][".position"], t) == pytest.approx(
            p_WP + R @ [d * L, 0.0, zc], abs=1e-9
        )
    # They move: the ball rolls toward the new goal, the band's length changes.
    assert np.ptp(tracks[ball][".position"].values[:, 0]) > 0.05
    assert np.ptp(tracks[band][".scale"].values[:, 0]) > 0.0
