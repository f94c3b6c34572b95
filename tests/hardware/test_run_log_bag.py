"""A run log as a ROS bag and back (run_log_bag.py, `drake-phri log-to-bag`), and
`drake-phri train --data` on run logs, .npz or .bag (train_data.py).

The run log is a real short run: HardwareDataStation's collection (run-hardware's loop)
against a scripted robot on udpm LCM; the bags are real rosbag files.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from hardware_rig import REPO, ScriptedRobot, scenario_file

from drake_phri.hardware.ros.rosenv import ros_available

if not ros_available():
    pytest.skip("ROS 1 (rosbag) is not installed: run `make test`", allow_module_level=True)

import rosbag  # noqa: E402 (importable once ros_available appended ROS's folders)
from geometry_msgs.msg import PoseStamped  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from drake_phri.experiments import train  # noqa: E402
from drake_phri.experiments.train_data import RunLogDataError, load_logged_data  # noqa: E402
from drake_phri.hardware import log_to_bag  # noqa: E402
from drake_phri.hardware.decision_log import load_hardware_log  # noqa: E402
from drake_phri.hardware.hardware_collect import (  # noqa: E402
    HardwareDataStation,
    log_to_transitions,
)
from drake_phri.hardware.ros.bag_recorder import BagRecorder, topic_counts  # noqa: E402
from drake_phri.hardware.run_log_bag import (  # noqa: E402
    EVENTS_TOPIC,
    META_TOPIC,
    ROW_TOPICS,
    RunLogBagError,
    load_run_log_bag,
    write_run_log_bag,
)
from drake_phri.learning import artifacts  # noqa: E402
from drake_phri.learning.data import Transitions  # noqa: E402
from drake_phri.learning.policy import ExplorationPolicy  # noqa: E402

PERIOD = 0.25  # s, the control period of diagrams/hardware_pr2.yaml and the sim scenarios
SMALL = """
samples_per_iteration: 24
episodes: 3
horizon: 3
forward_model: {n_restarts: 0, max_fit_points: 80}
q: {n_restarts: 0, budget: 80}
collection: {goal_interval: 4.0}
"""


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    """A real run log (.npz) of 8 collected transitions."""
    tmp = tmp_path_factory.mktemp("run")
    scenario, _ = scenario_file(tmp, 11)
    assert scenario.control_period == PERIOD
    robot = ScriptedRobot(scenario)
    robot.start()
    try:
        station = HardwareDataStation(scenario, log_dir=tmp)
        station.collect(ExplorationPolicy(seed=3), 8, seed=4)
    finally:
        robot.stop()
    return station.log_paths[-1]


def _messages(path) -> dict[str, list]:
    out: dict[str, list] = {}
    with rosbag.Bag(str(path)) as bag:
        for topic, msg, t in bag.read_messages():
            out.setdefault(topic, []).append((t.to_nsec(), msg))
    return out


def _same_log(a, b) -> None:
    (arrays_a, meta_a), (arrays_b, meta_b) = a, b
    assert set(arrays_a) == set(arrays_b)
    for name in arrays_a:
        assert arrays_a[name].shape == arrays_b[name].shape, name
        np.testing.assert_array_equal(arrays_a[name], arrays_b[name], err_msg=name)
    assert meta_a == meta_b


def _same_transitions(a: Transitions, b: Transitions) -> None:
    assert len(a) == len(b)
    for name in ("states", "actions", "next_states", "episode"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_the_bag_holds_every_row_and_event_at_its_wall_clock_time(run_log, tmp_path):
    arrays, meta = load_hardware_log(run_log)
    rows, events = len(arrays["t"]), meta["events"]
    assert rows == 10 and events  # the SafetyFilter's STALE -> OK at the start
    bag = write_run_log_bag(run_log, tmp_path / "run.bag")
    found = _messages(bag)
    counts = {META_TOPIC: 1, EVENTS_TOPIC: len(events), **{t: rows for t in ROW_TOPICS}}
    assert topic_counts(str(bag)) == counts
    unix = meta["wall_start"] + arrays["wall_time"]
    for topic, (names, labels) in ROW_TOPICS.items():
        stamps = np.array([t for t, _ in found[topic]]) * 1e-9
        np.testing.assert_allclose(stamps, unix, rtol=0, atol=1e-6, err_msg=topic)
        for k, (_, msg) in enumerate(found[topic]):  # what a plot of data[i] shows
            assert msg.layout.dim[0].label == ",".join(labels)
            want = np.concatenate([np.ravel(arrays[n][k]) for n in names])
            np.testing.assert_array_equal(msg.data, want)
    assert [json.loads(m.data) for _, m in found[EVENTS_TOPIC]] == events
    event_stamps = np.array([t for t, _ in found[EVENTS_TOPIC]]) * 1e-9
    wall = meta["wall_start"] + np.array([e["wall_time"] for e in events])
    np.testing.assert_allclose(event_stamps, wall, rtol=0, atol=1e-6)
    (t, msg), = found[META_TOPIC]  # fmt: skip
    header = json.loads(msg.data)
    assert header["rows"] == rows and header["meta"]["seed"] == 4
    assert abs(t * 1e-9 - meta["wall_start"]) < 1e-6
    assert not list(tmp_path.glob(".*.tmp"))


def test_the_bag_gives_back_the_log_and_its_transitions(run_log, tmp_path):
    bag = write_run_log_bag(run_log, tmp_path / "run.bag")
    from_npz, from_bag = load_hardware_log(run_log), load_run_log_bag(bag)
    _same_log(from_npz, from_bag)
    for period in (None, PERIOD):
        a = log_to_transitions(from_npz[0], episode=2, control_period=period)
        b = log_to_transitions(from_bag[0], episode=2, control_period=period)
        _same_transitions(a, b)
    assert len(a) >= 6  # 8, less any whose wall-clock period was off on a loaded machine
    # A crashed run's .jsonl (no .npz) converts too, with its `crashed` mark.
    crashed = tmp_path / "crashed.npz"
    shutil.copyfile(run_log.with_name(run_log.name + ".jsonl"), f"{crashed}.jsonl")
    bag = write_run_log_bag(crashed, tmp_path / "crashed.bag")
    _same_log(load_hardware_log(crashed), load_run_log_bag(bag))
    assert load_run_log_bag(bag)[1]["crashed"] is True


def _bridge_bag(path):
    """A bag as the bridge records one (BagRecorder): setpoints and a string topic."""
    recorder = BagRecorder(str(path))
    for k in range(5):
        pose = PoseStamped()
        pose.header.seq, pose.pose.position.x = k, 0.1 * k
        recorder.write("/r_cart/command_pose", pose, 1.7e9 + k)
        recorder.write("/drake_phri/bridge/events", String(data=f"e{k}"), 1.7e9 + k + 0.5)
    return recorder.close()


def test_append_adds_the_run_log_and_keeps_the_bridge_topics(run_log, tmp_path):
    bag = tmp_path / "ros_run.bag"
    _bridge_bag(bag)
    before = _messages(bag)
    assert write_run_log_bag(run_log, bag, append=True) == bag
    after = _messages(bag)
    for topic, entries in before.items():  # kept: same stamps, same messages
        assert [(t, m.pose.position.x if "pose" in topic else m.data) for t, m in entries] == [
            (t, m.pose.position.x if "pose" in topic else m.data) for t, m in after[topic]
        ]
    assert set(after) == set(before) | {META_TOPIC, EVENTS_TOPIC, *ROW_TOPICS}
    _same_log(load_hardware_log(run_log), load_run_log_bag(bag))
    sha = _sha(bag)
    with pytest.raises(RunLogBagError, match=f"{bag}: already holds {META_TOPIC}"):
        write_run_log_bag(run_log, bag, append=True)
    assert _sha(bag) == sha and not list(tmp_path.glob(".*.tmp"))
    with pytest.raises(RunLogBagError, match="no bag to append to"):
        write_run_log_bag(run_log, tmp_path / "none.bag", append=True)


def test_a_bag_without_the_run_log_is_one_clear_error(run_log, tmp_path):
    bridge = _bridge_bag(tmp_path / "bridge.bag")
    with pytest.raises(RunLogBagError, match=f"{bridge}: no topic {META_TOPIC}"):
        load_run_log_bag(bridge)
    full = write_run_log_bag(run_log, tmp_path / "full.bag")
    cut = tmp_path / "cut.bag"
    with rosbag.Bag(str(full)) as src, rosbag.Bag(str(cut), "w") as dst:
        for topic, msg, t in src.read_messages():
            if topic != "/drake_phri/state":
                dst.write(topic, msg, t)
    with pytest.raises(RunLogBagError, match=f"{cut}: topic /drake_phri/state: missing"):
        load_run_log_bag(cut)
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"not a bag at all\n" * 10)
    with pytest.raises(RunLogBagError, match=f"{garbage}: not a readable ROS bag"):
        load_run_log_bag(garbage)
    active = tmp_path / "killed.bag.active"
    recorder = BagRecorder(str(tmp_path / "killed.bag"), flush_interval=0.0)
    recorder.write("/x", String(data="x"), 1.7e9)  # flushed: as a killed recording leaves it
    with pytest.raises(RunLogBagError, match=f"{active}: the bag is unindexed.*rosbag reindex"):
        load_run_log_bag(active)
    recorder.close()


def _run(module, argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    module.add_arguments(parser)
    return module.main(parser.parse_args(argv))


def test_log_to_bag_writes_the_bag_and_refuses_bad_paths_with_one_line(run_log, tmp_path, capsys):
    bag = tmp_path / "out" / "run.bag"
    done = subprocess.run(
        [sys.executable, "-m", "drake_phri.hardware.log_to_bag", "--log", str(run_log),
         "--bag", str(bag)],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"log-to-bag: {bag}: ") and "/drake_phri/state 10" in done.stdout
    _same_log(load_hardware_log(run_log), load_run_log_bag(bag))
    cases = [
        (["--log", str(tmp_path / "none.npz"), "--bag", str(tmp_path / "a.bag")], "no such run"),
        (["--log", str(run_log), "--bag", str(bag)], "exists; --append adds to it"),
        (["--log", str(run_log), "--bag", str(tmp_path / "b.bag"), "--append"], "no bag to"),
        (["--log", str(bag), "--bag", str(tmp_path / "c.bag")], "unreadable or corrupted"),
        (["--log", str(run_log), "--bag", str(tmp_path)], "is a folder"),
    ]
    capsys.readouterr()
    for argv, why in cases:
        assert _run(log_to_bag, argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and why in err and err.startswith("drake-phri log-to-bag:")
    assert _run(log_to_bag, ["--log", str(run_log), "--bag", str(bag), "--force"]) == 0
    assert not (tmp_path / "a.bag").exists() and not (tmp_path / "c.bag").exists()


def test_train_data_from_a_bag_is_the_data_from_its_npz(run_log, tmp_path):
    bag = write_run_log_bag(run_log, tmp_path / "run.bag")
    from_npz, from_bag = load_logged_data([run_log], PERIOD), load_logged_data([bag], PERIOD)
    _same_transitions(from_npz.transitions, from_bag.transitions)
    arrays, _ = load_hardware_log(run_log)
    _same_transitions(from_npz.transitions, log_to_transitions(arrays, 0, PERIOD))
    assert from_npz.fingerprint() == from_bag.fingerprint()
    assert from_bag.records[0]["path"] == str(bag.resolve())
    assert from_bag.records[0]["rows"] == 10
    both = load_logged_data([run_log, bag], PERIOD)
    assert len(both.transitions) == 2 * len(from_npz.transitions)
    # Every path is checked before any is read (a missing one before an unreadable
    # one); each error names its path.
    (tmp_path / "garbage.bag").write_bytes(b"\0" * 64)
    with pytest.raises(RunLogDataError, match=f"--data {tmp_path / 'none.bag'}: no such"):
        load_logged_data([tmp_path / "garbage.bag", tmp_path / "none.bag"], PERIOD)
    with pytest.raises(RunLogDataError, match="garbage.bag: .*not a readable ROS bag"):
        load_logged_data([run_log, tmp_path / "garbage.bag"], PERIOD)
    with pytest.raises(RunLogDataError, match="no topic /drake_phri/meta"):
        load_logged_data([_bridge_bag(tmp_path / "bridge.bag")], PERIOD)
    arrays, meta = load_hardware_log(run_log)
    other = tmp_path / "other_period.npz"
    artifacts.save_npz(other, "hardware_log", arrays, {**meta, "control_period": 0.1})
    with pytest.raises(RunLogDataError, match=r"recorded with control_period 0.1 s, .* 0.25 s"):
        load_logged_data([other], PERIOD)


def _train(tmp_path, out, *extra: str) -> int:
    config = tmp_path / "small.yaml"
    config.write_text(SMALL)
    argv = ["--scenario", str(REPO / "diagrams" / "sim_equal_partner.yaml"), "--config",
            str(config), "--out", str(out), "--no-progress", *extra]  # fmt: skip
    return _run(train, argv)


def test_train_starts_from_the_run_logs_and_resumes_without_adding_them_again(
    run_log, tmp_path, capsys
):
    bag = write_run_log_bag(run_log, tmp_path / "run.bag")
    out = tmp_path / "run"
    assert _train(tmp_path, out, "--iterations", "1", "--data", str(bag)) == 0
    expected = load_logged_data([run_log], PERIOD)
    _same_transitions(Transitions.load(out / "iter_000" / "collected.npz"), expected.transitions)
    meta = artifacts.load_json(out / "metadata.json", train.META_KIND)
    assert meta["data"] == load_logged_data([bag], PERIOD).records
    assert meta["curve"][0]["collected"] == len(expected.transitions)
    # Resumed with the .npz of the same run (the same transitions): iteration 1 collects
    # on the station; the logs are not added again.
    assert _train(tmp_path, out, "--iterations", "2", "--resume", "--data", str(run_log)) == 0
    meta = artifacts.load_json(out / "metadata.json", train.META_KIND)
    assert meta["iterations_done"] == 2 and len(meta["data"]) == 1
    assert meta["curve"][1]["collected"] == 24
    assert meta["curve"][1]["total_data"] == 24 + len(expected.transitions)
    _same_transitions(Transitions.load(out / "iter_000" / "collected.npz"), expected.transitions)
    capsys.readouterr()
    # Other data on resume, and a log of another control period: one line, exit 2.
    assert _train(tmp_path, out, "--iterations", "3", "--resume", "--data", str(run_log),
                  str(bag)) == 2  # fmt: skip
    assert "made with other --data" in capsys.readouterr().err
    arrays, log_meta = load_hardware_log(run_log)
    other = tmp_path / "other_period.npz"
    artifacts.save_npz(other, "hardware_log", arrays, {**log_meta, "control_period": 0.5})
    assert _train(tmp_path, tmp_path / "new", "--iterations", "1", "--data", str(other)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "control_period 0.5 s" in err
    assert not (tmp_path / "new").exists()
