"""HardwareDataStation: Algorithm 1's collection step over real udpm LCM."""

import numpy as np
import pytest
from hardware_rig import ScriptedRobot, scenario_file

from drake_phri.hardware.decision_log import load_hardware_log
from drake_phri.hardware.hardware_collect import (
    HardwareDataStation,
    RobotUnavailableError,
    off_period,
)
from drake_phri.learning.policy import ExplorationPolicy
from drake_phri.learning.station import Station


def test_collect_returns_the_logged_transitions_of_the_policy_on_the_robot(tmp_path):
    scenario, _ = scenario_file(tmp_path, 4)
    robot = ScriptedRobot(scenario)
    robot.start()
    station = HardwareDataStation(scenario, log_dir=tmp_path)
    assert isinstance(station, Station)
    try:
        data = station.collect(ExplorationPolicy(seed=11), 8, seed=5, episode=2)
    finally:
        robot.stop()
    # 8 transitions, less those whose wall-clock period was off by more than 20 % (none
    # on a quiet machine; the count does not depend on how loaded this one is).
    arrays, meta = load_hardware_log(station.log_paths[-1])
    summary = station.summaries[-1]
    assert summary.episode == 2 and summary.decisions == len(arrays["t"]) >= 9
    off = off_period(arrays, scenario.control_period)[1:]  # 0 -> 1: no state at t = 0
    assert len(arrays["t"]) == 10 and summary.off_period == int(off.sum())
    assert len(data) == summary.transitions == 8 - summary.off_period
    assert np.all(np.diff(arrays["wall_time"]) > 0)
    assert np.all(data.episode == 2)
    np.testing.assert_array_equal(data.states, arrays["states"][1:9][~off])
    # The robot's pose in the states is what the scripted robot reported (float32).
    assert np.all(np.abs(data.states[:, :3] - [0.6, 0.9, 0.0]) < 0.5)
    # The actions are the policy's decisions for those states, replayed offline over
    # every state it decided on (collect reset the policy with seed 5; the policy keeps a
    # count, so the replay sees the dropped ones too), and they were sent unchanged.
    offline = ExplorationPolicy(seed=0)
    offline.reset(5)
    expected = np.array([offline.decide(s).action for s in arrays["states"][1:9]])
    np.testing.assert_allclose(data.actions, expected[~off], atol=1e-12)
    assert meta["episode"] == 2 and meta["exit"] == "done"
    assert np.all(np.isnan(arrays["states"][0]))  # t = 0: before the first status


def test_collect_without_a_robot_raises_a_clear_error(tmp_path):
    scenario, _ = scenario_file(tmp_path, 5, first_status_timeout=0.3)
    station = HardwareDataStation(scenario, log_dir=tmp_path)
    with pytest.raises(RobotUnavailableError, match="no valid robot status"):
        station.collect(ExplorationPolicy(seed=1), 4)
