"""The ball rolls without slipping: on a plank welded at a fixed pitch alpha its centre
accelerates at (5/7) g sin(alpha) (solid) or (3/5) g sin(alpha) (hollow), and it stops
at the plank's end. The plank and ball are the station's own model and coupler."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_phri.station import models
from drake_phri.station.scenario import Scenario
from drake_phri.station.sim_plant import add_ball_coupler, set_default_ball_position

G = 9.81


def tilted_plank(scenario: Scenario, alpha: float):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(scenario.plant_config, builder)
    sdf = models.plank_and_ball_sdf(scenario.plank, scenario.ball)
    (plank,) = models.make_parser(plant).AddModelsFromString(sdf, "sdf")
    # Pitch alpha about +Y: the far end (d = 1) goes down by L sin(alpha).
    X_WG = RigidTransform(RotationMatrix.MakeYRotation(alpha), [0.0, 0.0, 1.0])
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(models.ROBOT_GRIP_FRAME), X_WG)
    add_ball_coupler(plant, plank, scenario.ball)
    set_default_ball_position(plant, plank, scenario.plank, scenario.ball)
    plant.Finalize()
    diagram = builder.Build()
    return diagram, plant, plank


@pytest.mark.parametrize("hollow, factor", [(False, 5 / 7), (True, 3 / 5)])
def test_ball_acceleration_and_stop_at_the_end(hollow, factor):
    scenario = Scenario()
    scenario.ball.hollow = hollow
    scenario.ball.initial_d = 0.2
    alpha = 0.08
    diagram, plant, plank = tilted_plank(scenario, alpha)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(context)
    slide = plant.GetJointByName(models.BALL_SLIDE_JOINT, plank)
    spin = plant.GetJointByName(models.BALL_SPIN_JOINT, plank)

    # Free rolling while the ball is on the plank: fit s(t) = s0 + v0 t + a t^2 / 2.
    times = np.arange(0.0, 0.6 + 1e-9, 0.02)
    s, phi = [], []
    for t in times:
        simulator.AdvanceTo(t)
        s.append(slide.get_translation(plant_context))
        phi.append(spin.get_angle(plant_context))
    s, phi = np.array(s), np.array(phi)
    lo, hi = models.ball_travel_limits(scenario.plank, scenario.ball)
    assert lo < s.min() and s.max() < hi  # the fit window is free rolling
    A = np.column_stack([np.ones_like(times), times, 0.5 * times**2])
    (_, _, a), *_ = np.linalg.lstsq(A, s, rcond=None)
    expected = factor * G * np.sin(alpha)
    assert a == pytest.approx(expected, rel=0.02)
    # Rolling without slipping: s = r * phi along the way.
    assert s - s[0] == pytest.approx(scenario.ball.radius * (phi - phi[0]), abs=1e-6)

    # It then stops against the far rim (the joint limit) and stays there.
    simulator.AdvanceTo(3.0)
    assert slide.get_translation(plant_context) == pytest.approx(hi, abs=1e-3)
    assert abs(slide.get_translation_rate(plant_context)) < 1e-3
    simulator.AdvanceTo(3.5)
    assert slide.get_translation(plant_context) == pytest.approx(hi, abs=1e-3)


def test_level_plank_keeps_the_ball_still():
    scenario = Scenario()
    diagram, plant, plank = tilted_plank(scenario, 0.0)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.0)
    plant_context = plant.GetMyContextFromRoot(simulator.get_context())
    slide = plant.GetJointByName(models.BALL_SLIDE_JOINT, plank)
    s0 = scenario.ball.initial_d * scenario.plank.length
    assert slide.get_translation(plant_context) == pytest.approx(s0, abs=1e-6)
