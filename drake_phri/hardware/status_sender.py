"""PhriStatusSender: a station's measurements as the protocol's LCM status messages."""

from __future__ import annotations

from drake import lcmt_force_torque, lcmt_robot_state
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem

from drake_phri.hardware.lcm_messages import BALL_NAMES, POSE_NAMES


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
        self._pose = self.DeclareVectorInputPort("ee_pose", 3)
        self._wrench = self.DeclareVectorInputPort("wrist_wrench", 6)
        self._ball = self.DeclareVectorInputPort("ball_measurement", 3)
        self.DeclareAbstractOutputPort(
            "robot_status", lambda: AbstractValue.Make(lcmt_robot_state()), self._calc_status
        )
        self.DeclareAbstractOutputPort(
            "wrist_wrench", lambda: AbstractValue.Make(lcmt_force_torque()), self._calc_wrench
        )
        self.DeclareAbstractOutputPort(
            "ball_measurement", lambda: AbstractValue.Make(lcmt_robot_state()), self._calc_ball
        )

    @staticmethod
    def _utime(context: Context) -> int:
        return int(round(context.get_time() * 1e6))

    @staticmethod
    def _named(utime: int, names, values) -> lcmt_robot_state:
        message = lcmt_robot_state()
        message.utime = utime
        message.num_joints = len(names)
        message.joint_name = list(names)
        message.joint_position = [float(v) for v in values]
        return message

    def _calc_status(self, context: Context, output: AbstractValue) -> None:
        pose = self._pose.Eval(context)
        output.set_value(self._named(self._utime(context), POSE_NAMES, pose))

    def _calc_wrench(self, context: Context, output: AbstractValue) -> None:
        tx, ty, tz, fx, fy, fz = (float(v) for v in self._wrench.Eval(context))
        message = lcmt_force_torque()
        message.timestamp = self._utime(context)
        message.fx, message.fy, message.fz = fx, fy, fz
        message.tx, message.ty, message.tz = tx, ty, tz
        output.set_value(message)

    def _calc_ball(self, context: Context, output: AbstractValue) -> None:
        d, d_dot, valid = (float(v) for v in self._ball.Eval(context))
        values = (d, d_dot, 1.0) if valid == 1.0 else (0.0, 0.0, 0.0)
        output.set_value(self._named(self._utime(context), BALL_NAMES, values))
