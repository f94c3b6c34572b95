"""Rotations, poses and wrenches between the PR2's tf frames and the project's.

The project's frames (docs/architecture.md, docs/hardware_protocol.md): the base frame
is the PR2's base_link; the pose is (x, z, theta) of the tool frame, theta its pitch
(Drake's RollPitchYaw convention R = Rz(yaw) Ry(pitch) Rx(roll)); the wrench is the
load on the sensor in the sensor frame S (the tool frame's axes, origin 0.18 m behind
it). Quaternions are ROS's (x, y, z, w). NumPy only.
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import numpy as np


def quaternion_matrix(q: Sequence[float]) -> np.ndarray:
    """The rotation matrix of the unit quaternion q = (x, y, z, w); q is normalised,
    and a zero or non-finite q gives NaN."""
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(n) and n > 0):
        return np.full((3, 3), np.nan)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_quaternion(R: np.ndarray) -> Tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix, w >= 0."""
    R = np.asarray(R, dtype=float)
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = ((R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4)
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = (s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s)
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = ((R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = ((R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4, (R[1, 0] - R[0, 1]) / s)
    q = np.array(q)
    if q[3] < 0:
        q = -q
    return tuple(float(v) for v in q / np.linalg.norm(q))


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (Drake's RollPitchYaw)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_rpy(R: np.ndarray) -> Tuple[float, float, float]:
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll), pitch in [-pi/2, pi/2]."""
    R = np.asarray(R, dtype=float)
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


def pose_xzt(translation: Sequence[float], rotation: np.ndarray) -> np.ndarray:
    """The project's pose [x, z, theta] of the tool frame from its pose in base_link."""
    _, pitch, _ = matrix_rpy(rotation)
    return np.array([float(translation[0]), float(translation[2]), pitch])


def setpoint_pose(
    pose: Sequence[float], y: float, roll: float, yaw: float
) -> Tuple[np.ndarray, Tuple[float, float, float, float]]:
    """The tool frame's full pose for the project's [x, z, theta], holding y, roll and
    yaw (the three rates the action leaves at zero): (position, quaternion)."""
    x, z, theta = (float(v) for v in pose)
    return np.array([x, y, z]), matrix_quaternion(rpy_matrix(roll, theta, yaw))


def transform_wrench(
    R_AB: np.ndarray, p_AB: Sequence[float], torque_B: Sequence[float], force_B: Sequence[float]
) -> Tuple[np.ndarray, np.ndarray]:
    """A wrench expressed in frame B about B's origin -> expressed in frame A about A's
    origin: f_A = R_AB f_B, t_A = R_AB t_B + p_AB x f_A (p_AB: B's origin in A)."""
    R_AB = np.asarray(R_AB, dtype=float)
    force_A = R_AB @ np.asarray(force_B, dtype=float)
    torque_A = R_AB @ np.asarray(torque_B, dtype=float) + np.cross(
        np.asarray(p_AB, dtype=float), force_A
    )
    return torque_A, force_A


def ball_d(
    point: Sequence[float], tool_position: Sequence[float], tool_rotation: np.ndarray,
    plank_length: float,
) -> float:
    """d along the plank (0 at the robot's grip, 1 at the human's) of a ball centre in
    base_link: its offset from the tool frame's origin along the tool frame's x axis
    (the plank's long axis), over the grip-to-grip length."""
    offset = np.asarray(point, dtype=float) - np.asarray(tool_position, dtype=float)
    axis = np.asarray(tool_rotation, dtype=float)[:, 0]
    return float(offset @ axis) / plank_length


def ball_point(
    d: float, tool_position: Sequence[float], tool_rotation: np.ndarray,
    plank_length: float, height: float,
) -> np.ndarray:
    """ball_d's inverse: the ball centre in base_link at d, `height` m above the plank's
    axis along the tool frame's z (the plank's normal)."""
    R = np.asarray(tool_rotation, dtype=float)
    return np.asarray(tool_position, dtype=float) + d * plank_length * R[:, 0] + height * R[:, 2]
