"""BallVisionEstimator: a periodic, noisy, dropout-prone camera estimate of the ball."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from drake_phri.systems import ports
from drake_phri.systems.configs import FiniteDifference, KalmanFilter, VisionConfig


class BallVisionEstimator(LeafSystem):
    """Samples the true ball position and reports [d, d_dot, valid].

    Input ports:
      true_ball_state (2): [d, d_dot] of the simulated ball (d scaled to [0, 1]
        from the robot's grip to the human's; only d is used, as by a camera).

    Output ports:
      ball_measurement (3): [d, d_dot, valid]. d = the true d plus Gaussian noise
        (sigma = config.noise_std), clipped to [0, 1]; d_dot (1/s) = an
        exponentially smoothed finite difference of the last two valid samples
        (config.velocity_estimator a FiniteDifference, with its smoothing)
        (0 until two valid samples exist); valid = 1 on a good sample, 0 on a
        dropout (probability config.dropout_probability per sample), when the ball
        is out of view (true d outside [0, 1]) or the input is not finite. On
        valid = 0, d and d_dot hold the last estimate, for at most
        config.hold_time s after it; then (and before any estimate) they are NaN,
        so the controllers stop. Held between samples. Before the first sample (a context that has
        not been initialized) it reports `initial_state` [d, d_dot] as valid when
        one is given (the station passes the scenario's initial ball state, known
        exactly), else [NaN, NaN, 0]; the t = 0 sample replaces it.

    With config.velocity_estimator a KalmanFilter, [d, d_dot] are instead the estimate of
    a constant-velocity Kalman filter (state [d, d_dot], F = [[1, dt], [0, 1]] over the
    time dt since the last valid sample, process noise Q = s_a^2 g g^T with
    g = [dt^2 / 2, dt] and s_a = its acceleration_std, measurement z = the noisy
    d with variance config.noise_std^2). It starts at the first valid sample (again after
    an estimate timed out) with [z, v0] and covariance diag(noise_std^2, s_v^2),
    v0 = the initial_state's d_dot if given (else 0), s_v = its initial_velocity_std.
    Dropouts skip the update (the next sample predicts across the gap); the reported d
    is clipped to [0, 1].

    Samples at t = 0 (initialization event) and at t = k period - latency, k >= 1
    (periodic discrete update), so a control decision at k period sees an image
    `latency` seconds old. Sample k draws its noise from
    numpy.random.default_rng([seed, k]): results depend only on the seed and the
    sample index, never on how often the output is evaluated.
    """

    def __init__(
        self, config: VisionConfig | None = None, initial_state: Sequence[float] | None = None
    ) -> None:
        super().__init__()
        config = config or VisionConfig()
        if not config.period > 0:
            raise ValueError(f"BallVisionEstimator: period must be > 0, got {config.period}")
        if not 0.0 < config.latency < config.period:
            raise ValueError(
                f"BallVisionEstimator: latency must be in (0, period), got {config.latency}"
            )
        if not 0.0 <= config.dropout_probability <= 1.0:
            raise ValueError("BallVisionEstimator: dropout_probability must be in [0, 1]")
        if not config.hold_time >= 0:
            raise ValueError(f"BallVisionEstimator: hold_time must be >= 0, got {config.hold_time}")
        if config.noise_std < 0 or config.seed < 0:
            raise ValueError("BallVisionEstimator: noise_std and seed must be >= 0")
        _check_estimator(config)
        self._initial_velocity = 0.0
        if initial_state is not None and np.isfinite(initial_state[1]):
            self._initial_velocity = float(initial_state[1])
        self.config = config
        self._kalman = isinstance(config.velocity_estimator, KalmanFilter)

        self._true = self.DeclareVectorInputPort(ports.TRUE_BALL_STATE, 2)
        if initial_state is None:
            start = np.array([np.nan, np.nan, 0.0])
        else:
            start = np.array([float(initial_state[0]), float(initial_state[1]), 1.0])
        self._measurement = self.DeclareDiscreteState(start)
        # [d of the last valid sample, its time, have one (0/1), samples taken, time of
        # the newest estimate (last valid sample, or 0 for initial_state; NaN: none)]
        fresh = np.nan if initial_state is None else 0.0
        self._memory = self.DeclareDiscreteState(np.array([np.nan, np.nan, 0.0, 0.0, fresh]))
        # Kalman filter: [d, d_dot, P00, P01, P11] after the last valid sample.
        self._filter = self.DeclareDiscreteState(np.full(5, np.nan))
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclarePeriodicDiscreteUpdateEvent(
            config.period, config.period - config.latency, self._sample
        )
        self.DeclareStateOutputPort(ports.BALL_MEASUREMENT, self._measurement)

    def _sample(self, context: Context, discrete_state: DiscreteValues) -> None:
        cfg = self.config
        t = context.get_time()
        d_true = float(self._true.Eval(context)[0])
        d_old, d_dot_old, _ = context.get_discrete_state(self._measurement).CopyToVector()
        memory_now = context.get_discrete_state(self._memory).CopyToVector()
        d_last, t_last, have_last, count, t_fresh = memory_now
        count += 1.0
        rng = np.random.default_rng([cfg.seed, int(count)])
        noise = rng.standard_normal()
        dropped = rng.random() < cfg.dropout_probability

        measurement = discrete_state.get_mutable_vector(self._measurement)
        memory = discrete_state.get_mutable_vector(self._memory)
        if dropped or not np.isfinite(d_true) or not 0.0 <= d_true <= 1.0:
            if not t - t_fresh <= cfg.hold_time:  # too old (or none): no estimate
                d_old = d_dot_old = np.nan
                have_last = 0.0
            measurement.SetFromVector([d_old, d_dot_old, 0.0])
            memory.SetFromVector([d_last, t_last, have_last, count, t_fresh])
            return
        d = float(np.clip(d_true + cfg.noise_std * noise, 0.0, 1.0))
        if self._kalman:
            x, P = self._kalman_step(
                context.get_discrete_state(self._filter).CopyToVector(),
                d,
                t - t_last if have_last else None,
            )
            discrete_state.get_mutable_vector(self._filter).SetFromVector(
                [x[0], x[1], P[0, 0], P[0, 1], P[1, 1]]
            )
            measurement.SetFromVector([float(np.clip(x[0], 0.0, 1.0)), x[1], 1.0])
            memory.SetFromVector([d, t, 1.0, count, t])
            return
        if have_last and t > t_last:
            difference = (d - d_last) / (t - t_last)
            previous = d_dot_old if np.isfinite(d_dot_old) else difference
            smoothing = cfg.velocity_estimator.smoothing
            d_dot = smoothing * previous + (1.0 - smoothing) * difference
        else:
            d_dot = d_dot_old if np.isfinite(d_dot_old) else 0.0
        measurement.SetFromVector([d, d_dot, 1.0])
        memory.SetFromVector([d, t, 1.0, count, t])

    def _kalman_step(
        self, previous: np.ndarray, z: float, dt: float | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """One predict (over dt; None = start afresh) and update with measurement z."""
        kalman = self.config.velocity_estimator
        r = self.config.noise_std**2
        if dt is None or not np.all(np.isfinite(previous)):
            x = np.array([z, self._initial_velocity])
            return x, np.diag([r, kalman.initial_velocity_std**2])
        x = previous[:2].copy()
        P = np.array([[previous[2], previous[3]], [previous[3], previous[4]]])
        F = np.array([[1.0, dt], [0.0, 1.0]])
        g = np.array([0.5 * dt * dt, dt])
        x = F @ x
        P = F @ P @ F.T + kalman.acceleration_std**2 * np.outer(g, g)
        s = P[0, 0] + r
        k = P[:, 0] / s
        x = x + k * (z - x[0])
        P = P - np.outer(k, P[0, :])
        P = 0.5 * (P + P.T)
        return x, P


def _check_estimator(config: VisionConfig) -> None:
    """ValueError naming the vision.velocity_estimator setting the estimator cannot use."""
    estimator = config.velocity_estimator
    if isinstance(estimator, FiniteDifference):
        if not 0.0 <= estimator.smoothing < 1.0:
            raise ValueError(
                "BallVisionEstimator: velocity_estimator.smoothing must be in [0, 1)"
            )
        return
    if not isinstance(estimator, KalmanFilter):
        raise ValueError(
            "BallVisionEstimator: velocity_estimator must be a FiniteDifference or a "
            f"KalmanFilter (systems/configs.py), got {estimator!r}"
        )
    if not (estimator.acceleration_std >= 0 and estimator.initial_velocity_std >= 0):
        raise ValueError(
            "BallVisionEstimator: velocity_estimator.acceleration_std and "
            "initial_velocity_std must be >= 0"
        )
    if not (config.noise_std > 0 or estimator.initial_velocity_std > 0):
        raise ValueError(
            "BallVisionEstimator: the Kalman filter needs noise_std > 0 or "
            "velocity_estimator.initial_velocity_std > 0"
        )
