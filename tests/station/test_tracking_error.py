"""The diff IK's joint target stays within arm.max_tracking_error of the measured joints.

A pitch command that the partner's grip resists holds the wrist at its effort limit;
without the bound the joint target runs away from the measured joints (wind-up).
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_phri.station import models
from drake_phri.station.scenario import ScenarioError, load_scenario, validate_scenario
from drake_phri.station.sim_station import make_sim_station
from drake_phri.systems import ports

WRIST_FLEX = 5  # models.ARM_JOINTS order


def _tracking_errors(max_tracking_error: float) -> tuple[np.ndarray, np.ndarray]:
    """|q_d - q| (rows: 10 ms samples, columns: the 7 joints) and the wrist flex's applied
    torque, under theta_dot = +0.2 rad/s for 1.5 s then -0.2 rad/s for 1.5 s with the
    equal partner holding the far end and carrying none of the plank."""
    sc = load_scenario("diagrams/sim_equal_partner.yaml")
    sc.arm.max_tracking_error = max_tracking_error
    sc.human.weight_support = 0.0  # the arm holds the whole plank: the wrist nearer its limit
    station = make_sim_station(sc)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    plant = station.GetSubsystemByName("plant")
    arm = plant.GetModelInstanceByName(models.ARM_MODEL)
    controller = station.GetSubsystemByName("arm_controller")
    command = station.GetInputPort(ports.EE_VELOCITY_COMMAND)
    errors, wrist = [], []
    for end, theta_dot in ((1.5, 0.2), (3.0, -0.2)):
        command.FixValue(context, np.array([0.0, 0.0, theta_dot]))
        while context.get_time() < end - 1e-9:
            simulator.AdvanceTo(context.get_time() + 0.01)
            plant_context = plant.GetMyContextFromRoot(context)
            q = plant.GetPositions(plant_context, arm)
            q_d = controller.GetOutputPort("desired_state").Eval(
                controller.GetMyContextFromRoot(context))[:7]
            errors.append(np.abs(q_d - q))
            wrist.append(plant.get_net_actuation_output_port(arm).Eval(plant_context)[WRIST_FLEX])
    return np.array(errors), np.array(wrist)


def test_the_joint_target_stays_near_the_measured_joints_while_the_wrist_is_at_its_limit():
    bound = load_scenario("diagrams/sim_equal_partner.yaml").arm.max_tracking_error
    errors, wrist = _tracking_errors(bound)
    limit = 10.0  # N m, the wrist flex's URDF effort limit (models/)
    assert np.mean(np.abs(wrist) >= limit - 1e-6) > 0.2  # the case the bound is for
    # sampled after an IK step, which moves q_d by at most one step of joint velocity
    assert errors.max() <= 1.5 * bound


def test_without_a_tight_bound_the_target_winds_up():
    errors, _ = _tracking_errors(1.0)
    assert errors[:, WRIST_FLEX].max() > 0.3  # rad: 15 x the default bound


@pytest.mark.parametrize("value", [0.0, -0.01, float("nan"), float("inf")])
def test_a_bad_max_tracking_error_is_refused(value):
    sc = load_scenario("diagrams/sim_equal_partner.yaml")
    sc.arm.max_tracking_error = value
    with pytest.raises(ScenarioError, match="arm.max_tracking_error"):
        validate_scenario(sc)
