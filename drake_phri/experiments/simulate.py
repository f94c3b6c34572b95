"""`drake-phri simulate`: run the simulated closed loop, optionally shown or recorded.

  drake-phri simulate --scenario diagrams/sim_equal_partner.yaml --controller pd \\
      --goal-steps "0:0.3,10:0.7" --duration 30 --meshcat   # live, prints the URL
  drake-phri simulate ... --record out/sim.html  # standalone replay (Meshcat.StaticHtml)
  drake-phri simulate ... --log out/sim.npz      # the closed-loop log (ClosedLoop.log)
  drake-phri simulate ... --controller constant --command "0,0,0.05"
  drake-phri simulate ... --policy runs/demo/policy.npz --meshcat  # a trained policy, its
      # forward model's predicted ball and 2-sigma band drawn on the plank

The diagram is experiments/closed_loop.py's: station (+ human partner and ball vision
from the scenario) + goal source + SensorimotorState + controller + SafetyFilter, and
with a forward model (--forward-model, by default the --policy's own) its prediction and
the partner monitor beside them (logged; with Meshcat the predicted ball and its
2-sigma band drawn). run_simulation() is the function behind it.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_phri.experiments.controllers import (
    BASELINES,
    ConstantCommand,
    LearnedPolicy,
    PassiveController,
    PdController,
    controller_system,
)
from drake_phri.experiments.viewer import DEFAULT_HOST
from drake_phri.learning.artifacts import atomic_write_bytes
from drake_phri.station.forward_model_side import FORWARD_MODEL_HELP
from drake_phri.systems import ports

SimulateController = PdController | PassiveController | ConstantCommand | LearnedPolicy
CONTROLLERS = ("passive", "pd", "constant")  # --controller's names
LOG_PORTS = (*ports.STATION_OUTPUTS, ports.TRUE_BALL_STATE)
PROGRESS_STEP = 1.0  # s of simulated time between progress updates


@dataclass
class SimulationResult:
    """What a run did: times, speed and (when logged) the station's outputs."""

    duration: float  # s simulated
    wall_time: float  # s
    final: dict[str, np.ndarray] = field(default_factory=dict)  # output port -> last value
    # ClosedLoop.log: "t", "s", "a", "true_ball_state", "human_force", ..., one row a decision
    log: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def realtime_factor(self) -> float:
        return self.duration / self.wall_time if self.wall_time > 0 else float("inf")


def format_saturation(saturation: np.ndarray, requested: np.ndarray | None = None) -> str:
    """'arm effort at limit (fraction of time): l_wrist_flex 0.360 (asked up to 22.5 N m),
    ...' for the joints that reached their limit, or 'none'."""
    from drake_phri.station import models

    parts = []
    for j, name in enumerate(models.ARM_JOINTS):
        if saturation[j] > 0:
            part = f"{name.removesuffix('_joint')} {saturation[j]:.3f}"
            if requested is not None and len(requested):
                part += f" (asked up to {np.abs(requested[:, j]).max():.1f} N m)"
            parts.append(part)
    return "arm effort at limit (fraction of time): " + (", ".join(parts) or "none")


def parse_command(text: str) -> np.ndarray:
    """'x_dot,z_dot,theta_dot' -> array of 3 floats (error names the text)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(np.isfinite(values)):
        raise ValueError(f"--command needs 3 finite numbers 'x_dot,z_dot,theta_dot', got '{text}'")
    return np.array(values)


def simulate_controller(name: str, command: np.ndarray | None = None) -> SimulateController:
    """The variant of `--controller` NAME (one of CONTROLLERS); 'constant' takes the
    `--command` [x_dot, z_dot, theta_dot]."""
    if name == "constant":
        if command is None:
            raise ValueError("controller 'constant' needs a command [x_dot, z_dot, theta_dot]")
        return ConstantCommand(tuple(np.asarray(command, dtype=float).reshape(-1)))
    if name not in BASELINES:
        raise ValueError(f"controller '{name}' is not one of {', '.join(CONTROLLERS)}")
    return BASELINES[name]


def run_simulation(
    scenario,
    controller: SimulateController | str = BASELINES["passive"],
    duration: float = 20.0,
    meshcat=None,
    record: str | Path | None = None,
    log: str | Path | None = None,
    realtime_rate: float = 0.0,
    goal_steps: list[list[float]] | None = None,
    progress: Callable[[float], object] | None = None,
    forward_model=None,
) -> SimulationResult:
    """Simulates the closed loop under a controller for `duration` s.

    controller: PassiveController() (PassiveRobot), PdController() (BallPDController) or
      ConstantCommand(velocity) (clamped to scenario.command_limits by the SafetyFilter
      and the station), LearnedPolicy(path); or the name of a baseline, 'passive' or 'pd'.
    meshcat: a pydrake Meshcat to draw in (None: none, unless `record` needs one); with a
      human partner it draws the partner's figure too (viewer.attach_partner_figure).
    record: path of a standalone HTML replay (Meshcat recording), written atomically.
    log: path of an .npz (np.savez, no pickles, written atomically) of the closed-loop
      log: "t", "s", "a", "true_ball_state", "human_force", "safety_status" and
      LOG_PORTS[:3], one row per control period (see ClosedLoop.log), and the arm's
      torques, one row per plant step, with the per-joint fraction of time at the
      effort limit (ArmEffortRecorder: "arm_effort_t", "arm_effort",
      "arm_effort_requested", "arm_effort_limit", "arm_saturation"). The result's log
      holds the same arrays.
    goal_steps: [[t, d*], ...], overrides scenario.goal_steps.
    realtime_rate: Simulator target rate (0 = as fast as possible).
    progress: called with the simulated seconds of each step of at most PROGRESS_STEP s
      (e.g. a tqdm bar's update); the simulation is the same with or without it.
    forward_model: a fitted ForwardModel predicting each period beside the loop, with
      the partner monitor (closed_loop.FORWARD_MODEL_LOG_FIELDS in the log) and, in
      Meshcat, the predicted ball and its 2-sigma band; the rest is the same without it.
    """
    from drake_phri.experiments.arm_effort import ArmEffortRecorder
    from drake_phri.experiments.closed_loop import build_closed_loop, make_simulator, save_log
    from drake_phri.experiments.viewer import attach_partner_figure, start_meshcat

    if scenario.hardware:
        raise ValueError("simulate needs a simulated scenario (scenario.hardware is true)")
    if isinstance(controller, str):
        controller = simulate_controller(controller)
    if not duration > 0:
        raise ValueError(f"duration must be > 0, got {duration}")
    if record is not None and meshcat is None:
        meshcat = start_meshcat()

    system = controller_system(controller, scenario)
    loop = build_closed_loop(scenario, system, goal_steps=goal_steps, meshcat=meshcat,
                             forward_model=forward_model)
    simulator = make_simulator(loop, realtime_rate)
    effort = ArmEffortRecorder(loop, scenario.plant_config.time_step)
    effort.attach(simulator)
    if meshcat is not None:  # the partner's figure, drawn beside the visualizer
        attach_partner_figure(simulator, loop, meshcat, then=effort)
    visualizer = None
    if record is not None:
        visualizer = loop.station.GetSubsystemByName("meshcat_visualizer")
        visualizer.StartRecording()
    simulator.Initialize()
    wall = _advance(simulator, duration, progress)
    result = _result(loop, simulator.get_context(), duration, wall)
    result.log.update(effort.arrays())
    if visualizer is not None:
        visualizer.StopRecording()
        visualizer.PublishRecording()
        atomic_write_bytes(record, meshcat.StaticHtml().encode("utf-8"))
    if log is not None:
        save_log(result.log, log)
    return result


def _advance(simulator, duration: float, progress: Callable[[float], object] | None) -> float:
    """Advances an initialized simulator to `duration` (in steps of PROGRESS_STEP s with
    `progress`), then handles the decision at t = duration; returns the wall time (s)."""
    start = time.perf_counter()
    if progress is None:
        simulator.AdvanceTo(duration)
    else:
        done = 0.0
        while done < duration:
            target = min(duration, done + PROGRESS_STEP)
            simulator.AdvanceTo(target)
            progress(target - done)
            done = target
    simulator.AdvancePendingEvents()  # the decision at t = duration
    return time.perf_counter() - start


def _result(loop, context, duration: float, wall: float) -> SimulationResult:
    """The final station outputs (LOG_PORTS) and the closed-loop log at `context`."""
    station_context = loop.station.GetMyContextFromRoot(context)
    final = {
        name: np.array(loop.station.GetOutputPort(name).Eval(station_context))
        for name in LOG_PORTS
    }
    result = SimulationResult(duration=duration, wall_time=wall, final=final)
    result.log = loop.log(context, events_done=True)
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        default="diagrams/sim_default.yaml",
        help="scenario YAML: a path, or a name in the package's diagrams/ (sim_equal_partner)",
    )
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds")
    parser.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default="passive",
        help="who moves the end effector: " + ", ".join(CONTROLLERS),
    )
    parser.add_argument(
        "--command", default=None, help="'x_dot,z_dot,theta_dot' for --controller constant"
    )
    parser.add_argument(
        "--policy", default=None,
        help="a trained policy (.npz from train) as the controller, instead of --controller",
    )
    parser.add_argument("--forward-model", default=None, help=FORWARD_MODEL_HELP)
    parser.add_argument("--meshcat", action="store_true", help="show it live in Meshcat")
    parser.add_argument(
        "--meshcat-host",
        default=DEFAULT_HOST,
        help="interface Meshcat listens on (default: %(default)s; 0.0.0.0 or * opens it to "
        "the network)",
    )
    parser.add_argument("--record", default=None, help="write a standalone HTML replay here")
    parser.add_argument(
        "--goal-steps",
        default=None,
        help="goal schedule 't:d_star,...', e.g. '0:0.3,10:0.7' (overrides the scenario's)",
    )
    parser.add_argument(
        "--log", default=None, help="write the closed-loop log (.npz: t, s, a, ...) here"
    )
    parser.add_argument(
        "--realtime-rate",
        type=float,
        default=None,
        help="target real-time rate (default: 1 with --meshcat, else as fast as possible)",
    )


def main(args: argparse.Namespace) -> int:
    import sys

    from drake_phri.station.scenario import ScenarioError

    try:
        scenario, controller, goal_steps = _inputs(args)
        model = _forward_model(args, scenario)
    except (ScenarioError, ValueError) as err:  # ArtifactError is a ValueError
        print(f"drake-phri simulate: {err}", file=sys.stderr)
        return 2
    from drake_phri.experiments.viewer import start_meshcat

    meshcat = None
    if args.meshcat:
        meshcat = start_meshcat(args.meshcat_host)
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    rate = args.realtime_rate
    if rate is None:
        rate = 1.0 if args.meshcat else 0.0
    from tqdm import tqdm

    # on stderr, shown on a terminal only (disable=None)
    bar = tqdm(total=args.duration, unit="sim s", desc="simulate", disable=None,
               bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")
    try:
        result = run_simulation(scenario, controller, args.duration, meshcat=meshcat,
                                record=args.record, log=args.log, realtime_rate=rate,
                                goal_steps=goal_steps, progress=bar.update,
                                forward_model=model)
    except ValueError as err:
        print(f"drake-phri simulate: {err}", file=sys.stderr)
        return 2
    finally:
        bar.close()
    pose = result.final[ports.EE_POSE]
    ball = result.final[ports.TRUE_BALL_STATE]
    goal = result.log["s"][-1, 4] - result.log["s"][-1, 3] if len(result.log["t"]) else np.nan
    print(
        f"simulated {result.duration:g} s in {result.wall_time:.2f} s "
        f"({result.realtime_factor:.1f}x real time); ee_pose [x, z, theta] = "
        f"[{pose[0]:.3f}, {pose[1]:.3f}, {pose[2]:.3f}], ball d = {ball[0]:.3f}, "
        f"goal d* = {goal:.3f}"
    )
    print(format_saturation(result.log["arm_saturation"], result.log["arm_effort_requested"]))
    if model is not None:
        print(format_prediction(result.log))
    if args.record:
        print(f"wrote {args.record}")
    if args.log:
        print(f"wrote {args.log}")
    return 0


def _inputs(args: argparse.Namespace):
    """(scenario, controller variant, goal steps or None) from the command line, every
    input checked before the run."""
    import math

    from drake_phri.outputs import check_output_file
    from drake_phri.station.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    command = parse_command(args.command) if args.command is not None else None
    goal_steps = None
    if args.goal_steps is not None:
        from drake_phri.experiments.closed_loop import parse_goal_steps

        goal_steps = parse_goal_steps(args.goal_steps)
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError(f"--duration must be a finite number > 0 s, got {args.duration}")
    check_output_file(args.record, "--record")
    check_output_file(args.log, "--log")
    if args.controller == "constant" and command is None:
        raise ValueError("--controller constant needs --command 'x_dot,z_dot,theta_dot'")
    if args.policy is not None:
        from drake_phri.learning.artifacts import check_policy_scenario
        from drake_phri.learning.policy import UCBPolicy

        policy = UCBPolicy.load(args.policy)
        check_policy_scenario(args.policy, policy.settings,
                              scenario.command_limits.max_velocity, scenario.control_period)
        return scenario, LearnedPolicy(str(args.policy)), goal_steps
    return scenario, simulate_controller(args.controller, command), goal_steps


def _forward_model(args: argparse.Namespace, scenario):
    """The --forward-model (by default the --policy's own), loaded, or None."""
    from drake_phri.station.forward_model_side import load_forward_model, resolve_forward_model

    path = resolve_forward_model(args.forward_model, args.policy)
    if path is None:
        return None
    print(f"forward model {path}", flush=True)
    return load_forward_model(path, scenario)


def format_prediction(log: dict) -> str:
    """One line: the share of outcomes within 1 / 2 sigma of the forward model's
    one-period-ahead prediction (every modelled entry) and the partner monitor."""
    from drake_phri.hardware.prediction_calibration import log_calibration, monitor_fired_at

    calibration = log_calibration(log)
    fired = monitor_fired_at(log)
    monitor = f"fired at t = {fired:.2f} s" if np.isfinite(fired) else "did not fire"
    return (f"forward model: outcomes within 1 / 2 sigma {calibration.overall(1):.3f} / "
            f"{calibration.overall(2):.3f} (n {int(calibration.n.sum())}); partner monitor "
            f"{monitor}")
