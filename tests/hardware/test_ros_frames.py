"""drake_phri/hardware/ros/frames.py against Drake's own rotations and a wrench's
closed-form shift (the ROS side cannot use Drake, so Drake checks it here)."""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialForce

from drake_phri.hardware.ros import frames

RNG = np.random.default_rng(3)


def test_rotations_match_drakes():
    for _ in range(50):
        rpy = RNG.uniform([-3, -1.5, -3], [3, 1.5, 3])
        R = RollPitchYaw(*rpy).ToRotationMatrix().matrix()
        np.testing.assert_allclose(frames.rpy_matrix(*rpy), R, atol=1e-12)
        np.testing.assert_allclose(frames.matrix_rpy(R), rpy, atol=1e-9)
        x, y, z, w = frames.matrix_quaternion(R)
        np.testing.assert_allclose(
            RotationMatrix(Quaternion(w, x, y, z)).matrix(), R, atol=1e-12)
        np.testing.assert_allclose(frames.quaternion_matrix([x, y, z, w]), R, atol=1e-12)


def test_the_pose_is_x_z_and_the_pitch():
    R = RollPitchYaw(0.0, 0.3, 0.0).ToRotationMatrix().matrix()
    np.testing.assert_allclose(frames.pose_xzt([0.8, 0.1, 0.9], R), [0.8, 0.9, 0.3])
    position, q = frames.setpoint_pose([0.8, 0.9, 0.3], 0.2, 0.0, 0.0)
    np.testing.assert_allclose(position, [0.8, 0.2, 0.9])
    np.testing.assert_allclose(frames.quaternion_matrix(q), R, atol=1e-12)


def test_a_wrench_moves_between_frames_as_drakes_spatial_force_does():
    for _ in range(20):
        X_AB = RigidTransform(RollPitchYaw(*RNG.uniform(-3, 3, 3)), RNG.uniform(-1, 1, 3))
        torque_B, force_B = RNG.normal(size=3), RNG.normal(size=3)
        F_A = SpatialForce(torque_B, force_B)
        # expressed in A (rotate), then about A's origin: shift by p_BA = -p_AB (in A)
        F_A = F_A.Rotate(X_AB.rotation()).Shift(-X_AB.translation())
        torque_A, force_A = frames.transform_wrench(
            X_AB.rotation().matrix(), X_AB.translation(), torque_B, force_B)
        np.testing.assert_allclose(torque_A, F_A.rotational(), atol=1e-12)
        np.testing.assert_allclose(force_A, F_A.translational(), atol=1e-12)


def test_the_ball_point_and_d_are_inverse():
    R = RollPitchYaw(0.0, -0.2, 0.0).ToRotationMatrix().matrix()
    tool = np.array([0.7, 0.1, 0.95])
    for d in (0.0, 0.3, 1.0):
        point = frames.ball_point(d, tool, R, 1.2, 0.03)
        assert abs(frames.ball_d(point, tool, R, 1.2) - d) < 1e-12
    # theta > 0 puts the far end down (docs/hardware_protocol.md)
    R_down = RollPitchYaw(0.0, 0.3, 0.0).ToRotationMatrix().matrix()
    assert frames.ball_point(1.0, tool, R_down, 1.0, 0.0)[2] < tool[2]
