"""The scenario's schema: what a station (simulated or hardware) and its surroundings are
made of, as a tree of dataclasses (station/scenario.py loads and checks it).

Every field has a default, so a YAML file only lists what it changes. Units: SI (m, kg,
s, rad, N). Ball positions d are scaled to [0, 1] along the plank (0 at the robot's
grip, 1 at the human's grip), as in docs/architecture.md.

The scenario is the one home of the task's facts: the control period, the command
bounds xi, the plank's and the ball's geometry and the plant's time step; the
controllers, the models and the learning settings take them from here.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the field types.
import dataclasses
import types
import typing
from dataclasses import dataclass, field

from pydrake.multibody.plant import MultibodyPlantConfig

from drake_phri.learning.vectors import DEFAULT_CONTROL_PERIOD, DEFAULT_PLANK_LENGTH, DEFAULT_XI

# The partner's and the vision's settings live with their LeafSystems (the package's
# dependency direction: systems <- station); they are sections of the schema here.
from drake_phri.systems.configs import HumanPartnerConfig, VisionConfig


def default_plant_config() -> MultibodyPlantConfig:
    """The station's plant: a 0.01 s discrete step with the SAP solver."""
    return MultibodyPlantConfig(time_step=0.01, discrete_contact_approximation="sap")


@dataclass
class PlankConfig:
    """The plank held by the robot's hand at d = 0 and the human at d = 1."""

    length: float = DEFAULT_PLANK_LENGTH  # m, along the plank's x axis, grip to grip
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
    # rad per joint: the diff IK's joint target stays this close to the measured joints,
    # so a joint held at its effort limit does not wind the target up
    # (CartesianVelocityController).
    max_tracking_error: float = 0.02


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
class LcmTransport:
    """run-hardware speaks the LCM protocol (docs/hardware_protocol.md) to whatever robot
    side answers on scenario.lcm: a lab's own bridge, or `drake-phri emulate-robot`."""


@dataclass
class Ros1Transport:
    """A stock PR2's ROS 1 graph (docs/pr2.md): run-hardware starts the ROS bridge
    (drake_phri/hardware/ros/bridge.py) and stops it at the end; the bridge joins the
    robot's master and speaks scenario.lcm to run-hardware on this machine's loopback."""

    # the ROS topic map (topics, types, frames, rates), resolved like a scenario path
    topic_map: str = "diagrams/pr2_topics.yaml"
    master_uri: str = ""  # the robot's ROS_MASTER_URI ("" = the environment's)
    ros_ip: str = ""  # this workstation's ROS_IP on the robot's network ("" = the environment's)
    # the Python that runs the bridge ("" = run-hardware's own, with ROS's folders appended)
    python: str = ""
    start_timeout: float = 30.0  # s, for the bridge's start-up checks
    bag: bool = True  # record every message the bridge receives and sends (<log>.bag)


# How run-hardware reaches the robot; in YAML `transport: !Ros1Transport {...}`.
Transport = LcmTransport | Ros1Transport


@dataclass
class SafetyConfig:
    """The SafetyFilter between the policy and the station (the same on both stations)."""

    # N, |[fx, fy, fz]| at the wrist above which the robot stops (latched until reset),
    # in (0, PROTOCOL_MAX_WRIST_FORCE]. The measured force includes the weight the wrist
    # carries at rest: the palm beyond the sensor (5.7 N) and the arm's share of the plank
    # and the ball (10.8 N in all; 5.4 N with a partner carrying the default half), about
    # 11 N with the equal partner (95 % of a 20 s goal step under 15 N, the largest 18 N)
    # and 16.5 N with a partner who carries nothing.
    max_wrist_force: float = 60.0


@dataclass
class Scenario:
    """Everything a station and its surroundings are made of."""

    name: str = "sim_default"
    hardware: bool = False  # True: make_station builds the LCM hardware interface
    # The simulated station's MultibodyPlant: a discrete time_step (s, in
    # (0, control_period]) and the SAP solver, which the ball's rolling coupler
    # constraint and the fixture's pin need (AddMultibodyPlant reads the rest).
    plant_config: MultibodyPlantConfig = field(default_factory=default_plant_config)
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
    # how run-hardware reaches the robot (hardware scenarios; LCM unless a ROS graph)
    transport: Transport = field(default_factory=LcmTransport)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    # Goal schedule: [[t, d_star], ...], t in s, d_star in [0, 1]; the first entry
    # holds from t = 0.
    goal_steps: list[list[float]] = field(default_factory=lambda: [[0.0, 0.5]])

    def __getstate__(self) -> dict:
        """For pickle (the process pools of reproduce and the seed sweep): the plant
        config, a pydrake struct that does not pickle, as a mapping of its fields."""
        state = dict(self.__dict__)
        fields = schema_fields(MultibodyPlantConfig)
        state["plant_config"] = {name: getattr(self.plant_config, name) for name in fields}
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state, plant_config=MultibodyPlantConfig(**state["plant_config"]))


class ScenarioError(ValueError):
    """A scenario file or value is wrong; the message names the file and key."""


def schema_fields(schema: type) -> dict[str, typing.Any] | None:
    """{field name: type} of a dataclass or of a pydrake config struct (its __fields__,
    as yaml_load_typed reads it); None for any other type (a number, a string, a list)."""
    if dataclasses.is_dataclass(schema):
        return {f.name: f.type for f in dataclasses.fields(schema)}
    fields = getattr(schema, "__fields__", None)
    if isinstance(schema, type) and fields is not None:
        return {f.name: f.type for f in fields}
    return None


def union_kinds(schema) -> tuple[type, ...]:
    """The kinds of a union field type (PartnerRole: NoPartner, EqualPartner, ...), the
    first the default of an untagged value; () for any other type."""
    if typing.get_origin(schema) in (typing.Union, types.UnionType):
        return typing.get_args(schema)
    return ()
