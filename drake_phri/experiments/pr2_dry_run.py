"""The learned policy on the fake PR2 through ROS, beside the same policy on the
emulated robot over LCM, on the same step-response trials (docs/pr2.md, "Dry run").

    python -m drake_phri.experiments.pr2_dry_run --policy runs/demo/policy.npz --trials 5

Each trial is one goal step of experiments/trials.py (the ball at rest at d_start, the
goal stepping to `goal` at --step-time, the trial's partner and vision seeds), written
as a hardware scenario twice: with `transport: !Ros1Transport` against `drake-phri
emulate-pr2` (the JT controller's compliance and setpoint smoothing, tf, the F/T frame,
the ball as a point) and with the LCM transport against `drake-phri emulate-robot` (the
twist tracked directly). Both are real processes in real time: run-hardware, the robot
and, for ROS, the bridge and a rosmaster on a free port. The return is the paper's (the
task cost summed over the run log's decisions; lower is better).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import sys
import tempfile
import threading
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from drake_phri.experiments.metrics import trial_return
from drake_phri.experiments.trials import StepTrial, make_trials, trial_scenario
from drake_phri.hardware.decision_log import load_hardware_log
from drake_phri.learning.costs import QuadraticCost
from drake_phri.station.scenario import LcmTransport, Scenario, load_scenario, save_scenario

ROS_SCENARIO = "diagrams/hardware_pr2_ros.yaml"
READY_TIMEOUT = 120.0  # s for the fake PR2 to build its station and advertise
KINDS = ("ros", "lcm")


@dataclass
class DryTrial:
    """One trial on one transport: the run log and what it shows."""

    kind: str  # "ros" (fake PR2 through the bridge) or "lcm" (emulate-robot)
    index: int
    goal: float
    exit_code: int
    log: str
    trial_return: float  # the paper's return over the run (lower is better)
    final_error: float  # |d - goal| at the last decision (the ball's estimate)
    reached_goal: bool  # d came within 0.05 of the step after it


def trial_file(base: Scenario, trial: StepTrial, step_time: float, kind: str, lcm_url: str,
               path: Path) -> Path:
    """The trial's hardware scenario for `kind`, saved to `path`."""
    scenario = trial_scenario(base, trial, step_time)
    scenario.lcm.url = lcm_url
    if kind == "lcm":
        scenario.transport = LcmTransport()
    save_scenario(scenario, path)
    return path


def _command(*args: str) -> list[str]:
    return [sys.executable, "-m", "drake_phri.cli", *args]


def start_robot(kind: str, scenario: Path, env: dict, wrench_rate: float) -> subprocess.Popen:
    """emulate-pr2 (waits for its ready line) or emulate-robot."""
    if kind == "ros":
        args = ["emulate-pr2", "--scenario", str(scenario), "--wrench-rate", f"{wrench_rate:g}"]
    else:
        args = ["emulate-robot", "--scenario", str(scenario)]
    robot = subprocess.Popen(_command(*args), env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, start_new_session=True)
    if kind == "ros":
        for line in robot.stdout:
            if line.startswith("emulate-pr2: ready"):
                break
        else:
            raise RuntimeError(f"emulate-pr2 exited ({robot.wait()}) before it was ready")
    # the rest of its output is read (and dropped) as it comes: a full pipe would block it
    threading.Thread(target=robot.stdout.read, daemon=True).start()
    return robot


def stop_robot(robot: subprocess.Popen) -> None:
    import signal

    if robot.poll() is None:
        os.killpg(robot.pid, signal.SIGTERM)
        try:
            robot.wait(30.0)
        except subprocess.TimeoutExpired:
            os.killpg(robot.pid, signal.SIGKILL)
            robot.wait()


def log_outcome(log: Path, trial: StepTrial, cost: QuadraticCost,
                step_time: float) -> tuple[float, float, bool]:
    """(return, final |d - goal|, reached) of a run log, its decisions after the first
    valid state (the run's first decision precedes any status)."""
    arrays, _ = load_hardware_log(log)
    states, t = np.asarray(arrays["states"]), np.asarray(arrays["t"])
    valid = np.all(np.isfinite(states), axis=1)
    states, t = states[valid], t[valid]
    after = t >= step_time
    d = states[:, 4]
    reached = bool(np.any(np.abs(d[after] - trial.goal) <= 0.05))
    return trial_return(states, cost), float(abs(d[-1] - trial.goal)), reached


def dry_trial(kind: str, base: Scenario, trial: StepTrial, policy: Path, folder: Path,
              env: dict, duration: float, step_time: float, lcm_url: str,
              cost: QuadraticCost, wrench_rate: float = 250.0) -> DryTrial:
    """Runs one trial on `kind` in real time and measures it."""
    folder.mkdir(parents=True, exist_ok=True)
    scenario = trial_file(base, trial, step_time, kind, lcm_url,
                          folder / f"trial{trial.index}_{kind}.yaml")
    log = folder / f"trial{trial.index}_{kind}.npz"
    robot = start_robot(kind, scenario, env, wrench_rate)
    try:
        run = subprocess.run(
            _command("run-hardware", "--policy", str(policy), "--scenario", str(scenario),
                     "--duration", f"{duration:g}", "--log", str(log)),
            env=env, capture_output=True, text=True, timeout=duration + 180.0)
    finally:
        stop_robot(robot)
    if run.returncode != 0 or not log.is_file():
        print(run.stdout + run.stderr, file=sys.stderr)
        nan = float("nan")
        return DryTrial(kind, trial.index, trial.goal, run.returncode, str(log), nan, nan, False)
    total, error, reached = log_outcome(log, trial, cost, step_time)
    return DryTrial(kind, trial.index, trial.goal, run.returncode, str(log), total, error,
                    reached)


def policy_cost(policy: Path) -> QuadraticCost:
    """The task cost of the policy's training run (metadata.json beside it), else the
    paper's W_c = diag(1, 0.2, 0)."""
    meta = policy.parent / "metadata.json"
    weights = (1.0, 0.2, 0.0)
    if meta.is_file():
        weights = json.loads(meta.read_text()).get("cost_weights", weights)
    return QuadraticCost(weights)


def compare(policy: Path, trials: int, duration: float, step_time: float, out: Path,
            seed: int = 0) -> list[DryTrial]:
    """Every trial on ROS then LCM, under one rosmaster; the results as JSON in out."""
    from drake_phri.hardware.ros.master import RosMaster

    base = copy.deepcopy(load_scenario(ROS_SCENARIO))
    cost = policy_cost(policy)
    results = []
    with tempfile.TemporaryDirectory() as home, RosMaster(home) as master:
        env = dict(master.env, DRAKE_ALLOW_NETWORK="lcm:meshcat", PYTHONUNBUFFERED="1")
        for trial in make_trials(trials, seed):
            for kind in KINDS:
                result = dry_trial(kind, base, trial, policy, out, env, duration, step_time,
                                   base.lcm.url, cost)
                print(f"trial {trial.index} {kind}: return {result.trial_return:.3f}, "
                      f"final |d - goal| {result.final_error:.3f}", flush=True)
                results.append(result)
    out.mkdir(parents=True, exist_ok=True)
    (out / "dry_run.json").write_text(json.dumps([asdict(r) for r in results], indent=1))
    return results


def table(results: list[DryTrial]) -> str:
    """Markdown: each trial's return on both transports and their ratio."""
    by = {(r.index, r.kind): r for r in results}
    lines = ["| trial | goal | return, fake PR2 (ROS) | return, emulator (LCM) | ROS / LCM |"
             " final error ROS, LCM |", "|---|---|---|---|---|---|"]
    for index in sorted({r.index for r in results}):
        ros, lcm = by[(index, "ros")], by[(index, "lcm")]
        lines.append(f"| {index} | {ros.goal:.2f} | {ros.trial_return:.3f} | "
                     f"{lcm.trial_return:.3f} | {ros.trial_return / lcm.trial_return:.2f} | "
                     f"{ros.final_error:.3f}, {lcm.final_error:.3f} |")
    ros = np.array([r.trial_return for r in results if r.kind == "ros"])
    lcm = np.array([r.trial_return for r in results if r.kind == "lcm"])
    lines.append(f"| median | | {np.median(ros):.3f} | {np.median(lcm):.3f} | "
                 f"{np.median(ros / lcm):.2f} | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m drake_phri.experiments.pr2_dry_run",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", type=Path, required=True)
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--duration", type=float, default=16.0, help="s per trial")
    parser.add_argument("--step-time", type=float, default=4.0, help="s, the goal step")
    parser.add_argument("--seed", type=int, default=0, help="the trials' seed")
    parser.add_argument("--out", type=Path, default=Path("out/pr2_dry_run"))
    args = parser.parse_args(argv)
    results = compare(args.policy, args.trials, args.duration, args.step_time, args.out,
                      args.seed)
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
