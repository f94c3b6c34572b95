"""BallVisionEstimator: noise and dropout statistics (Monte Carlo), d_dot, timing, NaN."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from drake_phri.systems.ball_vision import BallVisionEstimator
from drake_phri.systems.configs import VisionConfig


class _Steps(LeafSystem):
    """d = 0.5 before t = 1, 1.2 (out of view) until t = 3, then 0.6."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("y", 2, self._calc)

    def _calc(self, context, out):
        t = context.get_time()
        out.SetFromVector([0.5 if t < 1.0 else 1.2 if t < 3.0 else 0.6, 0.0])


class _Ramp(LeafSystem):
    """[d0 + v t, v] (a ball rolling at constant speed)."""

    def __init__(self, d0, v):
        super().__init__()
        self.DeclareVectorOutputPort(
            "y", 2, lambda c, out: out.SetFromVector([d0 + v * c.get_time(), v])
        )


def _run(config, source, samples, extra_evaluations=0):
    """Measurements right after each of the first `samples` samples."""
    builder = DiagramBuilder()
    source = builder.AddSystem(source)
    vision = builder.AddSystem(BallVisionEstimator(config))
    builder.Connect(source.get_output_port(), vision.GetInputPort("true_ball_state"))
    simulator = Simulator(builder.Build())
    context = vision.GetMyContextFromRoot(simulator.get_context())
    port = vision.GetOutputPort("ball_measurement")
    simulator.Initialize()
    out = [np.array(port.Eval(context))]
    for k in range(1, samples):
        for _ in range(extra_evaluations):
            port.Eval(context)
            simulator.AdvanceTo(context.get_time() + 0.001)
        simulator.AdvanceTo(k * config.period - config.latency + 1e-9)
        out.append(np.array(port.Eval(context)))
    return np.array(out)


def test_noise_statistics_monte_carlo():
    n, sigma = 400, 0.02
    out = _run(VisionConfig(noise_std=sigma, seed=3), ConstantVectorSource([0.5, 0.0]), n)
    assert np.all(out[:, 2] == 1.0)
    residual = out[:, 0] - 0.5
    assert abs(residual.mean()) < 4 * sigma / np.sqrt(n)
    # Sample std within a 99.99 % chi-square-ish band: sd(s) ~ sigma / sqrt(2 n).
    assert abs(residual.std(ddof=1) - sigma) < 4 * sigma / np.sqrt(2 * n)


def test_dropout_rate_and_hold():
    n, p = 400, 0.3
    config = VisionConfig(dropout_probability=p, seed=1, hold_time=1e9)
    out = _run(config, ConstantVectorSource([0.5, 0.0]), n)
    dropped = out[:, 2] == 0.0
    assert abs(dropped.mean() - p) < 4 * np.sqrt(p * (1 - p) / n)
    for k in np.flatnonzero(dropped[1:]) + 1:  # a dropout holds the previous estimate
        np.testing.assert_array_equal(out[k, :2], out[k - 1, :2])


def test_reproducible_and_independent_of_evaluations():
    config = VisionConfig(noise_std=0.01, dropout_probability=0.2, seed=7)
    a = _run(config, ConstantVectorSource([0.4, 0.0]), 30)
    b = _run(config, ConstantVectorSource([0.4, 0.0]), 30, extra_evaluations=3)
    np.testing.assert_array_equal(a, b)
    other = VisionConfig(noise_std=0.01, dropout_probability=0.2, seed=8)
    c = _run(other, ConstantVectorSource([0.4, 0.0]), 30)
    assert not np.array_equal(a, c)


def test_sample_times_and_exact_velocity_without_noise():
    config = VisionConfig(noise_std=0.0, latency=0.02)
    out = _run(config, _Ramp(0.2, 0.1), 6)
    sample_times = np.array([0.0] + [k * 0.25 - 0.02 for k in range(1, 6)])
    np.testing.assert_allclose(out[:, 0], 0.2 + 0.1 * sample_times, atol=1e-12)
    assert out[0, 1] == 0.0  # one sample: no velocity yet
    np.testing.assert_allclose(out[1:, 1], 0.1, atol=1e-9)


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [1.2, 0.0], [-0.1, 0.0], [np.inf, np.nan]])
def test_out_of_view_or_nan_flags_invalid_and_never_raises(bad):
    out = _run(VisionConfig(), ConstantVectorSource(bad), 5)
    assert np.all(out[:, 2] == 0.0)
    assert np.all(np.isnan(out[:, :2]))  # nothing valid was ever seen: no estimate


def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match="latency"):
        BallVisionEstimator(VisionConfig(latency=0.3))
    with pytest.raises(ValueError, match="dropout_probability"):
        BallVisionEstimator(VisionConfig(dropout_probability=1.5))


def test_initial_state_is_reported_until_the_first_sample_replaces_it():
    vision = BallVisionEstimator(VisionConfig(noise_std=0.05, seed=2), initial_state=[0.3, 0.0])
    context = vision.CreateDefaultContext()
    port = vision.GetOutputPort("ball_measurement")
    np.testing.assert_array_equal(port.Eval(context), [0.3, 0.0, 1.0])
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([0.3, 0.0]))
    vision = builder.AddSystem(
        BallVisionEstimator(VisionConfig(noise_std=0.05, seed=2), initial_state=[0.3, 0.0])
    )
    builder.Connect(source.get_output_port(), vision.GetInputPort("true_ball_state"))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    sample = vision.GetOutputPort("ball_measurement").Eval(
        vision.GetMyContextFromRoot(simulator.get_context())
    )
    assert sample[2] == 1.0 and sample[0] != 0.3  # the noisy t = 0 image
    first = _run(VisionConfig(noise_std=0.05, seed=2), ConstantVectorSource([0.3, 0.0]), 1)
    np.testing.assert_array_equal(sample, first[0])  # the prior does not change the samples


def test_a_long_dropout_ends_the_held_estimate():
    config = VisionConfig(noise_std=0.0, hold_time=0.7)  # no sample at a boundary
    out = _run(config, _Steps(), 16)
    times = np.array([0.0] + [k * 0.25 - 0.02 for k in range(1, 16)])
    last_valid = times[times < 1.0][-1]  # 0.73
    for t, (d, d_dot, valid) in zip(times, out, strict=True):
        if t < 1.0 or t >= 3.0:
            assert valid == 1.0 and d == (0.5 if t < 1.0 else 0.6)
        elif t - last_valid <= 0.7:
            assert valid == 0.0 and d == 0.5  # held
        else:
            assert valid == 0.0 and np.isnan(d) and np.isnan(d_dot)  # too old: none
    assert out[times >= 3.0][0, 1] == 0.0  # d_dot starts again from the new sample


def test_finite_difference_noise_matches_its_closed_form():
    # d_dot = (z_k - z_{k-1}) / T of two independent noisy samples: std sqrt(2) sigma / T,
    # and successive estimates share a sample: correlation -1/2.
    n, sigma, period = 400, 0.01, 0.25
    fd = _run(VisionConfig(noise_std=sigma, seed=4), ConstantVectorSource([0.5, 0.0]), n)
    v = fd[2:, 1]  # from the t = 0 sample on, every sample interval is the period
    assert abs(v.std() - np.sqrt(2) * sigma / period) < 0.1 * np.sqrt(2) * sigma / period
    assert abs(np.corrcoef(v[1:], v[:-1])[0, 1] + 0.5) < 0.1
