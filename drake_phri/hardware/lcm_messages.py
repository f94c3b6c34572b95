"""Encode, decode and validate the LCM messages of the hardware protocol.

The protocol (docs/hardware_protocol.md) uses Drake's shipped lcmt types only:

| channel (LcmConfig)  | type              | content                                        |
|----------------------|-------------------|------------------------------------------------|
| command_channel      | lcmt_robot_state  | twist [x_dot, z_dot, theta_dot] (m/s, m/s, rad/s) |
| status_channel       | lcmt_robot_state  | end-effector pose [x, z, theta] (m, m, rad)     |
| wrench_channel       | lcmt_force_torque | wrist wrench, sensor frame (N, N m)            |
| ball_channel         | lcmt_robot_state  | ball [d, d_dot, valid] (1, 1/s, flag)          |

Every message carries a timestamp in microseconds (`utime`; `timestamp` for
lcmt_force_torque) on the sender's clock. A decoder returns a `Decoded(utime, values)`
or raises `MessageError` whose `reason` is one of `REASONS`; it never returns NaN or
out-of-range values. The `*_message` functions build each message (sent as given: a NaN
stays NaN), for the LeafSystems that hand messages to an LcmPublisherSystem
(PhriCommandSender, PhriStatusSender); the `encode_*` functions are their bytes. This
module needs the `drake` LCM types but not pydrake.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from drake import lcmt_force_torque, lcmt_robot_state

from drake_phri.hardware.ros.wire import (  # noqa: F401 (this module's names, as before)
    BALL_D_BOUNDS,
    BALL_NAMES,
    MAX_BALL_SPEED,
    MAX_FORCE,
    MAX_TORQUE,
    MAX_UTIME,
    POSE_BOUNDS,
    POSE_NAMES,
    REASONS,
    TWIST_NAMES,
    TWIST_TOLERANCE,
)
from drake_phri.learning.actions import check_max_velocity

# The three status messages, robot -> controller, in this order: PhriStatusSender's output
# ports, PhriStatusReceiver's channels (its events' `channel`, the run log's `source`).
STATUS_MESSAGES = ("robot_status", "wrist_wrench", "ball_measurement")

# The entry names, the plausibility bounds (a value outside them is a broken sensor or
# bridge, not a state) and the rejection reasons have one home, the Drake-free codec the
# ROS bridge uses (ros/wire.py); this module applies them with Drake's lcmt types.


class MessageError(ValueError):
    """A message failed to decode or validate; `reason` is one of REASONS."""

    def __init__(self, reason: str, detail: str):
        assert reason in REASONS, reason
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class Decoded:
    """A validated message: sender timestamp (us) and values (float64)."""

    utime: int
    values: np.ndarray


def _vector(values: Sequence[float], size: int, what: str) -> np.ndarray:
    array = np.asarray(values, dtype=float).reshape(-1)
    if array.shape != (size,):
        raise ValueError(f"{what}: needs {size} values, got shape {np.shape(values)}")
    return array


def _check_utime(utime: int, what: str) -> None:
    if not 0 <= utime <= MAX_UTIME:
        raise MessageError("bad_utime", f"{what}: utime {utime} outside [0, 2^62] us")


def _decode_type(data: bytes, lcm_type, what: str):
    """Decodes bytes as lcm_type; wrong fingerprint or length -> MessageError."""
    data = bytes(data)
    if len(data) < 8:
        raise MessageError("truncated", f"{what}: {len(data)} bytes, shorter than a fingerprint")
    if data[:8] != lcm_type._get_packed_fingerprint():
        raise MessageError("foreign_type", f"{what}: not an {lcm_type.__name__} message")
    try:
        message = lcm_type.decode(data)
        length = len(message.encode())
    except Exception as err:  # struct.error, UnicodeError, ...: the payload is cut
        raise MessageError("truncated", f"{what}: {type(err).__name__}: {err}") from None
    if length != len(data):
        raise MessageError("truncated", f"{what}: {len(data)} bytes, the fields take {length}")
    return message


def _named_message(utime: int, names: Sequence[str], values: np.ndarray) -> lcmt_robot_state:
    message = lcmt_robot_state()
    message.utime = int(utime)
    message.num_joints = len(names)
    message.joint_name = list(names)
    message.joint_position = [float(v) for v in values]
    return message


def _decode_named(data: bytes, names: Sequence[str], what: str) -> Decoded:
    message = _decode_type(data, lcmt_robot_state, what)
    _check_utime(message.utime, what)
    if tuple(message.joint_name) != tuple(names):
        raise MessageError(
            "wrong_fields", f"{what}: entries {list(message.joint_name)}, expected {list(names)}"
        )
    values = np.asarray(message.joint_position, dtype=float)
    if not np.all(np.isfinite(values)):
        raise MessageError(
            "non_finite", f"{what}: {dict(zip(names, values.tolist(), strict=True))}"
        )
    return Decoded(int(message.utime), values)


def _check_bounds(values: np.ndarray, bounds, names: Sequence[str], what: str) -> None:
    for value, (low, high), name in zip(values, bounds, names, strict=True):
        if not low <= value <= high:
            raise MessageError("out_of_range", f"{what}: {name} = {value} not in [{low}, {high}]")


# --- command: runner -> robot ------------------------------------------------------------


def twist_command_message(utime: int, twist: Sequence[float]) -> lcmt_robot_state:
    """[x_dot, z_dot, theta_dot] (m/s, m/s, rad/s, base frame) -> lcmt_robot_state."""
    return _named_message(utime, TWIST_NAMES, _vector(twist, 3, "twist"))


def encode_twist_command(utime: int, twist: Sequence[float]) -> bytes:
    """twist_command_message's bytes."""
    return twist_command_message(utime, twist).encode()


def decode_twist_command(data: bytes, max_velocity: Sequence[float]) -> Decoded:
    """Validates a command; |component| must not exceed max_velocity (xi)."""
    decoded = _decode_named(data, TWIST_NAMES, "twist command")
    xi = check_max_velocity(max_velocity, "decode_twist_command")
    bounds = [(-(b + TWIST_TOLERANCE), b + TWIST_TOLERANCE) for b in xi]
    _check_bounds(decoded.values, bounds, TWIST_NAMES, "twist command")
    return Decoded(decoded.utime, np.clip(decoded.values, -xi, xi))


# --- status: robot -> runner -------------------------------------------------------------


def robot_status_message(utime: int, ee_pose: Sequence[float]) -> lcmt_robot_state:
    """[x, z, theta] (m, m, rad; base frame, theta about +Y) -> lcmt_robot_state."""
    return _named_message(utime, POSE_NAMES, _vector(ee_pose, 3, "ee_pose"))


def encode_robot_status(utime: int, ee_pose: Sequence[float]) -> bytes:
    """robot_status_message's bytes."""
    return robot_status_message(utime, ee_pose).encode()


def decode_robot_status(data: bytes) -> Decoded:
    decoded = _decode_named(data, POSE_NAMES, "robot status")
    _check_bounds(decoded.values, POSE_BOUNDS, POSE_NAMES, "robot status")
    return decoded


def wrist_wrench_message(utime: int, wrench: Sequence[float]) -> lcmt_force_torque:
    """[tx, ty, tz, fx, fy, fz] (N m, N; F/T sensor frame) -> lcmt_force_torque."""
    w = _vector(wrench, 6, "wrist_wrench")
    message = lcmt_force_torque()
    message.timestamp = int(utime)
    message.tx, message.ty, message.tz, message.fx, message.fy, message.fz = (float(v) for v in w)
    return message


def encode_wrist_wrench(utime: int, wrench: Sequence[float]) -> bytes:
    """wrist_wrench_message's bytes."""
    return wrist_wrench_message(utime, wrench).encode()


def decode_wrist_wrench(data: bytes) -> Decoded:
    """Returns values in wrist_wrench's order [tx, ty, tz, fx, fy, fz] (docs/architecture.md)."""
    message = _decode_type(data, lcmt_force_torque, "wrist wrench")
    _check_utime(message.timestamp, "wrist wrench")
    names = ("tx", "ty", "tz", "fx", "fy", "fz")
    values = np.array([getattr(message, name) for name in names], dtype=float)
    if not np.all(np.isfinite(values)):
        raise MessageError(
            "non_finite", f"wrist wrench: {dict(zip(names, values.tolist(), strict=True))}"
        )
    bounds = [(-MAX_TORQUE, MAX_TORQUE)] * 3 + [(-MAX_FORCE, MAX_FORCE)] * 3
    _check_bounds(values, bounds, names, "wrist wrench")
    return Decoded(int(message.timestamp), values)


def ball_measurement_message(utime: int, measurement: Sequence[float]) -> lcmt_robot_state:
    """[d, d_dot, valid] (scaled plank units, 1/s, 0 or 1) -> lcmt_robot_state.

    With valid = 0 (vision dropout) d and d_dot are not used; send 0.
    """
    return _named_message(utime, BALL_NAMES, _vector(measurement, 3, "ball_measurement"))


def encode_ball_measurement(utime: int, measurement: Sequence[float]) -> bytes:
    """ball_measurement_message's bytes."""
    return ball_measurement_message(utime, measurement).encode()


def decode_ball_measurement(data: bytes) -> Decoded:
    """A dropout (valid = 0) decodes to [0, 0, 0] whatever d and d_dot held."""
    message = _decode_type(data, lcmt_robot_state, "ball measurement")
    _check_utime(message.utime, "ball measurement")
    if tuple(message.joint_name) != BALL_NAMES:
        raise MessageError(
            "wrong_fields",
            f"ball measurement: entries {list(message.joint_name)}, expected {list(BALL_NAMES)}",
        )
    d, d_dot, valid = (float(v) for v in message.joint_position)
    if valid not in (0.0, 1.0):
        raise MessageError("out_of_range", f"ball measurement: valid = {valid}, not 0 or 1")
    if valid == 0.0:
        return Decoded(int(message.utime), np.zeros(3))
    values = np.array([d, d_dot, 1.0])
    if not np.all(np.isfinite(values)):
        raise MessageError("non_finite", f"ball measurement: d = {d}, d_dot = {d_dot}")
    bounds = [BALL_D_BOUNDS, (-MAX_BALL_SPEED, MAX_BALL_SPEED), (0.0, 1.0)]
    _check_bounds(values, bounds, BALL_NAMES, "ball measurement")
    return Decoded(int(message.utime), values)
