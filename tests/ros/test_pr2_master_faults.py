"""The faults that need a rosmaster of their own: a topic of the wrong type (refused at
start), and the master killed mid-run (the bridge stops the setpoints; SIGTERM then ends
run-hardware and the bridge, and the arm holds)."""

from __future__ import annotations

import json
import os
import signal

import pytest
from pr2_runs import (
    TOPICS,
    bag_messages,
    check_setpoints,
    finish,
    jsonl,
    run_hardware,
    start_fake_pr2,
    trial_scenario_file,
    wait_for_event,
    wait_for_rows,
)
from ros_rig import RosMaster, free_port, ros_env, stop

from drake_phri.hardware.decision_log import load_hardware_log
from drake_phri.hardware.ros.bridge_checks import EXIT_NO_MASTER, EXIT_NO_TOPIC, EXIT_WRONG_TYPE
from drake_phri.hardware.runner import EXIT_TERMINATED


@pytest.fixture
def private(tmp_path):
    master = RosMaster(tmp_path / "ros_home").start()
    env = ros_env(master.uri, tmp_path)
    scenario = trial_scenario_file(tmp_path, 57000 + os.getpid() % 5000)
    try:
        yield master, env, scenario
    finally:
        master.stop()


def test_a_topic_of_the_wrong_type_is_refused_before_anything_is_sent(private, tmp_path):
    master, env, scenario = private
    fake = start_fake_pr2(scenario, env, "wrong_wrench_type")
    try:
        code, out, err = finish(run_hardware(scenario, tmp_path / "t.npz", env, None, 10.0), 120)
    finally:
        stop(fake)
    assert code == EXIT_WRONG_TYPE, out + err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and TOPICS.wrench.topic in lines[0] and "type" in lines[0], err
    assert not (tmp_path / "t.bag").exists() and not (tmp_path / "t.npz").exists()


def test_the_master_killed_mid_run_stops_the_setpoints_then_sigterm_ends_the_run(
    private, tmp_path
):
    master, env, scenario = private
    log = tmp_path / "master.npz"
    fake = start_fake_pr2(scenario, env)
    run = run_hardware(scenario, log, env, None, 60.0)
    try:
        wait_for_rows(log, 4, run)
        master.stop()
        lost = wait_for_event(log, "ros_bridge", "master_lost")
        wait_for_event(log, "ros_bridge", "holding")
        rows = len(jsonl(log)[0])
        wait_for_rows(log, rows + 2, run)  # the run goes on: the status still flows
        os.kill(run.pid, signal.SIGTERM)
        code, out, err = finish(run, 60)
    finally:
        stop(run)
        stop(fake)
    assert code == EXIT_TERMINATED, out + err
    assert "ros bridge: stopped" in err
    _, meta = load_hardware_log(log)
    assert meta["exit"] == "terminated"
    bag = log.with_suffix(".bag")
    check_setpoints(bag)
    after = [t for t, _ in bag_messages(bag, TOPICS.command.topic)
             if t > lost["bridge_time"] + 0.05]
    assert not after, f"{len(after)} setpoints after the master was lost"
    events = [json.loads(m.data) for _, m in bag_messages(bag, "/drake_phri/events")]
    assert any(e["reason"] == "master_lost" for e in events)


def _quick_start(scenario_path, tmp_path, **transport):
    """The scenario with a short start-up bound (each check waits this long)."""
    from drake_phri.station.scenario import load_scenario, save_scenario

    scenario = load_scenario(scenario_path)
    scenario.transport.start_timeout = 2.0
    for key, value in transport.items():
        setattr(scenario.transport, key, value)
    path = tmp_path / "quick.yaml"
    save_scenario(scenario, path)
    return path


def test_no_master_and_missing_topics_are_refused_each_with_its_exit_code(private, tmp_path):
    master, env, scenario = private
    quick = _quick_start(scenario, tmp_path)
    # a master with nothing on it: the F/T driver's topic is not there
    code, out, err = finish(run_hardware(quick, tmp_path / "a.npz", env, None, 5.0), 120)
    assert code == EXIT_NO_TOPIC, out + err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and TOPICS.wrench.topic in lines[0], err
    # no master at all (the transport's master_uri overrides the environment)
    nobody = f"http://127.0.0.1:{free_port()}/"
    quick = _quick_start(scenario, tmp_path, master_uri=nobody)
    code, out, err = finish(run_hardware(quick, tmp_path / "b.npz", env, None, 5.0), 120)
    assert code == EXIT_NO_MASTER, out + err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and nobody in lines[0], err
