"""GoalFromStart: the partner's goal schedule on the run's clock, not the emulator's.

An emulated robot (emulate-robot, emulate-pr2) runs before run-hardware starts (it must
answer the runner's first status wait, and the ROS bridge's start-up checks), so its
clock leads the runner's by an unknown start-up time. The simulated partner follows the
scenario's goal schedule as the runner does only if both count from the same instant:
the first command the robot receives (the runner's first decision is at its t = 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from drake_phri.station.policy_side import goal_trajectory
from drake_phri.systems import ports

STARTED = "started"
UPDATE_PERIOD = 0.01  # s: the start is noticed within this


class GoalFromStart(LeafSystem):
    """d*(t - t0) of the goal schedule [[t, d*], ...], t0 = the first time `started` is 1.

    Input port:
      started (1): 1 once the robot has received a command (0 before).
    Output port:
      sim_goal (1): the goal d* (scaled plank units); the schedule's first goal until
        the start, then the schedule counted from t0.
    """

    def __init__(self, steps: Sequence[Sequence[float]]):
        super().__init__()
        self._goal = goal_trajectory(steps)
        self._started = self.DeclareVectorInputPort(STARTED, 1)
        self._t0 = self.DeclareDiscreteState([math.nan])
        self.DeclarePeriodicDiscreteUpdateEvent(UPDATE_PERIOD, 0.0, self._update)
        self.DeclareVectorOutputPort(ports.SIM_GOAL, 1, self._calc,
                                     {self.time_ticket(), self.xd_ticket()})

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        t0 = context.get_discrete_state(self._t0).GetAtIndex(0)
        if math.isnan(t0) and self._started.Eval(context)[0] > 0.5:
            discrete_state.get_mutable_vector(self._t0).SetAtIndex(0, context.get_time())

    def start_time(self, context: Context) -> float:
        """s on the emulator's clock when the run started (NaN: not yet)."""
        return float(context.get_discrete_state(self._t0).GetAtIndex(0))

    def _calc(self, context: Context, output: BasicVector) -> None:
        t0 = context.get_discrete_state(self._t0).GetAtIndex(0)
        t = 0.0 if math.isnan(t0) else context.get_time() - t0
        output.SetAtIndex(0, float(self._goal.value(t)[0, 0]))
