"""The policy side of a station, wired by port names only, the same on sim and hardware.

    goal source --goal--> SensorimotorState --state--> controller --action-->
        SafetyFilter --ee_velocity_command--> station
    station: ee_pose, wrist_wrench, ball_measurement --> SensorimotorState
    station: wrist_wrench (and status_age, if it has one) --> SafetyFilter
    goal source --> station `sim_goal` (the goal the simulated human knows, if any)

The simulated closed loop (drake_phri/experiments/closed_loop.py) and the hardware
runner (drake_phri/hardware/hardware_loop.py) both build their diagrams with add_policy_side,
so an exported policy runs on either station through the very same wiring.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem, OutputPort, System
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_phri.station.scenario_schema import Scenario
from drake_phri.systems import ports
from drake_phri.systems.ball_pd_controller import BallPDController
from drake_phri.systems.passive_robot import PassiveRobot
from drake_phri.systems.safety_filter import SafetyFilter
from drake_phri.systems.sensorimotor_state import SensorimotorState

CONTROLLERS = ("passive", "pd")
"""Baseline controllers by name ('ball_pd' is accepted as another name of 'pd')."""


def make_controller(name: str, scenario: Scenario) -> LeafSystem:
    """A baseline controller by name: 'passive' or 'pd', set up from the scenario."""
    if name == "passive":
        return PassiveRobot(control_period=scenario.control_period)
    if name in ("pd", "ball_pd"):
        return BallPDController(
            control_period=scenario.control_period,
            max_velocity=scenario.command_limits.max_velocity,
            plank_travel=scenario.plank.length,
            hollow_ball=scenario.ball.hollow,
        )
    raise ValueError(f"controller '{name}' is not one of {', '.join(CONTROLLERS)}")


def check_goal_steps(steps: Sequence[Sequence[float]], what: str = "goal_steps") -> None:
    """Times finite, >= 0 and strictly increasing, goals in [0, 1]; errors name the entry
    and what is wrong with it."""
    if not steps:
        raise ValueError(f"{what}: needs at least one [t, d_star] entry")
    for i, step in enumerate(steps):
        if len(step) != 2:
            raise ValueError(f"{what}[{i}]: needs [t, d_star], got {step}")
        if not (np.isfinite(step[0]) and step[0] >= 0.0):
            raise ValueError(f"{what}[{i}]: the time t must be finite and >= 0 s, got {step[0]}")
        if not 0.0 <= step[1] <= 1.0:
            raise ValueError(f"{what}[{i}]: d_star must be in [0, 1], got {step[1]}")
        if i and not step[0] > steps[i - 1][0]:
            raise ValueError(
                f"{what}[{i}]: times must increase, got {step[0]} after {steps[i - 1][0]}"
            )


def goal_trajectory(steps: Sequence[Sequence[float]]) -> PiecewisePolynomial:
    """The piecewise-constant goal d*(t); the first goal holds from t = 0 (and before)."""
    check_goal_steps(steps)
    times = [min(0.0, steps[0][0])] + [float(t) for t, _ in steps[1:]]
    goals = [float(g) for _, g in steps]
    times.append(times[-1] + 1.0)  # ZeroOrderHold drops the last sample: repeat it
    goals.append(goals[-1])
    return PiecewisePolynomial.ZeroOrderHold(times, np.array([goals]))


def make_goal_source(steps: Sequence[Sequence[float]]) -> TrajectorySource:
    """A source of the goal d* (1) following the step schedule [[t, d_star], ...]."""
    return TrajectorySource(goal_trajectory(steps))


def make_safety_filter(scenario: Scenario) -> SafetyFilter:
    """The SafetyFilter with the scenario's limits.

    Its force latch is checked at the command re-send rate on hardware (the wrench
    arrives faster than that) and once per plant step in simulation (the simulated
    wrench changes only then, so a faster check would see the same value twice).
    """
    if scenario.hardware:
        update_period = 1.0 / scenario.lcm.command_rate
    else:
        update_period = scenario.plant_config.time_step
    return SafetyFilter(
        max_velocity=scenario.command_limits.max_velocity,
        control_period=scenario.control_period,
        max_wrist_force=scenario.safety.max_wrist_force,
        update_period=update_period,
    )


@dataclass
class PolicySide:
    """Handles to the systems add_policy_side added."""

    goal: TrajectorySource
    sensorimotor_state: SensorimotorState
    controller: System
    action: OutputPort  # the controller's action (3), before the SafetyFilter
    safety_filter: SafetyFilter


def add_policy_side(
    builder: DiagramBuilder,
    station: Diagram,
    controller: str | System,
    scenario: Scenario,
    goal_steps: Sequence[Sequence[float]] | None = None,
) -> PolicySide:
    """Adds goal source, SensorimotorState, controller and SafetyFilter to `builder`
    and connects them to `station` (already added) by the station's port names
    (docs/architecture.md).

    controller is 'passive', 'pd' or any System with an input `state` (7) and an
    output `action` (3); a source with one output (e.g. a ConstantVectorSource of an
    action) works too. goal_steps overrides scenario.goal_steps.
    """
    steps = scenario.goal_steps if goal_steps is None else goal_steps
    goal = builder.AddNamedSystem("goal_source", make_goal_source(steps))
    state = builder.AddNamedSystem("sensorimotor_state", SensorimotorState())
    if isinstance(controller, str):
        controller = make_controller(controller, scenario)
    controller = builder.AddNamedSystem("controller", controller)
    safety = builder.AddNamedSystem("safety_filter", make_safety_filter(scenario))

    for name in ports.STATION_OUTPUTS:
        builder.Connect(station.GetOutputPort(name), state.GetInputPort(name))
    builder.Connect(goal.get_output_port(), state.GetInputPort("goal"))
    if controller.HasInputPort("state"):
        builder.Connect(state.GetOutputPort("state"), controller.GetInputPort("state"))
    if controller.HasOutputPort("action"):
        action = controller.GetOutputPort("action")
    else:
        action = controller.get_output_port(0)
    builder.Connect(action, safety.GetInputPort("action"))
    wrench, age, command = ports.WRIST_WRENCH, ports.STATUS_AGE, ports.EE_VELOCITY_COMMAND
    builder.Connect(station.GetOutputPort(wrench), safety.GetInputPort(wrench))
    if station.HasOutputPort(age):
        builder.Connect(station.GetOutputPort(age), safety.GetInputPort(age))
    builder.Connect(safety.GetOutputPort(command), station.GetInputPort(command))
    if station.HasInputPort(ports.SIM_GOAL):
        builder.Connect(goal.get_output_port(), station.GetInputPort(ports.SIM_GOAL))
    return PolicySide(goal, state, controller, action, safety)
