"""The closed loop: station + goal source + SensorimotorState + controller + SafetyFilter.

The policy side is wired by drake_phri.station.policy_side.add_policy_side (see its
diagram), the same function the hardware runner uses. The controller connects by port
names only (input `state`, output `action`), so a baseline (PassiveRobot,
BallPDController) and the learned QPolicySystem plug in the same way, on the simulated
or the hardware station.

Logging: every control period, at the same instant as the controller's decision, a
ZeroOrderHold samples s, the true ball state, the human's wrench and the safety
status (a discrete update, so it sees exactly what the controller sees: the plant's
own update at that instant comes first, the plant being an unrestricted-update
system); VectorLogSinks record those holds and the controller's held action one
period later. `ClosedLoop.log` undoes that shift: row k of the log is t_k, s_k, the
action a_k decided from s_k, the true ball state and the human's wrench at t_k.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, System
from pydrake.systems.primitives import VectorLogSink, ZeroOrderHold

from drake_phri.learning.artifacts import atomic_write_bytes
from drake_phri.learning.forward_model import ForwardModel
from drake_phri.station.forward_model_side import (
    ForwardModelSide,
    add_forward_model,
    add_predicted_ball_band,
)
from drake_phri.station.policy_side import (  # noqa: F401 (re-exported for callers)
    CONTROLLERS,
    add_policy_side,
    check_goal_steps,
    goal_trajectory,
    make_controller,
)
from drake_phri.station.scenario import Scenario
from drake_phri.systems import ports
from drake_phri.systems.safety_filter import SafetyFilter
from drake_phri.systems.sensorimotor_state import SensorimotorState

STATION_LOG_PORTS = ports.STATION_OUTPUTS
LOG_FIELDS = ("t", "s", "a", "true_ball_state", "human_force", "safety_status")
"""The arrays of a closed-loop log (see ClosedLoop.log), plus STATION_LOG_PORTS."""
FORWARD_MODEL_LOG_FIELDS = ("predicted_mean", "predicted_std", "partner_changed", "miss_share")
"""The arrays a loop with a forward model adds (see ClosedLoop.log)."""


def parse_goal_steps(text: str) -> list[list[float]]:
    """'0:0.3,10:0.7' -> [[0.0, 0.3], [10.0, 0.7]]; errors name the bad entry."""
    steps = []
    for i, item in enumerate(text.split(",")):
        parts = item.strip().split(":")
        try:
            if len(parts) != 2:
                raise ValueError
            t, goal = float(parts[0]), float(parts[1])
        except ValueError:
            raise ValueError(
                f"--goal-steps entry {i} '{item.strip()}': expected t:d_star, e.g. 0:0.3"
            ) from None
        steps.append([t, goal])
    check_goal_steps(steps, "--goal-steps")
    return steps


@dataclass
class ClosedLoop:
    """The built closed-loop diagram and handles to its parts."""

    diagram: Diagram
    station: Diagram
    controller: System
    sensorimotor_state: SensorimotorState
    safety_filter: SafetyFilter
    control_period: float
    loggers: dict[str, VectorLogSink] = field(default_factory=dict)
    scenario: Scenario | None = None
    forward_model: ForwardModelSide | None = None

    def log(self, root_context: Context, events_done: bool = False) -> dict[str, np.ndarray]:
        """The closed loop's record, one row per control decision.

        Row k: t_k = k T, s_k (7), a_k (3, the action decided from s_k),
        true_ball_state (2), human_force (6: [tx, ty, tz, fx, fy, fz] on the plank at
        the human's grip, world frame), safety_status (1), and the station outputs
        ee_pose (3), wrist_wrench (6), ball_measurement (3), all as the controller saw
        them at t_k. The decision at the last logged tick t_n is in when the context
        is past t_n, or at t_n with its events handled (events_done, e.g. after
        Simulator.AdvancePendingEvents(); simulate_closed_loop does that). With a
        forward model: predicted_mean (7) and predicted_std (7), the prediction of s_k
        made at t_{k-1} (nan in row 0), partner_changed (1) and miss_share (1), the
        ModelMonitor after comparing s_k with it."""
        logs = {name: logger.FindLog(root_context) for name, logger in self.loggers.items()}
        t = np.asarray(logs["s"].sample_times(), dtype=float)
        n = max(len(t) - 1, 0)
        last = len(t) > 0 and (events_done or root_context.get_time() > t[-1])
        out = {"t": t if last else t[:n]}
        for name, log in logs.items():
            data = np.asarray(log.data(), dtype=float).T[1 : n + 1]
            if last:
                logger = self.loggers[name]
                now = logger.get_input_port().Eval(logger.GetMyContextFromRoot(root_context))
                data = np.vstack([data, np.asarray(now, dtype=float)[None, :]])
            out[name] = data
        return out


def build_closed_loop(
    scenario: Scenario,
    controller: str | System = "pd",
    goal_steps: Sequence[Sequence[float]] | None = None,
    meshcat: Meshcat | None = None,
    forward_model: ForwardModel | None = None,
) -> ClosedLoop:
    """Station (sim or hardware, by scenario.hardware) wired to a controller.

    goal_steps overrides scenario.goal_steps. controller is 'passive', 'pd' or any
    LeafSystem with an input `state` (7) and an output `action` (3); a source with
    one output (e.g. a ConstantVectorSource of an action) works too. forward_model (a
    fitted ForwardModel): predicts each period's outcome beside the loop, with the
    ModelMonitor (station/forward_model_side.py) and, with `meshcat` on a simulated
    station, the predicted ball drawn (add_predicted_ball_band); logged
    (FORWARD_MODEL_LOG_FIELDS), never fed back.
    """
    from drake_phri.hardware.make_station import make_station

    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(scenario, meshcat=meshcat))
    side = add_policy_side(builder, station, controller, scenario, goal_steps)
    state, action, safety = side.sensorimotor_state, side.action, side.safety_filter

    period = scenario.control_period
    sources = {
        "s": state.GetOutputPort("state"),
        "a": action,
        "safety_status": safety.GetOutputPort("safety_status"),
    }
    if station.HasOutputPort(ports.TRUE_BALL_STATE):
        sources["true_ball_state"] = station.GetOutputPort(ports.TRUE_BALL_STATE)
    if station.HasOutputPort(ports.SIM_HUMAN_WRENCH):
        sources["human_force"] = station.GetOutputPort(ports.SIM_HUMAN_WRENCH)
    for name in STATION_LOG_PORTS:
        sources[name] = station.GetOutputPort(name)
    held = {"a"}  # the action is held by the controller itself
    fm_side = None
    if forward_model is not None:
        fm_side = add_forward_model(builder, side, forward_model, scenario)
        for name in FORWARD_MODEL_LOG_FIELDS:  # held by their holds and the monitor
            sources[name] = getattr(fm_side, name)
            held.add(name)
        if meshcat is not None and station.HasOutputPort(ports.SIM_BODY_POSES):
            add_predicted_ball_band(builder, station, fm_side, scenario, meshcat)
    loggers = {}
    for name, port in sources.items():
        if name not in held:
            hold = builder.AddNamedSystem(f"sample_{name}", ZeroOrderHold(period, port.size()))
            builder.Connect(port, hold.get_input_port())
            port = hold.get_output_port()
        logger = builder.AddNamedSystem(f"log_{name}", VectorLogSink(port.size(), period))
        builder.Connect(port, logger.get_input_port())
        loggers[name] = logger
    diagram = builder.Build()
    diagram.set_name("closed_loop")
    return ClosedLoop(
        diagram, station, side.controller, state, safety, period, loggers, scenario, fm_side
    )


def make_simulator(loop: ClosedLoop, realtime_rate: float = 0.0) -> Simulator:
    """A Simulator of the loop from its default context (the scenario's initial ball
    velocity set on a simulated station); not yet initialized."""
    simulator = Simulator(loop.diagram)
    simulator.set_target_realtime_rate(realtime_rate)
    if loop.scenario is not None and not loop.scenario.hardware:
        from drake_phri.station.sim_station import set_initial_ball_velocity

        context = loop.station.GetMyMutableContextFromRoot(simulator.get_mutable_context())
        set_initial_ball_velocity(loop.station, context, loop.scenario)
    return simulator


def simulate_closed_loop(
    loop: ClosedLoop, duration: float, realtime_rate: float = 0.0
) -> tuple[Simulator, dict[str, np.ndarray]]:
    """Runs the loop for `duration` s, including the decision at t = duration when that
    is a control tick; returns the simulator and the log (ClosedLoop.log)."""
    if not duration > 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    simulator = make_simulator(loop, realtime_rate)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    simulator.AdvancePendingEvents()
    return simulator, loop.log(simulator.get_context(), events_done=True)


def save_log(log: dict[str, np.ndarray], path: str | Path) -> None:
    """np.savez of the log's arrays (no pickles), written atomically (atomic_write_bytes)."""
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v, dtype=float) for k, v in log.items()})
    atomic_write_bytes(path, buf.getvalue())
