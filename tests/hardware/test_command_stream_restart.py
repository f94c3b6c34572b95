"""The robot side accepts a restarted controller: run-hardware's command utime counts
from 0 at every run (each process, each collection episode of train), so "later than
the last" alone made a robot that had heard one run reject every command of the next,
holding still while the controller believed it moved (docs/hardware_protocol.md,
'What the robot must do')."""

import logging

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmInterfaceSystem, LcmSubscriberSystem

from drake_phri.hardware import lcm_messages as m
from drake_phri.hardware.command_receiver import PhriCommandReceiver
from drake_phri.hardware.lcm_raw import RawLcmHistorySerializer

XI = [0.1, 0.1, 0.2]
TIMEOUT = 0.1  # s, command_timeout
PERIOD = 0.005  # s, the controller's command period


class Robot:
    """A PhriCommandReceiver behind a memq bus, stepped by hand (no wall clock)."""

    def __init__(self):
        self.lcm = DrakeLcm("memq://")
        builder = DiagramBuilder()
        interface = builder.AddSystem(LcmInterfaceSystem(self.lcm))
        subscriber = builder.AddSystem(
            LcmSubscriberSystem("CMD", RawLcmHistorySerializer(), interface)
        )
        self.receiver = builder.AddSystem(PhriCommandReceiver(XI, TIMEOUT, period=0.0025))
        builder.Connect(subscriber.get_output_port(), self.receiver.GetInputPort("command_bytes"))
        self.simulator = Simulator(builder.Build())
        self.context = self.simulator.get_mutable_context()

    def twist(self) -> np.ndarray:
        own = self.receiver.GetMyContextFromRoot(self.context)
        return self.receiver.GetOutputPort("ee_velocity_command").Eval(own).copy()

    def run(self, utime0: int, twist, seconds: float) -> list[np.ndarray]:
        """A controller run: commands every PERIOD from utime0; the twists tracked."""
        tracked = []
        for k in range(int(round(seconds / PERIOD))):
            self.lcm.Publish("CMD", m.encode_twist_command(utime0 + int(k * PERIOD * 1e6), twist))
            self.simulator.AdvanceTo(self.context.get_time() + PERIOD)
            tracked.append(self.twist())
        return tracked

    def wait(self, seconds: float) -> None:
        self.simulator.AdvanceTo(self.context.get_time() + seconds)


def test_a_restarted_controller_is_followed_after_the_watchdog(caplog):
    robot = Robot()
    first = robot.run(0, [0.05, 0.0, 0.0], 1.0)  # run 1: utime 0 .. 995,000 us
    np.testing.assert_allclose(first[-1], [0.05, 0.0, 0.0], atol=1e-7)
    robot.wait(0.3)  # run-hardware exits; the watchdog holds the robot still
    np.testing.assert_array_equal(robot.twist(), 0.0)
    with caplog.at_level(logging.INFO, logger="drake_phri.robot"):
        second = robot.run(0, [0.0, 0.08, 0.0], 0.5)  # run 2: utime from 0 again
    # Followed from its first command on (it was rejected for ever: utime not increasing).
    np.testing.assert_allclose(second[0], [0.0, 0.08, 0.0], atol=1e-7)
    np.testing.assert_allclose(second[-1], [0.0, 0.08, 0.0], atol=1e-7)
    state = robot.receiver.command_state(robot.receiver.GetMyContextFromRoot(robot.context))
    assert state.num_rejected == 0
    assert any("new command stream" in r.getMessage() for r in caplog.records)


def test_an_old_command_inside_a_live_stream_is_still_dropped():
    """While commands arrive (watchdog not fired) an older utime is a replay: dropped;
    a restart that comes sooner than command_timeout is followed once the watchdog has
    fired, command_timeout after the last valid command of the old stream."""
    robot = Robot()
    robot.run(1_000_000, [0.05, 0.0, 0.0], 0.5)
    robot.lcm.Publish("CMD", m.encode_twist_command(1_100_000, [0.0, 0.0, 0.2]))  # replay
    robot.wait(PERIOD)
    np.testing.assert_allclose(robot.twist(), [0.05, 0.0, 0.0], atol=1e-7)
    # The controller restarts at once (utime from 0): rejected until the watchdog fires.
    tracked = robot.run(0, [0.0, 0.08, 0.0], 0.3)
    followed = [k for k, twist in enumerate(tracked) if np.allclose(twist, [0.0, 0.08, 0.0])]
    assert followed, "the restarted controller was never followed"
    k0 = followed[0]
    assert followed == list(range(k0, len(tracked)))
    # Rejected for about command_timeout (0.1 s of the robot's clock); meanwhile the
    # last valid twist holds (it is younger than the timeout) or zero, nothing else.
    assert TIMEOUT - 2 * PERIOD <= (k0 + 1) * PERIOD <= TIMEOUT + 3 * PERIOD, k0
    for twist in tracked[:k0]:
        assert np.allclose(twist, [0.05, 0.0, 0.0]) or np.all(twist == 0.0), twist
