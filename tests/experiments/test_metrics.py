"""Step-response metrics against closed-form second-order responses."""

import numpy as np
import pytest

from drake_phri.experiments.metrics import (
    mean_force,
    overshoot,
    settling_time,
    settling_time_abs,
    steady_state_error,
    step_metrics,
    trial_return,
    true_states,
)
from drake_phri.learning.costs import QuadraticCost


def second_order(t, zeta, wn, d0, d1):
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), from d0 to d1."""
    wd = wn * np.sqrt(1 - zeta**2)
    phi = np.arccos(zeta)
    y = 1 - np.exp(-zeta * wn * t) * np.sin(wd * t + phi) / np.sqrt(1 - zeta**2)
    return d0 + (d1 - d0) * y


@pytest.mark.parametrize("zeta", [0.3, 0.5, 0.7])
@pytest.mark.parametrize("direction", [1, -1])
def test_overshoot_matches_the_closed_form(zeta, direction):
    t = np.linspace(0, 30, 30001)
    d0, d1 = 0.5 - 0.2 * direction, 0.5 + 0.2 * direction
    d = second_order(t, zeta, 2.0, d0, d1)
    expected = 100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2))
    assert overshoot(t, d, d1, 0.0, d0) == pytest.approx(expected, rel=1e-3)


def test_settling_time_matches_a_brute_force_search():
    t = np.linspace(0, 30, 3001)
    d = second_order(t, 0.4, 1.5, 0.3, 0.7)
    band = 0.05 * 0.4
    outside = np.abs(d - 0.7) > band
    last_out = t[np.flatnonzero(outside)[-1]]
    ts = settling_time(t, d, 0.7, 0.0, 0.3)
    assert ts == pytest.approx(last_out + 0.01, abs=1e-9)  # the first sample after it
    # roughly the classic 4 / (zeta wn) estimate of the 2 % band (5 % here: ~3 / (zeta wn))
    assert 0.5 * 3 / 0.6 < ts < 2 * 4 / 0.6


def test_step_time_shift_and_not_settled():
    t = np.linspace(0, 20, 2001)
    d = np.where(t < 5, 0.3, second_order(np.clip(t - 5, 0, None), 0.5, 2.0, 0.3, 0.7))
    ts = settling_time(t, d, 0.7, 5.0, 0.3)
    ts_ref = settling_time(t[t >= 5] - 5, d[t >= 5], 0.7, 0.0, 0.3)
    assert ts == pytest.approx(ts_ref, abs=1e-9)
    away = d.copy()
    away[-1] = 0.5  # outside the band at the end: not settled
    assert np.isnan(settling_time(t, away, 0.7, 5.0, 0.3))
    assert np.isnan(settling_time_abs(t, away, 0.7, 5.0, 0.05))


def test_steady_state_error_return_and_force():
    t = np.linspace(0, 10, 101)
    d = 0.7 + 0.02 * np.sin(7 * t)
    sse = steady_state_error(t, d, 0.7, tail=3.0)
    tail = t >= 7.0
    assert sse == pytest.approx(np.mean(np.abs(0.02 * np.sin(7 * t[tail]))))
    s = np.zeros((4, 7))
    s[:, 3] = [0.1, -0.2, 0.0, 0.3]
    s[:, 5] = [1.0, 0.0, 0.0, 0.0]
    c = QuadraticCost((1.0, 0.2, 0.0))
    assert trial_return(s, c) == pytest.approx(0.01 + 0.2 + 0.04 + 0.0 + 0.09)
    assert trial_return(s, c, gamma=0.5) == pytest.approx(0.21 + 0.5 * 0.04 + 0.125 * 0.09)
    w = np.zeros((2, 6))
    w[0, 3:] = [3.0, 4.0, 0.0]
    w[1, 3:] = [0.0, 0.0, 2.0]
    assert mean_force(w) == pytest.approx(3.5)


def test_step_metrics_on_a_log():
    t = np.arange(0, 20, 0.25)
    d = np.where(t < 1, 0.3, second_order(np.clip(t - 1, 0, None), 0.5, 2.0, 0.3, 0.7))
    s = np.zeros((len(t), 7))
    s[:, 4] = d
    s[:, 3] = d - np.where(t < 1, 0.3, 0.7)
    log = {
        "t": t,
        "s": s,
        "true_ball_state": np.c_[d, np.gradient(d, t)],
        "human_force": np.tile([0, 0, 0, 0, 0, 5.0], (len(t), 1)),
    }
    m = step_metrics(log, 0.7, 1.0, QuadraticCost())
    assert m.overshoot == pytest.approx(overshoot(t, d, 0.7, 1.0, 0.3))
    assert m.mean_force == pytest.approx(5.0)
    assert m.settled_within <= m.settling_time or np.isnan(m.settling_time)
    assert m.trial_return == pytest.approx(np.sum(s[t >= 1, 3] ** 2))


def test_true_state_return_charges_the_true_ball_not_the_estimate():
    # The estimate lags the true ball by one period and has noise; the true-state return
    # is the closed-form sum on the true [d - d*, d_dot] after the step, the return the
    # sum on the estimate's.
    t = np.arange(0, 10, 0.25)
    d = np.where(t < 1, 0.3, second_order(np.clip(t - 1, 0, None), 0.5, 2.0, 0.3, 0.7))
    d_dot = np.gradient(d, t)
    goal = np.where(t < 1, 0.3, 0.7)
    rng = np.random.default_rng(0)
    d_seen = np.r_[d[0], d[:-1]] + 0.01 * rng.standard_normal(len(t))
    d_dot_seen = np.r_[0.0, np.diff(d_seen) / 0.25]
    s = np.zeros((len(t), 7))
    s[:, 0] = 0.2  # the pose columns are kept as logged
    s[:, 3], s[:, 4], s[:, 5] = d_seen - goal, d_seen, d_dot_seen
    log = {"t": t, "s": s, "true_ball_state": np.c_[d, d_dot]}
    cost = QuadraticCost((1.0, 0.2, 0.0))
    m = step_metrics(log, 0.7, 1.0, cost)
    after = t >= 1
    expected = np.sum((d[after] - 0.7) ** 2 + 0.2 * d_dot[after] ** 2)
    assert m.true_state_return == pytest.approx(expected, rel=1e-12)
    assert m.trial_return == pytest.approx(
        np.sum(s[after, 3] ** 2 + 0.2 * s[after, 5] ** 2), rel=1e-12
    )
    assert abs(m.trial_return - m.true_state_return) > 0.01 * expected
    replaced = true_states(s, np.c_[d, d_dot], 0.7)
    assert np.array_equal(replaced[:, [0, 1, 2, 6]], s[:, [0, 1, 2, 6]])
    assert np.isnan(step_metrics({"t": t, "s": s}, 0.7, 1.0, cost).true_state_return)
    with pytest.raises(ValueError, match="true_ball_state"):
        true_states(s, np.c_[d, d_dot][:-1], 0.7)


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="same length"):
        overshoot([0, 1], [0.1], 0.5, 0, 0.1)
    with pytest.raises(ValueError, match="increase"):
        settling_time([0, 0], [0.1, 0.2], 0.5, 0, 0.1)
    with pytest.raises(ValueError, match="step size"):
        overshoot([0, 1], [0.5, 0.5], 0.5, 0, 0.5)


def test_a_period_without_an_estimate_is_charged_the_last_defined_cost():
    cost = QuadraticCost((1.0, 0.2, 0.0))
    states = np.zeros((6, 7))
    states[:, 3] = [np.nan, 0.3, 0.2, np.nan, np.nan, 0.1]  # delta_d; NaN: no estimate
    states[:, 4] = states[:, 3] + 0.5
    by_hand = 0.0 + 0.3**2 + 0.2**2 + 0.2**2 + 0.2**2 + 0.1**2  # the first is not charged
    assert np.isclose(trial_return(states, cost), by_hand)
    gamma = 0.5
    weights = gamma ** np.arange(6)
    expected = np.dot(weights, [0.0, 0.09, 0.04, 0.04, 0.04, 0.01])
    assert np.isclose(trial_return(states, cost, gamma), expected)
    states[:, 3:5] = np.nan  # no estimate at all: nothing to judge
    assert np.isnan(trial_return(states, cost))
