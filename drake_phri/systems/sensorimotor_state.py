"""SensorimotorState: assembles the 7-vector s from the station's measurements."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from drake_phri.learning.vectors import STATE_NAMES
from drake_phri.systems import ports

__all__ = ["STATE_NAMES", "SensorimotorState", "assemble_state"]


def assemble_state(
    ee_pose: np.ndarray, wrist_wrench: np.ndarray, ball_measurement: np.ndarray, goal: float
) -> np.ndarray:
    """s = [x, z, theta, d - d*, d, d_dot, |tx| + |ty| + |tz|] (NaN in, NaN out per entry)."""
    x, z, theta = (float(v) for v in ee_pose[:3])
    d, d_dot = float(ball_measurement[0]), float(ball_measurement[1])
    tau = float(np.sum(np.abs(wrist_wrench[:3])))
    return np.array([x, z, theta, d - float(goal), d, d_dot, tau])


class SensorimotorState(LeafSystem):
    """The only place where the robot's state s is assembled, on sim and hardware.

    Input ports:
      ee_pose (3): [x, z, theta] of the end effector in the world (= robot base)
        frame, m and rad (pitch about world Y).
      wrist_wrench (6): [tx, ty, tz, fx, fy, fz] at the wrist F/T sensor, sensor
        frame, N m and N (uncalibrated: includes the plank's weight).
      ball_measurement (3): [d, d_dot, valid] from the ball vision (d scaled to
        [0, 1], d_dot in 1/s, valid in {0, 1}; on valid = 0 d, d_dot are the held
        last estimate, which s uses; the vision makes them NaN once it is too old).
      goal (1): the goal d* in [0, 1].

    Output ports:
      state (7): s = [x, z, theta, delta_d, d, d_dot, tau], delta_d = d - d*,
        tau = |tx| + |ty| + |tz| (N m). Direct feedthrough, no state.
      valid (1): 1 when every input entry is finite and the ball measurement is
        valid, else 0. A NaN input entry never raises: it shows up as NaN in the
        entries of s computed from it (the controllers then output zero).
    """

    def __init__(self) -> None:
        super().__init__()
        self._ee_pose = self.DeclareVectorInputPort(ports.EE_POSE, 3)
        self._wrist_wrench = self.DeclareVectorInputPort(ports.WRIST_WRENCH, 6)
        self._ball = self.DeclareVectorInputPort(ports.BALL_MEASUREMENT, 3)
        self._goal = self.DeclareVectorInputPort("goal", 1)
        self.DeclareVectorOutputPort("state", 7, self._calc_state)
        self.DeclareVectorOutputPort("valid", 1, self._calc_valid)

    def _inputs(self, context: Context) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        return (
            self._ee_pose.Eval(context),
            self._wrist_wrench.Eval(context),
            self._ball.Eval(context),
            float(self._goal.Eval(context)[0]),
        )

    def _calc_state(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(assemble_state(*self._inputs(context)))

    def _calc_valid(self, context: Context, output: BasicVector) -> None:
        ee_pose, wrench, ball, goal = self._inputs(context)
        finite = (
            np.all(np.isfinite(ee_pose))
            and np.all(np.isfinite(wrench))
            and np.all(np.isfinite(ball))
            and np.isfinite(goal)
        )
        output.SetAtIndex(0, 1.0 if finite and ball[2] == 1.0 else 0.0)
