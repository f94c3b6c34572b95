"""`drake-phri train`: artifacts, save -> load identical actions, resume after a kill."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from drake_phri.experiments.evaluate import StepTrial, run_step_trial
from drake_phri.experiments.train import TrainingError, TrainingRun, load_training_config
from drake_phri.learning import artifacts
from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.policy import UCBPolicy
from drake_phri.station.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "diagrams" / "sim_equal_partner.yaml"
SMALL = """
samples_per_iteration: 24
episodes: 3
horizon: 3
forward_model: {n_restarts: 0, max_fit_points: 80}
q: {n_restarts: 0, budget: 80}
collection: {goal_interval: 4.0}
"""


@pytest.fixture(scope="module")
def small_config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "small.yaml"
    path.write_text(SMALL)
    return path


@pytest.fixture(scope="module")
def trained(tmp_path_factory, small_config):
    out = tmp_path_factory.mktemp("run") / "demo"
    config, collection = load_training_config(small_config)
    run = TrainingRun(out, load_scenario(SCENARIO), str(SCENARIO), config, collection)
    state = run.run(2, run.start_or_resume(False))
    return out, state


def test_writes_every_artifact_per_iteration(trained):
    out, state = trained
    for k in range(2):
        for name in ("collected", "forward_model", "q_function", "policy"):
            assert (out / f"iter_{k:03d}" / f"{name}.npz").is_file()
    assert (out / "policy.npz").is_file() and (out / "policy_init.npz").is_file()
    meta = artifacts.load_json(out / "metadata.json", "training_run")
    assert meta["iterations_done"] == 2 and meta["status"] == "complete"
    assert meta["seed"] == 0 and meta["config"]["samples_per_iteration"] == 24
    assert {"drake", "numpy", "scipy", "python"} <= set(meta["versions"])
    assert [e["iteration"] for e in meta["curve"]] == [0, 1]
    for e in meta["curve"]:
        assert e["collected"] == 24
        assert {"collect", "forward_model", "q_update", "episodes", "total"} <= set(e["timings"])
    # policy.npz is the latest iteration's policy
    np.testing.assert_array_equal(
        artifacts.load_npz(out / "policy.npz", "policy")[0]["y"],
        artifacts.load_npz(out / "iter_001" / "policy.npz", "policy")[0]["y"],
    )
    assert not list(out.rglob("*.tmp"))


def test_save_load_gives_identical_actions_in_the_closed_loop(trained):
    out, state = trained
    loaded = UCBPolicy.load(out / "policy.npz")
    data = state.all_data
    state.policy.reset()
    for k in range(0, len(data), 5):
        a, b = state.policy.decide(data.states[k]), loaded.decide(data.states[k])
        np.testing.assert_array_equal(a.action, b.action)
    trial = StepTrial(0, 0.35, 0.65, 11, 12)
    sc = load_scenario(SCENARIO)
    cost = QuadraticCost()
    _, log_a = run_step_trial(sc, state.policy, trial, cost, duration=3.0, step_time=0.5)
    _, log_b = run_step_trial(sc, loaded, trial, cost, duration=3.0, step_time=0.5)
    np.testing.assert_array_equal(log_a["a"], log_b["a"])
    np.testing.assert_array_equal(log_a["s"], log_b["s"])


def test_refuses_to_overwrite_and_checks_the_config_on_resume(trained, small_config, tmp_path):
    out, _ = trained
    config, collection = load_training_config(small_config)
    sc = load_scenario(SCENARIO)
    with pytest.raises(TrainingError, match="--resume"):
        TrainingRun(out, sc, str(SCENARIO), config, collection).start_or_resume(False)
    other = config.__class__(**{**config.__dict__, "gamma": 0.5})
    with pytest.raises(TrainingError, match="different 'config'"):
        TrainingRun(out, sc, str(SCENARIO), other, collection).start_or_resume(True)
    bad = tmp_path / "bad.yaml"
    bad.write_text("episodes: 3\nq: {budjet: 5}\n")
    with pytest.raises(TrainingError, match="q.budjet"):
        load_training_config(bad)
    period = tmp_path / "period.yaml"
    period.write_text("forward_model: {control_period: 0.1}\n")
    with pytest.raises(TrainingError, match=r"period.yaml: key 'forward_model.control_period'"
                                            r": is the scenario's control_period"):
        load_training_config(period)
    # The forward model's period comes from the scenario, whatever the config held.
    faster = dataclasses.replace(sc, control_period=0.2)
    run = TrainingRun(tmp_path / "new", faster, str(SCENARIO), config, collection)
    assert run.config.forward_model.control_period == 0.2
    assert run.learner.config.forward_model.control_period == 0.2
    assert config.forward_model.control_period == 0.25  # the caller's config is not changed
    # So do the bounds xi of the UCB policy and of the exploration, and no file sets them.
    for key in ("ucb", "exploration"):
        bounds = tmp_path / f"{key}.yaml"
        bounds.write_text(f"{key}: {{xi: [0.1, 0.1, 0.25]}}\n")
        with pytest.raises(TrainingError, match=rf"key '{key}.xi': is the scenario's "
                                                r"command_limits.max_velocity"):
            load_training_config(bounds)
    slower = dataclasses.replace(sc, command_limits=dataclasses.replace(
        sc.command_limits, max_velocity=[0.1, 0.05, 0.2]))
    run = TrainingRun(tmp_path / "slow", slower, str(SCENARIO), config, collection)
    assert run.config.ucb.xi == run.config.exploration.xi == (0.1, 0.05, 0.2)
    assert run.learner.xi.tolist() == [0.1, 0.05, 0.2]
    assert config.ucb.xi == (0.1, 0.1, 0.2)
    assert run.config.ucb.control_period == 0.25
    fast = TrainingRun(tmp_path / "fast", faster, str(SCENARIO), config, collection)
    assert fast.config.ucb.control_period == 0.2  # what the policy file records
    # The pivot arm of the search and of the exploration is the plank's length (where they
    # pivot about the partner's grip), and no file sets it.
    longer = dataclasses.replace(sc, plank=dataclasses.replace(sc.plank, length=1.5))
    run = TrainingRun(tmp_path / "long", longer, str(SCENARIO), config, collection)
    assert run.config.ucb.search.pivot_arm == run.config.exploration.pivot_arm == 1.5
    box = dataclasses.replace(config, ucb=dataclasses.replace(
        config.ucb, search=dataclasses.replace(config.ucb.search, pivot=False, hold_gain=0.0)))
    run = TrainingRun(tmp_path / "box", longer, str(SCENARIO), box, collection)
    assert run.config.ucb.search.pivot_arm == 0.0
    for key, text in (("ucb.search.pivot_arm", "ucb: {search: {pivot_arm: 1.5}}"),
                      ("exploration.pivot_arm", "exploration: {pivot_arm: 1.5}")):
        arm = tmp_path / "arm.yaml"
        arm.write_text(text + "\n")
        with pytest.raises(TrainingError, match=rf"key '{key}': is the scenario's plank.length"):
            load_training_config(arm)


def _train_cmd(out, config, iterations=3):
    return [
        sys.executable,
        "-m",
        "drake_phri.cli",
        "train",
        "--scenario",
        str(SCENARIO),
        "--iterations",
        str(iterations),
        "--out",
        str(out),
        "--config",
        str(config),
        "--no-progress",
    ]


def _kind(path: Path) -> str:
    with np.load(path) as z:
        return json.loads(z["__header__"].tobytes())["kind"]


def _all_arrays(folder: Path) -> dict:
    out = {}
    for path in sorted(folder.rglob("*.npz")):
        out[str(path.relative_to(folder))] = artifacts.load_npz(path, _kind(path))[0]
    return out


@pytest.mark.slow
def test_resume_after_kill_matches_an_uninterrupted_run(tmp_path, small_config):
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    full, cut = tmp_path / "full", tmp_path / "cut"
    subprocess.run(_train_cmd(full, small_config), check=True, env=env, capture_output=True)
    proc = subprocess.Popen(
        _train_cmd(cut, small_config), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    meta_path = cut / "metadata.json"
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if (
                meta_path.exists()
                and artifacts.load_json(meta_path, "training_run")["iterations_done"] >= 1
            ):
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run finished before it could be interrupted"
        time.sleep(0.5)  # well inside iteration 1's collection
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    meta = artifacts.load_json(meta_path, "training_run")
    assert meta["iterations_done"] < 3 and meta["status"] == "running"
    subprocess.run(
        _train_cmd(cut, small_config) + ["--resume"], check=True, env=env, capture_output=True
    )
    a, b = _all_arrays(full), _all_arrays(cut)
    assert sorted(a) == sorted(b)
    for name in a:
        assert sorted(a[name]) == sorted(b[name]), name
        for key in a[name]:
            np.testing.assert_array_equal(a[name][key], b[name][key], err_msg=f"{name}:{key}")
    ma = artifacts.load_json(full / "metadata.json", "training_run")
    mb = artifacts.load_json(cut / "metadata.json", "training_run")
    for m in (ma, mb):
        for entry in m["curve"]:
            entry.pop("timings")
    assert ma == mb


def test_transitions_pair_states_with_the_executed_commands():
    """collection.executed_actions, against the SafetyFilter's rules written out: clamped
    to xi; zero in periods that begin stopped (a latched force stop, stale status, a
    non-finite value); dropped (NaN) where a stop begins inside the period."""
    from drake_phri.experiments.collection import executed_actions
    from drake_phri.systems.safety_filter import SafetyStatus as S

    a = np.array(
        [
            [0.05, -0.02, 0.1],
            [0.3, 0.0, -0.5],
            [0.01, 0.02, 0.03],
            [0.04, 0.0, 0.0],
            [0.02, 0.01, 0.0],
            [0.0, 0.05, 0.1],
        ]
    )
    status = np.array(
        [S.OK, S.CLAMPED, S.OK, S.STALE, S.OK, S.FORCE_STOP, S.FORCE_STOP], dtype=float
    )
    got = executed_actions(a, status, [0.1, 0.1, 0.2])
    expect = np.array(
        [[0.05, -0.02, 0.1], [0.1, 0.0, -0.2], [np.nan] * 3, [0.0] * 3, [np.nan] * 3, [0.0] * 3]
    )
    np.testing.assert_array_equal(got, expect)
    np.testing.assert_array_equal(a[0], [0.05, -0.02, 0.1])  # input left as it was


@pytest.mark.slow
def test_learning_works_with_the_equal_partner(tmp_path):
    """3 iterations of Algorithm 1 with the default config (T = 160 per iteration, 120 s
    of data in all) with the `equal` partner: on 5 seeded goal-step trials no policy trips
    the SafetyFilter's force stop (a stopped robot leaves the task to the partner, which
    says nothing about the policy), the trained policy's mean return (sum of c(s_k) after
    the step) is below the initialised-only Q's and the passive robot's, and the ball
    settles within +-0.05 of the goal in every trial. The seed table in docs/learning.md
    (drake_phri.experiments.seed_sweep) judges the learning across seeds; this is one."""
    from drake_phri.experiments.evaluate import make_trials
    from drake_phri.learning.config import config_from_dict
    from drake_phri.systems.safety_filter import SafetyStatus

    config = config_from_dict({"seed": 0})
    sc = load_scenario(SCENARIO)
    run = TrainingRun(tmp_path / "run", sc, str(SCENARIO), config)
    state = run.run(3, run.start_or_resume(False))
    controllers = {"init": state.initial_policy, "trained": state.policy}
    results: dict[str, list] = {name: [] for name in controllers}
    stops = []
    for name, policy in controllers.items():
        for trial in make_trials(5, 0):
            m, log = run_step_trial(sc, policy, trial, QuadraticCost(), 20.0, 1.0)
            results[name].append(m)
            if np.any(np.asarray(log["safety_status"]) == SafetyStatus.FORCE_STOP):
                stops.append((name, trial.index))
    assert not stops, f"force stops (policy, trial): {stops}"
    init = np.mean([m.trial_return for m in results["init"]])
    trained = np.mean([m.trial_return for m in results["trained"]])
    settled = [m.settled_within for m in results["trained"]]
    assert trained < init, (trained, init)
    assert np.all(np.isfinite(settled)), settled
    passive = np.mean([run_step_trial(sc, "passive", t, QuadraticCost(), 20.0, 1.0)[0].trial_return
                       for t in make_trials(5, 0)])
    assert trained < passive, (trained, passive)
