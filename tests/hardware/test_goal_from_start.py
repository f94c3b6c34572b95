"""GoalFromStart through its ports: the goal schedule counted from the run's start."""

from __future__ import annotations

import math

from pydrake.systems.analysis import Simulator

from drake_phri.hardware.goal_from_start import STARTED, GoalFromStart
from drake_phri.systems import ports


def test_the_schedule_counts_from_the_first_started_input():
    goal = GoalFromStart([[0.0, 0.3], [2.0, 0.7]])
    simulator = Simulator(goal)
    context = simulator.get_mutable_context()
    started = goal.GetInputPort(STARTED)
    started.FixValue(context, [0.0])
    output = goal.GetOutputPort(ports.SIM_GOAL)
    simulator.AdvanceTo(5.0)  # no command yet: the first goal, whatever the clock says
    assert output.Eval(context)[0] == 0.3 and math.isnan(goal.start_time(context))
    started.FixValue(context, [1.0])
    simulator.AdvanceTo(5.5)
    t0 = goal.start_time(context)
    assert 5.0 <= t0 <= 5.0 + 0.011
    simulator.AdvanceTo(t0 + 1.99)
    assert output.Eval(context)[0] == 0.3
    started.FixValue(context, [0.0])  # the start is kept once seen
    simulator.AdvanceTo(t0 + 2.01)
    assert output.Eval(context)[0] == 0.7
