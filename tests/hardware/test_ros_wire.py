"""drake_phri.hardware.ros.wire (no Drake) against lcm_messages (Drake's lcmt types):
the same bytes out, and the same accept/reject with the same reason on the way in."""

import math
import struct

import numpy as np
import pytest
from drake import lcmt_force_torque, lcmt_robot_state, lcmt_scope
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from drake_phri.hardware import lcm_messages as ref
from drake_phri.hardware.ros import wire

XI = (0.1, 0.1, 0.2)
SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# name: (reference encoder, wire encoder, reference decoder, wire decoder, entries)
KINDS = {
    "twist": (
        ref.encode_twist_command,
        wire.encode_twist_command,
        lambda data: ref.decode_twist_command(data, XI),
        lambda data: wire.decode_twist_command(data, XI),
        3,
    ),
    "status": (
        ref.encode_robot_status,
        wire.encode_robot_status,
        ref.decode_robot_status,
        wire.decode_robot_status,
        3,
    ),
    "wrench": (
        ref.encode_wrist_wrench,
        wire.encode_wrist_wrench,
        ref.decode_wrist_wrench,
        wire.decode_wrist_wrench,
        6,
    ),
    "ball": (
        ref.encode_ball_measurement,
        wire.encode_ball_measurement,
        ref.decode_ball_measurement,
        wire.decode_ball_measurement,
        3,
    ),
}
NAMED = ("twist", "status", "ball")  # the lcmt_robot_state messages


def _outcome(call, error_type):
    """What a call did: ("ok", result), ("rejected", reason) or ("raised", type name)."""
    try:
        result = call()
    except error_type as err:
        return ("rejected", err.reason)
    except Exception as err:  # noqa: BLE001 - the type is what is compared
        return ("raised", type(err).__name__)
    if isinstance(result, bytes):
        return ("ok", result)
    utime, values = result.utime, result.values
    assert type(utime) is int and values.dtype == np.float64 and values.shape in [(3,), (6,)]
    assert np.all(np.isfinite(values)), values  # a decoder never returns NaN or inf
    return ("ok", (utime, tuple(values.tolist())))


def _decode_both(kind, data):
    _, _, ref_decode, wire_decode, _ = KINDS[kind]
    expected = _outcome(lambda: ref_decode(data), ref.MessageError)
    got = _outcome(lambda: wire_decode(data), wire.WireError)
    assert got == expected, (kind, data.hex())
    return got


def _decode_all(data):
    """Every decoder on the same bytes (a twist is a foreign type to the wrench etc.)."""
    return {kind: _decode_both(kind, data) for kind in KINDS}


def _named(utime, names, values, num_joints=None):
    message = lcmt_robot_state()
    message.utime = utime
    message.num_joints = len(names) if num_joints is None else num_joints
    message.joint_name = list(names)
    message.joint_position = list(values)
    return message.encode()


def _force_torque(timestamp, fx, fy, fz, tx, ty, tz):
    message = lcmt_force_torque()
    message.timestamp = timestamp
    message.fx, message.fy, message.fz, message.tx, message.ty, message.tz = fx, fy, fz, tx, ty, tz
    return message.encode()


def _raw_state(utime, count, strings, tail):
    """Hand-made lcmt_robot_state bytes: strings are (length field, bytes) pairs."""
    out = wire.ROBOT_STATE_FINGERPRINT + struct.pack(">qh", utime, count)
    for size, raw in strings:
        out += struct.pack(">I", size) + raw
    return out + tail


def _entries(names):
    return [(len(n) + 1, n.encode() + b"\0") for n in names]


# --- constants ---------------------------------------------------------------------------


def test_fingerprints_are_drakes_and_the_docs():
    assert wire.ROBOT_STATE_FINGERPRINT == lcmt_robot_state._get_packed_fingerprint()
    assert wire.FORCE_TORQUE_FINGERPRINT == lcmt_force_torque._get_packed_fingerprint()
    # lcm-gen's fingerprint: the base hash rotated left by one bit, big-endian.
    for lcm_type in (lcmt_robot_state, lcmt_force_torque):
        assert struct.pack(">Q", lcm_type._get_hash_recursive([])) == (
            lcm_type._get_packed_fingerprint()
        )
    assert wire.ROBOT_STATE_FINGERPRINT.hex() == "84cfb1722d58bd59"
    assert wire.FORCE_TORQUE_FINGERPRINT.hex() == "73206439325b65c5"


def test_encoded_sizes_are_the_docs():
    """docs/hardware_protocol.md's "Encoded size" of each message."""
    assert len(wire.encode_twist_command(1, [0, 0, 0])) == 64
    assert len(wire.encode_robot_status(1, [0, 0, 0])) == 52
    assert len(wire.encode_wrist_wrench(1, [0] * 6)) == 64
    assert len(wire.encode_ball_measurement(1, [0, 0, 0])) == 56


def test_a_twist_byte_by_byte():
    """An independent spelling of the layout: fingerprint, utime, count, strings, floats."""
    expected = (
        bytes.fromhex("84cfb1722d58bd59")
        + (1234).to_bytes(8, "big")
        + (3).to_bytes(2, "big")
        + b"\x00\x00\x00\x06x_dot\x00\x00\x00\x00\x06z_dot\x00\x00\x00\x00\x0atheta_dot\x00"
        + struct.pack(">fff", 0.05, -0.1, 0.2)
    )
    assert wire.encode_twist_command(1234, [0.05, -0.1, 0.2]) == expected
    assert ref.encode_twist_command(1234, [0.05, -0.1, 0.2]) == expected
    wrench = wire.encode_wrist_wrench(5, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])  # tx ty tz fx fy fz
    assert wrench == bytes.fromhex("73206439325b65c5") + struct.pack(
        ">q6d", 5, 4.0, 5.0, 6.0, 1.0, 2.0, 3.0
    )


# --- encoding ----------------------------------------------------------------------------

UTIMES = st.one_of(
    st.integers(0, 2**62),
    st.integers(-(2**63), 2**63 - 1),
    st.integers(-(2**64), 2**64),  # outside int64: struct refuses it in both
    st.sampled_from([0, -1, 2**62, 2**62 + 1, 2**63 - 1, -(2**63)]),
)
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)  # past float32's range included
SMALL_FLOAT = st.one_of(st.floats(-2.0, 2.0), ANY_FLOAT, st.sampled_from([0.0, -0.0, 1.0]))


@pytest.mark.parametrize("kind", sorted(KINDS))
@SETTINGS
@given(utime=UTIMES, data=st.data())
@example(utime=7, data=None)
def test_encoders_write_drakes_bytes(kind, utime, data):
    ref_encode, wire_encode, _, _, size = KINDS[kind]
    if data is None:  # NaN, inf and a value past float32's range
        cases = [[math.nan] * size, [math.inf, -math.inf] + [0.0] * (size - 2), [1e39] * size]
    else:
        cases = [data.draw(st.lists(SMALL_FLOAT, min_size=size, max_size=size))]
    for values in cases:
        expected = _outcome(lambda v=values: ref_encode(utime, v), ref.MessageError)
        got = _outcome(lambda v=values: wire_encode(utime, v), ref.MessageError)
        assert got == expected
        if got[0] == "ok":  # sent as given; both decoders see the same values
            _decode_both(kind, got[1])


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_encoders_take_arrays_and_refuse_wrong_sizes(kind):
    ref_encode, wire_encode, _, _, size = KINDS[kind]
    for values in (
        np.arange(size, dtype=np.float32) / 10,
        np.arange(size).reshape(size, 1) / 10,
        tuple(range(size)),
        [0.0] * (size - 1),
        [0.0] * (size + 1),
        [],
    ):
        expected = _outcome(lambda v=values: ref_encode(np.int64(42), v), ref.MessageError)
        got = _outcome(lambda v=values: wire_encode(np.int64(42), v), ref.MessageError)
        assert got == expected
    assert _outcome(lambda: wire_encode(1, [0.0] * (size + 1)), ref.MessageError) == (
        "raised",
        "ValueError",
    )


# --- decoding: generated messages --------------------------------------------------------


@pytest.mark.parametrize("kind", sorted(KINDS))
@SETTINGS
@given(
    utime=st.integers(-(2**63), 2**63 - 1) | st.sampled_from([-1, 0, 2**62, 2**62 + 1]),
    data=st.data(),
)
def test_decoders_agree_on_encoded_messages(kind, utime, data):
    _, wire_encode, _, _, size = KINDS[kind]
    near = st.one_of(
        st.floats(-1.25, 2.75, width=32),  # the pose's and the ball's ranges and past them
        st.floats(-0.25, 0.25, width=32),  # the twist's
        st.floats(-1200, 1200),  # the wrench's
        st.sampled_from([0.0, -0.0, 1.0, 0.5, math.nan, math.inf, -math.inf, 0.1, 0.2, -0.2]),
        st.floats(width=32),
    )
    values = data.draw(st.lists(near, min_size=size, max_size=size))
    _decode_all(wire_encode(utime, values))


@SETTINGS
@given(
    utime=st.integers(-(2**63), 2**63 - 1),
    names=st.lists(
        st.sampled_from(
            ref.TWIST_NAMES + ref.POSE_NAMES + ref.BALL_NAMES + ("X", "", "x ", "d\0", "é")
        )
        | st.text(max_size=12),
        max_size=5,
    ),
    values=st.lists(st.floats(width=32), min_size=5, max_size=5),
)
@example(utime=1, names=list(ref.TWIST_NAMES), values=[0.0] * 5)
@example(utime=1, names=["z_dot", "x_dot", "theta_dot"], values=[0.0] * 5)
@example(utime=1, names=["d", "d_dot", "valid", "x"], values=[0.0] * 5)
@example(utime=1, names=[], values=[0.0] * 5)
def test_decoders_agree_on_any_robot_state(utime, names, values):
    outcomes = _decode_all(_named(utime, names, values[: len(names)]))
    assert outcomes["wrench"] == ("rejected", "foreign_type")


@SETTINGS
@given(
    timestamp=st.integers(-(2**63), 2**63 - 1) | st.sampled_from([0, 2**62, 2**62 + 1]),
    values=st.lists(
        st.floats(-150, 150) | st.floats(-1100, 1100) | ANY_FLOAT, min_size=6, max_size=6
    ),
)
def test_decoders_agree_on_any_force_torque(timestamp, values):
    outcomes = _decode_all(_force_torque(timestamp, *values))
    assert all(outcomes[kind] == ("rejected", "foreign_type") for kind in NAMED)


GOOD = {
    "twist": wire.encode_twist_command(10, [0.05, -0.1, 0.2]),
    "status": wire.encode_robot_status(10, [0.6, 0.9, -0.05]),
    "wrench": wire.encode_wrist_wrench(10, [0.5, 1.0, -0.5, 3.0, -4.0, -11.0]),
    "ball": wire.encode_ball_measurement(10, [0.25, -0.5, 1.0]),
}


@pytest.mark.parametrize("kind", sorted(KINDS))
@SETTINGS
@given(data=st.data())
def test_decoders_agree_on_damaged_bytes(kind, data):
    """Cut, extended, overwritten or spliced bytes of a good message."""
    good = GOOD[kind]
    how = data.draw(st.sampled_from(["cut", "extend", "overwrite", "splice", "random_tail"]))
    if how == "cut":
        damaged = good[: data.draw(st.integers(0, len(good) - 1))]
    elif how == "extend":
        damaged = good + data.draw(st.binary(min_size=1, max_size=12))
    elif how == "overwrite":
        damaged = bytearray(good)
        for _ in range(data.draw(st.integers(1, 3))):
            damaged[data.draw(st.integers(0, len(good) - 1))] = data.draw(st.integers(0, 255))
        damaged = bytes(damaged)
    elif how == "splice":
        cut = data.draw(st.integers(8, len(good)))
        damaged = good[:cut] + data.draw(st.binary(max_size=8)) + good[cut:]
    else:
        damaged = good[:8] + data.draw(st.binary(max_size=80))
    _decode_all(damaged)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_decoders_agree_on_every_cut_and_a_trailing_byte(kind):
    good = GOOD[kind]
    assert _decode_both(kind, good)[0] == "ok"
    for cut in range(len(good)):
        assert _decode_both(kind, good[:cut]) == ("rejected", "truncated")
    assert _decode_both(kind, good + b"\0") == ("rejected", "truncated")
    assert _decode_both(kind, bytearray(good))[0] == "ok"  # any bytes-like


# --- decoding: edge cases, each with the reason lcm_messages gives -----------------------

TWIST = _entries(ref.TWIST_NAMES)
FLOATS0 = struct.pack(">3f", 0, 0, 0)
EDGE_CASES = {
    # name: (kind, bytes, expected outcome's first two items)
    "empty": ("twist", b"", "truncated"),
    "seven_bytes": ("status", wire.ROBOT_STATE_FINGERPRINT[:7], "truncated"),
    "fingerprint_only": ("ball", wire.ROBOT_STATE_FINGERPRINT, "truncated"),
    "ft_fingerprint_only": ("wrench", wire.FORCE_TORQUE_FINGERPRINT, "truncated"),
    "scope_type": ("twist", lcmt_scope().encode(), "foreign_type"),
    "random_fingerprint": ("wrench", bytes(8) + bytes(56), "foreign_type"),
    "zero_entries": ("twist", _raw_state(1, 0, [], b""), "wrong_fields"),
    "zero_entries_trailing": ("twist", _raw_state(1, 0, [], b"\0"), "truncated"),
    "negative_count": ("twist", _raw_state(1, -1, [], b""), "truncated"),
    "negative_count_tail": ("status", _raw_state(1, -3, TWIST, FLOATS0), "truncated"),
    "huge_count": ("twist", _raw_state(1, 32767, TWIST, FLOATS0), "truncated"),
    "four_entries": ("twist", _named(1, ref.TWIST_NAMES + ("x",), [0] * 4), "wrong_fields"),
    "two_entries": ("ball", _named(1, ref.BALL_NAMES[:2], [0] * 2), "wrong_fields"),
    "renamed": ("status", _named(1, ("x", "y", "theta"), [0] * 3), "wrong_fields"),
    "upper_case": ("ball", _named(1, ("D", "d_dot", "valid"), [0] * 3), "wrong_fields"),
    "reordered": ("twist", _named(1, ("z_dot", "x_dot", "theta_dot"), [0] * 3), "wrong_fields"),
    "twist_names_as_status": ("status", GOOD["twist"], "wrong_fields"),
    # lcm-gen's decoder drops a string's last byte unchecked: "x_dotZ" reads as "x_dot".
    "no_nul": ("twist", _raw_state(1, 3, [(6, b"x_dotZ")] + TWIST[1:], FLOATS0), "ok"),
    "zero_length_string": ("twist", _raw_state(1, 3, [(0, b"")] + TWIST[1:], FLOATS0), "trunc"),
    "string_past_end": ("twist", _raw_state(1, 3, TWIST[:2] + [(99, b"theta")], b""), "trunc"),
    # The re-encoded length is what counts: an empty string field (4 bytes, re-encoded as
    # 5) and one trailing byte cancel out, so the bytes decode and the names are wrong.
    "empty_string_and_a_byte": (
        "twist",
        _raw_state(1, 3, [(0, b"")] + TWIST[1:], FLOATS0 + b"\0"),
        "wrong_fields",
    ),
    "bad_utf8": ("twist", _raw_state(1, 3, [(6, b"x_do\xff\0")] + TWIST[1:], FLOATS0), "trunc"),
    "utime_negative": ("twist", wire.encode_twist_command(-1, [0, 0, 0]), "bad_utime"),
    "utime_max": ("status", wire.encode_robot_status(2**62, [0, 0, 0]), "ok"),
    "utime_past_max": ("status", wire.encode_robot_status(2**62 + 1, [0, 0, 0]), "bad_utime"),
    "ft_utime_past_max": ("wrench", _force_torque(2**62 + 1, *[0.0] * 6), "bad_utime"),
    "ft_utime_min": ("wrench", _force_torque(-(2**63), *[0.0] * 6), "bad_utime"),
    "bad_utime_before_names": ("twist", _named(-5, ("a",), [math.nan]), "bad_utime"),
    "names_before_nan": ("twist", _named(1, ("a", "b", "c"), [math.nan] * 3), "wrong_fields"),
    "twist_nan": ("twist", wire.encode_twist_command(1, [0, math.nan, 0]), "non_finite"),
    "twist_inf": ("twist", wire.encode_twist_command(1, [0, 0, -math.inf]), "non_finite"),
    "twist_at_xi": ("twist", wire.encode_twist_command(1, [0.1, -0.1, 0.2]), "ok"),
    "twist_past_xi": ("twist", wire.encode_twist_command(1, [0.1 + 3e-6, 0, 0]), "out_of_range"),
    "status_nan": ("status", wire.encode_robot_status(1, [math.nan, 0, 0]), "non_finite"),
    "status_out": ("status", wire.encode_robot_status(1, [0, 2.6, 0]), "out_of_range"),
    "status_theta": ("status", wire.encode_robot_status(1, [0, 0, -1.6]), "out_of_range"),
    "wrench_nan": ("wrench", wire.encode_wrist_wrench(1, [0, 0, 0, math.nan, 0, 0]), "non_finite"),
    "torque_out": ("wrench", wire.encode_wrist_wrench(1, [0, 100.5, 0, 0, 0, 0]), "out_of_range"),
    "force_out": ("wrench", wire.encode_wrist_wrench(1, [0, 0, 0, 0, 0, -1000.5]), "out_of_range"),
    "force_edge": ("wrench", wire.encode_wrist_wrench(1, [100, -100, 0, 1000, 0, -1000]), "ok"),
    "ball_dropout_nan": ("ball", wire.encode_ball_measurement(1, [math.nan] * 2 + [0]), "ok"),
    "ball_dropout_neg0": ("ball", wire.encode_ball_measurement(1, [5.0, 99.0, -0.0]), "ok"),
    "ball_valid_half": ("ball", wire.encode_ball_measurement(1, [0.5, 0, 0.5]), "out_of_range"),
    "ball_valid_nan": ("ball", wire.encode_ball_measurement(1, [0.5, 0, math.nan]), "out_of_range"),
    "ball_valid_two": ("ball", wire.encode_ball_measurement(1, [0.5, 0, 2.0]), "out_of_range"),
    "ball_d_nan": ("ball", wire.encode_ball_measurement(1, [math.nan, 0, 1]), "non_finite"),
    "ball_d_out": ("ball", wire.encode_ball_measurement(1, [1.3, 0, 1]), "out_of_range"),
    "ball_speed_out": ("ball", wire.encode_ball_measurement(1, [0.5, -10.5, 1]), "out_of_range"),
}


@pytest.mark.parametrize("name", sorted(EDGE_CASES))
def test_decoders_agree_on_edge_cases(name):
    kind, data, expected = EDGE_CASES[name]
    expected = "truncated" if expected == "trunc" else expected
    got = _decode_both(kind, data)
    assert (got[0] if expected == "ok" else got[1]) == expected, got


def test_decoded_values():
    """What the decoders return (the reference agrees, by the tests above)."""
    utime, twist = wire.decode_twist_command(wire.encode_twist_command(3, [0.1, -0.1, 0.2]), XI)
    assert utime == 3
    np.testing.assert_array_equal(twist, XI * np.array([1, -1, 1]))  # float32 rounding clipped
    _, twist = wire.decode_twist_command(wire.encode_twist_command(3, [0.05, 0, -0.01]), XI)
    np.testing.assert_array_equal(twist, np.float32([0.05, 0, -0.01]).astype(float))
    decoded = wire.decode_robot_status(wire.encode_robot_status(2**40, [0.61, 0.93, -0.05]))
    assert decoded.utime == 2**40
    np.testing.assert_array_equal(decoded.values, np.float32([0.61, 0.93, -0.05]).astype(float))
    wrench = [0.5, -1.25, 0.0, 3.0, -4.5, -9.81]
    np.testing.assert_array_equal(
        wire.decode_wrist_wrench(wire.encode_wrist_wrench(1, wrench)).values, wrench
    )
    raw = lcmt_force_torque.decode(wire.encode_wrist_wrench(7, wrench))
    assert (raw.timestamp, raw.tx, raw.ty, raw.fx, raw.fz) == (7, 0.5, -1.25, 3.0, -9.81)
    _, ball = wire.decode_ball_measurement(wire.encode_ball_measurement(1, [9.0, 9.0, 0.0]))
    np.testing.assert_array_equal(ball, [0.0, 0.0, 0.0])


# --- the twist's bounds ------------------------------------------------------------------


@SETTINGS
@given(
    xi=st.lists(st.floats(1e-3, 0.25), min_size=3, max_size=3),
    factors=st.lists(
        st.floats(-1.05, 1.05) | st.sampled_from([-1.0, 1.0, 0.0]), min_size=3, max_size=3
    ),
    nudge=st.sampled_from([0.0, 5e-7, -5e-7, 1e-6, 2e-6, -2e-6]),
)
def test_twist_bounds_agree(xi, factors, nudge):
    values = [f * b + nudge for f, b in zip(factors, xi, strict=True)]
    data = wire.encode_twist_command(1, values)
    expected = _outcome(lambda: ref.decode_twist_command(data, xi), ref.MessageError)
    got = _outcome(lambda: wire.decode_twist_command(data, xi), wire.WireError)
    assert got == expected
    if got[0] == "ok":
        assert all(abs(v) <= b for v, b in zip(got[1][1], xi, strict=True))


@pytest.mark.parametrize(
    "xi", [[0.1, 0.1], [0.1, 0.1, 0.0], [0.1, -0.1, 0.2], [0.1, math.nan, 0.2], [[0.1] * 3]]
)
def test_bad_max_velocity_is_a_value_error_after_the_message_checks(xi):
    for data in (GOOD["twist"], GOOD["twist"][:-1]):
        expected = _outcome(lambda d=data: ref.decode_twist_command(d, xi), ref.MessageError)
        got = _outcome(lambda d=data: wire.decode_twist_command(d, xi), wire.WireError)
        assert got == expected
    assert got == ("rejected", "truncated")  # the cut message, checked first
    good = _outcome(lambda: wire.decode_twist_command(GOOD["twist"], xi), wire.WireError)
    assert good == ("raised", "ValueError")
