"""The ROS side of a `transport: !Ros1Transport` run, started and stopped by run-hardware.

RosBridgeProcess runs drake_phri/hardware/ros/run_bridge.py as a child process (its own
session, so a Ctrl-C at the terminal reaches run-hardware, which then stops the bridge
in order), waits for its start-up checks, and copies the bridge's events into the run
log (source "ros_bridge"). The bridge imports no Drake: it runs under run-hardware's
Python with ROS's folders appended, or under transport.python (e.g. Noetic's python3)
with this checkout on its PYTHONPATH. The two talk the scenario's LCM on loopback.
"""

from __future__ import annotations

import collections
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from drake_phri.hardware.decision_log import DecisionLog
from drake_phri.hardware.ros.rosenv import subprocess_env
from drake_phri.station.scenario import Ros1Transport, Scenario, resolve_scenario_path

REPO = Path(__file__).resolve().parents[2]
STOP_TIMEOUT = 10.0  # s for the bridge to exit after SIGTERM, then SIGKILL
STDERR_KEPT = 20  # the bridge's last stderr lines, for the error message


class BridgeStartError(RuntimeError):
    """The bridge did not come up: `code` is its exit status (bridge_checks.py)."""

    def __init__(self, code: int, line: str):
        super().__init__(line)
        self.code = code


def bridge_command(scenario: Scenario, bag: Path | None = None) -> list[str]:
    """The bridge's command line for this scenario (its LCM side, xi, rates, timeouts)."""
    transport = scenario.transport
    assert isinstance(transport, Ros1Transport), transport
    lcm = scenario.lcm
    python = transport.python or sys.executable
    command = [
        python, "-m", "drake_phri.hardware.ros.run_bridge",
        "--topic-map", str(resolve_scenario_path(transport.topic_map)),
        "--lcm-url", lcm.url,
        "--command-channel", lcm.command_channel, "--status-channel", lcm.status_channel,
        "--wrench-channel", lcm.wrench_channel, "--ball-channel", lcm.ball_channel,
        "--max-velocity", *(repr(float(v)) for v in scenario.command_limits.max_velocity),
        "--command-timeout", repr(lcm.command_timeout),
        "--status-timeout", repr(lcm.status_timeout),
        "--status-rate", repr(lcm.status_rate),
        "--ball-period", repr(scenario.vision.period),
        "--plank-length", repr(scenario.plank.length),
        "--start-timeout", repr(transport.start_timeout),
    ]
    if bag is not None:
        command += ["--bag", str(bag)]
    return command


def bridge_env(transport: Ros1Transport) -> dict:
    """The environment: ROS's Python folders appended, this checkout importable, and the
    transport's master URI and ROS_IP where it sets them."""
    env = subprocess_env()
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    env["PYTHONUNBUFFERED"] = "1"
    if transport.master_uri:
        env["ROS_MASTER_URI"] = transport.master_uri
    if transport.ros_ip:
        env["ROS_IP"] = transport.ros_ip
    return env


class RosBridgeProcess:
    """The bridge child process; start() returns once it is ready, stop() ends it."""

    def __init__(self, scenario: Scenario, bag: Path | None = None):
        self.scenario = scenario
        self.transport: Ros1Transport = scenario.transport
        self.command = bridge_command(scenario, bag) + ["--parent-pid", str(os.getpid())]
        self.bag = bag
        self.process: subprocess.Popen | None = None
        self.ready = threading.Event()
        self.stderr_done = threading.Event()
        self.log: DecisionLog | None = None
        self.pending: list[dict] = []  # events before a log is attached
        self.stderr_tail: collections.deque = collections.deque(maxlen=STDERR_KEPT)
        self.stopped_on_purpose = False
        self._lock = threading.Lock()

    def start(self) -> None:
        """Starts the bridge and waits for its `ready` line; raises BridgeStartError with
        the bridge's own one-line reason and exit status when it exits first."""
        self.process = subprocess.Popen(
            self.command, env=bridge_env(self.transport), stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        self._stdout_reader = threading.Thread(target=self._read_stdout, daemon=True)
        self._stdout_reader.start()
        threading.Thread(target=self._read_stderr, daemon=True).start()
        # The bridge bounds each of its checks by start_timeout; this bounds them all.
        deadline = time.monotonic() + 6 * self.transport.start_timeout + 10.0
        while not self.ready.wait(0.05):
            code = self.process.poll()
            if code is not None:
                raise BridgeStartError(code, self._last_line(f"the ROS bridge exited ({code})"))
            if time.monotonic() > deadline:
                self.stop()
                raise BridgeStartError(
                    1, "the ROS bridge did not finish its start-up checks in time")

    def _last_line(self, default: str) -> str:
        self.stderr_done.wait(2.0)  # the reader takes the bridge's last words first
        lines = [line for line in self.stderr_tail if line.strip()]
        return lines[-1].strip() if lines else default

    def _read_stderr(self) -> None:
        for line in self.process.stderr:
            self.stderr_tail.append(line)
            if self.ready.is_set():
                sys.stderr.write(line)
        self.stderr_done.set()

    def _read_stdout(self) -> None:
        for line in self.process.stdout:
            try:
                record = json.loads(line)
            except ValueError:
                continue
            if "ready" in record:
                self.ready.set()
            elif "event" in record:
                self._event(record["event"])
        code = self.process.wait()
        if not self.stopped_on_purpose:
            self._event({"source": "ros_bridge", "reason": "bridge_exited",
                         "detail": f"the ROS bridge exited ({code}) during the run: no "
                         "setpoints since, the controller holds"})

    def _event(self, event: dict) -> None:
        with self._lock:
            if self.log is None:
                self.pending.append(event)
                return
            log = self.log
        now = log.wall_time()
        log.add_event({"t": now, "wall_time": now, **event})

    def attach(self, log: DecisionLog | None) -> None:
        """From now on the bridge's events go into `log` (t = the log's wall clock, s);
        None: kept until the next log is attached (between collections)."""
        with self._lock:
            self.log = log
            if log is None:
                return
            pending, self.pending = self.pending, []
        for event in pending:
            now = log.wall_time()
            log.add_event({"t": now, "wall_time": now, **event})

    def stop(self) -> int | None:
        """SIGTERM (the bridge stops publishing at once), then SIGKILL after
        STOP_TIMEOUT s; returns its exit status."""
        process = self.process
        if process is None:
            return None
        self.stopped_on_purpose = True
        if process.poll() is None:
            try:
                os.killpg(process.pid, signal.SIGTERM)
                process.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        code = process.wait()
        self._stdout_reader.join(STOP_TIMEOUT)  # the bridge's last events, into the log
        return code


def start_ros_bridge(scenario: Scenario, log_path: Path) -> RosBridgeProcess:
    """The bridge for a run logging to log_path, started and ready (its bag, when the
    transport records one, beside the log: <log>.bag). Raises BridgeStartError."""
    bag = Path(log_path).with_suffix(".bag") if scenario.transport.bag else None
    bridge = RosBridgeProcess(scenario, bag)
    print(f"run-hardware: starting the ROS bridge (master "
          f"{bridge_env(scenario.transport).get('ROS_MASTER_URI', 'unset')})", flush=True)
    try:
        bridge.start()
    except BaseException:
        bridge.stop()
        raise
    print(f"run-hardware: the ROS bridge is ready (pid {bridge.process.pid})", flush=True)
    return bridge


def bag_the_run_log(log_path: Path, bag: Path) -> None:
    """Appends the run log's decisions and events to the bridge's bag of the same run
    (one bag: what the robot said and what was decided); a failure is a warning, the
    run log itself is already written."""
    try:
        from drake_phri.hardware.run_log_bag import write_run_log_bag

        write_run_log_bag(log_path, bag, append=True)
    except Exception as err:  # noqa: BLE001 (the run is over and logged; the bag is extra)
        print(f"run-hardware: warning: the run log was not added to {bag}: "
              f"{type(err).__name__}: {err}", file=sys.stderr)
