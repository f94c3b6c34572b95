"""LearningConfig: every setting of Algorithm 1 in one dataclass tree.

`config_from_dict` builds it from a plain dict (e.g. loaded from YAML) and rejects unknown
keys and wrongly typed values with a message naming the key path; `config_to_dict` is the
inverse (for metadata JSON).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any

from drake_phri.learning.costs import PAPER_WEIGHTS
from drake_phri.learning.forward_model import ForwardModelConfig
from drake_phri.learning.policy import ExplorationSettings, UCBSettings
from drake_phri.learning.q_function import QConfig
from drake_phri.learning.q_mean import mean_columns


@dataclass
class LearningConfig:
    """Algorithm 1 settings (docs/learning.md: where the defaults differ from the paper and
    why; diagrams/learning_paper.yaml is the paper's method as written)."""

    seed: int = 0
    samples_per_iteration: int = 160  # T control periods collected per iteration (40 s)
    # E simulated episodes per iteration (the paper's 30 in its preset). 0 by default: the
    # sweeps already back up every data state at several actions, and the episodes'
    # points (model rollouts, far from the data) bent Q's quadratic fit (docs/learning.md:
    # at training seeds 0-3, returns 0.62, 0.72, 0.66, 1.09 without, 1.04, 0.95, 21, 1.39
    # with).
    episodes: int = 0
    horizon: int = 10  # H steps per simulated episode
    epsilon: float = 0.2  # epsilon-greedy exploration in the simulated episodes
    # The paper's 0.2 weighs the pitch an action leaves for two periods later by 0.04; the
    # ball needs about 1 s (4 periods) to answer a pitch change and 2-4 s to settle.
    gamma: float = 0.95
    cost_weights: tuple[float, float, float] = PAPER_WEIGHTS
    # Ours (zeros = the paper's cost): weights of the cost's pose term on [x, z, theta]
    # (1/m^2, 1/m^2, 1/rad^2; costs.py), about pose_reference [x, z, theta] (m, m, rad;
    # None = the station's start pose, Station.start_pose, else the pose of the first
    # collected state). Only the pitch: a tilted plank is where the ball is about to go.
    pose_weights: tuple[float, float, float] = (0.0, 0.0, 0.5)
    pose_reference: tuple[float, float, float] | None = None
    # Ours (0 = the paper's): added to cost_weights' d_dot weight in the cost Q learns
    # (1/(m/s)^2; the task cost, the returns and the curve keep cost_weights). It damps
    # the step: with the equal partner carrying half the plank, 0 overshot 10.3-12.8 % at
    # every training seed (docs/learning.md, "the cost Q learns", session 9).
    d_dot_weight: float = 0.3
    # Ours (zeros = the paper's): the cost Q learns has a^T diag(action_weights) a per
    # period (s^2/m^2, s^2/m^2, s^2/rad^2): a smooth optimum instead of a bang-bang one.
    # Chosen on the LQR of learned models (docs/learning.md "the cost Q learns").
    action_weights: tuple[float, float, float] = (0.0, 0.0, 2.0)
    ucb: UCBSettings = field(default_factory=UCBSettings)
    exploration: ExplorationSettings = field(default_factory=ExplorationSettings)
    forward_model: ForwardModelConfig = field(default_factory=ForwardModelConfig)
    q: QConfig = field(default_factory=QConfig)

    def validate(self) -> None:
        def fail(key: str, why: str) -> None:
            raise ValueError(f"learning config: key '{key}': {why}")

        if not (math.isfinite(self.d_dot_weight) and self.d_dot_weight >= 0):
            fail("d_dot_weight", f"must be finite and >= 0, got {self.d_dot_weight}")
        for key in ("samples_per_iteration", "episodes", "horizon"):
            if getattr(self, key) < 0:
                fail(key, "must be >= 0")
        if self.samples_per_iteration < 2:
            fail("samples_per_iteration", "must be >= 2")
        if not 0.0 <= self.epsilon <= 1.0:
            fail("epsilon", f"must be in [0, 1], got {self.epsilon}")
        if not 0.0 <= self.gamma < 1.0:
            fail("gamma", f"must be in [0, 1), got {self.gamma}")
        if len(self.cost_weights) != 3 or any(w < 0 for w in self.cost_weights):
            fail("cost_weights", "needs 3 values >= 0 for [delta_d, d_dot, tau]")
        if len(self.pose_weights) != 3 or any(not w >= 0 for w in self.pose_weights):
            fail("pose_weights", "needs 3 values >= 0 for [x, z, theta]")
        if len(self.action_weights) != 3 or any(not w >= 0 for w in self.action_weights):
            fail("action_weights", "needs 3 values >= 0 for [x_dot, z_dot, theta_dot]")
        if self.pose_reference is not None and (
            len(self.pose_reference) != 3 or not all(map(math.isfinite, self.pose_reference))
        ):
            fail("pose_reference", "needs 3 finite values [x, z, theta] or null")
        if len(self.ucb.xi) != 3 or any(v <= 0 for v in self.ucb.xi):
            fail("ucb.xi", "needs 3 positive bounds")
        if self.q.budget < 2:
            fail("q.budget", "must be >= 2")
        if not self.q.novelty_radius >= 0.0:
            fail("q.novelty_radius", f"must be >= 0, got {self.q.novelty_radius}")
        for key in ("sweeps", "actions_per_state"):
            if getattr(self.q, key) < 0:
                fail(f"q.{key}", "must be >= 0")
        if not self.q.backup_action_range > 0.0:
            fail("q.backup_action_range", "must be > 0")
        if self.q.backup_grid < 2:
            fail("q.backup_grid", "must be >= 2")
        if not self.q.mean_ridge >= 0.0:
            fail("q.mean_ridge", f"must be >= 0, got {self.q.mean_ridge}")
        try:
            mean_columns(self.q.mean_inputs)
        except ValueError as err:
            fail("q.mean_inputs", str(err))
        if self.q.plan_on_physics_mean and not self.forward_model.physics_mean:
            fail("q.plan_on_physics_mean", "needs forward_model.physics_mean: true")
        for key, low in (("sparse_above", 2), ("inducing_points", 1)):
            if getattr(self.forward_model, key) < low:
                fail(f"forward_model.{key}", f"must be >= {low}")
        if not self.forward_model.control_period > 0.0:
            fail(
                "forward_model.control_period",
                f"must be > 0 s, got {self.forward_model.control_period}",
            )


def _convert(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ValueError(f"learning config: key '{where}' must be a mapping, got {value!r}")
        return _build(tp, value, where)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(args[0], value, where)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"learning config: key '{where}' must be a list, got {value!r}")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ValueError(
                f"learning config: key '{where}' needs {len(args)} values, got {value!r}"
            )
        return tuple(
            _convert(a, v, f"{where}[{i}]")
            for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if tp is bool:
        if not isinstance(value, bool):
            raise ValueError(f"learning config: key '{where}' must be true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"learning config: key '{where}' must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"learning config: key '{where}' must be a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ValueError(f"learning config: key '{where}' must be a string, got {value!r}")
        return value
    raise ValueError(f"learning config: key '{where}': unsupported type {tp}")


def _build(cls: type, data: dict, prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        key = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        raise ValueError(f"learning config: unknown key '{key}'")
    kwargs = {}
    for name, value in data.items():
        where = f"{prefix}.{name}" if prefix else name
        kwargs[name] = _convert(hints[name], value, where)
    return cls(**kwargs)


def config_from_dict(data: dict | None) -> LearningConfig:
    """A validated LearningConfig from a (possibly partial) plain dict."""
    config = _build(LearningConfig, dict(data or {}), "")
    config.validate()
    return config


def config_to_dict(config: LearningConfig) -> dict:
    """A plain-dict copy (tuples as lists), for JSON and YAML."""

    def plain(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        return v

    return plain(dataclasses.asdict(config))
