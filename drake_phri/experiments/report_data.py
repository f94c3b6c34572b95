"""Step C of `drake-phri reproduce`: metrics.json's sections (report_metrics.py) from the
trained runs and the trials (paper_experiments.py computes the numbers), each experiment's
figure beside them (figures.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from drake_phri.experiments import figures
from drake_phri.experiments.claims import summary
from drake_phri.experiments.paper_experiments import (
    ard_experiment,
    collection_files,
    force_experiment,
    forward_model_experiment,
    human_behaviour_experiment,
    learning_curve,
    step_response_experiment,
    tau_action_share,
    trial_cost,
    trial_curve,
)
from drake_phri.experiments.report import FIGURES
from drake_phri.experiments.report_metrics import (
    ArdSection,
    ForwardModelSection,
    HumanBehaviourSection,
    InteractionForceSection,
    LearningCurveSection,
    RunSection,
    StepResponseSection,
)
from drake_phri.experiments.reproduce_config import (
    FINAL_POLICY,
    FORCE_VARIANT,
    POLICIES,
    POLICY_DESCRIPTIONS,
    PRESET_VARIANT,
    RUNS,
    TASK_VARIANT,
    VARIANTS,
    Options,
    Scale,
)
from drake_phri.experiments.reproduce_jobs import TrainedRun
from drake_phri.experiments.reproduce_schedule import TrialSet
from drake_phri.station.scenario import Scenario
from drake_phri.systems.configs import role_name


def model_sections(out: Path, task_dir: Path, scale: Scale, seed: int, scenario: Scenario
                   ) -> tuple[ForwardModelSection, ArdSection, HumanBehaviourSection]:
    """Experiments 1-3 on the default config's task run's final forward model."""
    from drake_phri.learning.algorithm import iteration_seed
    from drake_phri.learning.data import Transitions
    from drake_phri.learning.forward_model import ForwardModel

    fm_path = task_dir / f"iter_{scale.iterations - 1:03d}" / "forward_model.npz"
    fm = ForwardModel.load(fm_path, scenario.control_period)
    held_out = Transitions.load(task_dir / "final_collection.npz")
    fm_metrics, fm_arrays = forward_model_experiment(fm, held_out, scenario.control_period)
    prediction = ForwardModelSection(
        **fm_metrics,
        held_out_seed=iteration_seed(seed, scale.iterations, "collect"),
        held_out=f"{task_dir / 'final_collection.npz'}: the final policy's collection run "
                 "(random start and goals as in training), not used to fit the model",
        policy="trained_q", model=str(fm_path),
    )
    figures.forward_model_prediction(out / FIGURES["forward_model"], fm_arrays["t"],
                                     fm_arrays["names"], fm_arrays["truth"], fm_arrays["mean"],
                                     fm_arrays["std"])
    ard = ArdSection(**ard_experiment(fm))
    figures.ard_heatmap(out / FIGURES["ard"], ard.inverse_lengthscales, ard.outputs, ard.inputs)
    hb = HumanBehaviourSection(**human_behaviour_experiment(
        fm, list(scenario.command_limits.max_velocity)))
    figures.human_behaviour(out / FIGURES["human_behaviour"], hb.x_dot, hb.z_dot, hb.tau)
    return prediction, ard, hb


def step_section(out: Path, b: TrialSet, scale: Scale,
                 goal: tuple[float, float]) -> StepResponseSection:
    """Experiment 4: every policy of POLICIES on the first step_trials trials."""
    step_sets = {p: b.by_policy[p][: scale.step_trials] for p in POLICIES}
    section = StepResponseSection(
        goal_from=goal[0], goal_to=goal[1], step_time=scale.step_time,
        trials=scale.step_trials,
        seeds=[dataclasses.asdict(t) for t in b.trials[: scale.step_trials]],
        policies=step_response_experiment(step_sets),
    )
    responses = {p: [(r.log["t"], r.log["true_ball_state"][:, 0]) for r in rs]
                 for p, rs in step_sets.items()}
    figures.step_responses(out / FIGURES["step_response"], responses,
                           [0.0, scale.step_time], list(goal))
    return section


def force_section(out: Path, b: TrialSet, scale: Scale,
                  train_root: Path) -> InteractionForceSection:
    """Experiment 5: the two W_c variants (default config) on force_trials trials, and how
    much of tau's change the action explains in the force-term run's collections."""
    force_sets = {TASK_VARIANT: b.by_policy[FINAL_POLICY[TASK_VARIANT]][: scale.force_trials],
                  FORCE_VARIANT: b.by_policy[FINAL_POLICY[FORCE_VARIANT]]}
    variants = force_experiment(force_sets, VARIANTS)
    section = InteractionForceSection(
        trials=scale.force_trials,
        seeds=[dataclasses.asdict(t) for t in b.trials[: scale.force_trials]],
        signal="tau = |tx| + |ty| + |tz| of the wrist F/T sensor (N m), the force term of "
               "W_c; the human's mean force on the plank (N) is reported beside it",
        variants=variants,
        tau_action_share=tau_action_share(collection_files(train_root / FORCE_VARIANT,
                                                           scale.iterations)),
    )
    figures.interaction_force(
        out / FIGURES["interaction_force"], variants[TASK_VARIANT]["t"],
        {f"{k} W_c = diag{tuple(VARIANTS[k])}": (v["mean_over_time"], v["std_over_time"])
         for k, v in variants.items()},
    )
    return section


def curve_section(out: Path, by_policy: dict, train_root: Path, scale: Scale,
                  control_period: float) -> LearningCurveSection:
    """Experiment 6: every run's collection-run and fixed-trial curves."""
    curves = {}
    for run in RUNS:
        per_iteration = [by_policy[f"{run}_iter_{k}"] for k in range(scale.iterations - 1)]
        per_iteration.append(by_policy[FINAL_POLICY[run]][: scale.step_trials])
        curves[run] = learning_curve(train_root / run, scale.iterations, control_period,
                                     RUNS[run])
        curves[run].update(trial_curve(per_iteration, curves[run]["data_seconds"][1:],
                                       scale.step_time))
    init = {p: summary([trial_cost(r.log, scale.step_time) for r in by_policy[p]])
            for p in ("initial_q", "preset_initial_q")}
    figures.learning_curve(
        out / FIGURES["learning_curve"],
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
    return LearningCurveSection(
        runs=curves,
        initial_q_trial_cost=init["initial_q"],
        preset_initial_q_trial_cost=init["preset_initial_q"],
        cost="task cost c(s) with W_c = diag(1, 0.2, 0) per control period: task_cost = "
             "mean c(s') over each collection run; trial_task_cost = mean over the "
             "goal-step trials (experiment 4's seeds) of the mean c(s) after the step",
    )


def run_section(options: Options, scenario: Scenario, trained: dict[str, TrainedRun],
                b: TrialSet, train_root: Path, preset: dict, wall_time_s: float, n_jobs: int,
                timings_s: dict) -> RunSection:
    """The description of the inputs, what was reused, the paper preset's differences
    and the times (s)."""
    scale = options.scale
    return RunSection(
        scale=scale.name,
        sizes=scale.sizes(),
        seeds={"training": options.seed, "trials": f"derived from seed {options.seed}: "
               "SeedSequence([seed, 7, i]) -> human and vision seeds of trial i"},
        scenario=options.scenario_path,
        setup=_setup_summary(scenario),
        policies=POLICY_DESCRIPTIONS,
        backend=options.backend or "joblib default (loky processes)",
        resumed={k: v.resumed_from for k, v in trained.items() if v.resumed_from},
        trials_run=b.run,
        cached_trials=b.cached,
        artifacts={"training": str(train_root), "trials": str(b.dir)},
        versions=_versions(),
        preset=preset,
        wall_time_s=wall_time_s,
        n_jobs=n_jobs,
        timings_s=timings_s,
    )


def _setup_summary(sc: Scenario) -> dict[str, Any]:
    """The scenario numbers a reader needs to judge the results."""
    h, v = sc.human, sc.vision
    return {
        "human": {"role": role_name(h.role), "stiffness_N_per_m": h.stiffness,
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
