"""DifferentialIk: the closed form where no bound binds, Drake's QP where one does."""

import numpy as np
import pytest
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsParameters,
    DoDifferentialInverseKinematics,
)
from pydrake.multibody.tree import JacobianWrtVariable

from drake_phri.station import models
from drake_phri.station.diff_ik import DifferentialIk
from drake_phri.station.scenario import Scenario
from drake_phri.station.sim_plant import NOMINAL_ARM_Q, make_arm_plant

H = 0.01


def _arm():
    plant = make_arm_plant(Scenario(), with_payload=True)
    n = plant.num_positions()
    p = DifferentialInverseKinematicsParameters(n, n)
    p.set_time_step(H)
    p.set_nominal_joint_position(NOMINAL_ARM_Q)
    p.set_joint_centering_gain(np.eye(n))
    p.set_joint_position_limits((plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()))
    p.set_joint_velocity_limits((plant.GetVelocityLowerLimits(), plant.GetVelocityUpperLimits()))
    return plant, p


def _jacobian(plant, context, q):
    plant.SetPositions(context, q)
    frame, world = plant.GetFrameByName(models.TOOL_FRAME), plant.world_frame()
    return plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kV, frame, np.zeros(3), world, world
    )


def _drake(q, V, J, p):
    result = DoDifferentialInverseKinematics(q, np.zeros(len(q)), V, J, p)
    return np.asarray(result.joint_velocities).reshape(-1)


def test_closed_form_matches_drakes_qp():
    plant, p = _arm()
    context = plant.CreateDefaultContext()
    ik = DifferentialIk(p)
    rng = np.random.default_rng(0)
    for _ in range(100):
        q = NOMINAL_ARM_Q + rng.normal(0.0, 0.1, 7)
        J = _jacobian(plant, context, q)
        V = rng.normal(0.0, 0.1, 6)
        v, solved = ik.solve(q, V, J)
        assert solved
        np.testing.assert_allclose(v, _drake(q, V, J, p), rtol=0, atol=1e-12)
    assert ik.fallbacks == 0


def test_a_binding_limit_goes_to_drakes_solver():
    plant, p = _arm()
    context = plant.CreateDefaultContext()
    ik = DifferentialIk(p)
    # Elbow flex (joint 3) a hair inside its upper limit, the motion asked for pushes it on.
    q = NOMINAL_ARM_Q.copy()
    q[3] = plant.GetPositionUpperLimits()[3] - 1e-4
    J = _jacobian(plant, context, q)
    V = J @ np.eye(7)[3]  # the tool's motion for the elbow alone at 1 rad/s
    v, solved = ik.solve(q, V, J)
    assert ik.fallbacks == 1
    assert solved
    np.testing.assert_array_equal(v, _drake(q, V, J, p))
    assert q[3] + H * v[3] <= plant.GetPositionUpperLimits()[3] + 1e-9


def test_unsupported_parameters_are_refused():
    _, p = _arm()
    p.set_joint_acceleration_limits((np.full(7, -1.0), np.full(7, 1.0)))
    with pytest.raises(ValueError, match="acceleration limits"):
        DifferentialIk(p)
