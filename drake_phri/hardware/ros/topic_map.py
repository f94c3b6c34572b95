"""The ROS topic map: which topics, message types, frames and rates the bridge uses.

Loaded from YAML (diagrams/pr2_topics.yaml holds the stock PR2's values, which are also
the defaults here; a file lists only what it changes). An unknown key, a wrong type or a
bad value is one TopicMapError naming the file and the key (`section.key`). The facts
behind each default are in docs/pr2.md ("Topics").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import List, Optional

import yaml


class TopicMapError(ValueError):
    """A topic map file or value is wrong; the message names the file and the key."""


@dataclass
class CommandTopic:
    """Pose setpoints to the JT Cartesian controller (pr2_jt_controllers.launch's l_cart)."""

    topic: str = "/l_cart/command_pose"
    type: str = "geometry_msgs/PoseStamped"
    frame: str = "base_link"  # the setpoints' frame_id (the JT controller transforms it)
    rate: float = 50.0  # Hz, setpoints streamed while a fresh twist is there (>= 50)
    # m, m, rad: a setpoint is never further than this from the measured pose (x, z,
    # theta): 0.04 m is 32 N at the JT controller's 800 N/m, 0.1 rad 8 N m at 80 N m/rad.
    max_lead: List[float] = field(default_factory=lambda: [0.04, 0.04, 0.1])


@dataclass
class PoseSource:
    """The measured end-effector pose, from tf base_frame -> tool_frame."""

    base_frame: str = "base_link"
    tool_frame: str = "l_gripper_tool_frame"
    rate: float = 100.0  # Hz, tf lookups (each new transform is one status message)


@dataclass
class WrenchTopic:
    """The wrist F/T sensor (ethercat_hardware's wg06 driver, gravity not removed)."""

    topic: str = "/ft/l_gripper_motor"
    type: str = "geometry_msgs/WrenchStamped"
    frame: str = "l_force_torque_link"  # a message in another frame is refused
    # The project's sensor frame S (docs/hardware_protocol.md): axes of the tool frame,
    # origin this far along the tool frame's axes (m); the driver's frame is rotated and
    # shifted into S with the robot's own tf.
    sensor_offset: List[float] = field(default_factory=lambda: [-0.18, 0.0, 0.0])
    sign: float = 1.0  # -1 where the driver reports the wrench the sensor applies
    # The check at rest, before anything is sent: the downward force (base -Z, from the
    # load in S and the tool's measured orientation) averaged over rest_time s must be
    # within rest_tolerance of rest_force (N): the palm and the arm's share of the plank,
    # 11 N with a partner carrying half, 16.5 N with none, 5 N where the partner's hands
    # sit below the robot's grip and carry more. A sensor zeroed with the plank in the
    # hand (0 N), a wrong sign (negative) or a frame turned away from S fails it.
    rest_force: float = 11.0
    rest_tolerance: float = 8.0
    rest_time: float = 0.5


@dataclass
class BallTopic:
    """The lab's ball tracker: the ball's centre, at >= 4 Hz."""

    topic: str = "/ball_tracker/point"
    type: str = "geometry_msgs/PointStamped"
    frame: str = "base_link"  # a message in another frame is refused
    timeout: float = 0.75  # s without a point: the ball message says valid = 0


@dataclass
class ControllerCheck:
    """The controller that must be running (pr2_controller_manager)."""

    name: str = "l_cart"
    list_service: str = "/pr2_controller_manager/list_controllers"


@dataclass
class TopicMap:
    """Everything the bridge needs to know of the robot's ROS graph."""

    command: CommandTopic = field(default_factory=CommandTopic)
    pose: PoseSource = field(default_factory=PoseSource)
    wrench: WrenchTopic = field(default_factory=WrenchTopic)
    ball: BallTopic = field(default_factory=BallTopic)
    controller: ControllerCheck = field(default_factory=ControllerCheck)
    # A ROS run's bag of every message the bridge receives and sends ("" = none).
    bag: str = ""


_TYPES = {
    "command": "geometry_msgs/PoseStamped",
    "wrench": "geometry_msgs/WrenchStamped",
    "ball": "geometry_msgs/PointStamped",
}


def _fill(cls, data, where: str, source: str):
    if data is None:
        return cls()
    if not isinstance(data, dict):
        raise TopicMapError(f"{source}: {where or 'the file'} must be a mapping")
    known = {f.name: f for f in fields(cls)}
    values = {}
    for key, value in data.items():
        name = f"{where}.{key}" if where else str(key)
        if key not in known:
            raise TopicMapError(
                f"{source}: unknown key '{name}' (valid: {', '.join(sorted(known))})"
            )
        default = getattr(cls(), key)
        if is_dataclass(default):
            values[key] = _fill(type(default), value, name, source)
        elif isinstance(default, list):
            if not (isinstance(value, list) and len(value) == len(default)):
                raise TopicMapError(f"{source}: {name} must be a list of {len(default)} numbers")
            values[key] = [_number(v, name, source) for v in value]
        elif isinstance(default, float):
            values[key] = _number(value, name, source)
        else:
            if not isinstance(value, str):
                raise TopicMapError(f"{source}: {name} must be a string, got {value!r}")
            values[key] = value
    return cls(**values)


def _number(value, name: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TopicMapError(f"{source}: {name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise TopicMapError(f"{source}: {name} must be finite, got {value!r}")
    return float(value)


def validate_topic_map(topics: TopicMap, source: str = "topic map") -> None:
    """Raises TopicMapError for a value no robot could use."""

    def fail(key: str, why: str) -> None:
        raise TopicMapError(f"{source}: {key} {why}")

    for section, expected in _TYPES.items():
        if getattr(topics, section).type != expected:
            fail(f"{section}.type", f"must be {expected} (the bridge reads no other type)")
    for key in ("command.topic", "wrench.topic", "ball.topic", "controller.list_service"):
        section, name = key.split(".")
        if not getattr(getattr(topics, section), name).startswith("/"):
            fail(key, "must be a global name (starting with '/')")
    for key in ("command.frame", "pose.base_frame", "pose.tool_frame", "wrench.frame",
                "ball.frame", "controller.name"):
        section, name = key.split(".")
        if not getattr(getattr(topics, section), name):
            fail(key, "must not be empty")
    if not topics.command.rate >= 50.0:
        fail("command.rate", f"must be >= 50 Hz, got {topics.command.rate}")
    if not all(v > 0 for v in topics.command.max_lead):
        fail("command.max_lead", f"must be > 0 per component, got {topics.command.max_lead}")
    if not topics.pose.rate > 0:
        fail("pose.rate", f"must be > 0 Hz, got {topics.pose.rate}")
    if topics.wrench.sign not in (1.0, -1.0):
        fail("wrench.sign", f"must be 1 or -1, got {topics.wrench.sign}")
    for key in ("rest_force", "rest_tolerance", "rest_time"):
        if not getattr(topics.wrench, key) > 0:
            fail(f"wrench.{key}", f"must be > 0, got {getattr(topics.wrench, key)}")
    if not topics.ball.timeout > 0:
        fail("ball.timeout", f"must be > 0 s, got {topics.ball.timeout}")


def load_topic_map(path: Optional[str] = None) -> TopicMap:
    """The topic map in `path` (None: the stock PR2's defaults), checked whole."""
    if path is None:
        return TopicMap()
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise TopicMapError(f"{source}: cannot be read ({err.strerror or err})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise TopicMapError(f"{source}: not valid YAML{where}") from None
    topics = _fill(TopicMap, data, "", source)
    validate_topic_map(topics, source)
    return topics


def topic_map_dict(topics: TopicMap) -> dict:
    """The map as plain data (the bridge's `ready` line, the run log's metadata)."""
    out = {}
    for f in fields(topics):
        value = getattr(topics, f.name)
        out[f.name] = topic_map_dict(value) if is_dataclass(value) else value
    return out
