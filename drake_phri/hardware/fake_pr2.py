"""`drake-phri emulate-pr2`: the simulated station behind the stock PR2's own ROS 1 graph.

The ROS twin of `emulate-robot`: a dry run of `drake-phri run-hardware` with the ROS
transport (its bridge talks to this as to a real PR2), in real time, ROS time = wall time.

    command.topic (PoseStamped) -> SetpointReceiver -> JtCartesianResponse -> sim station
    sim station -> FakePr2Publisher -> /tf (100 Hz), /tf_static, wrench (--wrench-rate),
                                       ball (one point per vision sample)

The JT Cartesian controller's compliant response (jt_response.py) turns the pose
setpoints into the station's velocity command; the ROS I/O and the faults are in
fake_pr2_ros.py. The station is built from the scenario with `hardware` off (the human
partner and the vision as the scenario sets them), as emulate-robot's; the partner's goal
schedule counts from the first setpoint (GoalFromStart: the runner's t = 0).
"""

from __future__ import annotations

import argparse
import copy
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, EventStatus, LeafSystem

from drake_phri.hardware.emulator import STATION_NAME, ball_publish_offset
from drake_phri.hardware.fake_pr2_ros import (
    FAULT_KINDS,
    FAULT_TOPIC,
    NODE_NAME,
    FakePr2Ros,
    Faults,
    SetpointHolder,
    master_problem,
    sensor_to_ft,
)
from drake_phri.hardware.goal_from_start import STARTED, GoalFromStart
from drake_phri.hardware.hardware_station import load_hardware_scenario
from drake_phri.hardware.jt_response import PERIOD, SETPOINT, JtCartesianResponse
from drake_phri.hardware.ros import frames
from drake_phri.hardware.ros.rosenv import RosUnavailable, ensure_rospy
from drake_phri.hardware.ros.topic_map import TopicMap, TopicMapError, load_topic_map
from drake_phri.station import models
from drake_phri.station.scenario import Scenario, ScenarioError, resolve_scenario_path
from drake_phri.station.scenario_schema import Ros1Transport
from drake_phri.systems import ports
from drake_phri.systems.configs import role_name

DEFAULT_SCENARIO = "diagrams/hardware_pr2_ros.yaml"
DEFAULT_TOPIC_MAP = "diagrams/pr2_topics.yaml"
TF_RATE = 100.0  # Hz
WRENCH_RATE = 1000.0  # Hz, the wg06 driver's
JT_NAME = "jt_cartesian"


def _default_station(scenario: Scenario) -> Diagram:
    from drake_phri.station.sim_station import make_sim_station

    return make_sim_station(scenario)


class SetpointReceiver(LeafSystem):
    """Samples the ROS side's latest setpoint every `period` s.

    Output ports:
      setpoint (4): [x (m), z (m), theta (rad), flag] in base_link; flag 1 once a
        setpoint has arrived (JtCartesianResponse's input).
      started (1): the flag alone (GoalFromStart's input: the run has started).
    """

    def __init__(self, holder: SetpointHolder, period: float = PERIOD) -> None:
        super().__init__()
        self._holder = holder
        state = self.DeclareDiscreteState(4)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self.DeclareStateOutputPort(SETPOINT, state)
        self.DeclareVectorOutputPort(
            STARTED,
            1,
            lambda context, out: out.SetAtIndex(0, context.get_discrete_state(0)[3]),
            {self.xd_ticket()},
        )

    def _sample(self, context: Context, state) -> None:
        state.set_value(0, self._holder.latest())


class FakePr2Publisher(LeafSystem):
    """Publishes the station's measurements on the PR2's topics (a FakePr2Ros).

    Input ports:
      sim_body_poses (abstract, list of RigidTransform): the plant's body poses in world
        (= base_link): the tool frame's full pose (y, roll and yaw as the arm has them).
      wrist_wrench (6): [tx, ty, tz (N m), fx, fy, fz (N)], the load on the sensor in S.
      ball_measurement (3): [d, d_dot, valid], the vision's last sample.
    Events: tf every 1/TF_RATE s, the wrench every 1/wrench_rate s, the ball point once
    per vision sample (at emulator.ball_publish_offset; none on a dropout).
    """

    def __init__(
        self,
        ros,
        scenario: Scenario,
        topics: TopicMap,
        tool: tuple[int, RigidTransform],
        wrench_rate: float = WRENCH_RATE,
    ) -> None:
        super().__init__()
        self._ros, self._tool = ros, tool
        self._R_FS, self._p_FS = sensor_to_ft(topics.wrench.sensor_offset)
        self._wrench_key, self._wrench_F = b"", (np.zeros(3), np.zeros(3))
        self._length = scenario.plank.length
        self._height = scenario.plank.thickness / 2 + scenario.ball.radius
        self._vision = scenario.vision
        self._pose = self.DeclareAbstractInputPort(
            ports.SIM_BODY_POSES, AbstractValue.Make([RigidTransform()])
        )
        self._wrench = self.DeclareVectorInputPort(ports.WRIST_WRENCH, 6)
        self._ball = self.DeclareVectorInputPort(ports.BALL_MEASUREMENT, 3)
        self.DeclarePeriodicPublishEvent(1.0 / TF_RATE, 0.0, self._publish_tf)
        self.DeclarePeriodicPublishEvent(1.0 / wrench_rate, 0.0, self._publish_wrench)
        self.DeclarePeriodicPublishEvent(
            scenario.vision.period, ball_publish_offset(scenario), self._publish_ball
        )

    def tool_pose(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """(position (m), rotation matrix) of the tool frame in base_link."""
        index, X_BT = self._tool
        X = self._pose.Eval(context)[index] @ X_BT
        return X.translation(), X.rotation().matrix()

    def _publish_tf(self, context: Context) -> None:
        position, R = self.tool_pose(context)
        self._ros.publish_tf(position, frames.matrix_quaternion(R))

    def _publish_wrench(self, context: Context) -> None:
        w = self._wrench.Eval(context)
        key = w.tobytes()
        if key != self._wrench_key:  # it changes once per plant step: transform it once
            self._wrench_key = key
            self._wrench_F = frames.transform_wrench(self._R_FS, self._p_FS, w[:3], w[3:])
        self._ros.publish_wrench(*self._wrench_F)

    def _publish_ball(self, context: Context) -> None:
        d, _, valid = self._ball.Eval(context)
        if valid != 1.0:
            return  # a dropout: a real tracker publishes nothing
        position, R = self.tool_pose(context)
        point = frames.ball_point(d, position, R, self._length, self._height)
        age = (context.get_time() + self._vision.latency) % self._vision.period
        self._ros.publish_ball(point, age)


def _tool_of(station: Diagram) -> tuple[int, RigidTransform]:
    """The tool frame's body index and its pose in that body (the station's plant)."""
    if not (station.HasOutputPort(ports.SIM_BODY_POSES) and station.HasSubsystemNamed("plant")):
        raise ValueError(f"the fake PR2 needs a station with {ports.SIM_BODY_POSES} and a plant")
    frame = station.GetSubsystemByName("plant").GetFrameByName(models.TOOL_FRAME)
    return int(frame.body().index()), frame.GetFixedPoseInBodyFrame()


def make_fake_pr2(
    scenario: Scenario,
    topics: TopicMap,
    ros,
    holder: SetpointHolder,
    wrench_rate: float = WRENCH_RATE,
    make_station: Callable[[Scenario], Diagram] = _default_station,
) -> Diagram:
    """The fake PR2 Diagram: the sim station under JtCartesianResponse, fed by `holder`
    (setpoints) and published through `ros` (a FakePr2Ros, or anything with its
    publish_tf, publish_wrench and publish_ball)."""
    sim_scenario = copy.deepcopy(scenario)
    sim_scenario.hardware = False
    builder = DiagramBuilder()
    station = builder.AddNamedSystem(STATION_NAME, make_station(sim_scenario))
    receiver = builder.AddNamedSystem("setpoint_receiver", SetpointReceiver(holder))
    jt = builder.AddNamedSystem(
        JT_NAME, JtCartesianResponse(max_velocity=scenario.command_limits.max_velocity)
    )
    builder.Connect(receiver.GetOutputPort(SETPOINT), jt.GetInputPort(SETPOINT))
    for name in (ports.EE_POSE, ports.WRIST_WRENCH):
        builder.Connect(station.GetOutputPort(name), jt.GetInputPort(name))
    command = ports.EE_VELOCITY_COMMAND
    builder.Connect(jt.GetOutputPort(command), station.GetInputPort(command))

    publisher = builder.AddNamedSystem(
        "ros_publisher", FakePr2Publisher(ros, scenario, topics, _tool_of(station), wrench_rate)
    )
    for name in (ports.SIM_BODY_POSES, ports.WRIST_WRENCH, ports.BALL_MEASUREMENT):
        builder.Connect(station.GetOutputPort(name), publisher.GetInputPort(name))
    if station.HasInputPort(ports.SIM_GOAL):  # the partner's goal, from the first setpoint
        goal = builder.AddNamedSystem("goal", GoalFromStart(scenario.goal_steps))
        builder.Connect(receiver.GetOutputPort(STARTED), goal.GetInputPort(STARTED))
        builder.Connect(goal.get_output_port(), station.GetInputPort(ports.SIM_GOAL))
    diagram = builder.Build()
    diagram.set_name("fake_pr2")
    return diagram


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        type=Path,
        default=Path(DEFAULT_SCENARIO),
        help="hardware scenario YAML: a path, or a name in diagrams/",
    )
    parser.add_argument(
        "--topic-map",
        default=None,
        help="ROS topic map YAML (default: the scenario's transport.topic_map where it is "
        f"a Ros1Transport, else {DEFAULT_TOPIC_MAP})",
    )
    parser.add_argument(
        "--duration", type=float, default=float("inf"), help="seconds to run (default: forever)"
    )
    parser.add_argument(
        "--wrench-rate",
        type=float,
        default=WRENCH_RATE,
        help="Hz of the wrench topic, in (0, 1000]",
    )
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND",
        help=f"a fault active from the start (repeatable; also on {FAULT_TOPIC}): "
        + ", ".join(FAULT_KINDS),
    )
    parser.add_argument(
        "--realtime-rate", type=float, default=1.0, help="target realtime rate (1 = real time)"
    )


def _options_problem(args: argparse.Namespace) -> str | None:
    if not args.duration > 0:
        return f"--duration must be > 0 s (inf: forever), got {args.duration}"
    if not (math.isfinite(args.realtime_rate) and args.realtime_rate > 0):
        return f"--realtime-rate must be a finite number > 0, got {args.realtime_rate}"
    if not 0 < args.wrench_rate <= WRENCH_RATE:
        return f"--wrench-rate must be in (0, {WRENCH_RATE:g}] Hz, got {args.wrench_rate}"
    for kind in args.fault:
        if kind not in FAULT_KINDS:
            return f"--fault '{kind}': unknown kind (valid: {', '.join(FAULT_KINDS)})"
    return None


def stop_flag() -> threading.Event:
    """An event set by SIGINT or SIGTERM (the simulation's monitor ends the run)."""
    flag = threading.Event()

    def handler(signum, frame):
        flag.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return flag


def print_error(text: str) -> int:
    print(f"drake-phri emulate-pr2: {text}", file=sys.stderr, flush=True)
    return 2


def _load(args: argparse.Namespace) -> tuple[Scenario, TopicMap]:
    """The scenario and the topic map; raises ScenarioError or TopicMapError."""
    scenario = load_hardware_scenario(args.scenario)
    path = args.topic_map
    if path is None:
        transport = scenario.transport
        path = transport.topic_map if isinstance(transport, Ros1Transport) else DEFAULT_TOPIC_MAP
    return scenario, load_topic_map(str(resolve_scenario_path(path)))


def _missing(topics: TopicMap) -> list[str]:
    """What the master does not list yet of this node's topics and service."""
    import rosgraph
    import rospy

    published, subscribed, services = rosgraph.Master(rospy.get_name()).getSystemState()
    node = rospy.get_name()

    def mine(entries) -> set[str]:
        return {name for name, nodes in entries if node in nodes}

    wanted = [
        (published, ("/tf", "/tf_static", topics.wrench.topic, topics.ball.topic)),
        (subscribed, (topics.command.topic, FAULT_TOPIC)),
        (services, (topics.controller.list_service,)),
    ]
    return [name for entries, names in wanted for name in names if name not in mine(entries)]


def _wait_advertised(topics: TopicMap, timeout: float = 10.0) -> list[str]:
    deadline = time.monotonic() + timeout
    while (missing := _missing(topics)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return missing


def _ready_line(scenario: Scenario, topics: TopicMap, uri: str, args, faults: Faults) -> str:
    return (
        f"emulate-pr2: ready on {uri}: simulating '{scenario.name}' (human: "
        f"{role_name(scenario.human.role)}); setpoints on {topics.command.topic}, tf "
        f"{topics.pose.base_frame} -> {topics.pose.tool_frame}, wrench on "
        f"{topics.wrench.topic} at {args.wrench_rate:g} Hz, ball on {topics.ball.topic}, "
        f"{topics.controller.list_service}; faults: {', '.join(faults.names()) or 'none'} "
        f"(change them on {FAULT_TOPIC})"
    )


def main(args: argparse.Namespace) -> int:
    problem = _options_problem(args)
    if problem:
        return print_error(problem)
    try:
        scenario, topics = _load(args)
        ensure_rospy()
    except (ScenarioError, TopicMapError, RosUnavailable) as err:
        return print_error(str(err))
    import rosgraph
    import rospy

    uri = rosgraph.get_master_uri()
    problem = master_problem(uri)
    if problem:
        return print_error(problem)
    stop = stop_flag()
    rospy.init_node(NODE_NAME, disable_signals=True)
    faults = Faults(args.fault, time.time())
    holder = SetpointHolder()
    ros = FakePr2Ros(topics, faults, holder)
    simulator = Simulator(make_fake_pr2(scenario, topics, ros, holder, args.wrench_rate))
    simulator.set_target_realtime_rate(args.realtime_rate)
    simulator.set_monitor(
        lambda context: (
            EventStatus.ReachedTermination(None, "signal")
            if stop.is_set()
            else EventStatus.DidNothing()
        )
    )
    simulator.Initialize()
    missing = _wait_advertised(topics)
    if missing:
        ros.close("not advertised")
        return print_error(f"the master at {uri} does not list {', '.join(missing)}")
    print(_ready_line(scenario, topics, uri, args, faults), flush=True)
    simulator.AdvanceTo(min(args.duration, 1e9))
    t = simulator.get_context().get_time()
    rate = simulator.get_actual_realtime_rate()
    ignored = sum(holder.ignored.values())
    print(
        f"emulate-pr2: stopped at t = {t:.2f} s (realtime rate {rate:.2f}); setpoints: "
        f"{holder.accepted} accepted, {ignored} ignored",
        flush=True,
    )
    ros.close("emulate-pr2 stopped")
    return 0
