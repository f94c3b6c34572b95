"""The jobs of `drake-phri reproduce` (steps A and B), each a picklable call that builds its
own Drake objects: one Algorithm 1 run, one goal-step trial (its log cached), the Meshcat
replay."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

from drake_phri.experiments.controllers import ControllerConfig, LearnedPolicy, label
from drake_phri.experiments.reproduce_config import TASK_COST, Scale, run_config
from drake_phri.experiments.trials import StepTrial, TrialResult
from drake_phri.station.scenario import Scenario

TRIAL_KIND = "reproduce_trial"


@dataclass(frozen=True)
class TrainedRun:
    """One Algorithm 1 run of step A."""

    out: str  # its folder (drake-phri train's layout)
    resumed_from: int  # the iterations found there (0: a fresh run)
    curve: list  # the run's learning curve (TrainingRun's)


@dataclass(frozen=True)
class TrialRun:
    """One goal-step trial of step B; cached: its log was reused from the cache file."""

    result: TrialResult
    cached: bool


def train_variant(
    out_dir: str, scenario: Scenario, scenario_path: str, scale: Scale, weights, seed: int,
    preset: str | None = None,
) -> TrainedRun:
    """Algorithm 1 for one W_c (and learning config: the defaults, or the `preset` file's)
    in out_dir (resumed if it holds this run), then one more collection run with the final
    policy (final_collection.npz)."""
    from drake_phri.experiments.train import TrainingRun
    from drake_phri.learning.algorithm import iteration_seed
    from drake_phri.learning.policy import UCBPolicy

    config, collection = run_config(scale, weights, seed, preset)
    out = Path(out_dir)
    run = TrainingRun(out, scenario, scenario_path, config, collection)
    resume = (out / "metadata.json").exists()
    state = run.start_or_resume(resume)
    resumed_from = state.iteration
    if state.iteration < scale.iterations:
        state = run.run(scale.iterations, state)
    final = out / "final_collection.npz"
    if not final.exists():
        policy = UCBPolicy.load(out / "policy.npz")
        k = scale.iterations
        data = run.station.collect(
            policy, scale.samples_per_iteration, seed=iteration_seed(seed, k, "collect"), episode=k
        )
        data.save(final, {"iteration": k, "policy": "policy.npz"})
    return TrainedRun(str(out), resumed_from, list(state.curve))


def cached_trial(scenario: Scenario, controller: ControllerConfig, trial: StepTrial,
                 scale: Scale, cache: str | None = None) -> TrialRun:
    """One goal-step trial (trials.run_trial, task cost TASK_COST). With `cache` (a .npz
    path) a log saved there by the same trial (same scenario, trial, sizes, policy file
    contents and code) is reused, else the log is saved there."""
    from drake_phri.experiments.trials import (
        quiet_safety_log,
        run_trial,
        trial_metrics,
        trial_scenario,
    )
    from drake_phri.learning import artifacts

    quiet_safety_log()
    key = trial_key(trial_scenario(scenario, trial, scale.step_time), controller, trial, scale)
    if cache is not None and Path(cache).is_file():
        try:
            arrays, meta = artifacts.load_npz(cache, TRIAL_KIND)
            if meta.get("key") == key:
                metrics = trial_metrics(arrays, trial, scale.step_time, TASK_COST)
                return TrialRun(TrialResult(trial, arrays, metrics), cached=True)
        except artifacts.ArtifactError:
            pass  # unreadable: run it again
    result = run_trial(scenario, controller, trial, scale.trial_duration, scale.step_time,
                       TASK_COST, record_effort=False)
    if cache is not None:
        artifacts.save_npz(cache, TRIAL_KIND, result.log,
                           {"key": key, "controller": label(controller),
                            "trial": dataclasses.asdict(trial)})
    return TrialRun(result, cached=False)


def trial_key(sc: Scenario, controller: ControllerConfig, trial: StepTrial,
              scale: Scale) -> str:
    """A hash of everything a trial's log depends on (the policy by its file contents)."""
    import hashlib

    from drake_phri.experiments.cache_keys import content_key
    from drake_phri.station.scenario import scenario_to_dict

    name, policy = label(controller), "baseline"
    if isinstance(controller, LearnedPolicy):
        name = Path(controller.path).name
        policy = hashlib.sha256(Path(controller.path).read_bytes()).hexdigest()
    return content_key({"scenario": scenario_to_dict(sc), "controller": name,
                        "policy": policy, "trial": dataclasses.asdict(trial),
                        "duration": scale.trial_duration, "step_time": scale.step_time})


def record_replay(scenario: Scenario, policy: LearnedPolicy, trial: StepTrial,
                  scale: Scale) -> str:
    """A Meshcat recording (standalone HTML text) of one trial of the policy, with the
    partner's figure (viewer.attach_partner_figure)."""
    from pydrake.systems.analysis import Simulator

    from drake_phri.experiments.closed_loop import build_closed_loop
    from drake_phri.experiments.controllers import controller_system
    from drake_phri.experiments.trials import quiet_safety_log, trial_scenario
    from drake_phri.experiments.viewer import attach_partner_figure, start_meshcat

    quiet_safety_log()
    sc = trial_scenario(scenario, trial, scale.step_time)
    meshcat = start_meshcat()  # only its recording is used: localhost
    try:
        loop = build_closed_loop(sc, controller_system(policy, sc, trial.index),
                                 meshcat=meshcat)
        visualizer = loop.station.GetSubsystemByName("meshcat_visualizer")
        simulator = Simulator(loop.diagram)
        attach_partner_figure(simulator, loop, meshcat)  # the partner, in the recording
        visualizer.StartRecording()
        simulator.Initialize()
        simulator.AdvanceTo(scale.trial_duration)
        visualizer.StopRecording()
        visualizer.PublishRecording()
        return meshcat.StaticHtml()
    finally:
        del meshcat


def timed(fn, *args) -> dict:
    """{result, seconds}: fn(*args) and its wall time in the worker (a joblib job)."""
    start = time.perf_counter()
    result = fn(*args)
    return {"result": result, "seconds": time.perf_counter() - start}
