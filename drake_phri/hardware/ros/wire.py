"""The LCM protocol's four messages (docs/hardware_protocol.md), without Drake.

Byte for byte the encodings of Drake's lcmt_robot_state and lcmt_force_torque, and the
same validation as drake_phri/hardware/lcm_messages.py (which uses Drake's types): the
same accept/reject, with the same `reason`. Standard library (struct) and NumPy only, so
the ROS bridge runs under Python 3.8 (ROS Noetic) without the drake wheel.

An encoded message is the type's 8-byte fingerprint, then its fields big-endian:
lcmt_robot_state = int64 utime, int16 num_joints, num_joints strings (int32 length + 1,
the UTF-8 bytes, NUL), num_joints float32; lcmt_force_torque = int64 timestamp, then
double fx, fy, fz, tx, ty, tz. The encoders send values as given (a NaN stays NaN, for
the receiver's checks to see); a decoder returns `Decoded(utime, values)` (a tuple) or
raises WireError.
"""

from __future__ import annotations

import math
import struct
from typing import List, NamedTuple, Sequence, Tuple

import numpy as np

TWIST_NAMES = ("x_dot", "z_dot", "theta_dot")
POSE_NAMES = ("x", "z", "theta")
BALL_NAMES = ("d", "d_dot", "valid")
WRENCH_NAMES = ("tx", "ty", "tz", "fx", "fy", "fz")  # the project's order

# LCM fingerprints of drake.lcmt_robot_state and drake.lcmt_force_torque (the docs'
# values; tests/hardware/test_ros_wire.py checks them against the drake package).
ROBOT_STATE_FINGERPRINT = bytes.fromhex("84cfb1722d58bd59")
FORCE_TORQUE_FINGERPRINT = bytes.fromhex("73206439325b65c5")

# The plausibility bounds of every status message (lcm_messages.py reads them here).
POSE_BOUNDS = ((-1.0, 2.0), (-1.0, 2.5), (-math.pi / 2, math.pi / 2))  # x, z (m), theta (rad)
MAX_FORCE = 1000.0  # N, per axis
MAX_TORQUE = 100.0  # N m, per axis
BALL_D_BOUNDS = (-0.25, 1.25)  # scaled plank units; the plank is [0, 1]
MAX_BALL_SPEED = 10.0  # 1/s
MAX_UTIME = 2**62  # us
TWIST_TOLERANCE = 1e-6  # float32 rounding of a twist exactly at its bound

REASONS = (
    "truncated",  # fewer or more bytes than the type's encoding
    "foreign_type",  # fingerprint of another LCM type
    "wrong_fields",  # lcmt_robot_state with other entry names or count
    "non_finite",  # NaN or inf
    "out_of_range",  # outside the bounds above
    "bad_utime",  # negative or absurd timestamp
)

_HEADER = struct.Struct(">qh")  # utime, num_joints
_LENGTH = struct.Struct(">I")  # a string's length + 1 (unsigned, as lcm-gen's Python)
_FORCE_TORQUE = struct.Struct(">q6d")  # timestamp, fx, fy, fz, tx, ty, tz


class WireError(ValueError):
    """A message failed to decode or validate; `reason` is one of REASONS."""

    def __init__(self, reason: str, detail: str):
        assert reason in REASONS, reason
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


class Decoded(NamedTuple):
    """A validated message: sender timestamp (us) and values (float64)."""

    utime: int
    values: np.ndarray


def _vector(values: Sequence[float], size: int, what: str) -> np.ndarray:
    array = np.asarray(values, dtype=float).reshape(-1)
    if array.shape != (size,):
        raise ValueError(f"{what}: needs {size} values, got shape {np.shape(values)}")
    return array


def _encode_names(names: Sequence[str]) -> bytes:
    out = b""
    for name in names:
        raw = name.encode("utf-8")
        out += _LENGTH.pack(len(raw) + 1) + raw + b"\0"
    return out


_NAMES_BYTES = {names: _encode_names(names) for names in (TWIST_NAMES, POSE_NAMES, BALL_NAMES)}


def _encode_named(utime: int, names: Tuple[str, ...], values: np.ndarray) -> bytes:
    return (
        ROBOT_STATE_FINGERPRINT
        + _HEADER.pack(int(utime), len(names))
        + _NAMES_BYTES[names]
        + struct.pack(">%df" % len(names), *(float(v) for v in values))
    )


def encode_twist_command(utime: int, twist: Sequence[float]) -> bytes:
    """[x_dot, z_dot, theta_dot] (m/s, m/s, rad/s, base frame) -> lcmt_robot_state bytes."""
    return _encode_named(utime, TWIST_NAMES, _vector(twist, 3, "twist"))


def encode_robot_status(utime: int, pose: Sequence[float]) -> bytes:
    """[x, z, theta] (m, m, rad; base frame, theta about +Y) -> lcmt_robot_state bytes."""
    return _encode_named(utime, POSE_NAMES, _vector(pose, 3, "ee_pose"))


def encode_wrist_wrench(utime: int, wrench: Sequence[float]) -> bytes:
    """[tx, ty, tz, fx, fy, fz] (N m, N; sensor frame S) -> lcmt_force_torque bytes."""
    tx, ty, tz, fx, fy, fz = (float(v) for v in _vector(wrench, 6, "wrist_wrench"))
    return FORCE_TORQUE_FINGERPRINT + _FORCE_TORQUE.pack(int(utime), fx, fy, fz, tx, ty, tz)


def encode_ball_measurement(utime: int, measurement: Sequence[float]) -> bytes:
    """[d, d_dot, valid] (scaled plank units, 1/s, 0 or 1) -> lcmt_robot_state bytes."""
    return _encode_named(utime, BALL_NAMES, _vector(measurement, 3, "ball_measurement"))


# --- decoding ----------------------------------------------------------------------------


def _check_fingerprint(data: bytes, fingerprint: bytes, type_name: str, what: str) -> None:
    if len(data) < 8:
        raise WireError("truncated", f"{what}: {len(data)} bytes, shorter than a fingerprint")
    if data[:8] != fingerprint:
        raise WireError("foreign_type", f"{what}: not an {type_name} message")


def _unpack_robot_state(data: bytes, what: str) -> Tuple[int, List[str], List[float]]:
    """lcmt_robot_state's fields, read as lcm-gen's Python decoder reads them (a string's
    last byte is dropped unchecked, bad UTF-8 is replaced), then required to re-encode
    to exactly len(data) bytes, as lcm_messages requires."""
    _check_fingerprint(data, ROBOT_STATE_FINGERPRINT, "lcmt_robot_state", what)
    try:
        utime, count = _HEADER.unpack_from(data, 8)
        pos = 8 + _HEADER.size
        names = []
        for _ in range(count):
            (size,) = _LENGTH.unpack(data[pos : pos + 4])
            pos += 4
            chunk = data[pos : pos + size]
            pos += len(chunk)
            names.append(chunk[:-1].decode("utf-8", "replace"))
        # A negative count is a bad struct format (struct.error), as in lcm-gen's decoder.
        values = list(struct.unpack(">%df" % count, data[pos : pos + 4 * count]))
    except struct.error as err:  # the payload is cut
        raise WireError("truncated", f"{what}: {type(err).__name__}: {err}") from None
    length = 8 + _HEADER.size + 4 * count
    length += sum(4 + len(name.encode("utf-8")) + 1 for name in names)
    if length != len(data):
        raise WireError("truncated", f"{what}: {len(data)} bytes, the fields take {length}")
    return utime, names, values


def _check_utime(utime: int, what: str) -> None:
    if not 0 <= utime <= MAX_UTIME:
        raise WireError("bad_utime", f"{what}: utime {utime} outside [0, 2^62] us")


def _check_names(names: List[str], expected: Tuple[str, ...], what: str) -> None:
    if tuple(names) != expected:
        raise WireError("wrong_fields", f"{what}: entries {names}, expected {list(expected)}")


# zip(strict=True) is Python 3.10+; the lengths are equal by construction.
def _check_finite(values: np.ndarray, names: Sequence[str], what: str) -> None:
    if not np.all(np.isfinite(values)):
        entries = dict(zip(names, values.tolist()))  # noqa: B905
        raise WireError("non_finite", f"{what}: {entries}")


def _check_bounds(values: np.ndarray, bounds, names: Sequence[str], what: str) -> None:
    for value, (low, high), name in zip(values, bounds, names):  # noqa: B905
        if not low <= value <= high:
            raise WireError("out_of_range", f"{what}: {name} = {value} not in [{low}, {high}]")


def _decode_named(data: bytes, names: Tuple[str, ...], what: str) -> Decoded:
    utime, got, raw = _unpack_robot_state(bytes(data), what)
    _check_utime(utime, what)
    _check_names(got, names, what)
    values = np.asarray(raw, dtype=float)
    _check_finite(values, names, what)
    return Decoded(int(utime), values)


def check_max_velocity(max_velocity: Sequence[float]) -> np.ndarray:
    """xi as a float array: 3 finite values > 0, else ValueError (as
    drake_phri.learning.actions.check_max_velocity)."""
    xi = np.asarray(max_velocity, dtype=float)
    if xi.shape != (3,) or not np.all(np.isfinite(xi)) or not np.all(xi > 0):
        raise ValueError(
            f"decode_twist_command: max_velocity: needs 3 finite values > 0, got {max_velocity}"
        )
    return xi


def decode_twist_command(data: bytes, max_velocity: Sequence[float]) -> Decoded:
    """Validates a command (|component| <= xi = max_velocity, up to float32 rounding);
    returns (utime, twist clipped to [-xi, xi])."""
    decoded = _decode_named(data, TWIST_NAMES, "twist command")
    xi = check_max_velocity(max_velocity)
    bounds = [(-(b + TWIST_TOLERANCE), b + TWIST_TOLERANCE) for b in xi]
    _check_bounds(decoded.values, bounds, TWIST_NAMES, "twist command")
    return Decoded(decoded.utime, np.clip(decoded.values, -xi, xi))


def decode_robot_status(data: bytes) -> Decoded:
    """Validates an end-effector pose [x, z, theta] (POSE_BOUNDS)."""
    decoded = _decode_named(data, POSE_NAMES, "robot status")
    _check_bounds(decoded.values, POSE_BOUNDS, POSE_NAMES, "robot status")
    return decoded


def decode_wrist_wrench(data: bytes) -> Decoded:
    """Validates a wrist wrench; values in the project's order [tx, ty, tz, fx, fy, fz]."""
    data = bytes(data)
    what = "wrist wrench"
    _check_fingerprint(data, FORCE_TORQUE_FINGERPRINT, "lcmt_force_torque", what)
    if len(data) != 8 + _FORCE_TORQUE.size:
        raise WireError(
            "truncated", f"{what}: {len(data)} bytes, the fields take {8 + _FORCE_TORQUE.size}"
        )
    utime, fx, fy, fz, tx, ty, tz = _FORCE_TORQUE.unpack_from(data, 8)
    _check_utime(utime, what)
    values = np.array([tx, ty, tz, fx, fy, fz], dtype=float)
    _check_finite(values, WRENCH_NAMES, what)
    bounds = [(-MAX_TORQUE, MAX_TORQUE)] * 3 + [(-MAX_FORCE, MAX_FORCE)] * 3
    _check_bounds(values, bounds, WRENCH_NAMES, what)
    return Decoded(int(utime), values)


def decode_ball_measurement(data: bytes) -> Decoded:
    """Validates [d, d_dot, valid]; valid must be exactly 0 or 1, and a dropout
    (valid = 0) decodes to [0, 0, 0] whatever d and d_dot held."""
    what = "ball measurement"
    utime, names, raw = _unpack_robot_state(bytes(data), what)
    _check_utime(utime, what)
    _check_names(names, BALL_NAMES, what)
    d, d_dot, valid = (float(v) for v in raw)
    if valid not in (0.0, 1.0):
        raise WireError("out_of_range", f"{what}: valid = {valid}, not 0 or 1")
    if valid == 0.0:
        return Decoded(int(utime), np.zeros(3))
    values = np.array([d, d_dot, 1.0])
    if not np.all(np.isfinite(values)):
        raise WireError("non_finite", f"{what}: d = {d}, d_dot = {d_dot}")
    bounds = [BALL_D_BOUNDS, (-MAX_BALL_SPEED, MAX_BALL_SPEED), (0.0, 1.0)]
    _check_bounds(values, bounds, BALL_NAMES, what)
    return Decoded(int(utime), values)
