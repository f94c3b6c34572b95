"""The simulated station: PR2-like arm, plank, rolling ball, wrist F/T, Cartesian control.

make_sim_station(scenario) builds a Diagram with the station ports of docs/architecture.md:

  input   ee_velocity_command (3)   [x_dot, z_dot, theta_dot] (m/s, m/s, rad/s)
  output  ee_pose (3)               [x, z, theta] of the plank's robot grip, world
          wrist_wrench (6)          [tx, ty, tz, fx, fy, fz] at the F/T sensor, sensor frame
          ball_measurement (3)      [d, d_dot, valid] from the BallVisionEstimator
                                    (scenario.vision: every vision.period s, noise,
                                    dropouts; valid = 0 holds the last estimate)
  sim-only
  input   sim_goal (1)              the goal d* the simulated human knows (only when
                                    scenario.human.role != none; unconnected, the
                                    human follows scenario.goal_steps)
  output  true_ball_state (2)       [d, d_dot], scaled (0 robot grip, 1 human grip)
          sim_human_wrench (6)      the human's wrench on the plank at its grip,
                                    [tx, ty, tz, fx, fy, fz] world frame (zeros
                                    without a human)
          sim_plant_state           the MultibodyPlant's full state [q, v]
          sim_body_poses            the plant's body poses (list of RigidTransform)
          sim_body_spatial_velocities  the plant's body spatial velocities
          sim_desired_arm_state (14) [q_d, v_d] from the differential IK

It is made of small builder functions, so the human partner and vision systems can
be inserted locally: add_plant_and_models (with add_fixture_model before Finalize),
add_arm_controller, add_ee_pose, add_ft_sensor, add_ball_state, add_ball_measurement,
add_fixture, add_human_partner, add_visualization. The subsystems are named ("plant", "scene_graph",
"arm_controller", "joint_controller", "counterbalance", "fixture", ...) and found with
station.GetSubsystemByName(). The plant's applied_spatial_force input is free (for
the human partner's force on the plank).

Fixture (scenario.human.role == "none" and scenario.fixture.enabled): a carriage on
PD-controlled prismatic joints pinned to the plank's far end; its PD gains are the
fixture's stiffness and damping, and its setpoint follows the commanded motion of the
far end, so it supports the plank without fighting the arm's tracking (see
add_fixture_model and FixtureAnchor). It adds the "fixture" model instance (3 or 4
joints) to the plant's state.

Frames: world = robot base frame (X forward toward the human, Z up, Y to the robot's
left). The arm's nominal posture holds the plank level along +X at y = 0.188 m (in
front of the left shoulder) and z = 0.958 m; y, roll and yaw are held there.

Physics: discrete MultibodyPlant with the SAP solver (needed for the ball's rolling
coupler constraint and the fixture's pin), time step scenario.time_step (default
0.01 s; PD actuators and constraints are implicit in SAP, explicit forces such as a
partner's impedance are not: keep their stiffness below ~2000 N/m at 0.01 s).
The arm's joints are driven by Drake's InverseDynamicsController
(kp, kd from scenario.arm) on a control model of the arm plus the plank (and the
ball, put at the plank's centre), tracking the joint targets that the
CartesianVelocityController integrates from the velocity command with Drake's
differential IK every arm.diff_ik_period. As the real PR2's, the arm is
counterbalanced (ideally: its own gravity torques are applied as generalized forces),
so the motors, limited to the URDF's effort limits, only carry the plank and the
dynamics.
"""

from __future__ import annotations

import copy
import os
import tempfile
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    CollisionFilterDeclaration,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import LoadModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    JacobianWrtVariable,
    ModelInstanceIndex,
    PdControllerGains,
    PrismaticJoint,
    RevoluteJoint,
    RotationalInertia,
    SpatialInertia,
)
from pydrake.systems.controllers import InverseDynamics, InverseDynamicsController
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import Adder, ConstantVectorSource, MatrixGain

from drake_phri.station import models
from drake_phri.station.cartesian_velocity_controller import CartesianVelocityController
from drake_phri.station.ee_pose_sensor import EndEffectorPoseSensor
from drake_phri.station.fixture_anchor import FixtureAnchor
from drake_phri.station.scenario import BallConfig, PlankConfig, Scenario
from drake_phri.station.wrist_wrench_sensor import WristWrenchSensor
from drake_phri.systems import ports
from drake_phri.systems.ball_vision import BallVisionEstimator
from drake_phri.systems.human_partner import HumanPartner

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
    lo, hi = models.ball_travel_limits(plank_cfg, ball)
    s0 = float(np.clip(ball.initial_d * plank_cfg.length, lo, hi))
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
    """The MultibodyPlant (SAP) with the base, arm, plank and ball; finalized."""
    config = MultibodyPlantConfig(
        time_step=scenario.time_step, discrete_contact_approximation="sap"
    )
    plant, scene_graph = AddMultibodyPlant(config, builder)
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
        L, W, T = scenario.plank.length, scenario.plank.width, scenario.plank.thickness
        m = scenario.plank.mass
        I_box = RotationalInertia(
            m * (W * W + T * T) / 12, m * (L * L + T * T) / 12, m * (L * L + W * W) / 12
        )
        M = SpatialInertia.MakeFromCentralInertia(m, [L / 2, 0.0, 0.0], I_box)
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


def add_arm_controller(
    builder: DiagramBuilder, scenario: Scenario, sim: SimModels
) -> CartesianVelocityController:
    """Differential IK (velocity command -> joint targets), inverse dynamics joint
    control (the motors, effort limited by the plant) and the arm's counterbalance.

    As on the real PR2, a counterbalance carries the arm's own weight: here an ideal
    one, the arm's gravity torques (InverseDynamics in gravity compensation mode on
    the arm model) into the plant's applied_generalized_force input. The motors
    (InverseDynamicsController on the arm-plus-payload model with the arm's gravity
    off) then only carry the plank and the dynamics, within the URDF effort limits,
    less the share human.weight_support that a partner's hands carry
    (add_partner_support_offset).
    """
    plant = sim.plant
    control_plant = make_arm_plant(scenario, with_payload=True)
    counterbalance_plant = make_arm_plant(scenario, with_payload=False)
    tool = control_plant.GetFrameByName(models.TOOL_FRAME)
    diff_ik = builder.AddNamedSystem(
        "arm_controller",
        CartesianVelocityController(
            control_plant,
            tool,
            sim.q0,
            np.asarray(scenario.command_limits.max_velocity, dtype=float),
            scenario.arm.diff_ik_period,
        ),
    )
    n = control_plant.num_positions()
    joint_controller = builder.AddNamedSystem(
        "joint_controller",
        InverseDynamicsController(
            control_plant,
            kp=np.full(n, scenario.arm.kp),
            ki=np.zeros(n),
            kd=np.full(n, scenario.arm.kd),
            has_reference_acceleration=False,
        ),
    )
    builder.Connect(
        plant.get_state_output_port(sim.arm),
        joint_controller.get_input_port_estimated_state(),
    )
    builder.Connect(
        diff_ik.GetOutputPort("desired_state"),
        joint_controller.get_input_port_desired_state(),
    )
    control = joint_controller.get_output_port_control()
    if human_active(scenario) and scenario.human.weight_support > 0:
        control = add_partner_support_offset(builder, scenario, control_plant, sim.q0, control)
    builder.Connect(control, plant.get_actuation_input_port(sim.arm))

    counterbalance = builder.AddNamedSystem(
        "counterbalance",
        InverseDynamics(
            counterbalance_plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation
        ),
    )
    # Generalized forces of the arm's joints into the whole plant's velocity vector.
    embed = np.zeros((plant.num_velocities(), n))
    for i, name in enumerate(models.ARM_JOINTS):
        embed[plant.GetJointByName(name, sim.arm).velocity_start(), i] = 1.0
    to_plant = builder.AddNamedSystem("counterbalance_to_plant", MatrixGain(embed))
    builder.Connect(plant.get_state_output_port(sim.arm), counterbalance.get_input_port(0))
    builder.Connect(counterbalance.get_output_port(0), to_plant.get_input_port())
    builder.Connect(to_plant.get_output_port(), plant.get_applied_generalized_force_input_port())
    # InverseDynamics keeps only a C++ reference to its plant: the arm controller (a
    # Python system owned by the diagram) keeps the Python object alive.
    diff_ik.counterbalance_plant = counterbalance_plant
    return diff_ik


def add_partner_support_offset(
    builder: DiagramBuilder,
    scenario: Scenario,
    control_plant: MultibodyPlant,
    q0: np.ndarray,
    control: OutputPort,
) -> OutputPort:
    """The joint controller's torques less the share of the plank that the partner's hands
    carry: -J^T [0, 0, human.weight_support * (plank + ball weight)] (N m), J the
    translational Jacobian of the far end (d = 1) in world at the start pose q0. The
    controller's model carries the whole plank; without this, the partner's
    feed-forward support would lift the plank instead of taking its share off the arm.
    Named "partner_support_offset" (the constant) and "arm_torque_with_support" (sum)."""
    context = control_plant.CreateDefaultContext()
    control_plant.SetPositions(context, q0)
    far_end = control_plant.GetBodyByName("payload").body_frame()
    J = control_plant.CalcJacobianTranslationalVelocity(
        context,
        JacobianWrtVariable.kV,
        far_end,
        [scenario.plank.length, 0.0, 0.0],
        control_plant.world_frame(),
        control_plant.world_frame(),
    )
    g = -control_plant.gravity_field().gravity_vector()[2]
    support = scenario.human.weight_support * (scenario.plank.mass + scenario.ball.mass) * g
    offset = builder.AddNamedSystem(
        "partner_support_offset", ConstantVectorSource(-J.T @ np.array([0.0, 0.0, support]))
    )
    total = builder.AddNamedSystem("arm_torque_with_support", Adder(2, control.size()))
    builder.Connect(control, total.get_input_port(0))
    builder.Connect(offset.get_output_port(), total.get_input_port(1))
    return total.get_output_port()


def add_ee_pose(builder: DiagramBuilder, sim: SimModels) -> OutputPort:
    plank_body = sim.plant.GetBodyByName(models.PLANK_BODY, sim.plank)
    sensor = builder.AddNamedSystem("ee_pose_sensor", EndEffectorPoseSensor(plank_body.index()))
    builder.Connect(sim.plant.get_body_poses_output_port(), sensor.get_input_port(0))
    return sensor.get_output_port(0)


def add_ft_sensor(builder: DiagramBuilder, sim: SimModels) -> OutputPort:
    joint = sim.plant.GetJointByName(models.FT_SENSOR_JOINT, sim.arm)
    sensor = builder.AddNamedSystem("wrist_ft_sensor", WristWrenchSensor(joint.index()))
    builder.Connect(sim.plant.get_reaction_forces_output_port(), sensor.get_input_port(0))
    return sensor.get_output_port(0)


def add_ball_state(builder: DiagramBuilder, scenario: Scenario, sim: SimModels) -> OutputPort:
    """true_ball_state [d, d_dot] = [s, s_dot] / plank length (s along the plank)."""
    # The plank instance's state is [s, phi, s_dot, phi_dot].
    L = scenario.plank.length
    gain = np.array([[1.0 / L, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0 / L, 0.0]])
    scale = builder.AddNamedSystem("true_ball_state", MatrixGain(gain))
    builder.Connect(sim.plant.get_state_output_port(sim.plank), scale.get_input_port())
    return scale.get_output_port()


def add_ball_measurement(
    builder: DiagramBuilder, scenario: Scenario, true_ball_state: OutputPort
) -> OutputPort:
    """The ball vision (BallVisionEstimator, scenario.vision): noisy d, finite-difference
    d_dot, dropouts; named "ball_vision". Reports the scenario's initial ball state until
    its first sample at t = 0."""
    lo, hi = models.ball_travel_limits(scenario.plank, scenario.ball)
    d0 = float(np.clip(scenario.ball.initial_d * scenario.plank.length, lo, hi))
    vision = builder.AddNamedSystem(
        "ball_vision",
        BallVisionEstimator(
            scenario.vision,
            initial_state=[d0 / scenario.plank.length, scenario.ball.initial_d_dot],
        ),
    )
    builder.Connect(true_ball_state, vision.GetInputPort(ports.TRUE_BALL_STATE))
    return vision.GetOutputPort(ports.BALL_MEASUREMENT)


def human_active(scenario: Scenario) -> bool:
    """A simulated human partner holds the far end unless scenario.human.role is none."""
    return scenario.human.role != "none"


def add_human_partner(
    builder: DiagramBuilder, scenario: Scenario, sim: SimModels, true_ball_state: OutputPort
) -> HumanPartner:
    """The simulated human (HumanPartner, scenario.human) at the plank's far end (d = 1),
    named "human_partner": its force goes into the plant's applied_spatial_force input.
    Its reference starts at the far end's initial world pose; it carries
    human.weight_support of the plank and ball weight. Its `goal` input is exported as
    `sim_goal` by make_sim_station (unconnected: it follows scenario.goal_steps)."""
    plant = sim.plant
    plank_body = plant.GetBodyByName(models.PLANK_BODY, sim.plank)
    grip = plant.GetFrameByName(models.HUMAN_GRIP_FRAME, sim.plank)
    context = plant.CreateDefaultContext()
    weight = (scenario.plank.mass + scenario.ball.mass) * -plant.gravity_field().gravity_vector()[2]
    human = builder.AddNamedSystem(
        "human_partner",
        HumanPartner(
            scenario.human,
            plank_body.index(),
            grip.GetFixedPoseInBodyFrame(),
            grip.CalcPoseInWorld(context),
            plank_travel=scenario.plank.length,
            support_force=scenario.human.weight_support * weight,
            goal_steps=scenario.goal_steps,
        ),
    )
    builder.Connect(plant.get_body_poses_output_port(), human.GetInputPort("body_poses"))
    builder.Connect(
        plant.get_body_spatial_velocities_output_port(),
        human.GetInputPort("body_spatial_velocities"),
    )
    builder.Connect(true_ball_state, human.GetInputPort("ball_state"))
    builder.Connect(
        human.GetOutputPort("spatial_force"), plant.get_applied_spatial_force_input_port()
    )
    return human


def fixture_active(scenario: Scenario) -> bool:
    """The fixture holds the far end only when no human partner does."""
    return scenario.human.role == "none" and scenario.fixture.enabled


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
    setpoint is the FixtureAnchor (see add_fixture). SAP treats PD actuators and the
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


def add_fixture(
    builder: DiagramBuilder,
    scenario: Scenario,
    sim: SimModels,
    arm_controller: CartesianVelocityController,
) -> FixtureAnchor:
    """The fixture's setpoint: FixtureAnchor into the carriage's desired state."""
    p_TF, p_WF0 = far_end_start(scenario)
    with_pitch = sim.plant.num_actuators(sim.fixture) == 4
    anchor = builder.AddNamedSystem("fixture", FixtureAnchor(p_TF, p_WF0, with_pitch))
    builder.Connect(
        arm_controller.GetOutputPort("desired_ee_pose"), anchor.GetInputPort("desired_ee_pose")
    )
    builder.Connect(
        arm_controller.GetOutputPort("clamped_command"), anchor.GetInputPort("clamped_command")
    )
    builder.Connect(
        anchor.get_output_port(), sim.plant.get_desired_state_input_port(sim.fixture)
    )
    return anchor


def add_visualization(
    builder: DiagramBuilder, sim: SimModels, meshcat: Meshcat, publish_period: float = 1 / 32
) -> MeshcatVisualizer:
    """Meshcat (illustration geometry); name "meshcat_visualizer"."""
    params = MeshcatVisualizerParams()
    params.role = Role.kIllustration
    params.publish_period = publish_period
    visualizer = MeshcatVisualizer.AddToBuilder(builder, sim.scene_graph, meshcat, params)
    visualizer.set_name("meshcat_visualizer")
    return visualizer


def make_sim_station(scenario: Scenario, meshcat: Meshcat | None = None) -> Diagram:
    """The simulated station Diagram (ports in the module docstring)."""
    builder = DiagramBuilder()
    sim = add_plant_and_models(builder, scenario)
    arm_controller = add_arm_controller(builder, scenario, sim)
    ee_pose = add_ee_pose(builder, sim)
    wrench = add_ft_sensor(builder, sim)
    ball_state = add_ball_state(builder, scenario, sim)
    measurement = add_ball_measurement(builder, scenario, ball_state)
    if fixture_active(scenario):
        add_fixture(builder, scenario, sim, arm_controller)
    if human_active(scenario):
        human = add_human_partner(builder, scenario, sim, ball_state)
        builder.ExportInput(human.GetInputPort("goal"), ports.SIM_GOAL)
        human_wrench = human.GetOutputPort("wrench")
    else:
        no_human = builder.AddNamedSystem("no_human_wrench", ConstantVectorSource(np.zeros(6)))
        human_wrench = no_human.get_output_port()
    if meshcat is not None:
        add_visualization(builder, sim, meshcat)

    command = ports.EE_VELOCITY_COMMAND
    builder.ExportInput(arm_controller.GetInputPort(command), command)
    builder.ExportOutput(ee_pose, ports.EE_POSE)
    builder.ExportOutput(wrench, ports.WRIST_WRENCH)
    builder.ExportOutput(measurement, ports.BALL_MEASUREMENT)
    builder.ExportOutput(ball_state, ports.TRUE_BALL_STATE)
    builder.ExportOutput(human_wrench, ports.SIM_HUMAN_WRENCH)
    builder.ExportOutput(sim.plant.get_state_output_port(), ports.SIM_PLANT_STATE)
    builder.ExportOutput(sim.plant.get_body_poses_output_port(), ports.SIM_BODY_POSES)
    builder.ExportOutput(
        sim.plant.get_body_spatial_velocities_output_port(), ports.SIM_BODY_SPATIAL_VELOCITIES
    )
    builder.ExportOutput(arm_controller.GetOutputPort("desired_state"), ports.SIM_DESIRED_ARM_STATE)
    diagram = builder.Build()
    diagram.set_name("sim_station")
    return diagram


def set_initial_ball_velocity(station: Diagram, context: Context, scenario: Scenario) -> None:
    """Sets the ball's initial speed scenario.ball.initial_d_dot (scaled, 1/s) in the
    station's context (MultibodyPlant has no default velocities)."""
    plant = station.GetSubsystemByName("plant")
    plant_context = station.GetMutableSubsystemContext(plant, context)
    plank = plant.GetModelInstanceByName(models.PLANK_MODEL)
    s_dot = scenario.ball.initial_d_dot * scenario.plank.length
    plant.SetVelocities(plant_context, plank, np.array([s_dot, s_dot / scenario.ball.radius]))
