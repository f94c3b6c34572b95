"""ForwardModelSystem: the learned GP forward model as a Drake LeafSystem."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiscreteValues,
    LeafSystem,
    ValueProducer,
)

from drake_phri.learning.forward_model import ForwardModel


class ForwardModelSystem(LeafSystem):
    """Predicts the state one control period ahead from the current state and action.

    Input ports:
      state (7): s = [x, z, theta, delta_d, d, d_dot, tau] (see SensorimotorState).
      action (3): a = [x_dot, z_dot, theta_dot] (m/s, m/s, rad/s, base frame).

    Output ports:
      next_state_mean (7): E[s'] (same units as s).
      next_state_std (7): the marginal std of s' (delta_d's equals d's).

    Without control_period: no state, the outputs are direct functions of the inputs.
    With control_period T (the closed loops' mode): a periodic update at t = 0, T, 2T, ...
    latches `state` (the s the controller decides from at that tick; NaN before the first
    tick), and the outputs predict from the latched s and the current `action`; so just
    before the tick t_{k+1}, with `action` the command of the period, they are the
    prediction of s_{k+1} made from s_k. A non-finite input (or latched state) gives nan
    outputs (there is no prediction to make).
    """

    def __init__(self, model: ForwardModel, control_period: float | None = None) -> None:
        super().__init__()
        if not isinstance(model, ForwardModel) or not model.is_fitted:
            raise ValueError("ForwardModelSystem: needs a fitted learning.ForwardModel")
        if control_period is not None and not control_period > 0:
            raise ValueError(
                f"ForwardModelSystem: control_period must be > 0 s, got {control_period}"
            )
        self.model = model
        self.control_period = control_period
        self._state = self.DeclareVectorInputPort("state", 7)
        self._action = self.DeclareVectorInputPort("action", 3)
        prerequisites = {self.all_input_ports_ticket()}
        self._latched = None
        if control_period is not None:  # the outputs read the latched s, not the input
            self._latched = self.DeclareDiscreteState(np.full(7, np.nan))
            self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._latch)
            prerequisites = {self.input_port_ticket(self._action.get_index()), self.xd_ticket()}
        self._cache = self.DeclareCacheEntry(
            "prediction",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(np.zeros((2, 7))), calc=self._predict
            ),
            prerequisites_of_calc=prerequisites,
        )
        self.DeclareVectorOutputPort("next_state_mean", 7, self._calc_mean)
        self.DeclareVectorOutputPort("next_state_std", 7, self._calc_std)

    def _latch(self, context: Context, discrete_state: DiscreteValues) -> None:
        discrete_state.get_mutable_vector(self._latched).SetFromVector(
            self._state.Eval(context)
        )

    def _predict(self, context: Context, value) -> None:
        if self._latched is None:
            s = np.asarray(self._state.Eval(context), dtype=float)
        else:
            s = np.array(context.get_discrete_state(self._latched).get_value(), dtype=float)
        a = np.asarray(self._action.Eval(context), dtype=float)
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(a))):
            value.set_value(np.full((2, 7), np.nan))
            return
        mean, cov = self.model.predict(s, a)
        value.set_value(np.vstack([mean, np.sqrt(np.maximum(np.diag(cov), 0.0))]))

    def _calc_mean(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._cache.Eval(context)[0])

    def _calc_std(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._cache.Eval(context)[1])
