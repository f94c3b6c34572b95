"""CartesianVelocityController: [x_dot, z_dot, theta_dot] -> joint targets via differential IK."""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsParameters
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import LeafSystem

from drake_phri.learning.actions import check_max_velocity
from drake_phri.station.diff_ik import DifferentialIk
from drake_phri.systems import ports

_KV = JacobianWrtVariable.kV
_ORIGIN = np.zeros(3)


def _pose_vector(X: RigidTransform) -> np.ndarray:
    return np.concatenate([X.translation(), RollPitchYaw(X.rotation()).vector()])


class CartesianVelocityController(LeafSystem):
    """Tracks an end-effector velocity command with Drake's differential IK QP.

    Every `period` seconds the (held) command is clamped to +-max_velocity (a
    non-finite command counts as zero), and the tool-frame pose of the current joint
    target q_d is moved by one period of it: x += x_dot h, z += z_dot h, pitch +=
    theta_dot h, while y, roll and yaw are set back to their initial values (so they
    are held with no drift). Drake's differential IK QP (joint position and velocity
    limits, joint centering toward q0 in the nullspace; DifferentialIk, which skips
    the solver when no limit binds) turns that pose step into a joint velocity v_d,
    and q_d += v_d h. When the IK finds no solution the target
    holds still. The joint-level controller tracks [q_d, v_d].

    Before each step q_d is brought back to within `max_tracking_error` (rad, per joint)
    of the measured joints: a joint held at its effort limit (the wrist against the
    partner's grip) would otherwise let q_d run away from it, so that the arm kept
    pushing at the limit long after the command had turned and the measured pose no
    longer answered the command (docs/learning.md, "the differential IK's wind-up").

    Input ports:
      ee_velocity_command (3): [x_dot (m/s), z_dot (m/s), theta_dot (rad/s)], world
        axes; theta is the pitch about world +Y.
      measured_arm_state (2n): [q (rad), v (rad/s)] of the arm, the control plant's
        joint order.
    Output ports:
      desired_state (2n): [q_d (rad), v_d (rad/s)], the control plant's joint order.
      desired_ee_pose (6): tool frame at q_d in world: [x, y, z (m), roll, pitch, yaw (rad)].
      clamped_command (3): the command after clamping (what the IK was asked for).
    """

    def __init__(
        self,
        control_plant: MultibodyPlant,
        tool_frame: Frame,
        q0: np.ndarray,
        max_velocity: np.ndarray,
        period: float,
        max_tracking_error: float,
        centering_gain: float = 1.0,
    ) -> None:
        super().__init__()
        self._plant = control_plant
        self._frame = tool_frame
        self._context = control_plant.CreateDefaultContext()
        n = control_plant.num_positions()
        if control_plant.num_velocities() != n:
            raise ValueError("CartesianVelocityController needs a plant with v = q_dot")
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (n,):
            raise ValueError(f"q0 has shape {q0.shape}, expected ({n},)")
        self._n = n
        self._zeros = np.zeros(n)
        self._h = float(period)
        if not (math.isfinite(max_tracking_error) and max_tracking_error > 0.0):
            raise ValueError(
                "CartesianVelocityController: max_tracking_error must be finite and > 0 rad, "
                f"got {max_tracking_error}"
            )
        self._max_error = float(max_tracking_error)
        self._max = check_max_velocity(max_velocity, "CartesianVelocityController")
        self._max_floats = [float(m) for m in self._max]

        control_plant.SetPositions(self._context, q0)
        # The positions self._context holds (set by the last update), as bytes: the next
        # update starts from them, so it need not set them (and recompute the
        # kinematics) again.
        self._q_in_context = q0.tobytes()
        self._world = control_plant.world_frame()
        X0 = tool_frame.CalcPoseInWorld(self._context)
        self._pose0 = _pose_vector(X0)  # y, roll, yaw are held at these values
        self._pose0_floats = self._pose0.tolist()

        p = DifferentialInverseKinematicsParameters(n, n)
        p.set_time_step(self._h)
        p.set_nominal_joint_position(q0)
        p.set_joint_centering_gain(centering_gain * np.eye(n))
        p.set_joint_position_limits(
            (control_plant.GetPositionLowerLimits(), control_plant.GetPositionUpperLimits())
        )
        p.set_joint_velocity_limits(
            (control_plant.GetVelocityLowerLimits(), control_plant.GetVelocityUpperLimits())
        )
        self._params = p
        self._ik = DifferentialIk(p)

        self._command = self.DeclareVectorInputPort(ports.EE_VELOCITY_COMMAND, 3)
        self._measured = self.DeclareVectorInputPort("measured_arm_state", 2 * n)
        self._xd = self.DeclareDiscreteState(np.concatenate([q0, np.zeros(n)]))
        self._pose = self.DeclareDiscreteState(self._pose0.copy())
        self._cmd = self.DeclareDiscreteState(np.zeros(3))
        self.DeclareStateOutputPort("desired_state", self._xd)
        self.DeclareStateOutputPort("desired_ee_pose", self._pose)
        self.DeclareStateOutputPort("clamped_command", self._cmd)
        self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._update)

    def control_plant(self) -> MultibodyPlant:
        """The arm model the IK runs on (kept alive by this system)."""
        return self._plant

    def clamp(self, command: np.ndarray) -> np.ndarray:
        """The command the controller tracks: clipped to the limits, zero if not finite."""
        u = np.asarray(command, dtype=float).reshape(-1)
        if u.shape != (3,):
            return np.zeros(3)
        return np.array(self._clamp_floats(u.tolist()))

    def _clamp_floats(self, u: list[float]) -> list[float]:
        if not math.isfinite(u[0] + u[1] + u[2]):
            return [0.0, 0.0, 0.0]
        m0, m1, m2 = self._max_floats  # min(max()) of finite floats = np.clip's
        return [min(max(u[0], -m0), m0), min(max(u[1], -m1), m1), min(max(u[2], -m2), m2)]

    def _desired_velocity(self, pose: list[float], u: list[float]) -> np.ndarray:
        """V_WE = [w; v] (world) that moves `pose` by the command in one period and
        brings y, roll and yaw back to their held values."""
        h = self._h
        _, y0, _, roll0, _, yaw0 = self._pose0_floats
        roll_dot = (roll0 - pose[3]) / h
        pitch_dot = u[2]
        yaw_dot = (yaw0 - pose[5]) / h
        # Angular velocity of R = Rz(yaw) Ry(pitch) Rx(roll) from the angle rates.
        sp, cp = math.sin(pose[4]), math.cos(pose[4])
        sy, cy = math.sin(pose[5]), math.cos(pose[5])
        w = (
            cy * cp * roll_dot - sy * pitch_dot,
            sy * cp * roll_dot + cy * pitch_dot,
            -sp * roll_dot + yaw_dot,
        )
        return np.array([*w, u[0], (y0 - pose[1]) / h, u[1]])

    def _update(self, context, discrete_state) -> None:
        # Runs every plant step (100 Hz) in simulation, where each NumPy or pydrake call
        # costs a few us: plain floats where they give the same numbers, few calls.
        u = self._command.Eval(context).tolist()
        u = self._clamp_floats(u) if len(u) == 3 else [0.0, 0.0, 0.0]
        n, h = self._n, self._h
        state = context.get_discrete_state()
        q = state.get_value(self._xd)[:n]
        pose = state.get_value(self._pose).tolist()  # tool pose at q
        plant, ctx, frame, world = self._plant, self._context, self._frame, self._world
        q_measured = self._measured.Eval(context)[:n]
        error = q - q_measured
        if np.all(np.isfinite(q_measured)) and np.max(np.abs(error)) > self._max_error:
            q = q_measured + np.clip(error, -self._max_error, self._max_error)
            plant.SetPositions(ctx, q)
            self._q_in_context = q.tobytes()
            pose = _pose_vector(frame.CalcPoseInWorld(ctx)).tolist()
        V = self._desired_velocity(pose, u)
        if q.tobytes() != self._q_in_context:
            plant.SetPositions(ctx, q)
        J = plant.CalcJacobianSpatialVelocity(ctx, _KV, frame, _ORIGIN, world, world)
        v, solved = self._ik.solve(q, V, J)
        if not solved:
            v = self._zeros
        q_next = q + h * v
        plant.SetPositions(ctx, q_next)
        self._q_in_context = q_next.tobytes()
        xd = discrete_state.get_mutable_value(self._xd)
        xd[:n] = q_next
        xd[n:] = v
        discrete_state.get_mutable_value(self._pose)[:] = _pose_vector(
            frame.CalcPoseInWorld(ctx)
        )
        discrete_state.get_mutable_value(self._cmd)[:] = u
