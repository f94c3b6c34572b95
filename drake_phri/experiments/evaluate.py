"""`drake-phri evaluate`: goal-step trials of a learned policy beside the PD and passive
baselines, on the same seeds.

  drake-phri evaluate --policy runs/demo/policy.npz --trials 10

Each trial i draws (from --seed and i) a start d0 and a goal d1 on the other side of the
plank's middle, the human's and the vision's noise seeds; the ball starts at rest at d0
with the goal d0, the goal steps to d1 at --step-time and the trial runs for --duration s.
Every controller runs every trial with the same draws. Printed per controller: mean and
std over trials of the overshoot (%), the settling time to the 5 % band (s; the number of
trials that never settled is shown), the steady-state error, the human's mean force on
the plank (N) and the return (sum of c(s_k) after the step, lower is better); then per
controller the arm joints that reached their effort limit, with the fraction of time at
it (mean and largest over the trials; also in --out's "arm_saturation").
"""

from __future__ import annotations

import argparse
import copy
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_phri.experiments.metrics import StepMetrics, step_metrics
from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.station import Policy
from drake_phri.station.scenario import Scenario

BASELINES = ("pd", "passive")


@dataclass
class StepTrial:
    """One goal-step trial's draws."""

    index: int
    d_start: float
    goal: float
    human_seed: int
    vision_seed: int


def make_trials(n: int, seed: int = 0) -> list[StepTrial]:
    """n seeded trials: d0 in [0.25, 0.4] and d1 in [0.6, 0.75], in a random direction."""
    trials = []
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        lo, hi = rng.uniform(0.25, 0.4), rng.uniform(0.6, 0.75)
        d0, d1 = (lo, hi) if rng.random() < 0.5 else (hi, lo)
        trials.append(
            StepTrial(i, float(d0), float(d1), int(rng.integers(2**31)), int(rng.integers(2**31)))
        )
    return trials


def trial_scenario(base: Scenario, trial: StepTrial, step_time: float) -> Scenario:
    sc = copy.deepcopy(base)
    sc.ball.initial_d = trial.d_start
    sc.ball.initial_d_dot = 0.0
    sc.goal_steps = [[0.0, trial.d_start], [float(step_time), trial.goal]]
    sc.human.seed = trial.human_seed
    sc.vision.seed = trial.vision_seed
    return sc


def run_step_trial(
    base: Scenario,
    controller: str | Policy,
    trial: StepTrial,
    cost: QuadraticCost,
    duration: float = 20.0,
    step_time: float = 1.0,
) -> tuple[StepMetrics, dict]:
    """Runs one trial with a baseline name ('pd', 'passive') or a learning Policy.

    The log is ClosedLoop.log's, plus on a simulated station the arm's torques per plant
    step and "arm_saturation", the per-joint fraction of time at the effort limit
    (simulate.ArmEffortRecorder)."""
    from drake_phri.experiments.closed_loop import build_closed_loop, make_simulator
    from drake_phri.experiments.simulate import ArmEffortRecorder
    from drake_phri.systems.q_policy_system import QPolicySystem

    sc = trial_scenario(base, trial, step_time)
    if isinstance(controller, Policy):
        controller.reset(trial.index)
        controller = QPolicySystem(controller, sc.control_period)
    loop = build_closed_loop(sc, controller)
    if not duration > 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    # closed_loop.simulate_closed_loop's steps, with the effort recorder as monitor.
    simulator = make_simulator(loop)
    effort = None if sc.hardware else ArmEffortRecorder(loop, sc.plant_config.time_step)
    if effort is not None:
        effort.attach(simulator)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    simulator.AdvancePendingEvents()
    log = loop.log(simulator.get_context(), events_done=True)
    if effort is not None:
        log.update(effort.arrays())
    return step_metrics(log, trial.goal, step_time, cost), log


def evaluate_controllers(
    base: Scenario,
    controllers: dict[str, str | Policy],
    trials: list[StepTrial],
    cost: QuadraticCost,
    duration: float = 20.0,
    step_time: float = 1.0,
    progress=None,
    saturation: dict[str, list[np.ndarray]] | None = None,
) -> dict[str, list[StepMetrics]]:
    """Every controller on every trial; {name: [StepMetrics per trial]}. saturation, when
    given, gets {name: [per-joint fraction of time at the effort limit, per trial]}."""
    results: dict[str, list[StepMetrics]] = {name: [] for name in controllers}
    jobs = [(name, t) for name in controllers for t in trials]
    it = progress(jobs, desc="trials") if progress else jobs
    for name, t in it:
        m, log = run_step_trial(base, controllers[name], t, cost, duration, step_time)
        results[name].append(m)
        if saturation is not None and "arm_saturation" in log:
            saturation.setdefault(name, []).append(np.asarray(log["arm_saturation"]))
    return results


def summarize_saturation(saturation: dict[str, list[np.ndarray]]) -> dict[str, dict]:
    """Per controller and arm joint (models.ARM_JOINTS): the mean and the largest over
    trials of the fraction of time at the effort limit."""
    from drake_phri.station import models

    out = {}
    for name, fractions in saturation.items():
        f = np.array(fractions, dtype=float).reshape(-1, len(models.ARM_JOINTS))
        out[name] = {
            joint: {"mean": float(f[:, j].mean()), "max": float(f[:, j].max())}
            for j, joint in enumerate(models.ARM_JOINTS)
        }
    return out


def format_saturation_table(summary: dict[str, dict]) -> str:
    """One line per controller: the joints that reached their effort limit, with the mean
    (and the largest) fraction of time at it over the trials."""
    lines = ["arm effort at limit, fraction of time, mean (max) over trials:"]
    for name, joints in summary.items():
        parts = [
            f"{joint.removesuffix('_joint')} {v['mean']:.3f} ({v['max']:.3f})"
            for joint, v in joints.items()
            if v["max"] > 0
        ]
        lines.append(f"  {name:12s}" + (", ".join(parts) or "none"))
    return "\n".join(lines)


def summarize(results: dict[str, list[StepMetrics]]) -> dict[str, dict[str, float]]:
    """Mean and std per metric and controller (nan settling times counted, not averaged)."""
    out = {}
    for name, ms in results.items():
        row: dict[str, float] = {}
        for key in StepMetrics.__dataclass_fields__:
            v = np.array([getattr(m, key) for m in ms], dtype=float)
            ok = v[np.isfinite(v)]
            row[key + "_mean"] = float(ok.mean()) if ok.size else float("nan")
            row[key + "_std"] = float(ok.std()) if ok.size else float("nan")
            row[key + "_missing"] = int(v.size - ok.size)
        out[name] = row
    return out


def format_table(summary: dict[str, dict[str, float]]) -> str:
    cols = [
        ("overshoot", "overshoot %", "{:.1f}"),
        ("settling_time", "settle 5% s", "{:.2f}"),
        ("steady_state_error", "ss error", "{:.3f}"),
        ("mean_force", "force N", "{:.2f}"),
        ("trial_return", "return", "{:.2f}"),
    ]
    head = f"{'controller':12s}" + "".join(f"{c[1]:>20s}" for c in cols)
    lines = [head, "-" * len(head)]
    for name, row in summary.items():
        cells = []
        for key, _, fmt in cols:
            cell = f"{fmt.format(row[key + '_mean'])} +- {fmt.format(row[key + '_std'])}"
            if row[key + "_missing"]:
                cell += f" ({row[key + '_missing']}x)"
            cells.append(f"{cell:>20s}")
        lines.append(f"{name:12s}" + "".join(cells))
    lines.append(
        "(Nx) = trials without a value (never settled); return = sum of c(s_k) after the step"
    )
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", required=True, help="policy artifact (.npz) from train")
    parser.add_argument(
        "--scenario",
        default=None,
        help="scenario YAML (default: the one the policy was trained on, if recorded)",
    )
    parser.add_argument("--trials", type=int, default=10, help="goal-step trials per controller")
    parser.add_argument("--seed", type=int, default=0, help="seed of the trials' goals and noise")
    parser.add_argument("--duration", type=float, default=20.0, help="s per trial")
    parser.add_argument("--step-time", type=float, default=1.0, help="s, when the goal steps")
    parser.add_argument(
        "--baselines", default="pd,passive", help="comma-separated: pd, passive (or empty)"
    )
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    import math

    from drake_phri.learning.artifacts import ArtifactError, check_policy_xi, save_json
    from drake_phri.learning.policy import UCBPolicy
    from drake_phri.outputs import check_output_file
    from drake_phri.station.scenario import ScenarioError, load_scenario

    try:
        policy = UCBPolicy.load(args.policy)
    except ArtifactError as err:
        print(f"drake-phri evaluate: {err}", file=sys.stderr)
        return 2
    meta = _policy_meta(args.policy)
    scenario_path = args.scenario or meta.get("scenario_path") or "diagrams/sim_default.yaml"
    try:
        scenario = load_scenario(scenario_path)
        check_policy_xi(args.policy, policy.xi, scenario.command_limits.max_velocity)
    except (ScenarioError, ArtifactError) as err:
        print(f"drake-phri evaluate: {err}", file=sys.stderr)
        return 2
    if (args.trials < 1 or args.seed < 0 or not math.isfinite(args.duration)
            or not args.duration > args.step_time >= 0):
        print(
            "drake-phri evaluate: need --trials >= 1, --seed >= 0 and a finite "
            f"--duration > --step-time >= 0, got --trials {args.trials} --seed {args.seed} "
            f"--duration {args.duration} --step-time {args.step_time}",
            file=sys.stderr,
        )
        return 2
    try:
        check_output_file(args.out, "--out")
    except ValueError as err:
        print(f"drake-phri evaluate: {err}", file=sys.stderr)
        return 2
    baselines = [b for b in args.baselines.split(",") if b]
    for b in baselines:
        if b not in BASELINES:
            print(f"drake-phri evaluate: unknown baseline '{b}' (pd, passive)", file=sys.stderr)
            return 2
    cost = QuadraticCost(meta.get("cost_weights", (1.0, 0.2, 0.0)))
    controllers: dict[str, str | Policy] = {"learned": policy}
    controllers.update({b: b for b in baselines})
    progress = None
    if not args.no_progress:
        from tqdm import tqdm

        progress = tqdm
    trials = make_trials(args.trials, args.seed)
    saturation: dict[str, list[np.ndarray]] = {}
    results = evaluate_controllers(
        scenario, controllers, trials, cost, args.duration, args.step_time, progress,
        saturation,
    )
    summary = summarize(results)
    saturation_summary = summarize_saturation(saturation)
    print(f"scenario {scenario_path}, {args.trials} trials, seed {args.seed}")
    print(format_table(summary))
    if saturation_summary:
        print(format_saturation_table(saturation_summary))
    if args.out:
        save_json(
            args.out,
            "evaluation",
            _finite_json(
                {
                    "policy": str(args.policy),
                    "scenario": str(scenario_path),
                    "seed": args.seed,
                    "trials": [t.__dict__ for t in trials],
                    "summary": summary,
                    "arm_saturation": saturation_summary,
                    "per_trial": {k: [m.as_dict() for m in v] for k, v in results.items()},
                }
            ),
        )
    return 0


def _policy_meta(path: str | Path) -> dict:
    from drake_phri.learning.artifacts import load_npz

    _, meta = load_npz(path, "policy")
    return meta


def _finite_json(obj):
    """nan/inf -> None (JSON has no nan)."""
    if isinstance(obj, dict):
        return {k: _finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_json(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj
