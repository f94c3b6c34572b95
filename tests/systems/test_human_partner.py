"""HumanPartner: impedance in closed form, its ball controller's sign, delay, roles, NaN."""

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_phri.systems.configs import (
    EqualPartner,
    FollowerPartner,
    HumanPartnerConfig,
    LeaderPartner,
    NoPartner,
    PassivePartner,
)
from drake_phri.systems.human_partner import HumanPartner, role_gains

BODY = 2  # plank body index in the fixed inputs below
X_BG = RigidTransform([0.5, 0.0, 0.0])  # grip at the plank's +x end
X_WB0 = RigidTransform([1.0, 0.0, 1.0])
X_WG0 = X_WB0 @ X_BG


def _partner(role=None, **changes):
    config = dataclasses.replace(HumanPartnerConfig(role=role or EqualPartner()), **changes)
    return HumanPartner(config, BODY, X_BG, X_WG0, plank_travel=1.0, support_force=0.0)


def _fix(partner, context, X_WB=X_WB0, V_WB=None, ball=(0.5, 0.0), goal=0.5):
    poses = [RigidTransform()] * BODY + [X_WB]
    velocities = [SpatialVelocity.Zero()] * BODY + [V_WB or SpatialVelocity.Zero()]
    partner.GetInputPort("body_poses").FixValue(context, poses)
    partner.GetInputPort("body_spatial_velocities").FixValue(context, velocities)
    partner.GetInputPort("ball_state").FixValue(context, np.asarray(ball, dtype=float))
    partner.GetInputPort("goal").FixValue(context, [goal])


def _step(partner, context, n):
    for _ in range(n):
        context.SetTime(context.get_time() + partner.config.update_period)
        context.SetDiscreteState(partner.EvalUniquePeriodicDiscreteUpdate(context))


def test_translational_impedance_closed_form():
    partner = _partner(PassivePartner())
    context = partner.CreateDefaultContext()
    dp = np.array([0.01, -0.02, 0.03])
    v = np.array([0.1, 0.2, -0.3])
    _fix(
        partner,
        context,
        X_WB=RigidTransform(X_WB0.translation() + dp),
        V_WB=SpatialVelocity(w=np.zeros(3), v=v),
    )
    wrench = partner.GetOutputPort("wrench").Eval(context)
    np.testing.assert_allclose(wrench[3:], -600.0 * dp - 40.0 * v, atol=1e-9)
    np.testing.assert_allclose(wrench[:3], 0.0, atol=1e-9)
    (force,) = partner.GetOutputPort("spatial_force").Eval(context)
    assert int(force.body_index) == BODY
    np.testing.assert_allclose(force.p_BoBq_B, [0.5, 0.0, 0.0])
    np.testing.assert_allclose(force.F_Bq_W.translational(), wrench[3:])


def test_rotational_impedance_and_grip_point_velocity():
    partner = _partner(PassivePartner())
    context = partner.CreateDefaultContext()
    angle, w = 0.05, np.array([0.0, 0.3, 0.0])
    # Turn the plank about the grip G by `angle` about world x; spin it about y.
    R = RotationMatrix.MakeXRotation(angle)
    X_WB = RigidTransform(R, X_WG0.translation() - R @ X_BG.translation())
    _fix(partner, context, X_WB=X_WB, V_WB=SpatialVelocity(w=w, v=np.zeros(3)))
    wrench = partner.GetOutputPort("wrench").Eval(context)
    np.testing.assert_allclose(
        wrench[:3],
        [
            -partner.config.rotational_stiffness * angle,
            -partner.config.rotational_damping * 0.3,
            0.0,
        ],
        atol=1e-9,
    )
    # G moves at w x r, r = R [0.5, 0, 0] from the body origin: damping acts on that.
    v_G = np.cross(w, R @ X_BG.translation())
    np.testing.assert_allclose(wrench[3:], -40.0 * v_G, atol=1e-9)


def test_support_force_is_added_upward():
    config = HumanPartnerConfig(role=PassivePartner())
    partner = HumanPartner(config, BODY, X_BG, X_WG0, support_force=5.0)
    context = partner.CreateDefaultContext()
    _fix(partner, context)
    np.testing.assert_allclose(partner.GetOutputPort("wrench").Eval(context), [0] * 5 + [5.0])


@pytest.mark.parametrize("d, sign", [(0.8, 1.0), (0.2, -1.0)])
def test_ball_controller_sign_delay_and_steady_tilt(d, sign):
    partner = _partner(EqualPartner(), noise_std=0.0, velocity_noise_std=0.0)
    context = partner.CreateDefaultContext()
    _fix(partner, context, ball=(d, 0.0), goal=0.5)
    delay_steps = int(round(0.2 / 0.01))
    _step(partner, context, delay_steps)  # the first observation is not out of the line yet
    assert partner.GetOutputPort("reference").Eval(context)[1] == pytest.approx(
        X_WG0.translation()[2]
    )
    _step(partner, context, 300)
    x_ref, z_ref, tilt = partner.GetOutputPort("reference").Eval(context)
    kp, _ = role_gains(partner.config.role)
    expected_tilt = np.clip(kp * (d - 0.5), -0.15, 0.15)
    assert np.sign(tilt) == sign  # beyond the goal: raise the human's end (d decreases)
    assert tilt == pytest.approx(expected_tilt, rel=1e-6)
    assert z_ref - X_WG0.translation()[2] == pytest.approx(np.sin(expected_tilt), rel=1e-6)
    assert x_ref == pytest.approx(X_WG0.translation()[0])  # holds its horizontal position
    # The hand is pulled toward that reference: the force on the plank points up (down).
    assert np.sign(partner.GetOutputPort("wrench").Eval(context)[5]) == sign


def test_tilt_limit_and_look_away_relaxes_to_level():
    partner = _partner(
        LeaderPartner(), noise_std=0.0, velocity_noise_std=0.0, look_away=[[3.0, 100.0]]
    )
    context = partner.CreateDefaultContext()
    _fix(partner, context, ball=(1.0, 1.0), goal=0.0)
    _step(partner, context, 290)  # t = 2.9 s
    assert partner.GetOutputPort("reference").Eval(context)[2] == pytest.approx(0.15, rel=1e-4)
    _step(partner, context, 300)  # looking away since t = 3
    assert abs(partner.GetOutputPort("reference").Eval(context)[2]) < 1e-4


def test_passive_never_moves_and_follower_yields_horizontally():
    displaced = RigidTransform(X_WB0.translation() + [0.05, 0.0, 0.0])
    forces = {}
    for role in (PassivePartner(), FollowerPartner()):
        partner = _partner(role)
        context = partner.CreateDefaultContext()
        _fix(partner, context, X_WB=displaced, ball=(0.9, 0.0), goal=0.1)
        _step(partner, context, 500)  # 5 s = 10 follower time constants
        forces[type(role).__name__] = partner.GetOutputPort("wrench").Eval(context)[3:]
        assert partner.GetOutputPort("reference").Eval(context)[2] == 0.0
    np.testing.assert_allclose(forces["PassivePartner"], [-600.0 * 0.05, 0.0, 0.0], atol=1e-9)
    assert abs(forces["FollowerPartner"][0]) < 600.0 * 0.05 * np.exp(-9)


def test_the_follower_yields_with_its_own_time_constant():
    """x_ref moves toward the grip by period / tau of the gap per update (explicit Euler)."""
    displaced = RigidTransform(X_WB0.translation() + [0.05, 0.0, 0.0])
    for tau in (0.2, 1.0):
        partner = _partner(FollowerPartner(follow_time_constant=tau))
        context = partner.CreateDefaultContext()
        _fix(partner, context, X_WB=displaced)
        _step(partner, context, 10)
        x_ref = partner.GetOutputPort("reference").Eval(context)[0]
        x0 = X_WG0.translation()[0]
        expected = x0 + 0.05 * (1.0 - (1.0 - 0.01 / tau) ** 10)
        assert x_ref == pytest.approx(expected, rel=1e-12)


def test_the_roles_own_gains_and_an_explicit_gain():
    assert role_gains(EqualPartner()) == (0.175, 0.175)
    assert role_gains(LeaderPartner()) == (0.35, 0.35)
    assert role_gains(FollowerPartner()) == role_gains(PassivePartner()) == (0.0, 0.0)
    assert role_gains(EqualPartner(kp=0.3)) == (0.3, 0.175)
    partner = _partner(LeaderPartner(kp=0.1, kd=0.2))
    assert (partner.kp, partner.kd) == (0.1, 0.2)


def test_seeded_noise_is_reproducible():
    def run(seed):
        partner = _partner(EqualPartner(), seed=seed)
        context = partner.CreateDefaultContext()
        _fix(partner, context, ball=(0.55, 0.0), goal=0.5)
        _step(partner, context, 60)
        return np.array(partner.GetOutputPort("reference").Eval(context))

    np.testing.assert_array_equal(run(1), run(1))
    assert not np.array_equal(run(1), run(2))


def test_nan_inputs_never_raise():
    partner = _partner(EqualPartner())
    context = partner.CreateDefaultContext()
    _fix(partner, context, ball=(np.nan, 0.0), goal=np.nan)
    _step(partner, context, 50)
    assert partner.GetOutputPort("reference").Eval(context)[2] == 0.0  # unseen: level
    nan_pose = RigidTransform()
    nan_pose.set_translation([np.nan, 0.0, 0.0])
    _fix(partner, context, X_WB=nan_pose)
    _step(partner, context, 5)
    np.testing.assert_array_equal(partner.GetOutputPort("wrench").Eval(context), np.zeros(6))
    (force,) = partner.GetOutputPort("spatial_force").Eval(context)
    np.testing.assert_array_equal(force.F_Bq_W.translational(), np.zeros(3))


@pytest.mark.parametrize("role", [NoPartner(), "equal", None])
def test_a_role_that_is_no_partner_kind_is_named(role):
    config = HumanPartnerConfig(role=role)
    with pytest.raises(ValueError, match=r"human.role must be EqualPartner, LeaderPartner"):
        HumanPartner(config, BODY, X_BG, X_WG0)


def test_a_bad_follow_time_constant_is_named():
    with pytest.raises(ValueError, match="human.role.follow_time_constant"):
        _partner(FollowerPartner(follow_time_constant=0.0))


def test_holds_a_free_body_against_gravity_in_a_multibody_plant():
    """A 1 kg body held only by the partner settles where K dz = m g (closed form)."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.001)
    body = plant.AddRigidBody(
        "plank", SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(1.0, 0.2, 0.02))
    )
    plant.Finalize()
    X_BG_center = RigidTransform()
    X_WG = RigidTransform([1.0, 0.0, 1.0])
    partner = builder.AddSystem(
        HumanPartner(HumanPartnerConfig(role=PassivePartner()), body.index(), X_BG_center, X_WG)
    )
    builder.Connect(plant.get_body_poses_output_port(), partner.GetInputPort("body_poses"))
    builder.Connect(
        plant.get_body_spatial_velocities_output_port(),
        partner.GetInputPort("body_spatial_velocities"),
    )
    builder.Connect(
        partner.GetOutputPort("spatial_force"), plant.get_applied_spatial_force_input_port()
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    plant.SetFreeBodyPose(plant_context, body, X_WG)
    partner_context = partner.GetMyContextFromRoot(context)
    partner.GetInputPort("ball_state").FixValue(partner_context, [0.5, 0.0])
    partner.GetInputPort("goal").FixValue(partner_context, [0.5])
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(3.0)
    z = plant.EvalBodyPoseInWorld(plant_context, body).translation()[2]
    assert z == pytest.approx(1.0 - 9.81 / 600.0, abs=2e-4)


def test_unconnected_goal_follows_the_goal_steps():
    config = HumanPartnerConfig(role=EqualPartner(), noise_std=0.0, velocity_noise_std=0.0)
    partner = HumanPartner(config, BODY, X_BG, X_WG0, goal_steps=[[0.0, 0.5], [1.0, 0.9]])
    context = partner.CreateDefaultContext()  # goal left unconnected
    poses = [RigidTransform()] * BODY + [X_WB0]
    partner.GetInputPort("body_poses").FixValue(context, poses)
    partner.GetInputPort("body_spatial_velocities").FixValue(
        context, [SpatialVelocity.Zero()] * (BODY + 1)
    )
    partner.GetInputPort("ball_state").FixValue(context, [0.7, 0.0])
    _step(partner, context, 90)  # t = 0.9 s: goal 0.5, the ball is beyond it
    assert partner.GetOutputPort("reference").Eval(context)[2] > 0.0
    _step(partner, context, 400)  # goal 0.9 since t = 1: the ball is short of it
    kp, _ = role_gains(config.role)
    tilt = partner.GetOutputPort("reference").Eval(context)[2]
    assert tilt == pytest.approx(kp * (0.7 - 0.9), rel=1e-6)
