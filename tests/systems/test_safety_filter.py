"""SafetyFilter: clamp to xi, zero on non-finite / stale / over-force (latched)."""

import logging
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator

from drake_phri.systems.safety_filter import SafetyFilter, SafetyStatus

XI = [0.1, 0.1, 0.2]
PERIOD = 0.25  # s, control period: stale after 0.5 s
MAX_FORCE = 60.0  # N


def _filter(age=None):
    system = SafetyFilter(XI, PERIOD, MAX_FORCE)
    context = system.CreateDefaultContext()
    system.GetInputPort("action").FixValue(context, [0.0, 0.0, 0.0])
    system.GetInputPort("wrist_wrench").FixValue(context, [0.1, 0.2, 0.0, 1.0, 0.0, -9.0])
    if age is not None:
        system.GetInputPort("status_age").FixValue(context, [age])
    return system, context


def _out(system, context):
    command = system.GetOutputPort("ee_velocity_command").Eval(context)
    status = SafetyStatus(int(system.GetOutputPort("safety_status").Eval(context)[0]))
    return command.copy(), status


def test_ports():
    system = SafetyFilter(XI, PERIOD, MAX_FORCE)
    assert [system.get_input_port(i).get_name() for i in range(3)] == [
        "action",
        "wrist_wrench",
        "status_age",
    ]
    assert [system.get_output_port(i).get_name() for i in range(2)] == [
        "ee_velocity_command",
        "safety_status",
    ]
    assert system.stale_after == 0.5


def test_clamps_each_component_to_its_bound():
    system, context = _filter(age=0.01)
    system.GetInputPort("action").FixValue(context, [0.3, -0.05, -1.0])
    command, status = _out(system, context)
    np.testing.assert_array_equal(command, [0.1, -0.05, -0.2])
    assert status == SafetyStatus.CLAMPED
    system.GetInputPort("action").FixValue(context, [0.05, -0.1, 0.2])  # on the bound: passes
    command, status = _out(system, context)
    np.testing.assert_array_equal(command, [0.05, -0.1, 0.2])
    assert status == SafetyStatus.OK


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=3, max_size=3))
def test_clamp_property(action):
    system, context = _filter()
    system.GetInputPort("action").FixValue(context, action)
    command, _ = _out(system, context)
    for a, c, xi in zip(action, command, XI, strict=True):
        assert abs(c) <= xi
        assert c == (a if abs(a) <= xi else math.copysign(xi, a))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_action_or_wrench_gives_zero(bad):
    system, context = _filter(age=0.0)
    system.GetInputPort("action").FixValue(context, [0.05, bad, 0.0])
    assert _out(system, context)[1] == SafetyStatus.NON_FINITE
    np.testing.assert_array_equal(_out(system, context)[0], np.zeros(3))
    system.GetInputPort("action").FixValue(context, [0.05, 0.0, 0.0])
    system.GetInputPort("wrist_wrench").FixValue(context, [0, 0, bad, 0, 0, 0])
    assert _out(system, context)[1] == SafetyStatus.NON_FINITE


def test_stale_status_beyond_two_control_periods_gives_zero():
    system, context = _filter(age=0.49)
    system.GetInputPort("action").FixValue(context, [0.05, 0.0, 0.1])
    np.testing.assert_array_equal(_out(system, context)[0], [0.05, 0.0, 0.1])
    for age in (0.51, math.inf, math.nan):
        system.GetInputPort("status_age").FixValue(context, [age])
        command, status = _out(system, context)
        np.testing.assert_array_equal(command, np.zeros(3))
        assert status == SafetyStatus.STALE
    # Unconnected status_age (the simulated station has none): fresh.
    system, context = _filter(age=None)
    system.GetInputPort("action").FixValue(context, [0.05, 0.0, 0.1])
    assert _out(system, context)[1] == SafetyStatus.OK


def test_force_over_threshold_latches_a_stop_until_reset(caplog):
    system, context = _filter(age=0.0)
    system.GetInputPort("action").FixValue(context, [0.05, 0.0, 0.1])
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.1)
    assert _out(system, context)[1] == SafetyStatus.OK
    # |f| = |(36, 0, -48)| = 60 N: at the threshold, not above it.
    system.GetInputPort("wrist_wrench").FixValue(context, [0, 0, 0, 36.0, 0.0, -48.0])
    simulator.AdvanceTo(0.2)
    assert _out(system, context)[1] == SafetyStatus.OK
    # |f| = |(36, 0, -48.1)| > 60 N: stop now and latched.
    with caplog.at_level(logging.INFO, logger="drake_phri.safety"):
        system.GetInputPort("wrist_wrench").FixValue(context, [0, 0, 0, 36.0, 0.0, -48.1])
        assert _out(system, context)[1] == SafetyStatus.FORCE_STOP  # immediately
        simulator.AdvanceTo(0.3)
        system.GetInputPort("wrist_wrench").FixValue(context, [0, 0, 0, 1.0, 0.0, -9.0])
        simulator.AdvanceTo(2.0)
    command, status = _out(system, context)
    np.testing.assert_array_equal(command, np.zeros(3))
    assert status == SafetyStatus.FORCE_STOP
    assert any("latched" in r.getMessage() for r in caplog.records)
    assert any("FORCE_STOP" in r.getMessage() for r in caplog.records)
    system.reset_latch(context)
    command, status = _out(system, context)
    np.testing.assert_array_equal(command, [0.05, 0.0, 0.1])
    assert status == SafetyStatus.OK


def test_status_changes_are_logged_with_the_reason(caplog):
    system, context = _filter(age=0.0)
    system.GetInputPort("action").FixValue(context, [0.05, 0.0, 0.1])
    simulator = Simulator(system, context)
    with caplog.at_level(logging.INFO, logger="drake_phri.safety"):
        simulator.AdvanceTo(0.05)
        system.GetInputPort("status_age").FixValue(context, [0.6])
        simulator.AdvanceTo(0.1)
        system.GetInputPort("status_age").FixValue(context, [0.0])
        simulator.AdvanceTo(0.15)
    messages = [r.getMessage() for r in caplog.records]
    assert any("OK -> STALE" in text for text in messages), messages
    assert any("STALE -> OK" in text for text in messages), messages


def test_bad_settings_are_rejected():
    with pytest.raises(ValueError, match="max_velocity"):
        SafetyFilter([0.1, 0.1], PERIOD, MAX_FORCE)
    with pytest.raises(ValueError, match="max_wrist_force"):
        SafetyFilter(XI, PERIOD, 0.0)
