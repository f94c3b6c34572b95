"""The learning acceptance criterion across training seeds (the table in docs/learning.md).

For each training seed: Algorithm 1 for `--iterations` on the scenario (default the equal
partner), then the initialised-only and the trained policy on the acceptance test's 5
goal-step trials (make_trials(5, 0), step at 1 s, 20 s); the passive and PD baselines once
on the same trials. Prints a markdown table: mean return (sum of c(s_k) after the step,
W_c = the paper's), trials settled within +-0.05, force stops, and whether the criterion
holds (trained below initialised-only, every trial settled, no stop).

  python -m drake_phri.experiments.seed_sweep --seeds 0 1 2 3 4 5 --out runs/sweep

About a minute per seed on one core; `--jobs 2` runs two seeds at a time. A learning
config file (`--config`, as for `drake-phri train`) overrides the defaults.
"""

from __future__ import annotations

import argparse
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SCENARIO = ROOT / "diagrams" / "sim_equal_partner.yaml"


def evaluate(scenario, controller, n_trials: int) -> dict:
    """Mean return, settled count and force-stop count of one controller on the test's
    trials (a policy object, 'passive' or 'pd')."""
    from drake_phri.experiments.evaluate import make_trials, run_step_trial
    from drake_phri.learning.costs import QuadraticCost
    from drake_phri.systems.safety_filter import SafetyStatus

    returns, settled, stops = [], 0, 0
    for trial in make_trials(n_trials, 0):
        m, log = run_step_trial(scenario, controller, trial, QuadraticCost(), 20.0, 1.0)
        returns.append(m.trial_return)
        settled += int(np.isfinite(m.settled_within))
        stops += int(np.any(np.asarray(log["safety_status"]) == SafetyStatus.FORCE_STOP))
    return {"return": float(np.mean(returns)), "settled": settled, "stops": stops}


def sweep_one(seed: int, scenario_path: str, config_path: str | None, iterations: int,
              n_trials: int, out: str) -> dict:
    """Trains at one seed (in out/seed_<seed>) and evaluates both policies."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from drake_phri.experiments.train import TrainingRun, load_training_config
    from drake_phri.learning.config import config_from_dict, config_to_dict
    from drake_phri.station.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    if config_path:
        config, collection = load_training_config(config_path)
        config = config_from_dict({**config_to_dict(config), "seed": int(seed)})
    else:
        config, collection = config_from_dict({"seed": int(seed)}), None
    folder = Path(out) / f"seed_{seed}"
    run = TrainingRun(folder, scenario, scenario_path, config, collection)
    state = run.run(iterations, run.start_or_resume((folder / "metadata.json").exists()))
    init = evaluate(scenario, state.initial_policy, n_trials)
    trained = evaluate(scenario, state.policy, n_trials)
    holds = (
        trained["return"] < init["return"]
        and trained["settled"] == n_trials
        and init["stops"] == trained["stops"] == 0
    )
    return {"seed": seed, "init": init, "trained": trained, "holds": holds}


def table(rows: list[dict], baselines: dict[str, dict], n_trials: int) -> str:
    lines = [
        "| training seed | initialised-only Q | trained Q | trained settled | stops | holds |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        i, t = r["init"], r["trained"]
        lines.append(
            f"| {r['seed']} | {i['return']:.2f} | {t['return']:.2f} | "
            f"{t['settled']}/{n_trials} | {i['stops'] + t['stops']} | "
            f"{'yes' if r['holds'] else 'no'} |"
        )
    held = sum(r["holds"] for r in rows)
    base = ", ".join(
        f"{name} {b['return']:.2f} ({b['settled']}/{n_trials} settled)"
        for name, b in baselines.items()
    )
    lines += ["", f"criterion holds at {held} of {len(rows)} seeds; baselines: {base}"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    parser.add_argument("--scenario", default=str(DEFAULT_SCENARIO))
    parser.add_argument("--config", default=None, help="learning config YAML (optional)")
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", default="runs/seed_sweep")
    args = parser.parse_args(argv)
    if args.iterations < 1 or args.trials < 1 or args.jobs < 1:
        parser.error("--iterations, --trials and --jobs must be >= 1")
    os.environ.setdefault("DRAKE_ALLOW_NETWORK", "lcm:meshcat")
    from drake_phri.station.scenario import load_scenario

    jobs = [(s, args.scenario, args.config, args.iterations, args.trials, args.out)
            for s in args.seeds]
    if args.jobs == 1:
        rows = [sweep_one(*j) for j in jobs]
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(sweep_one, *zip(*jobs, strict=True)))
    scenario = load_scenario(args.scenario)
    baselines = {name: evaluate(scenario, name, args.trials) for name in ("passive", "pd")}
    print(table(rows, baselines, args.trials))
    return 0


if __name__ == "__main__":
    sys.exit(main())
