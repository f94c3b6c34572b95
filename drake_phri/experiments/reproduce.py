"""`drake-phri reproduce`: the paper's experiments from scratch, in simulation, seeded.

  drake-phri reproduce --out out/report --scale demo      # what `make demo` runs
  drake-phri reproduce --out out/report --scale smoke     # a minute or two
  drake-phri reproduce --out out/report --scale paper     # the paper's T, E, H
  drake-phri reproduce ... --n-jobs 2 --backend loky      # joblib workers / backend
  drake-phri reproduce ... --preset my_learning.yaml      # another paper preset config

Steps:
  A. Algorithm 1 three times (joblib, one job each): with the default learning config and
     W_c = diag(1, 0.2, 0) (the task cost, "without_force_term") and diag(1, 0.2, 0.01)
     ("with_force_term"), and with the paper preset's learning config (`--preset`, default
     diagrams/learning_paper.yaml at the repository root) and the task cost
     ("paper_preset"); every run gets the scale's sizes (T, E, H, the forward model's fit
     subset) on top of its config. Artifacts in OUT/train/<scale>/<run> (drake-phri
     train's layout, so a rerun resumes them), then one more collection run with each final
     policy for the learning curve.
  B. Goal-step trials (joblib, one job per trial): the initialised-only and the trained Q
     of the default config and of the paper preset, the PD and the passive baselines on
     the same seeds, the force-term variant's policy, every run's earlier iterations, and
     one Meshcat recording of a trained trial (OUT/replay.html).
  C. The experiments, each a PNG + numbers in OUT/metrics.json, all in OUT/report.md:
     1 forward-model prediction on a held-out trajectory (SMSE, NLPD, calibration),
     2 ARD relevance, 3 predicted interaction force over actions (1-3: the default
     config's task run), 4 step responses (both configs side by side), 5 interaction force
     with / without the force term (default config), 6 learning curve (every run). The
     verdicts (report.py) judge the overshoot claim for both configs, the force claim for
     the default one, and compare the two configs' trained returns.

Steps A and B are one schedule of the same jobs (phases 1-3, _train_and_run_trials): with
fewer workers than Algorithm 1 runs, the trials that need only the runs already trained
(and the baselines, and the replay) run beside the last runs' training, so no worker waits
for it; metrics.json's run.timings_s has each phase's wall time, every job's own time and
that of step C. Each job's inputs are what they would be unscheduled, so the results are
too.

Trials run through joblib.Parallel without a fixed backend: by default joblib's
process-based `loky`; `--backend dask|ray` with `--address` (cluster.py, docs/cluster.md),
or an enclosing `joblib.parallel_config(backend=...)`, sends the same jobs elsewhere.
Every job gets picklable inputs (scenario dataclasses, file paths, seeds) and builds its
own Drake diagram.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drake_phri.learning.costs import FORCE_WEIGHTS, PAPER_WEIGHTS, QuadraticCost
from drake_phri.learning.vectors import ACTION_NAMES, MODELLED, STATE_NAMES, TAU
from drake_phri.station.scenario import Scenario


class ReproduceError(ValueError):
    """The run cannot start with these inputs; the message says why."""


@dataclass(frozen=True)
class Scale:
    """Sizes of one reproduce run."""

    name: str
    iterations: int  # Algorithm 1 iterations per W_c variant
    samples_per_iteration: int  # T control periods collected per iteration
    episodes: int | None  # E simulated episodes per iteration (None: the config's own)
    horizon: int | None  # H steps per simulated episode (None: the config's own)
    step_trials: int  # goal-step trials per policy (experiment 4)
    force_trials: int  # trials per W_c variant (experiment 5)
    trial_duration: float  # s per trial
    step_time: float  # s, when the goal steps in a trial
    max_fit_points: int = 300  # forward-model hyperparameter fit subset

    def sizes(self) -> dict[str, Any]:
        return {k: v for k, v in dataclasses.asdict(self).items() if k != "name"}


SCALES: dict[str, Scale] = {
    # Every piece runs, on tiny sizes (the test suite runs this).
    "smoke": Scale("smoke", iterations=2, samples_per_iteration=30, episodes=2, horizon=3,
                   step_trials=2, force_trials=2, trial_duration=6.0, step_time=1.0,
                   max_fit_points=100),
    # `make demo`, a few minutes on 2 cores: issue 11's data budget (3 x 40 s) and each
    # config's own simulated episodes (none by default, the paper preset's E = 30, H = 10).
    "demo": Scale("demo", iterations=3, samples_per_iteration=160, episodes=None, horizon=None,
                  step_trials=5, force_trials=10, trial_duration=15.0, step_time=2.0),
    # The paper's T = 150 (about a minute of data per iteration); E and H each config's
    # own; the iteration count and trial lengths are ours.
    "paper": Scale("paper", iterations=6, samples_per_iteration=150, episodes=None, horizon=None,
                   step_trials=10, force_trials=10, trial_duration=20.0, step_time=2.0),
}

VARIANTS: dict[str, tuple[float, float, float]] = {
    "without_force_term": PAPER_WEIGHTS,
    "with_force_term": FORCE_WEIGHTS,
}
"""The two W_c settings of the paper (experiment 5); the first is the task cost."""

TASK_VARIANT = "without_force_term"
PRESET_VARIANT = "paper_preset"
RUNS: dict[str, tuple[float, float, float]] = {**VARIANTS, PRESET_VARIANT: PAPER_WEIGHTS}
"""Every Algorithm 1 run of step A and its W_c: the VARIANTS with the default learning
config, PRESET_VARIANT (the task cost) with the paper preset's learning config."""
FINAL_POLICY = {TASK_VARIANT: "trained_q", "with_force_term": "with_force_term",
                PRESET_VARIANT: "preset_trained_q"}
"""The trial name of each run's final policy."""
POLICIES = ("initial_q", "trained_q", "preset_initial_q", "preset_trained_q", "pd", "passive")
"""Experiment 4's policies: argmin Q_UCB of the initialised-only Q and of the trained Q of
the task-cost runs with the default learning config and with the paper preset, and the two
baselines."""

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SCENARIO = "diagrams/sim_equal_partner.yaml"
DEFAULT_PRESET = ROOT / "diagrams" / "learning_paper.yaml"
"""The paper preset learning config (LearningConfig keys), trained beside the defaults."""


@dataclass
class Options:
    """What `reproduce` does; the CLI fills it."""

    out: Path
    scale: Scale
    scenario_path: str = DEFAULT_SCENARIO
    seed: int = 0
    n_jobs: int = -1
    backend: str | None = None
    address: str | None = None  # the Dask or Ray cluster (cluster.py)
    replay: bool = True
    progress: bool = True
    preset_path: str = str(DEFAULT_PRESET)


# ---------------------------------------------------------------------- jobs (picklable)
def _learning_config(scale: Scale, weights, seed: int, preset: str | None = None):
    """(LearningConfig, CollectionSettings or None) of one run: the defaults (None) or the
    preset file's config and collection settings, with the scale's sizes, W_c and the seed
    on top."""
    from drake_phri.learning.config import config_from_dict, config_to_dict

    top = {
        "seed": int(seed),
        "samples_per_iteration": scale.samples_per_iteration,
        "cost_weights": list(weights),
        "forward_model": {"max_fit_points": scale.max_fit_points},
    }
    if scale.episodes is not None:  # None: the config's own E and H
        top.update(episodes=scale.episodes, horizon=scale.horizon)
    if preset is None:
        return config_from_dict(top), None
    from drake_phri.experiments.train import load_training_config

    config, collection = load_training_config(preset)
    base = config_to_dict(config)
    fm = {**base.get("forward_model", {}), **top.pop("forward_model")}
    return config_from_dict({**base, **top, "forward_model": fm}), collection


def preset_differences(scale: Scale, seed: int, preset: str) -> dict[str, list]:
    """{dotted key: [default, preset]} for every LearningConfig entry in which the paper
    preset's run config differs from the default run's (both with the scale's sizes on
    top); raises TrainingError for a missing or invalid preset file."""
    from drake_phri.learning.config import config_to_dict

    a = _flat(config_to_dict(_learning_config(scale, PAPER_WEIGHTS, seed)[0]))
    b = _flat(config_to_dict(_learning_config(scale, PAPER_WEIGHTS, seed, preset)[0]))
    return {k: [a.get(k), b.get(k)] for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def _flat(d: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def train_variant(
    out_dir: str, scenario: Scenario, scenario_path: str, scale: Scale, weights, seed: int,
    preset: str | None = None,
) -> dict:
    """Algorithm 1 for one W_c (and learning config: the defaults, or the `preset` file's)
    in out_dir (resumed if it holds this run), then one more collection run with the final
    policy; returns {out, resumed_from, curve}."""
    from drake_phri.experiments.train import TrainingRun
    from drake_phri.learning.algorithm import iteration_seed
    from drake_phri.learning.policy import UCBPolicy

    config, collection = _learning_config(scale, weights, seed, preset)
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
    return {"out": str(out), "resumed_from": resumed_from, "curve": list(state.curve)}


def run_trial(scenario: Scenario, controller: str, trial, scale: Scale,
              cache: str | None = None) -> dict:
    """One goal-step trial's log (ClosedLoop.log arrays); controller is 'pd', 'passive' or
    a policy .npz path. With `cache` (a .npz path) a log saved there by the same trial
    (same scenario, trial, sizes and policy file contents) is reused, else it is saved."""
    from drake_phri.experiments.closed_loop import build_closed_loop, simulate_closed_loop
    from drake_phri.experiments.evaluate import trial_scenario
    from drake_phri.learning import artifacts
    from drake_phri.learning.policy import UCBPolicy
    from drake_phri.systems.q_policy_system import QPolicySystem

    _quiet_safety_log()
    sc = trial_scenario(scenario, trial, scale.step_time)
    key = _trial_key(sc, controller, trial, scale)
    if cache is not None and Path(cache).is_file():
        try:
            arrays, meta = artifacts.load_npz(cache, TRIAL_KIND)
            if meta.get("key") == key:
                return {"log": arrays, "cached": True}
        except artifacts.ArtifactError:
            pass  # unreadable: run it again
    if controller in ("pd", "passive"):
        ctrl: Any = controller
    else:
        policy = UCBPolicy.load(controller)
        artifacts.check_policy_xi(controller, policy.xi, sc.command_limits.max_velocity)
        policy.reset(trial.index)
        ctrl = QPolicySystem(policy, sc.control_period)
    _, log = simulate_closed_loop(build_closed_loop(sc, ctrl), scale.trial_duration)
    log = {k: np.asarray(v, dtype=float) for k, v in log.items()}
    if cache is not None:
        artifacts.save_npz(cache, TRIAL_KIND, log, {"key": key, "controller": controller,
                                                    "trial": dataclasses.asdict(trial)})
    return {"log": log, "cached": False}


TRIAL_KIND = "reproduce_trial"


def _trial_key(sc: Scenario, controller: str, trial, scale: Scale) -> str:
    """A hash of everything a trial's log depends on (the policy by its file contents)."""
    import hashlib
    import json

    from drake_phri.station.scenario import scenario_to_dict

    policy = "baseline"
    if controller not in ("pd", "passive"):
        policy = hashlib.sha256(Path(controller).read_bytes()).hexdigest()
    body = {"scenario": scenario_to_dict(sc), "controller": Path(controller).name,
            "policy": policy, "trial": dataclasses.asdict(trial),
            "duration": scale.trial_duration, "step_time": scale.step_time,
            "code": code_fingerprint()}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 of the package's .py files and the model files beside it, so a cached
    trial log is reused only by the code that made it."""
    import hashlib

    import drake_phri

    pkg = Path(drake_phri.__file__).resolve().parent
    files = sorted(pkg.rglob("*.py"))
    models = pkg.parent / "models"
    if models.is_dir():
        files += sorted(f for f in models.rglob("*") if f.is_file())
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.relative_to(pkg.parent)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def trial_metrics(log: dict, trial, scale: Scale) -> dict:
    """StepMetrics (experiments/metrics.py) of one trial log, task cost W_c = PAPER.

    overshoot and settling_time are taken relative to the nominal step (trial.d_start ->
    trial.goal, where the ball starts at rest), so a policy that lets the ball drift
    before the step is not judged on a smaller step; step_metrics' values from the ball's
    measured position at the step are kept as *_measured_start. reached_goal: the ball
    entered the 5 % band after the step; if not, overshoot is nan. Plus safety_stop_time:
    when the SafetyFilter first zeroed the command for a stop (NON_FINITE, STALE or
    FORCE_STOP; nan if never)."""
    from drake_phri.experiments.metrics import overshoot, settling_time, step_metrics
    from drake_phri.systems.safety_filter import SafetyStatus

    m = step_metrics(log, trial.goal, scale.step_time, QuadraticCost(PAPER_WEIGHTS)).as_dict()
    t, d = np.asarray(log["t"]), np.asarray(log["true_ball_state"])[:, 0]
    m["overshoot_measured_start"] = m["overshoot"]
    m["settling_time_measured_start"] = m["settling_time"]
    m["overshoot"] = overshoot(t, d, trial.goal, scale.step_time, trial.d_start)
    m["settling_time"] = settling_time(t, d, trial.goal, scale.step_time, trial.d_start)
    # Overshoot means something only for a ball that got to the goal: one that never
    # entered the 5 % band after the step has none (nan, reported as n/a).
    band = 0.05 * abs(trial.goal - trial.d_start)
    after = t >= scale.step_time
    m["reached_goal"] = bool(np.any(np.abs(d[after] - trial.goal) <= band))
    if not m["reached_goal"]:
        m["overshoot"] = float("nan")
    status = np.asarray(log["safety_status"]).reshape(-1)
    stops = np.flatnonzero(status >= SafetyStatus.NON_FINITE)
    m["safety_stop_time"] = float(log["t"][stops[0]]) if stops.size else float("nan")
    return m


def _quiet_safety_log() -> None:
    """Trial jobs count the SafetyFilter's stops in their logs; no warning per stop."""
    import logging

    logging.getLogger("drake_phri.safety").setLevel(logging.ERROR)


def record_replay(scenario: Scenario, policy_path: str, trial, scale: Scale) -> str:
    """A Meshcat recording (standalone HTML text) of one trial of the policy, with the
    partner's figure (viewer.attach_partner_figure)."""
    from pydrake.systems.analysis import Simulator

    from drake_phri.experiments.closed_loop import build_closed_loop
    from drake_phri.experiments.evaluate import trial_scenario
    from drake_phri.experiments.viewer import attach_partner_figure, start_meshcat
    from drake_phri.learning.policy import UCBPolicy
    from drake_phri.systems.q_policy_system import QPolicySystem

    _quiet_safety_log()
    sc = trial_scenario(scenario, trial, scale.step_time)
    policy = UCBPolicy.load(policy_path)
    policy.reset(trial.index)
    meshcat = start_meshcat()  # only its recording is used: localhost
    try:
        loop = build_closed_loop(sc, QPolicySystem(policy, sc.control_period), meshcat=meshcat)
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


# ---------------------------------------------------------------------- trials
def make_step_trials(n: int, goal_from: float, goal_to: float, seed: int) -> list:
    """n trials of the same goal step, differing in the human's and the vision's seeds."""
    from drake_phri.experiments.evaluate import StepTrial

    trials = []
    for i in range(n):
        ss = np.random.SeedSequence([int(seed), 7, i]).generate_state(2)
        trials.append(StepTrial(i, float(goal_from), float(goal_to), int(ss[0] >> 1),
                                int(ss[1] >> 1)))
    return trials


def goal_step_of(scenario: Scenario) -> tuple[float, float]:
    """(from, to) of the scenario's goal schedule (first and last goal; with one goal,
    from the ball's initial position to it)."""
    goals = [float(g) for _, g in scenario.goal_steps]
    if len(goals) >= 2 and abs(goals[-1] - goals[0]) > 1e-6:
        return goals[0], goals[-1]
    if abs(goals[-1] - scenario.ball.initial_d) < 1e-6:
        raise ReproduceError(
            "the scenario's goal_steps give no goal step (first goal = last goal = "
            "ball.initial_d); add a second [t, d_star] entry"
        )
    return float(scenario.ball.initial_d), goals[-1]


# ---------------------------------------------------------------------- experiments
def forward_model_experiment(fm, held_out, control_period: float) -> tuple[dict, dict]:
    """Experiment 1 on held-out Transitions: (metrics, arrays for the figure)."""
    from drake_phri.experiments.forward_model_eval import evaluate_forward_model

    ev = evaluate_forward_model(fm, held_out)
    keys = ("smse", "nlpd", "within_1_sigma", "within_2_sigma")
    mean = {k: float(np.nanmean([np.nan if m[k] is None else m[k] for m in ev.metrics.values()]))
            for k in keys}
    metrics = {"dims": ev.metrics, "mean": mean, "n_points": len(held_out),
               "training_points": int(fm.X_raw.shape[0])}
    t = np.arange(len(held_out)) * control_period
    return metrics, {"t": t, "names": ev.names, "truth": ev.truth, "mean": ev.mean,
                     "std": ev.std}


def ard_experiment(fm) -> dict:
    """Experiment 2: inverse lengthscales (standardised inputs) of each output GP."""
    rel = np.array([gp.relevance() for gp in fm.gps])
    outputs = [STATE_NAMES[i] for i in MODELLED]
    inputs = list(STATE_NAMES) + list(ACTION_NAMES)
    return {
        "outputs": outputs,
        "inputs": inputs,
        "inverse_lengthscales": rel,
        "most_relevant": {o: inputs[int(np.argmax(rel[j]))] for j, o in enumerate(outputs)},
    }


def human_behaviour_experiment(fm, xi: Sequence[float], n: int = 11) -> dict:
    """Experiment 3: predicted tau after one period over (x_dot, z_dot) at the median
    training state (theta_dot = 0)."""
    state = np.median(fm.X_raw[:, : len(STATE_NAMES)], axis=0)
    x_dot = np.linspace(-xi[0], xi[0], n)
    z_dot = np.linspace(-xi[1], xi[1], n)
    Xg, Zg = np.meshgrid(x_dot, z_dot)  # [i, j] = (x_dot[j], z_dot[i])
    actions = np.stack([Xg.ravel(), Zg.ravel(), np.zeros(Xg.size)], axis=1)
    states = np.repeat(state[None], actions.shape[0], axis=0)
    dm, _ = fm.predict_change(states, actions)
    tau = (state[TAU] + dm[:, MODELLED.index(TAU)]).reshape(Xg.shape)
    i0, j0 = n // 2, n // 2
    push_pull = float(np.ptp(tau[i0, :]))
    lift_lower = float(np.ptp(tau[:, j0]))
    return {"state": state, "x_dot": x_dot, "z_dot": z_dot, "tau": tau,
            "push_pull_range": push_pull, "lift_lower_range": lift_lower,
            "horizontal_dominates": bool(push_pull > lift_lower)}


def step_response_experiment(results: dict[str, list[dict]]) -> dict:
    """Experiment 4: summaries of StepMetrics over trials, per policy."""
    from drake_phri.experiments.report import summary

    out = {}
    for name, trials in results.items():
        ms = [r["metrics"] for r in trials]
        out[name] = {
            "overshoot": summary([m["overshoot"] for m in ms]),
            "settling_time": summary([m["settling_time"] for m in ms]),
            "steady_state_error": summary([m["steady_state_error"] for m in ms]),
            "return": summary([m["trial_return"] for m in ms]),
            "human_force": summary([m["mean_force"] for m in ms]),
            "safety_stops": _stops(ms),
            "reached_goal": int(sum(m["reached_goal"] for m in ms)),
        }
    return out


def _stops(ms: list[dict]) -> dict:
    """{count, trials, first_times}: trials whose command the SafetyFilter stopped."""
    times = [m["safety_stop_time"] for m in ms]
    return {"count": int(sum(np.isfinite(times))), "trials": len(ms),
            "first_times": [t if np.isfinite(t) else None for t in times]}


def force_statistics(t: np.ndarray, signals: np.ndarray) -> dict:
    """Experiment 5 numbers of one variant; signals (n_trials, K) sampled at t (K,)."""
    from drake_phri.experiments.report import summary

    sig = np.asarray(signals, dtype=float)
    if sig.ndim != 2 or sig.shape[1] != t.size or sig.shape[0] < 1:
        raise ValueError(f"force statistics: signals must be (n, {t.size}), got {sig.shape}")
    mean_t = sig.mean(axis=0)
    std_t = sig.std(axis=0, ddof=1) if sig.shape[0] > 1 else np.zeros_like(mean_t)
    thirds = np.array_split(np.arange(t.size), 3)
    return {
        "mean": float(sig.mean()),
        "std": float(std_t.mean()),
        "pooled_std": float(sig.std()),
        "trial_means": summary(sig.mean(axis=1)),
        **{p: float(mean_t[idx].mean()) for p, idx in zip(("start", "middle", "end"), thirds,
                                                           strict=True)},
        "t": t,
        "mean_over_time": mean_t,
        "std_over_time": std_t,
    }


def force_experiment(logs: dict[str, list[dict]]) -> dict:
    """Experiment 5: tau (the wrist's sum of |torques|, the W_c force term) per variant."""
    variants = {}
    for name, trials in logs.items():
        t = trials[0]["log"]["t"][1:]  # skip t = 0 (wrist not read yet)
        tau = np.array([r["log"]["s"][1:, TAU] for r in trials])
        v = force_statistics(t, tau)
        v["weights"] = list(VARIANTS[name])
        hf = [r["metrics"]["mean_force"] for r in trials]
        from drake_phri.experiments.report import summary

        v["human_force"] = summary(hf)
        v["safety_stops"] = _stops([r["metrics"] for r in trials])
        variants[name] = v
    return variants


def learning_curve(out_dir: Path, iterations: int, control_period: float, weights) -> dict:
    """Experiment 6 of one training run: the mean cost of each collection run (iteration
    k ran the policy of iteration k - 1; k = 0 the exploratory one; the last is the final
    policy's extra run) against the seconds of data that policy was trained on. task_cost
    uses W_c = diag(1, 0.2, 0) for every run (comparable); own_cost the run's own W_c."""
    from drake_phri.learning.data import Transitions

    task, own_cost = QuadraticCost(PAPER_WEIGHTS), QuadraticCost(weights)
    files = [out_dir / f"iter_{k:03d}" / "collected.npz" for k in range(iterations)]
    files.append(out_dir / "final_collection.npz")
    cost, own, seconds, used = [], [], [], 0
    for f in files:
        data = Transitions.load(f)
        cost.append(float(np.mean(task(data.next_states))))
        own.append(float(np.mean(own_cost(data.next_states))))
        seconds.append(used * control_period)
        used += len(data)
    return {"iteration": list(range(len(files))), "data_seconds": seconds, "task_cost": cost,
            "own_cost": own, "weights": list(weights)}


def trial_cost(log: dict, scale: Scale) -> float:
    """Mean task cost c(s) (W_c = diag(1, 0.2, 0)) over a trial's periods after the step."""
    after = np.asarray(log["t"]) >= scale.step_time
    return float(np.mean(QuadraticCost(PAPER_WEIGHTS)(np.asarray(log["s"])[after])))


def trial_curve(per_iteration: list[list[dict]], data_seconds: list[float],
                scale: Scale) -> dict:
    """The learning curve on fixed trials: per iteration k, the mean over its policy's
    goal-step trials of trial_cost, at the seconds of data that policy was trained on."""
    from drake_phri.experiments.report import summary

    sums = [summary([trial_cost(r["log"], scale) for r in rs]) for rs in per_iteration]
    return {"policy_iteration": list(range(len(per_iteration))),
            "policy_data_seconds": list(data_seconds[: len(per_iteration)]),
            "trial_task_cost": [s["mean"] for s in sums],
            "trial_task_cost_std": [s["std"] for s in sums]}


# ---------------------------------------------------------------------- the run
def _say(progress: bool, text: str) -> None:
    if progress:
        print(f"[reproduce] {text}", flush=True)


def _parallel(jobs: list, n_jobs: int, progress: bool, desc: str) -> list:
    from joblib import Parallel

    parallel = Parallel(n_jobs=n_jobs, prefer="processes", return_as="generator")
    gen = parallel(jobs)
    if progress:
        from tqdm import tqdm

        gen = tqdm(gen, total=len(jobs), desc=desc)
    return list(gen)


def _display_path(path: str | Path) -> str:
    """path relative to the working directory when it lies below it."""
    p = Path(path).resolve()
    try:
        return str(p.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def reproduce(options: Options) -> dict:
    """Runs steps A-C into options.out; returns the metrics (also in metrics.json)."""
    from joblib import effective_n_jobs

    from drake_phri.experiments import report as rep
    from drake_phri.experiments.cluster import joblib_backend
    from drake_phri.station.scenario import load_scenario

    t_start = time.perf_counter()
    out = Path(options.out)
    out.mkdir(parents=True, exist_ok=True)
    scale = options.scale
    scenario = load_scenario(options.scenario_path)
    goal = goal_step_of(scenario)
    preset = {"path": _display_path(options.preset_path),
              "differs_from_default": preset_differences(scale, options.seed,
                                                         options.preset_path)}
    train_root = out / "train" / scale.name
    with joblib_backend(options.backend, options.address, options.n_jobs):
        n_workers = effective_n_jobs(options.n_jobs)
        trained, b, timings = _train_and_run_trials(options, scenario, goal, train_root, out,
                                                    n_workers)
    if b["replay"] is not None:
        rep._atomic_write_text(out / rep.REPLAY, b["replay"])

    _say(options.progress, "C: experiments, figures, report")
    t_c = time.perf_counter()
    m: dict[str, Any] = {}
    _model_experiments(m, out, train_root / TASK_VARIANT, options, scenario)
    _step_experiment(m, out, b, scale, goal)
    _force_experiment(m, out, b, scale)
    _learning_curves(m, out, b["by_policy"], train_root, scale, scenario.control_period)
    m["claims"] = rep.evaluate_claims(m)
    m["config_comparison"] = rep.compare_configs(m)
    m["replay"] = rep.REPLAY if options.replay else None
    timings["experiments_and_figures"] = time.perf_counter() - t_c
    wall = time.perf_counter() - t_start
    m["run"] = {
        **_run_summary(options, scenario, trained, b, train_root),
        "preset": preset, "wall_time_s": wall, "n_jobs": n_workers,
        "timings_s": timings,
    }
    rep.write_metrics(out / "metrics.json", m)
    rep.write_report(out, m)
    _say(options.progress, f"done in {wall:.0f} s: {out / 'report.md'}")
    return m


def trial_plan(train_root: Path, scale: Scale) -> tuple[dict[str, str], dict[str, int]]:
    """Step B's controllers ({name: 'pd' | 'passive' | policy .npz path}) and how many of
    the trials each runs: the POLICIES and the force variant's policy, and every run's
    earlier iterations (<run>_iter_<k>) for the learning curve on fixed trials."""
    task, preset = train_root / TASK_VARIANT, train_root / PRESET_VARIANT
    controllers = {
        "initial_q": str(task / "policy_init.npz"),
        "trained_q": str(task / "policy.npz"),
        "preset_initial_q": str(preset / "policy_init.npz"),
        "preset_trained_q": str(preset / "policy.npz"),
        "pd": "pd",
        "passive": "passive",
        "with_force_term": str(train_root / "with_force_term" / "policy.npz"),
    }
    counts = {name: scale.step_trials for name in controllers}
    counts["trained_q"] = counts["with_force_term"] = max(scale.step_trials, scale.force_trials)
    for run in RUNS:
        for k in range(scale.iterations - 1):
            name = f"{run}_iter_{k}"
            controllers[name] = str(train_root / run / f"iter_{k:03d}" / "policy.npz")
            counts[name] = scale.step_trials
    return controllers, counts


def _timed(fn, *args) -> dict:
    """{result, seconds}: fn(*args) and its wall time in the worker (a joblib job)."""
    start = time.perf_counter()
    result = fn(*args)
    return {"result": result, "seconds": time.perf_counter() - start}


def _run_of(controller: str, train_root: Path) -> str | None:
    """The RUNS entry whose training writes the policy file `controller` (None for the
    baselines 'pd' and 'passive')."""
    if controller in ("pd", "passive"):
        return None
    return Path(controller).resolve().relative_to(train_root.resolve()).parts[0]


def _train_and_run_trials(options: Options, scenario: Scenario, goal: tuple[float, float],
                          train_root: Path, out: Path, n_workers: int
                          ) -> tuple[dict[str, dict], dict[str, Any], dict[str, Any]]:
    """Steps A and B: (trained, trials, timings).

    trained: {run: train_variant's result}; trials: {trials, by_policy: {name: [run_trial
    result + metrics]}, run, cached, replay (the HTML or None), dir}. The jobs are the
    same as when all training comes first (same inputs, so the same results), scheduled
    in up to three joblib.Parallel calls so that the workers do not wait for the last
    training run: with fewer workers than RUNS, phase 1 trains the first n_workers runs;
    phase 2 trains the others and, beside them, runs the replay and every trial that
    does not need them (the baselines and the policies of phase 1); phase 3 the rest.
    With as many workers as RUNS: all training, then all trials (the baselines beside the
    training when a worker is left over)."""
    from joblib import delayed

    scale = options.scale
    runs = list(RUNS)
    first = runs if n_workers >= len(runs) else runs[:max(n_workers, 1)]
    later = [r for r in runs if r not in first]
    _say(options.progress, f"A: Algorithm 1 x {len(RUNS)} (scale {scale.name}: "
         f"{scale.iterations} iterations, T = {scale.samples_per_iteration}, "
         f"E = {scale.episodes}, H = {scale.horizon}) in {train_root}")
    train_jobs = {
        name: delayed(_timed)(train_variant, str(train_root / name), scenario,
                              options.scenario_path, scale, RUNS[name], options.seed,
                              options.preset_path if name == PRESET_VARIANT else None)
        for name in runs
    }
    controllers, counts = trial_plan(train_root, scale)
    trials = make_step_trials(max(counts.values()), goal[0], goal[1], options.seed)
    keys = [(name, i) for name, c in counts.items() for i in range(c)]
    trial_dir = out / "trials" / scale.name
    trial_jobs = {(name, i): delayed(_timed)(run_trial, scenario, controllers[name], trials[i],
                                              scale, str(trial_dir / f"{name}_{i:02d}.npz"))
                  for name, i in keys}
    needs = {key: _run_of(controllers[key[0]], train_root) for key in keys}
    _say(options.progress, f"B: {len(keys)} goal-step trials ({goal[0]} -> {goal[1]} at "
         f"{scale.step_time} s, {scale.trial_duration} s each)"
         + (" + 1 Meshcat replay" if options.replay else ""))

    # (label, [(key, job)]) per phase; within a phase the longest jobs first.
    baselines = [(("trial", k), trial_jobs[k]) for k in keys if needs[k] is None]
    phases: list[tuple[str, list]] = [
        ("phase_1", [(("train", r), train_jobs[r]) for r in first])]
    if len(first) < n_workers:  # a worker is left over: the baselines beside the training
        phases[0][1].extend(baselines)
        baselines = []
    second = [(("train", r), train_jobs[r]) for r in later]
    if options.replay:
        second.append((("replay", None), delayed(_timed)(
            record_replay, scenario, controllers["trained_q"], trials[0], scale)))
    second += baselines
    second += [(("trial", k), trial_jobs[k]) for k in keys if needs[k] in first]
    phases.append(("phase_2", second))
    phases.append(("phase_3", [(("trial", k), trial_jobs[k]) for k in keys
                               if needs[k] in later]))

    done: dict[tuple, dict] = {}
    timings: dict[str, Any] = {}
    for label, jobs in phases:
        if not jobs:
            continue
        start = time.perf_counter()
        n_train = sum(key[0] == "train" for key, _ in jobs)
        desc = f"{label}: {n_train} training, {len(jobs) - n_train} trials"
        results = _parallel([job for _, job in jobs], options.n_jobs, options.progress, desc)
        done.update(zip([key for key, _ in jobs], results, strict=True))
        timings[label] = time.perf_counter() - start
    timings["job_seconds"] = {
        "training": {r: done[("train", r)]["seconds"] for r in runs},
        "trials": {name: sum(done[("trial", (name, i))]["seconds"] for i in range(c))
                   for name, c in counts.items()},
        "replay": done[("replay", None)]["seconds"] if options.replay else 0.0,
    }
    timings["phase_jobs"] = {
        label: {"training": [k[1] for k, _ in jobs if k[0] == "train"],
                "trials": sum(k[0] == "trial" for k, _ in jobs),
                "replay": any(k[0] == "replay" for k, _ in jobs)}
        for label, jobs in phases}

    trained = {r: done[("train", r)]["result"] for r in runs}
    by_policy: dict[str, list[dict]] = {name: [] for name in counts}
    for name, i in keys:
        r = done[("trial", (name, i))]["result"]
        r["metrics"] = trial_metrics(r["log"], trials[i], scale)
        by_policy[name].append(r)
    b = {"trials": trials, "by_policy": by_policy, "run": len(keys),
         "cached": sum(bool(done[("trial", k)]["result"]["cached"]) for k in keys),
         "replay": done[("replay", None)]["result"] if options.replay else None,
         "dir": trial_dir}
    return trained, b, timings


def _model_experiments(m: dict, out: Path, task_dir: Path, options: Options,
                       scenario: Scenario) -> None:
    """Experiments 1-3 (the default config's task run's final forward model) into m."""
    from drake_phri.experiments import figures
    from drake_phri.experiments import report as rep
    from drake_phri.learning.algorithm import iteration_seed
    from drake_phri.learning.data import Transitions
    from drake_phri.learning.forward_model import ForwardModel

    scale = options.scale
    fm_path = task_dir / f"iter_{scale.iterations - 1:03d}" / "forward_model.npz"
    fm = ForwardModel.load(fm_path)
    held_out = Transitions.load(task_dir / "final_collection.npz")
    fm_metrics, fm_arrays = forward_model_experiment(fm, held_out, scenario.control_period)
    m["forward_model"] = {
        **fm_metrics,
        "held_out_seed": iteration_seed(options.seed, scale.iterations, "collect"),
        "held_out": f"{task_dir / 'final_collection.npz'}: the final policy's collection run "
                    "(random start and goals as in training), not used to fit the model",
        "policy": "trained_q", "model": str(fm_path),
    }
    figures.forward_model_prediction(out / rep.FIGURES["forward_model"], fm_arrays["t"],
                                     fm_arrays["names"], fm_arrays["truth"], fm_arrays["mean"],
                                     fm_arrays["std"])
    m["ard"] = ard_experiment(fm)
    figures.ard_heatmap(out / rep.FIGURES["ard"], m["ard"]["inverse_lengthscales"],
                        m["ard"]["outputs"], m["ard"]["inputs"])
    m["human_behaviour"] = human_behaviour_experiment(fm, list(scenario.command_limits
                                                               .max_velocity))
    hb = m["human_behaviour"]
    figures.human_behaviour(out / rep.FIGURES["human_behaviour"], hb["x_dot"], hb["z_dot"],
                            hb["tau"])


def _step_experiment(m: dict, out: Path, b: dict, scale: Scale,
                     goal: tuple[float, float]) -> None:
    """Experiment 4: every policy of POLICIES on the first step_trials trials, into m."""
    from drake_phri.experiments import figures
    from drake_phri.experiments import report as rep

    step_sets = {p: b["by_policy"][p][: scale.step_trials] for p in POLICIES}
    m["step_response"] = {
        "goal_from": goal[0], "goal_to": goal[1], "step_time": scale.step_time,
        "trials": scale.step_trials,
        "seeds": [dataclasses.asdict(t) for t in b["trials"][: scale.step_trials]],
        "policies": step_response_experiment(step_sets),
    }
    responses = {p: [(r["log"]["t"], r["log"]["true_ball_state"][:, 0]) for r in rs]
                 for p, rs in step_sets.items()}
    figures.step_responses(out / rep.FIGURES["step_response"], responses,
                           [0.0, scale.step_time], list(goal))


def _force_experiment(m: dict, out: Path, b: dict, scale: Scale) -> None:
    """Experiment 5: the two W_c variants (default config) on force_trials trials."""
    from drake_phri.experiments import figures
    from drake_phri.experiments import report as rep

    force_sets = {TASK_VARIANT: b["by_policy"]["trained_q"][: scale.force_trials],
                  "with_force_term": b["by_policy"]["with_force_term"]}
    variants = force_experiment(force_sets)
    m["interaction_force"] = {
        "trials": scale.force_trials,
        "seeds": [dataclasses.asdict(t) for t in b["trials"][: scale.force_trials]],
        "signal": "tau = |tx| + |ty| + |tz| of the wrist F/T sensor (N m), the force term of "
                  "W_c; the human's mean force on the plank (N) is reported beside it",
        "variants": variants,
    }
    figures.interaction_force(
        out / rep.FIGURES["interaction_force"], variants[TASK_VARIANT]["t"],
        {f"{k} W_c = diag{tuple(VARIANTS[k])}": (v["mean_over_time"], v["std_over_time"])
         for k, v in variants.items()},
    )


def _learning_curves(m: dict, out: Path, by_policy: dict, train_root: Path, scale: Scale,
                     control_period: float) -> None:
    """Experiment 6: every run's collection-run and fixed-trial curves, into m."""
    from drake_phri.experiments import figures
    from drake_phri.experiments import report as rep

    curves = {}
    for run in RUNS:
        per_iteration = [by_policy[f"{run}_iter_{k}"] for k in range(scale.iterations - 1)]
        per_iteration.append(by_policy[FINAL_POLICY[run]][: scale.step_trials])
        curves[run] = learning_curve(train_root / run, scale.iterations, control_period,
                                     RUNS[run])
        curves[run].update(trial_curve(per_iteration, curves[run]["data_seconds"][1:], scale))
    init = {p: rep.summary([trial_cost(r["log"], scale) for r in by_policy[p]])
            for p in ("initial_q", "preset_initial_q")}
    m["learning_curve"] = {
        "runs": curves,
        "initial_q_trial_cost": init["initial_q"],
        "preset_initial_q_trial_cost": init["preset_initial_q"],
        "cost": "task cost c(s) with W_c = diag(1, 0.2, 0) per control period: task_cost = "
                "mean c(s') over each collection run; trial_task_cost = mean over the "
                "goal-step trials (experiment 4's seeds) of the mean c(s) after the step",
    }
    figures.learning_curve(
        out / rep.FIGURES["learning_curve"],
        {f"{k}: goal-step trials": (c["policy_data_seconds"], c["trial_task_cost"])
         for k, c in curves.items()},
        dashed={f"{k}: collection runs": (c["data_seconds"], c["task_cost"])
                for k, c in curves.items()},
        points={
            "initialised-only Q (task run)": (curves[TASK_VARIANT]["policy_data_seconds"][0],
                                              init["initial_q"]["mean"]),
            "initialised-only Q (paper preset)": (
                curves[PRESET_VARIANT]["policy_data_seconds"][0], init["preset_initial_q"]["mean"]),
        },
    )


def _run_summary(options: Options, scenario: Scenario, trained: dict, b: dict,
                 train_root: Path) -> dict[str, Any]:
    """metrics["run"]'s description of the inputs and what was reused."""
    scale = options.scale
    return {
        "scale": scale.name,
        "sizes": scale.sizes(),
        "seeds": {"training": options.seed, "trials": f"derived from seed {options.seed}: "
                  "SeedSequence([seed, 7, i]) -> human and vision seeds of trial i"},
        "scenario": options.scenario_path,
        "setup": _setup_summary(scenario),
        "policies": POLICY_DESCRIPTIONS,
        "backend": options.backend or "joblib default (loky processes)",
        "resumed": {k: v["resumed_from"] for k, v in trained.items() if v["resumed_from"]},
        "trials_run": b["run"],
        "cached_trials": b["cached"],
        "artifacts": {"training": str(train_root), "trials": str(b["dir"])},
        "versions": _versions(),
    }


POLICY_DESCRIPTIONS = {
    "initial_q": "argmin Q_UCB of the Q initialised with the immediate expected cost at the "
                 "first iteration's data, before any simulated episode (policy_init.npz)",
    "trained_q": "argmin Q_UCB of the Q after all iterations of Algorithm 1 (policy.npz)",
    "preset_initial_q": "initial_q of the run with the paper preset's learning config",
    "preset_trained_q": "trained_q of the run with the paper preset's learning config",
    "pd": "BallPDController: the hand-tuned (LQR) ball-on-plank baseline",
    "passive": "PassiveRobot: zero velocity command (the human does the task alone)",
    "with_force_term": "trained_q of the run with W_c = diag(1, 0.2, 0.01)",
}


def _setup_summary(sc: Scenario) -> dict[str, Any]:
    """The scenario numbers a reader needs to judge the results."""
    h, v = sc.human, sc.vision
    return {
        "human": {"role": type(h.role).__name__, "stiffness_N_per_m": h.stiffness,
                  "damping_Ns_per_m": h.damping, "delay_s": h.delay, "noise_std": h.noise_std},
        "vision": {"period_s": v.period, "noise_std": v.noise_std,
                   "dropout_probability": v.dropout_probability},
        "control_period_s": sc.control_period,
        "max_velocity": list(sc.command_limits.max_velocity),
        "max_wrist_force_N": sc.safety.max_wrist_force,
        "ball": {"radius_m": sc.ball.radius, "hollow": sc.ball.hollow},
        "plank_length_m": sc.plank.length,
    }


def _versions() -> dict[str, str]:
    import platform
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for name in ("drake_phri", "drake", "numpy", "scipy", "joblib"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "unknown"
    return out


# ---------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="out/report", help="output folder")
    parser.add_argument("--scale", choices=sorted(SCALES), default="demo",
                        help="sizes: smoke (a minute or two), demo (< 10 min), paper")
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO,
                        help="scenario YAML (needs a goal step and a human partner)")
    parser.add_argument("--seed", type=int, default=0, help="seed of training and trials")
    parser.add_argument("--n-jobs", type=int, default=-1,
                        help="joblib workers (-1 = one per CPU, 1 = no subprocesses)")
    parser.add_argument("--backend", default=None,
                        help="joblib backend: loky (default), multiprocessing, dask or ray "
                             "(docs/cluster.md)")
    parser.add_argument("--address", default=None,
                        help="the Dask scheduler or Ray cluster to run on (default: a local "
                             "one of --n-jobs workers)")
    parser.add_argument("--preset", default=str(DEFAULT_PRESET),
                        help="learning config YAML of the paper preset run, trained beside the "
                             "defaults (default: diagrams/learning_paper.yaml)")
    parser.add_argument("--no-replay", action="store_true", help="skip the Meshcat replay")
    parser.add_argument("--no-progress", action="store_true", help="no progress output")


def main(args: argparse.Namespace) -> int:
    from drake_phri.experiments.cluster import ClusterError, check_backend
    from drake_phri.experiments.train import TrainingError
    from drake_phri.learning.artifacts import ArtifactError
    from drake_phri.station.scenario import ScenarioError

    if args.n_jobs == 0:
        print("drake-phri reproduce: --n-jobs must not be 0", file=sys.stderr)
        return 2
    options = Options(
        out=Path(args.out),
        scale=SCALES[args.scale],
        scenario_path=args.scenario,
        seed=args.seed,
        n_jobs=args.n_jobs,
        backend=args.backend,
        address=args.address,
        replay=not args.no_replay,
        progress=not args.no_progress,
        preset_path=args.preset,
    )
    try:
        check_backend(options.backend, options.address)
        reproduce(options)
    except (ScenarioError, TrainingError, ArtifactError, ReproduceError, ClusterError) as err:
        print(f"drake-phri reproduce: {err}", file=sys.stderr)
        return 2
    return 0
