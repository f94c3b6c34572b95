"""JtCartesianResponse: the PR2's JT Cartesian controller (l_cart) as seen from outside.

The stock controller (robot_mechanism_controllers' JTCartesianController, started by
pr2_jt_controllers.launch; ../shared/reference/PR2_ROS_FACTS.md) is a Cartesian spring
at the tool frame: it pulls the hand toward a first-order filtered pose setpoint with
the stiffness cart_gains (800 N/m, 80 N m/rad), so an external load displaces the hand
by load / stiffness. At start its setpoint is the current pose; when setpoints stop it
holds the last one. The fake PR2 (`drake-phri emulate-pr2`) puts this response on top
of the simulated station's velocity interface: the twist drives the measured pose
toward the filtered setpoint plus the load's compliance displacement.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from drake_phri.learning.actions import check_max_velocity
from drake_phri.learning.vectors import DEFAULT_XI
from drake_phri.systems import ports

# The stock cart_gains' p terms: translation (N/m) and rotation (N m/rad).
TRANSLATION_STIFFNESS = 800.0
ROTATION_STIFFNESS = 80.0
# pose_command_filter 0.01 at 1 kHz: a first-order filter of time constant ~0.1 s.
FILTER_TIME = 0.1
# 1/s: the twist is GAIN (target - measured), a 0.05 s tracking time constant.
GAIN = 1.0 / 0.05
PERIOD = 0.01  # s, the discrete update
# S's origin in the tool frame (m, tool axes): 0.18 m behind it along x
# (docs/hardware_protocol.md). The controller's spring acts at the tool frame, so the
# load's torque is taken about the tool frame's origin.
SENSOR_OFFSET = (-0.18, 0.0, 0.0)
SETPOINT = "setpoint"


def _rot_y(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def compliance_displacement(
    pose: Sequence[float],
    wrench: Sequence[float],
    stiffness: Sequence[float] = (TRANSLATION_STIFFNESS, ROTATION_STIFFNESS),
    sensor_offset: Sequence[float] = SENSOR_OFFSET,
) -> np.ndarray:
    """[dx (m), dz (m), dtheta (rad)]: how far the load moves the hand from its setpoint.
    pose: [x, z, theta] measured; wrench: [tx, ty, tz, fx, fy, fz] (N m, N), the load
    on the sensor in S about S's origin. The force is rotated into base_link by theta
    (S's axes are the tool frame's) over the translation stiffness; the torque about
    the tool frame's origin, about Y, over the rotation stiffness."""
    w = np.asarray(wrench, dtype=float)
    torque_S, force_S = w[:3], w[3:]
    # About the tool frame's origin: t_T = t_S + p_TS x f (p_TS = S's origin from T).
    torque_T = torque_S + np.cross(np.asarray(sensor_offset, dtype=float), force_S)
    force_W = _rot_y(float(pose[2])) @ force_S
    k_trans, k_rot = (float(k) for k in stiffness)
    return np.array([force_W[0] / k_trans, force_W[2] / k_trans, torque_T[1] / k_rot])


class JtCartesianResponse(LeafSystem):
    """The JT Cartesian controller's compliant response over a velocity interface.

    Input ports:
      setpoint (4): [x (m), z (m), theta (rad), flag] in base_link (theta the pitch
        about +Y); flag 1 = a setpoint has arrived, 0 = none yet (the pose setpoint
        is then the measured pose at initialization).
      ee_pose (3): [x (m), z (m), theta (rad)] measured, base_link.
      wrist_wrench (6): [tx, ty, tz (N m), fx, fy, fz (N)], the load on the sensor in
        the sensor frame S (docs/hardware_protocol.md).
    Output ports:
      ee_velocity_command (3): [x_dot (m/s), z_dot (m/s), theta_dot (rad/s)], base
        axes: gain (target - measured), clipped to +-max_velocity, held between updates.

    Every `period` s: the filtered setpoint and the filtered compliance displacement
    (compliance_displacement; both first-order, time constant `filter_time`; the
    displacement starts at 0, so the load comes in smoothly) make the target. A
    non-finite setpoint or load is not used (the filter holds).
    """

    def __init__(
        self,
        max_velocity: Sequence[float] = DEFAULT_XI,
        stiffness: Sequence[float] = (TRANSLATION_STIFFNESS, ROTATION_STIFFNESS),
        filter_time: float = FILTER_TIME,
        gain: float = GAIN,
        period: float = PERIOD,
        sensor_offset: Sequence[float] = SENSOR_OFFSET,
    ) -> None:
        super().__init__()
        self._xi = check_max_velocity(max_velocity, "JtCartesianResponse")
        self._stiffness = tuple(float(k) for k in stiffness)
        for name, value in (("filter_time", filter_time), ("gain", gain), ("period", period)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"JtCartesianResponse: {name} must be > 0, got {value}")
        k = self._stiffness
        if len(k) != 2 or not all(np.isfinite(k)) or min(k) <= 0:
            raise ValueError(f"JtCartesianResponse: stiffness needs 2 values > 0, got {stiffness}")
        self._alpha = 1.0 - np.exp(-period / filter_time)
        self._gain = float(gain)
        self._offset = np.asarray(sensor_offset, dtype=float)
        self._setpoint = self.DeclareVectorInputPort(SETPOINT, 4)
        self._pose = self.DeclareVectorInputPort(ports.EE_POSE, 3)
        self._wrench = self.DeclareVectorInputPort(ports.WRIST_WRENCH, 6)
        # [filtered setpoint (3), filtered load displacement (3), twist (3)]
        self._state = self.DeclareDiscreteState(9)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            ports.EE_VELOCITY_COMMAND, 3, self._calc_twist, {self.xd_ticket()}
        )

    def _initialize(self, context: Context, state: DiscreteValues) -> None:
        pose = np.asarray(self._pose.Eval(context), dtype=float)
        state.set_value(0, np.concatenate([pose, np.zeros(6)]))

    def _update(self, context: Context, state: DiscreteValues) -> None:
        x = context.get_discrete_state(0).CopyToVector()
        setpoint_f, load_f = x[:3], x[3:6]
        pose = np.asarray(self._pose.Eval(context), dtype=float)
        setpoint = np.asarray(self._setpoint.Eval(context), dtype=float)
        if setpoint[3] >= 0.5 and np.all(np.isfinite(setpoint[:3])):
            setpoint_f = setpoint_f + self._alpha * (setpoint[:3] - setpoint_f)
        load = compliance_displacement(
            pose, self._wrench.Eval(context), self._stiffness, self._offset
        )
        if np.all(np.isfinite(load)):
            load_f = load_f + self._alpha * (load - load_f)
        twist = self._gain * (setpoint_f + load_f - pose)
        if not np.all(np.isfinite(twist)):
            twist = np.zeros(3)
        twist = np.clip(twist, -self._xi, self._xi)
        state.set_value(0, np.concatenate([setpoint_f, load_f, twist]))

    def _calc_twist(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(0).CopyToVector()[6:])
