"""Who moves the end effector in a closed-loop run, as typed variants.

The choice is one of a few config dataclasses in a Union, parsed once from the command
line, in the style of Drake's examples/hardware_sim (its driver configs,
`typing.Union[IiwaDriver, SchunkWsgDriver, ZeroForceDriver]`):

  PdController()            BallPDController, the hand-tuned (LQR) ball-on-plank baseline
  PassiveController()       PassiveRobot, a zero velocity command (the human alone)
  LearnedPolicy(path)       a UCB policy artifact (.npz from `drake-phri train`)
  ConstantCommand(velocity) a constant command (`drake-phri simulate` only)

Each is picklable (a joblib job gets one and builds its own Drake system from it). A
learning Policy object already in memory (a run's initialised-only policy, the learned-
model LQR) can stand where a variant does in a trial (trials.run_trial).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from drake_phri.station.scenario import Scenario


@dataclass(frozen=True)
class PdController:
    """BallPDController (station/policy_side.make_controller), set up from the scenario."""

    name: ClassVar[str] = "pd"


@dataclass(frozen=True)
class PassiveController:
    """PassiveRobot: a zero velocity command."""

    name: ClassVar[str] = "passive"


@dataclass(frozen=True)
class LearnedPolicy:
    """A UCB policy artifact, loaded (and its xi checked against the scenario's
    command_limits.max_velocity) for each run."""

    path: str


@dataclass(frozen=True)
class ConstantCommand:
    """A constant [x_dot, z_dot, theta_dot] (m/s, m/s, rad/s), clamped to the scenario's
    command_limits by the SafetyFilter and the station."""

    velocity: tuple[float, float, float]

    def __post_init__(self) -> None:
        v = tuple(float(x) for x in self.velocity)
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            raise ValueError(f"a constant command needs 3 finite values, got {self.velocity}")
        object.__setattr__(self, "velocity", v)


Baseline = PdController | PassiveController
ControllerConfig = PdController | PassiveController | LearnedPolicy | ConstantCommand

BASELINES: dict[str, Baseline] = {"pd": PdController(), "passive": PassiveController()}
"""The baselines by their command-line names."""


def parse_baseline(name: str, option: str = "--baselines") -> Baseline:
    """'pd' or 'passive' -> its variant; ValueError naming the option otherwise."""
    if name not in BASELINES:
        raise ValueError(f"{option}: unknown baseline '{name}' ({', '.join(BASELINES)})")
    return BASELINES[name]


def parse_controller(text: str) -> PdController | PassiveController | LearnedPolicy:
    """'pd', 'passive' or the path of a policy .npz."""
    if text in BASELINES:
        return BASELINES[text]
    if not text.endswith(".npz"):
        raise ValueError(
            f"controller '{text}' is neither a baseline ({', '.join(BASELINES)}) nor a policy "
            ".npz file"
        )
    return LearnedPolicy(text)


def label(config: ControllerConfig) -> str:
    """The command-line form: 'pd', 'passive', the policy's path, or 'constant'."""
    if isinstance(config, LearnedPolicy):
        return config.path
    if isinstance(config, ConstantCommand):
        return "constant"
    return config.name


def controller_system(config: ControllerConfig, scenario: Scenario, seed: int | None = None):
    """The Drake system of `config` for a closed loop on `scenario` (input `state`, output
    `action`, or a source of the action). A learned policy is reset with `seed` (a
    trial's index) before it is wrapped in a QPolicySystem."""
    from drake_phri.station.policy_side import make_controller

    if isinstance(config, (PdController, PassiveController)):
        return make_controller(config.name, scenario)
    if isinstance(config, ConstantCommand):
        from pydrake.systems.primitives import ConstantVectorSource

        return ConstantVectorSource(list(config.velocity))
    if isinstance(config, LearnedPolicy):
        from drake_phri.learning import artifacts
        from drake_phri.learning.policy import UCBPolicy

        policy = UCBPolicy.load(config.path)
        artifacts.check_policy_scenario(config.path, policy.settings,
                                        scenario.command_limits.max_velocity,
                                        scenario.control_period)
        return policy_system(policy, scenario, seed)
    raise TypeError(f"not a controller config: {config!r}")


def policy_system(policy, scenario: Scenario, seed: int | None = None):
    """A QPolicySystem of a learning Policy in memory, reset with `seed` first."""
    from drake_phri.systems.q_policy_system import QPolicySystem

    policy.reset(seed)
    return QPolicySystem(policy, scenario.control_period)
