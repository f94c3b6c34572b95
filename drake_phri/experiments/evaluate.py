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
import dataclasses
import sys

import numpy as np

from drake_phri.experiments.controllers import (
    LearnedPolicy,
    parse_baseline,
    parse_controller,
)
from drake_phri.experiments.metrics import StepMetrics
from drake_phri.experiments.trials import Controller, StepTrial, make_trials, run_trial
from drake_phri.learning.costs import QuadraticCost
from drake_phri.station.scenario import Scenario


class EvaluateError(ValueError):
    """The evaluation cannot start with these inputs; the message says why."""


def run_step_trial(base: Scenario, controller: Controller | str, trial: StepTrial,
                   cost: QuadraticCost, duration: float = 20.0,
                   step_time: float = 1.0) -> tuple[StepMetrics, dict]:
    """One trial (trials.run_trial) of a controller variant, a learning Policy, or a
    controller's command-line form ('pd', 'passive', a policy .npz path); returns its
    StepMetrics and log (with the arm's torques on a simulated station)."""
    if isinstance(controller, str):
        controller = parse_controller(controller)
    result = run_trial(base, controller, trial, duration, step_time, cost)
    return result.metrics.step, result.log


def evaluate_controllers(
    base: Scenario,
    controllers: dict[str, Controller],
    trials: list[StepTrial],
    cost: QuadraticCost,
    duration: float = 20.0,
    step_time: float = 1.0,
    progress=None,
    saturation: dict[str, list[np.ndarray]] | None = None,
) -> dict[str, list[StepMetrics]]:
    """Every controller on every trial (trials.run_trial); {name: [StepMetrics per trial]}.
    saturation, when given, gets {name: [per-joint fraction of time at the effort limit,
    per trial]}."""
    results: dict[str, list[StepMetrics]] = {name: [] for name in controllers}
    jobs = [(name, t) for name in controllers for t in trials]
    it = progress(jobs, desc="trials") if progress else jobs
    for name, t in it:
        result = run_trial(base, controllers[name], t, duration, step_time, cost)
        results[name].append(result.metrics.step)
        if saturation is not None and "arm_saturation" in result.log:
            saturation.setdefault(name, []).append(result.log["arm_saturation"])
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
    from drake_phri.learning.artifacts import ArtifactError, save_json
    from drake_phri.station.scenario import ScenarioError

    try:
        scenario_path, scenario, meta = _inputs(args)
        controllers = {"learned": LearnedPolicy(str(args.policy))}
        for name in [b for b in args.baselines.split(",") if b]:
            controllers[name] = parse_baseline(name)
    except (ScenarioError, ArtifactError, EvaluateError, ValueError) as err:
        print(f"drake-phri evaluate: {err}", file=sys.stderr)
        return 2
    cost = QuadraticCost(meta.get("cost_weights", (1.0, 0.2, 0.0)))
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
        from drake_phri.experiments.report_metrics import to_jsonable

        save_json(args.out, "evaluation", to_jsonable({
            "policy": str(args.policy),
            "scenario": str(scenario_path),
            "seed": args.seed,
            "trials": [dataclasses.asdict(t) for t in trials],
            "summary": summary,
            "arm_saturation": saturation_summary,
            "per_trial": {k: [m.as_dict() for m in v] for k, v in results.items()},
        }))
    return 0


def _inputs(args: argparse.Namespace) -> tuple[str, Scenario, dict]:
    """(scenario path, scenario, the policy's metadata), every input checked before a
    trial runs: the policy file, its xi and control period against the scenario, the
    sizes, --out."""
    import math

    from drake_phri.learning.artifacts import check_policy_scenario, load_npz
    from drake_phri.learning.policy import UCBPolicy
    from drake_phri.outputs import check_output_file
    from drake_phri.station.scenario import load_scenario

    policy = UCBPolicy.load(args.policy)
    _, meta = load_npz(args.policy, "policy")
    scenario_path = args.scenario or meta.get("scenario_path") or "diagrams/sim_default.yaml"
    scenario = load_scenario(scenario_path)
    check_policy_scenario(args.policy, policy.settings, scenario.command_limits.max_velocity,
                          scenario.control_period)
    if (args.trials < 1 or args.seed < 0 or not math.isfinite(args.duration)
            or not args.duration > args.step_time >= 0):
        raise EvaluateError(
            "need --trials >= 1, --seed >= 0 and a finite "
            f"--duration > --step-time >= 0, got --trials {args.trials} --seed {args.seed} "
            f"--duration {args.duration} --step-time {args.step_time}"
        )
    check_output_file(args.out, "--out")
    return scenario_path, scenario, meta
