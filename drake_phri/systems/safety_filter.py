"""SafetyFilter: the last check between a controller and a station (sim or hardware)."""

from __future__ import annotations

import enum
import logging
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

LOGGER = logging.getLogger("drake_phri.safety")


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
    stop (NON_FINITE, STALE, FORCE_STOP) as a warning, others as info.
    """

    def __init__(
        self,
        max_velocity: Sequence[float],
        control_period: float,
        max_wrist_force: float,
        update_period: float = 0.005,
    ):
        super().__init__()
        self._xi = np.asarray(max_velocity, dtype=float)
        if self._xi.shape != (3,) or not np.all(self._xi > 0):
            raise ValueError(f"max_velocity: needs 3 positive values, got {max_velocity}")
        if not control_period > 0 or not max_wrist_force > 0 or not update_period > 0:
            raise ValueError("control_period, max_wrist_force and update_period must be > 0")
        self.stale_after = 2.0 * float(control_period)  # s
        self.max_wrist_force = float(max_wrist_force)  # N
        self._action = self.DeclareVectorInputPort("action", 3)
        self._wrench = self.DeclareVectorInputPort("wrist_wrench", 6)
        self._age = self.DeclareVectorInputPort("status_age", 1)
        # [latched (0/1), status code of the last update (-1 before the first)]
        self._state = self.DeclareDiscreteState([0.0, -1.0])
        self.DeclarePeriodicDiscreteUpdateEvent(update_period, 0.0, self._update)
        self.DeclareVectorOutputPort("ee_velocity_command", 3, self._calc_command)
        self.DeclareVectorOutputPort("safety_status", 1, self._calc_status)

    def evaluate(self, context: Context) -> tuple[np.ndarray, SafetyStatus]:
        """(command, status) for the current inputs and latch."""
        latched = context.get_discrete_state(self._state).get_value()[0] > 0.5
        if latched or self._over_force(context):
            return np.zeros(3), SafetyStatus.FORCE_STOP
        if self._age.HasValue(context):
            age = self._age.Eval(context)[0]
            if not age <= self.stale_after:  # NaN counts as stale
                return np.zeros(3), SafetyStatus.STALE
        action = self._action.Eval(context)
        if not (np.all(np.isfinite(action)) and np.all(np.isfinite(self._wrench.Eval(context)))):
            return np.zeros(3), SafetyStatus.NON_FINITE
        clamped = np.clip(action, -self._xi, self._xi)
        if np.any(clamped != action):
            return clamped, SafetyStatus.CLAMPED
        return clamped, SafetyStatus.OK

    def reset_latch(self, context: Context) -> None:
        """Clears a force stop (an operator's decision; nothing else clears it)."""
        context.get_mutable_discrete_state(self._state).SetAtIndex(0, 0.0)
        LOGGER.warning("t=%.3f safety: force-stop latch reset", context.get_time())

    def _over_force(self, context: Context) -> bool:
        force = np.linalg.norm(self._wrench.Eval(context)[3:6])
        return bool(force > self.max_wrist_force)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        latched, last = context.get_discrete_state(self._state).get_value()
        if self._over_force(context) and latched < 0.5:
            force = np.linalg.norm(self._wrench.Eval(context)[3:6])
            LOGGER.warning(
                "t=%.3f safety: wrist force %.1f N > %.1f N: stop (latched until reset)",
                context.get_time(),
                force,
                self.max_wrist_force,
            )
            latched = 1.0
        discrete_state.get_mutable_vector(self._state).SetAtIndex(0, latched)
        _, status = self.evaluate(context)
        if last < 0:
            LOGGER.info("t=%.3f safety: starts %s", context.get_time(), status.name)
        elif status != int(last):
            stop = status in (SafetyStatus.NON_FINITE, SafetyStatus.STALE, SafetyStatus.FORCE_STOP)
            LOGGER.log(
                logging.WARNING if stop else logging.INFO,
                "t=%.3f safety: %s -> %s",
                context.get_time(),
                SafetyStatus(int(last)).name,
                status.name,
            )
        discrete_state.get_mutable_vector(self._state).SetAtIndex(1, float(status))

    def _calc_command(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self.evaluate(context)[0])

    def _calc_status(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector([float(self.evaluate(context)[1])])
