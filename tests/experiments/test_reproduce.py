"""`drake-phri reproduce --scale smoke`: every figure, every metric key, a report that
references them and states the verdicts computed from metrics.json, the paper preset's run
beside the default config's; a rerun resumes the training artifacts."""

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.image import imread

from drake_phri.experiments import claims as cl
from drake_phri.experiments import report as rep
from drake_phri.experiments import report_metrics as rm
from drake_phri.experiments.reproduce_config import (
    POLICIES,
    PRESET_VARIANT,
    RUNS,
    SCALES,
    VARIANTS,
)

SMOKE = SCALES["smoke"]


def _reproduce(out, *extra, timeout=420):
    env = dict(os.environ, DRAKE_ALLOW_NETWORK="lcm:meshcat", MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "drake_phri.cli", "reproduce", "--scale", "smoke", "--out",
           str(out), "--no-progress", "--n-jobs", "2", *extra]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    proc = _reproduce(out)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


@pytest.mark.slow
def test_smoke_writes_every_figure_metric_and_report(smoke_run):
    out = smoke_run
    for name in rep.FIGURES.values():
        img = imread(out / name)
        assert img.shape[0] > 200 and float(img[..., :3].std()) > 0.01, name
    metrics = json.loads((out / "metrics.json").read_text())
    loaded = rm.ReportMetrics.from_json(metrics)  # every required key is there
    text = (out / "report.md").read_text()
    for name in rep.FIGURES.values():
        assert f"]({name})" in text
    assert f"]({rep.REPLAY})" in text
    html = (out / rep.REPLAY).read_text()
    assert "<html" in html.lower() and "meshcat" in html.lower() and len(html) > 10_000
    # The replay draws the partner's figure, its hands animated with the simulated grip.
    from drake_phri.experiments.scene_check import animation_tracks
    from drake_phri.systems.partner_figure import DEFAULT_PREFIX

    hand = animation_tracks(html)[f"{DEFAULT_PREFIX}/left_hand"][".position"]
    assert len(hand.times) > 10

    # the verdicts in the report are the ones computed from the numbers in metrics.json
    policies = loaded.step_response.policies
    recomputed = cl.evaluate_claims(policies, loaded.interaction_force.variants)
    assert set(metrics["claims"]) == {f.name for f in dataclasses.fields(rm.Claims)}
    for key, claim in metrics["claims"].items():
        assert claim["verdict"] == getattr(recomputed, key)["verdict"]
        assert f"| {claim['claim']} | **{claim['verdict']}** |" in text
    # default config vs paper preset: computed from the same trials' returns
    comparison = metrics["config_comparison"]["default_vs_preset"]
    assert comparison == cl.compare_configs(policies).default_vs_preset
    assert comparison["answer"] in ("yes", "no", cl.NOT_MEASURABLE)
    assert f"{comparison['question']}: **{comparison['answer']}**" in text
    assert metrics["run"]["preset"]["path"].endswith("learning_paper.yaml")
    # what the force term can act on: the fit over the force-term run's collections
    share = metrics["interaction_force"]["tau_action_share"]
    assert share["n"] > 0 and -0.2 <= share["r2_state"] <= 1.0  # adjusted: may dip below 0
    assert f"{100 * share['r2_with_action']:.1f} % with the action added" in text

    # sizes as the scale says
    sr = metrics["step_response"]
    assert set(sr["policies"]) == set(POLICIES)
    for p in POLICIES:
        assert len(sr["policies"][p]["overshoot"]["values"]) == SMOKE.step_trials
        assert sr["policies"][p]["safety_stops"]["trials"] == SMOKE.step_trials
        assert 0 <= sr["policies"][p]["reached_goal"] <= SMOKE.step_trials
    fo = metrics["interaction_force"]["variants"]
    assert set(fo) == set(VARIANTS)
    for v in fo.values():
        assert len(v["trial_means"]["values"]) == SMOKE.force_trials
        assert v["mean"] > 0 and len(v["mean_over_time"]) == len(v["t"])
        # start/middle/end are the thirds of the mean curve
        thirds = np.array_split(np.asarray(v["mean_over_time"]), 3)
        assert v["end"] == pytest.approx(float(np.mean(thirds[2])))
    assert set(metrics["learning_curve"]["runs"]) == set(RUNS)
    assert metrics["learning_curve"]["preset_initial_q_trial_cost"]["n"] == SMOKE.step_trials
    assert "| paper_preset | goal-step trials |" in text
    for run in metrics["learning_curve"]["runs"].values():
        assert len(run["task_cost"]) == SMOKE.iterations + 1
        assert run["data_seconds"][0] == 0 and np.all(np.diff(run["data_seconds"]) > 0)
        assert len(run["trial_task_cost"]) == SMOKE.iterations
        # policy k was trained on the data of collections 0..k
        assert run["policy_data_seconds"] == run["data_seconds"][1:]
        assert all(c is not None and c >= 0 for c in run["trial_task_cost"])
    fm = metrics["forward_model"]
    assert set(fm["dims"]) == {"x", "z", "theta", "d", "d_dot", "tau"}
    assert fm["n_points"] >= 10
    for m in fm["dims"].values():
        assert 0.0 <= m["within_1_sigma"] <= m["within_2_sigma"] <= 1.0
    ard = np.asarray(metrics["ard"]["inverse_lengthscales"])
    assert ard.shape == (6, 10) and np.all(ard > 0)
    assert np.asarray(metrics["human_behaviour"]["tau"]).shape == (11, 11)
    assert metrics["run"]["scale"] == "smoke"
    # training artifacts where a rerun finds them
    for name in RUNS:
        assert (out / "train" / "smoke" / name / "policy.npz").is_file()
    preset_meta = json.loads((out / "train" / "smoke" / PRESET_VARIANT / "metadata.json")
                             .read_text())["data"]
    assert preset_meta["config"]["samples_per_iteration"] == SMOKE.samples_per_iteration


@pytest.mark.slow
def test_rerun_resumes_the_training(smoke_run):
    before = json.loads((smoke_run / "metrics.json").read_text())
    proc = _reproduce(smoke_run, "--no-replay")
    assert proc.returncode == 0, proc.stderr[-3000:]
    after = json.loads((smoke_run / "metrics.json").read_text())
    assert after["run"]["resumed"] == {name: SMOKE.iterations for name in RUNS}
    # 6 policies + the force variant + the earlier iterations of the three runs
    n_trials = 5 * SMOKE.step_trials + 2 * max(SMOKE.step_trials, SMOKE.force_trials) \
        + len(RUNS) * (SMOKE.iterations - 1) * SMOKE.step_trials
    assert before["run"]["trials_run"] == after["run"]["trials_run"] == n_trials
    assert before["run"]["cached_trials"] == 0
    assert after["run"]["cached_trials"] == n_trials  # every trial log reused
    # the same artifacts and seeds: the same learning curve and forward-model numbers
    assert after["learning_curve"] == before["learning_curve"]
    assert after["forward_model"]["dims"] == before["forward_model"]["dims"]


def test_bad_scenario_is_a_clear_error(tmp_path):
    proc = _reproduce(tmp_path / "r", "--scenario", str(tmp_path / "nope.yaml"), timeout=120)
    assert proc.returncode == 2
    assert "nope.yaml" in proc.stderr and "Traceback" not in proc.stderr


def test_jobs_run_on_the_joblib_backend_in_force():
    from joblib import delayed, parallel_config

    from drake_phri.experiments.reproduce_schedule import parallel

    def jobs():
        return [delayed(os.getpid)() for _ in range(4)]

    assert os.getpid() not in parallel(jobs(), 2, False, "x")  # default: loky processes
    with parallel_config(backend="threading"):  # what a Dask/Ray user does with theirs
        assert set(parallel(jobs(), 2, False, "x")) == {os.getpid()}


def test_missing_preset_is_a_clear_error(tmp_path):
    proc = _reproduce(tmp_path / "r", "--preset", str(tmp_path / "nope.yaml"), timeout=120)
    assert proc.returncode == 2
    assert "nope.yaml" in proc.stderr and "Traceback" not in proc.stderr
