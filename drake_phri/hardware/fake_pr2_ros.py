"""The fake PR2's ROS 1 side (no Drake): the stock PR2's topics, frames and service,
fed by the simulation (drake_phri/hardware/fake_pr2.py), with fault injection.

    command.topic (PoseStamped) -> SetpointHolder (latest [x, z, theta], thread-safe)
    publish_tf -> /tf base_link -> l_gripper_tool_frame; /tf_static tool -> F/T link
    publish_wrench -> wrench.topic (WrenchStamped, l_force_torque_link)
    publish_ball -> ball.topic (PointStamped, ball.frame)
    list_service (pr2_mechanism_msgs/ListControllers); /fake_pr2/fault (std_msgs/String)

ROS time is wall time (no /use_sim_time): every stamp is rospy.Time.now(), the ball's
less the age of its camera exposure.
"""

from __future__ import annotations

import math
import socket
import threading
import urllib.parse
import xmlrpc.client
from collections.abc import Callable, Sequence

import numpy as np

from drake_phri.hardware.ros import frames
from drake_phri.hardware.ros.rosenv import ensure_rospy
from drake_phri.hardware.ros.topic_map import TopicMap

NODE_NAME = "fake_pr2"
FAULT_TOPIC = "/fake_pr2/fault"
FAULT_KINDS = (
    "silent",
    "nan_pose",
    "inf_wrench",
    "nan_ball",
    "wrong_wrench_frame",
    "stale_tf",
    "stamps_backwards",
    "stamps_jump",
    "controller_stopped",
    "wrong_wrench_type",
)
START_ONLY = ("wrong_wrench_type",)  # the topic's type is fixed once it is advertised
WRONG_WRENCH_FRAME = "l_gripper_palm_link"
# s, wrench and ball stamps. 0.5 s back: run-hardware rejects them until they pass the
# last accepted stamp, within its silence timeout (1 s); 5 s ahead: rejected until three
# consistent ones re-anchor the channel.
STAMP_OFFSETS = {"stamps_backwards": -0.5, "stamps_jump": 5.0}
CONTROLLERS = ("l_arm_controller", "r_arm_controller", "l_cart")
CONTROLLER_STATES = ("stopped", "running", "running")
# The lab's tf_echo l_force_torque_link -> l_gripper_tool_frame (PR2_ROS_FACTS.md): the
# tool frame's pose in the F/T link, (x, y, z, w). It puts the F/T link's origin 0.18 m
# behind the tool frame along the tool's x: at the origin of the sensor frame S.
FT_TO_TOOL_TRANSLATION = (0.0, 0.0, -0.180)
FT_TO_TOOL_QUATERNION = (0.406, 0.579, -0.406, 0.579)


def sensor_to_ft(sensor_offset: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(R_FS, p_FS): S's axes and origin in the F/T link. S has the tool frame's axes
    and its origin at `sensor_offset` in the tool frame (topic map wrench.sensor_offset)."""
    R_FT = frames.quaternion_matrix(FT_TO_TOOL_QUATERNION)
    p_FS = np.asarray(FT_TO_TOOL_TRANSLATION) + R_FT @ np.asarray(sensor_offset, dtype=float)
    return R_FT, p_FS


def master_problem(uri: str, timeout: float = 3.0) -> str | None:
    """Why the ROS master at `uri` cannot be used (None: it answers), without blocking
    longer than about `timeout` s."""
    parsed = urllib.parse.urlparse(uri)
    if parsed.scheme != "http" or not parsed.hostname or not parsed.port:
        return f"ROS_MASTER_URI '{uri}' is not http://HOST:PORT"
    try:
        socket.create_connection((parsed.hostname, parsed.port), timeout=timeout).close()
        transport = xmlrpc.client.Transport()
        transport.timeout = timeout  # used by make_connection below
        connection = transport.make_connection
        transport.make_connection = lambda host: _with_timeout(connection(host), timeout)
        code, _, _ = xmlrpc.client.ServerProxy(uri, transport=transport).getPid(f"/{NODE_NAME}")
    except (OSError, xmlrpc.client.Error) as err:
        why = getattr(err, "strerror", None) or str(err) or type(err).__name__
        return f"the ROS master at {uri} does not answer ({why})"
    return None if code == 1 else f"the ROS master at {uri} refused getPid (code {code})"


def _with_timeout(connection, timeout: float):
    connection.timeout = timeout
    return connection


class Faults:
    """The active faults and their onsets (wall time, s). Changes are locked; readers
    get an immutable snapshot (`current`), so the 1 kHz publishers take no lock."""

    def __init__(self, initial: Sequence[str] = (), now: float = 0.0) -> None:
        self._lock = threading.Lock()
        self._onset = {kind: now for kind in initial}
        self._current = frozenset(self._onset)

    def current(self) -> frozenset:
        """The kinds active now."""
        return self._current

    def active(self, kind: str) -> bool:
        return kind in self._current

    def names(self) -> list[str]:
        return sorted(self._current)

    def apply(self, text: str, now: float) -> str:
        """Applies 'KIND' (on), '-KIND' (off) or 'clear'; returns the line saying so."""
        with self._lock:
            line = self._apply(text.strip(), now)
            self._current = frozenset(self._onset)
        return line

    def _apply(self, text: str, now: float) -> str:
        kind = text.lstrip("-")
        if text == "clear":
            was = sorted(k for k in self._onset if k not in START_ONLY)
            for k in was:
                del self._onset[k]
            return f"faults cleared (were: {', '.join(was) or 'none'})"
        if kind not in FAULT_KINDS:
            return f"fault '{text}' ignored: unknown kind (valid: {', '.join(FAULT_KINDS)})"
        if kind in START_ONLY:
            return f"fault '{text}' ignored: {kind} is start-only (--fault {kind})"
        if text.startswith("-"):
            found = self._onset.pop(kind, None) is not None
            return f"fault {kind} off" + ("" if found else " (was not on)")
        self._onset.setdefault(kind, now)
        return f"fault {kind} on"


class SetpointHolder:
    """The latest accepted setpoint [x, z, theta, flag] (flag 1 once one arrived) and
    the counts of ignored ones by reason; thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._value = np.zeros(4)
        self.accepted = 0
        self.ignored: dict[str, int] = {}

    def set(self, x: float, z: float, theta: float) -> None:
        with self._lock:
            self._value = np.array([x, z, theta, 1.0])
            self.accepted += 1

    def ignore(self, reason: str) -> bool:
        """Counts one; True for the first of its reason (worth a printed line)."""
        with self._lock:
            self.ignored[reason] = self.ignored.get(reason, 0) + 1
            return self.ignored[reason] == 1

    def latest(self) -> np.ndarray:
        with self._lock:
            return self._value.copy()


class FakePr2Ros:
    """The fake PR2's node: publishers, subscribers and the controller list service.
    Call rospy.init_node first. `publish_*` take the simulation's values and apply the
    active faults; they are called from the simulation's thread."""

    def __init__(
        self, topics: TopicMap, faults: Faults, holder: SetpointHolder, log: Callable | None = None
    ) -> None:
        ensure_rospy()
        import rospy
        import tf2_ros
        from geometry_msgs.msg import PoseStamped
        from std_msgs.msg import Float64MultiArray, String

        from drake_phri.hardware.ros.pr2_msgs import list_controllers_type

        self.topics, self.faults, self.holder = topics, faults, holder
        self._log = log or (lambda line: print(line, flush=True))
        self._wrong_type = faults.active("wrong_wrench_type")
        self._tf = tf2_ros.TransformBroadcaster()
        self._static = tf2_ros.StaticTransformBroadcaster()
        self._static_sent = False
        self._rospy = rospy
        self._wrong_type_class = Float64MultiArray
        wrench_type = Float64MultiArray if self._wrong_type else _msg("WrenchStamped")
        self._wrench = rospy.Publisher(topics.wrench.topic, wrench_type, queue_size=50)
        self._wrench_msg = _msg("WrenchStamped")()  # reused: publish() serializes at once
        self._ball = rospy.Publisher(topics.ball.topic, _msg("PointStamped"), queue_size=10)
        self._tf_stamp = None
        self.list_type = list_controllers_type()
        self._service = rospy.Service(
            topics.controller.list_service, self.list_type, self._list_controllers
        )
        self._command = rospy.Subscriber(
            topics.command.topic, PoseStamped, self._on_command, queue_size=10
        )
        self._fault = rospy.Subscriber(FAULT_TOPIC, String, self._on_fault, queue_size=10)

    def _now(self):
        return self._rospy.Time.now()

    def _stamp(self, active: frozenset, age: float = 0.0):
        t = self._now().to_sec() - age
        for kind, offset in STAMP_OFFSETS.items():
            if kind in active:
                t += offset
        return self._rospy.Time.from_sec(t)

    def publish_tf(self, position: Sequence[float], quaternion: Sequence[float]) -> None:
        """base_frame -> tool_frame: the tool frame's position (m) and orientation (x,
        y, z, w) in base_link; the static F/T transform once, when first not silent."""
        active = self.faults.current()
        if "silent" in active:
            return
        pose = self.topics.pose
        if not self._static_sent:
            self._static.sendTransform(
                _transform(self._now(), pose.tool_frame, self.topics.wrench.frame, *_tool_to_ft())
            )
            self._static_sent = True
        stamp = self._now()
        if "stale_tf" in active:
            stamp = self._tf_stamp or stamp  # the stamp at the fault's onset
        self._tf_stamp = stamp
        if "nan_pose" in active:
            position = (math.nan,) * 3
        self._tf.sendTransform(
            _transform(stamp, pose.base_frame, pose.tool_frame, position, quaternion)
        )

    def publish_wrench(self, torque: Sequence[float], force: Sequence[float]) -> None:
        """The wrench (N m, N) in the F/T link about its origin, as the driver reports it
        (the topic map's sign applied)."""
        active = self.faults.current()
        if "silent" in active:
            return
        sign = self.topics.wrench.sign
        tx, ty, tz = (sign * float(v) for v in torque)
        fx, fy, fz = (sign * float(v) for v in force)
        if "inf_wrench" in active:
            fx = fy = fz = math.inf
        if self._wrong_type:
            self._wrench.publish(self._wrong_type_class(data=[fx, fy, fz, tx, ty, tz]))
            return
        msg = self._wrench_msg
        msg.header.stamp = self._stamp(active)
        wrong_frame = "wrong_wrench_frame" in active
        msg.header.frame_id = WRONG_WRENCH_FRAME if wrong_frame else self.topics.wrench.frame
        w = msg.wrench
        w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z = fx, fy, fz, tx, ty, tz
        self._wrench.publish(msg)

    def publish_ball(self, point: Sequence[float], age: float) -> None:
        """The ball's centre (m) in ball.frame, exposed `age` s ago."""
        active = self.faults.current()
        if "silent" in active:
            return
        if "nan_ball" in active:
            point = (math.nan,) * 3
        msg = _msg("PointStamped")()
        msg.header.stamp = self._stamp(active, age)
        msg.header.frame_id = self.topics.ball.frame
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point)
        self._ball.publish(msg)

    def _list_controllers(self, request):
        states = list(CONTROLLER_STATES)
        if self.faults.active("controller_stopped"):
            states[CONTROLLERS.index("l_cart")] = "stopped"
        return self.list_type._response_class(controllers=list(CONTROLLERS), state=states)

    def _on_command(self, msg) -> None:
        frame = msg.header.frame_id.lstrip("/")
        q = msg.pose.orientation
        theta = frames.matrix_rpy(frames.quaternion_matrix((q.x, q.y, q.z, q.w)))[1]
        values = (msg.pose.position.x, msg.pose.position.z, theta)
        if self.faults.active("controller_stopped"):
            reason = "l_cart is stopped (fault controller_stopped)"
        elif frame not in (self.topics.command.frame, self.topics.pose.base_frame):
            reason = (
                f"frame_id '{msg.header.frame_id}', expected "
                f"{self.topics.command.frame} or {self.topics.pose.base_frame}"
            )
        elif not all(math.isfinite(v) for v in values):
            reason = "not finite"
        else:
            self.holder.set(*values)
            return
        if self.holder.ignore(reason):
            self._log(f"emulate-pr2: setpoint ignored: {reason} (the later ones are counted)")

    def _on_fault(self, msg) -> None:
        self._log(f"emulate-pr2: {self.faults.apply(msg.data, self._now().to_sec())}")

    def close(self, reason: str) -> None:
        self._rospy.signal_shutdown(reason)


def _msg(name: str):
    import geometry_msgs.msg

    return getattr(geometry_msgs.msg, name)


def _tool_to_ft() -> tuple[np.ndarray, tuple]:
    """The F/T link's pose in the tool frame: the inverse of the lab's tf_echo."""
    R = frames.quaternion_matrix(FT_TO_TOOL_QUATERNION)
    x, y, z, w = np.asarray(FT_TO_TOOL_QUATERNION) / np.linalg.norm(FT_TO_TOOL_QUATERNION)
    return -R.T @ np.asarray(FT_TO_TOOL_TRANSLATION), (-x, -y, -z, w)


def _transform(stamp, parent: str, child: str, position, quaternion):
    msg = _msg("TransformStamped")()
    msg.header.stamp = stamp
    msg.header.frame_id = parent
    msg.child_frame_id = child
    t, r = msg.transform.translation, msg.transform.rotation
    t.x, t.y, t.z = (float(v) for v in position)
    r.x, r.y, r.z, r.w = (float(v) for v in quaternion)
    return msg
