"""A partner's weight support (human.weight_support) takes its share of the plank off the
arm: at rest the far end stays where it started and the wrist flex carries the closed-form
remainder (sim_station.add_partner_support_offset)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_phri.station import models
from drake_phri.station.arm_load import static_arm_torque
from drake_phri.station.scenario import load_scenario
from drake_phri.station.sim_station import make_sim_station
from drake_phri.systems.configs import PassivePartner

G = 9.81
WRIST_TO_GRIP = 0.0356 + 0.18  # m, wrist flex axis to the tool frame along the hand
WRIST_FLEX = models.ARM_JOINTS.index("l_wrist_flex_joint")


def hold_still(weight_support: float, duration: float = 1.5):
    """A passive partner (holds its start pose), zero command; returns the scenario, the
    arm's applied torques (N m), the partner's force (N, world) and its grip's rise (m)."""
    sc = load_scenario("sim_equal_partner")
    sc.human.role = PassivePartner()
    sc.human.weight_support = weight_support
    sc.human.noise_std = sc.human.velocity_noise_std = 0.0
    # The ball at the plank's centre, where the joint controller's model of it is: its
    # feed-forward then holds the load exactly, with no error left for the partner.
    sc.ball.initial_d = 0.5
    station = make_sim_station(sc)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.GetInputPort("ee_velocity_command").FixValue(context, np.zeros(3))
    plant = station.GetSubsystemByName("plant")
    grip = plant.GetFrameByName(models.HUMAN_GRIP_FRAME)
    plant_context = plant.GetMyContextFromRoot(context)
    z0 = grip.CalcPoseInWorld(plant_context).translation()[2]
    simulator.AdvanceTo(duration)
    arm = plant.GetModelInstanceByName(models.ARM_MODEL)
    tau = plant.get_net_actuation_output_port(arm).Eval(plant_context)
    force = station.GetOutputPort("sim_human_wrench").Eval(context)[3:]
    rise = grip.CalcPoseInWorld(plant_context).translation()[2] - z0
    return sc, np.array(tau), np.array(force), rise


def test_half_the_plank_on_the_partner_takes_it_off_the_wrist():
    sc, tau, force, rise = hold_still(0.5)
    weight = (sc.plank.mass + sc.ball.mass) * G
    s = sc.ball.initial_d * sc.plank.length
    expected = G * (sc.plank.mass * (WRIST_TO_GRIP + 0.5) + sc.ball.mass * (WRIST_TO_GRIP + s))
    expected -= 0.5 * weight * (WRIST_TO_GRIP + sc.plank.length)
    assert abs(tau[WRIST_FLEX]) == pytest.approx(expected, abs=0.05)
    assert tau[WRIST_FLEX] == pytest.approx(static_arm_torque(sc)[0][WRIST_FLEX], abs=0.05)
    # The partner's hands carry their share and no more: the far end has not moved.
    assert force[2] == pytest.approx(0.5 * weight, abs=0.1)
    assert abs(rise) < 2e-4


def test_without_support_the_arm_carries_the_whole_plank():
    sc, tau, force, rise = hold_still(0.0, duration=1.0)
    s = sc.ball.initial_d * sc.plank.length
    expected = G * (sc.plank.mass * (WRIST_TO_GRIP + 0.5) + sc.ball.mass * (WRIST_TO_GRIP + s))
    assert abs(tau[WRIST_FLEX]) == pytest.approx(expected, abs=0.05)
    assert abs(force[2]) < 0.1 and abs(rise) < 2e-4
    station = make_sim_station(sc)
    assert not station.HasSubsystemNamed("partner_support_offset")
