"""Step-response metrics of a ball trajectory d(t) after a goal step, and the return.

All functions take the logged times t (s), the ball position d (scaled, [0, 1]) and the
goal d* after the step; `t_step` is when the goal stepped and `d_start` where the ball was
then (the step size is |d* - d_start|).

  overshoot         max(0, max_{t >= t_step} sign (d - d*)) / |d* - d_start| * 100 (%),
                    sign = the step's direction.
  settling_time     the first time after t_step from which |d - d*| stays within
                    band * |d* - d_start| (default band 0.05, the 5 % band) to the end of
                    the log, minus t_step; nan if it is outside at the end.
  steady_state_error  mean |d - d*| over the last `tail` seconds of the log.
  trial_return      sum over the control periods of c(s_k) (the task cost; lower is
                    better), optionally discounted by gamma^k; a period without an
                    estimate (d NaN after a vision gap) is charged the last defined c.
  true_state_return the same sum on the true ball state: s_k with its delta_d, d and
                    d_dot replaced by the simulated ball's (true_states). The return
                    charges the estimate the robot saw, so a smoother velocity estimate
                    lowers it whatever the control; this one compares estimators.
  mean_force        the mean norm of the force part [fx, fy, fz] of a wrench log (N).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from drake_phri.learning.costs import QuadraticCost


def _check(t: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    d = np.asarray(d, dtype=float)
    if t.ndim != 1 or d.shape != t.shape or t.size < 2:
        raise ValueError(
            f"metrics: t and d must be 1-D of the same length >= 2, got {t.shape}, {d.shape}"
        )
    if np.any(np.diff(t) <= 0):
        raise ValueError("metrics: times t must increase")
    return t, d


def overshoot(t, d, goal: float, t_step: float, d_start: float) -> float:
    """Overshoot beyond the goal in the step's direction, % of the step size."""
    t, d = _check(t, d)
    size = goal - d_start
    if abs(size) < 1e-12:
        raise ValueError("metrics: the step size |goal - d_start| is zero")
    after = d[t >= t_step]
    beyond = np.max(np.sign(size) * (after - goal)) if after.size else 0.0
    return float(max(0.0, beyond) / abs(size) * 100.0)


def settling_time(t, d, goal: float, t_step: float, d_start: float, band: float = 0.05) -> float:
    """Time after t_step until |d - goal| stays within band * step size; nan if never."""
    return settling_time_abs(t, d, goal, t_step, band * abs(goal - d_start))


def settling_time_abs(t, d, goal: float, t_step: float, tolerance: float) -> float:
    """Time after t_step until |d - goal| stays within `tolerance`; nan if never."""
    t, d = _check(t, d)
    mask = t >= t_step
    tt, err = t[mask], np.abs(d[mask] - goal)
    if tt.size == 0 or err[-1] > tolerance:
        return float("nan")
    outside = np.flatnonzero(err > tolerance)
    k = 0 if outside.size == 0 else outside[-1] + 1
    return float(tt[k] - t_step)


def steady_state_error(t, d, goal: float, tail: float = 3.0) -> float:
    """Mean |d - goal| over the last `tail` seconds."""
    t, d = _check(t, d)
    mask = t >= t[-1] - tail
    return float(np.mean(np.abs(d[mask] - goal)))


def trial_return(states: np.ndarray, cost: QuadraticCost, gamma: float = 1.0) -> float:
    """sum_k gamma^k c(s_k) over the logged states (7 columns) of one trial.

    A period without a state estimate (the vision lost the ball for longer than its
    hold time, so d is NaN) is charged the cost of the last period that had one: the task
    is as far from done as it was last seen. Periods before the first estimate are not
    charged; a log with no estimate at all has no return (NaN). So the return is defined
    whenever the camera drops samples."""
    s = np.asarray(states, dtype=float)
    if s.ndim != 2 or s.shape[1] != 7:
        raise ValueError(f"metrics: states must be (K, 7), got {s.shape}")
    c = np.asarray(cost(s), dtype=float)
    defined = np.isfinite(c)
    if not defined.any():
        return float("nan")
    if not defined.all():
        last = np.maximum.accumulate(np.where(defined, np.arange(len(c)), -1))
        c = np.where(last >= 0, c[np.maximum(last, 0)], 0.0)
    return float(np.sum(c * gamma ** np.arange(len(c))))


def true_states(states: np.ndarray, true_ball_state: np.ndarray, goal: float) -> np.ndarray:
    """The logged states (K, 7) with delta_d, d, d_dot (columns 3:6) replaced by the true
    ball's [d - goal, d, d_dot] from true_ball_state (K, 2) at the same instants."""
    s = np.array(states, dtype=float)
    ball = np.asarray(true_ball_state, dtype=float)
    if s.ndim != 2 or s.shape[1] != 7 or ball.shape != (len(s), 2):
        raise ValueError(
            f"metrics: states must be (K, 7) and true_ball_state (K, 2), got {s.shape}, "
            f"{ball.shape}"
        )
    s[:, 3] = ball[:, 0] - goal
    s[:, 4] = ball[:, 0]
    s[:, 5] = ball[:, 1]
    return s


def mean_force(wrench: np.ndarray) -> float:
    """Mean norm of [fx, fy, fz] (columns 3:6) of a (K, 6) wrench log, N."""
    w = np.asarray(wrench, dtype=float)
    if w.ndim != 2 or w.shape[1] != 6:
        raise ValueError(f"metrics: wrench must be (K, 6), got {w.shape}")
    return float(np.mean(np.linalg.norm(w[:, 3:6], axis=1)))


@dataclass
class StepMetrics:
    """The metrics of one goal-step trial."""

    overshoot: float  # % of the step
    settling_time: float  # s to the 5 % band (nan: not settled)
    steady_state_error: float  # scaled d units
    mean_force: float  # N, the human's force on the plank (nan if not logged)
    trial_return: float  # sum of c(s_k), lower is better
    settled_within: float  # s until |d - d*| stays <= abs_tolerance (nan: not settled)
    true_state_return: float  # the same sum on the true ball state (nan: not logged)

    def as_dict(self) -> dict:
        return asdict(self)


def ball_position(log: dict) -> np.ndarray:
    """d per logged period: the true ball position when logged (simulation), else the
    measured one in s."""
    if "true_ball_state" in log:
        return np.asarray(log["true_ball_state"], dtype=float)[:, 0]
    return np.asarray(log["s"], dtype=float)[:, 4]


def step_metrics(
    log: dict,
    goal: float,
    t_step: float,
    cost: QuadraticCost,
    band: float = 0.05,
    abs_tolerance: float = 0.05,
    tail: float = 3.0,
) -> StepMetrics:
    """All metrics of a closed-loop log (ClosedLoop.log: t, s, true_ball_state, human_force).

    d is the true ball position when logged (else the measured one in s); the step starts
    from d at the first sample at or after t_step.
    """
    t = np.asarray(log["t"], dtype=float)
    d = ball_position(log)
    k0 = int(np.searchsorted(t, t_step))
    d_start = float(d[min(k0, len(d) - 1)])
    force = mean_force(log["human_force"]) if "human_force" in log else float("nan")
    after = t >= t_step
    states = np.asarray(log["s"])[after]
    true_return = float("nan")
    if "true_ball_state" in log:
        true_ball = np.asarray(log["true_ball_state"])[after]
        true_return = trial_return(true_states(states, true_ball, goal), cost)
    return StepMetrics(
        overshoot=overshoot(t, d, goal, t_step, d_start),
        settling_time=settling_time(t, d, goal, t_step, d_start, band),
        steady_state_error=steady_state_error(t, d, goal, tail),
        mean_force=force,
        trial_return=trial_return(states, cost),
        settled_within=settling_time_abs(t, d, goal, t_step, abs_tolerance),
        true_state_return=true_return,
    )
