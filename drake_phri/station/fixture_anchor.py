"""FixtureAnchor: where the plank fixture's spring holds the far end, moving with the command."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import LeafSystem


class FixtureAnchor(LeafSystem):
    """The desired state of the fixture's carriage joints (see sim_plant.add_fixture_model).

    The anchor is where the plank's far end F would be if the robot's grip were exactly
    at the commanded pose (the arm controller's desired tool pose, i.e. forward
    kinematics of its diff-IK joint targets); it moves with the clamped command. The
    carriage's PD-controlled prismatic joints (x, y, z; and pitch when the fixture has
    rotational stiffness) are the fixture's springs, so they pull F toward the anchor
    and never fight the commanded motion itself.

    Input ports:
      desired_ee_pose (6): commanded tool (= plank robot grip) pose in world,
        [x, y, z (m), roll, pitch, yaw (rad)].
      clamped_command (3): [x_dot, z_dot, theta_dot] (m/s, m/s, rad/s).
    Output ports:
      desired_state (2k): [q_d; v_d] of the carriage joints, k = 3 ([x, y, z] of F
        relative to its start position, m) or k = 4 (plus the pitch, rad).
    """

    def __init__(self, p_TF: np.ndarray, p_WF0: np.ndarray, with_pitch: bool) -> None:
        super().__init__()
        self._X_TF = RigidTransform(np.asarray(p_TF, dtype=float))
        self._p_WF0 = np.asarray(p_WF0, dtype=float)
        self._with_pitch = with_pitch
        self.DeclareVectorInputPort("desired_ee_pose", 6)
        self.DeclareVectorInputPort("clamped_command", 3)
        self.DeclareVectorOutputPort("desired_state", 8 if with_pitch else 6, self._calc)

    def _calc(self, context, output) -> None:
        pose = self.get_input_port(0).Eval(context)
        u = self.get_input_port(1).Eval(context)
        X_WT = RigidTransform(RollPitchYaw(pose[3:]), pose[:3])
        p_WF = X_WT.multiply(self._X_TF).translation()
        r = p_WF - pose[:3]  # grip -> far end
        # v_F = v_grip + w x r with v_grip = [x_dot, 0, z_dot], w = [0, theta_dot, 0].
        v_F = [u[0] + u[2] * r[2], 0.0, u[1] - u[2] * r[0]]
        q = list(p_WF - self._p_WF0)
        if self._with_pitch:
            output.SetFromVector(np.array([*q, pose[4], *v_F, u[2]]))
        else:
            output.SetFromVector(np.array([*q, *v_F]))
