"""Algorithm 1's collection step on the robot: a learning.Station over the LCM protocol.

`HardwareDataStation(scenario).collect(policy, num_steps)` runs the policy (inside a
QPolicySystem, behind the SafetyFilter) against whatever answers on the scenario's
LCM bus (the PR2, or `drake-phri emulate-robot`), in real time, exactly as
`drake-phri run-hardware` does, and returns the transitions (s_k, a_k, s_k+1) with
a_k = the command actually sent. Each collection run keeps its decision log.

A transition whose wall-clock period (the log's wall_time) is off the control period
by more than 20 % (MAX_PERIOD_ERROR, `off_period`) is dropped, not flagged: the robot
moved for another time than the model assumes. `summaries` says how many per run
(and a warning on logger drake_phri.hardware). `log_to_transitions` turns a run log
(decision_log.load_hardware_log) into Algorithm 1's data.
"""

from __future__ import annotations

import atexit
import logging
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.lcm import DrakeLcm, DrakeLcmInterface

from drake_phri.hardware.decision_log import DecisionLog, load_hardware_log
from drake_phri.hardware.hardware_loop import run_on_robot
from drake_phri.hardware.hardware_station import validate_lcm_config
from drake_phri.learning.data import Transitions
from drake_phri.learning.station import Policy, Station
from drake_phri.station.scenario import Ros1Transport, Scenario

LOGGER = logging.getLogger("drake_phri.hardware")
MAX_PERIOD_ERROR = 0.2  # a transition whose wall-clock period is off by more is dropped


def off_period(
    arrays: dict[str, np.ndarray], control_period: float, tolerance: float = MAX_PERIOD_ERROR
) -> np.ndarray:
    """(N - 1,) bool: transition k -> k+1 took a wall-clock time (wall_time[k+1] -
    wall_time[k], s) off control_period by more than tolerance x control_period."""
    periods = np.diff(arrays["wall_time"])
    return ~(np.abs(periods - control_period) <= tolerance * control_period)


def log_to_transitions(
    arrays: dict[str, np.ndarray], episode: int = 0, control_period: float | None = None
) -> Transitions:
    """Consecutive decisions k, k+1 as transitions (s_k, a_k, s_k+1), a_k = the command
    actually sent (after the SafetyFilter). Rows with a non-finite state drop the
    transitions that touch them; with control_period (s), so do transitions whose
    wall-clock period is off by more than MAX_PERIOD_ERROR (`off_period`): the robot
    moved for another time than the model assumes."""
    states, commands = arrays["states"], arrays["commands"]
    if len(states) < 2:
        return Transitions.empty()
    actions = np.array(commands[:-1], dtype=float)
    if control_period is not None:
        actions[off_period(arrays, control_period)] = np.nan
    return Transitions.from_trajectory(states, actions, episode=episode)


class RobotUnavailableError(RuntimeError):
    """The robot did not answer, or went silent, during a collection run."""


@dataclass(frozen=True)
class CollectSummary:
    """One collection run: what the log held and what became transitions."""

    episode: int
    log_path: Path
    decisions: int  # rows logged
    transitions: int  # returned
    off_period: int  # valid transitions dropped: wall-clock period off by > MAX_PERIOD_ERROR
    worst_period: float  # s, the wall-clock period furthest from the control period


class HardwareDataStation(Station):
    """Collects on the robot behind scenario.lcm; logs under log_dir (None: a temp dir)."""

    def __init__(
        self,
        scenario: Scenario,
        lcm: DrakeLcmInterface | None = None,
        log_dir: str | Path | None = None,
    ):
        validate_lcm_config(scenario.lcm)
        self.scenario = scenario
        self.lcm = lcm if lcm is not None else DrakeLcm(scenario.lcm.url)
        self.log_dir = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp())
        self.log_paths: list[Path] = []
        self.summaries: list[CollectSummary] = []
        self._bridge = None  # the ROS bridge of a !Ros1Transport scenario, once started

    def _ros_bridge(self):
        """With a !Ros1Transport scenario, the ROS bridge, started at the first collection
        and kept between them (it sends nothing while no twist comes); None otherwise."""
        if not isinstance(self.scenario.transport, Ros1Transport):
            return None
        if self._bridge is None:
            from drake_phri.hardware.ros_side import BridgeStartError, start_ros_bridge

            try:
                self._bridge = start_ros_bridge(self.scenario, self.log_dir / "ros_bridge.npz")
            except BridgeStartError as err:
                raise RobotUnavailableError(f"the ROS bridge did not start: {err}") from None
            atexit.register(self.close)
        return self._bridge

    def close(self) -> None:
        """Stops the ROS bridge, if one was started (the controller holds)."""
        if self._bridge is not None:
            self._bridge.stop()
            self._bridge = None

    def collect(
        self, policy: Policy, num_steps: int, *, seed: int = 0, episode: int = 0
    ) -> Transitions:
        """num_steps transitions (fewer when states were invalid, e.g. vision dropouts,
        or a wall-clock period was off by more than MAX_PERIOD_ERROR: see `summaries`).

        Runs (num_steps + 1) control periods plus a little: the first decision (t = 0)
        comes before the first status is processed and has no valid state.
        Raises RobotUnavailableError when the robot does not answer or goes silent.
        """
        from drake_phri.systems.q_policy_system import QPolicySystem

        if num_steps < 1:
            raise ValueError(f"collect: num_steps must be >= 1, got {num_steps}")
        policy.reset(seed)
        period = self.scenario.control_period
        controller = QPolicySystem(policy, period)
        path = self.log_dir / f"collect_episode{episode:03d}.npz"
        meta = {"scenario": self.scenario.name, "episode": episode, "seed": seed}
        bridge = self._ros_bridge()
        log = DecisionLog(path, meta)
        if bridge is not None:
            bridge.attach(log)
        before_close = (lambda: bridge.attach(None)) if bridge is not None else None
        result = run_on_robot(
            self.scenario, controller, self.lcm, log, (num_steps + 1) * period + 0.5 * period,
            before_close=before_close,
        )
        self.log_paths.append(path)
        if result.outcome in ("no_robot", "robot_silent", "force_stop"):
            raise RobotUnavailableError(result.describe(self.scenario))
        if result.outcome in ("interrupted", "terminated"):
            raise KeyboardInterrupt
        if result.outcome == "error":
            raise RuntimeError(f"collect: {result.describe(self.scenario)}")
        arrays, _ = load_hardware_log(path)
        data = log_to_transitions(arrays, episode=episode, control_period=period)
        off = len(log_to_transitions(arrays)) - len(data)  # valid but off period
        periods = np.diff(arrays["wall_time"])
        worst = float(periods[np.argmax(np.abs(periods - period))]) if len(periods) else 0.0
        summary = CollectSummary(episode, path, len(arrays["t"]), len(data), off, worst)
        self.summaries.append(summary)
        if summary.off_period:
            LOGGER.warning(
                "collect episode %d: %d of %d transitions dropped, their wall-clock period "
                "was off %.3f s by more than %d %% (worst %.3f s); log %s",
                episode, off, off + len(data), period, round(100 * MAX_PERIOD_ERROR),
                worst, path,
            )  # fmt: skip
        return data
