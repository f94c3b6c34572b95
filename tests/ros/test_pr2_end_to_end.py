"""A policy trained on the simulated station runs on the fake PR2 through real ROS: a
rosmaster, `drake-phri emulate-pr2`, the bridge and run-hardware, all real processes.
The faults of docs/pr2.md's table, each with what the arm does and what the log holds.
Every setpoint of every run is checked against the lead bound and xi (check_setpoints).
"""

from __future__ import annotations

import ast
import os
import signal
import subprocess
import threading

import numpy as np
import pytest
from pr2_runs import (
    STEP_TIME,
    TOPICS,
    TRIAL,
    check_setpoints,
    finish,
    jsonl,
    run_hardware,
    start_fake_pr2,
    train_policy,
    trial_scenario_file,
    wait_for_event,
    wait_for_rows,
)
from ros_rig import ros_env, stop, wait_for

from drake_phri.experiments.pr2_dry_run import log_outcome, policy_cost
from drake_phri.hardware.decision_log import load_hardware_log
from drake_phri.hardware.ros.bridge_checks import EXIT_AT_REST, EXIT_NO_CONTROLLER
from drake_phri.hardware.runner import EXIT_INTERRUPTED, EXIT_SILENT


@pytest.fixture(scope="module")
def rig(ros_master, ros_node, tmp_path_factory):
    """A trained policy, the trial's scenario and one fake PR2 for the module."""
    folder = tmp_path_factory.mktemp("pr2")
    env = ros_env(ros_master.uri, folder)
    policy = train_policy(folder / "train", env)
    scenario = trial_scenario_file(folder, 52000 + os.getpid() % 5000)
    fake = start_fake_pr2(scenario, env)
    try:
        yield {"folder": folder, "env": env, "policy": policy, "scenario": scenario,
               "fake": fake}
    finally:
        stop(fake)


class SetpointWatch:
    """Every setpoint on the command topic, as this test's node receives it."""

    def __init__(self, rospy):
        from geometry_msgs.msg import PoseStamped

        self.times: list[float] = []
        self._lock = threading.Lock()
        self._sub = rospy.Subscriber(TOPICS.command.topic, PoseStamped, self._on, queue_size=100)
        self._rospy = rospy

    def _on(self, msg) -> None:
        with self._lock:
            self.times.append(self._rospy.get_time())

    def count(self) -> int:
        with self._lock:
            return len(self.times)

    def close(self) -> None:
        self._sub.unregister()


def inject(rospy, fault: str) -> None:
    """Sets a fault of the fake PR2 (its /fake_pr2/fault topic)."""
    from std_msgs.msg import String

    if not hasattr(inject, "publisher"):
        inject.publisher = rospy.Publisher("/fake_pr2/fault", String, queue_size=10)
        assert wait_for(lambda: inject.publisher.get_num_connections() > 0, 30.0)
    inject.publisher.publish(String(data=fault))


def test_a_trained_policy_brings_the_ball_to_the_goal_on_the_fake_pr2(rig):
    log = rig["folder"] / "e2e.npz"
    run = run_hardware(rig["scenario"], log, rig["env"], rig["policy"], STEP_TIME + 10.0)
    code, out, err = finish(run, 120)
    assert code == 0, out + err
    arrays, meta = load_hardware_log(log)
    assert meta["transport"] == "ros1" and meta["exit"] == "done"
    total, final_error, reached = log_outcome(log, TRIAL, policy_cost(rig["policy"]), STEP_TIME)
    assert reached and final_error < 0.1, (total, final_error, arrays["states"][-8:, 4])
    assert np.isfinite(total)
    bag = log.with_suffix(".bag")
    # a loaded machine may skip ticks (never catch up): at least half the nominal stream
    assert check_setpoints(bag) > 0.5 * TOPICS.command.rate * (STEP_TIME + 10.0)


def test_faults_in_one_run_each_stop_the_setpoints_or_the_commands_and_are_logged(rig, ros_node):
    log = rig["folder"] / "faults.npz"
    run = run_hardware(rig["scenario"], log, rig["env"], rig["policy"], 120.0)
    try:
        wait_for_rows(log, 4, run)
        # (fault, the evidence in the log, (source, reason) each: what found the fault,
        # then what the arm did about it); each fault is cleared once all of it is there
        zero = ("safety_filter", ("STALE", "NON_FINITE"))  # run-hardware sends zero twists
        hold = ("ros_bridge", "holding")  # the bridge sends no setpoints
        sequence = [
            ("nan_pose", [("robot_status", "stale"), hold, zero]),
            ("inf_wrench", [("wrist_wrench", "non_finite"), zero]),
            ("nan_ball", [("ball_measurement", "non_finite")]),
            ("wrong_wrench_frame", [("ros_bridge", "wrong_frame"), ("wrist_wrench", "stale"),
                                    hold, zero]),
            ("stale_tf", [hold, ("robot_status", "stale"), zero]),
            ("stamps_backwards", [("wrist_wrench", "old_utime"), ("wrist_wrench", "recovered")]),
        ]
        for fault, evidence in sequence:
            before = len(jsonl(log)[1])
            inject(ros_node, fault)
            for source, reason in evidence:
                wait_for_event(log, source, reason, after=before)
            inject(ros_node, "clear")
            rows = len(jsonl(log)[0])
            # recovered: decisions go out again (a row whose command passed, status OK)
            assert wait_for(lambda n=rows: any(
                r["safety_status"][0] == 0 for r in jsonl(log)[0][n:]), 30.0), fault
        # last, since the stamps' return from 5 s ahead is refused until the run ends
        before = len(jsonl(log)[1])
        inject(ros_node, "stamps_jump")
        for reason in ("bad_utime", "reanchored"):
            wait_for_event(log, "wrist_wrench", reason, after=before)
        before = len(jsonl(log)[1])
        inject(ros_node, "silent")
        code, out, err = finish(run, 60)
    finally:
        inject(ros_node, "clear")
        stop(run)
    assert code == EXIT_SILENT, out + err
    _, meta = load_hardware_log(log)
    assert meta["exit"] == "robot_silent"
    assert bridge_events_complete(err, meta["events"])
    stale = {e["source"] for e in meta["events"][before:] if e["reason"] == "stale"}
    # the bridge still reports the silent tracker's samples as dropouts (valid = 0)
    assert stale == {"robot_status", "wrist_wrench"}, stale
    check_setpoints(log.with_suffix(".bag"))


def test_a_killed_bridge_sends_nothing_more_and_the_run_ends_silent(rig, ros_node):
    log = rig["folder"] / "bridge_killed.npz"
    watch = SetpointWatch(ros_node)
    run = run_hardware(rig["scenario"], log, rig["env"], rig["policy"], 60.0)
    try:
        wait_for_rows(log, 4, run)
        assert wait_for(lambda: watch.count() > 10, 30.0)
        pid = int(next(line for line in _stdout_lines(run) if "bridge is ready" in line)
                  .split("pid ")[1].rstrip(")\n"))
        os.kill(pid, signal.SIGKILL)
        killed_at = ros_node.get_time()
        code, out, err = finish(run, 60)
    finally:
        stop(run)
        watch.close()
    assert code == EXIT_SILENT, out + err
    _, meta = load_hardware_log(log)
    assert any(e["reason"] == "bridge_exited" for e in meta["events"]), meta["events"]
    # messages already in flight may land within a few ms; nothing is sent after that
    assert not [t for t in watch.times if t > killed_at + 0.05]
    active = log.with_suffix(".bag.active")
    assert active.is_file() and not log.with_suffix(".bag").exists()
    subprocess.run(["rosbag", "reindex", str(active)], env=rig["env"], check=True,
                   capture_output=True, timeout=120)
    assert check_setpoints(active) > 10


def test_sigint_stops_run_hardware_and_the_bridge_and_the_arm_holds(rig, ros_node):
    log = rig["folder"] / "sigint.npz"
    watch = SetpointWatch(ros_node)
    run = run_hardware(rig["scenario"], log, rig["env"], rig["policy"], 60.0)
    try:
        wait_for_rows(log, 4, run)
        os.kill(run.pid, signal.SIGINT)
        code, out, err = finish(run, 60)
        ended_at = ros_node.get_time()
        count = watch.count()
    finally:
        stop(run)
    assert code == EXIT_INTERRUPTED, out + err
    assert "ros bridge: stopped" in err
    _, meta = load_hardware_log(log)
    assert meta["exit"] == "interrupted"
    assert bridge_events_complete(err, meta["events"])
    check_setpoints(log.with_suffix(".bag"))
    assert not wait_for(lambda: watch.count() > count, 1.0)  # nothing after the exit
    watch.close()
    assert all(t <= ended_at for t in watch.times)


def test_a_controller_that_is_not_running_is_refused_before_anything_is_sent(rig, ros_node):
    watch = SetpointWatch(ros_node)
    inject(ros_node, "controller_stopped")
    try:
        run = run_hardware(rig["scenario"], rig["folder"] / "stopped.npz", rig["env"],
                           rig["policy"], 10.0)
        code, out, err = finish(run, 120)
    finally:
        inject(ros_node, "clear")
    assert code == EXIT_NO_CONTROLLER, out + err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "controller l_cart is stopped" in lines[0], err
    assert watch.count() == 0
    watch.close()


def _stdout_lines(process):
    """The lines run-hardware printed so far (read as they come, up to 'bridge is ready')."""
    for line in process.stdout:
        yield line
        if "bridge is ready" in line:
            return


def test_a_wrench_at_rest_that_disagrees_with_the_plank_is_refused(rig, ros_node):
    """The at-rest check: a topic map expecting 40 N at rest (the plank weighs ~11 N on
    the wrist), or one with the wrench's sign flipped (the load then pulls up), stops the
    run before anything is sent."""
    from drake_phri.station.scenario import load_scenario, save_scenario

    watch = SetpointWatch(ros_node)
    for name, text, expected in (
        ("heavy_plank", "wrench: {rest_force: 40.0, rest_tolerance: 5.0}\n", "40 +- 5 N"),
        ("flipped_sign", "wrench: {sign: -1.0}\n", "11 +- 8 N"),
    ):
        topic_map = rig["folder"] / f"{name}_topics.yaml"
        topic_map.write_text(text)
        scenario = load_scenario(rig["scenario"])
        scenario.transport.topic_map = str(topic_map)
        path = rig["folder"] / f"{name}.yaml"
        save_scenario(scenario, path)
        code, out, err = finish(run_hardware(path, rig["folder"] / f"{name}.npz", rig["env"],
                                             rig["policy"], 10.0), 120)
        assert code == EXIT_AT_REST, out + err
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and "at rest" in lines[0] and expected in lines[0], err
    assert watch.count() == 0
    watch.close()


def bridge_events_complete(stderr: str, events: list[dict]) -> bool:
    """Every event the bridge counted (its closing line on stderr) is in the run log,
    listed or counted in a `folded` record."""
    line = next(x for x in stderr.splitlines() if x.startswith("ros bridge: stopped"))
    counted = ast.literal_eval(line.split("events ", 1)[1].rstrip(")"))
    logged: dict[str, int] = {}
    for e in events:
        if e.get("source") == "ros_bridge" and e["reason"] != "bridge_exited":
            reason, n = (e["kind"], e["count"]) if e["reason"] == "folded" else (e["reason"], 1)
            logged[reason] = logged.get(reason, 0) + n
    assert logged == counted, (logged, counted)
    return True


def test_training_collects_through_the_bridge_and_keeps_it_between_collections(rig, tmp_path):
    """Algorithm 1's collection on a !Ros1Transport scenario (HardwareDataStation): the
    bridge starts with the first collection, serves the next, and stops on close()."""
    from drake_phri.hardware.hardware_collect import HardwareDataStation
    from drake_phri.learning.policy import UCBPolicy
    from drake_phri.station.scenario import load_scenario

    scenario = load_scenario(rig["scenario"])
    saved = dict(os.environ)
    os.environ.update(rig["env"])  # the bridge finds the master as run-hardware's would
    station = HardwareDataStation(scenario, log_dir=tmp_path)
    try:
        policy = UCBPolicy.load(rig["policy"])
        first = station.collect(policy, 6, episode=0)
        bridge = station._bridge
        second = station.collect(policy, 6, episode=1)
        assert station._bridge is bridge and bridge.process.poll() is None
    finally:
        station.close()
        os.environ.clear()
        os.environ.update(saved)
    assert bridge.process.poll() == 0  # stopped in order
    assert len(first) >= 4 and len(second) >= 4
    _, meta = load_hardware_log(station.log_paths[0])
    assert any(e["source"] == "ros_bridge" for e in meta["events"])
