"""Scenario: what a station (simulated or hardware) and its surroundings are made of.


A scenario is a tree of dataclasses loaded from YAML with
`pydrake.common.yaml.yaml_load_typed`, in the style of Drake's examples/hardware_sim.
Every field has a default, so a YAML file only lists what it changes. An unknown or
mistyped key is an error that names the file and the key.

Units: SI (m, kg, s, rad, N). Ball positions d are scaled to [0, 1] along the plank
(0 at the robot's grip, 1 at the human's grip), as in docs/architecture.md.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the field types.
import dataclasses
import ipaddress
import math
import re
import typing
from dataclasses import dataclass, field
from pathlib import Path

# The partner's and the vision's settings live with their LeafSystems (the package's
# dependency direction: systems <- station); they are part of the scenario schema here.
from drake_phri.learning.vectors import DEFAULT_CONTROL_PERIOD, DEFAULT_XI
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


# The protocol's ceiling on xi (docs/hardware_protocol.md, "Command"): no scenario may ask
# for a faster twist. 0.25 m/s is the reduced speed of ISO 10218-1 for a robot beside a
# person; 0.25 rad/s turns a 1 m plank's far end (the partner's hands) at 0.25 m/s.
PROTOCOL_MAX_VELOCITY: tuple[float, float, float] = (0.25, 0.25, 0.25)  # m/s, m/s, rad/s
# N, the highest wrist-force stop a scenario may set (docs/hardware_protocol.md): the
# quasi-static contact limits of ISO/TS 15066 for the hand and the forearm are 140-160 N,
# and the stop must trip before the robot pushes a person harder than that.
PROTOCOL_MAX_WRIST_FORCE: float = 150.0


@dataclass
class CommandLimits:
    """Bounds xi on the end-effector velocity command a = [x_dot, z_dot, theta_dot]: the
    one home of xi (the controllers, the SafetyFilter, the station and the learning
    settings take it from here; a policy file must record the same xi)."""

    max_velocity: list[float] = field(default_factory=lambda: list(DEFAULT_XI))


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

    # N, |[fx, fy, fz]| at the wrist above which the robot stops (latched until reset),
    # in (0, PROTOCOL_MAX_WRIST_FORCE]. The measured force includes the weight the wrist
    # carries at rest (about 16.5 N: the plank's share and the palm); with an equal
    # partner it stays around 20 N while the plank is turned about the partner's grip.
    max_wrist_force: float = 60.0


@dataclass
class Scenario:
    """Everything a station and its surroundings are made of."""

    name: str = "sim_default"
    hardware: bool = False  # True: make_station builds the LCM hardware interface
    time_step: float = 0.01  # s, MultibodyPlant discrete step (SAP)
    # s, 4 Hz decisions: the period's one home (every controller and the learning take it
    # from here; its default is learning/vectors.DEFAULT_CONTROL_PERIOD)
    control_period: float = DEFAULT_CONTROL_PERIOD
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


class ScenarioError(ValueError):
    """A scenario file or value is wrong; the message names the file and key."""


# The scenario files shipped with the package: diagrams/ at the repository root (the
# package is installed editable from its checkout; models/ is found the same way).
DIAGRAMS_DIR = Path(__file__).resolve().parents[2] / "diagrams"


def resolve_scenario_path(path: str | Path) -> Path:
    """The scenario file `path` names: the path itself if it exists; else, for a relative
    path, the same path under the repository root (so the default
    'diagrams/sim_default.yaml' works from any folder), or a bare name ('sim_default' or
    'sim_default.yaml') in the package's diagrams/. Returns `path` unchanged when none
    exists (load_scenario then reports it not found)."""
    path = Path(path)
    if path.is_file() or path.is_absolute():
        return path
    candidates = [DIAGRAMS_DIR.parent / path]
    if path.parent == Path("."):
        name = path.name if path.suffix in (".yaml", ".yml") else path.name + ".yaml"
        candidates.append(DIAGRAMS_DIR / name)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    return path


def load_scenario(path: str | Path) -> Scenario:
    """Loads a Scenario from a YAML file (a path, or a name resolved by
    resolve_scenario_path); unknown keys and bad values are one ScenarioError naming the
    file and the key."""
    from pydrake.common.yaml import yaml_load_typed

    path = resolve_scenario_path(path)
    if not path.is_file():
        where = f" (nor {DIAGRAMS_DIR}/{path.name})" if not path.is_absolute() else ""
        raise ScenarioError(f"scenario file not found: {path}{where}")
    data = check_yaml_file(path)
    if data is not None:
        check_scenario_types(data, source=str(path))
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path), defaults=Scenario())
    except (RuntimeError, ValueError, TypeError, AssertionError) as err:
        first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ScenarioError(f"{path}: {first_line}") from err
    validate_scenario(scenario, source=str(path))
    return scenario


def check_yaml_file(path: Path) -> dict | None:
    """The file's YAML mapping (None for an empty file); ScenarioError naming the file
    (and line) unless it is UTF-8 text holding one YAML mapping without duplicate keys
    (PyYAML lets a repeated key silently win)."""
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
    return data


def _describe(value) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, (dict, list)):
        return f"a {'mapping' if isinstance(value, dict) else 'list'}"
    return f"{type(value).__name__} {value!r}"


def _is_number(value) -> bool:
    """An int or float (not a bool), or a string yaml_load_typed reads as a float (PyYAML,
    YAML 1.1, reads 1e9 without a dot as a string; Drake's parser reads it as 1e9)."""
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, float)):
        return True
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return False
        return True
    return False


_TYPE_WORDS = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}


def check_scenario_types(data: dict, source: str = "scenario", schema=None, key: str = "") -> None:
    """ScenarioError naming the key (section.key, list entries as [i]) of the first entry
    of a parsed scenario file that is not a key of the schema or not of its type: a
    mapping for a section, a list for a list, a number, an integer, a string, a bool."""
    schema = Scenario if schema is None else schema

    def fail(where: str, why: str) -> None:
        raise ScenarioError(f"{source}: key '{where}': {why}")

    if not isinstance(data, dict):
        fail(key, f"must be a mapping of {schema.__name__} keys, got {_describe(data)}")
    types = {f.name: f.type for f in dataclasses.fields(schema)}
    for name, value in data.items():
        where = f"{key}.{name}" if key else str(name)
        if name not in types:
            fail(where, f"is not a scenario key (the keys of {key or 'a scenario'}: "
                        f"{', '.join(types)})")
        _check_type(value, types[name], where, source, fail)


def _check_type(value, typ, where: str, source: str, fail) -> None:
    if dataclasses.is_dataclass(typ):
        check_scenario_types(value, source, typ, where)
        return
    if typing.get_origin(typ) is list:
        if not isinstance(value, list):
            fail(where, f"must be a list, got {_describe(value)}")
        (item,) = typing.get_args(typ)
        for i, entry in enumerate(value):
            _check_type(entry, item, f"{where}[{i}]", source, fail)
        return
    if typ is float:
        ok = _is_number(value)
    elif typ is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif typ in (bool, str):
        ok = isinstance(value, typ)
    else:  # (no other field types today; yaml_load_typed checks whatever they are)
        return
    if not ok:
        fail(where, f"must be {_TYPE_WORDS[typ]}, got {_describe(value)}")


def _decimal(text: str) -> int:
    """The value of a plain decimal integer (ASCII digits only, at most 12), else -1."""
    return int(text) if re.fullmatch(r"[0-9]{1,12}", text) else -1


_LCM_URL_HELP = "udpm://GROUP:PORT?ttl=N (GROUP a multicast IPv4 address) or memq://"


def check_lcm_url(url: str) -> str | None:
    """Why `url` is not an LCM URL drake_phri accepts, or None: memq:// (in-process, an
    optional name after it), or udpm://GROUP:PORT with GROUP an IPv4 multicast address
    (224.0.0.0/4), PORT in 1..65535 and the options ttl (0..255) and recv_buf_size
    (bytes > 0). Group and port must be given: LCM's defaults are the group every other
    LCM user shares (docs/hardware_protocol.md, Exposure)."""
    if not isinstance(url, str):
        return f"needs {_LCM_URL_HELP}, got {url!r}"
    if url.startswith("memq://"):
        if re.fullmatch(r"[A-Za-z0-9_]*", url[len("memq://"):]):
            return None
        return f"memq:// takes only a name of letters, digits and _, got '{url}'"
    if not url.startswith("udpm://"):
        return f"needs {_LCM_URL_HELP}, got '{url}'"
    rest = url[len("udpm://"):]
    address, _, query = rest.partition("?")
    group, colon, port = address.partition(":")
    try:
        ip = ipaddress.IPv4Address(group)
    except ValueError:
        return f"'{group}' in '{url}' is not an IPv4 address: needs {_LCM_URL_HELP}"
    if not ip.is_multicast:
        return f"{group} in '{url}' is not a multicast address (224.0.0.0 to 239.255.255.255)"
    if not colon:
        return f"'{url}' names no port: needs {_LCM_URL_HELP}"
    if not 1 <= _decimal(port) <= 65535:
        return f"port '{port}' in '{url}' must be an integer in 1..65535"
    if query:
        seen = set()
        for option in query.split("&"):
            name, _, value = option.partition("=")
            if name in seen:
                return f"option '{name}' repeated in '{url}'"
            seen.add(name)
            if name == "ttl":
                if not 0 <= _decimal(value) <= 255:
                    return f"ttl '{value}' in '{url}' must be an integer in 0..255"
            elif name == "recv_buf_size":
                if not _decimal(value) > 0:
                    return f"recv_buf_size '{value}' in '{url}' must be an integer > 0"
            else:
                return f"unknown option '{name}' in '{url}' (udpm takes ttl, recv_buf_size)"
    return None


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
    """Writes a scenario as YAML (all fields), atomically (artifacts.atomic_write_bytes)."""
    from pydrake.common.yaml import yaml_dump_typed

    from drake_phri.learning.artifacts import atomic_write_bytes

    atomic_write_bytes(path, yaml_dump_typed(scenario).encode("utf-8"))


_ROLES = ("none", "equal", "leader", "follower", "passive")


def validate_scenario(scenario: Scenario, source: str = "scenario") -> None:
    """Checks values the YAML types cannot; raises ScenarioError naming the key."""

    def fail(key: str, why: str) -> None:
        raise ScenarioError(f"{source}: key '{key}': {why}")

    bad = _non_finite(scenario, "")
    if bad is not None:  # every number of a scenario is finite (no .inf bounds, no NaN)
        fail(bad[0], f"must be a finite number, got {bad[1]}")

    if not 0.0 < scenario.control_period <= 1.0:
        fail("control_period", f"must be in (0, 1] s, got {scenario.control_period}")
    if not 0.0 < scenario.time_step <= scenario.control_period:
        fail("time_step", f"must be in (0, control_period] s, got {scenario.time_step}")
    xi = scenario.command_limits.max_velocity
    if len(xi) != 3:
        fail("command_limits.max_velocity",
             f"needs 3 values [x_dot, z_dot, theta_dot], got {len(xi)}")
    for i, (name, unit) in enumerate((("x_dot", "m/s"), ("z_dot", "m/s"), ("theta_dot", "rad/s"))):
        limit = PROTOCOL_MAX_VELOCITY[i]
        if not 0.0 < xi[i] <= limit:
            fail(f"command_limits.max_velocity[{i}]",
                 f"{name} bound must be in (0, {limit:g}] {unit} (the protocol's limit), "
                 f"got {xi[i]:g}")
    force = scenario.safety.max_wrist_force
    if not 0.0 < force <= PROTOCOL_MAX_WRIST_FORCE:
        fail("safety.max_wrist_force",
             f"must be in (0, {PROTOCOL_MAX_WRIST_FORCE:g}] N (the protocol's limit), "
             f"got {force:g}")
    why = check_lcm_url(scenario.lcm.url)
    if why:
        fail("lcm.url", why)
    for key in ("command_rate", "status_rate"):
        rate = getattr(scenario.lcm, key)
        if not 0.0 < rate <= 1000.0:
            fail(f"lcm.{key}", f"must be in (0, 1000] Hz, got {rate:g}")
    if scenario.arm.initial_q and len(scenario.arm.initial_q) != 7:
        fail("arm.initial_q", f"needs 7 joint angles, got {len(scenario.arm.initial_q)}")
    if not 0.0 < scenario.arm.diff_ik_period <= scenario.control_period:
        period = scenario.arm.diff_ik_period
        fail("arm.diff_ik_period", f"must be in (0, control_period], got {period}")
    if not 0.0 <= scenario.arm.torso_lift <= 0.33:
        fail("arm.torso_lift", f"must be in [0, 0.33] m, got {scenario.arm.torso_lift}")
    for key in _POSITIVE:
        if not _get(scenario, key) > 0:
            fail(key, f"must be > 0, got {_get(scenario, key)}")
    for key in _NON_NEGATIVE:
        if not _get(scenario, key) >= 0:
            fail(key, f"must be >= 0, got {_get(scenario, key)}")
    if not 0.0 <= scenario.ball.initial_d <= 1.0:
        fail("ball.initial_d", f"must be in [0, 1], got {scenario.ball.initial_d}")
    if not abs(scenario.ball.initial_d_dot) <= 10.0:
        fail("ball.initial_d_dot", f"must be in [-10, 10] 1/s, got {scenario.ball.initial_d_dot}")
    if scenario.human.role not in _ROLES:
        fail("human.role", f"'{scenario.human.role}' is not one of {', '.join(_ROLES)}")
    if not 0.0 <= scenario.human.weight_support <= 1.0:
        fail("human.weight_support", f"must be in [0, 1], got {scenario.human.weight_support}")
    for i, interval in enumerate(scenario.human.look_away):
        if len(interval) != 2 or interval[1] < interval[0]:
            fail(f"human.look_away[{i}]", f"needs [t_start, t_end], got {interval}")
    if scenario.vision.velocity_estimator not in ("finite_difference", "kalman"):
        fail(
            "vision.velocity_estimator",
            f"'{scenario.vision.velocity_estimator}' is not one of finite_difference, kalman",
        )
    if not 0.0 <= scenario.vision.dropout_probability <= 1.0:
        fail("vision.dropout_probability", "must be in [0, 1]")
    if not 0.0 < scenario.vision.latency < scenario.vision.period:
        fail("vision.latency", f"must be in (0, vision.period), got {scenario.vision.latency}")
    if not 0.0 <= scenario.vision.velocity_smoothing < 1.0:
        fail("vision.velocity_smoothing", "must be in [0, 1)")
    if not scenario.goal_steps:
        fail("goal_steps", "needs at least one [t, d_star] entry")
    for i, step in enumerate(scenario.goal_steps):
        if len(step) != 2 or not 0.0 <= step[1] <= 1.0:
            fail(f"goal_steps[{i}]", f"needs [t, d_star] with d_star in [0, 1], got {step}")
        if step[0] < 0.0:
            fail(f"goal_steps[{i}]", f"the time t must be >= 0 s, got {step[0]}")
        if i and not step[0] > scenario.goal_steps[i - 1][0]:
            fail(f"goal_steps[{i}]",
                 f"times must increase, got {step[0]} after {scenario.goal_steps[i - 1][0]}")
    check_static_load(scenario, source)



class StaticLoadWarning(UserWarning):
    """The arm must hold more than a joint's effort limit at rest (check_static_load)."""


def check_static_load(scenario: Scenario, source: str = "scenario") -> None:
    """A simulated scenario's plank must leave the ball room to roll (ScenarioError naming
    plank.length), and a StaticLoadWarning per arm joint whose static load (the plank and
    the ball held at rest at the start pose, station/arm_load.py) exceeds its effort
    limit: that joint would run at its limit from the start. Builds the plant (pydrake),
    once per plank, ball, arm and partner setting."""
    if scenario.hardware:
        return
    import warnings

    from drake_phri.station.arm_load import static_load_warnings
    from drake_phri.station.models import ball_travel_limits

    try:
        ball_travel_limits(scenario.plank, scenario.ball)
    except ValueError as err:
        raise ScenarioError(f"{source}: key 'plank.length': {err}") from None
    for line in static_load_warnings(scenario, source):
        warnings.warn(line, StaticLoadWarning, stacklevel=3)

# Keys (section.key) whose value must be > 0, and >= 0.
_POSITIVE = (
    "plank.length", "plank.width", "plank.thickness", "plank.mass",
    "ball.radius", "ball.mass", "arm.kp",
    "vision.period", "vision.kalman_acceleration_std", "vision.kalman_initial_velocity_std",
    "human.update_period", "human.reach_time", "human.follow_time_constant",
)
_NON_NEGATIVE = (
    "plank.rim_height", "arm.kd",
    "fixture.stiffness", "fixture.damping", "fixture.rotational_stiffness",
    "fixture.rotational_damping",
    "human.stiffness", "human.damping", "human.rotational_stiffness",
    "human.rotational_damping", "human.delay", "human.noise_std", "human.velocity_noise_std",
    "human.kp", "human.kd", "human.max_tilt", "human.seed",
    "vision.noise_std", "vision.seed", "vision.hold_time",
)


def _get(scenario: Scenario, key: str):
    value = scenario
    for name in key.split("."):
        value = getattr(value, name)
    return value


def scenario_to_dict(scenario: Scenario) -> dict:
    """A plain-dict copy (for JSON metadata)."""
    return dataclasses.asdict(scenario)
