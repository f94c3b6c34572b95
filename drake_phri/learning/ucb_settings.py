"""The UCB policy's settings (UCBSettings) and what a policy file may hold.

UCBSettings is checked in memory by validate_ucb_settings (the policy's constructor) and,
in a policy file, by check_policy_content: exactly the Q model's arrays, each valid
(q_arrays.check_q_model_content), and every setting of UCBSettings' types within
POLICY_SETTING_RANGES. The file checks raise a ValueError naming the field, which
artifacts.load_npz prefixes with the file (ArtifactError), for every reader of a policy
file.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from drake_phri.learning.q_arrays import MAX_MAGNITUDE, Q_MODEL_ARRAYS, check_q_model_content
from drake_phri.learning.rprop import RpropSettings
from drake_phri.learning.search import SearchSettings, pivot_search
from drake_phri.learning.vectors import ACTION_DIM, DEFAULT_CONTROL_PERIOD, DEFAULT_XI


@dataclass
class UCBSettings:
    """The action choice: UCB weight, bounds xi and the search (also the backup's min over
    a' and the greedy policy's, Algorithm 1), and the control period it decides at."""

    delta: float = -0.5
    xi: tuple[float, float, float] = DEFAULT_XI  # TrainingRun: the scenario's max_velocity
    # s, the period the policy was trained to decide at; TrainingRun: the scenario's
    # control_period (a scenario with another one is refused, artifacts.check_policy_scenario)
    control_period: float = DEFAULT_CONTROL_PERIOD
    prune: float = 1e-12  # ActionSlice: mean pruning level (relative kernel value)
    max_variance_points: int = 128  # ActionSlice: points the variance conditions on
    search: SearchSettings = field(default_factory=pivot_search)


def validate_ucb_settings(settings: UCBSettings) -> None:
    """ValueError naming the first bad setting (a policy file's settings are checked when
    it is loaded, not at its first decision)."""
    def fail(key: str, why: str, value) -> None:
        raise ValueError(f"setting '{key}' {why}, got {value!r}")

    xi = np.asarray(settings.xi, dtype=float)
    if xi.shape != (ACTION_DIM,) or not np.all(np.isfinite(xi)) or not np.all(xi > 0):
        fail("xi", f"must be {ACTION_DIM} finite bounds > 0", list(settings.xi))
    if not (math.isfinite(settings.control_period) and settings.control_period > 0):
        fail("control_period", "must be finite and > 0 s", settings.control_period)
    if not np.isfinite(settings.delta):
        fail("delta", "must be finite", settings.delta)
    if not (np.isfinite(settings.prune) and settings.prune >= 0):
        fail("prune", "must be finite and >= 0", settings.prune)
    if settings.max_variance_points < 1:
        fail("max_variance_points", "must be >= 1", settings.max_variance_points)
    s = settings.search
    if not np.all(np.isfinite(np.asarray(s.grid_levels, dtype=float))):
        fail("search.grid_levels", "must be finite", list(s.grid_levels))
    if s.n_grid_starts < 0:
        fail("search.n_grid_starts", "must be >= 0", s.n_grid_starts)
    if not (np.isfinite(s.pivot_arm) and s.pivot_arm >= 0):
        fail("search.pivot_arm", "must be finite and >= 0 m", s.pivot_arm)
    if s.pivot != (s.pivot_arm > 0):
        fail("search.pivot_arm", f"must be > 0 exactly when search.pivot (pivot {s.pivot})",
             s.pivot_arm)
    if not 0.0 <= s.deviation_fraction <= 1.0:
        fail("search.deviation_fraction", "must be in [0, 1]", s.deviation_fraction)
    if not (np.isfinite(s.hold_gain) and s.hold_gain >= 0):
        fail("search.hold_gain", "must be finite and >= 0 1/s", s.hold_gain)
    if s.hold_gain > 0 and not s.pivot_arm > 0:
        fail("search.hold_gain", "> 0 needs search.pivot_arm > 0", s.hold_gain)
    r = s.rprop
    if r.max_iter < 1:
        fail("search.rprop.max_iter", "must be >= 1", r.max_iter)
    for key in ("eta_plus", "eta_minus", "step0", "step_min", "step_max", "step_tol", "f_tol"):
        v = getattr(r, key)
        if not (np.isfinite(v) and v >= 0):
            fail(f"search.rprop.{key}", "must be finite and >= 0", v)


def settings_from_dict(d: dict) -> UCBSettings:
    """UCBSettings from its asdict() form (a policy file's meta "settings")."""
    s = dict(d)
    search = dict(s.pop("search"))
    rprop = RpropSettings(**search.pop("rprop"))
    search["grid_levels"] = tuple(search["grid_levels"])
    s["xi"] = tuple(s["xi"])
    return UCBSettings(search=SearchSettings(rprop=rprop, **search), **s)


# Ranges of the policy's settings (meta "settings", a UCBSettings) beyond their types:
# dotted name -> (low, high, low included, high included).
POLICY_SETTING_RANGES: dict[str, tuple[float, float, bool, bool]] = {
    "delta": (-1e3, 1e3, True, True),
    "control_period": (0.0, 10.0, False, True),  # s
    "xi": (0.0, 1.0, False, True),  # m/s, m/s, rad/s; the scenario's xi clamps it further
    "prune": (0.0, 1.0, True, False),
    "max_variance_points": (1, 100_000, True, True),
    "search.grid_levels": (-100.0, 100.0, True, True),
    "search.n_grid_starts": (0, 1000, True, True),
    "search.pivot_arm": (0.0, 100.0, True, True),
    "search.deviation_fraction": (0.0, 1.0, True, True),
    "search.rprop.eta_plus": (1.0, 100.0, False, True),
    "search.rprop.eta_minus": (0.0, 1.0, False, False),
    "search.rprop.step0": (0.0, MAX_MAGNITUDE, False, True),
    "search.rprop.step_min": (0.0, MAX_MAGNITUDE, True, True),
    "search.rprop.step_max": (0.0, MAX_MAGNITUDE, False, True),
    "search.rprop.max_iter": (1, 100_000, True, True),
    "search.rprop.step_tol": (0.0, MAX_MAGNITUDE, True, True),
    "search.rprop.f_tol": (0.0, MAX_MAGNITUDE, True, True),
}


def check_policy_content(arrays: Mapping[str, np.ndarray], meta: dict) -> None:
    """ValueError naming the field (one line, for artifacts to prefix with the file) unless
    a policy file holds exactly the Q-model arrays, each valid (check_q_model_content), and
    settings of UCBSettings' types within POLICY_SETTING_RANGES (and, where present, valid
    cost_weights, seed, iteration, scenario_path)."""
    extra = sorted(set(arrays) - set(Q_MODEL_ARRAYS))
    if extra:
        raise ValueError(f"array {extra[0]!r} is not part of a policy")
    check_q_model_content(arrays)
    if "settings" not in meta:
        raise ValueError("setting 'settings' is missing (the policy's settings)")
    check_settings(meta["settings"])
    for key in ("seed", "iteration"):
        if key in meta and not (_is_int(meta[key]) and meta[key] >= 0):
            raise ValueError(f"meta {key!r} must be an integer >= 0, got {meta[key]!r}")
    if "scenario_path" in meta and not isinstance(meta["scenario_path"], str):
        raise ValueError(f"meta 'scenario_path' must be a string, "
                         f"got {meta['scenario_path']!r}")
    if "cost_weights" in meta:
        w = meta["cost_weights"]
        if not (isinstance(w, list) and len(w) == 3
                and all(_is_real(v) and 0.0 <= v <= MAX_MAGNITUDE for v in w)):
            raise ValueError(f"meta 'cost_weights' must be 3 numbers in [0, 1e+06], "
                             f"got {w!r}")


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_real(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_settings(data, cls=UCBSettings, prefix: str = "") -> None:
    """ValueError naming the setting unless the settings dict `data` (a policy file's)
    matches the dataclass `cls` (its fields' types: float, int, fixed or variable tuples of
    floats, nested dataclasses) and POLICY_SETTING_RANGES."""
    def fail(key: str, why: str, value) -> None:
        raise ValueError(f"setting {key!r} {why}, got {value!r}")

    if not isinstance(data, dict):
        fail(prefix.rstrip(".") or "settings", "must be a mapping", data)
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    for name in data:
        if name not in names:
            fail(prefix + str(name), f"is not a setting of {cls.__name__}", data[name])
    for name in names:
        key = prefix + name
        if name not in data:
            raise ValueError(f"setting {key!r} is missing")
        value, typ = data[name], hints[name]
        if dataclasses.is_dataclass(typ):
            check_settings(value, typ, key + ".")
            continue
        if typing.get_origin(typ) is tuple:
            args = typing.get_args(typ)
            fixed = not (len(args) == 2 and args[1] is Ellipsis)
            if not isinstance(value, list) or (fixed and len(value) != len(args)):
                size = f"{len(args)} numbers" if fixed else "numbers"
                fail(key, f"must be a list of {size}", value)
            values = value
        elif typ is float:
            values = [value]
        elif typ is int:
            if not _is_int(value):
                fail(key, "must be an integer", value)
            values = [value]
        elif typ is bool:
            if not isinstance(value, bool):
                fail(key, "must be true or false", value)
            continue
        else:  # (no other setting types today)
            continue
        if not all(_is_real(v) for v in values):
            fail(key, "must hold finite numbers", value)
        if key in POLICY_SETTING_RANGES:
            low, high, low_in, high_in = POLICY_SETTING_RANGES[key]
            for v in values:
                if not ((v >= low if low_in else v > low) and (v <= high if high_in else v < high)):
                    interval = f"{'[' if low_in else '('}{low:g}, {high:g}{']' if high_in else ')'}"
                    fail(key, f"must be in {interval}", value)
    if prefix == "search.rprop." and data["step_min"] > data["step_max"]:
        fail("search.rprop.step_min", f"must be <= step_max ({data['step_max']})",
             data["step_min"])
