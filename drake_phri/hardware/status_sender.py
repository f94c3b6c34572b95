"""PhriStatusSender: a station's measurements as the protocol's LCM status messages."""

from __future__ import annotations

from drake import lcmt_force_torque, lcmt_robot_state
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem

from drake_phri.hardware.lcm_messages import (
    STATUS_MESSAGES,
    ball_measurement_message,
    robot_status_message,
    wrist_wrench_message,
)
from drake_phri.systems import ports


class PhriStatusSender(LeafSystem):
    """The robot side of the status channels (docs/hardware_protocol.md).

    Input ports:
      ee_pose (3): [x, z, theta] (m, m, rad), base frame.
      wrist_wrench (6): [tx, ty, tz, fx, fy, fz] (N m, N), F/T sensor frame.
      ball_measurement (3): [d, d_dot, valid] (1, 1/s, 0/1).
    Output ports (abstract messages for LcmPublisherSystems with PySerializer):
      robot_status (lcmt_robot_state: x, z, theta), wrist_wrench (lcmt_force_torque),
      ball_measurement (lcmt_robot_state: d, d_dot, valid; d = d_dot = 0 when
      valid = 0). Timestamps: context time in us (the robot's clock).
    Values are sent as they are (a NaN stays NaN: the controller must reject it).
    """

    def __init__(self):
        super().__init__()
        self._pose = self.DeclareVectorInputPort(ports.EE_POSE, 3)
        self._wrench = self.DeclareVectorInputPort(ports.WRIST_WRENCH, 6)
        self._ball = self.DeclareVectorInputPort(ports.BALL_MEASUREMENT, 3)
        status, wrench, ball = STATUS_MESSAGES
        self.DeclareAbstractOutputPort(
            status, lambda: AbstractValue.Make(lcmt_robot_state()), self._calc_status
        )
        self.DeclareAbstractOutputPort(
            wrench, lambda: AbstractValue.Make(lcmt_force_torque()), self._calc_wrench
        )
        self.DeclareAbstractOutputPort(
            ball, lambda: AbstractValue.Make(lcmt_robot_state()), self._calc_ball
        )

    @staticmethod
    def _utime(context: Context) -> int:
        return int(round(context.get_time() * 1e6))

    def _calc_status(self, context: Context, output: AbstractValue) -> None:
        output.set_value(robot_status_message(self._utime(context), self._pose.Eval(context)))

    def _calc_wrench(self, context: Context, output: AbstractValue) -> None:
        output.set_value(wrist_wrench_message(self._utime(context), self._wrench.Eval(context)))

    def _calc_ball(self, context: Context, output: AbstractValue) -> None:
        d, d_dot, valid = (float(v) for v in self._ball.Eval(context))
        values = (d, d_dot, 1.0) if valid == 1.0 else (0.0, 0.0, 0.0)
        output.set_value(ball_measurement_message(self._utime(context), values))
