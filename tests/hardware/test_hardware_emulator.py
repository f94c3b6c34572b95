"""The robot side of the protocol: PhriCommandReceiver, PhriStatusSender, emulate-robot."""

import logging
import math

import numpy as np
from drake import lcmt_force_torque, lcmt_robot_state
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmInterfaceSystem, LcmSubscriberSystem

from drake_phri.hardware import lcm_messages as m
from drake_phri.hardware.command_receiver import PhriCommandReceiver
from drake_phri.hardware.lcm_raw import RawLcmHistorySerializer
from drake_phri.hardware.status_sender import PhriStatusSender

XI = [0.1, 0.1, 0.2]
TIMEOUT = 0.1


def _receiver_rig():
    lcm = DrakeLcm("memq://")
    builder = DiagramBuilder()
    interface = builder.AddSystem(LcmInterfaceSystem(lcm))
    subscriber = builder.AddSystem(LcmSubscriberSystem("CMD", RawLcmHistorySerializer(), interface))
    receiver = builder.AddSystem(PhriCommandReceiver(XI, TIMEOUT, period=0.0025))
    builder.Connect(subscriber.get_output_port(), receiver.GetInputPort("command_bytes"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()

    def out():
        return (
            receiver.GetOutputPort("ee_velocity_command")
            .Eval(receiver.GetMyContextFromRoot(context))
            .copy()
        )

    return lcm, simulator, context, receiver, out


def test_command_receiver_tracks_valid_commands_and_drops_bad_ones(caplog):
    lcm, simulator, context, receiver, out = _receiver_rig()
    np.testing.assert_array_equal(out(), 0.0)  # nothing received: hold still
    lcm.Publish("CMD", m.encode_twist_command(1000, [0.05, -0.02, 0.1]))
    simulator.AdvanceTo(0.01)
    np.testing.assert_allclose(out(), [0.05, -0.02, 0.1], atol=1e-7)
    with caplog.at_level(logging.WARNING, logger="drake_phri.robot"):
        for k, bad in enumerate(
            [
                m.encode_twist_command(2000, [0.05, math.nan, 0.1]),
                m.encode_twist_command(3000, [0.5, 0.0, 0.0]),  # beyond xi
                m.encode_twist_command(4000, [0.0, 0.0, 0.0])[:-1],
                m.encode_twist_command(500, [0.0, 0.0, 0.0]),  # older utime
                m.encode_robot_status(5000, [0.6, 0.9, 0.0]),  # wrong entries
            ]
        ):
            lcm.Publish("CMD", bad)
            simulator.AdvanceTo(0.01 + 0.005 * (k + 1))
            # The last valid command still holds (it is younger than the timeout).
            np.testing.assert_allclose(out(), [0.05, -0.02, 0.1], atol=1e-7)
    state = receiver.command_state(receiver.GetMyContextFromRoot(context))
    assert state.num_rejected == 5
    assert sum("command rejected" in r.getMessage() for r in caplog.records) == 5


def test_command_receiver_watchdog_zeroes_after_command_timeout(caplog):
    lcm, simulator, context, receiver, out = _receiver_rig()
    lcm.Publish("CMD", m.encode_twist_command(1000, [0.05, 0.0, -0.2]))
    simulator.AdvanceTo(0.01)
    t_receipt = receiver.command_state(receiver.GetMyContextFromRoot(context)).receipt_time
    with caplog.at_level(logging.WARNING, logger="drake_phri.robot"):
        simulator.AdvanceTo(t_receipt + TIMEOUT - 0.001)
        np.testing.assert_allclose(out(), [0.05, 0.0, -0.2], atol=1e-7)
        simulator.AdvanceTo(t_receipt + TIMEOUT + 0.001)
        np.testing.assert_array_equal(out(), 0.0)
        simulator.AdvanceTo(t_receipt + TIMEOUT + 0.01)
    assert any("zero twist" in r.getMessage() for r in caplog.records)
    lcm.Publish("CMD", m.encode_twist_command(2000, [0.0, 0.1, 0.0]))
    simulator.AdvanceTo(context.get_time() + 0.005)
    np.testing.assert_allclose(out(), [0.0, 0.1, 0.0], atol=1e-7)


def test_status_sender_messages_decode_to_the_inputs():
    sender = PhriStatusSender()
    context = sender.CreateDefaultContext()
    context.SetTime(1.234567)
    pose, wrench = [0.61, 0.95, -0.04], [0.1, -0.3, 0.02, 1.0, -2.0, -9.5]
    sender.GetInputPort("ee_pose").FixValue(context, pose)
    sender.GetInputPort("wrist_wrench").FixValue(context, wrench)
    sender.GetInputPort("ball_measurement").FixValue(context, [0.42, -0.1, 1.0])
    status = sender.GetOutputPort("robot_status").Eval(context)
    assert isinstance(status, lcmt_robot_state)
    d = m.decode_robot_status(status.encode())
    assert d.utime == 1234567
    np.testing.assert_array_equal(d.values, np.float32(pose).astype(float))
    message = sender.GetOutputPort("wrist_wrench").Eval(context)
    assert isinstance(message, lcmt_force_torque)
    np.testing.assert_array_equal(m.decode_wrist_wrench(message.encode()).values, wrench)
    ball = sender.GetOutputPort("ball_measurement").Eval(context)
    np.testing.assert_allclose(
        m.decode_ball_measurement(ball.encode()).values, [0.42, -0.1, 1.0], atol=1e-7
    )
    # A vision dropout goes out as valid = 0 with zeros, as the protocol says.
    sender.GetInputPort("ball_measurement").FixValue(context, [0.42, -0.1, 0.0])
    ball = sender.GetOutputPort("ball_measurement").Eval(context)
    assert list(ball.joint_position) == [0.0, 0.0, 0.0]


def test_status_sender_sends_the_encoders_bytes():
    """One encoder: PhriStatusSender's messages are lcm_messages.encode_*'s bytes."""
    sender = PhriStatusSender()
    context = sender.CreateDefaultContext()
    context.SetTime(2.5)
    pose, wrench = [0.61, 0.95, math.nan], [0.1, -0.3, 0.02, 1.0, -2.0, -9.5]
    sender.GetInputPort("ee_pose").FixValue(context, pose)
    sender.GetInputPort("wrist_wrench").FixValue(context, wrench)
    for ball, sent in (([0.42, -0.1, 1.0], [0.42, -0.1, 1.0]), ([0.4, 0.1, 0.0], [0, 0, 0])):
        sender.GetInputPort("ball_measurement").FixValue(context, ball)
        out = {name: sender.GetOutputPort(name).Eval(context).encode() for name in
               ("robot_status", "wrist_wrench", "ball_measurement")}
        assert out["robot_status"] == m.encode_robot_status(2_500_000, pose)
        assert out["wrist_wrench"] == m.encode_wrist_wrench(2_500_000, wrench)
        assert out["ball_measurement"] == m.encode_ball_measurement(2_500_000, sent)


def test_emulate_robot_exits_2_with_one_line_when_lcm_cannot_open_the_bus(capsys, monkeypatch):
    """A valid URL the host cannot serve (e.g. no multicast route: DrakeLcm raises): exit 2
    and one line naming lcm.url, not a traceback."""
    from drake_phri import cli
    from drake_phri.hardware import emulator

    def unopenable(url):
        raise RuntimeError("LCM self test failed!!\nCheck your routing tables and firewall")

    monkeypatch.setattr(emulator, "DrakeLcm", unopenable)
    assert cli.main(["emulate-robot", "--scenario", "hardware_pr2", "--duration", "1"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [
        "drake-phri emulate-robot: lcm.url 'udpm://239.241.129.92:20185?ttl=0': LCM cannot "
        "open the bus (LCM self test failed!!)"
    ]


def test_emulate_robot_refuses_a_nan_duration_or_an_infinite_realtime_rate(capsys, monkeypatch):
    from drake_phri import cli
    from drake_phri.hardware import emulator

    def no_bus(url):
        raise AssertionError("the bus was opened for a bad option")

    monkeypatch.setattr(emulator, "DrakeLcm", no_bus)
    base = ["emulate-robot", "--scenario", "hardware_pr2"]
    assert cli.main(base + ["--duration", "nan"]) == 2
    assert "--duration must be > 0 s" in capsys.readouterr().err
    assert cli.main(base + ["--realtime-rate", "inf"]) == 2
    assert "--realtime-rate a finite number > 0" in capsys.readouterr().err
