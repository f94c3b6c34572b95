"""The arm's joint torques against its effort limits: the static load and saturation.

The simulated arm is counterbalanced (sim_station: its own weight is applied as
generalized forces), so its motors, clamped by the MultibodyPlant at the URDF effort
limits (N m), carry the held plank and the ball and the dynamics only.

static_arm_torque(scenario): the motor torques (N m, models.ARM_JOINTS order) that hold
the plank and the ball at rest at the start pose, from the MultibodyPlant's gravity
generalized forces. The arm carries the whole plank and ball at rest (the joint
controller's model of its payload does), less the feed-forward share
human.weight_support of a simulated partner at the far end; a fixture's spring follows
the commanded far end and carries nothing at rest. static_load(scenario): the largest
over the ball's travel; validate_scenario warns when it exceeds an effort limit.

saturation_fraction(effort, limits): per joint, the fraction of samples at the limit.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drake_phri.station import models
from drake_phri.station.scenario_schema import Scenario
from drake_phri.systems.configs import NoPartner

# |tau| >= (1 - SATURATION_TOLERANCE) * limit counts as at the limit (the plant clamps
# the actuation exactly at the limit).
SATURATION_TOLERANCE = 1e-6


def arm_effort_limits(plant, arm) -> np.ndarray:
    """Effort limits (N m) of the arm's actuators in `plant`, models.ARM_JOINTS order."""
    limits = []
    for name in models.ARM_JOINTS:
        joint = plant.GetJointByName(name, arm)
        (actuator,) = [
            plant.get_joint_actuator(i)
            for i in plant.GetJointActuatorIndices(arm)
            if plant.get_joint_actuator(i).joint().index() == joint.index()
        ]
        limits.append(actuator.effort_limit())
    return np.array(limits)


def saturation_fraction(effort: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Per joint, the fraction of the rows of `effort` (N x joints, N m) with |tau| at its
    limit (within SATURATION_TOLERANCE); zeros for no rows."""
    effort = np.asarray(effort, dtype=float).reshape(-1, len(limits))
    if not len(effort):
        return np.zeros(len(limits))
    at_limit = np.abs(effort) >= (1.0 - SATURATION_TOLERANCE) * np.asarray(limits)
    return at_limit.mean(axis=0)


def static_arm_torque(
    scenario: Scenario, ball_s: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(tau, limits): the motor torques (N m, models.ARM_JOINTS order) that hold the plank
    and the ball at rest at the start pose, the arm counterbalanced, less the partner's
    human.weight_support feed-forward at the far end; and the effort limits (N m).

    ball_s: the ball's distance from the robot's grip along the plank (m); None: its
    start position (ball.initial_d, clipped to its travel)."""
    from pydrake.multibody.tree import JacobianWrtVariable
    from pydrake.systems.framework import DiagramBuilder

    from drake_phri.station.sim_plant import add_plant_and_models, human_active, make_arm_plant

    sim = add_plant_and_models(DiagramBuilder(), scenario)
    plant = sim.plant
    context = plant.CreateDefaultContext()
    if ball_s is not None:
        slide = plant.GetJointByName(models.BALL_SLIDE_JOINT, sim.plank)
        slide.set_translation(context, ball_s)
    arm_v = [plant.GetJointByName(n, sim.arm).velocity_start() for n in models.ARM_JOINTS]
    # Gravity's generalized forces on the arm's joints from the arm, plank and ball ...
    tau_g = plant.CalcGravityGeneralizedForces(context)[arm_v]
    # ... less those of the arm's own weight, which the counterbalance carries.
    arm_plant = make_arm_plant(scenario, with_payload=False)
    arm_context = arm_plant.CreateDefaultContext()
    arm_plant.SetPositions(arm_context, sim.q0)
    tau = -(tau_g - arm_plant.CalcGravityGeneralizedForces(arm_context))
    if human_active(scenario) and scenario.human.weight_support > 0:
        g = -plant.gravity_field().gravity_vector()[2]
        support = scenario.human.weight_support * (scenario.plank.mass + scenario.ball.mass) * g
        grip = plant.GetFrameByName(models.HUMAN_GRIP_FRAME, sim.plank)
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, grip, np.zeros(3),
            plant.world_frame(), plant.world_frame(),
        )[:, arm_v]
        tau = tau - J.T @ np.array([0.0, 0.0, support])
    return tau, arm_effort_limits(plant, sim.arm)


# static_load's results by the scenario values they depend on (load_scenario calls it).
_STATIC_LOAD_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def static_load(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(tau, limits): per joint, the static_arm_torque of largest magnitude over the ball's
    start and the two ends of its travel (the load is linear in the ball's position, so
    these bound it wherever the ball rolls); and the effort limits (N m)."""
    key = (
        dataclasses.astuple(scenario.plank), dataclasses.astuple(scenario.ball),
        tuple(scenario.arm.initial_q), scenario.arm.torso_lift, scenario.plant_config.time_step,
        isinstance(scenario.human.role, NoPartner), scenario.human.weight_support,
    )
    if key not in _STATIC_LOAD_CACHE:
        lo, hi = models.ball_travel_limits(scenario.plank, scenario.ball)
        taus = []
        for s in (None, lo, hi):
            tau, limits = static_arm_torque(scenario, s)
            taus.append(tau)
        taus = np.array(taus)
        worst = taus[np.argmax(np.abs(taus), axis=0), np.arange(taus.shape[1])]
        _STATIC_LOAD_CACHE[key] = (worst, limits)
    tau, limits = _STATIC_LOAD_CACHE[key]
    return tau.copy(), limits.copy()


def static_load_warnings(scenario: Scenario, source: str = "scenario") -> list[str]:
    """One line per arm joint whose static load (static_load) exceeds its effort
    limit; empty when none does (and for a hardware scenario: the real robot's load is
    not modelled here)."""
    if scenario.hardware:
        return []
    tau, limits = static_load(scenario)
    lines = []
    for name, t, limit in zip(models.ARM_JOINTS, tau, limits, strict=True):
        if abs(t) > limit:
            lines.append(
                f"{source}: {name} must hold up to {abs(t):.1f} N m at rest at the start "
                f"pose (plank {scenario.plank.length:g} m, {scenario.plank.mass:g} kg, the "
                f"ball anywhere on it), above its {limit:g} N m effort limit: the joint "
                "will run at its limit and the plank sag"
            )
    return lines
