"""Scenario: what a station (simulated or hardware) and its surroundings are made of.


A scenario is a tree of dataclasses loaded from YAML with
`pydrake.common.yaml.yaml_load_typed`, in the style of Drake's examples/hardware_sim.
Every field has a default, so a YAML file only lists what it changes. An unknown or
mistyped key is an error that names the file and the key.

Units: SI (m, kg, s, rad, N). Ball positions d are scaled to [0, 1] along the plank
(0 at the robot's grip, 1 at the human's grip), as in ../shared/DESIGN.md.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the field types.
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

# The partner's and the vision's settings live with their LeafSystems (the package's
# dependency direction: systems <- station); they are part of the scenario schema here.
from drake_phri.systems.configs import HumanPartnerConfig, VisionConfig  # noqa: F401


@dataclass
class PlankConfig:
    """The plank held by the robot's hand at d = 0 and the human at d = 1."""

    length: float = 1.0  # m, along the plank's x axis
    width: float = 0.25  # m
    thickness: float = 0.02  # m
    mass: float = 1.0  # kg
    rim_height: float = 0.02  # m, low rims at both ends


@dataclass
class BallConfig:
    """The ball rolling without slipping along the plank."""

    radius: float = 0.03  # m
    mass: float = 0.1  # kg
    hollow: bool = False  # solid: a = 5/7 g sin(alpha); hollow: 3/5 g sin(alpha)
    initial_d: float = 0.3  # scaled position in [0, 1]
    initial_d_dot: float = 0.0  # scaled velocity, 1/s


@dataclass
class ArmConfig:
    """The PR2-like 7-DOF left arm and its joint-level tracking controller."""

    # Joint order: shoulder_pan, shoulder_lift, upper_arm_roll, elbow_flex,
    # forearm_roll, wrist_flex, wrist_roll (rad). Empty = the model's nominal posture.
    initial_q: list[float] = field(default_factory=list)
    torso_lift: float = 0.0  # m, fixed prismatic torso height in [0, 0.33]
    kp: float = 400.0  # joint-level stiffness gain (1/s^2 after inverse dynamics)
    kd: float = 40.0  # joint-level damping gain (1/s)
    diff_ik_period: float = 0.01  # s, differential IK rate (the command is held between)


@dataclass
class CommandLimits:
    """Bounds xi on the end-effector velocity command a = [x_dot, z_dot, theta_dot]."""

    max_velocity: list[float] = field(default_factory=lambda: [0.1, 0.1, 0.2])


@dataclass
class FixtureConfig:
    """A stiff spring that holds the plank's far end when no human partner is there."""

    enabled: bool = True
    stiffness: float = 5000.0  # N/m per translational axis
    damping: float = 100.0  # N s/m
    rotational_stiffness: float = 0.0  # N m/rad (0 = a pin: the far end may pitch)
    rotational_damping: float = 0.0  # N m s/rad


@dataclass
class LcmConfig:
    """The LCM bus and channels of the hardware boundary (memq://null = off)."""

    url: str = "memq://null"
    command_channel: str = "PHRI_EE_TWIST_COMMAND"
    status_channel: str = "PHRI_ROBOT_STATUS"
    wrench_channel: str = "PHRI_WRIST_WRENCH"
    ball_channel: str = "PHRI_BALL_MEASUREMENT"
    command_rate: float = 200.0  # Hz, re-send rate of the latest decision
    # s, robot status or wrench older than this = stale: the station sends zero twists
    # (10 missed messages at status_rate; the SafetyFilter's own limit is 2 control periods)
    status_timeout: float = 0.1
    status_rate: float = 100.0  # Hz, robot status and wrench rate (the emulator sends this)
    ball_timeout: float = 0.75  # s, no ball message for this long = vision dropout
    command_timeout: float = 0.1  # s, robot side: no valid command this long = zero twist
    first_status_timeout: float = 10.0  # s, run-hardware waits this long for the robot
    silence_timeout: float = 1.0  # s, run-hardware exits non-zero after this much silence


@dataclass
class SafetyConfig:
    """The SafetyFilter between the policy and the station (the same on both stations)."""

    # N, |[fx, fy, fz]| at the wrist above which the robot stops (latched until reset).
    # It includes the plank's weight (about 16.5 N at rest); with an equal partner the
    # force stays around 20 N while the plank is turned about the partner's grip.
    max_wrist_force: float = 60.0


@dataclass
class Scenario:
    """Everything a station and its surroundings are made of."""

    name: str = "sim_default"
    hardware: bool = False  # True: make_station builds the LCM hardware interface
    time_step: float = 0.01  # s, MultibodyPlant discrete step (SAP)
    control_period: float = 0.25  # s, 4 Hz decisions
    plank: PlankConfig = field(default_factory=PlankConfig)
    ball: BallConfig = field(default_factory=BallConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    command_limits: CommandLimits = field(default_factory=CommandLimits)
    fixture: FixtureConfig = field(default_factory=FixtureConfig)
    human: HumanPartnerConfig = field(default_factory=HumanPartnerConfig)
    vision: VisionConfig = field(default_factory=VisionConfig)
    lcm: LcmConfig = field(default_factory=LcmConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    # Goal schedule: [[t, d_star], ...], t in s, d_star in [0, 1]; the first entry
    # holds from t = 0.
    goal_steps: list[list[float]] = field(default_factory=lambda: [[0.0, 0.5]])
    random_seed: int = 0


class ScenarioError(ValueError):
    """A scenario file or value is wrong; the message names the file and key."""


def load_scenario(path: str | Path) -> Scenario:
    """Loads a Scenario from a YAML file; unknown keys and bad values are errors."""
    from pydrake.common.yaml import yaml_load_typed

    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}")
    check_yaml_file(path)
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path), defaults=Scenario())
    except (RuntimeError, ValueError, TypeError) as err:
        raise ScenarioError(f"{path}: {err}") from err
    validate_scenario(scenario, source=str(path))
    return scenario


def check_yaml_file(path: Path) -> None:
    """ScenarioError naming the file (and line) unless it is UTF-8 text holding one YAML
    mapping without duplicate keys (PyYAML lets a repeated key silently win)."""
    import yaml

    class _Loader(yaml.SafeLoader):
        pass

    def mapping(loader, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            if key in seen:
                line = key_node.start_mark.line + 1
                raise ScenarioError(
                    f"{path}: line {line}: key '{key}' repeated (first at line {seen[key]})"
                )
            seen[key] = key_node.start_mark.line + 1
        return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)

    _Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not a text (UTF-8) YAML file") from None
    try:
        data = yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        what = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ScenarioError(f"{path}: YAML syntax error at {where}{what}") from None
    if data is not None and not isinstance(data, dict):
        raise ScenarioError(f"{path}: must hold a mapping of scenario keys, got "
                            f"{type(data).__name__}")


def _non_finite(value, key: str):
    """The first (key path, value) with a NaN or infinite float in a scenario value."""
    if dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            found = _non_finite(getattr(value, f.name), f"{key}.{f.name}" if key else f.name)
            if found:
                return found
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            found = _non_finite(item, f"{key}[{i}]")
            if found:
                return found
    elif isinstance(value, float) and not math.isfinite(value):
        return key, value
    return None


def save_scenario(scenario: Scenario, path: str | Path) -> None:
    """Writes a scenario as YAML (all fields), atomically."""
    from pydrake.common.yaml import yaml_dump_typed

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(yaml_dump_typed(scenario))
    tmp.replace(path)


_ROLES = ("none", "equal", "leader", "follower", "passive")


def validate_scenario(scenario: Scenario, source: str = "scenario") -> None:
    """Checks values the YAML types cannot; raises ScenarioError naming the key."""

    def fail(key: str, why: str) -> None:
        raise ScenarioError(f"{source}: key '{key}': {why}")

    bad = _non_finite(scenario, "")
    if bad is not None:  # every number of a scenario is finite (no .inf bounds, no NaN)
        fail(bad[0], f"must be a finite number, got {bad[1]}")

    if scenario.time_step <= 0:
        fail("time_step", f"must be > 0, got {scenario.time_step}")
    if scenario.control_period <= 0:
        fail("control_period", f"must be > 0, got {scenario.control_period}")
    if len(scenario.command_limits.max_velocity) != 3 or any(
        v <= 0 for v in scenario.command_limits.max_velocity
    ):
        fail("command_limits.max_velocity", "needs 3 positive values [x_dot, z_dot, theta_dot]")
    if scenario.arm.initial_q and len(scenario.arm.initial_q) != 7:
        fail("arm.initial_q", f"needs 7 joint angles, got {len(scenario.arm.initial_q)}")
    if not 0.0 < scenario.arm.diff_ik_period <= scenario.control_period:
        period = scenario.arm.diff_ik_period
        fail("arm.diff_ik_period", f"must be in (0, control_period], got {period}")
    if not 0.0 <= scenario.arm.torso_lift <= 0.33:
        fail("arm.torso_lift", f"must be in [0, 0.33] m, got {scenario.arm.torso_lift}")
    for key in ("length", "width", "thickness", "mass"):
        if getattr(scenario.plank, key) <= 0:
            fail(f"plank.{key}", "must be > 0")
    if scenario.ball.radius <= 0 or scenario.ball.mass <= 0:
        fail("ball", "radius and mass must be > 0")
    if not 0.0 <= scenario.ball.initial_d <= 1.0:
        fail("ball.initial_d", f"must be in [0, 1], got {scenario.ball.initial_d}")
    if scenario.human.role not in _ROLES:
        fail("human.role", f"'{scenario.human.role}' is not one of {', '.join(_ROLES)}")
    for i, interval in enumerate(scenario.human.look_away):
        if len(interval) != 2 or interval[1] < interval[0]:
            fail(f"human.look_away[{i}]", f"needs [t_start, t_end], got {interval}")
    if not (math.isfinite(scenario.safety.max_wrist_force) and scenario.safety.max_wrist_force > 0):
        fail("safety.max_wrist_force", f"must be > 0 N, got {scenario.safety.max_wrist_force}")
    if scenario.vision.velocity_estimator not in ("finite_difference", "kalman"):
        fail(
            "vision.velocity_estimator",
            f"'{scenario.vision.velocity_estimator}' is not one of finite_difference, kalman",
        )
    if not 0.0 <= scenario.vision.dropout_probability <= 1.0:
        fail("vision.dropout_probability", "must be in [0, 1]")
    if scenario.vision.period <= 0:
        fail("vision.period", f"must be > 0, got {scenario.vision.period}")
    if not 0.0 < scenario.vision.latency < scenario.vision.period:
        fail("vision.latency", f"must be in (0, vision.period), got {scenario.vision.latency}")
    if not 0.0 <= scenario.vision.velocity_smoothing < 1.0:
        fail("vision.velocity_smoothing", "must be in [0, 1)")
    if scenario.vision.hold_time < 0:
        fail("vision.hold_time", f"must be >= 0, got {scenario.vision.hold_time}")
    for key in ("vision.seed", "human.seed"):
        section, name = key.split(".")
        if getattr(getattr(scenario, section), name) < 0:
            fail(key, "must be >= 0")
    if scenario.human.delay < 0:
        fail("human.delay", f"must be >= 0, got {scenario.human.delay}")
    for key in ("update_period", "reach_time", "follow_time_constant"):
        if getattr(scenario.human, key) <= 0:
            fail(f"human.{key}", f"must be > 0, got {getattr(scenario.human, key)}")
    if not scenario.goal_steps:
        fail("goal_steps", "needs at least one [t, d_star] entry")
    for i, step in enumerate(scenario.goal_steps):
        if len(step) != 2 or not 0.0 <= step[1] <= 1.0:
            fail(f"goal_steps[{i}]", f"needs [t, d_star] with d_star in [0, 1], got {step}")


def scenario_to_dict(scenario: Scenario) -> dict:
    """A plain-dict copy (for JSON metadata)."""
    return dataclasses.asdict(scenario)
