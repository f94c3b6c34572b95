"""What `drake-phri reproduce` runs: the scales, the Algorithm 1 runs and their learning
configs, the policies of the trials, the options."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drake_phri.learning.config import LearningConfig
from drake_phri.learning.costs import FORCE_WEIGHTS, PAPER_WEIGHTS, QuadraticCost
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
    # `make demo`, a few minutes on 2 cores: 3 x 40 s of data and each config's own
    # simulated episodes (none by default, the paper preset's E = 30, H = 10).
    "demo": Scale("demo", iterations=3, samples_per_iteration=160, episodes=None, horizon=None,
                  step_trials=5, force_trials=10, trial_duration=15.0, step_time=2.0),
    # The paper's T = 150 (about a minute of data per iteration); E and H each config's
    # own; the iteration count and trial lengths are ours.
    "paper": Scale("paper", iterations=6, samples_per_iteration=150, episodes=None, horizon=None,
                   step_trials=10, force_trials=10, trial_duration=20.0, step_time=2.0),
}

TASK_VARIANT = "without_force_term"
FORCE_VARIANT = "with_force_term"
VARIANTS: dict[str, tuple[float, float, float]] = {
    TASK_VARIANT: PAPER_WEIGHTS,
    FORCE_VARIANT: FORCE_WEIGHTS,
}
"""The two W_c settings of the paper (experiment 5); the first is the task cost."""

PRESET_VARIANT = "paper_preset"
RUNS: dict[str, tuple[float, float, float]] = {**VARIANTS, PRESET_VARIANT: PAPER_WEIGHTS}
"""Every Algorithm 1 run of step A and its W_c: the VARIANTS with the default learning
config, PRESET_VARIANT (the task cost) with the paper preset's learning config."""
FINAL_POLICY = {TASK_VARIANT: "trained_q", FORCE_VARIANT: FORCE_VARIANT,
                PRESET_VARIANT: "preset_trained_q"}
"""The trial name of each run's final policy."""
POLICIES = ("initial_q", "trained_q", "preset_initial_q", "preset_trained_q", "pd", "passive")
"""Experiment 4's policies: argmin Q_UCB of the initialised-only Q and of the trained Q of
the task-cost runs with the default learning config and with the paper preset, and the two
baselines."""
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
TASK_COST = QuadraticCost(PAPER_WEIGHTS)
"""The task cost c(s) every trial is judged by, W_c = diag(1, 0.2, 0)."""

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
    backend: str | None = None  # joblib's backend name (cluster.py checks it)
    address: str | None = None  # the Dask or Ray cluster (cluster.py)
    replay: bool = True
    progress: bool = True
    preset_path: str = str(DEFAULT_PRESET)


def run_config(scale: Scale, weights, seed: int, preset: str | None = None):
    """(LearningConfig, CollectionSettings or None) of one run: the defaults (None) or the
    preset file's config and collection settings, with the scale's sizes, W_c and the seed
    on top; raises TrainingError for a missing or invalid preset file."""
    if preset is None:
        base, collection = LearningConfig(), None
    else:
        from drake_phri.experiments.train import load_training_config

        base, collection = load_training_config(preset)
    sizes = {}
    if scale.episodes is not None:  # None: the config's own E and H
        sizes = {"episodes": scale.episodes, "horizon": scale.horizon}
    config = dataclasses.replace(
        base,
        seed=int(seed),
        samples_per_iteration=scale.samples_per_iteration,
        cost_weights=tuple(float(w) for w in weights),
        forward_model=dataclasses.replace(base.forward_model,
                                          max_fit_points=scale.max_fit_points),
        **sizes,
    )
    config.validate()
    return config, collection


def preset_differences(scale: Scale, seed: int, preset: str) -> dict[str, list]:
    """{dotted key: [default, preset]} for every LearningConfig entry in which the paper
    preset's run config differs from the default run's (both with the scale's sizes on
    top); raises TrainingError for a missing or invalid preset file."""
    from drake_phri.learning.config import config_to_dict

    a = _flat(config_to_dict(run_config(scale, PAPER_WEIGHTS, seed)[0]))
    b = _flat(config_to_dict(run_config(scale, PAPER_WEIGHTS, seed, preset)[0]))
    return {k: [a.get(k), b.get(k)] for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def _flat(d: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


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
