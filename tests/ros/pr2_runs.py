"""Helpers of the PR2-through-ROS tests: a trained policy, the fake PR2 and run-hardware
as real processes, and readers of what they leave (the run log's live .jsonl, the
bridge's bag)."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
from ros_rig import REPO, wait_for

from drake_phri.experiments.pr2_dry_run import ROS_SCENARIO, trial_file
from drake_phri.experiments.trials import StepTrial, make_trials
from drake_phri.hardware.ros.bridge import REANCHOR_TOPIC
from drake_phri.hardware.ros.topic_map import load_topic_map
from drake_phri.station.scenario import Scenario, load_scenario

TOPICS = load_topic_map(str(REPO / "diagrams" / "pr2_topics.yaml"))
BASE: Scenario = load_scenario(REPO / ROS_SCENARIO)
XI = np.asarray(BASE.command_limits.max_velocity)
LEAD = np.asarray(TOPICS.command.max_lead)
STEP_TIME = 2.0  # s, the goal step of the end-to-end trial
TRIAL: StepTrial = make_trials(1, seed=4)[0]


def cli(*args: str, env: dict) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "drake_phri.cli", *args], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def train_policy(out: Path, env: dict) -> Path:
    """A policy trained on the simulated equal partner (2 iterations of Algorithm 1)."""
    run = subprocess.run(
        [sys.executable, "-m", "drake_phri.cli", "train", "--scenario",
         "diagrams/sim_equal_partner.yaml", "--iterations", "2", "--out", str(out),
         "--no-progress"], cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    return out / "policy.npz"


def trial_scenario_file(folder: Path, lcm_port: int) -> Path:
    url = f"udpm://239.241.129.92:{lcm_port}?ttl=0"
    return trial_file(BASE, TRIAL, STEP_TIME, "ros", url, folder / "trial_ros.yaml")


def start_fake_pr2(scenario: Path, env: dict, *faults: str) -> subprocess.Popen:
    args = ["emulate-pr2", "--scenario", str(scenario), "--wrench-rate", "250"]
    for fault in faults:
        args += ["--fault", fault]
    fake = subprocess.Popen([sys.executable, "-m", "drake_phri.cli", *args], cwd=REPO,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    for line in fake.stdout:
        if line.startswith("emulate-pr2: ready"):
            drain(fake.stdout)
            return fake
    raise AssertionError(f"emulate-pr2 exited ({fake.wait()}) before it was ready")


def drain(stream) -> None:
    """Reads a child's pipe to its end in a thread, so the child never blocks on it."""
    threading.Thread(target=lambda: stream.read(), daemon=True).start()


def run_hardware(scenario: Path, log: Path, env: dict, policy: Path | None,
                 duration: float) -> subprocess.Popen:
    source = ["--policy", str(policy)] if policy is not None else ["--controller", "pd"]
    return cli("run-hardware", *source, "--scenario", str(scenario), "--duration",
               f"{duration:g}", "--log", str(log), env=env)


def finish(process: subprocess.Popen, timeout: float) -> tuple[int, str, str]:
    """Waits for the process to exit by itself: (exit status, stdout, stderr)."""
    out, err = process.communicate(timeout=timeout)
    return process.returncode, out, err


def jsonl(log: Path) -> tuple[list[dict], list[dict]]:
    """(rows, events) of a running run's .jsonl so far (a cut last line is skipped)."""
    rows, events = [], []
    path = log.with_name(log.name + ".jsonl")
    if not path.is_file():
        return rows, events
    for line in path.read_text().splitlines():
        try:
            record = json.loads(line)
        except ValueError:
            continue
        if "row" in record:
            rows.append(record["row"])
        elif "event" in record:
            events.append(record["event"])
    return rows, events


def wait_for_event(log: Path, source: str, reason: str | tuple[str, ...], after: int = 0,
                   timeout: float = 30.0) -> dict:
    """The first event (source, reason) past the first `after` events of the log
    (reason: one, or a tuple of which any will do)."""
    reasons = (reason,) if isinstance(reason, str) else reason

    def found():
        events = jsonl(log)[1][after:]
        return next((e for e in events if e.get("source") == source
                     and e.get("reason") in reasons), None)

    assert wait_for(lambda: found() is not None, timeout), (
        f"no {source} {reason} event after event {after}: {jsonl(log)[1][after:]}")
    return found()


def wait_for_rows(log: Path, n: int, process: subprocess.Popen | None = None,
                  timeout: float = 60.0) -> None:
    """Waits for the run's n-th decision; fails at once, with its output, if the run
    (`process`) ended first."""
    def done() -> bool:
        return len(jsonl(log)[0]) >= n or (process is not None and process.poll() is not None)

    wait_for(done, timeout)
    if len(jsonl(log)[0]) >= n:
        return
    output = ""
    if process is not None and process.poll() is not None:
        out, err = process.communicate()
        output = f" (run-hardware exited {process.returncode}: {out}{err})"
    raise AssertionError(f"{log}: fewer than {n} rows{output}")


def bag_messages(bag: Path, topic: str) -> list[tuple[float, object]]:
    """(receive time s, message) of a topic in a bag the bridge wrote."""
    import rosbag

    with rosbag.Bag(str(bag)) as b:
        return [(t.to_sec(), msg) for _, msg, t in b.read_messages(topics=[topic])]


def pose_xzt(msg) -> np.ndarray:
    from drake_phri.hardware.ros import frames

    o, p = msg.pose.orientation, msg.pose.position
    R = frames.quaternion_matrix([o.x, o.y, o.z, o.w])
    return frames.pose_xzt([p.x, p.y, p.z], R)


def check_setpoints(bag: Path) -> int:
    """Every setpoint the bridge sent was within the lead bound of the pose it had
    measured last, and moved no faster than xi from the one before, except where a
    stream starts (again) at the measured pose itself. Returns the count."""
    setpoints = [(t, msg.header.stamp.to_sec(), pose_xzt(msg))
                 for t, msg in bag_messages(bag, TOPICS.command.topic)]
    measured = [(t, pose_xzt(msg)) for t, msg in bag_messages(bag, "/drake_phri/bridge/ee_pose")]
    anchors = {msg.header.stamp.to_sec() for _, msg in bag_messages(bag, REANCHOR_TOPIC)}
    times = np.array([t for t, _ in measured])
    poses = np.array([p for _, p in measured])
    previous = None
    for t, stamp, setpoint in setpoints:
        k = np.searchsorted(times, t, side="right") - 1
        assert k >= 0, "a setpoint before any measured pose"
        assert np.all(np.abs(setpoint - poses[k]) <= LEAD + 1e-6), (t, setpoint, poses[k])
        if stamp in anchors:  # a stream starts at the measured pose (within the lead)
            assert np.allclose(setpoint, poses[k]), (t, setpoint, poses[k])
        elif previous is not None:
            speed = np.abs(setpoint - previous[1]) / max(stamp - previous[0], 1e-6)
            assert np.all(speed <= XI * (1 + 1e-6) + 1e-9), (t, speed)
        previous = (stamp, setpoint)
    return len(setpoints)
