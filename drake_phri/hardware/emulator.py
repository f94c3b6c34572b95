"""`drake-phri emulate-robot`: the simulated station behind the LCM protocol, in real time.

Like Drake's iiwa simulation standing in for the real arm: the robot side of
docs/hardware_protocol.md, so that `drake-phri run-hardware` (or a train run on the
hardware scenario) can be exercised without the PR2.

    LCM command -> PhriCommandReceiver (validation, watchdog) -> sim station
    sim station -> PhriStatusSender -> LCM status (status_rate), wrench (status_rate),
                                       ball (one message per vision sample)

The simulated station is built from the same scenario with `hardware` off (the human
partner and the vision as the scenario sets them); its `sim_goal` input, where it has
one, gets the scenario's goal schedule counted from the first command received
(GoalFromStart: the runner's t = 0), so the partner and the runner step together.
"""

from __future__ import annotations

import argparse
import copy
import math
import signal
import sys
from collections.abc import Callable

from drake import lcmt_force_torque, lcmt_robot_state
from pydrake.lcm import DrakeLcm, DrakeLcmInterface
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.lcm import (
    LcmInterfaceSystem,
    LcmPublisherSystem,
    LcmSubscriberSystem,
    PySerializer,
)

from drake_phri.hardware.command_receiver import COMMAND_RECEIVED, PhriCommandReceiver
from drake_phri.hardware.goal_from_start import STARTED, GoalFromStart
from drake_phri.hardware.hardware_station import (
    add_scenario_argument,
    bus_open_error,
    load_hardware_scenario,
    validate_lcm_config,
)
from drake_phri.hardware.lcm_messages import STATUS_MESSAGES
from drake_phri.hardware.lcm_raw import RawLcmHistorySerializer
from drake_phri.hardware.status_sender import PhriStatusSender
from drake_phri.station.scenario import Scenario, ScenarioError
from drake_phri.systems import ports
from drake_phri.systems.configs import role_name

STATION_NAME = "sim_station"
COMMAND_RECEIVER_NAME = "command_receiver"


def _default_station(scenario: Scenario) -> Diagram:
    from drake_phri.station.sim_station import make_sim_station

    return make_sim_station(scenario)


def ball_publish_offset(scenario: Scenario, step: float = 1e-3) -> float:
    """Publish time of the ball message within a vision period: just after the vision
    samples (at k period - latency), so each message carries a fresh sample."""
    period = scenario.vision.period
    return (period - scenario.vision.latency + step) % period


def make_robot_emulator(
    scenario: Scenario,
    lcm: DrakeLcmInterface,
    make_station: Callable[[Scenario], Diagram] = _default_station,
) -> Diagram:
    """The emulator Diagram: the sim station with the robot side of the LCM protocol."""
    config = scenario.lcm
    validate_lcm_config(config)
    sim_scenario = copy.deepcopy(scenario)
    sim_scenario.hardware = False
    builder = DiagramBuilder()
    station = builder.AddNamedSystem(STATION_NAME, make_station(sim_scenario))
    interface = builder.AddNamedSystem("lcm", LcmInterfaceSystem(lcm))

    subscriber = builder.AddNamedSystem(
        "command_subscriber",
        LcmSubscriberSystem(config.command_channel, RawLcmHistorySerializer(), interface),
    )
    receiver = builder.AddNamedSystem(
        COMMAND_RECEIVER_NAME,
        PhriCommandReceiver(
            scenario.command_limits.max_velocity,
            config.command_timeout,
            period=0.5 / config.command_rate,
        ),
    )
    builder.Connect(subscriber.get_output_port(), receiver.GetInputPort("command_bytes"))
    command = ports.EE_VELOCITY_COMMAND
    builder.Connect(receiver.GetOutputPort(command), station.GetInputPort(command))

    sender = builder.AddNamedSystem("status_sender", PhriStatusSender())
    for port in ports.STATION_OUTPUTS:
        builder.Connect(station.GetOutputPort(port), sender.GetInputPort(port))
    status_period = 1.0 / config.status_rate
    status, wrench, ball = STATUS_MESSAGES  # the sender's output ports
    for port, channel, lcm_type, period, offset in (
        (status, config.status_channel, lcmt_robot_state, status_period, 0.0),
        (wrench, config.wrench_channel, lcmt_force_torque, status_period, 0.0),
        (
            ball,
            config.ball_channel,
            lcmt_robot_state,
            scenario.vision.period,
            ball_publish_offset(scenario),
        ),
    ):
        publisher = builder.AddNamedSystem(
            f"{port}_publisher",
            LcmPublisherSystem(channel, PySerializer(lcm_type), interface, period, offset),
        )
        builder.Connect(sender.GetOutputPort(port), publisher.get_input_port())

    if station.HasInputPort(ports.SIM_GOAL):  # the partner's goal, from the run's start
        goal = builder.AddNamedSystem("goal", GoalFromStart(scenario.goal_steps))
        builder.Connect(receiver.GetOutputPort(COMMAND_RECEIVED), goal.GetInputPort(STARTED))
        builder.Connect(goal.get_output_port(), station.GetInputPort(ports.SIM_GOAL))
    diagram = builder.Build()
    diagram.set_name("robot_emulator")
    return diagram


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_argument(parser)
    parser.add_argument(
        "--duration", type=float, default=float("inf"), help="seconds to run (default: forever)"
    )
    parser.add_argument(
        "--lcm-url",
        default=None,
        help="override the scenario's lcm.url (udpm://GROUP:PORT?ttl=N or memq://)",
    )
    parser.add_argument(
        "--realtime-rate", type=float, default=1.0, help="target realtime rate (1 = real time)"
    )


def _stop_on_sigterm() -> None:
    def handler(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def main(args: argparse.Namespace) -> int:
    try:
        scenario = load_hardware_scenario(args.scenario, args.lcm_url)
    except ScenarioError as err:
        print(f"drake-phri emulate-robot: {err}", file=sys.stderr)
        return 2
    if not args.duration > 0 or not (math.isfinite(args.realtime_rate) and args.realtime_rate > 0):
        print(
            "drake-phri emulate-robot: --duration must be > 0 s (inf: forever) and "
            f"--realtime-rate a finite number > 0, got {args.duration} and {args.realtime_rate}",
            file=sys.stderr,
        )
        return 2
    try:
        lcm = DrakeLcm(scenario.lcm.url)
    except RuntimeError as err:
        print(f"drake-phri emulate-robot: {bus_open_error(scenario.lcm.url, err)}",
              file=sys.stderr)
        return 2
    diagram = make_robot_emulator(scenario, lcm)
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(args.realtime_rate)
    _stop_on_sigterm()
    print(
        f"emulate-robot: simulating '{scenario.name}' (human: {role_name(scenario.human.role)}) on "
        f"{scenario.lcm.url}; status on {scenario.lcm.status_channel}, commands on "
        f"{scenario.lcm.command_channel}",
        flush=True,
    )
    try:
        simulator.Initialize()
        simulator.AdvanceTo(min(args.duration, 1e9))
    except KeyboardInterrupt:
        pass
    t = simulator.get_context().get_time()
    rate = simulator.get_actual_realtime_rate()
    print(f"emulate-robot: stopped at t = {t:.2f} s (realtime rate {rate:.2f})", flush=True)
    return 0
