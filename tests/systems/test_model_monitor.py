"""ModelMonitor, through its ports in a Simulator: the miss share and the flag against an
independent recomputation of the rule, on calibrated and on mis-predicted outcomes."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from drake_phri.systems import model_monitor as mm
from drake_phri.systems.model_monitor import ModelMonitor

T = 0.25
POSE = [0, 1, 2]


def _source(values: np.ndarray) -> TrajectorySource:
    """Holds values[k] (7,) from t = k T (the sample the tick at k T reads)."""
    times = np.arange(len(values) + 1) * T
    samples = np.vstack([values, values[-1:]]).T
    return TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, samples))


def _run(mean, std, state, **rule) -> tuple[np.ndarray, np.ndarray, float]:
    """(flag, share) after each tick k (rows), and fired_at, of a monitor fed the
    sequences tick by tick."""
    builder = DiagramBuilder()
    monitor = builder.AddNamedSystem("monitor", ModelMonitor(T, **rule))
    for name, values in (("predicted_mean", mean), ("predicted_std", std), ("state", state)):
        source = builder.AddSystem(_source(values))
        builder.Connect(source.get_output_port(), monitor.GetInputPort(name))
    logs = {}
    for name in ("partner_changed", "miss_share"):
        logs[name] = builder.AddSystem(VectorLogSink(1, T))
        builder.Connect(monitor.GetOutputPort(name), logs[name].get_input_port())
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    n = len(mean)
    simulator.AdvanceTo(n * T)  # publishes at n T see the state after the tick at (n-1) T
    context = simulator.get_context()
    flag, share = (logs[k].FindLog(context).data()[0, 1 : n + 1] for k in logs)
    return flag, share, monitor.fired_at(monitor.GetMyContextFromRoot(context))


def _reference(mean, std, state, window=mm.WINDOW, threshold=mm.THRESHOLD, sigmas=2.0):
    """The rule written out: per tick with a finite prediction the pose entries' miss
    fraction; the share over the last `window` of them; the first full window above
    threshold fires (and stays)."""
    fractions, flag, share, fired = [], [], [], None
    for k in range(len(mean)):
        m, s, x = mean[k, POSE], std[k, POSE], state[k, POSE]
        if np.all(np.isfinite(np.concatenate([m, s, x]))):
            fractions.append(np.mean(np.abs(x - m) > sigmas * s))
        last = fractions[-window:]
        share.append(np.mean(last) if last else np.nan)
        if fired is None and len(last) == window and np.mean(last) > threshold:
            fired = k
        flag.append(0.0 if fired is None else 1.0)
    return np.array(flag), np.array(share), fired


def _draws(n, seed, scale_from=None, scale=1.0):
    rng = np.random.default_rng(seed)
    mean = rng.normal(0.0, 1.0, (n, 7))
    std = rng.uniform(0.01, 0.1, (n, 7))
    noise = rng.standard_normal((n, 7))
    if scale_from is not None:
        noise[scale_from:] *= scale
    return mean, std, mean + std * noise


def test_calibrated_outcomes_do_not_fire_and_the_share_is_the_rule_s():
    mean, std, state = _draws(120, 1)
    flag, share, fired_at = _run(mean, std, state)
    ref_flag, ref_share, fired = _reference(mean, std, state)
    assert fired is None and not flag.any() and np.isnan(fired_at)
    np.testing.assert_allclose(share, ref_share, rtol=0, atol=1e-12)
    assert abs(share[-1] - 0.0455) < 0.05  # about P(|z| > 2) of a Gaussian


def test_outcomes_three_sigmas_wide_fire_once_the_window_is_full_and_stay_latched():
    mean, std, state = _draws(160, 2, scale_from=30, scale=3.0)
    state[130:] = mean[130:]  # perfect outcomes again: the flag stays up
    flag, share, fired_at = _run(mean, std, state)
    ref_flag, ref_share, fired = _reference(mean, std, state)
    assert fired is not None and fired >= mm.WINDOW - 1
    np.testing.assert_array_equal(flag, ref_flag)
    np.testing.assert_allclose(share, ref_share, rtol=0, atol=1e-12)
    assert fired_at == pytest.approx(fired * T)
    assert flag[-1] == 1.0 and share[-1] < mm.THRESHOLD


def test_periods_without_a_prediction_count_for_nothing():
    mean, std, state = _draws(100, 3, scale_from=0, scale=4.0)
    mean[0] = np.nan  # the first tick: no prediction yet
    std[10:25, 1] = np.nan  # a gap
    state[50, 2] = np.inf  # a non-finite outcome
    flag, share, _ = _run(mean, std, state)
    ref_flag, ref_share, fired = _reference(mean, std, state)
    assert np.isnan(share[0])
    np.testing.assert_array_equal(flag, ref_flag)
    np.testing.assert_allclose(share, ref_share, rtol=0, atol=1e-12)
    # 17 periods had nothing to compare: the full window comes 17 ticks later.
    assert fired == mm.WINDOW - 1 + 17


def test_a_smaller_window_and_other_entries():
    mean, std, state = _draws(60, 4)
    state[:20, 5] = mean[:20, 5]  # d_dot as predicted, then far off; the pose fine
    state[20:, 5] = mean[20:, 5] + 10 * std[20:, 5]
    flag, _, _ = _run(mean, std, state)
    assert not flag.any()  # d_dot is not one of the default entries
    flag, share, fired_at = _run(mean, std, state, window=8, threshold=0.5, entries=[5])
    assert flag[-1] == 1.0 and fired_at == pytest.approx(24 * T)  # 5 of 8 > 0.5
    assert share[23] == 0.5 and share[24] == 5 / 8


@pytest.mark.parametrize(
    "kwargs",
    [{"control_period": 0.0}, {"window": 0}, {"threshold": 1.0}, {"sigmas": 0.0},
     {"entries": [7]}, {"entries": []}],
)
def test_bad_settings_are_refused(kwargs):
    args = {"control_period": T, **kwargs}
    with pytest.raises(ValueError, match="ModelMonitor"):
        ModelMonitor(**args)
