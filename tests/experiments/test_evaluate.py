"""`drake-phri evaluate` and the trial runner it shares with reproduce and the seed sweep
(trials.run_trial): a policy file, its loaded Policy and its command-line path run the
same trial; the --out JSON holds every controller's per-trial StepMetrics; a bad
baseline name is refused before any trial."""

import dataclasses
import json

import numpy as np

from drake_phri import cli
from drake_phri.experiments.controllers import LearnedPolicy
from drake_phri.experiments.evaluate import run_step_trial
from drake_phri.experiments.metrics import StepMetrics
from drake_phri.experiments.trials import StepTrial, run_trials
from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.policy import UCBPolicy
from drake_phri.learning.q_model import QModel
from drake_phri.station.scenario import load_scenario

DURATION, STEP_TIME = 1.5, 0.5


def same(a, b):
    """Two metrics dataclasses with the same values (nan equal to nan)."""
    np.testing.assert_equal(dataclasses.asdict(a), dataclasses.asdict(b))


def small_policy(path):
    """A UCBPolicy artifact on 40 random Q points (its choice depends on the state)."""
    rng = np.random.default_rng(0)
    n = 40
    states = np.column_stack([rng.normal(0.82, 0.02, n), rng.normal(0.95, 0.03, n),
                              rng.normal(0.0, 0.04, n), rng.uniform(-0.4, 0.4, n),
                              rng.uniform(0.1, 0.9, n), rng.uniform(-0.3, 0.3, n),
                              rng.uniform(4.0, 11.0, n)])
    theta_dot = rng.uniform(-0.1, 0.1, n)
    actions = np.column_stack([np.zeros(n), theta_dot, theta_dot])
    q = (states[:, 3] + 2 * theta_dot) ** 2 + 0.1 * states[:, 5] ** 2 - 1.0
    scale = np.array([0.05, 0.05, 0.05, 0.3, 0.3, 0.3, 0.5, 0.1, 0.1, 0.2])
    Z = np.hstack([states, actions]) / scale
    UCBPolicy(QModel.restore(Z, q / 0.1, np.full(10, 2.0), 1.0, 0.05, scale, 0.1)).save(path)
    return path


def test_a_policy_file_runs_as_its_loaded_policy(tmp_path):
    path = str(small_policy(tmp_path / "policy.npz"))
    sc = load_scenario("sim_equal_partner")
    trials = [StepTrial(0, 0.3, 0.7, 1, 2), StepTrial(1, 0.7, 0.35, 3, 4)]
    cost = QuadraticCost()
    by_file = run_trials(sc, LearnedPolicy(path), trials, DURATION, STEP_TIME, cost)
    loaded = run_trials(sc, UCBPolicy.load(path), trials, DURATION, STEP_TIME, cost)
    for a, b in zip(by_file, loaded, strict=True):
        same(a.metrics, b.metrics)
        np.testing.assert_array_equal(a.log["a"], b.log["a"])
        assert "arm_saturation" in a.log  # simulated: the arm's torques are recorded
    assert np.any(by_file[0].log["a"] != by_file[1].log["a"])  # the trials differ
    m, log = run_step_trial(sc, path, trials[1], cost, DURATION, STEP_TIME)
    same(m, by_file[1].metrics.step)
    assert isinstance(m, StepMetrics)
    np.testing.assert_array_equal(log["s"], by_file[1].log["s"])
    bare = run_trials(sc, LearnedPolicy(path), trials[:1], DURATION, STEP_TIME, cost,
                      record_effort=False)[0]
    assert "arm_saturation" not in bare.log
    same(bare.metrics, by_file[0].metrics)


def test_evaluate_writes_every_controller_and_refuses_a_bad_baseline(tmp_path, capsys):
    path = small_policy(tmp_path / "policy.npz")
    out = tmp_path / "eval.json"
    argv = ["evaluate", "--policy", str(path), "--scenario", "sim_equal_partner",
            "--trials", "1", "--duration", str(DURATION), "--step-time", str(STEP_TIME),
            "--no-progress", "--out", str(out)]
    assert cli.main(argv + ["--baselines", "pd,lqr"]) == 2
    assert "--baselines: unknown baseline 'lqr' (pd, passive)" in capsys.readouterr().err
    assert not out.exists()
    assert cli.main(argv + ["--baselines", "pd"]) == 0
    data = json.loads(out.read_text())["data"]
    assert set(data["per_trial"]) == set(data["summary"]) == {"learned", "pd"}
    assert set(data["per_trial"]["pd"][0]) == set(StepMetrics.__dataclass_fields__)
    assert set(data["trials"][0]) == {"index", "d_start", "goal", "human_seed", "vision_seed"}
    assert set(data["arm_saturation"]) == {"learned", "pd"}
