"""SimulatedStation: the learning.Station that collects transitions on the simulated PR2.

collect(policy, T) builds the closed loop (experiments/closed_loop.py) around a
QPolicySystem holding `policy`, runs it for T + 2 control periods and pairs the logged
states and the executed commands (executed_actions: the SafetyFilter's clamp and stops
applied to the policy's actions) from t = T_c on into T transitions (the tick at t = 0 is
skipped: the wrist sensor reads 0 there; rows with an invalid state and periods in which a
stop began are dropped, see Transitions.from_trajectory). Each run draws, from its seed,
the ball's start position, a schedule of goals (a new goal every `goal_interval` s) and
the seeds of the human's and the vision's noise, so successive iterations see different
situations.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_phri.experiments.closed_loop import build_closed_loop
from drake_phri.learning.data import Transitions
from drake_phri.learning.station import Policy, Station
from drake_phri.learning.vectors import POSE_INDICES
from drake_phri.station.scenario import Scenario
from drake_phri.systems.q_policy_system import QPolicySystem


@dataclass
class CollectionSettings:
    """How each collection run's situation is drawn."""

    initial_d_range: tuple[float, float] = (0.15, 0.85)
    goal_range: tuple[float, float] = (0.2, 0.8)
    goal_interval: float = 12.5  # s between goal changes
    randomize: bool = True  # False: use the scenario's own start and goals


def draw_situation(
    scenario: Scenario, settings: CollectionSettings, seed: int, duration: float
) -> Scenario:
    """A copy of `scenario` with the start, goals and noise seeds drawn from `seed`."""
    sc = copy.deepcopy(scenario)
    rng = np.random.default_rng(seed)
    sc.human.seed = int(rng.integers(2**31))
    sc.vision.seed = int(rng.integers(2**31))
    # (a third draw, once the scenario's unused random_seed: kept so that every later
    # draw, and so every collected situation, stays the same)
    rng.integers(2**31)
    if settings.randomize:
        sc.ball.initial_d = float(rng.uniform(*settings.initial_d_range))
        n_goals = max(1, int(np.ceil(duration / settings.goal_interval)))
        goals = rng.uniform(*settings.goal_range, size=n_goals)
        sc.goal_steps = [[i * settings.goal_interval, float(g)] for i, g in enumerate(goals)]
    return sc


def run_policy(scenario: Scenario, policy: Policy, num_steps: int, progress=None) -> dict:
    """Runs `policy` in the closed loop for num_steps + 1 control periods after t = 0; the
    log (see ClosedLoop.log) with num_steps + 2 rows (t = 0 ... (num_steps + 1) T_c)."""
    loop = build_closed_loop(scenario, QPolicySystem(policy, scenario.control_period))
    simulator = Simulator(loop.diagram)
    simulator.set_target_realtime_rate(0.0)
    simulator.Initialize()
    period = scenario.control_period
    n = num_steps + 2  # rows wanted
    end = (n + 0.5) * period
    chunk = 10
    bar = progress(total=n, desc="collect", leave=False) if progress else None
    for k in range(0, n, chunk):
        simulator.AdvanceTo(min(end, (k + chunk + 0.5) * period))
        if bar is not None:
            bar.update(min(chunk, n - k))
    if bar is not None:
        bar.close()
    return loop.log(simulator.get_context())


class SimulatedStation(Station):
    """collect(policy, T) on the simulated station (see the module docstring)."""

    def __init__(
        self,
        scenario: Scenario,
        settings: CollectionSettings | None = None,
        progress=None,
    ) -> None:
        if scenario.hardware:
            raise ValueError("SimulatedStation needs a simulated scenario (hardware: false)")
        self.scenario = scenario
        self.settings = settings or CollectionSettings()
        self.progress = progress
        self.last_log: dict | None = None

    def collect(self, policy: Policy, num_steps: int, *, seed: int = 0, episode: int = 0):
        if num_steps < 1:
            raise ValueError(f"collect: num_steps must be >= 1, got {num_steps}")
        duration = (num_steps + 2) * self.scenario.control_period
        sc = draw_situation(self.scenario, self.settings, seed, duration)
        policy.reset(seed)
        log = run_policy(sc, policy, num_steps, self.progress)
        self.last_log = log
        s = log["s"][1 : num_steps + 2]
        status = np.asarray(log["safety_status"]).reshape(-1)[1 : num_steps + 2]
        a = executed_actions(
            log["a"][1 : num_steps + 1], status, self.scenario.command_limits.max_velocity
        )
        if s.shape[0] != num_steps + 1:
            raise RuntimeError(f"collect: expected {num_steps + 1} logged states, got {len(s)}")
        return Transitions.from_trajectory(s, a, episode)

    def start_pose(self) -> np.ndarray | None:
        """The pose logged at t = 0 of the latest collect (before the first action; every
        run starts from the scenario's arm configuration)."""
        if self.last_log is None:
            return None
        return np.array(self.last_log["s"][0, list(POSE_INDICES)], dtype=float)


def executed_actions(actions: np.ndarray, status: np.ndarray, max_velocity) -> np.ndarray:
    """The commands the station executed in each control period, from the controller's
    actions a_0..a_{T-1} (T, 3) and the SafetyFilter's status at the ticks 0..T (T+1,):
    a_k clamped to +-max_velocity; 0 where the period began stopped (status k is
    NON_FINITE, STALE or FORCE_STOP: the filter commanded zero); NaN (the transition is
    dropped) where a stop began inside the period (status k fine, status k+1 a stop), so
    only part of a_k was executed. The controller's action alone would pair every period
    after a latched force stop with the dynamics of a robot that did not move."""
    from drake_phri.systems.safety_filter import SafetyStatus

    stops = (SafetyStatus.NON_FINITE, SafetyStatus.STALE, SafetyStatus.FORCE_STOP)
    a = np.clip(np.asarray(actions, dtype=float), -np.asarray(max_velocity), max_velocity)
    stopped = np.isin(np.asarray(status, dtype=float).round(), [int(c) for c in stops])
    a[stopped[:-1]] = 0.0
    a[~stopped[:-1] & stopped[1:]] = np.nan
    return a
