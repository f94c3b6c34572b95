"""PdInverseDynamicsController: InverseDynamicsController(ki = 0)'s torques, no continuous state."""

import numpy as np
import pytest
from pydrake.systems.controllers import InverseDynamicsController

from drake_phri.station.joint_controller import PdInverseDynamicsController
from drake_phri.station.scenario import Scenario
from drake_phri.station.sim_station import make_arm_plant, make_sim_station


def _torques(controller, x, x_d):
    context = controller.CreateDefaultContext()
    controller.get_input_port_estimated_state().FixValue(context, x)
    controller.get_input_port_desired_state().FixValue(context, x_d)
    return np.array(controller.get_output_port_control().Eval(context))


def test_torques_bit_identical_to_inverse_dynamics_controller():
    scenario = Scenario()
    plant = make_arm_plant(scenario, with_payload=True)
    n = plant.num_positions()
    kp, kd = np.full(n, scenario.arm.kp), np.full(n, scenario.arm.kd)
    ours = PdInverseDynamicsController(plant, kp, kd)
    drakes = InverseDynamicsController(
        plant, kp=kp, ki=np.zeros(n), kd=kd, has_reference_acceleration=False
    )
    rng = np.random.default_rng(3)
    for _ in range(50):
        x = rng.normal(0.0, 1.0, 2 * n)
        x_d = x + rng.normal(0.0, 0.05, 2 * n)
        tau = _torques(ours, x, x_d)
        assert np.array_equal(tau, _torques(drakes, x, x_d))
    assert ours.CreateDefaultContext().num_continuous_states() == 0


def test_station_has_no_continuous_state():
    # One continuous state would make the Simulator integrate between plant steps.
    station = make_sim_station(Scenario())
    assert station.CreateDefaultContext().num_continuous_states() == 0


def test_gain_sizes_are_checked():
    plant = make_arm_plant(Scenario(), with_payload=True)
    with pytest.raises(ValueError, match="kp, kd of size 7"):
        PdInverseDynamicsController(plant, np.ones(6), np.ones(7))
