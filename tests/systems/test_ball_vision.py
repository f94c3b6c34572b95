"""BallVisionEstimator: noise and dropout statistics (Monte Carlo), d_dot, timing, NaN."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from drake_phri.systems.ball_vision import BallVisionEstimator
from drake_phri.systems.configs import FiniteDifference, KalmanFilter, VisionConfig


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
    raw = FiniteDifference(smoothing=0.0)
    config = VisionConfig(noise_std=0.0, latency=0.02, velocity_estimator=raw)
    out = _run(config, _Ramp(0.2, 0.1), 6)
    sample_times = np.array([0.0] + [k * 0.25 - 0.02 for k in range(1, 6)])
    np.testing.assert_allclose(out[:, 0], 0.2 + 0.1 * sample_times, atol=1e-12)
    assert out[0, 1] == 0.0  # one sample: no velocity yet
    np.testing.assert_allclose(out[1:, 1], 0.1, atol=1e-9)


def test_smoothed_velocity_converges_to_the_ramp_speed():
    config = VisionConfig(noise_std=0.0, velocity_estimator=FiniteDifference(smoothing=0.5))
    out = _run(config, _Ramp(0.1, 0.05), 20)
    # The smoothed estimate after k finite differences: v (1 - 0.5^k) (it starts at 0).
    k = np.arange(20)
    np.testing.assert_allclose(out[:, 1], 0.05 * (1 - 0.5**k), atol=1e-9)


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


def _reference_kalman(times, z, valid, sigma, s_a, s_v, v0=0.0):
    """A hand-written constant-velocity Kalman filter (Joseph-form update)."""
    out, x, P, t_prev = [], None, None, None
    for t, zk, ok in zip(times, z, valid, strict=True):
        if not ok:
            out.append(out[-1] if out else [np.nan, np.nan])
            continue
        if x is None:
            x, P = np.array([zk, v0]), np.diag([sigma**2, s_v**2])
        else:
            dt = t - t_prev
            F = np.array([[1.0, dt], [0.0, 1.0]])
            Q = s_a**2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
            x, P = F @ x, F @ P @ F.T + Q
            H = np.array([[1.0, 0.0]])
            K = P @ H.T / (H @ P @ H.T + sigma**2)
            x = x + (K * (zk - H @ x)).ravel()
            A = np.eye(2) - K @ H
            P = A @ P @ A.T + sigma**2 * K @ K.T
        t_prev = t
        out.append(list(x))
    return np.array(out)


def test_kalman_matches_an_independent_recursion_with_dropouts():
    n, sigma, s_a, s_v = 40, 0.02, 0.3, 0.4
    raw = VisionConfig(noise_std=sigma, dropout_probability=0.25, seed=5, hold_time=1e9)
    kalman = VisionConfig(
        noise_std=sigma,
        dropout_probability=0.25,
        seed=5,
        hold_time=1e9,
        velocity_estimator=KalmanFilter(acceleration_std=s_a, initial_velocity_std=s_v),
    )
    z = _run(raw, _Ramp(0.2, 0.01), n)  # the same noise draws: the raw samples
    out = _run(kalman, _Ramp(0.2, 0.01), n)
    assert 0 < np.sum(z[:, 2] == 0) < n // 2
    np.testing.assert_array_equal(out[:, 2], z[:, 2])
    times = np.array([0.0] + [k * 0.25 - 0.02 for k in range(1, n)])
    expected = _reference_kalman(times, z[:, 0], z[:, 2] == 1.0, sigma, s_a, s_v)
    np.testing.assert_allclose(out[:, :2], expected, atol=1e-12)


def test_kalman_covariance_reaches_the_riccati_steady_state():
    import scipy.linalg

    sigma, s_a, T = 0.01, 0.2, 0.25
    config = VisionConfig(noise_std=sigma, velocity_estimator=KalmanFilter(acceleration_std=s_a))
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([0.5, 0.0]))
    vision = builder.AddSystem(BallVisionEstimator(config))
    builder.Connect(source.get_output_port(), vision.GetInputPort("true_ball_state"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(60 * T)
    state = vision.GetMyContextFromRoot(simulator.get_context()).get_discrete_state(2)
    _, _, p00, p01, p11 = state.CopyToVector()
    F = np.array([[1.0, T], [0.0, 1.0]])
    g = np.array([[T**2 / 2], [T]])
    prior = scipy.linalg.solve_discrete_are(
        F.T, np.array([[1.0], [0.0]]), s_a**2 * g @ g.T, np.array([[sigma**2]])
    )
    gain = prior[:, 0] / (prior[0, 0] + sigma**2)
    posterior = prior - np.outer(gain, prior[0, :])
    np.testing.assert_allclose([[p00, p01], [p01, p11]], posterior, rtol=1e-6)


def test_kalman_velocity_is_less_noisy_than_the_finite_difference_and_tracks_a_ramp():
    n, sigma = 400, 0.01
    kalman = dict(velocity_estimator=KalmanFilter(acceleration_std=0.2))
    fd = _run(VisionConfig(noise_std=sigma, seed=4), ConstantVectorSource([0.5, 0.0]), n)
    kf = _run(VisionConfig(noise_std=sigma, seed=4, **kalman), ConstantVectorSource([0.5, 0.0]), n)
    # Finite difference: std sqrt(2) sigma / period; the filter averages over several samples.
    assert abs(fd[1:, 1].std() - np.sqrt(2) * sigma / 0.25) < 0.15 * np.sqrt(2) * sigma / 0.25
    assert kf[20:, 1].std() < 0.5 * fd[1:, 1].std()
    ramp = _run(VisionConfig(noise_std=0.0, **kalman), _Ramp(0.1, 0.05), 40)
    np.testing.assert_allclose(ramp[-1, :2], [0.1 + 0.05 * (39 * 0.25 - 0.02), 0.05], atol=1e-4)


def test_a_bad_estimator_names_the_field():
    with pytest.raises(ValueError, match="velocity_estimator must be a FiniteDifference or a "):
        BallVisionEstimator(VisionConfig(velocity_estimator="kalman"))
    with pytest.raises(ValueError, match="velocity_estimator.acceleration_std"):
        BallVisionEstimator(VisionConfig(velocity_estimator=KalmanFilter(acceleration_std=-1)))
    with pytest.raises(ValueError, match="velocity_estimator.smoothing"):
        BallVisionEstimator(VisionConfig(velocity_estimator=FiniteDifference(smoothing=1.0)))
    with pytest.raises(ValueError, match="needs noise_std > 0 or"):
        BallVisionEstimator(VisionConfig(noise_std=0.0, velocity_estimator=KalmanFilter(
            initial_velocity_std=0.0)))
