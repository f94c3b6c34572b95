"""`drake-phri simulate`: run the simulated station, optionally shown or recorded in Meshcat.

  drake-phri simulate --scenario diagrams/sim_default.yaml --duration 20 \\
      --controller passive --meshcat            # live, prints the Meshcat URL
  drake-phri simulate ... --record out/sim.html  # standalone replay (Meshcat.StaticHtml)
  drake-phri simulate ... --controller constant --command "0,0,0.05"

run_simulation() is the function behind it (and the place to add controllers).
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

CONTROLLERS = ("passive", "constant")
LOG_PORTS = ("ee_pose", "wrist_wrench", "ball_measurement", "true_ball_state")


@dataclass
class SimulationResult:
    """What a run did: times, speed and (when logged) the station's outputs."""

    duration: float  # s simulated
    wall_time: float  # s
    final: dict[str, np.ndarray] = field(default_factory=dict)  # output port -> last value
    log: dict[str, np.ndarray] = field(default_factory=dict)  # "t" and LOG_PORTS, rows = samples

    @property
    def realtime_factor(self) -> float:
        return self.duration / self.wall_time if self.wall_time > 0 else float("inf")


def parse_command(text: str) -> np.ndarray:
    """'x_dot,z_dot,theta_dot' -> array of 3 floats (error names the text)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(np.isfinite(values)):
        raise ValueError(f"--command needs 3 finite numbers 'x_dot,z_dot,theta_dot', got '{text}'")
    return np.array(values)


def _write_atomic(path: Path, data: str | bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    if isinstance(data, str):
        tmp.write_text(data)
    else:
        tmp.write_bytes(data)
    os.replace(tmp, path)


def _save_log(path: Path, log: dict[str, np.ndarray]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **log)
    os.replace(tmp, path)


def run_simulation(
    scenario,
    controller: str = "passive",
    duration: float = 20.0,
    meshcat=None,
    record: str | Path | None = None,
    log: str | Path | None = None,
    command: np.ndarray | None = None,
    realtime_rate: float = 0.0,
) -> SimulationResult:
    """Simulates the station under a controller for `duration` s.

    controller: "passive" (zero command) or "constant" (`command`, clamped by the
      station to scenario.command_limits).
    meshcat: a pydrake Meshcat to draw in (None: none, unless `record` needs one).
    record: path of a standalone HTML replay (Meshcat recording), written atomically.
    log: path of an .npz with "t" and the station outputs LOG_PORTS sampled every
      scenario.control_period.
    realtime_rate: Simulator target rate (0 = as fast as possible).
    """
    from pydrake.geometry import Meshcat
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

    from drake_phri.station.make_station import make_station
    from drake_phri.station.sim_station import set_initial_ball_velocity

    if scenario.hardware:
        raise ValueError("simulate needs a simulated scenario (scenario.hardware is true)")
    if controller not in CONTROLLERS:
        raise ValueError(f"controller '{controller}' is not one of {', '.join(CONTROLLERS)}")
    if not duration > 0:
        raise ValueError(f"duration must be > 0, got {duration}")
    if controller == "constant":
        if command is None:
            raise ValueError("controller 'constant' needs a command [x_dot, z_dot, theta_dot]")
        u = np.asarray(command, dtype=float).reshape(-1)
        if u.shape != (3,):
            raise ValueError(f"command needs 3 values, got {u.shape[0]}")
    else:
        u = np.zeros(3)
    if record is not None and meshcat is None:
        meshcat = Meshcat()

    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_station(scenario, meshcat=meshcat))
    source = builder.AddNamedSystem("command", ConstantVectorSource(u))
    builder.Connect(source.get_output_port(), station.GetInputPort("ee_velocity_command"))
    loggers = {}
    if log is not None:
        for name in LOG_PORTS:
            loggers[name] = LogVectorOutput(
                station.GetOutputPort(name), builder, scenario.control_period
            )
    diagram = builder.Build()

    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(realtime_rate)
    context = simulator.get_mutable_context()
    set_initial_ball_velocity(station, station.GetMyMutableContextFromRoot(context), scenario)
    visualizer = None
    if record is not None:
        visualizer = station.GetSubsystemByName("meshcat_visualizer")
        visualizer.StartRecording()
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start

    station_context = station.GetMyContextFromRoot(context)
    final = {
        name: np.array(station.GetOutputPort(name).Eval(station_context)) for name in LOG_PORTS
    }
    result = SimulationResult(duration=duration, wall_time=wall, final=final)
    if visualizer is not None:
        visualizer.StopRecording()
        visualizer.PublishRecording()
        _write_atomic(Path(record), meshcat.StaticHtml())
    if loggers:
        data = {}
        for name, logger in loggers.items():
            entries = logger.FindLog(context)
            data["t"] = entries.sample_times()
            data[name] = entries.data().T
        result.log = data
        _save_log(Path(log), data)
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="diagrams/sim_default.yaml", help="scenario YAML")
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds")
    parser.add_argument("--controller", choices=CONTROLLERS, default="passive")
    parser.add_argument(
        "--command", default=None, help="'x_dot,z_dot,theta_dot' for --controller constant"
    )
    parser.add_argument("--meshcat", action="store_true", help="show it live in Meshcat")
    parser.add_argument("--record", default=None, help="write a standalone HTML replay here")
    parser.add_argument("--log", default=None, help="write the station outputs (.npz) here")
    parser.add_argument(
        "--realtime-rate",
        type=float,
        default=None,
        help="target real-time rate (default: 1 with --meshcat, else as fast as possible)",
    )


def main(args: argparse.Namespace) -> int:
    import sys

    from drake_phri.station.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
        command = parse_command(args.command) if args.command is not None else None
        if args.controller == "constant" and command is None:
            raise ValueError("--controller constant needs --command 'x_dot,z_dot,theta_dot'")
    except (ScenarioError, ValueError) as err:
        print(f"drake-phri simulate: {err}", file=sys.stderr)
        return 2
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
    rate = args.realtime_rate
    if rate is None:
        rate = 1.0 if args.meshcat else 0.0
    try:
        result = run_simulation(
            scenario,
            args.controller,
            args.duration,
            meshcat=meshcat,
            record=args.record,
            log=args.log,
            command=command,
            realtime_rate=rate,
        )
    except ValueError as err:
        print(f"drake-phri simulate: {err}", file=sys.stderr)
        return 2
    pose = result.final["ee_pose"]
    ball = result.final["true_ball_state"]
    print(
        f"simulated {result.duration:g} s in {result.wall_time:.2f} s "
        f"({result.realtime_factor:.1f}x real time); ee_pose [x, z, theta] = "
        f"[{pose[0]:.3f}, {pose[1]:.3f}, {pose[2]:.3f}], ball d = {ball[0]:.3f}"
    )
    if args.record:
        print(f"wrote {args.record}")
    if args.log:
        print(f"wrote {args.log}")
    return 0
