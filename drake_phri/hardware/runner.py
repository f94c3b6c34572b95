"""`drake-phri run-hardware`: a policy against whatever robot answers on the LCM bus.

The command's side of the run (the loop itself: hardware_loop.py). Before anything is
sent the scenario, the options and the policy file are checked (a truncated, edited or
foreign file, or an xi other than the scenario's command_limits.max_velocity, is an
error), then the bus is opened and `run_on_robot` waits for the robot and runs the loop
in real time for --duration s, logging every decision and event to --log
(docs/hardware_protocol.md, "The run-hardware log"). With a forward model (--forward-model,
by default the policy's own) each row also holds its prediction of the state and the
partner monitor's output, and the end of the run prints the model's calibration on it
(prediction_calibration.py).

Exit status: 0 done; 2 bad input (scenario, policy file, option, --log, a bus LCM
cannot open); 3 the robot went silent during the run; 4 no robot status before the
run; 5 FORCE_STOP latched; 6 an error inside the loop; 130 interrupted (Ctrl-C);
143 SIGTERM.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import LeafSystem

from drake_phri.hardware.decision_log import DecisionLog
from drake_phri.hardware.hardware_loop import run_on_robot
from drake_phri.hardware.hardware_station import (
    add_scenario_argument,
    bus_open_error,
    load_hardware_scenario,
)
from drake_phri.hardware.ros_side import BridgeStartError, bag_the_run_log, start_ros_bridge
from drake_phri.learning.artifacts import ArtifactError, check_policy_scenario
from drake_phri.outputs import check_output_file
from drake_phri.station.forward_model_side import (
    FORWARD_MODEL_HELP,
    load_forward_model,
    resolve_forward_model,
)
from drake_phri.station.policy_side import make_controller
from drake_phri.station.scenario import Ros1Transport, Scenario, ScenarioError

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_SILENT = 3
EXIT_NO_ROBOT = 4
EXIT_FORCE_STOP = 5  # the SafetyFilter latched a FORCE_STOP (wrist force over the limit)
EXIT_ERROR = 6  # an unexpected error inside the loop (zero twists sent, log closed)
EXIT_INTERRUPTED = 130  # Ctrl-C (SIGINT)
EXIT_TERMINATED = 143  # SIGTERM
EXIT_CODES = {  # RunResult.outcome -> exit status
    "done": EXIT_OK,
    "robot_silent": EXIT_SILENT,
    "no_robot": EXIT_NO_ROBOT,
    "force_stop": EXIT_FORCE_STOP,
    "error": EXIT_ERROR,
    "interrupted": EXIT_INTERRUPTED,
    "terminated": EXIT_TERMINATED,
}

CONTROLLERS = ("pd", "ball_pd", "passive")  # ball_pd = pd (the BallPDController)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--policy", type=Path, help="policy artifact (runs/.../policy.npz)")
    source.add_argument(
        "--controller", choices=CONTROLLERS, help="a baseline controller instead of a policy"
    )
    add_scenario_argument(parser)
    parser.add_argument(
        "--duration",
        type=float,
        default=60.0,
        help="seconds to run (finite, > 0; controller clock, from the first command)",
    )
    parser.add_argument(
        "--log",
        type=Path,
        default=Path("runs/hardware/hw.npz"),
        help=(
            "the run log: every decision and every event, the checked .npz written at the "
            "end, and <log>.jsonl appended while the run goes (what a crash leaves); "
            "checked writable before anything is sent (docs/hardware_protocol.md, "
            "'The run-hardware log')"
        ),
    )
    parser.add_argument("--forward-model", default=None, help=FORWARD_MODEL_HELP)
    parser.add_argument(
        "--lcm-url",
        default=None,
        help="override the scenario's lcm.url (udpm://GROUP:PORT?ttl=N or memq://)",
    )


def load_policy_controller(path: Path, scenario: Scenario) -> LeafSystem:
    """The exported policy as a LeafSystem (state -> action); raises ArtifactError, also
    when the policy's xi or control period differs from the scenario's
    (command_limits.max_velocity, control_period)."""
    from drake_phri.systems.q_policy_system import QPolicySystem

    controller = QPolicySystem.from_artifact(path, scenario.control_period)
    check_policy_scenario(path, controller.policy.settings,
                          scenario.command_limits.max_velocity, scenario.control_period)
    return controller


def print_calibration(log_path: Path) -> None:
    """The forward model's calibration on the run (its log) and the monitor's event."""
    from drake_phri.hardware.decision_log import load_hardware_log
    from drake_phri.hardware.prediction_calibration import (
        format_calibration,
        log_calibration,
        monitor_fired_at,
    )

    try:
        arrays, _ = load_hardware_log(log_path)
    except ArtifactError as err:
        print(f"run-hardware: forward model: the log cannot be read ({err})", flush=True)
        return
    calibration = log_calibration(arrays)
    if calibration is None or not calibration.n.sum():
        print("run-hardware: forward model: no outcome to compare", flush=True)
        return
    print(format_calibration({"run": calibration}), flush=True)
    fired = monitor_fired_at(arrays)
    print("partner monitor: " + (f"fired at t = {fired:.2f} s" if math.isfinite(fired)
                                 else "did not fire"), flush=True)


def _fail(message: str, code: int) -> int:
    print(f"drake-phri run-hardware: {message}", file=sys.stderr)
    return code


def main(args: argparse.Namespace) -> int:
    try:
        scenario = load_hardware_scenario(args.scenario, args.lcm_url)
    except ScenarioError as err:
        return _fail(str(err), EXIT_BAD_INPUT)
    if not (math.isfinite(args.duration) and args.duration > 0):
        return _fail(
            f"--duration must be a finite number > 0 s, got {args.duration}", EXIT_BAD_INPUT
        )
    try:
        check_output_file(args.log, "--log")
    except ValueError as err:
        return _fail(f"{err}; nothing was sent", EXIT_BAD_INPUT)
    # The policy is checked before the bus is opened: a bad file sends nothing.
    try:
        if args.policy is not None:
            controller = load_policy_controller(args.policy, scenario)
            source = str(args.policy)
        else:
            controller = make_controller(args.controller, scenario)
            source = f"controller:{args.controller}"
    except (ArtifactError, ValueError, OSError) as err:
        return _fail(f"{err}; the policy was not used, nothing was sent", EXIT_BAD_INPUT)
    try:
        model_path = resolve_forward_model(args.forward_model, args.policy)
        model = load_forward_model(model_path, scenario) if model_path is not None else None
    except (ArtifactError, ValueError, OSError) as err:
        return _fail(f"--forward-model: {err}; nothing was sent", EXIT_BAD_INPUT)

    try:
        lcm = DrakeLcm(scenario.lcm.url)
    except RuntimeError as err:
        return _fail(f"{bus_open_error(scenario.lcm.url, err)}; nothing was sent", EXIT_BAD_INPUT)
    meta = {
        "scenario": scenario.name,
        "source": source,
        "lcm_url": scenario.lcm.url,
        "control_period": scenario.control_period,
        "forward_model": str(model_path or ""),
    }
    bridge = None
    if isinstance(scenario.transport, Ros1Transport):
        try:
            bridge = start_ros_bridge(scenario, args.log)
        except BridgeStartError as err:
            return _fail(f"{err}; nothing was sent", err.code)
        except KeyboardInterrupt:
            return _fail("interrupted while the ROS bridge started; nothing was sent",
                         EXIT_INTERRUPTED)
        meta.update(transport="ros1", topic_map=scenario.transport.topic_map,
                    bag=str(bridge.bag or ""))
    log = DecisionLog(args.log, meta)
    if bridge is not None:
        bridge.attach(log)
    print(
        f"run-hardware: waiting up to {scenario.lcm.first_status_timeout:g} s for the robot on "
        f"{scenario.lcm.status_channel} ({scenario.lcm.url}), then {args.duration:g} s "
        f"with {source}",
        flush=True,
    )
    try:
        result = run_on_robot(scenario, controller, lcm, log, args.duration,
                              before_close=bridge.stop if bridge is not None else None,
                              forward_model=model)
    finally:
        if bridge is not None:
            bridge.stop()
    if bridge is not None and bridge.bag is not None:
        bag_the_run_log(args.log, bridge.bag)
    if model is not None:
        print_calibration(result.log_path)
    if result.outcome != "done":
        return _fail(result.describe(scenario), EXIT_CODES[result.outcome])
    print(f"run-hardware: {result.describe(scenario)}", flush=True)
    return EXIT_OK
