"""The hardware station: the PR2 behind LCM, with the simulated station's port names.

Like Drake's examples/hardware_sim, the same Scenario builds either station; the
policy side connects by port name only. Protocol: docs/hardware_protocol.md.

    ee_velocity_command -> PhriCommandSender -> LcmPublisherSystem (command_rate Hz)
    LCM (RawMessageQueue x3, raw bytes) -> PhriStatusReceiver -> ee_pose, wrist_wrench,
                                                                 ball_measurement, status_age
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from drake import lcmt_robot_state
from pydrake.lcm import DrakeLcm, DrakeLcmInterface
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.lcm import (
    LcmInterfaceSystem,
    LcmPublisherSystem,
    PySerializer,
)

from drake_phri.hardware.command_sender import PhriCommandSender
from drake_phri.hardware.status_receiver import PhriStatusReceiver, RawMessageQueue
from drake_phri.station.scenario import (
    LcmConfig,
    Scenario,
    ScenarioError,
    check_lcm_url,
    load_scenario,
)
from drake_phri.systems import ports

# Ports a hardware station exports (docs/architecture.md's station ports + status_age).
INPUT_PORTS = ports.STATION_INPUTS
OUTPUT_PORTS = (*ports.STATION_OUTPUTS, ports.STATUS_AGE)
RECEIVER_NAME = "status_receiver"
COMMAND_SENDER_NAME = "command_sender"


def load_hardware_scenario(path: str | Path, lcm_url: str | None = None) -> Scenario:
    """load_scenario + an optional lcm.url override + validate_lcm_config (the set-up
    of emulate-robot and run-hardware); raises ScenarioError naming the file and key."""
    scenario = load_scenario(path)
    if lcm_url is not None:
        why = check_lcm_url(lcm_url)
        if why:
            raise ScenarioError(f"--lcm-url: {why}")
        scenario.lcm.url = lcm_url
    validate_lcm_config(scenario.lcm, source=str(path))
    return scenario


def add_scenario_argument(parser: argparse.ArgumentParser) -> None:
    """run-hardware's and emulate-robot's --scenario (both read the same hardware file)."""
    parser.add_argument(
        "--scenario",
        type=Path,
        required=True,
        help="scenario YAML: a path, or a name in the package's diagrams/ (hardware_pr2)",
    )


def bus_open_error(url: str, err: Exception) -> str:
    """The one line that says DrakeLcm(url) could not open the bus (e.g. no multicast
    route, docs/hardware_protocol.md, Bus): run-hardware and emulate-robot exit 2 with it."""
    text = str(err).strip()
    first = text.splitlines()[0] if text else type(err).__name__
    return f"lcm.url '{url}': LCM cannot open the bus ({first})"


def validate_lcm_config(config: LcmConfig, source: str = "scenario") -> None:
    """Checks the `lcm:` keys; raises ScenarioError naming the key."""

    def fail(key: str, why: str) -> None:
        raise ScenarioError(f"{source}: key 'lcm.{key}': {why}")

    why = check_lcm_url(config.url)
    if why:
        fail("url", why)
    channels = [
        config.command_channel,
        config.status_channel,
        config.wrench_channel,
        config.ball_channel,
    ]
    for key, name in zip(("command", "status", "wrench", "ball"), channels, strict=True):
        if not name:
            fail(f"{key}_channel", "must not be empty")
    if len(set(channels)) != len(channels):
        fail("*_channel", f"the four channels must differ, got {channels}")
    if config.command_rate < 100.0:
        fail("command_rate", f"must be >= 100 Hz (protocol), got {config.command_rate}")
    for key in (
        "status_rate",
        "status_timeout",
        "ball_timeout",
        "command_timeout",
        "first_status_timeout",
        "silence_timeout",
    ):
        value = getattr(config, key)
        if not (math.isfinite(value) and value > 0):
            fail(key, f"must be a finite value > 0, got {value}")
    if config.status_timeout < 2.0 / config.status_rate:
        fail(
            "status_timeout",
            f"must cover >= 2 status periods (2/status_rate s), got {config.status_timeout}",
        )


def make_hardware_station(scenario: Scenario, lcm: DrakeLcmInterface | None = None) -> Diagram:
    """Builds the LCM interface Diagram named 'hardware_station'.

    lcm: the bus to use; None = a new DrakeLcm(scenario.lcm.url). The Diagram keeps it
    alive. Ports: input ee_velocity_command (3); outputs ee_pose (3), wrist_wrench (6),
    ball_measurement (3), status_age (1) (see PhriStatusReceiver). Run it in a
    Simulator with set_target_realtime_rate(1.0): context time is the local clock
    for staleness and command timestamps.
    """
    config = scenario.lcm
    validate_lcm_config(config)
    if lcm is None:
        lcm = DrakeLcm(config.url)
    period = 1.0 / config.command_rate
    builder = DiagramBuilder()
    interface = builder.AddNamedSystem("lcm", LcmInterfaceSystem(lcm))

    # Every message the bus delivers is read: a RawMessageQueue per channel, drained by
    # the receiver at each update (an LcmSubscriberSystem keeps the last of each step).
    queues = [
        RawMessageQueue(lcm, channel)
        for channel in (config.status_channel, config.wrench_channel, config.ball_channel)
    ]
    receiver = builder.AddNamedSystem(
        RECEIVER_NAME,
        PhriStatusReceiver(period, config.status_timeout, config.ball_timeout, queues),
    )

    sender = builder.AddNamedSystem(
        COMMAND_SENDER_NAME,
        PhriCommandSender(scenario.command_limits.max_velocity, config.status_timeout),
    )
    publisher = builder.AddNamedSystem(
        "command_publisher",
        LcmPublisherSystem(
            config.command_channel, PySerializer(lcmt_robot_state), interface, period
        ),
    )
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    builder.Connect(receiver.GetOutputPort(ports.STATUS_AGE), sender.GetInputPort(ports.STATUS_AGE))

    builder.ExportInput(sender.GetInputPort(ports.EE_VELOCITY_COMMAND), ports.EE_VELOCITY_COMMAND)
    for port in OUTPUT_PORTS:
        builder.ExportOutput(receiver.GetOutputPort(port), port)
    diagram = builder.Build()
    diagram.set_name("hardware_station")
    diagram.lcm = lcm  # keeps the bus alive with the Diagram; callers may use it too
    return diagram
