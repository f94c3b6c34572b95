"""`drake-phri run-hardware`: a policy against whatever robot answers on the LCM bus.

    goal -> SensorimotorState -> controller -> SafetyFilter -> hardware station (LCM)
                  ^                                                   |
                  +------ ee_pose, wrist_wrench, ball_measurement ----+

Runs paced to real time (Simulator target realtime rate 1.0; it does not catch up when
it falls behind). Before anything is sent the scenario, the options and the policy file
are checked (a truncated, edited or foreign file, or an xi other than the scenario's
command_limits.max_velocity, is an error) and the run waits, at most
lcm.first_status_timeout s, for the robot's first valid status and wrench. Every
decision, every rejected message the status receiver reads (on udpm LCM itself drops
messages before that: docs/hardware_protocol.md) and every SafetyFilter change is
logged (RunLogCollector -> drake_phri/hardware/decision_log.py, written by the log's
own thread; a flood of one kind is folded into counted records). The run ends after
--duration s, or when the robot has been silent for lcm.silence_timeout s.

Exit status: 0 done; 2 bad input (scenario, policy file, option, --log, a bus LCM
cannot open); 3 the robot went silent during the run; 4 no robot status before the
run; 5 FORCE_STOP latched; 6 an error inside the loop; 130 interrupted (Ctrl-C);
143 SIGTERM.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.lcm import DrakeLcm, DrakeLcmInterface
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    EventStatus,
    LeafSystem,
)
from pydrake.systems.primitives import ConstantVectorSource, ZeroOrderHold

from drake_phri.hardware import lcm_messages
from drake_phri.hardware.decision_log import DecisionLog
from drake_phri.hardware.decision_recorder import DecisionRecorder
from drake_phri.hardware.event_folder import EventFolder
from drake_phri.hardware.hardware_station import (
    RECEIVER_NAME,
    add_scenario_argument,
    bus_open_error,
    load_hardware_scenario,
    make_hardware_station,
)
from drake_phri.hardware.status_receiver import ReceiverState
from drake_phri.learning.artifacts import ArtifactError, check_policy_xi
from drake_phri.outputs import check_output_file
from drake_phri.station.policy_side import add_policy_side, make_controller
from drake_phri.station.scenario import Scenario, ScenarioError
from drake_phri.systems import ports
from drake_phri.systems.safety_filter import SafetyFilter, SafetyStatus

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_SILENT = 3
EXIT_NO_ROBOT = 4
EXIT_FORCE_STOP = 5  # the SafetyFilter latched a FORCE_STOP (wrist force over the limit)
EXIT_ERROR = 6  # an unexpected error inside the loop (zero twists sent, log closed)
EXIT_INTERRUPTED = 130  # Ctrl-C (SIGINT)
EXIT_TERMINATED = 143  # SIGTERM

# s: the loop steps, and so handles the bus, at least this often (a C++ no-op update).
# A DrakeLcm subscription holds one message between two handles, so in a flood every
# message but the last of each step is lost on the way in; at the 2.5 ms the loop's own
# events leave, a 5,000/s status flood drowned the robot's good statuses and the run
# exited "robot_silent". 0.5 ms lets ~2,000 messages/s per channel through.
LCM_POLL_PERIOD = 0.0005

CONTROLLERS = ("pd", "ball_pd", "passive")  # ball_pd = pd (the BallPDController)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--policy", type=Path, help="policy artifact (runs/.../policy.npz)")
    source.add_argument(
        "--controller", choices=CONTROLLERS, help="a baseline controller instead of a policy"
    )
    add_scenario_argument(parser)
    parser.add_argument(
        "--duration",
        type=float,
        default=60.0,
        help="seconds to run (finite, > 0; controller clock, from the first command)",
    )
    parser.add_argument(
        "--log",
        type=Path,
        default=Path("runs/hardware/hw.npz"),
        help=(
            "the run log: every decision and every event, the checked .npz written at the "
            "end, and <log>.jsonl appended while the run goes (what a crash leaves); "
            "checked writable before anything is sent (docs/hardware_protocol.md, "
            "'The run-hardware log')"
        ),
    )
    parser.add_argument(
        "--lcm-url",
        default=None,
        help="override the scenario's lcm.url (udpm://GROUP:PORT?ttl=N or memq://)",
    )


def load_policy_controller(path: Path, scenario: Scenario) -> LeafSystem:
    """The exported policy as a LeafSystem (state -> action); raises ArtifactError, also
    when the policy's xi differs from the scenario's command_limits.max_velocity."""
    from drake_phri.systems.q_policy_system import QPolicySystem

    controller = QPolicySystem.from_artifact(path, scenario.control_period)
    check_policy_xi(path, controller.policy.xi, scenario.command_limits.max_velocity)
    return controller


@dataclass
class HardwareLoop:
    diagram: Diagram
    station: Diagram
    controller: LeafSystem
    safety: SafetyFilter
    lcm: DrakeLcmInterface


def build_hardware_loop(
    scenario: Scenario,
    controller: LeafSystem,
    lcm: DrakeLcmInterface,
    collector: RunLogCollector,
    poll_period: float = LCM_POLL_PERIOD,
) -> HardwareLoop:
    """The closed loop around the hardware station; `collector` gets one row per
    decision (DecisionRecorder, wall_time from its log) and a tick per command period
    (LogTap). The loop steps at least every poll_period s (0: no extra steps)."""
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
    tap = builder.AddNamedSystem("log_tap", LogTap(1.0 / scenario.lcm.command_rate, collector.tick))
    builder.Connect(safety.GetOutputPort("safety_status"), tap.GetInputPort("safety_status"))
    if poll_period > 0:
        poll = builder.AddNamedSystem("lcm_poll", ZeroOrderHold(poll_period, 1))
        source = builder.AddNamedSystem("lcm_poll_source", ConstantVectorSource([0.0]))
        builder.Connect(source.get_output_port(), poll.get_input_port())
    diagram = builder.Build()
    diagram.set_name("run_hardware")
    collector.receiver_system = station.GetSubsystemByName(RECEIVER_NAME)
    return HardwareLoop(diagram, station, controller, safety, lcm)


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


class LogTap(LeafSystem):
    """Calls `sink(t, safety_status)` every `period` s from t = 0. At the command
    period these are the instants at which commands are published and the SafetyFilter
    updates (publish events of one instant see the same values), so every change of
    the status that was sent is seen.

    Input port: safety_status (1): the SafetyFilter's SafetyStatus code.
    """

    def __init__(self, period: float, sink: Callable[[float, int], None]):
        super().__init__()
        self._sink = sink
        self._status = self.DeclareVectorInputPort("safety_status", 1)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)

    def _publish(self, context: Context) -> None:
        self._sink(context.get_time(), int(self._status.Eval(context)[0]))


class RunLogCollector:
    """Moves a run's decisions, the status receiver's events and the SafetyFilter's
    status changes into a DecisionLog, through an EventFolder (a flood of one kind
    becomes counted "folded" records). Only appends to in-memory lists and the log's
    queue: no file I/O on the control thread.

    `row` is the DecisionRecorder's sink, `tick` the LogTap's (it reads the receiver's
    state from `root_context`, which the caller sets once the Simulator exists);
    `finish` (the close path) collects what came after the last tick.
    """

    def __init__(self, log: DecisionLog, folder: EventFolder | None = None):
        self.log = log
        self.folder = folder if folder is not None else EventFolder()
        self.receiver_system: LeafSystem | None = None  # set by build_hardware_loop
        self.root_context: Context | None = None
        self.last_safety = SafetyStatus.OK
        self.force_stopped = False  # a FORCE_STOP was seen (the SafetyFilter latches it)
        self.receiver: ReceiverState | None = None  # the latest state seen
        self._taken = 0  # receiver events taken from its buffer (its num_events)
        self._seen: dict[tuple[str, str], int] = {}  # messages listed or folded, per kind

    def row(self, row: dict) -> None:
        self.log.add_row(row)

    def receiver_state(self) -> ReceiverState:
        """The station's PhriStatusReceiver state (ReceiverState) in the root context."""
        receiver = self.receiver_system
        return receiver.GetOutputPort("status_events").Eval(
            receiver.GetMyContextFromRoot(self.root_context)
        )

    def silence(self) -> float:
        """Seconds since the older of the latest valid status and wrench messages (since
        the start while none has been received yet)."""
        status, wrench = self.receiver_state().channels[:2]
        oldest = max(0.0, min(status.receipt_time, wrench.receipt_time))
        return self.root_context.get_time() - oldest

    def tick(self, t: float, safety_status: int) -> None:
        """One command period: new receiver events, a SafetyFilter change, folded records
        of windows that are over."""
        self._take_receiver_events(t, self.receiver_state())
        safety = SafetyStatus(safety_status)
        self.force_stopped |= safety == SafetyStatus.FORCE_STOP
        if safety != self.last_safety:
            self._add(
                {
                    "t": t,
                    "source": "safety_filter",
                    "reason": safety.name,
                    "detail": f"{self.last_safety.name} -> {safety.name}",
                }
            )
            self.last_safety = safety
        for record in self.folder.due(t):
            self._write(record)

    def finish(self, t: float, safety_status: int | None) -> None:
        """The close path: the receiver's events since the last tick and the
        SafetyFilter's last change (safety_status None: unknown), then every pending
        folded record."""
        if self.root_context is not None:
            if safety_status is None:
                self._take_receiver_events(t, self.receiver_state())
            else:
                self.tick(t, safety_status)
        for record in self.folder.flush():
            self._write(record)

    def _take_receiver_events(self, t: float, receiver: ReceiverState) -> None:
        if receiver is self.receiver:
            return  # nothing new (the receiver makes a new state per update)
        self.receiver = receiver
        new = receiver.num_events - self._taken
        for event in receiver.events[len(receiver.events) - min(new, len(receiver.events)) :]:
            kind = (event.channel, event.reason)
            self._seen[kind] = self._seen.get(kind, 0) + event.count
            record = {
                "t": event.time,
                "source": event.channel,
                "reason": event.reason,
                "detail": event.detail,
                "age": event.age,
            }
            if event.count != 1:
                record["count"] = event.count
            self._add(record)
        self._taken = receiver.num_events
        # Events that left the receiver's buffer before this tick: known by count only.
        for (source, reason), total in receiver.counts.items():
            missing = total - self._seen.get((source, reason), 0)
            if missing > 0:
                self._seen[(source, reason)] = total
                for record in self.folder.add_count(source, reason, missing, t):
                    self._write(record)

    def _add(self, event: dict) -> None:
        for record in self.folder.add(event):
            self._write(record)

    def _write(self, record: dict) -> None:
        self.log.add_event({**record, "wall_time": self.log.wall_time()})


@dataclass
class RunResult:
    """How a run on the robot ended."""

    outcome: str  # done | robot_silent | no_robot | force_stop | interrupted | terminated | error
    t_end: float  # s, controller clock
    decisions: int  # rows logged
    log_path: Path
    silent_at: float = float("nan")  # s, when the silence was noticed
    silence: float = float("nan")  # s without a valid status at that time
    error: str = ""  # outcome "error": what was raised
    waiting: bool = False  # it ended while waiting for the first status: nothing was sent

    def describe(self, scenario: Scenario) -> str:
        lcm = scenario.lcm
        logged = f"{self.decisions} decisions logged to {self.log_path}"
        if self.waiting and self.outcome in ("interrupted", "terminated"):
            signal_name = "Ctrl-C" if self.outcome == "interrupted" else "SIGTERM"
            return (
                f"{self.outcome} ({signal_name}) while waiting for the first robot status; "
                f"nothing was sent; log {self.log_path}"
            )
        if self.outcome == "no_robot":
            return (
                f"no valid robot status on {lcm.status_channel} and {lcm.wrench_channel} "
                f"within {lcm.first_status_timeout:g} s (lcm.first_status_timeout); is the "
                f"robot (or emulate-robot) running on {lcm.url}?"
            )
        if self.outcome == "robot_silent":
            return (
                f"robot status went stale at t = {self.silent_at:.2f} s: no valid message on "
                f"{lcm.status_channel}/{lcm.wrench_channel} for {self.silence:.2f} s "
                f"(lcm.silence_timeout = {lcm.silence_timeout:g} s); zero twists sent; {logged}"
            )
        if self.outcome == "interrupted":
            return f"interrupted at t = {self.t_end:.2f} s; zero twists sent; {logged}"
        if self.outcome == "terminated":
            return f"terminated (SIGTERM) at t = {self.t_end:.2f} s; zero twists sent; {logged}"
        if self.outcome == "force_stop":
            return (
                f"the wrist force exceeded safety.max_wrist_force "
                f"({scenario.safety.max_wrist_force:g} N): FORCE_STOP latched, zero commands "
                f"from then on, ran to t = {self.t_end:.2f} s; {logged}"
            )
        if self.outcome == "error":
            return f"error at t = {self.t_end:.2f} s ({self.error}); zero twists sent; {logged}"
        return f"done, {logged}"


class _Terminated(BaseException):
    """SIGTERM arrived (raised from the signal handler inside the loop)."""


def run_on_robot(
    scenario: Scenario,
    controller: LeafSystem,
    lcm: DrakeLcmInterface,
    log: DecisionLog,
    duration: float,
    folder: EventFolder | None = None,
    poll_period: float = LCM_POLL_PERIOD,
) -> RunResult:
    """Waits (bounded) for the robot, runs `controller` in real time for `duration` s
    or until the robot is silent for lcm.silence_timeout s, sends zero twists, closes
    `log`. Never raises for a robot problem: the RunResult says what happened.
    folder: the events' rate limit (None: EventFolder's defaults); poll_period: see
    build_hardware_loop."""
    collector = RunLogCollector(log, folder)
    loop = build_hardware_loop(scenario, controller, lcm, collector, poll_period)

    def on_sigterm(signum, frame):
        raise _Terminated()

    previous = _install_sigterm(on_sigterm)  # from the wait on: SIGTERM closes the log too
    outcome = ""
    try:
        if not wait_for_status(scenario, lcm, scenario.lcm.first_status_timeout):
            outcome = "no_robot"
    except KeyboardInterrupt:
        outcome = "interrupted"
    except _Terminated:
        outcome = "terminated"
    if outcome:  # nothing was sent
        _install_sigterm(previous)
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


def _fail(message: str, code: int) -> int:
    print(f"drake-phri run-hardware: {message}", file=sys.stderr)
    return code


def main(args: argparse.Namespace) -> int:
    try:
        scenario = load_hardware_scenario(args.scenario, args.lcm_url)
    except ScenarioError as err:
        return _fail(str(err), EXIT_BAD_INPUT)
    if not (math.isfinite(args.duration) and args.duration > 0):
        return _fail(
            f"--duration must be a finite number > 0 s, got {args.duration}", EXIT_BAD_INPUT
        )
    try:
        check_output_file(args.log, "--log")
    except ValueError as err:
        return _fail(f"{err}; nothing was sent", EXIT_BAD_INPUT)
    # The policy is checked before the bus is opened: a bad file sends nothing.
    try:
        if args.policy is not None:
            controller = load_policy_controller(args.policy, scenario)
            source = str(args.policy)
        else:
            controller = make_controller(args.controller, scenario)
            source = f"controller:{args.controller}"
    except (ArtifactError, ValueError, OSError) as err:
        return _fail(f"{err}; the policy was not used, nothing was sent", EXIT_BAD_INPUT)

    try:
        lcm = DrakeLcm(scenario.lcm.url)
    except RuntimeError as err:
        return _fail(f"{bus_open_error(scenario.lcm.url, err)}; nothing was sent", EXIT_BAD_INPUT)
    meta = {
        "scenario": scenario.name,
        "source": source,
        "lcm_url": scenario.lcm.url,
        "control_period": scenario.control_period,
    }
    log = DecisionLog(args.log, meta)
    print(
        f"run-hardware: waiting up to {scenario.lcm.first_status_timeout:g} s for the robot on "
        f"{scenario.lcm.status_channel} ({scenario.lcm.url}), then {args.duration:g} s "
        f"with {source}",
        flush=True,
    )
    result = run_on_robot(scenario, controller, lcm, log, args.duration)
    codes = {
        "done": EXIT_OK,
        "robot_silent": EXIT_SILENT,
        "no_robot": EXIT_NO_ROBOT,
        "force_stop": EXIT_FORCE_STOP,
        "error": EXIT_ERROR,
        "interrupted": EXIT_INTERRUPTED,
        "terminated": EXIT_TERMINATED,
    }
    if result.outcome != "done":
        return _fail(result.describe(scenario), codes[result.outcome])
    print(f"run-hardware: {result.describe(scenario)}", flush=True)
    return EXIT_OK
