"""DifferentialIk: Drake's differential IK QP, solved in closed form when no bound binds."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsParameters,
    DifferentialInverseKinematicsStatus,
    DoDifferentialInverseKinematics,
)

_SOLVED = DifferentialInverseKinematicsStatus.kSolutionFound


class DifferentialIk:
    """The joint velocity v of DoDifferentialInverseKinematics(q, 0, V, J, parameters).

    Drake's QP (v = q_dot, no acceleration limits, all 6 rows of V constrained):
        min -100 alpha + |P (v - K (q0 - q))|^2,  P a basis of ker(J)^T,
        s.t. J v = alpha V, 0 <= alpha <= 1, joint position limits (over one step h)
        and joint velocity limits (boxes on v); the parameters must add no other
        velocity constraint (AddLinearVelocityConstraint).
    With J of full row rank, the problem without the boxes has the one solution
    alpha = 1, v* = c + J^T (J J^T)^-1 (V - J c), c = K (q0 - q): the exact
    motion V plus the centering term projected on ker(J). When v* lies inside the
    boxes (checked as q + h v* and v* within the limits, which differs from the QP's
    form only by rounding) it solves the QP too (the boxes only remove points), so it
    is returned without building and solving the QP (one 6 x 6 solve instead of
    ~100 us of OSQP); otherwise, or when J J^T is singular or V is not met to 1e-9,
    Drake's solver runs. Its answer matches v* to ~1e-15 (tests/station/test_diff_ik.py).

    solve() returns (v, True) or (None, False) when Drake finds no solution or is
    stuck (alpha below the parameters' stuck threshold). `fallbacks` counts Drake's runs.
    """

    def __init__(self, parameters: DifferentialInverseKinematicsParameters) -> None:
        n = parameters.get_num_positions()
        if parameters.get_num_velocities() != n:
            raise ValueError("DifferentialIk needs v = q_dot")
        if parameters.get_joint_acceleration_limits() is not None:
            raise ValueError("DifferentialIk: no closed form with joint acceleration limits")
        if not np.all(parameters.get_end_effector_velocity_flag()):
            raise ValueError("DifferentialIk: all 6 rows of V must be constrained")
        self._parameters = parameters
        self._h = float(parameters.get_time_step())
        self._q0 = np.array(parameters.get_nominal_joint_position(), dtype=float)
        self._K = np.array(parameters.get_joint_centering_gain(), dtype=float)
        inf = np.full(n, np.inf)
        q_limits = parameters.get_joint_position_limits() or (-inf, inf)
        v_limits = parameters.get_joint_velocity_limits() or (-inf, inf)
        self._lower = np.concatenate((q_limits[0], v_limits[0]))
        self._upper = np.concatenate((q_limits[1], v_limits[1]))
        self._zeros = np.zeros(n)
        self.fallbacks = 0

    def solve(self, q: np.ndarray, V: np.ndarray, J: np.ndarray) -> tuple[np.ndarray | None, bool]:
        """(v, solved) for the current joint positions q (n), the desired spatial
        velocity V = [w; v] (6, world frame) and its Jacobian J (6 x n, world frame)."""
        c = self._K @ (self._q0 - q)
        try:
            v = c + J.T @ np.linalg.solve(J @ J.T, V - J @ c)
        except np.linalg.LinAlgError:
            v = None
        if v is not None and self._inside(q, v) and np.abs(J @ v - V).max() <= 1e-9:
            return v, True
        self.fallbacks += 1
        result = DoDifferentialInverseKinematics(q, self._zeros, V, J, self._parameters)
        if result.status != _SOLVED or result.joint_velocities is None:
            return None, False
        return np.asarray(result.joint_velocities, dtype=float).reshape(-1), True

    def _inside(self, q: np.ndarray, v: np.ndarray) -> bool:
        # [q + h v, v] within [position limits, velocity limits]: the QP's boxes (it
        # writes the first as (lower - q) / h <= v <= (upper - q) / h), in few calls.
        x = np.concatenate((q + self._h * v, v))
        return bool(((x >= self._lower) & (x <= self._upper)).all())
