"""The run-hardware decision log: appended and fsync'd per row, readable after a crash."""

import math

import numpy as np
import pytest

from drake_phri.learning.artifacts import ArtifactError
from drake_phri.station.decision_log import DecisionLog, load_hardware_log, log_to_transitions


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
