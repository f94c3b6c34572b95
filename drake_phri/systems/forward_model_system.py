"""ForwardModelSystem: the learned GP forward model as a Drake LeafSystem."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer

from drake_phri.learning.forward_model import ForwardModel


class ForwardModelSystem(LeafSystem):
    """Predicts the state one control period ahead from the current state and action.

    Input ports:
      state (7): s = [x, z, theta, delta_d, d, d_dot, tau] (see SensorimotorState).
      action (3): a = [x_dot, z_dot, theta_dot] (m/s, m/s, rad/s, base frame).

    Output ports:
      next_state_mean (7): E[s'] (same units as s).
      next_state_std (7): the marginal std of s' (delta_d's equals d's).

    No state; the outputs are direct functions of the inputs. A non-finite input gives
    nan outputs (there is no prediction to make).
    """

    def __init__(self, model: ForwardModel) -> None:
        super().__init__()
        if not isinstance(model, ForwardModel) or not model.is_fitted:
            raise ValueError("ForwardModelSystem: needs a fitted learning.ForwardModel")
        self.model = model
        self._state = self.DeclareVectorInputPort("state", 7)
        self._action = self.DeclareVectorInputPort("action", 3)
        self._cache = self.DeclareCacheEntry(
            "prediction",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(np.zeros((2, 7))), calc=self._predict
            ),
            prerequisites_of_calc={self.all_input_ports_ticket()},
        )
        self.DeclareVectorOutputPort("next_state_mean", 7, self._calc_mean)
        self.DeclareVectorOutputPort("next_state_std", 7, self._calc_std)

    def _predict(self, context: Context, value) -> None:
        s = np.asarray(self._state.Eval(context), dtype=float)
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
