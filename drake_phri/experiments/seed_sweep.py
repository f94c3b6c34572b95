"""The learning acceptance criteria across training seeds and scenarios (docs/learning.md).

For each scenario (default the equal partner) and training seed: Algorithm 1 for
`--iterations` (drake-phri train's layout in OUT/<scenario stem>/seed_<seed>, resumed when
it is there), then on the same goal-step trials, make_trials(--trials, 0) (goal step at
1 s, 20 s each): the initialised-only policy (the state's initial_policy) and each
iteration's policy (iter_NNN/policy.npz; the last is the final, "learned" one), and the
learned-model LQR (model_lqr.py: the LQR of the last forward model's physics mean with Q's
cost, which tells how much of a gap to PD is the model and how much Q). The PD and passive
baselines once per scenario on the same trials.

  python -m drake_phri.experiments.seed_sweep --seeds 0 1 2 --trials 10 --jobs 2 \\
      --scenarios diagrams/sim_equal_partner.yaml diagrams/sim_delay_partner.yaml \\
      --config diagrams/learning_paper.yaml --markdown runs/seed_sweep/tables.md

One joblib job per (scenario, training seed) and per (scenario, baseline), each building
its own Drake objects from picklable inputs (paths, numbers); `--backend` picks the joblib
backend (default loky processes; dask or ray, on the cluster at `--address`: cluster.py,
docs/cluster.md). Each job's per-trial results are cached as JSON in OUT
(sweep_results.json in the seed's folder, baseline_<name>.json beside them), keyed by a
hash of everything they depend on (scenario, learning config, seed, iterations, trials,
trial length, the package's code), so a rerun reuses the finished jobs and a rerun with
other trials or iterations recomputes them (training resumes from its artifacts).

Per trial: return = StepMetrics.trial_return, the sum of c(s_k) (W_c = the paper's,
QuadraticCost()) over the control periods after the step; true return =
StepMetrics.true_state_return, the same sum on the true ball state (it compares vision
estimators, whose estimate the return charges); settled = |d - d*| stays within
0.05 from some time after the step to the end (StepMetrics.settled_within is finite);
overshoot = StepMetrics.overshoot (% of the step); cost per period = return / the number of
logged control periods after the step (the log has one row per control period, so this is
the mean of c(s) over them); force stop = the SafetyFilter latched a FORCE_STOP.

Printed per scenario: a markdown table (one row per training seed) and verdict lines
computed from the numbers (sweep_verdicts.py, rules in `verdicts`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_phri.experiments.controllers import BASELINES, Baseline
from drake_phri.experiments.sweep_verdicts import scenario_markdown, seed_row, verdicts

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SCENARIO = ROOT / "diagrams" / "sim_equal_partner.yaml"
EQUAL_PARTNER = "sim_equal_partner"
DURATION = 20.0  # s per trial
STEP_TIME = 1.0  # s, when the goal steps
RESULTS_FILE = "sweep_results.json"
CACHE_KIND = "seed_sweep_job"


class SweepError(ValueError):
    """The sweep cannot start with these inputs; the message says why."""


# ---------------------------------------------------------------------- jobs (picklable)
def _quiet() -> None:
    import logging

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("DRAKE_ALLOW_NETWORK", "lcm:meshcat")
    logging.getLogger("drake_phri.safety").setLevel(logging.ERROR)


def trial_record(m) -> dict:
    """One trial's numbers (see the module docstring) from its trials.TrialMetrics; the
    keys of the cached JSON."""
    return {
        "return": float(m.step.trial_return),
        "true_return": float(m.step.true_state_return),
        "settled": bool(np.isfinite(m.step.settled_within)),
        "overshoot": float(m.step.overshoot),
        "cost_per_period": m.cost_per_period,
        "force_stop": m.force_stop,
    }


def evaluate(scenario, controller, n_trials: int, duration: float = DURATION) -> list[dict]:
    """trial_record of one controller (trials.Controller: a variant or a Policy) per trial
    of make_trials(n_trials, 0) (trials.run_trials)."""
    from drake_phri.experiments.trials import make_trials, run_trials
    from drake_phri.learning.costs import QuadraticCost

    results = run_trials(scenario, controller, make_trials(n_trials, 0), duration, STEP_TIME,
                         QuadraticCost())
    return [trial_record(r.metrics) for r in results]


def training_config(config_path: str | None, seed: int):
    """(LearningConfig, CollectionSettings) of the config file (or the defaults) at seed."""
    from drake_phri.experiments.train import load_training_config

    config, collection = load_training_config(config_path)
    return dataclasses.replace(config, seed=int(seed)), collection


def train_job(scenario_path: str, config_path: str | None, seed: int, iterations: int,
              n_trials: int, duration: float, folder: str, key: str) -> dict:
    """Algorithm 1 at one seed in `folder` (resumed), then the initialised-only and every
    iteration's policy on the trials; the results are cached in folder/RESULTS_FILE."""
    _quiet()
    from drake_phri.experiments.controllers import LearnedPolicy
    from drake_phri.experiments.train import TrainingRun
    from drake_phri.station.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    config, collection = training_config(config_path, seed)
    out = Path(folder)
    run = TrainingRun(out, scenario, str(scenario_path), config, collection)
    state = run.run(iterations, run.start_or_resume((out / "metadata.json").exists()))
    results = {
        "init": evaluate(scenario, state.initial_policy, n_trials, duration),
        "iterations": [
            evaluate(scenario, LearnedPolicy(str(out / f"iter_{k:03d}" / "policy.npz")),
                     n_trials, duration)
            for k in range(iterations)
        ],
        "model_lqr": None,
    }
    lqr = model_lqr_policy(state, run.config)  # (xi: the scenario's)
    if lqr is not None:
        results["model_lqr"] = evaluate(scenario, lqr, n_trials, duration)
    _save_cache(out / RESULTS_FILE, key, results)
    return results


def model_lqr_policy(state, config):
    """The learned-model LQR baseline of a finished run (model_lqr.py): the discounted LQR
    of its last forward model's physics mean with the cost, gamma and action cost its Q
    learned; None when the forward model has no physics mean (the paper preset)."""
    from drake_phri.learning.model_lqr import ModelLQRPolicy

    fm, q = state.forward_model, state.q
    if fm is None or q is None or not fm.config.physics_mean:
        return None
    return ModelLQRPolicy.from_model(fm, q.cost, q.gamma, q.action_weights, config.ucb.xi,
                                     config.ucb.search.pivot_arm, config.ucb.search.hold_gain)


def baseline_job(scenario_path: str, baseline: Baseline, n_trials: int, duration: float,
                 path: str, key: str) -> list[dict]:
    """One baseline on the trials, cached in `path`."""
    _quiet()
    from drake_phri.station.scenario import load_scenario

    results = evaluate(load_scenario(scenario_path), baseline, n_trials, duration)
    _save_cache(Path(path), key, results)
    return results


# ---------------------------------------------------------------------- cache
def job_key(**fields: Any) -> str:
    """SHA-256 of everything a job's results depend on (plus the package's code)."""
    from drake_phri.experiments.cache_keys import content_key

    return content_key(fields)


def _save_cache(path: Path, key: str, results: Any) -> None:
    from drake_phri.experiments.report_metrics import atomic_write_text, to_jsonable

    body = {"kind": CACHE_KIND, "key": key, "results": to_jsonable(results)}
    atomic_write_text(path, json.dumps(body, allow_nan=False) + "\n")


def _load_cache(path: Path, key: str) -> Any | None:
    """The cached results at path if they were made with `key`, else None."""
    try:
        body = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(body, dict) or body.get("kind") != CACHE_KIND or body.get("key") != key:
        return None
    return _nan_back(body["results"])


def _nan_back(v: Any) -> Any:
    """JSON null (written for nan) back to nan."""
    if isinstance(v, dict):
        return {k: float("nan") if x is None else _nan_back(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_nan_back(x) for x in v]
    return v


# ---------------------------------------------------------------------- planning, running
def plan(scenarios: Sequence[str], seeds: Sequence[int], trials: int, iterations: int,
         config: str | None, out: Path, duration: float) -> list[dict]:
    """One entry per job: {scenario, kind ('train' | baseline), seed, path, key, args}."""
    from drake_phri.experiments.trials import make_trials
    from drake_phri.learning.config import config_to_dict
    from drake_phri.station.scenario import load_scenario, scenario_to_dict

    stems = [Path(p).stem for p in scenarios]
    if len(set(stems)) != len(stems):
        raise SweepError(f"--scenarios: two files with the same name ({', '.join(stems)})")
    common = {"trials": [dataclasses.asdict(t) for t in make_trials(trials, 0)],
              "duration": float(duration), "step_time": STEP_TIME}
    jobs = []
    for path, stem in zip(scenarios, stems, strict=True):
        sc = scenario_to_dict(load_scenario(path))
        for seed in seeds:
            cfg, coll = training_config(config, seed)
            folder = out / stem / f"seed_{seed}"
            key = job_key(kind="train", scenario=sc, config=config_to_dict(cfg),
                          collection=dataclasses.asdict(coll), seed=int(seed),
                          iterations=int(iterations), **common)
            jobs.append({"scenario": stem, "kind": "train", "seed": int(seed),
                         "path": folder / RESULTS_FILE, "key": key,
                         "args": (train_job, str(path), config, int(seed), iterations, trials,
                                  duration, str(folder), key)})
        for name, baseline in BASELINES.items():
            file = out / stem / f"baseline_{name}.json"
            key = job_key(kind=name, scenario=sc, **common)
            jobs.append({"scenario": stem, "kind": name, "seed": None, "path": file,
                         "key": key, "args": (baseline_job, str(path), baseline, trials,
                                              duration, str(file), key)})
    return jobs


def run_jobs(jobs: list[dict], n_jobs: int, backend: str | None,
             address: str | None = None) -> list[tuple[Any, bool]]:
    """(results, cached) per job: cached results where their key matches, the others run
    through joblib.Parallel (processes preferred; `backend` and `address`: cluster.py)."""
    from joblib import Parallel, delayed

    from drake_phri.experiments.cluster import joblib_backend

    done = [_load_cache(j["path"], j["key"]) for j in jobs]
    todo = [i for i, r in enumerate(done) if r is None]
    print(f"[seed_sweep] {len(jobs)} jobs, {len(jobs) - len(todo)} cached, running "
          f"{len(todo)}", file=sys.stderr, flush=True)
    if todo:
        with joblib_backend(backend, address, n_jobs):
            parallel = Parallel(n_jobs=n_jobs, prefer="processes")
            fresh = parallel(delayed(jobs[i]["args"][0])(*jobs[i]["args"][1:]) for i in todo)
        for i, r in zip(todo, fresh, strict=True):
            done[i] = r
    return [(r, i not in todo) for i, r in enumerate(done)]


def sweep(scenarios: Sequence[str | Path] = (DEFAULT_SCENARIO,),
          seeds: Sequence[int] = tuple(range(10)), trials: int = 10, iterations: int = 3,
          config: str | Path | None = None, jobs: int = 2, backend: str | None = None,
          out: str | Path = "runs/seed_sweep", duration: float = DURATION,
          address: str | None = None) -> dict:
    """Runs (or reuses) every job; returns {"scenarios": {stem: results, rows, verdicts,
    table}, "markdown": every table, "jobs": {"total", "cached"}}. `duration` (s per trial,
    default 20) is there for short tests."""
    from drake_phri.station.scenario import load_scenario

    if trials < 1 or iterations < 1 or not seeds or not scenarios:
        raise SweepError("need >= 1 trial, iteration, seed and scenario")
    paths = [str(p) for p in scenarios]
    seeds = [int(s) for s in dict.fromkeys(seeds)]  # a seed once: one job per folder
    config = None if config is None else str(config)
    planned = plan(paths, seeds, trials, iterations, config, Path(out), duration)
    results = run_jobs(planned, jobs, backend, address)
    by_scenario: dict[str, dict] = {}
    for path in paths:
        name = load_scenario(path).name
        by_scenario[Path(path).stem] = {
            "path": path, "name": name, "trials": trials, "iterations": iterations,
            "equal_partner": name == EQUAL_PARTNER or Path(path).resolve() == DEFAULT_SCENARIO,
            "seeds": {}, "baselines": {}, "cached": {},
        }
    for job, (res, cached) in zip(planned, results, strict=True):
        sc = by_scenario[job["scenario"]]
        if job["kind"] == "train":
            sc["seeds"][job["seed"]] = res
            sc["cached"][f"seed_{job['seed']}"] = cached
        else:
            sc["baselines"][job["kind"]] = res
            sc["cached"][job["kind"]] = cached
    parts = []
    for stem, sc in by_scenario.items():
        sc["rows"] = [seed_row(seed, r, sc["baselines"]) for seed, r in sc["seeds"].items()]
        sc["verdicts"] = verdicts(sc)
        sc["table"] = scenario_markdown(stem, sc, config, STEP_TIME)
        parts.append(sc["table"])
    return {"scenarios": by_scenario, "markdown": "\n".join(parts),
            "jobs": {"total": len(planned), "cached": sum(c for _, c in results)}}


# ---------------------------------------------------------------------- CLI
def main(argv: list[str] | None = None) -> int:
    from drake_phri.experiments.cluster import ClusterError, check_backend
    from drake_phri.experiments.report_metrics import atomic_write_text
    from drake_phri.experiments.train import TrainingError
    from drake_phri.learning.artifacts import ArtifactError
    from drake_phri.station.scenario import ScenarioError

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=[str(DEFAULT_SCENARIO)],
                        help="scenario YAML files (default: the equal partner)")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(10)),
                        help="training seeds (default 0..9)")
    parser.add_argument("--trials", type=int, default=10,
                        help="goal-step trials per policy: make_trials(N, 0)")
    parser.add_argument("--iterations", type=int, default=3, help="Algorithm 1 iterations")
    parser.add_argument("--config", default=None, help="learning config YAML (optional)")
    parser.add_argument("--jobs", type=int, default=2, help="joblib workers")
    parser.add_argument("--backend", default=None,
                        help="joblib backend: loky (default), multiprocessing, dask or ray "
                             "(docs/cluster.md)")
    parser.add_argument("--address", default=None,
                        help="the cluster to run on: a Dask scheduler (tcp://host:8786) or a "
                             "Ray address (auto, ray://host:10001); default: a local one of "
                             "--jobs workers")
    parser.add_argument("--out", default="runs/seed_sweep",
                        help="training runs and cached results")
    parser.add_argument("--markdown", default=None, help="also write the tables to this file")
    parser.add_argument("--duration", type=float, default=DURATION,
                        help=f"s per trial (default {DURATION:g}; shorter for smoke runs)")
    args = parser.parse_args(argv)
    if args.iterations < 1 or args.trials < 1 or args.jobs == 0:
        parser.error("--iterations and --trials must be >= 1, --jobs not 0")
    if not args.duration > STEP_TIME:
        parser.error(f"--duration must be > the step time ({STEP_TIME:g} s)")
    os.environ.setdefault("DRAKE_ALLOW_NETWORK", "lcm:meshcat")
    try:
        check_backend(args.backend, args.address)
        result = sweep(args.scenarios, args.seeds, args.trials, args.iterations, args.config,
                       args.jobs, args.backend, args.out, args.duration, args.address)
    except (SweepError, TrainingError, ScenarioError, ArtifactError, ClusterError) as err:
        print(f"seed_sweep: {err}", file=sys.stderr)
        return 2
    print(result["markdown"])
    if args.markdown:
        atomic_write_text(Path(args.markdown), result["markdown"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
