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
     verdicts (claims.py) judge the overshoot claim for both configs, the force claim for
     the default one, and compare the two configs' trained returns.

Steps A and B are one schedule of the same jobs (phases 1-3, reproduce_schedule.py): with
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
import sys
import time
from pathlib import Path

from drake_phri.experiments.report_metrics import ReportMetrics
from drake_phri.experiments.reproduce_config import (
    DEFAULT_PRESET,
    DEFAULT_SCENARIO,
    SCALES,
    TASK_VARIANT,
    Options,
    ReproduceError,
    goal_step_of,
    preset_differences,
)
from drake_phri.experiments.reproduce_schedule import say


def _display_path(path: str | Path) -> str:
    """path relative to the working directory when it lies below it."""
    p = Path(path).resolve()
    try:
        return str(p.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def reproduce(options: Options) -> ReportMetrics:
    """Runs steps A-C into options.out; returns the metrics (also in metrics.json)."""
    from joblib import effective_n_jobs

    from drake_phri.experiments import report_data as data
    from drake_phri.experiments.claims import compare_configs, evaluate_claims
    from drake_phri.experiments.cluster import joblib_backend
    from drake_phri.experiments.report import REPLAY, write_report
    from drake_phri.experiments.report_metrics import atomic_write_text, write_metrics
    from drake_phri.experiments.reproduce_schedule import train_and_run_trials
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
        trained, b, timings = train_and_run_trials(options, scenario, goal, train_root, out,
                                                   n_workers)
    if b.replay is not None:
        atomic_write_text(out / REPLAY, b.replay)

    say(options.progress, "C: experiments, figures, report")
    t_c = time.perf_counter()
    fm, ard, hb = data.model_sections(out, train_root / TASK_VARIANT, scale, options.seed,
                                      scenario)
    step = data.step_section(out, b, scale, goal)
    force = data.force_section(out, b, scale, train_root)
    curve = data.curve_section(out, b.by_policy, train_root, scale, scenario.control_period)
    timings["experiments_and_figures"] = time.perf_counter() - t_c
    wall = time.perf_counter() - t_start
    metrics = ReportMetrics(
        forward_model=fm, ard=ard, human_behaviour=hb, step_response=step,
        interaction_force=force, learning_curve=curve,
        claims=evaluate_claims(step.policies, force.variants),
        config_comparison=compare_configs(step.policies),
        replay=REPLAY if options.replay else None,
        run=data.run_section(options, scenario, trained, b, train_root, preset=preset,
                             wall_time_s=wall, n_jobs=n_workers, timings_s=timings),
    )
    write_metrics(out / "metrics.json", metrics)
    write_report(out, metrics)
    say(options.progress, f"done in {wall:.0f} s: {out / 'report.md'}")
    return metrics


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
