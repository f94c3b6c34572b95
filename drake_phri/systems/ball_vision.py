"""BallVisionEstimator: a periodic, noisy, dropout-prone camera estimate of the ball."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from drake_phri.systems import ports
from drake_phri.systems.configs import VisionConfig


class BallVisionEstimator(LeafSystem):
    """Samples the true ball position and reports [d, d_dot, valid].

    Input ports:
      true_ball_state (2): [d, d_dot] of the simulated ball (d scaled to [0, 1]
        from the robot's grip to the human's; only d is used, as by a camera).

    Output ports:
      ball_measurement (3): [d, d_dot, valid]. d = the true d plus Gaussian noise
        (sigma = config.noise_std), clipped to [0, 1]; d_dot (1/s) = the finite
        difference of the last two valid samples (0 until two valid samples exist;
        a Kalman filter and a smoothed difference measured no better,
        docs/baselines.md); valid = 1 on a good sample, 0 on a
        dropout (probability config.dropout_probability per sample), when the ball
        is out of view (true d outside [0, 1]) or the input is not finite. On
        valid = 0, d and d_dot hold the last estimate, for at most
        config.hold_time s after it; then (and before any estimate) they are NaN,
        so the controllers stop. Held between samples. Before the first sample (a context that has
        not been initialized) it reports `initial_state` [d, d_dot] as valid when
        one is given (the station passes the scenario's initial ball state, known
        exactly), else [NaN, NaN, 0]; the t = 0 sample replaces it.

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
        self.config = config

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
        if have_last and t > t_last:
            d_dot = (d - d_last) / (t - t_last)
        else:
            d_dot = d_dot_old if np.isfinite(d_dot_old) else 0.0
        measurement.SetFromVector([d, d_dot, 1.0])
        memory.SetFromVector([d, t, 1.0, count, t])
