"""PassiveRobot: zero action at the control period, flags non-finite state."""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_phri.systems.passive_robot import PassiveRobot

S_GOOD = np.array([0.5, 1.0, 0.0, 0.2, 0.7, 0.1, 3.0])


def _simulate(state, t_end=1.0):
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(state))
    robot = builder.AddSystem(PassiveRobot(control_period=0.25))
    builder.Connect(source.get_output_port(), robot.GetInputPort("state"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(t_end)
    context = robot.GetMyContextFromRoot(simulator.get_context())
    return robot, context


def test_action_is_zero_and_the_period_is_the_control_period():
    robot, context = _simulate(S_GOOD)
    np.testing.assert_array_equal(robot.GetOutputPort("action").Eval(context), np.zeros(3))
    assert robot.GetOutputPort("invalid_input").Eval(context)[0] == 0.0
    timing = robot.GetUniquePeriodicDiscreteUpdateAttribute()
    assert timing.period_sec() == 0.25 and timing.offset_sec() == 0.0


def test_nan_state_is_flagged_and_gives_zero_action():
    for i in range(7):
        state = S_GOOD.copy()
        state[i] = np.nan
        robot, context = _simulate(state)
        np.testing.assert_array_equal(robot.GetOutputPort("action").Eval(context), np.zeros(3))
        assert robot.GetOutputPort("invalid_input").Eval(context)[0] == 1.0
