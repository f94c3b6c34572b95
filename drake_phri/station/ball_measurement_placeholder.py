"""BallMeasurementPlaceholder: the true ball state sampled at the vision rate (no noise)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem


class BallMeasurementPlaceholder(LeafSystem):
    """Samples [d, d_dot] every `period` s and marks it valid; a stand-in for vision.

    Input ports:
      true_ball_state (2): [d, d_dot] (scaled: 0 robot grip, 1 human grip; 1/s).
    Output ports:
      ball_measurement (3): [d, d_dot, valid] held between samples; valid = 1, or 0
        (with d = d_dot = 0) when the sampled state is not finite. Starts at
        [initial_d, initial_d_dot, 1].
    """

    def __init__(self, period: float, initial_state: np.ndarray) -> None:
        super().__init__()
        d0, d_dot0 = (float(v) for v in initial_state)
        self.DeclareVectorInputPort("true_ball_state", 2)
        state = self.DeclareDiscreteState(np.array([d0, d_dot0, 1.0]))
        self.DeclareStateOutputPort("ball_measurement", state)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)

    def _sample(self, context, discrete_state) -> None:
        d, d_dot = self.get_input_port(0).Eval(context)
        if math.isfinite(d) and math.isfinite(d_dot):
            value = [d, d_dot, 1.0]
        else:
            value = [0.0, 0.0, 0.0]
        discrete_state.get_mutable_vector(0).SetFromVector(value)
