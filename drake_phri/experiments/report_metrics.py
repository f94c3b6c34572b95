"""metrics.json of `drake-phri reproduce`, typed: ReportMetrics holds one section per
experiment (1-6), the claims' verdicts, the default-vs-preset comparison, the replay and
the run's description. A section's fields without a default are the keys every
metrics.json must hold; from_json names each one that is missing.

The JSON keeps one object per section with the field names as keys (nan and inf as null,
arrays as lists); values inside a section (summaries, per-policy tables) stay plain JSON
objects, as the claims (claims.py) and the report (report.py) read them.
"""

from __future__ import annotations

import dataclasses
import json
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drake_phri.learning.artifacts import atomic_write_bytes


class MetricsError(ValueError):
    """A metrics file or dict lacks a key or is not JSON; the message names it."""


@dataclass(kw_only=True)
class ForwardModelSection:
    """Experiment 1: the forward model's one-step prediction on a held-out run."""

    dims: dict[str, dict]  # per predicted entry: smse, nlpd, within_1_sigma, within_2_sigma
    mean: dict[str, float | None]  # the same, averaged over the entries
    n_points: int  # held-out transitions
    training_points: int | None = None
    held_out_seed: int  # the held-out collection run's seed
    held_out: str | None = None  # which run it was
    policy: str | None = None  # the policy that collected it
    model: str | None = None  # the forward model's file


@dataclass(kw_only=True)
class ArdSection:
    """Experiment 2: inverse lengthscales (standardised inputs) of each output GP."""

    outputs: list[str]
    inputs: list[str]
    inverse_lengthscales: Any  # (outputs, inputs)
    most_relevant: dict[str, str]  # output -> input


@dataclass(kw_only=True)
class HumanBehaviourSection:
    """Experiment 3: predicted tau (N m) over the (x_dot, z_dot) action grid."""

    state: Any  # (7,), the median training state
    x_dot: Any  # (nx,) m/s
    z_dot: Any  # (nz,) m/s
    tau: Any  # (nz, nx)
    push_pull_range: float  # N m, along x_dot at z_dot = 0
    lift_lower_range: float  # N m, along z_dot at x_dot = 0
    horizontal_dominates: bool | None = None


@dataclass(kw_only=True)
class StepResponseSection:
    """Experiment 4: summaries over the goal-step trials, per policy."""

    goal_from: float
    goal_to: float
    step_time: float  # s
    trials: int
    seeds: list  # the trials' StepTrial dicts
    policies: dict[str, dict]  # name -> {overshoot, settling_time, ..., reached_goal}


@dataclass(kw_only=True)
class InteractionForceSection:
    """Experiment 5: tau with and without the force term in W_c."""

    trials: int
    seeds: list
    signal: str
    variants: dict[str, dict]  # W_c variant -> force statistics
    # paper_experiments.tau_action_share of the force-term run's collections
    tau_action_share: dict | None = None


@dataclass(kw_only=True)
class LearningCurveSection:
    """Experiment 6: every run's collection-run and goal-step-trial costs."""

    runs: dict[str, dict]
    initial_q_trial_cost: dict | None = None
    preset_initial_q_trial_cost: dict | None = None
    cost: str | None = None  # what the cost is


@dataclass(kw_only=True)
class Claims:
    """The verdicts on the paper's claims (claims.evaluate_claims), each a dict with
    claim, verdict, why and the numbers."""

    overshoot_improves_with_training: dict
    force_compensation_lowers_force: dict
    overshoot_improves_with_training_paper_preset: dict


@dataclass(kw_only=True)
class ConfigComparison:
    """The default learning config against the paper preset (claims.config_comparison)."""

    default_vs_preset: dict


@dataclass(kw_only=True)
class RunSection:
    """What was run: sizes, seeds, inputs, what was reused, versions, times."""

    scale: str
    sizes: dict[str, Any]
    seeds: dict[str, Any]
    scenario: str
    setup: dict | None = None  # the scenario numbers a reader needs
    policies: dict[str, str] | None = None  # policy name -> description
    backend: str | None = None
    resumed: dict[str, int] | None = None  # run -> iterations found
    trials_run: int | None = None
    cached_trials: int | None = None
    artifacts: dict[str, str] | None = None
    versions: dict[str, str] | None = None
    preset: dict | None = None  # the paper preset's path and differences
    wall_time_s: float
    n_jobs: int | None = None
    timings_s: dict | None = None


@dataclass(kw_only=True)
class ReportMetrics:
    """Every number of a reproduce run (metrics.json)."""

    forward_model: ForwardModelSection
    ard: ArdSection
    human_behaviour: HumanBehaviourSection
    step_response: StepResponseSection
    interaction_force: InteractionForceSection
    learning_curve: LearningCurveSection
    claims: Claims
    config_comparison: ConfigComparison
    replay: str | None = None  # the Meshcat replay's file, beside the report
    run: RunSection

    def to_json(self) -> dict[str, Any]:
        """Plain JSON types (to_jsonable), one object per section."""
        return to_jsonable(_plain(self))

    @staticmethod
    def from_json(data: Mapping) -> ReportMetrics:
        """The metrics of a parsed metrics.json; MetricsError naming every missing
        'section' or 'section.key'. Keys this version does not know are left out."""
        if not isinstance(data, Mapping):
            raise MetricsError(f"metrics must be a JSON object, got {type(data).__name__}")
        missing: list[str] = []
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(ReportMetrics):
            cls = _SECTIONS.get(f.name)
            if cls is None:
                kwargs[f.name] = data.get(f.name)
            elif not isinstance(data.get(f.name), Mapping):
                missing.append(f.name)
            else:
                kwargs[f.name] = _section(cls, data[f.name], f.name, missing)
        if missing:
            raise MetricsError(f"metrics lack {', '.join(missing)}")
        return ReportMetrics(**kwargs)


_SECTIONS: dict[str, type] = {
    name: tp for name, tp in typing.get_type_hints(ReportMetrics).items()
    if dataclasses.is_dataclass(tp)
}
"""The sections of ReportMetrics by name (every field but `replay`)."""


def required_keys(cls: type) -> list[str]:
    """The fields of a section that every metrics.json holds (no default)."""
    return [f.name for f in dataclasses.fields(cls)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]


def _section(cls: type, data: Mapping, name: str, missing: list[str]):
    lacking = [k for k in required_keys(cls) if k not in data]
    missing.extend(f"{name}.{k}" for k in lacking)
    if lacking:
        return None
    known = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in data.items() if k in known})


def _plain(obj: Any) -> Any:
    """A dataclass tree as dicts, fields in order (values are not copied)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    return obj


def to_jsonable(obj: Any) -> Any:
    """Plain JSON types: numpy arrays and scalars as lists and numbers, nan/inf as None."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"metrics: value of type {type(obj).__name__} is not JSON-able: {obj!r}")


def atomic_write_text(path: str | Path, text: str) -> None:
    """`text` as UTF-8, written atomically (artifacts.atomic_write_bytes)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def write_metrics(path: str | Path, metrics: ReportMetrics) -> Path:
    """Writes metrics as JSON (nan -> null) atomically."""
    path = Path(path)
    text = json.dumps(metrics.to_json(), indent=2, sort_keys=False, allow_nan=False)
    atomic_write_text(path, text + "\n")
    return path


def load_metrics(path: str | Path) -> ReportMetrics:
    """ReportMetrics of a metrics.json; MetricsError naming the file and what is wrong."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return ReportMetrics.from_json(data)
    except (OSError, ValueError) as err:
        raise MetricsError(f"{path}: {err}") from None
