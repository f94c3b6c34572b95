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
                                    scenario.human.role is not a NoPartner;
                                    unconnected, the human follows scenario.goal_steps)
  output  true_ball_state (2)       [d, d_dot], scaled (0 robot grip, 1 human grip)
          sim_human_wrench (6)      the human's wrench on the plank at its grip,
                                    [tx, ty, tz, fx, fy, fz] world frame (zeros
                                    without a human)
          sim_plant_state           the MultibodyPlant's full state [q, v]
          sim_body_poses            the plant's body poses (list of RigidTransform)
          sim_body_spatial_velocities  the plant's body spatial velocities
          sim_desired_arm_state (14) [q_d, v_d] from the differential IK

It is made of small builder functions, so the human partner and vision systems can
be inserted locally: add_plant_and_models (station/sim_plant.py: the plant, with the
fixture's carriage before Finalize), add_arm_controller, add_ee_pose, add_ft_sensor,
add_ball_state, add_ball_measurement, add_fixture, add_human_partner,
add_visualization. The subsystems are named ("plant", "scene_graph", "arm_controller",
"joint_controller", "counterbalance", "fixture", ...) and found with
station.GetSubsystemByName(). The plant's applied_spatial_force input is free (for
the human partner's force on the plank).

Fixture (scenario.human.role a NoPartner and scenario.fixture.enabled): a carriage on
PD-controlled prismatic joints pinned to the plank's far end; its PD gains are the
fixture's stiffness and damping, and its setpoint follows the commanded motion of the
far end, so it supports the plank without fighting the arm's tracking (see
sim_plant.add_fixture_model and FixtureAnchor). It adds the "fixture" model instance
(3 or 4 joints) to the plant's state.

Frames: world = robot base frame (X forward toward the human, Z up, Y to the robot's
left); y, roll and yaw of the plank are held at the nominal posture's.

Physics: discrete MultibodyPlant of scenario.plant_config (the SAP solver, needed for
the ball's rolling coupler constraint and the fixture's pin; time step 0.01 s by
default). PD actuators and constraints are implicit in SAP, explicit forces such as a
partner's impedance are not: keep their stiffness below ~2000 N/m at 0.01 s.
The arm's joints are driven by PD through inverse dynamics (PdInverseDynamicsController,
kp, kd from scenario.arm) on a control model of the arm plus the plank (and the
ball, put at the plank's centre), tracking the joint targets that the
CartesianVelocityController integrates from the velocity command with Drake's
differential IK every arm.diff_ik_period. As the real PR2's, the arm is
counterbalanced (ideally: its own gravity torques are applied as generalized forces),
so the motors, limited to the URDF's effort limits, only carry the plank and the
dynamics.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import Adder, ConstantVectorSource, MatrixGain

from drake_phri.station import models
from drake_phri.station.cartesian_velocity_controller import CartesianVelocityController
from drake_phri.station.ee_pose_sensor import EndEffectorPoseSensor
from drake_phri.station.fixture_anchor import FixtureAnchor
from drake_phri.station.joint_controller import PdInverseDynamicsController
from drake_phri.station.scenario_schema import Scenario
from drake_phri.station.sim_plant import (
    SimModels,
    add_plant_and_models,
    far_end_start,
    fixture_active,
    human_active,
    make_arm_plant,
)
from drake_phri.station.wrist_wrench_sensor import WristWrenchSensor
from drake_phri.systems import ports
from drake_phri.systems.ball_vision import BallVisionEstimator
from drake_phri.systems.human_partner import HumanPartner

# Names of the subsystems that drive the plant's arm actuation (ArmEffortRecorder reads
# the torque the plant is asked for from whichever of them feeds it).
JOINT_CONTROLLER = "joint_controller"
ARM_TORQUE_WITH_SUPPORT = "arm_torque_with_support"


def add_arm_controller(
    builder: DiagramBuilder, scenario: Scenario, sim: SimModels
) -> CartesianVelocityController:
    """Differential IK (velocity command -> joint targets), inverse dynamics joint
    control (the motors, effort limited by the plant) and the arm's counterbalance.

    As on the real PR2, a counterbalance carries the arm's own weight: here an ideal
    one, the arm's gravity torques (InverseDynamics in gravity compensation mode on
    the arm model) into the plant's applied_generalized_force input. The motors
    (PdInverseDynamicsController on the arm-plus-payload model with the arm's gravity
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
            scenario.arm.max_tracking_error,
        ),
    )
    n = control_plant.num_positions()
    joint_controller = builder.AddNamedSystem(
        JOINT_CONTROLLER,
        PdInverseDynamicsController(
            control_plant, kp=np.full(n, scenario.arm.kp), kd=np.full(n, scenario.arm.kd)
        ),
    )
    builder.Connect(
        plant.get_state_output_port(sim.arm),
        joint_controller.get_input_port_estimated_state(),
    )
    builder.Connect(
        plant.get_state_output_port(sim.arm), diff_ik.GetInputPort("measured_arm_state")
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
    total = builder.AddNamedSystem(ARM_TORQUE_WITH_SUPPORT, Adder(2, control.size()))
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
    s0 = models.ball_start(scenario.plank, scenario.ball)
    vision = builder.AddNamedSystem(
        "ball_vision",
        BallVisionEstimator(
            scenario.vision,
            initial_state=[s0 / scenario.plank.length, scenario.ball.initial_d_dot],
        ),
    )
    builder.Connect(true_ball_state, vision.GetInputPort(ports.TRUE_BALL_STATE))
    return vision.GetOutputPort(ports.BALL_MEASUREMENT)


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
