"""The run-hardware decision log: written by its own thread (a full queue counted),
events folded per kind, readable after a crash; run-hardware's loop (LoopRig, memq,
stepped by hand) logs every rejected message and SafetyFilter change."""

import json
import logging
import math

import numpy as np
import pytest
from hardware_rig import LoopRig

from drake_phri.hardware import lcm_messages as m
from drake_phri.hardware.decision_log import DecisionLog, _rows_to_arrays, load_hardware_log
from drake_phri.hardware.event_folder import EVENTS_PER_WINDOW, EventFolder
from drake_phri.hardware.hardware_collect import log_to_transitions, off_period
from drake_phri.hardware.hardware_loop import _collect_last_events
from drake_phri.hardware.status_receiver import LOG_PER_WINDOW
from drake_phri.learning.artifacts import ArtifactError


def _row(k):
    return {
        "t": 0.25 * k,
        "wall_time": 100.0 + 0.25 * k,
        "state": [0.8, 0.9, 0.01 * k, 0.1 - 0.01 * k, 0.6, 0.0, 7.5],
        "action": [0.0, 0.01 * k, -0.02 * k],
        "command": [0.0, 0.01 * k, -0.02 * k],
        "safety_status": [0.0],
        "status_age": [math.inf if k == 0 else 0.004],
    }


def test_log_round_trip_through_npz(tmp_path):
    log = DecisionLog(tmp_path / "hw.npz", {"scenario": "x"})
    for k in range(5):
        log.add_row(_row(k))
    log.add_event({"t": 0.3, "source": "robot_status", "reason": "stale", "age": math.nan})
    log.close(exit="done")
    arrays, meta = load_hardware_log(tmp_path / "hw.npz")
    np.testing.assert_array_equal(arrays["t"], [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_array_equal(arrays["states"][3], _row(3)["state"])
    np.testing.assert_array_equal(arrays["commands"][4], _row(4)["command"])
    assert arrays["status_age"][0] == math.inf
    assert meta["exit"] == "done" and meta["scenario"] == "x"
    assert meta["events"][0]["reason"] == "stale"
    data = log_to_transitions(arrays, episode=1)
    assert len(data) == 4
    np.testing.assert_array_equal(data.next_states[0], _row(1)["state"])
    np.testing.assert_array_equal(data.actions[2], _row(2)["command"])


def test_a_crashed_run_leaves_every_row_but_the_one_being_written(tmp_path):
    log = DecisionLog(tmp_path / "hw.npz")
    for k in range(4):
        log.add_row(_row(k))
    log.flush()  # the writer thread wrote them
    # The process dies: no close(); the last line is cut in the middle.
    with open(log.jsonl_path, "a", encoding="utf-8") as f:
        f.write('{"row": {"t": 1.0, "state": [0.8, ')
    arrays, meta = load_hardware_log(tmp_path / "hw.npz")
    assert not (tmp_path / "hw.npz").exists()
    assert meta["crashed"] is True
    np.testing.assert_array_equal(arrays["t"], [0.0, 0.25, 0.5, 0.75])
    np.testing.assert_array_equal(arrays["actions"][3], _row(3)["action"])


def test_a_missing_or_edited_log_is_an_error(tmp_path):
    with pytest.raises(ArtifactError, match="no hardware log"):
        load_hardware_log(tmp_path / "none.npz")
    log = DecisionLog(tmp_path / "hw.npz")
    log.add_row(_row(1))
    log.close()
    with np.load(tmp_path / "hw.npz") as z:
        entries = {name: z[name] for name in z.files}
    entries["actions"] = entries["actions"] * 2.0
    np.savez(tmp_path / "hw.npz", **entries)
    with pytest.raises(ArtifactError, match="checksum"):
        load_hardware_log(tmp_path / "hw.npz")


def test_a_full_queue_never_blocks_the_caller_and_is_counted(tmp_path):
    log = DecisionLog(tmp_path / "hw.npz", queue_size=3)
    with log.paused():  # the disk stalls: the writer takes nothing
        for k in range(10):
            log.add_row(_row(k))  # returns at once (a blocking put would hang here)
        log.add_event({"t": 2.5, "source": "robot_status", "reason": "truncated"})
        assert log.dropped == {"row": 7, "event": 1}
    log.close(exit="done")
    arrays, meta = load_hardware_log(tmp_path / "hw.npz")
    # The .npz has every record (from memory) and says what the .jsonl lost.
    np.testing.assert_array_equal(arrays["t"], [0.25 * k for k in range(10)])
    assert meta["events"][0]["reason"] == "truncated"
    assert meta["log_dropped"] == {"row": 7, "event": 1}
    lines = [json.loads(line) for line in log.jsonl_path.read_text().splitlines()]
    assert sum("row" in line for line in lines) == 3
    assert {"dropped": {"row": 7, "event": 1}} in lines
    assert "end" in lines[-1]


def test_the_writer_thread_writes_every_record_and_the_wall_time(tmp_path):
    log = DecisionLog(tmp_path / "hw.npz")
    for k in range(200):
        log.add_row(_row(k))
        log.add_event({"t": 0.25 * k, "source": "robot_status", "reason": "out_of_range"})
    log.flush()
    lines = log.jsonl_path.read_text().splitlines()
    assert len(lines) == 1 + 400 and log.dropped == {"row": 0, "event": 0}
    log.close(exit="done")
    arrays, meta = load_hardware_log(tmp_path / "hw.npz")
    np.testing.assert_array_equal(arrays["wall_time"], [100.0 + 0.25 * k for k in range(200)])
    assert "log_dropped" not in meta and meta["wall_start"] > 1.6e9  # Unix time, s


def test_the_folder_lists_the_first_of_each_kind_per_window_and_counts_the_rest():
    folder = EventFolder(per_window=10, window=1.0)
    written = []
    for k in range(5000):  # 5,000 in 1 s of one kind, then a second kind
        t = 0.5 + k / 5000
        written += folder.add({"t": t, "source": "robot_status", "reason": "out_of_range"})
        written += folder.due(t)
    assert len(written) == 10  # the window [0.5, 1.5) s is not over yet
    written += folder.due(1.6)
    written += folder.add({"t": 1.6, "source": "wrist_wrench", "reason": "truncated"})
    written += folder.add_count("robot_status", "unread", 7, 1.7)
    assert len(written) == 10 + 1 + 1  # listed, out_of_range folded (window over), truncated
    folded = written[10]
    assert folded["reason"] == "folded" and folded["kind"] == "out_of_range"
    assert folded["count"] == 4990 and folded["t_first"] == 0.5 + 10 / 5000
    written += folder.flush()
    assert written[-1]["kind"] == "unread" and written[-1]["count"] == 7
    for kind in ("out_of_range", "truncated", "unread"):
        total = sum(
            e.get("count", 1) if e["reason"] == "folded" else 1
            for e in written
            if kind in (e["reason"], e.get("kind"))
        )
        assert total == {"out_of_range": 5000, "truncated": 1, "unread": 7}[kind]


def test_transitions_whose_wall_clock_period_is_off_by_more_than_20_percent_are_dropped():
    rows = [_row(k) for k in range(6)]
    rows[3]["wall_time"] += 0.06  # period 2 -> 3 is 0.31 s (+24 %), 3 -> 4 is 0.19 s (-24 %)
    rows[5]["wall_time"] += 0.04  # period 4 -> 5 is 0.29 s (+16 %): kept
    arrays = _rows_to_arrays(rows)
    np.testing.assert_array_equal(off_period(arrays, 0.25), [False, False, True, True, False])
    data = log_to_transitions(arrays, control_period=0.25)
    assert len(data) == 3
    np.testing.assert_array_equal(data.states[:, 2], [0.0, 0.01, 0.04])
    assert len(log_to_transitions(arrays)) == 5  # without a period: every transition


def _accounted(events, source, reason):
    """Messages of a kind in a log's events: listed ones plus the folded counts."""
    return sum(
        e.get("count", 1)
        for e in events
        if e["source"] == source and (e["reason"] == reason or e.get("kind") == reason)
    )


def _flood(rig, n, seconds, status=(0.8, 7.0, 0.0)):
    """n out-of-range statuses with distinct utimes, one per step, over `seconds` of
    controller time, and a good status and wrench every 60th step in between."""
    ch = rig.scenario.lcm
    steps = n + n // 59 + 1
    bad = 0
    for k in range(steps):
        if k % 60 == 0 or bad == n:
            rig.good()
        else:
            rig.utime += 1
            rig.publish(ch.status_channel, m.encode_robot_status(rig.utime, status))
            bad += 1
        rig.step(seconds / steps)
    return bad


def test_a_flood_of_5000_bad_statuses_in_1_s_is_all_counted_in_a_bounded_log(tmp_path, caplog):
    """Issue 12 items 1 and 7: today 100 events per control period were kept and the
    rest lost without a trace, and each event was an fsync on the control thread."""
    rig = LoopRig(tmp_path / "hw.npz")
    rig.run_normally(0.5)
    records_before = len(rig.log.events)
    with caplog.at_level(logging.WARNING, logger="drake_phri.hardware"):
        assert _flood(rig, 5000, 1.0) == 5000
        rig.step(1.0 / rig.scenario.lcm.command_rate)  # one more receiver update
        receiver = rig.receiver_state()
    # The receiver drained every queued message (about 25 per update), none unread.
    assert receiver.counts[("robot_status", "out_of_range")] == 5000
    assert ("robot_status", "unread") not in receiver.counts
    # Bounded work: the flood became a few records and log lines, not 5,000.
    flood_records = len(rig.log.events) - records_before
    assert flood_records <= 4 * (EVENTS_PER_WINDOW + 1) + 10, flood_records
    lines = [r for r in caplog.records if r.name == "drake_phri.hardware"]
    assert len(lines) <= 4 * (LOG_PER_WINDOW + 1), len(lines)
    rig.run_normally(0.5)
    _collect_last_events(rig.loop, rig.collector, rig.context)
    rig.log.close(exit="done")
    _, meta = load_hardware_log(tmp_path / "hw.npz")
    # Every rejected message is in the log: listed, or counted in a folded record.
    assert _accounted(meta["events"], "robot_status", "out_of_range") == 5000
    folded = [e for e in meta["events"] if e["reason"] == "folded"]
    assert folded and all(e["count"] > 0 and e["t_first"] <= e["t_last"] for e in folded)
    # The command stream kept its rate and resumed moving after the flood.
    utimes, twists = rig.command_arrays()
    assert set(np.diff(utimes)) == {int(1e6 / rig.scenario.lcm.command_rate)}
    assert np.any(twists[-10:] != 0.0, axis=1).all()


def test_every_safety_filter_change_that_was_sent_reaches_the_log(tmp_path):
    """Issue 12 item 3: changes were seen at decision rows only (about 22 of 25 lost)."""
    rig = LoopRig(tmp_path / "hw.npz")
    ch = rig.scenario.lcm
    rig.run_normally(0.5)
    for k in range(100):  # 2 s: a bad status every 20 ms between good ones
        rig.good()
        rig.step(0.01)
        if k % 2:
            rig.utime += 1
            rig.publish(ch.status_channel, m.encode_robot_status(rig.utime, [0.8, 7.0, 0.0]))
        rig.step(0.01)
    rig.run_normally(0.3)
    _collect_last_events(rig.loop, rig.collector, rig.context)
    rig.log.close(exit="done")
    _, meta = load_hardware_log(tmp_path / "hw.npz")
    # The witness: the commands sent, non-zero exactly while the filter says OK.
    _, twists = rig.command_arrays()
    moving = np.any(twists != 0.0, axis=1)
    starts = np.flatnonzero(np.diff(moving.astype(int)) == 1)
    stops = np.flatnonzero(np.diff(moving.astype(int)) == -1)
    assert len(stops) >= 40  # the filter really flipped that often
    assert _accounted(meta["events"], "safety_filter", "OK") == len(starts)
    # + the first: the run starts STALE (no status yet) before anything moves
    assert _accounted(meta["events"], "safety_filter", "STALE") == len(stops) + 1


def test_the_close_path_collects_the_receivers_last_events(tmp_path):
    """Issue 12 item 2: what the receiver saw after the last collection was lost."""
    rig = LoopRig(tmp_path / "hw.npz")
    ch = rig.scenario.lcm
    rig.run_normally(0.5)
    t_tick = rig.t  # a LogTap tick (every command period, from t = 0)
    rig.publish(ch.status_channel, m.encode_robot_status(rig.utime + 1, [0.8, 0.9, 9.0]))
    rig.step(0.001)  # the message is in the receiver's queue
    rig.step(0.002)  # the receiver's update at t_tick + 2.5 ms rejected it; no tick since
    assert rig.receiver_state().events[-1].reason == "out_of_range"
    assert rig.t < t_tick + 1.0 / ch.command_rate
    assert not [e for e in rig.log.events if e["reason"] == "out_of_range"]
    _collect_last_events(rig.loop, rig.collector, rig.context)  # what run_on_robot does
    rig.log.close(exit="done")
    _, meta = load_hardware_log(tmp_path / "hw.npz")
    last = meta["events"][-2:]
    assert [(e["source"], e["reason"]) for e in last] == [
        ("robot_status", "out_of_range"),
        ("safety_filter", "STALE"),
    ], last


def test_the_receiver_drains_every_queued_message_in_one_update(tmp_path):
    """Issue 12 item 7: with one message per channel per step (LcmSubscriberSystem),
    a flood overwrote the robot's good statuses and the run went 'stale'."""
    rig = LoopRig(tmp_path / "hw.npz")
    ch = rig.scenario.lcm
    rig.run_normally(0.5)
    for _ in range(40):  # back to back, within one receiver period: 40 bad, then a good
        rig.utime += 1
        rig.publish(ch.status_channel, m.encode_robot_status(rig.utime, [0.8, 7.0, 0.0]))
    rig.good()
    rig.step(1.0 / ch.command_rate)  # exactly one receiver update
    receiver = rig.receiver_state()
    assert receiver.counts[("robot_status", "out_of_range")] == 40
    assert receiver.events[-1].reason == "recovered"  # the good one was read too
    assert (
        rig.loop.station.GetOutputPort("status_age").Eval(
            rig.loop.station.GetMyContextFromRoot(rig.context)
        )[0]
        < ch.status_timeout
    )


def test_a_jsonl_that_cannot_be_written_stops_the_jsonl_not_the_run(tmp_path):
    log = DecisionLog(tmp_path / "hw.npz")
    log.add_row(_row(0))
    log.flush()
    with log.paused():
        log._file.close()  # the .jsonl's file fails under the writer (as a full disk would)
        log.add_row(_row(1))
    log.flush()  # returns: the writer is alive and has handled every record
    assert log.write_error
    log.close(exit="done")
    arrays, meta = load_hardware_log(tmp_path / "hw.npz")
    np.testing.assert_array_equal(arrays["t"], [0.0, 0.25])  # the .npz has both rows
    assert meta["log_write_error"] == log.write_error
