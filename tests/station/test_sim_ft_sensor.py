"""Wrist F/T from the plant's reaction forces: at rest, far end free, it carries the
weight of everything distal to the sensor weld (palm, plank, ball) and its moment."""

import numpy as np
import pytest
from _sim_helpers import run_station

from drake_phri.station.scenario import Scenario

G = 9.81
PALM_MASS = 0.58  # kg, PR2 gripper palm (reference table)
PALM_COM_X = 0.066  # m from the sensor weld
TOOL_X = 0.18  # m, palm -> tool frame (= plank's robot grip)


def test_wrench_at_rest_is_the_distal_weight_and_moment():
    scenario = Scenario()
    scenario.fixture.enabled = False  # the far end is free
    out = run_station(scenario, [0.0, 0.0, 0.0], duration=1.0, sample_period=0.25)
    tx, ty, tz, fx, fy, fz = out["wrist_wrench"][-1]
    plank, ball = scenario.plank, scenario.ball
    weight = (PALM_MASS + plank.mass + ball.mass) * G
    assert np.linalg.norm([fx, fy, fz]) == pytest.approx(weight, rel=0.02)
    # The hand is level (sensor axes = world axes): the load pulls straight down on it.
    assert abs(out["ee_pose"][-1, 2]) < 0.01
    assert fz == pytest.approx(-weight, rel=0.02)
    # Static moment about the sensor of the weights in front of it (ball where it is).
    d = out["true_ball_state"][-1, 0]
    moment = G * (
        PALM_MASS * PALM_COM_X
        + plank.mass * (TOOL_X + plank.length / 2)
        + ball.mass * (TOOL_X + d * plank.length)
    )
    assert ty == pytest.approx(moment, rel=0.02)
    assert abs(tx) < 0.02 * moment and abs(tz) < 0.02 * moment

