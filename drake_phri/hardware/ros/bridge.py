"""The ROS bridge: a stock PR2's ROS 1 graph <-> the LCM protocol of run-hardware.

    LCM twist (run-hardware, 200 Hz) -> SetpointStream -> PoseStamped setpoints (50 Hz)
    tf base -> tool (100 Hz)         -> LCM robot status, one per new transform
    WrenchStamped (F/T, up to 1 kHz) -> rotated into S, averaged -> LCM wrench (status_rate)
    PointStamped (ball tracker)      -> d along the plank, d_dot -> LCM ball (4 Hz)

What the robot sends is forwarded as it is (a NaN stays NaN, a stamp going backwards
goes backwards): run-hardware's status checks see ROS input exactly as LCM input, and
its run log records what they find. The bridge refuses only what it cannot translate
(a wrench or ball message in another frame) and says so. It publishes a setpoint only
while a fresh twist, a fresh pose and the master are all there; on any fault it
publishes nothing (the JT controller holds its last setpoint) and re-anchors to the
measured pose afterwards. Its events go to stdout as JSON lines (run-hardware copies
them into its run log, source "ros_bridge"); its readable lines go to stderr.
No Drake here (docs/pr2.md): rospy, tf2_ros, numpy and lcm.
"""

from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass
from typing import List, Sequence

import numpy as np

from drake_phri.hardware.ros import frames, wire
from drake_phri.hardware.ros.bridge_checks import master_answers
from drake_phri.hardware.ros.bridge_events import Events
from drake_phri.hardware.ros.setpoints import SetpointStream
from drake_phri.hardware.ros.topic_map import TopicMap

MASTER_CHECK_PERIOD = 0.5  # s
# In the bag: each setpoint that starts a stream at the measured pose (the first, and the
# first after every gap); within a stream no setpoint moves faster than xi.
REANCHOR_TOPIC = "/drake_phri/bridge/reanchor"


@dataclass
class BridgeConfig:
    """The LCM side and the task's facts: run-hardware passes each from the scenario
    (ros_side.bridge_command), their one home; none has a default here."""

    lcm_url: str
    command_channel: str
    status_channel: str
    wrench_channel: str
    ball_channel: str
    max_velocity: Sequence[float]  # xi (m/s, m/s, rad/s)
    command_timeout: float  # s: an older twist is no twist (publish nothing)
    status_timeout: float  # s: an older pose or wrench is stale (publish nothing)
    status_rate: float  # Hz, the LCM wrench messages
    ball_period: float  # s, one LCM ball message per vision sample
    plank_length: float  # m, grip to grip (d = 1 at the partner's grip)
    master_uri: str = ""
    bag: str = ""  # "" = no bag
    parent_pid: int = 0  # exit when this process is gone (0: no parent to watch)


class RosBridge:
    """The running bridge (after the start-up checks): call run() until stop()."""

    def __init__(self, config: BridgeConfig, topics: TopicMap, lcm, buffer, events: Events,
                 listener=None):
        """buffer: a tf2_ros.Buffer that `listener` (its TransformListener, kept here)
        fills; lcm: an lcm.LCM on config.lcm_url."""
        import rospy
        from geometry_msgs.msg import PointStamped, PoseStamped, WrenchStamped

        self.config, self.topics, self.lcm, self.buffer, self.events = (
            config, topics, lcm, buffer, events)
        self.listener = listener
        self.stream = SetpointStream(config.max_velocity, topics.command.max_lead)
        self.stopping = threading.Event()
        self.master_ok = True
        self._lock = threading.Lock()
        self._twist = None  # (monotonic receive time, twist)
        self._pose = None  # (monotonic time of a new transform, pose, position, rotation)
        self._pose_stamp = None
        self._wrenches: List[tuple] = []  # (utime, [tx..fz] in S) since the last send
        self._wrench_time = -math.inf  # monotonic time of the last wrench in its frame
        self._ball = None  # (utime, point in base) of the newest point
        self._ball_sent = None  # utime of the last point sent
        self._ball_last = None  # (utime, d) of the last valid sample, for d_dot
        self._ball_utime = 0
        self._d_dot = 0.0
        self._anchor = None  # (y, roll, yaw) held by the setpoints
        self._holding = "no twist yet"
        self._last_stamp = None  # the last setpoint tick's ROS time
        self.sent = {"setpoints": 0, "status": 0, "wrench": 0, "ball": 0}
        self.bag = None
        if config.bag:
            from drake_phri.hardware.ros.bag_recorder import BagRecorder

            self.bag = BagRecorder(config.bag)
        self._wrench_to_s = self._wrench_transform()
        self.publisher = rospy.Publisher(topics.command.topic, PoseStamped, queue_size=1)
        self._PoseStamped = PoseStamped
        rospy.Subscriber(topics.wrench.topic, WrenchStamped, self._on_wrench, queue_size=50)
        rospy.Subscriber(topics.ball.topic, PointStamped, self._on_ball, queue_size=10)
        lcm.subscribe(config.command_channel, self._on_command)

    # --- inputs -----------------------------------------------------------------------
    def _record(self, topic: str, msg) -> None:
        if self.bag is not None:
            self.bag.write(topic, msg)

    def _wrench_transform(self):
        """(R, p): the F/T frame's axes and origin in S (tool axes, S's origin)."""
        import rospy

        t = self.buffer.lookup_transform(
            self.topics.pose.tool_frame, self.topics.wrench.frame, rospy.Time(0)).transform
        R = frames.quaternion_matrix([t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w])
        p = np.array([t.translation.x, t.translation.y, t.translation.z])
        return R, p - np.asarray(self.topics.wrench.sensor_offset, dtype=float)

    def wrench_in_s(self, msg) -> np.ndarray:
        """[tx, ty, tz, fx, fy, fz] in S, about S's origin, the load on the sensor."""
        R, p = self._wrench_to_s
        w = msg.wrench
        torque, force = frames.transform_wrench(
            R, p, [w.torque.x, w.torque.y, w.torque.z], [w.force.x, w.force.y, w.force.z])
        return self.topics.wrench.sign * np.concatenate([torque, force])

    def take_wrenches(self) -> List[tuple]:
        """The (utime, wrench in S) received since the last call (or tick_wrench)."""
        with self._lock:
            samples, self._wrenches = self._wrenches, []
        return samples

    def _on_wrench(self, msg) -> None:
        self._record(self.topics.wrench.topic, msg)
        if msg.header.frame_id != self.topics.wrench.frame:
            self.events.emit("wrong_frame", f"wrench in '{msg.header.frame_id}', expected "
                             f"'{self.topics.wrench.frame}': not forwarded", fold=True)
            return
        with self._lock:
            self._wrenches.append((_utime(msg.header.stamp), self.wrench_in_s(msg)))
            self._wrench_time = time.monotonic()

    def _on_ball(self, msg) -> None:
        self._record(self.topics.ball.topic, msg)
        if msg.header.frame_id != self.topics.ball.frame:
            self.events.emit("wrong_frame", f"ball in '{msg.header.frame_id}', expected "
                             f"'{self.topics.ball.frame}': not forwarded", fold=True)
            return
        point = np.array([msg.point.x, msg.point.y, msg.point.z])
        if self.topics.ball.frame != self.topics.pose.base_frame:
            try:
                point = self._in_base(point, self.topics.ball.frame)
            except Exception as err:  # noqa: BLE001 (tf2: the camera's frame not known now)
                self.events.emit("tf_lookup", f"ball: {type(err).__name__}: {err}", fold=True)
                return
        with self._lock:
            self._ball = (_utime(msg.header.stamp), point, time.monotonic())

    def _in_base(self, point: np.ndarray, frame: str) -> np.ndarray:
        import rospy

        t = self.buffer.lookup_transform(self.topics.pose.base_frame, frame, rospy.Time(0))
        r, v = t.transform.rotation, t.transform.translation
        R = frames.quaternion_matrix([r.x, r.y, r.z, r.w])
        return R @ point + np.array([v.x, v.y, v.z])

    def _on_command(self, channel: str, data: bytes) -> None:
        try:
            _, twist = wire.decode_twist_command(data, self.config.max_velocity)
        except wire.WireError as err:
            self.events.emit("bad_command", str(err), fold=True)
            return
        with self._lock:
            self._twist = (time.monotonic(), twist)

    # --- outputs ----------------------------------------------------------------------
    def tick_pose(self, now: float) -> None:
        """A new tf transform base -> tool becomes one LCM status message."""
        import rospy

        try:
            t = self.buffer.lookup_transform(
                self.topics.pose.base_frame, self.topics.pose.tool_frame, rospy.Time(0))
        except Exception as err:  # noqa: BLE001 (tf2: the transform went away)
            self.events.emit("tf_lookup", f"{type(err).__name__}: {err}", fold=True)
            return
        if t.header.stamp == self._pose_stamp:
            return
        self._pose_stamp = t.header.stamp
        r, v = t.transform.rotation, t.transform.translation
        R = frames.quaternion_matrix([r.x, r.y, r.z, r.w])
        position = np.array([v.x, v.y, v.z])
        pose = frames.pose_xzt(position, R)
        with self._lock:
            self._pose = (now, pose, position, R)
        self.lcm.publish(self.config.status_channel,
                         wire.encode_robot_status(_utime(t.header.stamp), pose))
        self.sent["status"] += 1
        if self.bag is not None:
            self._record("/drake_phri/bridge/ee_pose", self._pose_msg(pose, t.header.stamp))

    def tick_wrench(self, now: float) -> None:
        """The mean of the wrenches since the last tick, stamped with the newest."""
        samples = self.take_wrenches()
        if not samples:
            return
        utime = samples[-1][0]
        mean = np.mean([s[1] for s in samples], axis=0)
        self.lcm.publish(self.config.wrench_channel, wire.encode_wrist_wrench(utime, mean))
        self.sent["wrench"] += 1

    def tick_ball(self, now: float) -> None:
        """One ball message per vision period: the newest point, or a dropout."""
        with self._lock:
            ball, pose = self._ball, self._pose
        fresh = (ball is not None and ball[0] != self._ball_sent
                 and now - ball[2] <= self.topics.ball.timeout and pose is not None)
        if not fresh:
            self._ball_utime += 1
            message = wire.encode_ball_measurement(self._ball_utime, [0.0, 0.0, 0.0])
        else:
            utime, point, _ = ball
            self._ball_sent = utime
            d = frames.ball_d(point, pose[2], pose[3], self.config.plank_length)
            if self._ball_last is not None and utime > self._ball_last[0] and math.isfinite(d):
                self._d_dot = (d - self._ball_last[1]) / ((utime - self._ball_last[0]) * 1e-6)
            if math.isfinite(d):
                self._ball_last = (utime, d)
            self._ball_utime = utime
            message = wire.encode_ball_measurement(utime, [d, self._d_dot, 1.0])
        self.lcm.publish(self.config.ball_channel, message)
        self.sent["ball"] += 1

    def hold_reason(self, now: float) -> str:
        """Why no setpoint may go out now ("" = none)."""
        with self._lock:
            twist, pose, wrench_time = self._twist, self._pose, self._wrench_time
        if self.stopping.is_set():
            return "stopping"
        if not self.master_ok:
            return "ROS master lost"
        if pose is None or now - pose[0] > self.config.status_timeout:
            return "pose stale (no new tf transform)"
        if not np.all(np.isfinite(pose[1])):
            return "pose not finite"
        if now - wrench_time > self.config.status_timeout:
            return "wrench stale (no wrench in its frame)"
        if twist is None or now - twist[0] > self.config.command_timeout:
            return "no fresh twist from run-hardware"
        return ""

    def tick_setpoint(self, now: float) -> None:
        """The next setpoint, stamped now; it moves by the twist over the time since the
        last stamp, so its velocity between stamps never exceeds xi."""
        import rospy

        stamp = rospy.Time.now()
        last, self._last_stamp = self._last_stamp, stamp
        dt = (stamp - last).to_sec() if last is not None else 1.0 / self.topics.command.rate
        reason = self.hold_reason(now)
        if reason:
            if not self._holding:
                self.events.emit("holding", f"no setpoints: {reason}; the controller holds "
                                 "its last setpoint")
            self._holding = reason
            self.stream.reset()
            return
        with self._lock:
            twist, pose = self._twist[1], self._pose
        anchoring = self.stream.setpoint is None
        if anchoring:  # (re-)anchor: hold y, roll, yaw as measured
            roll, _, yaw = frames.matrix_rpy(pose[3])
            self._anchor = (float(pose[2][1]), roll, yaw)
        setpoint = self.stream.step(twist, pose[1], dt)
        if setpoint is None:
            self.events.emit("lead_exceeded", "the measured pose left the setpoint's bound "
                             "faster than xi: no setpoint, re-anchoring", fold=True)
            return
        if self._holding:
            self.events.emit("streaming", f"setpoints resume from the measured pose (after: "
                             f"{self._holding})")
            self._holding = ""
        msg = self._pose_msg(setpoint, stamp, self._anchor)
        msg.header.frame_id = self.topics.command.frame
        self.publisher.publish(msg)
        self.sent["setpoints"] += 1
        self._record(self.topics.command.topic, msg)
        if anchoring:  # a stream starts (again) here, at the measured pose: the bag says so
            self._record(REANCHOR_TOPIC, msg)

    def _pose_msg(self, pose, stamp, anchor=None):
        y, roll, yaw = anchor if anchor is not None else (0.0, 0.0, 0.0)
        position, q = frames.setpoint_pose(pose, y, roll, yaw)
        msg = self._PoseStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = self.topics.pose.base_frame
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = position
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = q
        return msg

    # --- the loops ----------------------------------------------------------------------
    def watch_master(self) -> None:
        while not self.stopping.wait(MASTER_CHECK_PERIOD):
            ok = master_answers(self.config.master_uri)
            if ok != self.master_ok:
                self.events.emit("master_back" if ok else "master_lost",
                                 f"ROS master at {self.config.master_uri} "
                                 f"{'answers again' if ok else 'does not answer'}")
            self.master_ok = ok

    def serve_lcm(self) -> None:
        while not self.stopping.is_set():
            self.lcm.handle_timeout(50)

    def run(self) -> None:
        """Until stop(): the periodic ticks, each at its own rate."""
        for target in (self.watch_master, self.serve_lcm):
            threading.Thread(target=target, daemon=True).start()
        periods = {
            self.tick_pose: 1.0 / self.topics.pose.rate,
            self.tick_wrench: 1.0 / self.config.status_rate,
            self.tick_ball: self.config.ball_period,
            self.tick_setpoint: 1.0 / self.topics.command.rate,
        }
        start = time.monotonic()
        due = {tick: start for tick in periods}
        while not self.stopping.is_set():
            if self.config.parent_pid and os.getppid() != self.config.parent_pid:
                self.events.emit("parent_exited", "run-hardware is gone: stopping")
                break
            now = time.monotonic()
            for tick, period in periods.items():
                if now >= due[tick]:
                    tick(now)
                    due[tick] += period
                    if due[tick] <= now:  # more than a period late: skip, never catch up
                        due[tick] = now + period
            self.events.flush()
            self.stopping.wait(max(0.0, min(due.values()) - time.monotonic()))
        self.stop()

    def stop(self) -> None:
        """Publishes nothing more (the controller holds); closes the bag."""
        self.stopping.set()
        self.events.flush(final=True)
        if self.bag is not None:
            self.bag.close()


def _utime(stamp) -> int:
    """A ROS stamp in us (the LCM protocol's timestamps; negative stays negative)."""
    return int(stamp.secs) * 1_000_000 + int(stamp.nsecs) // 1000
