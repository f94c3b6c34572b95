"""Cartesian velocity control: a command within the limits is tracked, one beyond is
clamped, a bad one gives zero velocity, and y, roll, yaw hold (fixture off)."""

import numpy as np
import pytest
from _sim_helpers import run_station, window_velocities

from drake_phri.station.scenario import Scenario

LIMITS = np.array([0.1, 0.1, 0.2])


def free_end_scenario(initial_q=None) -> Scenario:
    scenario = Scenario()
    scenario.fixture.enabled = False
    if initial_q is not None:
        scenario.arm.initial_q = list(initial_q)
    return scenario


def test_constant_command_is_tracked_within_5_percent_after_half_a_second():
    command = np.array([0.04, -0.03, 0.1])
    out = run_station(free_end_scenario(), command, duration=1.5)
    # Mean velocity over each 0.25 s (one decision period) from t = 0.5 s.
    v = window_velocities(out["t"], out["ee_pose"], start=0.5, window=0.25)
    assert len(v) == 4
    assert np.all(np.abs(v - command) <= 0.05 * np.abs(command)), v
    np.testing.assert_allclose(out["clamped"], command)


def test_command_beyond_the_limits_is_clamped():
    command = np.array([-0.3, -0.25, 0.6])
    out = run_station(free_end_scenario(), command, duration=1.5)
    clamped = np.clip(command, -LIMITS, LIMITS)
    np.testing.assert_allclose(out["clamped"], clamped)
    v = window_velocities(out["t"], out["ee_pose"], start=0.5, window=1.0)
    assert np.all(np.abs(v[0] - clamped) <= 0.05 * np.abs(clamped)), v


def test_non_finite_command_holds_still():
    out = run_station(free_end_scenario(), [np.nan, 0.05, 0.0], duration=0.5)
    np.testing.assert_array_equal(out["clamped"], np.zeros(3))
    drift = np.abs(out["ee_pose"] - out["ee_pose"][0]).max(axis=0)
    assert np.all(drift < 1e-3), drift


def test_y_roll_yaw_hold_over_5_s_from_a_non_planar_posture():
    # Shoulder pan and upper-arm roll away from the planar nominal posture, so the
    # held y, roll and yaw (0.31 m, 0.29 rad, 0.19 rad) need all seven joints.
    q = [0.25, 0.2, 0.3, -1.2, np.pi, -1.0, np.pi]
    command = np.array([-0.02, -0.01, 0.04])
    out = run_station(free_end_scenario(q), command, duration=5.0, sample_period=0.1)
    y, roll, yaw = (out["plank_yrpy"] - out["plank_yrpy"][0]).T
    assert abs(out["plank_yrpy"][0, 1]) > 0.2  # really not planar
    assert np.abs(y).max() < 1e-3
    assert np.abs(roll).max() < 0.01 and np.abs(yaw).max() < 0.01
    # And the commanded motion happened meanwhile.
    v = window_velocities(out["t"], out["ee_pose"], start=0.5, window=4.5)[0]
    assert v == pytest.approx(command, rel=0.05)
