"""PhriCommandSender: the end-effector twist command as an LCM message."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from drake import lcmt_robot_state
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem

from drake_phri.hardware.lcm_messages import twist_command_message
from drake_phri.learning.actions import check_max_velocity
from drake_phri.systems import ports


class PhriCommandSender(LeafSystem):
    """Packs the twist command into an lcmt_robot_state for an LcmPublisherSystem.

    Input ports:
      ee_velocity_command (3): [x_dot, z_dot, theta_dot] (m/s, m/s, rad/s), base frame.
      status_age (1): seconds since the latest valid robot status (PhriStatusReceiver).
    Output port:
      lcmt_robot_state (abstract): utime = context time in us; entries x_dot, z_dot,
        theta_dot. The twist is clamped to +-max_velocity, and is zero when any input is
        non-finite or status_age > status_timeout (this station's own dead-man check;
        the SafetyFilter upstream makes the same decisions and reports them).
    """

    def __init__(self, max_velocity: Sequence[float], status_timeout: float):
        super().__init__()
        self._xi = check_max_velocity(max_velocity, "PhriCommandSender")
        self._status_timeout = float(status_timeout)
        self._command = self.DeclareVectorInputPort(ports.EE_VELOCITY_COMMAND, 3)
        self._age = self.DeclareVectorInputPort(ports.STATUS_AGE, 1)
        self.DeclareAbstractOutputPort(
            "lcmt_robot_state", lambda: AbstractValue.Make(lcmt_robot_state()), self._calc
        )

    def twist(self, context: Context) -> np.ndarray:
        """The twist that is sent, after the checks above."""
        command = self._command.Eval(context)
        age = self._age.Eval(context)[0]
        if not np.all(np.isfinite(command)) or not age <= self._status_timeout:
            return np.zeros(3)
        return np.clip(command, -self._xi, self._xi)

    def _calc(self, context: Context, output: AbstractValue) -> None:
        utime = int(round(context.get_time() * 1e6))
        output.set_value(twist_command_message(utime, self.twist(context)))
