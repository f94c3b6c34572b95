"""JtCartesianResponse through its ports, in Drake's Simulator: an ideal velocity station
(an Integrator: ee_pose = the integral of ee_velocity_command) under the JT controller's
compliant response, against the closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Integrator, LogVectorOutput

from drake_phri.hardware.jt_response import (
    FILTER_TIME,
    GAIN,
    ROTATION_STIFFNESS,
    TRANSLATION_STIFFNESS,
    JtCartesianResponse,
)

POSE0 = np.array([0.8, 0.95, 0.05])
XI = np.array([0.1, 0.1, 0.2])


def _run(setpoint, wrench=(0.0,) * 6, pose0=POSE0, duration=2.0, **options):
    """Simulates the JT response on the integrator station; returns (t, poses, twists),
    sampled every 0.01 s."""
    builder = DiagramBuilder()
    jt = builder.AddNamedSystem("jt", JtCartesianResponse(max_velocity=XI, **options))
    station = builder.AddNamedSystem("station", Integrator(3))
    load = builder.AddNamedSystem("load", ConstantVectorSource(np.asarray(wrench, float)))
    builder.Connect(jt.GetOutputPort("ee_velocity_command"), station.get_input_port())
    builder.Connect(station.get_output_port(), jt.GetInputPort("ee_pose"))
    builder.Connect(load.get_output_port(), jt.GetInputPort("wrist_wrench"))
    builder.ExportInput(jt.GetInputPort("setpoint"), "setpoint")
    poses = LogVectorOutput(station.get_output_port(), builder, 0.01)
    twists = LogVectorOutput(jt.GetOutputPort("ee_velocity_command"), builder, 0.01)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    station.set_integral_value(station.GetMyMutableContextFromRoot(context), pose0)
    diagram.GetInputPort("setpoint").FixValue(context, np.asarray(setpoint, float))
    simulator.AdvanceTo(duration)
    pose_log = poses.FindLog(context)
    return pose_log.sample_times(), pose_log.data().T, twists.FindLog(context).data().T


def test_it_holds_the_measured_pose_before_any_setpoint():
    # The setpoint input says "none yet" (flag 0) and carries a far-away value.
    t, poses, twists = _run([0.0, 0.0, 0.0, 0.0])
    assert t[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(poses, np.tile(POSE0, (len(t), 1)), atol=1e-12)
    assert np.max(np.abs(twists)) == 0.0


def _two_lag_step(t: np.ndarray, tau1: float, tau2: float) -> np.ndarray:
    """Unit step response of two first-order lags in series (the setpoint filter, then
    the tracking loop)."""
    return 1.0 - (tau1 * np.exp(-t / tau1) - tau2 * np.exp(-t / tau2)) / (tau1 - tau2)


def test_a_setpoint_step_converges_with_the_filters_time_constant():
    step = 0.02
    setpoint = np.append(POSE0 + [0.0, step, 0.0], 1.0)
    t, poses, _ = _run(setpoint)
    rise = (poses[:, 1] - POSE0[1]) / step
    expected = _two_lag_step(t, FILTER_TIME, 1.0 / GAIN)
    # The discrete filter and the 0.01 s hold add about a step of delay.
    assert np.max(np.abs(rise - expected)) < 0.1
    t63 = t[np.argmax(rise >= 1.0 - math.exp(-1.0))]
    assert FILTER_TIME <= t63 <= 2.5 * FILTER_TIME
    assert rise[-1] == pytest.approx(1.0, abs=1e-4)
    np.testing.assert_allclose(poses[-1, [0, 2]], POSE0[[0, 2]], atol=1e-12)


def test_sixty_newtons_move_the_hand_seven_and_a_half_centimetres():
    wrench = [0.0, 0.0, 0.0, 60.0, 0.0, 0.0]  # along S's x, plank level: base +X
    t, poses, _ = _run(np.append(POSE0[:2], [0.0, 1.0]), wrench, pose0=[0.8, 0.95, 0.0])
    assert poses[-1, 0] - 0.8 == pytest.approx(60.0 / TRANSLATION_STIFFNESS, abs=1e-4)
    assert poses[-1, 0] - 0.8 == pytest.approx(0.075, abs=1e-4)
    assert poses[-1, 1] == pytest.approx(0.95, abs=1e-9)


@pytest.mark.parametrize("offset", [(-0.18, 0.0, 0.0), (0.0, 0.0, 0.0)])
def test_a_constant_load_gives_the_closed_form_offset(offset):
    """f in S rotates with the hand: at rest theta = theta_sp + t_y / 80 (t_y about the
    tool frame's origin, S's origin `offset` from it), then [x, z] = setpoint +
    Ry(theta) f / 800."""
    tx, ty, tz, fx, fy, fz = 0.3, 1.5, -0.2, 20.0, 5.0, -40.0
    setpoint = np.append(POSE0, 1.0)
    t, poses, _ = _run(setpoint, [tx, ty, tz, fx, fy, fz], sensor_offset=offset, duration=3.0)
    torque_y = ty - offset[0] * fz  # (offset x f)_y = offset_z fx - offset_x fz
    theta = POSE0[2] + torque_y / ROTATION_STIFFNESS
    c, s = math.cos(theta), math.sin(theta)
    x = POSE0[0] + (c * fx + s * fz) / TRANSLATION_STIFFNESS
    z = POSE0[1] + (-s * fx + c * fz) / TRANSLATION_STIFFNESS
    np.testing.assert_allclose(poses[-1], [x, z, theta], atol=1e-5)
    assert abs(theta - POSE0[2]) > 0.01  # the torque moved it: the check is not vacuous


def test_the_twist_never_exceeds_xi():
    far = np.append(POSE0 + [1.0, -1.0, 1.0], 1.0)
    t, poses, twists = _run(far, [5.0, -5.0, 0.0, -100.0, 0.0, 100.0], duration=1.0)
    assert np.all(np.abs(twists) <= XI + 1e-12)
    # Every component saturated at some point (else the bound was never tested).
    np.testing.assert_allclose(np.max(np.abs(twists), axis=0), XI)
