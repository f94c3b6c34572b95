"""The forward model beside the policy side: which model goes with a policy, and its wiring.

    SensorimotorState --state--> ForwardModelSystem <--ee_velocity_command-- SafetyFilter
                                  (latches s at each tick)
    ForwardModelSystem --next_state_mean, next_state_std--> ModelMonitor <--state--
    ForwardModelSystem --> ZeroOrderHolds (the prediction of s_k, held over period k)

Observation only: nothing the forward model or the monitor computes reaches the
controller, the SafetyFilter or the station, and they add no event times (their updates
are at the control ticks), so a loop's trajectories are the same with and without them.
The simulated closed loop (experiments/closed_loop.py) and the hardware runner
(hardware/hardware_loop.py) both wire them with add_forward_model; with Meshcat the
simulated loop also draws the predicted ball (add_predicted_ball_band).

A policy's model: train writes `iter_NNN/forward_model.npz` beside `iter_NNN/policy.npz`
and `policy.npz` (the latest policy) in the run's folder; a policy file records its
iteration, so its model is its run's `iter_<iteration>/forward_model.npz`, which for the
run's own policy.npz is the last iteration's (forward_model_for_policy).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import ZeroOrderHold

from drake_phri.learning.artifacts import ArtifactError, load_npz
from drake_phri.learning.forward_model import ForwardModel
from drake_phri.station import models
from drake_phri.station.policy_side import PolicySide
from drake_phri.station.scenario_schema import Scenario
from drake_phri.systems import ports
from drake_phri.systems.forward_model_system import ForwardModelSystem
from drake_phri.systems.model_monitor import ModelMonitor
from drake_phri.systems.predicted_ball_band import PredictedBallBand

NONE = "none"  # --forward-model none: no model, even where the policy's run has one
FORWARD_MODEL_HELP = (
    "the fitted forward model (a train run's iter_NNN/forward_model.npz) to predict each "
    "period's next state from the state and the command sent, logged beside the outcome, "
    "with the partner monitor; 'none' for no model. Default: the policy's own, its run's "
    "iter_NNN/forward_model.npz of the iteration the policy file records (for a run's "
    "policy.npz, the last iteration's), when that file exists; else none"
)
_ITER_DIR = re.compile(r"iter_(\d+)$")
VISUALIZER_PERIOD = 1 / 32  # s: sim_station.add_visualization's publish period


def forward_model_for_policy(policy_path: str | Path) -> Path | None:
    """The forward model trained with a policy file: `<run>/iter_<k>/forward_model.npz`,
    k the policy's recorded iteration (else the run's last iter_NNN holding a model), run
    the policy's folder (its parent for a policy inside an iter_NNN folder); None when
    there is no such file."""
    policy_path = Path(policy_path)
    run = policy_path.parent
    if _ITER_DIR.search(run.name):
        run = run.parent
    try:
        iteration = load_npz(policy_path, "policy")[1].get("iteration")
    except ArtifactError:
        iteration = None
    if isinstance(iteration, int) and iteration >= 0:
        path = run / f"iter_{iteration:03d}" / "forward_model.npz"
        return path if path.is_file() else None
    found = sorted(
        (int(m.group(1)), p / "forward_model.npz")
        for p in run.glob("iter_*")
        if (m := _ITER_DIR.search(p.name)) and (p / "forward_model.npz").is_file()
    )
    return found[-1][1] if found else None


def resolve_forward_model(option: str | None, policy_path: str | Path | None) -> Path | None:
    """--forward-model's path: `option` itself, None for 'none', and when the option is
    not given the policy's own (forward_model_for_policy) or None without a policy."""
    if option is not None:
        return None if option.strip().lower() == NONE else Path(option)
    return forward_model_for_policy(policy_path) if policy_path is not None else None


def load_forward_model(path: str | Path, scenario: Scenario) -> ForwardModel:
    """The model at `path`; ArtifactError naming the file for a bad file or a model of
    another control period than the scenario's."""
    return ForwardModel.load(path, scenario.control_period)


@dataclass
class ForwardModelSide:
    """Handles to what add_forward_model added."""

    forward_model: ForwardModelSystem
    monitor: ModelMonitor
    next_state_mean: OutputPort  # the forecast of s_{k+1} (during period k)
    next_state_std: OutputPort
    predicted_mean: OutputPort  # the prediction of s_k made at k-1, held over period k
    predicted_std: OutputPort
    partner_changed: OutputPort  # ModelMonitor's flag (1)
    miss_share: OutputPort  # ModelMonitor's running miss share (1)


def add_forward_model(
    builder: DiagramBuilder, side: PolicySide, model: ForwardModel, scenario: Scenario
) -> ForwardModelSide:
    """Adds the ForwardModelSystem (latching s at each control tick, fed the
    SafetyFilter's command), the ModelMonitor and the holds of the prediction beside the
    policy side `side` (already wired to its station). Observation only (the module's
    docstring)."""
    period = scenario.control_period
    fm = builder.AddNamedSystem("forward_model", ForwardModelSystem(model, period))
    state = side.sensorimotor_state.GetOutputPort("state")
    builder.Connect(state, fm.GetInputPort("state"))
    command = side.safety_filter.GetOutputPort(ports.EE_VELOCITY_COMMAND)
    builder.Connect(command, fm.GetInputPort("action"))
    monitor = builder.AddNamedSystem("model_monitor", ModelMonitor(period))
    mean, std = fm.GetOutputPort("next_state_mean"), fm.GetOutputPort("next_state_std")
    builder.Connect(mean, monitor.GetInputPort("predicted_mean"))
    builder.Connect(std, monitor.GetInputPort("predicted_std"))
    builder.Connect(state, monitor.GetInputPort("state"))
    held = {}
    for name, port in (("predicted_mean", mean), ("predicted_std", std)):
        hold = builder.AddNamedSystem(f"hold_{name}", ZeroOrderHold(period, port.size()))
        builder.Connect(port, hold.get_input_port())
        held[name] = hold.get_output_port()
    return ForwardModelSide(
        fm, monitor, mean, std, held["predicted_mean"], held["predicted_std"],
        monitor.GetOutputPort("partner_changed"), monitor.GetOutputPort("miss_share"),
    )


def add_predicted_ball_band(
    builder: DiagramBuilder, station: Diagram, side: ForwardModelSide, scenario: Scenario,
    meshcat: Meshcat, publish_period: float = VISUALIZER_PERIOD,
) -> PredictedBallBand:
    """Adds a PredictedBallBand (systems/predicted_ball_band.py) drawing the forward model's
    forecast of the ball (next_state_mean and _std: during period k, the prediction of d
    at t_{k+1}; at the tick itself still the prediction of d_k) on the simulated
    station's plank, at the visualizer's frames (no event time of its own: the
    station's MeshcatVisualizer publishes then too)."""
    plant = station.GetSubsystemByName("plant")
    plank = plant.GetBodyByName(models.PLANK_BODY)
    band = builder.AddNamedSystem(
        "predicted_ball_band",
        PredictedBallBand(
            meshcat, plank.index(), scenario.plank.length,
            scenario.plank.thickness / 2 + scenario.ball.radius, scenario.ball.radius,
            publish_period=publish_period,
        ),
    )
    builder.Connect(station.GetOutputPort(ports.SIM_BODY_POSES), band.GetInputPort("body_poses"))
    builder.Connect(side.next_state_mean, band.GetInputPort("next_state_mean"))
    builder.Connect(side.next_state_std, band.GetInputPort("next_state_std"))
    return band
