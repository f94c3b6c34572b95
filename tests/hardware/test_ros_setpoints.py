"""SetpointStream (drake_phri/hardware/ros/setpoints.py): the twist integrated into pose
setpoints, never faster than xi, never further than max_lead from the measured pose."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from drake_phri.hardware.ros.setpoints import SetpointStream

XI = np.array([0.1, 0.1, 0.2])
LEAD = np.array([0.04, 0.04, 0.1])
DT = 0.02


def test_the_first_setpoint_is_the_measured_pose_and_a_zero_twist_holds_it():
    stream = SetpointStream(XI, LEAD)
    measured = np.array([0.8, 0.9, 0.05])
    first = stream.step([0.1, 0.0, 0.0], measured, DT)
    np.testing.assert_array_equal(first, measured)
    held = [stream.step([0.0, 0.0, 0.0], measured, DT) for _ in range(10)]
    for setpoint in held:
        np.testing.assert_array_equal(setpoint, measured)


def test_a_tracked_twist_integrates_to_the_closed_form_pose():
    stream = SetpointStream(XI, LEAD)
    twist = np.array([0.05, -0.02, 0.1])
    pose = np.array([0.8, 0.9, 0.0])
    stream.step(twist, pose, DT)
    for _ in range(50):  # the arm follows exactly: the lead stays twist * DT
        setpoint = stream.step(twist, pose, DT)
        pose = setpoint.copy()
    np.testing.assert_allclose(pose, [0.8, 0.9, 0.0] + 50 * DT * twist, atol=1e-12)


def test_a_blocked_arm_keeps_the_setpoint_within_the_lead():
    stream = SetpointStream(XI, LEAD)
    measured = np.array([0.8, 0.9, 0.0])
    stream.step(XI, measured, DT)
    for _ in range(200):  # the arm never moves
        setpoint = stream.step(XI, measured, DT)
    np.testing.assert_allclose(setpoint, measured + LEAD)


def test_a_pose_running_away_faster_than_xi_stops_the_stream_then_it_reanchors():
    stream = SetpointStream(XI, LEAD)
    measured = np.array([0.8, 0.9, 0.0])
    stream.step([0, 0, 0], measured, DT)
    pushed = measured + [0.1, 0, 0]  # 10 cm in one period: the partner pushed the hand
    assert stream.step([0, 0, 0], pushed, DT) is None
    np.testing.assert_array_equal(stream.step([0, 0, 0], pushed, DT), pushed)


def test_a_non_finite_pose_or_twist_sends_nothing():
    stream = SetpointStream(XI, LEAD)
    assert stream.step([0, 0, 0], [np.nan, 0.9, 0.0], DT) is None
    stream.step([0, 0, 0], [0.8, 0.9, 0.0], DT)
    assert stream.step([np.inf, 0, 0], [0.8, 0.9, 0.0], DT) is None
    assert stream.setpoint is None  # re-anchors


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3),  # twist (may exceed xi)
            st.lists(st.floats(-0.004, 0.004), min_size=3, max_size=3),  # arm motion
            st.floats(0.005, 0.05),  # dt
        ),
        min_size=1,
        max_size=60,
    )
)
def test_no_setpoint_leads_by_more_than_the_bound_or_moves_faster_than_xi(steps):
    stream = SetpointStream(XI, LEAD)
    measured = np.array([0.8, 0.9, 0.0])
    previous = None
    for twist, motion, dt in steps:
        measured = measured + np.asarray(motion)
        setpoint = stream.step(twist, measured, dt)
        if setpoint is None:
            previous = None
            continue
        assert np.all(np.abs(setpoint - measured) <= LEAD * (1 + 1e-9))
        if previous is not None:
            assert np.all(np.abs(setpoint - previous) <= XI * dt * (1 + 1e-9) + 1e-15)
        previous = setpoint
