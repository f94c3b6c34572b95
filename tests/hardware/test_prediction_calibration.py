"""The forward model's calibration from a log: a hand-computed case, Monte Carlo draws
from a known Gaussian, the rows left out, the logs it reads."""

import json

import numpy as np
import pytest

from drake_phri.hardware.prediction_calibration import (
    GAUSSIAN_WITHIN,
    Calibration,
    calibration,
    format_calibration,
    log_calibration,
    monitor_fired_at,
)
from drake_phri.learning.vectors import MODELLED, STATE_NAMES
from drake_phri.systems.safety_filter import SafetyStatus


def test_a_hand_computed_case():
    # 4 rows; x's errors in stds: nan (row 0, no prediction), 0.5, 1.5, 2.5; z's: 1, 2, 3, -1
    mean = np.zeros((4, 7))
    std = np.ones((4, 7))
    std[:, 1] = 0.5
    states = np.zeros((4, 7))
    mean[0, :] = np.nan
    states[:, 0] = [9.0, 0.5, -1.5, 2.5]
    states[:, 1] = [0.5, 1.0, 1.5, -0.5]  # z: errors 1, 2, 3, 1 stds (row 0 left out)
    c = calibration(states, mean, std, entries=[0, 1])
    assert c.entries == ("x", "z")
    np.testing.assert_array_equal(c.n, [3, 3])
    np.testing.assert_array_equal(c.within_1, [1, 1])  # x: 0.5; z: the -1 (|e| <= 1)
    np.testing.assert_array_equal(c.within_2, [2, 2])  # x: 0.5, 1.5; z: 2, 1
    assert c.share(1) == pytest.approx([1 / 3, 1 / 3])
    assert c.overall(2) == pytest.approx(4 / 6)
    # A stop at row 2 leaves rows 2 and 3 out (the command of those periods was not
    # the one predicted from).
    status = np.array([0, 0, SafetyStatus.FORCE_STOP, SafetyStatus.FORCE_STOP])
    stopped = calibration(states, mean, std, status, entries=[0])
    np.testing.assert_array_equal([stopped.n[0], stopped.within_1[0]], [1, 1])


def test_monte_carlo_draws_of_a_known_gaussian_give_its_shares():
    rng = np.random.default_rng(7)
    n = 40_000
    mean = rng.normal(0.0, 3.0, (n, 7))
    std = rng.uniform(0.01, 2.0, (n, 7))
    states = mean + std * rng.standard_normal((n, 7))
    c = calibration(states, mean, std)
    assert c.entries == tuple(STATE_NAMES[i] for i in MODELLED)
    for k in (1, 2):
        p = GAUSSIAN_WITHIN[k]
        tolerance = 4 * np.sqrt(p * (1 - p) / n)  # 4 binomial stds per entry
        assert np.all(np.abs(c.share(k) - p) < tolerance), (k, c.share(k))
        assert abs(c.overall(k) - p) < 4 * np.sqrt(p * (1 - p) / (6 * n))
    # Twice too wide a prediction: more inside (P(|z| <= 2) = 0.954 at 1 "sigma").
    wide = calibration(states, mean, 2 * std)
    assert abs(wide.overall(1) - GAUSSIAN_WITHIN[2]) < 0.005


def test_merge_pools_the_counts_and_the_dict_and_table_carry_them():
    rng = np.random.default_rng(1)
    mean, std = np.zeros((50, 7)), np.ones((50, 7))
    a = calibration(rng.standard_normal((50, 7)), mean, std)
    b = calibration(3 * rng.standard_normal((50, 7)), mean, std)
    both = a.merge(b)
    np.testing.assert_array_equal(both.n, a.n + b.n)
    np.testing.assert_array_equal(both.within_2, a.within_2 + b.within_2)
    d = json.loads(json.dumps(both.as_dict()))
    assert d["overall"]["n"] == 600
    assert d["entries"]["z"]["within_2_sigma"] == pytest.approx(both.share(2)[1])
    table = format_calibration({"a": a, "both": both})
    assert "overall" in table and table.count("\n") == 3
    with pytest.raises(ValueError, match="entries"):
        a.merge(Calibration(("x",), np.ones(1), np.ones(1), np.ones(1)))


def test_it_reads_both_logs_and_the_monitor_s_first_flag():
    mean, std = np.zeros((5, 7)), np.ones((5, 7))
    flag = np.array([[0.0], [0.0], [1.0], [1.0], [1.0]])
    t = np.arange(5) * 0.25
    closed_loop = {"t": t, "s": np.zeros((5, 7)), "predicted_mean": mean,
                   "predicted_std": std, "safety_status": np.zeros((5, 1)),
                   "partner_changed": flag}
    hardware = {"t": t, "states": np.zeros((5, 7)), "predicted_mean": mean,
                "predicted_std": std, "safety_status": np.zeros(5), "partner_changed": flag[:, 0]}
    for log in (closed_loop, hardware):
        assert log_calibration(log).overall(1) == 1.0
        assert monitor_fired_at(log) == 0.5
    assert log_calibration({"t": t, "s": np.zeros((5, 7))}) is None
    assert np.isnan(monitor_fired_at({"t": t}))
