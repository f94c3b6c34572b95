"""Encode/decode/validation of the hardware protocol's LCM messages."""

import math
import struct

import numpy as np
import pytest
from drake import lcmt_force_torque, lcmt_robot_state, lcmt_scope
from hypothesis import given, settings
from hypothesis import strategies as st

from drake_phri.hardware import lcm_messages as m

XI = [0.1, 0.1, 0.2]


def _named(utime, names, values):
    msg = lcmt_robot_state()
    msg.utime = utime
    msg.num_joints = len(names)
    msg.joint_name = list(names)
    msg.joint_position = list(values)
    return msg.encode()


def test_round_trips_carry_utime_and_float32_values():
    pose = [0.61, 0.93, -0.05]
    d = m.decode_robot_status(m.encode_robot_status(123456, pose))
    assert d.utime == 123456
    np.testing.assert_array_equal(d.values, np.float32(pose).astype(float))

    wrench = [0.5, -1.25, 0.0, 3.0, -4.5, -9.81]  # [tx, ty, tz, fx, fy, fz]
    d = m.decode_wrist_wrench(m.encode_wrist_wrench(7, wrench))
    assert d.utime == 7
    np.testing.assert_array_equal(d.values, wrench)  # doubles on the wire
    # The wire fields are named: check the order against the lcmt type itself.
    raw = lcmt_force_torque.decode(m.encode_wrist_wrench(7, wrench))
    assert (raw.tx, raw.fz, raw.timestamp) == (0.5, -9.81, 7)

    d = m.decode_ball_measurement(m.encode_ball_measurement(9, [0.25, -0.5, 1]))
    np.testing.assert_array_equal(d.values, [0.25, -0.5, 1.0])

    d = m.decode_twist_command(m.encode_twist_command(5, [0.1, -0.05, 0.2]), XI)
    np.testing.assert_allclose(d.values, [0.1, -0.05, 0.2], rtol=0, atol=1e-8)
    assert lcmt_robot_state.decode(m.encode_twist_command(5, [0, 0, 0])).joint_name == [
        "x_dot",
        "z_dot",
        "theta_dot",
    ]


def test_ball_dropout_decodes_to_invalid_zeros_even_with_nan_payload():
    d = m.decode_ball_measurement(_named(3, m.BALL_NAMES, [math.nan, math.nan, 0.0]))
    np.testing.assert_array_equal(d.values, [0.0, 0.0, 0.0])


@pytest.mark.parametrize(
    "decode,data",
    [
        (m.decode_robot_status, m.encode_robot_status(10, [0.5, 1.0, 0.1])),
        (m.decode_wrist_wrench, m.encode_wrist_wrench(10, [0, 0, 0, 1, 2, 3])),
        (m.decode_ball_measurement, m.encode_ball_measurement(10, [0.5, 0.0, 1])),
    ],
)
def test_every_truncation_and_any_trailing_byte_is_rejected_as_truncated(decode, data):
    for cut in range(len(data)):
        with pytest.raises(m.MessageError) as err:
            decode(data[:cut])
        assert err.value.reason == "truncated", cut
    with pytest.raises(m.MessageError) as err:
        decode(data + b"\x00")
    assert err.value.reason == "truncated"


def test_foreign_types_and_wrong_fields_are_rejected():
    with pytest.raises(m.MessageError) as err:
        m.decode_robot_status(m.encode_wrist_wrench(1, np.zeros(6)))
    assert err.value.reason == "foreign_type"
    scope = lcmt_scope()
    scope.size = 3
    scope.value = [0.5, 1.0, 0.0]
    with pytest.raises(m.MessageError) as err:
        m.decode_robot_status(scope.encode())
    assert err.value.reason == "foreign_type"
    # A ball message on the status channel: right type, wrong entries.
    with pytest.raises(m.MessageError) as err:
        m.decode_robot_status(m.encode_ball_measurement(1, [0.5, 0, 1]))
    assert err.value.reason == "wrong_fields"
    with pytest.raises(m.MessageError) as err:
        m.decode_robot_status(_named(1, ("z", "x", "theta"), [1.0, 0.5, 0.0]))
    assert err.value.reason == "wrong_fields"


@pytest.mark.parametrize(
    "data,reason",
    [
        (m.encode_robot_status(1, [math.nan, 1.0, 0.0]), "non_finite"),
        (m.encode_robot_status(1, [0.5, math.inf, 0.0]), "non_finite"),
        (m.encode_robot_status(1, [0.5, 1.0, 2.0]), "out_of_range"),  # pitch > pi/2
        (m.encode_robot_status(1, [5.0, 1.0, 0.0]), "out_of_range"),
        (m.encode_robot_status(-1, [0.5, 1.0, 0.0]), "bad_utime"),
    ],
)
def test_status_values_are_validated(data, reason):
    with pytest.raises(m.MessageError) as err:
        m.decode_robot_status(data)
    assert err.value.reason == reason


def test_wrench_and_ball_values_are_validated():
    for wrench, reason in [
        ([0, 0, 0, math.nan, 0, 0], "non_finite"),
        ([0, 0, 0, 0, 0, 5000.0], "out_of_range"),
        ([500.0, 0, 0, 0, 0, 0], "out_of_range"),
    ]:
        with pytest.raises(m.MessageError) as err:
            m.decode_wrist_wrench(m.encode_wrist_wrench(1, wrench))
        assert err.value.reason == reason
    for ball, reason in [
        ([math.nan, 0.0, 1.0], "non_finite"),
        ([2.0, 0.0, 1.0], "out_of_range"),
        ([0.5, 50.0, 1.0], "out_of_range"),
        ([0.5, 0.0, 0.5], "out_of_range"),  # valid must be 0 or 1
    ]:
        with pytest.raises(m.MessageError) as err:
            m.decode_ball_measurement(m.encode_ball_measurement(1, ball))
        assert err.value.reason == reason


def test_twist_command_beyond_xi_is_rejected_not_clamped():
    with pytest.raises(m.MessageError) as err:
        m.decode_twist_command(m.encode_twist_command(1, [0.0, 0.0, 0.25]), XI)
    assert err.value.reason == "out_of_range"
    # float32 rounding exactly at the bound passes, and comes back clamped to xi.
    d = m.decode_twist_command(m.encode_twist_command(1, [-0.1, 0.1, 0.2]), XI)
    assert np.all(np.abs(d.values) <= XI)


def test_encoders_check_sizes():
    with pytest.raises(ValueError, match="ee_pose"):
        m.encode_robot_status(1, [0.0, 1.0])
    with pytest.raises(ValueError, match="wrist_wrench"):
        m.encode_wrist_wrench(1, np.zeros(3))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=80))
def test_random_bytes_never_raise_anything_but_message_error(data):
    for decode in (m.decode_robot_status, m.decode_wrist_wrench, m.decode_ball_measurement):
        try:
            decoded = decode(data)
        except m.MessageError as err:
            assert err.reason in m.REASONS
        else:  # pragma: no cover - astronomically unlikely without the fingerprint
            assert np.all(np.isfinite(decoded.values))


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=0, max_size=60))
def test_right_fingerprint_with_random_payload_never_raises_anything_else(payload):
    data = struct.pack(">Q", struct.unpack(">Q", lcmt_robot_state._get_packed_fingerprint())[0])
    try:
        decoded = m.decode_robot_status(data + payload)
    except m.MessageError as err:
        assert err.reason in m.REASONS
    else:
        assert np.all(np.isfinite(decoded.values))
        lo, hi = np.array(m.POSE_BOUNDS).T
        assert np.all((decoded.values >= lo) & (decoded.values <= hi))
