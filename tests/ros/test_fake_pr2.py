"""`drake-phri emulate-pr2` as a real process on a real rosmaster, seen by a real rospy
node in this process: the stock PR2's topics, types, frames and service, the JT
controller's response to a setpoint, a fault injected and cleared, and its exits."""

from __future__ import annotations

import copy
import os
import re
import signal
import subprocess
import sys
import threading
from collections import deque

import numpy as np
import pytest
from ros_rig import REPO, free_port, python_module, ros_env, topic_types, wait_for

from drake_phri.hardware.fake_pr2_ros import FAULT_TOPIC, FT_TO_TOOL_QUATERNION
from drake_phri.hardware.hardware_station import load_hardware_scenario
from drake_phri.hardware.ros import frames
from drake_phri.hardware.ros.pr2_msgs import list_controllers_type
from drake_phri.hardware.ros.topic_map import load_topic_map

TOPICS = load_topic_map(str(REPO / "diagrams" / "pr2_topics.yaml"))
SCENARIO = load_hardware_scenario(REPO / "diagrams" / "hardware_pr2_ros.yaml")
BASE, TOOL = TOPICS.pose.base_frame, TOPICS.pose.tool_frame
FT = TOPICS.wrench.frame
READY = "emulate-pr2: ready"


class Output:
    """A pipe's lines, read as they come (so the process never blocks on a full pipe)."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.append(line.rstrip("\n"))

    def has(self, text: str) -> bool:
        return any(text in line for line in self.lines)

    def join(self) -> None:
        self._thread.join(timeout=30)


def _end(process: subprocess.Popen, sig: int = signal.SIGTERM) -> int:
    if process.poll() is None:
        os.killpg(process.pid, sig)
    try:
        return process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        return process.wait()


@pytest.fixture(scope="module")
def fake(ros_master, ros_node, tmp_path_factory):
    """One fake PR2 for the module, ready, with this node's tf buffer and wrench log."""
    import tf2_ros
    from geometry_msgs.msg import PointStamped, WrenchStamped

    env = ros_env(ros_master.uri, tmp_path_factory.mktemp("fake_pr2"))
    process = python_module("drake_phri.cli", "emulate-pr2", "--wrench-rate", "200", env=env)
    out, err = Output(process.stdout), Output(process.stderr)
    buffer = tf2_ros.Buffer()
    listener = tf2_ros.TransformListener(buffer)
    wrenches: deque = deque(maxlen=400)
    balls: deque = deque(maxlen=40)
    subs = [
        ros_node.Subscriber(TOPICS.wrench.topic, WrenchStamped, wrenches.append, queue_size=50),
        ros_node.Subscriber(TOPICS.ball.topic, PointStamped, balls.append, queue_size=10),
    ]
    try:
        ready = wait_for(lambda: out.has(READY) or process.poll() is not None, 120.0)
        assert ready and out.has(READY), f"exit {process.poll()}: {err.lines[-5:]}"
        yield {
            "process": process,
            "out": out,
            "err": err,
            "tf": buffer,
            "wrenches": wrenches,
            "balls": balls,
            "uri": ros_master.uri,
            "rospy": ros_node,
        }
    finally:
        for sub in subs:
            sub.unregister()
        listener.unregister()
        _end(process, signal.SIGKILL)


def _tool_pose(fake):
    """(position, rotation, stamp) of the tool frame in base_link, the latest tf."""
    t = fake["tf"].lookup_transform(BASE, TOOL, fake["rospy"].Time(0))
    p, q = t.transform.translation, t.transform.rotation
    R = frames.quaternion_matrix((q.x, q.y, q.z, q.w))
    return np.array([p.x, p.y, p.z]), R, t.header.stamp.to_sec()


def _publisher(fake, topic: str, msg_type):
    pub = fake["rospy"].Publisher(topic, msg_type, queue_size=10)
    assert wait_for(lambda: pub.get_num_connections() > 0, 20.0), f"nobody subscribes {topic}"
    return pub


def test_every_topic_and_the_service_are_there_with_their_types(fake):
    expected = {
        "/tf": "tf2_msgs/TFMessage",
        "/tf_static": "tf2_msgs/TFMessage",
        TOPICS.wrench.topic: "geometry_msgs/WrenchStamped",
        TOPICS.ball.topic: "geometry_msgs/PointStamped",
        TOPICS.command.topic: "geometry_msgs/PoseStamped",
        FAULT_TOPIC: "std_msgs/String",
    }
    types = topic_types(fake["uri"])
    assert {topic: types.get(topic) for topic in expected} == expected
    import rosgraph

    _, _, services = rosgraph.Master("/test_fake_pr2").getSystemState()
    assert TOPICS.controller.list_service in {name for name, _ in services}


def test_list_controllers_says_l_cart_runs(fake):
    rospy = fake["rospy"]
    rospy.wait_for_service(TOPICS.controller.list_service, timeout=20.0)
    answer = rospy.ServiceProxy(TOPICS.controller.list_service, list_controllers_type())()
    assert dict(zip(answer.controllers, answer.state, strict=True)) == {
        "l_arm_controller": "stopped",
        "r_arm_controller": "running",
        "l_cart": "running",
    }


def test_the_tool_frame_is_in_tf_and_updates(fake):
    buffer, rospy = fake["tf"], fake["rospy"]
    assert wait_for(lambda: buffer.can_transform(BASE, TOOL, rospy.Time(0)), 20.0)
    position, R, stamp = _tool_pose(fake)
    assert wait_for(lambda: _tool_pose(fake)[2] > stamp, 10.0)
    # The simulated arm's tool frame: its start pose, level, y and yaw held.
    assert position[0] == pytest.approx(0.82, abs=0.02)
    assert position[2] == pytest.approx(0.94, abs=0.03)
    assert abs(frames.matrix_rpy(R)[1]) < 0.05


def test_the_static_ft_transform_is_the_labs(fake):
    buffer, rospy = fake["tf"], fake["rospy"]
    assert wait_for(lambda: buffer.can_transform(FT, TOOL, rospy.Time(0)), 20.0)
    t = buffer.lookup_transform(FT, TOOL, rospy.Time(0)).transform  # tf_echo FT -> tool
    p, q = t.translation, t.rotation
    np.testing.assert_allclose([p.x, p.y, p.z], [0.0, 0.0, -0.180], atol=1e-6)
    lab = np.asarray(FT_TO_TOOL_QUATERNION) / np.linalg.norm(FT_TO_TOOL_QUATERNION)
    np.testing.assert_allclose([q.x, q.y, q.z, q.w], lab, atol=1e-6)
    # The F/T link's origin in the tool frame: 0.18 m behind it along x (S's origin).
    R = frames.quaternion_matrix((q.x, q.y, q.z, q.w))
    np.testing.assert_allclose(-R.T @ [p.x, p.y, p.z], [-0.18, 0.0, 0.0], atol=2e-3)


def _station_rest_wrench() -> np.ndarray:
    """The simulated station's own wrist_wrench (S) at its start pose, held still."""
    from pydrake.systems.analysis import Simulator

    from drake_phri.station.sim_station import make_sim_station

    scenario = copy.deepcopy(SCENARIO)
    scenario.hardware = False
    station = make_sim_station(scenario)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.GetInputPort("ee_velocity_command").FixValue(context, np.zeros(3))
    simulator.AdvanceTo(scenario.plant_config.time_step)  # one plant step: its reaction
    return station.GetOutputPort("wrist_wrench").Eval(context).copy()


def test_the_wrench_in_the_ft_link_is_the_plank_on_the_sensor(fake):
    wrenches, buffer, rospy = fake["wrenches"], fake["tf"], fake["rospy"]
    assert wait_for(lambda: len(wrenches) >= 40, 20.0)
    assert wait_for(lambda: buffer.can_transform(FT, TOOL, rospy.Time(0)), 20.0)
    msgs = list(wrenches)[-40:]
    assert {m.header.frame_id for m in msgs} == {FT}
    stamps = [m.header.stamp.to_sec() for m in msgs]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    # Back into S with the robot's own tf: S has the tool frame's axes, its origin at
    # the topic map's sensor_offset in the tool frame.
    t = buffer.lookup_transform(FT, TOOL, rospy.Time(0)).transform
    R_FS = frames.quaternion_matrix((t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w))
    p_FS = [t.translation.x, t.translation.y, t.translation.z] + R_FS @ np.asarray(
        TOPICS.wrench.sensor_offset
    )
    in_S = []
    for m in msgs:
        force = [m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
        torque = [m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z]
        torque_S, force_S = frames.transform_wrench(R_FS.T, -R_FS.T @ p_FS, torque, force)
        in_S.append(np.concatenate([torque_S, force_S]))
    wrench = np.mean(in_S, axis=0)
    rest = _station_rest_wrench()
    assert wrench[5] < 0 and rest[5] < 0  # the weight pulls the sensor down
    assert np.linalg.norm(wrench[3:5]) < 1.5  # level: no force along S's x or y
    assert np.linalg.norm(wrench[3:]) == pytest.approx(np.linalg.norm(rest[3:]), abs=3.0)
    assert wrench[1] > 0  # the load in front of the sensor: ty = m g r > 0


def test_the_ball_is_a_point_on_the_plank_in_base_link(fake):
    balls = fake["balls"]
    assert wait_for(lambda: len(balls) >= 2, 20.0)
    last = balls[-1]
    assert last.header.frame_id == TOPICS.ball.frame
    assert balls[-1].header.stamp > balls[-2].header.stamp
    position, R, _ = _tool_pose(fake)
    point = np.array([last.point.x, last.point.y, last.point.z])
    assert 0.0 <= frames.ball_d(point, position, R, SCENARIO.plank.length) <= 1.0
    # On the plank's axis, its centre a ball's radius above the top face.
    offset = R.T @ (point - position)
    height = SCENARIO.plank.thickness / 2 + SCENARIO.ball.radius
    np.testing.assert_allclose(offset[1:], [0.0, height], atol=0.01)


def test_a_setpoint_above_the_hand_lifts_it(fake):
    from geometry_msgs.msg import PoseStamped

    rospy = fake["rospy"]
    pub = _publisher(fake, TOPICS.command.topic, PoseStamped)
    position, R, _ = _tool_pose(fake)
    q = frames.matrix_quaternion(R)
    setpoint = PoseStamped()
    setpoint.header.frame_id = TOPICS.command.frame
    setpoint.pose.position.x, setpoint.pose.position.y = position[0], position[1]
    setpoint.pose.position.z = position[2] + 0.02
    o = setpoint.pose.orientation
    o.x, o.y, o.z, o.w = q

    def lifted() -> bool:  # streamed, as the bridge does
        setpoint.header.stamp = rospy.Time.now()
        pub.publish(setpoint)
        return _tool_pose(fake)[0][2] >= position[2] + 0.004

    # The spring: the hand settles the load's sag (the plank's weight / 800 N/m, 1.4 cm)
    # below its setpoint, and the measured pose already sits that far below the held
    # one, so a setpoint 2 cm above the measured pose lifts the hand by about 0.6 cm.
    assert wait_for(lifted, 20.0)
    assert _tool_pose(fake)[0][2] < setpoint.pose.position.z
    pub.unregister()


def test_a_fault_changes_what_is_published_and_clear_restores_it(fake):
    from std_msgs.msg import String

    wrenches = fake["wrenches"]
    pub = _publisher(fake, FAULT_TOPIC, String)

    def frame_is(frame_id: str, fault: str) -> bool:
        pub.publish(String(data=fault))  # repeated until it shows: each is harmless
        return bool(wrenches) and wrenches[-1].header.frame_id == frame_id

    assert wait_for(lambda: frame_is("l_gripper_palm_link", "wrong_wrench_frame"), 20.0)
    assert wait_for(lambda: fake["out"].has("fault wrong_wrench_frame on"), 10.0)
    assert wait_for(lambda: frame_is(FT, "clear"), 20.0)
    assert wait_for(lambda: fake["out"].has("faults cleared (were: wrong_wrench_frame)"), 10.0)
    pub.unregister()


def test_sigterm_ends_it_with_exit_0_and_a_closing_line(fake):
    process, out = fake["process"], fake["out"]
    assert process.poll() is None
    assert _end(process) == 0
    out.join()
    closing = [line for line in out.lines if line.startswith("emulate-pr2: stopped at t = ")]
    assert len(closing) == 1, out.lines
    assert re.search(r"setpoints: \d+ accepted, \d+ ignored$", closing[0]), closing


@pytest.mark.parametrize("case", ["option", "master", "topic_map"])
def test_a_bad_start_is_one_line_and_exit_2(case, tmp_path):
    uri = f"http://127.0.0.1:{free_port()}/"  # nothing answers there
    args, named = ["--duration", "5"], uri
    if case == "option":
        args, named = ["--wrench-rate", "0"], "--wrench-rate"
    elif case == "topic_map":
        bad = tmp_path / "topics.yaml"
        bad.write_text("command:\n  rate: 10.0\n")
        args, named = ["--topic-map", str(bad)], "command.rate"
    run = subprocess.run(
        [sys.executable, "-m", "drake_phri.cli", "emulate-pr2", *args],
        cwd=REPO,
        env=ros_env(uri, tmp_path),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], lines
    assert run.stdout == ""
