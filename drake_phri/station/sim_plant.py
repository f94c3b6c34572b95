"""The simulated station's MultibodyPlant and the arm's models (no controllers).

add_plant_and_models(builder, scenario): the discrete plant of scenario.plant_config
(AddMultibodyPlant; SAP, which the ball's rolling coupler constraint and the fixture's
pin need) with the base, the PR2-like left arm on its torso, the plank and the ball
(models/sim_station.dmd.yaml, the plank and ball written from the scenario), and, when
no partner holds the far end, the fixture's carriage (add_fixture_model). make_arm_plant:
the continuous-time arm models of the counterbalance and the joint controller.

Frames: world = robot base frame (X forward toward the human, Z up, Y to the robot's
left). The arm's nominal posture holds the plank level along +X at y = 0.188 m (in
front of the left shoulder) and z = 0.958 m.
"""

from __future__ import annotations

import copy
import os
import tempfile
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import LoadModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    ModelInstanceIndex,
    PdControllerGains,
    PrismaticJoint,
    RevoluteJoint,
    RotationalInertia,
    SpatialInertia,
)
from pydrake.systems.framework import DiagramBuilder

from drake_phri.station import models
from drake_phri.station.scenario_schema import BallConfig, PlankConfig, Scenario
from drake_phri.systems.configs import NoPartner

FIXTURE_MODEL = "fixture"

# Nominal arm posture (rad), joint order of models.ARM_JOINTS: the hand points
# forward and level at about 0.96 m, elbow and wrist well bent (away from the
# straight-arm and wrist-roll-alignment singularities), every joint away from its
# limits. The forearm roll and wrist roll at pi flip the wrist flex so that the hand
# can be level while the forearm points up.
NOMINAL_ARM_Q = np.array([0.0, 0.15, 0.0, -1.2, np.pi, -1.05, np.pi])


@dataclass
class SimModels:
    """What add_plant_and_models added: the plant and handles into it."""

    plant: MultibodyPlant
    scene_graph: SceneGraph
    arm: ModelInstanceIndex
    plank: ModelInstanceIndex
    base: ModelInstanceIndex
    q0: np.ndarray  # arm joint positions at t = 0
    fixture: ModelInstanceIndex | None = None  # the fixture's carriage, when active


def initial_arm_q(scenario: Scenario) -> np.ndarray:
    """scenario.arm.initial_q, or the nominal posture when it is empty."""
    if scenario.arm.initial_q:
        return np.asarray(scenario.arm.initial_q, dtype=float)
    return NOMINAL_ARM_Q.copy()


def torso_pose(scenario: Scenario) -> RigidTransform:
    """X_W_torso: the torso_lift_link pose in the robot base frame."""
    x, y, z = models.TORSO_ORIGIN
    return RigidTransform([x, y, z + scenario.arm.torso_lift])


def add_ball_coupler(plant: MultibodyPlant, plank: ModelInstanceIndex, ball: BallConfig) -> None:
    """Rolling without slipping: s = radius * phi (needs the SAP discrete solver)."""
    slide = plant.GetJointByName(models.BALL_SLIDE_JOINT, plank)
    spin = plant.GetJointByName(models.BALL_SPIN_JOINT, plank)
    plant.AddCouplerConstraint(slide, spin, ball.radius, 0.0)


def set_default_ball_position(
    plant: MultibodyPlant, plank: ModelInstanceIndex, plank_cfg: PlankConfig, ball: BallConfig
) -> None:
    """Puts the ball at scenario.ball.initial_d (clipped to its travel), spin consistent."""
    s0 = models.ball_start(plank_cfg, ball)
    plant.GetJointByName(models.BALL_SLIDE_JOINT, plank).set_default_translation(s0)
    plant.GetJointByName(models.BALL_SPIN_JOINT, plank).set_default_angle(s0 / ball.radius)


def _parse_scene(plant: MultibodyPlant, scenario: Scenario) -> None:
    parser = models.make_parser(plant)
    directives = LoadModelDirectives(str(models.SCENE_DIRECTIVES))
    plank_sdf = models.plank_and_ball_sdf(scenario.plank, scenario.ball)
    default_sdf = models.plank_and_ball_sdf(PlankConfig(), BallConfig())
    with tempfile.TemporaryDirectory(prefix="drake_phri_") as tmp:
        for d in directives.directives:
            if d.add_weld is not None and d.add_weld.child.endswith(models.TORSO_LINK):
                X_PC = copy.copy(d.add_weld.X_PC)
                X_PC.translation = np.asarray(X_PC.translation) + [
                    0.0,
                    0.0,
                    scenario.arm.torso_lift,
                ]
                d.add_weld.X_PC = X_PC
            if (
                d.add_model is not None
                and d.add_model.file == models.PLANK_SDF_URL
                and plank_sdf != default_sdf
            ):
                path = os.path.join(tmp, "plank_and_ball.sdf")
                with open(path, "w") as f:
                    f.write(plank_sdf)
                d.add_model.file = "file://" + path
        ProcessModelDirectives(directives, plant, parser)


def add_plant_and_models(builder: DiagramBuilder, scenario: Scenario) -> SimModels:
    """The MultibodyPlant of scenario.plant_config with the base, arm, plank and ball (and
    the fixture's carriage when fixture_active); finalized."""
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    _parse_scene(plant, scenario)
    arm = plant.GetModelInstanceByName(models.ARM_MODEL)
    plank = plant.GetModelInstanceByName(models.PLANK_MODEL)
    base = plant.GetModelInstanceByName(models.BASE_MODEL)
    add_ball_coupler(plant, plank, scenario.ball)
    q0 = initial_arm_q(scenario)
    for name, q in zip(models.ARM_JOINTS, q0, strict=True):
        plant.GetJointByName(name, arm).set_default_angle(q)
    set_default_ball_position(plant, plank, scenario.plank, scenario.ball)
    fixture = add_fixture_model(plant, scenario, plank) if fixture_active(scenario) else None
    plant.Finalize()

    # The arm, base, plank and ball never collide with each other (the ball rides on
    # joints); their collision geometry is there for anything added later.
    bodies = []
    for instance in (arm, plank, base):
        bodies += [plant.get_body(i) for i in plant.GetBodyIndices(instance)]
    geometries = plant.CollectRegisteredGeometries(bodies)
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(geometries)
    )
    return SimModels(plant, scene_graph, arm, plank, base, q0, fixture)


def make_arm_plant(scenario: Scenario, with_payload: bool) -> MultibodyPlant:
    """A continuous-time model of the arm alone on its torso (model instance "pr2_left_arm").

    with_payload=False: the arm as it is (gravity on); the counterbalance model.
    with_payload=True: the joint controller's model. The arm's own weight is taken by
    the counterbalance, so its gravity is off; a "payload" instance welded to the
    tool frame carries the plank's spatial inertia and the ball's, the ball put at the
    plank's centre (its mean position) at the height of its centre; gravity on.
    """
    plant = MultibodyPlant(time_step=0.0)
    parser = models.make_parser(plant)
    (arm,) = parser.AddModels(str(models.MODELS_DIR / "pr2_left_arm.urdf"))
    plant.WeldFrames(
        plant.world_frame(), plant.GetFrameByName(models.TORSO_LINK, arm), torso_pose(scenario)
    )
    if with_payload:
        L, T = scenario.plank.length, scenario.plank.thickness
        I_box = RotationalInertia(*models.plank_inertia(scenario.plank))
        M = SpatialInertia.MakeFromCentralInertia(scenario.plank.mass, [L / 2, 0.0, 0.0], I_box)
        payload = plant.AddRigidBody("payload", plant.AddModelInstance("payload"), M)
        plant.WeldFrames(plant.GetFrameByName(models.TOOL_FRAME, arm), payload.body_frame())
        # The ball, at the plank's centre and the height its centre rides at.
        r = scenario.ball.radius
        ball = plant.AddRigidBody(
            "payload_ball",
            payload.model_instance(),
            SpatialInertia.SolidSphereWithMass(scenario.ball.mass, r),
        )
        plant.WeldFrames(
            payload.body_frame(), ball.body_frame(), RigidTransform([L / 2, 0.0, T / 2 + r])
        )
        plant.set_gravity_enabled(arm, False)
    plant.Finalize()
    return plant


def human_active(scenario: Scenario) -> bool:
    """A simulated human partner holds the far end unless scenario.human.role is a
    NoPartner."""
    return not isinstance(scenario.human.role, NoPartner)


def fixture_active(scenario: Scenario) -> bool:
    """The fixture holds the far end only when no human partner does."""
    return not human_active(scenario) and scenario.fixture.enabled


def far_end_start(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(p_TF, p_WF0): the plank's far end (d = 1) in the tool frame, and in world at t = 0."""
    p_TF = np.array([scenario.plank.length, 0.0, 0.0])  # robot grip = tool frame
    arm_plant = make_arm_plant(scenario, with_payload=False)
    context = arm_plant.CreateDefaultContext()
    arm_plant.SetPositions(context, initial_arm_q(scenario))
    X_WT = arm_plant.GetFrameByName(models.TOOL_FRAME).CalcPoseInWorld(context)
    return p_TF, X_WT.multiply(p_TF)


def add_fixture_model(
    plant: MultibodyPlant, scenario: Scenario, plank: ModelInstanceIndex
) -> ModelInstanceIndex:
    """The fixture's carriage (before Finalize): model instance "fixture".

    A small carriage on three prismatic joints (world x, y, z) from the far end's
    start position, tied to the plank's far end (d = 1) by a ball constraint, i.e. a
    pin. Each joint is a PD-controlled actuator with the fixture's stiffness and
    damping, so the PD *is* the fixture's spring per translational axis; its
    setpoint is the FixtureAnchor (sim_station.add_fixture). SAP treats PD actuators and the
    ball constraint implicitly, so a stiff fixture stays stable at large time steps.
    With rotational stiffness or damping, a fourth (revolute, world y) joint with
    those gains carries the carriage and a weld replaces the pin: the far end's
    pitch is then sprung too, its roll and yaw held.
    """
    cfg = scenario.fixture
    instance = plant.AddModelInstance(FIXTURE_MODEL)
    _, p_WF0 = far_end_start(scenario)
    mass = SpatialInertia.SolidSphereWithMass(0.01, 0.01)  # small next to the plank
    translational = PdControllerGains(p=cfg.stiffness, d=cfg.damping)
    joints = [
        ("x", PrismaticJoint, [1.0, 0.0, 0.0], translational),
        ("y", PrismaticJoint, [0.0, 1.0, 0.0], translational),
        ("z", PrismaticJoint, [0.0, 0.0, 1.0], translational),
    ]
    with_pitch = cfg.rotational_stiffness > 0 or cfg.rotational_damping > 0
    if with_pitch:
        rotational = PdControllerGains(p=cfg.rotational_stiffness, d=cfg.rotational_damping)
        joints.append(("pitch", RevoluteJoint, [0.0, 1.0, 0.0], rotational))
    # The chain starts at the far end's start position (q = 0 there).
    parent = plant.AddFrame(
        FixedOffsetFrame("fixture_origin", plant.world_frame(), RigidTransform(p_WF0), instance)
    )
    for name, joint_type, axis, gains in joints:
        body = plant.AddRigidBody(f"fixture_{name}", instance, mass)
        joint = plant.AddJoint(joint_type(f"fixture_{name}", parent, body.body_frame(), axis))
        actuator = plant.AddJointActuator(f"fixture_{name}", joint, np.inf)
        actuator.set_controller_gains(gains)
        parent = body.body_frame()
    plank_body = plant.GetBodyByName(models.PLANK_BODY, plank)
    p_PF = [scenario.plank.length, 0.0, 0.0]
    if with_pitch:
        plant.AddWeldConstraint(body, RigidTransform(), plank_body, RigidTransform(p_PF))
    else:
        plant.AddBallConstraint(body, [0.0, 0.0, 0.0], plank_body, p_PF)
    return instance


