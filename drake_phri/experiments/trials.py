"""Goal-step trials: their draws, the one runner (`run_trial`) that `drake-phri evaluate`,
`drake-phri reproduce` and the seed sweep use, and each trial's numbers (TrialMetrics).

A trial starts the ball at rest at d_start with the goal there, steps the goal to `goal`
at step_time and runs for `duration` s; the human's and the vision's noise seeds are the
trial's. Every controller of a comparison runs the same trials.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from drake_phri.experiments.controllers import ControllerConfig
from drake_phri.experiments.metrics import (
    StepMetrics,
    ball_position,
    overshoot,
    settling_time,
    step_metrics,
)
from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.station import Policy
from drake_phri.station.scenario import Scenario

if TYPE_CHECKING:
    from drake_phri.learning.forward_model import ForwardModel

Controller = ControllerConfig | Policy
"""A controller variant, or a learning Policy already in memory (reset for each trial)."""

GOAL_BAND = 0.05  # the goal's band, a fraction of the nominal step (reached_goal)


@dataclass(frozen=True)
class StepTrial:
    """One goal-step trial's draws."""

    index: int
    d_start: float
    goal: float
    human_seed: int
    vision_seed: int


def make_trials(n: int, seed: int = 0) -> list[StepTrial]:
    """n seeded trials: d0 in [0.25, 0.4] and d1 in [0.6, 0.75], in a random direction."""
    trials = []
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        lo, hi = rng.uniform(0.25, 0.4), rng.uniform(0.6, 0.75)
        d0, d1 = (lo, hi) if rng.random() < 0.5 else (hi, lo)
        trials.append(
            StepTrial(i, float(d0), float(d1), int(rng.integers(2**31)), int(rng.integers(2**31)))
        )
    return trials


def make_step_trials(n: int, goal_from: float, goal_to: float, seed: int) -> list[StepTrial]:
    """n trials of the same goal step, differing in the human's and the vision's seeds."""
    trials = []
    for i in range(n):
        ss = np.random.SeedSequence([int(seed), 7, i]).generate_state(2)
        trials.append(StepTrial(i, float(goal_from), float(goal_to), int(ss[0] >> 1),
                                int(ss[1] >> 1)))
    return trials


def trial_scenario(base: Scenario, trial: StepTrial, step_time: float) -> Scenario:
    """A copy of `base` set up for the trial (ball at rest at d_start, the goal step, the
    trial's noise seeds)."""
    sc = copy.deepcopy(base)
    sc.ball.initial_d = trial.d_start
    sc.ball.initial_d_dot = 0.0
    sc.goal_steps = [[0.0, trial.d_start], [float(step_time), trial.goal]]
    sc.human.seed = trial.human_seed
    sc.vision.seed = trial.vision_seed
    return sc


@dataclass(frozen=True)
class TrialMetrics:
    """The numbers of one trial; d is the true ball position when logged."""

    step: StepMetrics  # metrics.step_metrics: the step from d at step_time
    overshoot: float  # % of the nominal step d_start -> goal; nan: never reached the goal
    settling_time: float  # s after the step to the nominal step's 5 % band (nan: never)
    reached_goal: bool  # d entered the goal's GOAL_BAND band after the step
    safety_stop_time: float  # s, the SafetyFilter's first stop (nan: none)
    force_stop: bool  # the SafetyFilter latched a FORCE_STOP
    periods_after_step: int  # logged control periods at or after step_time

    @property
    def cost_per_period(self) -> float:
        """The mean task cost c(s) over the periods after the step."""
        return float(self.step.trial_return) / max(self.periods_after_step, 1)


def trial_metrics(log: dict, trial: StepTrial, step_time: float,
                  cost: QuadraticCost) -> TrialMetrics:
    """TrialMetrics of one trial log (ClosedLoop.log arrays).

    overshoot and settling_time are taken relative to the nominal step (trial.d_start ->
    trial.goal, where the ball starts at rest), so a controller that lets the ball drift
    before the step is not judged on a smaller step; `step` holds step_metrics' values
    from the ball's measured position at the step. A ball that never entered the goal's
    band after the step has no overshoot (nan). safety_stop_time: when the SafetyFilter
    first zeroed the command for a stop (NON_FINITE, STALE or FORCE_STOP)."""
    from drake_phri.systems.safety_filter import SafetyStatus

    step = step_metrics(log, trial.goal, step_time, cost)
    t, d = np.asarray(log["t"]), ball_position(log)
    after = t >= step_time
    band = GOAL_BAND * abs(trial.goal - trial.d_start)
    reached = bool(np.any(np.abs(d[after] - trial.goal) <= band))
    status = np.asarray(log["safety_status"]).reshape(-1)
    stops = np.flatnonzero(status >= SafetyStatus.NON_FINITE)
    return TrialMetrics(
        step=step,
        overshoot=(overshoot(t, d, trial.goal, step_time, trial.d_start) if reached
                   else float("nan")),
        settling_time=settling_time(t, d, trial.goal, step_time, trial.d_start),
        reached_goal=reached,
        safety_stop_time=float(log["t"][stops[0]]) if stops.size else float("nan"),
        force_stop=bool(np.any(status == SafetyStatus.FORCE_STOP)),
        periods_after_step=int(np.count_nonzero(after)),
    )


@dataclass(frozen=True)
class TrialResult:
    """A trial, its log (ClosedLoop.log's arrays, plus on a simulated station with
    record_effort the arm's torques: arm_effort.ArmEffortRecorder) and its numbers."""

    trial: StepTrial
    log: dict[str, np.ndarray]
    metrics: TrialMetrics


def run_trial(base: Scenario, controller: Controller, trial: StepTrial, duration: float,
              step_time: float, cost: QuadraticCost, record_effort: bool = True,
              forward_model: ForwardModel | None = None) -> TrialResult:
    """Runs one trial of `controller` on `base` for `duration` s, the goal stepping at
    step_time; `cost` is the task cost of the trial's return. forward_model: predicts
    each period beside the loop, with the ModelMonitor (closed_loop's
    FORWARD_MODEL_LOG_FIELDS in the log; the rest of the log is the same)."""
    from drake_phri.experiments.arm_effort import ArmEffortRecorder
    from drake_phri.experiments.closed_loop import build_closed_loop, make_simulator
    from drake_phri.experiments.controllers import controller_system, policy_system

    sc = trial_scenario(base, trial, step_time)
    if isinstance(controller, Policy):
        system = policy_system(controller, sc, trial.index)
    else:
        system = controller_system(controller, sc, trial.index)
    loop = build_closed_loop(sc, system, forward_model=forward_model)
    if not duration > 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    simulator = make_simulator(loop)
    effort = None
    if record_effort and not sc.hardware:
        effort = ArmEffortRecorder(loop, sc.plant_config.time_step)
        effort.attach(simulator)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    simulator.AdvancePendingEvents()  # the decision at t = duration
    log = loop.log(simulator.get_context(), events_done=True)
    if effort is not None:
        log.update(effort.arrays())
    log = {k: np.asarray(v, dtype=float) for k, v in log.items()}
    return TrialResult(trial, log, trial_metrics(log, trial, step_time, cost))


def run_trials(base: Scenario, controller: Controller, trials: Sequence[StepTrial],
               duration: float, step_time: float, cost: QuadraticCost,
               record_effort: bool = True) -> list[TrialResult]:
    """run_trial for each trial, in order."""
    return [run_trial(base, controller, t, duration, step_time, cost, record_effort)
            for t in trials]


def quiet_safety_log() -> None:
    """Trial jobs count the SafetyFilter's stops in their logs; no warning per stop."""
    import logging

    logging.getLogger("drake_phri.safety").setLevel(logging.ERROR)
