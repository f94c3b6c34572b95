"""QPolicySystem: a learned (or any learning.Policy) controller as a Drake LeafSystem."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from drake_phri.learning.policy import UCBPolicy
from drake_phri.learning.station import Policy


class QPolicySystem(LeafSystem):
    """Decides a = policy(s) every control period and holds it; same ports as every controller.

    Input ports:
      state (7): s = [x, z, theta, delta_d, d, d_dot, tau] (see SensorimotorState).

    Output ports:
      action (3): a = [x_dot, z_dot, theta_dot] (m/s, m/s, rad/s, base frame), inside
        the policy's bounds xi.
      q_ucb (2): [m, sigma] of Q at (s, a) (cost units; nan for a policy without a Q).
      invalid_input (1): 1 when the state read at the last decision was not finite;
        the action is then 0 (and q_ucb nan).

    Decides at t = 0, T, 2T, ... (periodic discrete update, output held), T = control_period
    (the scenario's: every caller passes it, there is no default). The held action
    is passed to the policy as its warm start. A UCBPolicy's one state outside the context
    is its pivot-line hold's line, latched at its first decision after reset()
    (search.PivotLineHold): reset the policy before each run, as collection, evaluate,
    reproduce and hardware_collect do (run-hardware and simulate load a fresh one). A
    stateful policy (ExplorationPolicy) keeps its own random state: do not share one
    between contexts that run at the same time.
    """

    def __init__(self, policy: Policy, control_period: float) -> None:
        super().__init__()
        if not control_period > 0:
            raise ValueError(f"QPolicySystem: control_period must be > 0, got {control_period}")
        if not isinstance(policy, Policy):
            raise TypeError(f"QPolicySystem: policy must be a learning Policy, got {type(policy)}")
        self.policy = policy
        self.control_period = float(control_period)
        self._state = self.DeclareVectorInputPort("state", 7)
        self._action = self.DeclareDiscreteState(3)
        self._q = self.DeclareDiscreteState(np.full(2, np.nan))
        self._invalid = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._decide)
        self.DeclareStateOutputPort("action", self._action)
        self.DeclareStateOutputPort("q_ucb", self._q)
        self.DeclareStateOutputPort("invalid_input", self._invalid)

    @staticmethod
    def from_artifact(path: str | Path, control_period: float) -> QPolicySystem:
        """A QPolicySystem around the UCBPolicy saved at `path` (ArtifactError if bad)."""
        return QPolicySystem(UCBPolicy.load(path), control_period)

    def _decide(self, context: Context, discrete_state: DiscreteValues) -> None:
        s = np.asarray(self._state.Eval(context), dtype=float)
        held = np.asarray(context.get_discrete_state(self._action).CopyToVector())
        if np.all(np.isfinite(s)):
            decision = self.policy.decide(s, previous=held)
        else:
            decision = None
        if decision is None or not decision.valid or not np.all(np.isfinite(decision.action)):
            discrete_state.get_mutable_vector(self._action).SetZero()
            discrete_state.get_mutable_vector(self._q).SetFromVector([np.nan, np.nan])
            discrete_state.get_mutable_vector(self._invalid).SetAtIndex(0, 1.0)
            return
        discrete_state.get_mutable_vector(self._action).SetFromVector(decision.action)
        discrete_state.get_mutable_vector(self._q).SetFromVector(
            [decision.q_mean, decision.q_sigma]
        )
        discrete_state.get_mutable_vector(self._invalid).SetAtIndex(0, 0.0)
