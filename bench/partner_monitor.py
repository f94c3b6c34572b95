"""The partner monitor's false alarms and detection times, and the forward model's
calibration, per training run and scenario (the numbers of docs/decisions.md, 2026-12-24).

For each training run (an equal-partner `drake-phri train` folder: its policy.npz and the
forward model of its last iteration) and each scenario, evaluate's goal-step trials
(trials.make_trials: --trials draws from --seed, the goal stepping at 1 s, --duration s)
with the learned policy and the model in the loop (ModelMonitor's default rule); prints
one row per run and scenario: the share of outcomes within 1 and 2 sigma (overall and of
the pose entries x, z, theta), in how many trials the monitor fired and when (s from
t = 0, the partner being the scenario's from the start).

Usage: .venv/bin/python bench/partner_monitor.py --runs runs/eq0 runs/eq1 \\
           [--train] [--trials 10] [--seed 0] [--duration 20]
--train trains every run folder that has no policy.npz (3 iterations of train's defaults on
diagrams/sim_equal_partner.yaml, seed = the folder's index in --runs), about 20 s each.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "lcm:meshcat")

from drake_phri.experiments.controllers import LearnedPolicy  # noqa: E402
from drake_phri.experiments.evaluate import evaluate_controllers, summarize_predictions  # noqa: E402
from drake_phri.experiments.trials import make_trials, quiet_safety_log  # noqa: E402
from drake_phri.learning.costs import QuadraticCost  # noqa: E402
from drake_phri.station.forward_model_side import (  # noqa: E402
    forward_model_for_policy,
    load_forward_model,
)
from drake_phri.station.scenario import load_scenario  # noqa: E402

EQUAL = "diagrams/sim_equal_partner.yaml"
SCENARIOS = (EQUAL, "diagrams/sim_delay_partner.yaml", "diagrams/sim_leader_partner.yaml",
             "diagrams/sim_passive_partner.yaml")


def train(out: Path, seed: int) -> None:
    from drake_phri.experiments.train import TrainingRun
    from drake_phri.learning.config import LearningConfig

    run = TrainingRun(out, load_scenario(EQUAL), EQUAL, LearningConfig(seed=seed))
    run.run(3, run.start_or_resume(False))


def row(run: Path, scenario_path: str, trials, duration: float) -> str:
    scenario = load_scenario(scenario_path)
    model_path = forward_model_for_policy(run / "policy.npz")
    model = load_forward_model(model_path, scenario)
    predictions: dict = {}
    evaluate_controllers(scenario, {"learned": LearnedPolicy(str(run / "policy.npz"))},
                         trials, QuadraticCost(), duration, 1.0, forward_model=model,
                         predictions=predictions)
    pooled, fired = summarize_predictions(predictions)
    c, t = pooled["learned"], np.asarray(fired["learned"], dtype=float)
    hit = t[np.isfinite(t)]
    pose = slice(0, 3)
    pose_1 = c.within_1[pose].sum() / c.n[pose].sum()
    pose_2 = c.within_2[pose].sum() / c.n[pose].sum()
    when = (f"{np.median(hit):.2f} [{hit.min():.2f}-{hit.max():.2f}]" if hit.size else "-")
    return (f"| {run.name} | {Path(scenario_path).stem} | {c.overall(1):.3f} / "
            f"{c.overall(2):.3f} | {pose_1:.3f} / {pose_2:.3f} | {hit.size} of {t.size} | "
            f"{when} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", nargs="+", required=True, type=Path)
    parser.add_argument("--train", action="store_true")
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    args = parser.parse_args()
    quiet_safety_log()
    for i, run in enumerate(args.runs):
        if not (run / "policy.npz").is_file():
            if not args.train:
                print(f"{run}: no policy.npz (--train trains it)", file=sys.stderr)
                return 2
            train(run, i)
    trials = make_trials(args.trials, args.seed)
    print("| run | scenario | within 1 / 2 sigma, all | pose x, z, theta | monitor fired | "
          "at t (s), median [range] |")
    print("|---|---|---|---|---|---|")
    for run in args.runs:
        for scenario in args.scenarios:
            print(row(run, scenario, trials, args.duration), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
