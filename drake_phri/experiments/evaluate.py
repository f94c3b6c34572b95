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
it (mean and largest over the trials; also in --out's "arm_saturation"). With a forward
model (--forward-model; by default the policy's own, from its training run) every trial
logs its one-period-ahead prediction beside the outcome, and the end prints, per
controller, the share of outcomes within 1 and 2 sigma of it, per modelled entry and
overall, and in how many trials the partner monitor fired (--out's "forward_model").
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
from typing import TYPE_CHECKING

import numpy as np

from drake_phri.experiments.controllers import (
    LearnedPolicy,
    parse_baseline,
    parse_controller,
)
from drake_phri.experiments.metrics import StepMetrics
from drake_phri.experiments.trials import Controller, StepTrial, make_trials, run_trial
from drake_phri.learning.costs import QuadraticCost
from drake_phri.station.forward_model_side import FORWARD_MODEL_HELP
from drake_phri.station.scenario import Scenario

if TYPE_CHECKING:
    from drake_phri.hardware.prediction_calibration import Calibration
    from drake_phri.learning.forward_model import ForwardModel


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
    forward_model: ForwardModel | None = None,
    predictions: dict[str, list[tuple[Calibration, float]]] | None = None,
) -> dict[str, list[StepMetrics]]:
    """Every controller on every trial (trials.run_trial); {name: [StepMetrics per trial]}.
    saturation, when given, gets {name: [per-joint fraction of time at the effort limit,
    per trial]}. forward_model: wired into every trial; predictions, when given, gets
    {name: [(the trial's Calibration, the time the partner monitor fired or nan)]}."""
    from drake_phri.hardware.prediction_calibration import log_calibration, monitor_fired_at

    results: dict[str, list[StepMetrics]] = {name: [] for name in controllers}
    jobs = [(name, t) for name in controllers for t in trials]
    it = progress(jobs, desc="trials") if progress else jobs
    for name, t in it:
        result = run_trial(base, controllers[name], t, duration, step_time, cost,
                           forward_model=forward_model)
        results[name].append(result.metrics.step)
        if saturation is not None and "arm_saturation" in result.log:
            saturation.setdefault(name, []).append(result.log["arm_saturation"])
        if predictions is not None and forward_model is not None:
            predictions.setdefault(name, []).append(
                (log_calibration(result.log), monitor_fired_at(result.log))
            )
    return results


def summarize_predictions(
    predictions: dict[str, list[tuple[Calibration, float]]],
) -> tuple[dict[str, Calibration], dict[str, list[float]]]:
    """Per controller: the trials' calibrations pooled, and the monitor's times (s, nan:
    it did not fire) per trial."""
    pooled, fired = {}, {}
    for name, per_trial in predictions.items():
        pooled[name] = functools.reduce(lambda a, b: a.merge(b), [c for c, _ in per_trial])
        fired[name] = [t for _, t in per_trial]
    return pooled, fired


def format_monitor(fired: dict[str, list[float]]) -> str:
    """One line per controller: in how many trials the partner monitor fired, and when."""
    from drake_phri.systems import model_monitor as mm

    lines = [f"partner monitor (miss share over the last {mm.WINDOW} periods > "
             f"{mm.THRESHOLD:g}, outside {mm.SIGMAS:g} sigma in x, z, theta):"]
    for name, times in fired.items():
        t = np.asarray(times, dtype=float)
        hit = t[np.isfinite(t)]
        when = f", at t = {', '.join(f'{v:.2f}' for v in hit)} s" if hit.size else ""
        lines.append(f"  {name:12s}fired in {hit.size} of {t.size} trials{when}")
    return "\n".join(lines)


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
    parser.add_argument("--forward-model", default=None, help=FORWARD_MODEL_HELP)
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    from drake_phri.learning.artifacts import ArtifactError, save_json
    from drake_phri.station.scenario import ScenarioError

    try:
        scenario_path, scenario, meta = _inputs(args)
        model_path, model = _forward_model(args, scenario)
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
    predictions: dict[str, list] = {}
    results = evaluate_controllers(
        scenario, controllers, trials, cost, args.duration, args.step_time, progress,
        saturation, model, predictions,
    )
    summary = summarize(results)
    saturation_summary = summarize_saturation(saturation)
    print(f"scenario {scenario_path}, {args.trials} trials, seed {args.seed}")
    print(format_table(summary))
    if saturation_summary:
        print(format_saturation_table(saturation_summary))
    forward_model = _report_predictions(model_path, predictions)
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
            "forward_model": forward_model,
        }))
    return 0


def _forward_model(args: argparse.Namespace, scenario: Scenario):
    """(--forward-model's path or None, the loaded model or None); ArtifactError."""
    from drake_phri.station.forward_model_side import load_forward_model, resolve_forward_model

    path = resolve_forward_model(args.forward_model, args.policy)
    return path, (load_forward_model(path, scenario) if path is not None else None)


def _report_predictions(model_path, predictions: dict[str, list]) -> dict | None:
    """Prints the forward model's calibration per controller and the monitor's line;
    returns them for --out (None without a model)."""
    if model_path is None:
        print("forward model: none (--forward-model; the policy's run has none)")
        return None
    from drake_phri.hardware.prediction_calibration import format_calibration
    from drake_phri.systems import model_monitor as mm

    pooled, fired = summarize_predictions(predictions)
    print(f"forward model {model_path}")
    print(format_calibration(pooled))
    print(format_monitor(fired))
    return {
        "path": str(model_path),
        "calibration": {name: c.as_dict() for name, c in pooled.items()},
        "monitor": {
            "rule": {"window_periods": mm.WINDOW, "threshold": mm.THRESHOLD,
                     "sigmas": mm.SIGMAS, "entries": list(mm.ENTRIES)},
            "fired_at": fired,
        },
    }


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
