"""Steps A and B of `drake-phri reproduce` as one schedule of joblib jobs: the Algorithm 1
runs, the goal-step trials and the replay (reproduce_jobs.py).

The jobs are the same as when all training comes first (same inputs, so the same
results), scheduled in up to three joblib.Parallel calls so that the workers do not wait
for the last training run: with fewer workers than RUNS, phase 1 trains the first
n_workers runs; phase 2 trains the others and, beside them, runs the replay and every
trial that does not need them (the baselines and the policies of phase 1); phase 3 the
rest. With as many workers as RUNS: all training, then all trials (the baselines beside
the training when a worker is left over).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drake_phri.experiments.controllers import BASELINES, ControllerConfig, LearnedPolicy
from drake_phri.experiments.reproduce_config import (
    PRESET_VARIANT,
    RUNS,
    TASK_VARIANT,
    Options,
    Scale,
)
from drake_phri.experiments.reproduce_jobs import (
    TrainedRun,
    cached_trial,
    record_replay,
    timed,
    train_variant,
)
from drake_phri.experiments.trials import StepTrial, TrialResult, make_step_trials
from drake_phri.station.scenario import Scenario


@dataclass
class TrialSet:
    """Step B's results."""

    trials: list[StepTrial]  # the goal-step trials; policy p ran the first counts[p]
    by_policy: dict[str, list[TrialResult]]
    run: int  # trials in all
    cached: int  # of them, reused from an earlier run's logs
    replay: str | None  # the Meshcat recording's HTML (None: not asked)
    dir: Path  # where the trial logs are


@dataclass
class _Plan:
    """Step A's and B's jobs, by key: ("train", run), ("trial", (policy, i)), ("replay",
    None)."""

    runs: list[str]
    first: list[str]  # the runs of phase 1
    jobs: dict[tuple, Any]  # key -> joblib.delayed job
    trial_keys: list[tuple[str, int]]
    needs: dict[tuple[str, int], str | None]  # the run whose policy a trial runs
    counts: dict[str, int]
    trials: list[StepTrial]
    trial_dir: Path


def trial_plan(train_root: Path, scale: Scale
               ) -> tuple[dict[str, ControllerConfig], dict[str, int]]:
    """Step B's controllers and how many of the trials each runs: the POLICIES and the
    force variant's policy, and every run's earlier iterations (<run>_iter_<k>) for the
    learning curve on fixed trials."""
    task, preset = train_root / TASK_VARIANT, train_root / PRESET_VARIANT
    controllers: dict[str, ControllerConfig] = {
        "initial_q": LearnedPolicy(str(task / "policy_init.npz")),
        "trained_q": LearnedPolicy(str(task / "policy.npz")),
        "preset_initial_q": LearnedPolicy(str(preset / "policy_init.npz")),
        "preset_trained_q": LearnedPolicy(str(preset / "policy.npz")),
        "pd": BASELINES["pd"],
        "passive": BASELINES["passive"],
        "with_force_term": LearnedPolicy(str(train_root / "with_force_term" / "policy.npz")),
    }
    counts = {name: scale.step_trials for name in controllers}
    counts["trained_q"] = counts["with_force_term"] = max(scale.step_trials, scale.force_trials)
    for run in RUNS:
        for k in range(scale.iterations - 1):
            name = f"{run}_iter_{k}"
            controllers[name] = LearnedPolicy(str(train_root / run / f"iter_{k:03d}" /
                                                  "policy.npz"))
            counts[name] = scale.step_trials
    return controllers, counts


def run_of(controller: ControllerConfig, train_root: Path) -> str | None:
    """The RUNS entry whose training writes the policy of `controller` (None for the
    baselines)."""
    if not isinstance(controller, LearnedPolicy):
        return None
    return Path(controller.path).resolve().relative_to(train_root.resolve()).parts[0]


def parallel(jobs: list, n_jobs: int, progress: bool, desc: str) -> list:
    """The jobs' results through joblib.Parallel (processes preferred; the backend in
    force, e.g. cluster.joblib_backend's), with a tqdm bar when `progress`."""
    from joblib import Parallel

    runner = Parallel(n_jobs=n_jobs, prefer="processes", return_as="generator")
    gen = runner(jobs)
    if progress:
        from tqdm import tqdm

        gen = tqdm(gen, total=len(jobs), desc=desc)
    return list(gen)


def say(progress: bool, text: str) -> None:
    if progress:
        print(f"[reproduce] {text}", flush=True)


def train_and_run_trials(options: Options, scenario: Scenario, goal: tuple[float, float],
                         train_root: Path, out: Path, n_workers: int
                         ) -> tuple[dict[str, TrainedRun], TrialSet, dict[str, Any]]:
    """Steps A and B: ({run: TrainedRun}, the trials, timings: each phase's wall time,
    every job's own time, which jobs ran in which phase)."""
    plan = _plan(options, scenario, goal, train_root, out, n_workers)
    phases = _phases(plan, n_workers, options.replay)
    done: dict[tuple, dict] = {}
    timings: dict[str, Any] = {}
    for label, keys in phases:
        if not keys:
            continue
        start = time.perf_counter()
        n_train = sum(key[0] == "train" for key in keys)
        desc = f"{label}: {n_train} training, {len(keys) - n_train} trials"
        results = parallel([plan.jobs[k] for k in keys], options.n_jobs, options.progress, desc)
        done.update(zip(keys, results, strict=True))
        timings[label] = time.perf_counter() - start
    trial_runs = {key: done[("trial", key)]["result"] for key in plan.trial_keys}
    timings["job_seconds"] = {
        "training": {r: done[("train", r)]["seconds"] for r in plan.runs},
        "trials": {name: sum(done[("trial", (name, i))]["seconds"] for i in range(c))
                   for name, c in plan.counts.items()},
        "replay": done[("replay", None)]["seconds"] if options.replay else 0.0,
    }
    timings["phase_jobs"] = {
        label: {"training": [k[1] for k in keys if k[0] == "train"],
                "trials": sum(k[0] == "trial" for k in keys),
                "replay": any(k[0] == "replay" for k in keys)}
        for label, keys in phases}
    by_policy: dict[str, list[TrialResult]] = {name: [] for name in plan.counts}
    for name, i in plan.trial_keys:
        by_policy[name].append(trial_runs[(name, i)].result)
    trials = TrialSet(
        plan.trials, by_policy, len(plan.trial_keys),
        sum(r.cached for r in trial_runs.values()),
        done[("replay", None)]["result"] if options.replay else None, plan.trial_dir)
    return {r: done[("train", r)]["result"] for r in plan.runs}, trials, timings


def _plan(options: Options, scenario: Scenario, goal: tuple[float, float], train_root: Path,
          out: Path, n_workers: int) -> _Plan:
    from joblib import delayed

    scale = options.scale
    runs = list(RUNS)
    first = runs if n_workers >= len(runs) else runs[:max(n_workers, 1)]
    say(options.progress, f"A: Algorithm 1 x {len(RUNS)} (scale {scale.name}: "
        f"{scale.iterations} iterations, T = {scale.samples_per_iteration}, "
        f"E = {scale.episodes}, H = {scale.horizon}) in {train_root}")
    jobs: dict[tuple, Any] = {
        ("train", name): delayed(timed)(train_variant, str(train_root / name), scenario,
                                        options.scenario_path, scale, RUNS[name], options.seed,
                                        options.preset_path if name == PRESET_VARIANT else None)
        for name in runs
    }
    controllers, counts = trial_plan(train_root, scale)
    trials = make_step_trials(max(counts.values()), goal[0], goal[1], options.seed)
    keys = [(name, i) for name, c in counts.items() for i in range(c)]
    trial_dir = out / "trials" / scale.name
    for name, i in keys:
        jobs[("trial", (name, i))] = delayed(timed)(
            cached_trial, scenario, controllers[name], trials[i], scale,
            str(trial_dir / f"{name}_{i:02d}.npz"))
    if options.replay:
        jobs[("replay", None)] = delayed(timed)(record_replay, scenario,
                                                controllers["trained_q"], trials[0], scale)
    say(options.progress, f"B: {len(keys)} goal-step trials ({goal[0]} -> {goal[1]} at "
        f"{scale.step_time} s, {scale.trial_duration} s each)"
        + (" + 1 Meshcat replay" if options.replay else ""))
    needs = {key: run_of(controllers[key[0]], train_root) for key in keys}
    return _Plan(runs, first, jobs, keys, needs, counts, trials, trial_dir)


def _phases(plan: _Plan, n_workers: int, replay: bool) -> list[tuple[str, list[tuple]]]:
    """(label, job keys) per phase (module docstring); within a phase the longest first."""
    later = [r for r in plan.runs if r not in plan.first]
    trials = [("trial", k) for k in plan.trial_keys]
    baselines = [k for k in trials if plan.needs[k[1]] is None]
    phases: list[tuple[str, list[tuple]]] = [("phase_1", [("train", r) for r in plan.first])]
    if len(plan.first) < n_workers:  # a worker is left over: the baselines beside the training
        phases[0][1].extend(baselines)
        baselines = []
    second = [("train", r) for r in later]
    if replay:
        second.append(("replay", None))
    second += baselines
    second += [k for k in trials if plan.needs[k[1]] in plan.first]
    phases.append(("phase_2", second))
    phases.append(("phase_3", [k for k in trials if plan.needs[k[1]] in later]))
    return phases
