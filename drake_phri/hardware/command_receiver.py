"""PhriCommandReceiver: the robot side's twist command, validated, with a watchdog."""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State

from drake_phri.hardware.lcm_messages import MessageError, decode_twist_command
from drake_phri.learning.actions import check_max_velocity
from drake_phri.systems import ports

LOGGER = logging.getLogger("drake_phri.robot")
COMMAND_RECEIVED = "command_received"  # output: 1 once a valid command has arrived


@dataclass(frozen=True)
class CommandState:
    seq: int = 0  # sequence number of the latest message processed
    utime: int = -1  # controller timestamp of the latest valid command, us
    twist: tuple = (0.0, 0.0, 0.0)  # the latest valid twist
    receipt_time: float = -math.inf  # context time at which it arrived
    num_rejected: int = 0
    timed_out: bool = True  # the watchdog's state at the last update (for logging)


class PhriCommandReceiver(LeafSystem):
    """What a robot-side bridge does with the command channel (docs/hardware_protocol.md).

    Input port:
      command_bytes (abstract): the (seq, bytes) history of an LcmSubscriberSystem with
        RawLcmHistorySerializer on the command channel.
    Output port:
      ee_velocity_command (3): [x_dot, z_dot, theta_dot] (m/s, m/s, rad/s), base frame:
        the latest valid command, or zero when none arrived for `command_timeout` s.
      command_received (1): 1 once a valid command has arrived (the run has started).
    Every `period` s each new message is decoded and validated (type, entry names,
    finite, |value| <= max_velocity, utime later than the last valid one while the
    stream is live); an invalid one is dropped and logged (logger "drake_phri.robot").
    Once the watchdog has fired (no valid command for `command_timeout` s) the utime
    order starts afresh: the next valid command is accepted whatever its utime, so a
    restarted controller (utime from 0 again) is followed.
    """

    def __init__(self, max_velocity: Sequence[float], command_timeout: float, period: float):
        super().__init__()
        self._xi = check_max_velocity(max_velocity, "PhriCommandReceiver")
        if not command_timeout > 0 or not period > 0:
            raise ValueError("command_timeout and period must be > 0")
        self._timeout = float(command_timeout)
        self._input = self.DeclareAbstractInputPort("command_bytes", AbstractValue.Make(()))
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(CommandState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            ports.EE_VELOCITY_COMMAND,
            3,
            self._calc,
            {self.time_ticket(), self.abstract_state_ticket(self._state_index)},
        )

        self.DeclareVectorOutputPort(
            COMMAND_RECEIVED,
            1,
            self._calc_received,
            {self.abstract_state_ticket(self._state_index)},
        )

    def command_state(self, context: Context) -> CommandState:
        return context.get_abstract_state(self._state_index).get_value()

    def _update(self, context: Context, state: State) -> None:
        current = self.command_state(context)
        t = context.get_time()
        for seq, raw in self._input.Eval(context):
            if seq <= current.seq:
                continue
            current = replace(current, seq=seq)
            try:
                decoded = decode_twist_command(raw, self._xi)
                if decoded.utime <= current.utime:
                    if t - current.receipt_time <= self._timeout:
                        raise MessageError(
                            "bad_utime", f"utime {decoded.utime} us not increasing"
                        )
                    # The watchdog has fired: a controller that restarted (its utime
                    # counts from 0 at every run) starts a new stream.
                    LOGGER.info(
                        "t=%.3f new command stream: utime %d us after %d us, %.3f s after "
                        "the last valid command",
                        t, decoded.utime, current.utime, t - current.receipt_time,
                    )  # fmt: skip
            except MessageError as err:
                current = replace(current, num_rejected=current.num_rejected + 1)
                LOGGER.warning("t=%.3f command rejected: %s", t, err)
                continue
            twist = tuple(float(v) for v in decoded.values)
            current = replace(current, utime=decoded.utime, twist=twist, receipt_time=t)
        timed_out = t - current.receipt_time > self._timeout
        if timed_out != current.timed_out:
            if timed_out:
                LOGGER.warning("t=%.3f no valid command for %.3f s: zero twist", t, self._timeout)
            else:
                LOGGER.info("t=%.3f commands resumed", t)
            current = replace(current, timed_out=timed_out)
        state.get_mutable_abstract_state(self._state_index).set_value(current)

    def _calc_received(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self.command_state(context).receipt_time > -math.inf))

    def _calc(self, context: Context, output: BasicVector) -> None:
        current = self.command_state(context)
        if context.get_time() - current.receipt_time > self._timeout:
            output.SetZero()
        else:
            output.SetFromVector(np.array(current.twist))
