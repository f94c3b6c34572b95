"""SafetyFilter: the last check between a controller and a station (sim or hardware)."""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiscreteValues,
    LeafSystem,
    ValueProducer,
)

from drake_phri.learning.actions import check_max_velocity
from drake_phri.systems import ports

LOGGER = logging.getLogger("drake_phri.safety")
# The status-change lines (logger drake_phri.safety): at most this many per kind (the
# new status: "changes to STALE") per LOG_WINDOW s of the filter's own clock (context
# time); the rest are counted, and one line per window says how many were not printed.
# Unlimited, a status flapping between OK and STALE at every update printed ~200 lines/s.
LOG_PER_WINDOW = 5
LOG_WINDOW = 1.0  # s, context time


class LogRateLimiter:
    """Rate-limits log lines per kind on a clock the caller passes (simulation time, so
    the printed lines do not depend on the wall clock).

    `log(t, kind, level, message, *args)` prints through `logger` the first `per_window`
    lines of `kind` in a window of `window` s opened by the first of them; the next
    one of the window prints a line saying that more are counted until the window
    ends, and the rest are only counted. `flush(t)` prints, for every kind whose window
    is over at t (all kinds with `final=True`), one line with how many were suppressed
    (at the highest level among them). `printed` and `suppressed` count per kind.
    """

    def __init__(
        self,
        logger: logging.Logger,
        per_window: int = LOG_PER_WINDOW,
        window: float = LOG_WINDOW,
    ):
        if per_window < 1 or not window > 0:
            raise ValueError("LogRateLimiter: per_window must be >= 1 and window > 0")
        self._logger = logger
        self._per_window = per_window
        self._window = float(window)
        # kind -> [window start, lines of the window, suppressed in it, their max level]
        self._windows: dict[str, list] = {}
        self.printed: dict[str, int] = {}
        self.suppressed: dict[str, int] = {}

    def log(self, t: float, kind: str, level: int, message: str, *args) -> None:
        self.flush(t)
        window = self._windows.get(kind)
        if window is None or t >= window[0] + self._window or t < window[0]:
            window = [t, 0, 0, logging.NOTSET]  # (time going back: a new simulation)
            self._windows[kind] = window
        window[1] += 1
        if window[1] <= self._per_window:
            self._logger.log(level, message, *args)
            self.printed[kind] = self.printed.get(kind, 0) + 1
            return
        window[2] += 1
        window[3] = max(window[3], level)
        self.suppressed[kind] = self.suppressed.get(kind, 0) + 1
        if window[2] == 1:
            self._logger.log(
                level,
                "t=%.3f safety: more %s until t=%.3f are counted, not printed",
                t,
                kind,
                window[0] + self._window,
            )

    def flush(self, t: float, final: bool = False) -> None:
        for kind, window in list(self._windows.items()):
            if final or t >= window[0] + self._window or t < window[0]:
                if window[2]:
                    self._logger.log(
                        window[3],
                        "t=%.3f safety: %d more %s in [%.3f, %.3f) s were not printed",
                        t,
                        window[2],
                        kind,
                        window[0],
                        window[0] + self._window,
                    )
                del self._windows[kind]


class SafetyStatus(enum.IntEnum):
    """Why the command is what it is (the `safety_status` output), worst wins."""

    OK = 0  # the action passes unchanged
    CLAMPED = 1  # the action exceeded xi and was clamped to it
    NON_FINITE = 2  # NaN/inf in the action or the wrench: zero command
    STALE = 3  # station status older than stale_after: zero command
    FORCE_STOP = 4  # wrist force above max_wrist_force (latched until reset): zero command


class SafetyFilter(LeafSystem):
    """Clamps the action to xi and zeroes it when something is wrong.

    Input ports:
      action (3): [x_dot, z_dot, theta_dot] from the controller (m/s, m/s, rad/s).
      wrist_wrench (6): [tx, ty, tz, fx, fy, fz] from the station (N m, N), sensor frame.
      status_age (1): seconds since the station's latest valid status (hardware
        station). Optional: left unconnected, status counts as fresh.
    Output ports:
      ee_velocity_command (3): the action clamped to +-max_velocity, or zero (see
        SafetyStatus); direct feedthrough, so every evaluation is checked.
      safety_status (1): the SafetyStatus code of the command.
    State: a latch, set by a periodic update (every update_period s) when
    |[fx, fy, fz]| > max_wrist_force, cleared only by reset_latch(). Every change of
    the status is logged (logger "drake_phri.safety") from that update: a change to a
    stop (NON_FINITE, STALE, FORCE_STOP) as a warning, others as info; at most
    `log_per_window` lines per new status per LOG_WINDOW s of context time, the rest
    counted and reported in one line per window (LogRateLimiter, `log_limiter`).
    """

    def __init__(
        self,
        max_velocity: Sequence[float],
        control_period: float,
        max_wrist_force: float,
        update_period: float = 0.005,
        log_per_window: int = LOG_PER_WINDOW,
    ):
        super().__init__()
        self._xi = check_max_velocity(max_velocity, "SafetyFilter")
        self._xi_floats = [float(x) for x in self._xi]
        if not control_period > 0 or not max_wrist_force > 0 or not update_period > 0:
            raise ValueError("control_period, max_wrist_force and update_period must be > 0")
        self.stale_after = 2.0 * float(control_period)  # s
        self.max_wrist_force = float(max_wrist_force)  # N
        self.log_limiter = LogRateLimiter(LOGGER, log_per_window, LOG_WINDOW)
        self._action = self.DeclareVectorInputPort("action", 3)
        self._wrench = self.DeclareVectorInputPort(ports.WRIST_WRENCH, 6)
        self._age = self.DeclareVectorInputPort(ports.STATUS_AGE, 1)
        # [latched (0/1), status code of the last update (-1 before the first)]
        self._state = self.DeclareDiscreteState([0.0, -1.0])
        self.DeclarePeriodicDiscreteUpdateEvent(update_period, 0.0, self._update)
        # evaluate() once per context, shared by both outputs and the update: in
        # simulation the command, read at every plant step, and the update, at the same
        # step, would otherwise each check the same inputs.
        inputs = (self._action, self._wrench, self._age)
        self._evaluation = self.DeclareCacheEntry(
            "command and status",
            ValueProducer(
                allocate=AbstractValue.Make((np.zeros(3), SafetyStatus.OK)).Clone,
                calc=self._calc_evaluation,
            ),
            {self.input_port_ticket(port.get_index()) for port in inputs} | {self.xd_ticket()},
        )
        self.DeclareVectorOutputPort(ports.EE_VELOCITY_COMMAND, 3, self._calc_command)
        self.DeclareVectorOutputPort("safety_status", 1, self._calc_status)

    def evaluate(self, context: Context) -> tuple[np.ndarray, SafetyStatus]:
        """(command, status) for the current inputs and latch."""
        # In simulation this runs at every plant step, where each NumPy or pydrake call
        # costs a few us: plain floats where they give the same numbers, few calls.
        latched = context.get_discrete_state(self._state).GetAtIndex(0) > 0.5
        wrench = self._wrench.Eval(context)
        if latched or _force_norm(wrench) > self.max_wrist_force:
            return np.zeros(3), SafetyStatus.FORCE_STOP
        if self._age.HasValue(context):
            age = self._age.Eval(context)[0]
            if not age <= self.stale_after:  # NaN counts as stale
                return np.zeros(3), SafetyStatus.STALE
        action = self._action.Eval(context).tolist()
        if not all(map(math.isfinite, action + wrench.tolist())):
            return np.zeros(3), SafetyStatus.NON_FINITE
        # min(max()) of finite floats = np.clip's
        clamped = [min(max(a, -xi), xi) for a, xi in zip(action, self._xi_floats, strict=True)]
        status = SafetyStatus.CLAMPED if clamped != action else SafetyStatus.OK
        return np.array(clamped), status

    def reset_latch(self, context: Context) -> None:
        """Clears a force stop (an operator's decision; nothing else clears it)."""
        context.get_mutable_discrete_state(self._state).SetAtIndex(0, 0.0)
        LOGGER.warning("t=%.3f safety: force-stop latch reset", context.get_time())

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        latched, last = context.get_discrete_state(self._state).get_value()
        _, status = self._evaluation.Eval(context)
        # Not latched yet, FORCE_STOP means the force is over the limit now.
        if status == SafetyStatus.FORCE_STOP and latched < 0.5:
            force = _force_norm(self._wrench.Eval(context))
            LOGGER.warning(
                "t=%.3f safety: wrist force %.1f N > %.1f N: stop (latched until reset)",
                context.get_time(),
                force,
                self.max_wrist_force,
            )
            latched = 1.0
        discrete_state.get_mutable_vector(self._state).SetAtIndex(0, latched)
        t = context.get_time()
        if last < 0:
            LOGGER.info("t=%.3f safety: starts %s", t, status.name)
        elif status != int(last):
            stop = status in (SafetyStatus.NON_FINITE, SafetyStatus.STALE, SafetyStatus.FORCE_STOP)
            self.log_limiter.log(
                t,
                f"changes to {status.name}",
                logging.WARNING if stop else logging.INFO,
                "t=%.3f safety: %s -> %s",
                t,
                SafetyStatus(int(last)).name,
                status.name,
            )
        else:
            self.log_limiter.flush(t)
        discrete_state.get_mutable_vector(self._state).SetAtIndex(1, float(status))

    def _calc_evaluation(self, context: Context, value: AbstractValue) -> None:
        value.set_value(self.evaluate(context))

    def _calc_command(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._evaluation.Eval(context)[0])

    def _calc_status(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector([float(self._evaluation.Eval(context)[1])])


def _force_norm(wrench: np.ndarray) -> float:
    """|[fx, fy, fz]| (N): np.linalg.norm's arithmetic (sqrt of the dot product)."""
    f = wrench[3:6]
    return math.sqrt(f.dot(f))
