"""The run-hardware loop: a controller against whatever robot answers on the LCM bus.

    goal -> SensorimotorState -> controller -> SafetyFilter -> hardware station (LCM)
                  ^                                                   |
                  +------ ee_pose, wrist_wrench, ball_measurement ----+

`run_on_robot` waits, at most lcm.first_status_timeout s, for the robot's first valid
status and wrench, then runs the loop paced to real time (Simulator target realtime
rate 1.0; it does not catch up when it falls behind) for `duration` s, or until the
robot has been silent for lcm.silence_timeout s. Every decision, every rejected message
the status receiver reads (on udpm LCM itself drops messages before that:
docs/hardware_protocol.md) and every SafetyFilter change is logged (RunLogCollector ->
DecisionLog, written by the log's own thread; a flood of one kind is folded into counted
records). Every way out after the wait (the end, silence, a signal, an error inside the
loop) sends zero twists, collects the last events and closes the log with its reason;
the RunResult says which. `drake-phri run-hardware` (runner.py) and the collection on
the robot (hardware_collect.py) both run it. Given a forward model, its prediction and
the partner monitor run beside the loop (station/forward_model_side.py, observation only)
and each row holds them; the monitor's flag rising is an event (source forward_model).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.lcm import DrakeLcmInterface
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, ZeroOrderHold

from drake_phri.hardware import lcm_messages
from drake_phri.hardware.decision_log import DecisionLog
from drake_phri.hardware.decision_recorder import PREDICTION_FIELDS, DecisionRecorder
from drake_phri.hardware.event_folder import EventFolder
from drake_phri.hardware.hardware_station import RECEIVER_NAME, make_hardware_station
from drake_phri.hardware.run_log_collector import LogTap, RunLogCollector
from drake_phri.hardware.run_result import RunResult
from drake_phri.learning.forward_model import ForwardModel
from drake_phri.station.forward_model_side import ForwardModelSide, add_forward_model
from drake_phri.station.policy_side import add_policy_side
from drake_phri.station.scenario import Scenario
from drake_phri.systems import ports
from drake_phri.systems.safety_filter import SafetyFilter

# s: the loop steps, and so handles the bus, at least this often (a C++ no-op update).
# A DrakeLcm subscription holds one message per channel between two handles, so in a
# flood all but one of each step's messages are lost on the way in, and at the 2.5 ms
# between the loop's own events a flood of bad statuses leaves few of the robot's good
# ones. 0.5 ms lets ~2,000 messages/s per channel through (docs/hardware_protocol.md,
# "What reaches the controller").
LCM_POLL_PERIOD = 0.0005


@dataclass
class HardwareLoop:
    diagram: Diagram
    station: Diagram
    controller: LeafSystem
    safety: SafetyFilter
    lcm: DrakeLcmInterface
    forward_model: ForwardModelSide | None = None


def build_hardware_loop(
    scenario: Scenario,
    controller: LeafSystem,
    lcm: DrakeLcmInterface,
    collector: RunLogCollector,
    poll_period: float = LCM_POLL_PERIOD,
    forward_model: ForwardModel | None = None,
) -> HardwareLoop:
    """The closed loop around the hardware station; `collector` gets one row per
    decision (DecisionRecorder, wall_time from its log) and a tick per command period
    (LogTap). The loop steps at least every poll_period s (0: no extra steps).
    forward_model: its prediction and the ModelMonitor beside the loop (observation
    only: station/forward_model_side.py), in the rows (PREDICTION_FIELDS), the monitor's
    flag an event (source "forward_model")."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("hardware_station", make_hardware_station(scenario, lcm))
    side = add_policy_side(builder, station, controller, scenario)
    sensorimotor, safety = side.sensorimotor_state, side.safety_filter
    recorder = builder.AddNamedSystem(
        "recorder",
        DecisionRecorder(
            scenario.control_period, collector.row, wall_clock=collector.log.wall_time
        ),
    )
    builder.Connect(sensorimotor.GetOutputPort("state"), recorder.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("action"), recorder.GetInputPort("action"))
    command = safety.GetOutputPort(ports.EE_VELOCITY_COMMAND)
    builder.Connect(command, recorder.GetInputPort("command"))
    builder.Connect(safety.GetOutputPort("safety_status"), recorder.GetInputPort("safety_status"))
    builder.Connect(station.GetOutputPort(ports.STATUS_AGE), recorder.GetInputPort("status_age"))
    fm_side = None
    if forward_model is not None:
        fm_side = add_forward_model(builder, side, forward_model, scenario)
        for name in PREDICTION_FIELDS:
            builder.Connect(getattr(fm_side, name), recorder.GetInputPort(name))
        collector.monitor = fm_side.monitor
    tap = builder.AddNamedSystem("log_tap", LogTap(1.0 / scenario.lcm.command_rate, collector.tick))
    builder.Connect(safety.GetOutputPort("safety_status"), tap.GetInputPort("safety_status"))
    if poll_period > 0:
        poll = builder.AddNamedSystem("lcm_poll", ZeroOrderHold(poll_period, 1))
        source = builder.AddNamedSystem("lcm_poll_source", ConstantVectorSource([0.0]))
        builder.Connect(source.get_output_port(), poll.get_input_port())
    diagram = builder.Build()
    diagram.set_name("run_hardware")
    collector.receiver_system = station.GetSubsystemByName(RECEIVER_NAME)
    return HardwareLoop(diagram, station, controller, safety, lcm, fm_side)


def wait_for_status(scenario: Scenario, lcm: DrakeLcmInterface, timeout: float) -> bool:
    """Handles the bus until a valid robot status and wrench arrived, or timeout (s).

    The station's own subscribers receive these messages too (same bus object).
    """
    seen = {"status": False, "wrench": False, "done": False}

    def check(key: str, decode) -> Callable[[bytes], None]:
        def handler(data: bytes) -> None:
            if seen["done"]:
                return  # DrakeLcm has no unsubscribe in Python: stay cheap afterwards
            try:
                decode(data)
            except lcm_messages.MessageError:
                return
            seen[key] = True

        return handler

    lcm.Subscribe(scenario.lcm.status_channel, check("status", lcm_messages.decode_robot_status))
    lcm.Subscribe(scenario.lcm.wrench_channel, check("wrench", lcm_messages.decode_wrist_wrench))
    deadline = time.monotonic() + timeout
    while not (seen["status"] and seen["wrench"]) and time.monotonic() < deadline:
        lcm.HandleSubscriptions(20)
    seen["done"] = True
    return seen["status"] and seen["wrench"]


def send_zero_twists(scenario: Scenario, lcm: DrakeLcmInterface, utime: int, seconds: float = 0.1):
    """Publishes zero twists at command_rate for `seconds` (utime continues the run's)."""
    period = 1.0 / scenario.lcm.command_rate
    for k in range(max(1, int(round(seconds / period)))):
        lcm.Publish(
            scenario.lcm.command_channel,
            lcm_messages.encode_twist_command(utime + int(k * period * 1e6), np.zeros(3)),
        )
        time.sleep(period)


class _Terminated(BaseException):
    """SIGTERM arrived (raised from the signal handler inside the loop)."""


def _raise_terminated(signum, frame):
    raise _Terminated()


def _wait_for_robot(scenario: Scenario, lcm: DrakeLcmInterface) -> str:
    """wait_for_status for lcm.first_status_timeout s: "" once the robot answered, else
    the outcome that ends the run before anything is sent (no_robot, interrupted,
    terminated)."""
    try:
        if not wait_for_status(scenario, lcm, scenario.lcm.first_status_timeout):
            return "no_robot"
    except KeyboardInterrupt:
        return "interrupted"
    except _Terminated:
        return "terminated"
    return ""


def run_on_robot(
    scenario: Scenario,
    controller: LeafSystem,
    lcm: DrakeLcmInterface,
    log: DecisionLog,
    duration: float,
    folder: EventFolder | None = None,
    poll_period: float = LCM_POLL_PERIOD,
    before_close: Callable[[], None] | None = None,
    forward_model: ForwardModel | None = None,
) -> RunResult:
    """Waits (bounded) for the robot, runs `controller` in real time for `duration` s
    or until the robot is silent for lcm.silence_timeout s, sends zero twists, closes
    `log`. Never raises for a robot problem: the RunResult says what happened.
    folder: the events' rate limit (None: EventFolder's defaults); poll_period: see
    build_hardware_loop. before_close: called once the zero twists are sent, before the
    log closes (run-hardware stops the ROS bridge there, so its last events are logged).
    forward_model: see build_hardware_loop."""
    collector = RunLogCollector(log, folder)
    loop = build_hardware_loop(scenario, controller, lcm, collector, poll_period, forward_model)
    previous = _install_sigterm(_raise_terminated)  # from the wait on: SIGTERM closes the log
    outcome = _wait_for_robot(scenario, lcm)
    if outcome:  # nothing was sent
        _install_sigterm(previous)
        if before_close is not None:
            before_close()
        log.close(exit=outcome, t_end=0.0)
        return RunResult(outcome, 0.0, 0, log.path, waiting=True)
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    collector.root_context = context
    silent = {}

    def monitor(root_context) -> EventStatus:
        silence = collector.silence()
        if silence > scenario.lcm.silence_timeout:
            silent["t"], silent["silence"] = root_context.get_time(), silence
            return EventStatus.ReachedTermination(loop.diagram, "robot status went stale")
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.set_target_realtime_rate(1.0)
    outcome, error = "done", ""
    try:
        simulator.Initialize()
        simulator.AdvanceTo(duration)
    except KeyboardInterrupt:
        outcome = "interrupted"
    except _Terminated:
        outcome = "terminated"
    except Exception as err:  # noqa: BLE001 (every exit path stops the robot and logs why)
        outcome, error = "error", f"{type(err).__name__}: {err}"
    finally:
        # every exit path: zero twists, then the log closed with its reason
        t_end = context.get_time()
        try:
            send_zero_twists(scenario, lcm, int(round(t_end * 1e6)) + 1)
        finally:
            _install_sigterm(previous)
    _collect_last_events(loop, collector, context)
    if before_close is not None:
        before_close()
    if silent and outcome == "done":
        outcome = "robot_silent"
    elif outcome == "done" and collector.force_stopped:
        outcome = "force_stop"
    path = log.close(exit=outcome, t_end=t_end, **({"error": error} if error else {}))
    return RunResult(
        outcome,
        t_end,
        len(log.rows),
        path,
        silent.get("t", float("nan")),
        silent.get("silence", float("nan")),
        error,
    )


def _collect_last_events(loop: HardwareLoop, collector: RunLogCollector, context) -> None:
    """The close path's share of the log: what the receiver and the SafetyFilter did
    after the last LogTap tick, and the pending folded records. After an error inside
    the loop the SafetyFilter's status may not evaluate (it reads the controller): the
    receiver's events are collected without it."""
    t = context.get_time()
    try:
        status = int(
            loop.safety.GetOutputPort("safety_status").Eval(
                loop.safety.GetMyContextFromRoot(context)
            )[0]
        )
    except Exception:  # noqa: BLE001 (the run's error is already recorded)
        status = None
    loop.safety.log_limiter.flush(t, final=True)  # how many change lines were not printed
    try:
        collector.finish(t, status)
    except Exception as err:  # noqa: BLE001 (the log must still close)
        collector.log.add_event(
            {
                "t": t,
                "source": "run_log",
                "reason": "not_collected",
                "detail": f"the last events could not be collected: {type(err).__name__}: {err}",
            }
        )


def _install_sigterm(handler):
    """Installs a SIGTERM handler (main thread only; elsewhere none) and returns the old."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread() or handler is None:
        return None
    return signal.signal(signal.SIGTERM, handler)
