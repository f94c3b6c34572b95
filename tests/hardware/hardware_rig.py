"""Test helpers for the hardware tests: a scripted robot on a real udpm LCM bus, and
runner / emulator subprocesses (each test uses its own UDP port: no cross-talk); and
run-hardware's loop on an in-process memq bus, stepped by hand (LoopRig)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import LeafSystem

from drake_phri.hardware import lcm_messages as m
from drake_phri.station.scenario import Scenario, load_scenario, save_scenario

REPO = Path(__file__).resolve().parents[2]
BASE_PORT = 20185
# Each test k gets port 20185 + k, shifted per pytest process, so two test sessions on
# one machine (e.g. two engineers, or CI jobs) never hear each other's messages.
SESSION_OFFSET = 16 * (os.getpid() % 2000)


def udpm_url(k: int) -> str:
    assert 0 <= k < 16
    return f"udpm://239.241.129.92:{BASE_PORT + SESSION_OFFSET + k}?ttl=0"


def scenario_file(tmp_path: Path, k: int, **lcm) -> tuple[Scenario, Path]:
    """diagrams/hardware_pr2.yaml on port 20185 + k, with lcm overrides, saved to tmp."""
    scenario = load_scenario(REPO / "diagrams" / "hardware_pr2.yaml")
    scenario.lcm.url = udpm_url(k)
    for key, value in lcm.items():
        setattr(scenario.lcm, key, value)
    path = tmp_path / f"hardware_{k}.yaml"
    save_scenario(scenario, path)
    return scenario, path


def wait_for(condition, timeout: float) -> bool:
    """Polls until condition() holds (e.g. a subprocess started); False after timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return False


def drake_phri(*args: str, **kwargs) -> subprocess.Popen:
    env = dict(os.environ, DRAKE_ALLOW_NETWORK="lcm:meshcat", PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "drake_phri.cli", *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


class CommandListener(threading.Thread):
    """Records every twist command on the bus: (utime, twist) or (utime, None) if bad;
    counts the robot status messages (`statuses`), so a test can wait for the robot."""

    def __init__(self, scenario: Scenario):
        super().__init__(daemon=True)
        self.scenario = scenario
        self.lcm = DrakeLcm(scenario.lcm.url)
        self.commands: list[tuple[int, np.ndarray]] = []
        self.bad = 0
        self.statuses = 0
        self._halt = threading.Event()
        self.lcm.Subscribe(scenario.lcm.command_channel, self._on_command)
        self.lcm.Subscribe(scenario.lcm.status_channel, self._on_status)

    def _on_status(self, data: bytes) -> None:
        self.statuses += 1

    def _on_command(self, data: bytes) -> None:
        try:
            d = m.decode_twist_command(data, self.scenario.command_limits.max_velocity)
        except m.MessageError:
            self.bad += 1
            return
        self.commands.append((d.utime, d.values))

    def _poll(self, seconds: float) -> None:
        """Handles the bus for `seconds`. DrakeLcm.HandleSubscriptions(timeout) holds the
        GIL while it waits, so poll without a timeout and sleep (which releases it)."""
        end = time.monotonic() + seconds
        while True:
            self.lcm.HandleSubscriptions(0)
            left = end - time.monotonic()
            if left <= 0:
                return
            time.sleep(min(left, 0.001))

    def run(self) -> None:
        while not self._halt.is_set():
            self._poll(0.01)

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=2)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        utimes = np.array([u for u, _ in self.commands], dtype=np.int64)
        twists = np.array([c for _, c in self.commands]).reshape(-1, 3)
        return utimes, twists


class ScriptedRobot(CommandListener):
    """A toy robot: integrates the commanded twist, rolls a ball, publishes status and
    wrench at status_rate and the ball at 4 Hz. `inject(channel, data)` sends `data`
    instead of the next tick's message on that channel; `silence()` stops all
    publishing (as if it died)."""

    def __init__(self, scenario: Scenario):
        super().__init__(scenario)
        self.pose = np.array([0.6, 0.9, 0.0])
        self.ball = np.array([0.3, 0.0])  # d, d_dot
        self.wrench = np.array([0.0, 1.5, 0.0, 0.0, 0.0, -10.0])
        self.twist = np.zeros(3)
        self._injections: list[tuple[str, bytes]] = []
        self._silent = threading.Event()
        self._lock = threading.Lock()

    def _on_command(self, data: bytes) -> None:
        super()._on_command(data)
        if self.commands:
            self.twist = self.commands[-1][1]

    def inject(self, channel: str, data) -> None:
        """data: bytes, or a function of the tick's utime returning bytes."""
        with self._lock:
            self._injections.append((channel, data))

    def silence(self) -> None:
        self._silent.set()

    def run(self) -> None:
        lcm = self.scenario.lcm
        dt = 1.0 / lcm.status_rate
        start = time.monotonic()
        tick = 0
        while not self._halt.is_set():
            next_time = start + (tick + 1) * dt
            self.pose = self.pose + dt * self.twist
            self.pose[2] = float(np.clip(self.pose[2], -0.3, 0.3))
            accel = (5.0 / 7.0) * 9.81 * np.sin(self.pose[2])
            self.ball = self.ball + dt * np.array([self.ball[1], accel])
            if not 0.0 <= self.ball[0] <= 1.0:
                self.ball = np.array([float(np.clip(self.ball[0], 0.0, 1.0)), 0.0])
            utime = int((time.monotonic() - start) * 1e6) + 1
            if not self._silent.is_set():
                with self._lock:
                    injected, self._injections = dict(self._injections), []
                messages = {
                    lcm.status_channel: m.encode_robot_status(utime, self.pose),
                    lcm.wrench_channel: m.encode_wrist_wrench(utime, self.wrench),
                }
                if tick % int(round(0.25 / dt)) == 0:
                    ball = m.encode_ball_measurement(utime, [*self.ball, 1.0])
                    messages[lcm.ball_channel] = ball
                # An injected message replaces this tick's message on its channel (LCM
                # keeps one pending message per subscription: two back-to-back messages
                # on one channel would lose the second).
                messages.update(
                    {ch: data(utime) if callable(data) else data for ch, data in injected.items()}
                )
                for channel, data in messages.items():
                    self.lcm.Publish(channel, data)
            tick += 1
            self._poll(next_time - time.monotonic())


def finish(process: subprocess.Popen, timeout: float) -> tuple[int, str, str]:
    """Waits for a subprocess (killing it after timeout); returns (code, stdout, stderr)."""
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
    return process.returncode, out, err


def make_test_policy(path: Path, seed: int = 0) -> Path:
    """A small UCBPolicy artifact whose choice depends on the state. Its Q points lie
    around the hardware scenario's states, with actions that turn the plank about the
    human's grip (x_dot = 0, z_dot = L theta_dot, L = 1 m, so the partner is not pushed
    or pulled) and Q = (delta_d + 2 theta_dot)^2 + 0.1 d_dot^2 - 1 (negative, so that
    leaving the data, where the zero-mean GP tends to 0, is never attractive)."""
    from drake_phri.learning.policy import UCBPolicy
    from drake_phri.learning.q_model import QModel

    rng = np.random.default_rng(seed)
    n = 80
    states = np.column_stack(
        [
            rng.normal(0.82, 0.02, n),  # x
            rng.normal(0.95, 0.03, n),  # z
            rng.normal(0.0, 0.04, n),  # theta
            rng.uniform(-0.4, 0.4, n),  # delta_d
            rng.uniform(0.1, 0.9, n),  # d
            rng.uniform(-0.3, 0.3, n),  # d_dot
            rng.uniform(4.0, 11.0, n),  # tau
        ]
    )
    theta_dot = rng.uniform(-0.1, 0.1, n)
    actions = np.column_stack([np.zeros(n), theta_dot, theta_dot])
    q = (states[:, 3] + 2 * theta_dot) ** 2 + 0.1 * states[:, 5] ** 2 - 1.0
    scale = np.array([0.05, 0.05, 0.05, 0.3, 0.3, 0.3, 0.5, 0.1, 0.1, 0.2])
    Z = np.hstack([states, actions]) / scale
    policy = UCBPolicy(QModel.restore(Z, q / 0.1, np.full(10, 2.0), 1.0, 0.05, scale, 0.1))
    policy.save(path)
    return path


class ConstantAction(LeafSystem):
    """A controller (state (7) -> action (3)) that always asks for `action` (m/s, m/s,
    rad/s): its command is non-zero exactly while the SafetyFilter passes it."""

    def __init__(self, action):
        super().__init__()
        self._action = np.asarray(action, dtype=float)
        self.DeclareVectorInputPort("state", 7)
        self.DeclareVectorOutputPort(
            "action", 3, lambda context, out: out.SetFromVector(self._action)
        )


class LoopRig:
    """run-hardware's loop (build_hardware_loop, RunLogCollector, DecisionLog) on an
    in-process memq bus, advanced by hand with no real-time pacing: the test publishes
    the robot's messages between steps, so nothing depends on the wall clock. Each
    `step` is one simulator step, in which the loop handles what was published before
    it (one message per channel per step reaches the receiver)."""

    def __init__(self, log_path: Path, action=(0.05, 0.0, 0.0), folder=None,
                 forward_model=None):
        from pydrake.systems.analysis import Simulator

        from drake_phri.hardware.decision_log import DecisionLog
        from drake_phri.hardware.hardware_loop import build_hardware_loop
        from drake_phri.hardware.run_log_collector import RunLogCollector

        scenario = load_scenario(REPO / "diagrams" / "hardware_pr2.yaml")
        scenario.lcm.url = "memq://"
        self.scenario = scenario
        self.lcm = DrakeLcm("memq://")
        self.log = DecisionLog(log_path, {"source": "LoopRig"})
        self.collector = RunLogCollector(self.log, folder)
        self.loop = build_hardware_loop(scenario, ConstantAction(action), self.lcm, self.collector,
                                        forward_model=forward_model)
        self.simulator = Simulator(self.loop.diagram)
        self.context = self.simulator.get_mutable_context()
        self.collector.root_context = self.context
        self.commands: list[tuple[int, np.ndarray]] = []
        self.lcm.Subscribe(scenario.lcm.command_channel, self._on_command)
        self.utime = 0  # robot clock, us
        self.simulator.Initialize()

    def _on_command(self, data: bytes) -> None:
        d = m.decode_twist_command(data, self.scenario.command_limits.max_velocity)
        self.commands.append((d.utime, d.values))

    @property
    def t(self) -> float:
        return self.context.get_time()

    def publish(self, channel: str, data: bytes) -> None:
        self.lcm.Publish(channel, data)

    def good(self) -> None:
        """A valid status and wrench (and a ball message every 0.25 s of robot clock)."""
        ch = self.scenario.lcm
        self.utime += 10_000
        self.publish(ch.status_channel, m.encode_robot_status(self.utime, [0.8, 0.95, 0.0]))
        self.publish(ch.wrench_channel, m.encode_wrist_wrench(self.utime, [0, 1.5, 0, 0, 0, -10]))
        if self.utime % 250_000 == 0:
            self.publish(ch.ball_channel, m.encode_ball_measurement(self.utime, [0.4, 0.0, 1.0]))

    def step(self, dt: float) -> None:
        self.simulator.AdvanceTo(self.t + dt)
        self.lcm.HandleSubscriptions(0)  # the commands published in that step

    def run_normally(self, seconds: float) -> None:
        """Good status every 10 ms for `seconds`."""
        end = self.t + seconds
        while self.t < end - 1e-9:
            self.good()
            self.step(min(0.01, end - self.t))

    def receiver_state(self):
        return self.collector.receiver_state()

    def command_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        utimes = np.array([u for u, _ in self.commands], dtype=np.int64)
        return utimes, np.array([c for _, c in self.commands]).reshape(-1, 3)
