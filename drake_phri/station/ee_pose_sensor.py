"""EndEffectorPoseSensor: [x, z, theta] of the robot's grip on the plank."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from drake_phri.systems import ports


class EndEffectorPoseSensor(LeafSystem):
    """The measured end-effector pose in the plane of the task.

    The end effector is the plank's robot grip (welded to the gripper's tool frame).
    theta is the pitch of RollPitchYaw(R_WB), a rotation about world +Y (positive
    tilts the plank's far end down, so the ball rolls toward the human).

    Input ports:
      body_poses (abstract, list of RigidTransform): the plant's body poses in world.
    Output ports:
      ee_pose (3): [x (m), z (m), theta (rad)] in world (= robot base frame).
    """

    def __init__(self, body_index: BodyIndex) -> None:
        super().__init__()
        self._index = int(body_index)
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self.DeclareVectorOutputPort(ports.EE_POSE, 3, self._calc_pose)

    def _calc_pose(self, context: Context, output: BasicVector) -> None:
        X = self._body_poses.Eval(context)[self._index]
        p = X.translation()
        theta = RollPitchYaw(X.rotation()).pitch_angle()
        output.SetFromVector(np.array([p[0], p[2], theta]))
