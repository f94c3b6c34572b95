"""PassiveRobot: the baseline that commands zero velocity (the human does all the work)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem


class PassiveRobot(LeafSystem):
    """Commands a = 0 at every control period; same ports as every controller.

    Input ports:
      state (7): s = [x, z, theta, delta_d, d, d_dot, tau] (see SensorimotorState).

    Output ports:
      action (3): a = [x_dot, z_dot, theta_dot] (m/s, m/s, rad/s, base frame), always 0.
      invalid_input (1): 1 when the state read at the last decision had a
        non-finite entry, else 0 (the action is 0 either way).

    Decides at t = 0, T, 2T, ... (periodic discrete update, output held); T =
    control_period, the scenario's (make_controller passes it; no default).
    """

    def __init__(self, control_period: float) -> None:
        super().__init__()
        if not control_period > 0:
            raise ValueError(f"PassiveRobot: control_period must be > 0, got {control_period}")
        self._state = self.DeclareVectorInputPort("state", 7)
        self._action = self.DeclareDiscreteState(3)
        self._invalid = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._decide)
        self.DeclareStateOutputPort("action", self._action)
        self.DeclareStateOutputPort("invalid_input", self._invalid)
        self.control_period = control_period

    def _decide(self, context: Context, discrete_state: DiscreteValues) -> None:
        s = self._state.Eval(context)
        invalid = 0.0 if np.all(np.isfinite(s)) else 1.0
        discrete_state.get_mutable_vector(self._action).SetZero()
        discrete_state.get_mutable_vector(self._invalid).SetAtIndex(0, invalid)
