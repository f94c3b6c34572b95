"""make_hardware_station over a real DrakeLcm (memq://) bus, within one process."""

import logging
import math

import numpy as np
import pytest
from drake import lcmt_robot_state
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from drake_phri.hardware import lcm_messages as m
from drake_phri.hardware.hardware_station import (
    OUTPUT_PORTS,
    RECEIVER_NAME,
    make_hardware_station,
)
from drake_phri.station.scenario import Scenario, ScenarioError, load_scenario

POSE = [0.62, 0.91, 0.03]
WRENCH = [0.1, -0.4, 0.0, 2.0, 0.5, -10.0]
ACTION = [0.05, -0.02, 0.1]


class Rig:
    """The hardware station in a Simulator, a fake robot publishing on the same bus."""

    def __init__(self, scenario=None):
        self.scenario = scenario or Scenario()
        self.lcm = DrakeLcm("memq://")
        self.station = make_hardware_station(self.scenario, self.lcm)
        self.commands = []  # (utime, twist)
        self.lcm.Subscribe(self.scenario.lcm.command_channel, self._on_command)
        self.simulator = Simulator(self.station)
        self.context = self.simulator.get_mutable_context()
        self.station.GetInputPort("ee_velocity_command").FixValue(self.context, ACTION)
        self.utime = 0

    def _on_command(self, data):
        d = m.decode_twist_command(data, self.scenario.command_limits.max_velocity)
        self.commands.append((d.utime, d.values))

    def publish(self, status=None, wrench=None, ball=None, utime=None):
        if utime is not None:
            self.utime = utime
        ch = self.scenario.lcm
        if status is not None:
            self.lcm.Publish(ch.status_channel, status)
        if wrench is not None:
            self.lcm.Publish(ch.wrench_channel, wrench)
        if ball is not None:
            self.lcm.Publish(ch.ball_channel, ball)

    def good(self, pose=POSE, wrench=WRENCH):
        utime = self.utime + 10_000
        self.publish(
            m.encode_robot_status(utime, pose), m.encode_wrist_wrench(utime, wrench), utime=utime
        )

    def advance(self, dt, status_every=0.01):
        """Advances dt seconds; with status_every, a good status each that many seconds."""
        end = self.context.get_time() + dt
        while self.context.get_time() < end - 1e-9:
            if status_every:
                self.good()
            step = status_every or (end - self.context.get_time())
            self.simulator.AdvanceTo(min(end, self.context.get_time() + step))
        self.lcm.HandleSubscriptions(0)

    def out(self, name):
        return self.station.GetOutputPort(name).Eval(self.context).copy()

    def events(self):
        receiver = self.station.GetSubsystemByName(RECEIVER_NAME)
        state = receiver.GetOutputPort("status_events").Eval(
            receiver.GetMyContextFromRoot(self.context)
        )
        return list(state.events)


def test_ports_are_exactly_the_design_ports_plus_status_age():
    station = make_hardware_station(Scenario(), DrakeLcm("memq://"))
    inputs = [station.get_input_port(i).get_name() for i in range(station.num_input_ports())]
    outputs = [station.get_output_port(i).get_name() for i in range(station.num_output_ports())]
    assert inputs == ["ee_velocity_command"]
    assert (
        outputs
        == list(OUTPUT_PORTS)
        == [
            "ee_pose",
            "wrist_wrench",
            "ball_measurement",
            "status_age",
        ]
    )
    sizes = [station.get_output_port(i).size() for i in range(4)]
    assert sizes == [3, 6, 3, 1]
    assert station.get_input_port(0).size() == 3


def test_status_flows_to_the_ports_and_commands_are_resent_at_command_rate():
    rig = Rig()
    assert rig.out("status_age")[0] == math.inf  # nothing received yet
    # No measurement is not a zero measurement.
    assert np.all(np.isnan(rig.out("ee_pose"))) and np.all(np.isnan(rig.out("wrist_wrench")))
    np.testing.assert_array_equal(rig.out("ball_measurement"), [np.nan, np.nan, 0.0])
    rig.advance(0.5)
    rig.publish(ball=m.encode_ball_measurement(1, [0.3, -0.1, 1]))
    rig.advance(0.1)
    np.testing.assert_array_equal(rig.out("ee_pose"), np.float32(POSE).astype(float))
    np.testing.assert_array_equal(rig.out("wrist_wrench"), WRENCH)
    np.testing.assert_array_equal(rig.out("ball_measurement"), np.float32([0.3, -0.1, 1.0]))
    assert 0.0 <= rig.out("status_age")[0] <= 0.01 + 1e-9

    utimes = np.array([u for u, _ in rig.commands])
    # One command every 1/command_rate s of station time, from t = 0.
    assert utimes[0] == 0
    assert set(np.diff(utimes)) == {int(1e6 / rig.scenario.lcm.command_rate)}
    assert len(utimes) >= 0.6 * rig.scenario.lcm.command_rate
    # Before the first status the command is zero; once status flows it is the input.
    assert np.all(rig.commands[0][1] == 0.0)
    np.testing.assert_allclose(rig.commands[-1][1], ACTION, atol=1e-7)


def test_ball_dropout_and_ball_silence_hold_the_last_d_with_valid_zero():
    rig = Rig()
    rig.publish(ball=m.encode_ball_measurement(1, [0.4, 0.2, 1]))
    rig.advance(0.05)
    rig.publish(ball=m.encode_ball_measurement(2, [0.0, 0.0, 0]))
    rig.advance(0.05)
    np.testing.assert_allclose(rig.out("ball_measurement"), [0.4, 0.2, 0.0], atol=1e-7)
    rig.publish(ball=m.encode_ball_measurement(3, [0.45, 0.1, 1]))
    rig.advance(0.05)
    assert rig.out("ball_measurement")[2] == 1.0
    rig.advance(rig.scenario.lcm.ball_timeout + 0.05)
    np.testing.assert_allclose(rig.out("ball_measurement"), [0.45, 0.1, 0.0], atol=1e-7)
    assert any(e.channel == "ball_measurement" and e.reason == "stale" for e in rig.events())
    assert rig.out("status_age")[0] < 0.02  # the ball does not make the robot stale


@pytest.mark.parametrize(
    "bad,reason",
    [
        (m.encode_robot_status(10**9, [math.nan, 0.9, 0.0]), "non_finite"),
        (m.encode_robot_status(10**9, [0.6, 0.9, 0.0])[:-3], "truncated"),
        (m.encode_robot_status(10**9, [0.6, 0.9, 3.0]), "out_of_range"),
        (m.encode_wrist_wrench(10**9, np.zeros(6)), "foreign_type"),
    ],
    ids=["nan", "truncated", "out_of_range", "foreign"],
)
def test_bad_status_gives_zero_command_and_a_logged_event(bad, reason, caplog):
    rig = Rig()
    rig.advance(0.2)
    n = len(rig.commands)
    np.testing.assert_allclose(rig.commands[-1][1], ACTION, atol=1e-7)
    with caplog.at_level(logging.WARNING, logger="drake_phri.hardware"):
        rig.publish(status=bad, utime=rig.utime)
        rig.advance(0.05, status_every=0)  # no exception out of the Simulator
    assert rig.out("status_age")[0] == math.inf
    after = rig.commands[n + 1 :]
    assert after and all(np.all(c == 0.0) for _, c in after)
    assert [(e.channel, e.reason) for e in rig.events()] == [("robot_status", reason)]
    assert any(reason in r.getMessage() for r in caplog.records)
    # The last valid pose is held (not the bad one).
    np.testing.assert_array_equal(rig.out("ee_pose"), np.float32(POSE).astype(float))
    # A valid status restores the command.
    rig.advance(0.05)
    np.testing.assert_allclose(rig.commands[-1][1], ACTION, atol=1e-7)
    assert rig.events()[-1].reason == "recovered"


def test_status_repeated_or_going_back_in_time_is_not_fresh():
    rig = Rig()
    rig.advance(0.1)
    old = rig.utime
    # The same bytes again and again (a stuck bridge) do not refresh the status.
    status = m.encode_robot_status(old, POSE)
    wrench = m.encode_wrist_wrench(old, WRENCH)
    for _ in range(30):
        rig.publish(status, wrench, utime=old)
        rig.simulator.AdvanceTo(rig.context.get_time() + 0.01)
    rig.lcm.HandleSubscriptions(0)
    assert rig.out("status_age")[0] > rig.scenario.lcm.status_timeout
    assert np.all(rig.commands[-1][1] == 0.0)
    assert ("robot_status", "stale") in [(e.channel, e.reason) for e in rig.events()]
    # An earlier utime with other content is rejected.
    rig.publish(m.encode_robot_status(old - 5, [0.5, 0.9, 0.0]), utime=old)
    rig.advance(0.02, status_every=0)
    assert rig.events()[-1].reason == "old_utime"


def test_silence_gives_zero_commands_after_status_timeout():
    rig = Rig()
    rig.advance(0.3)
    t_last = rig.context.get_time() - 0.01  # receipt time of the last status
    rig.advance(0.3, status_every=0)
    timeout = rig.scenario.lcm.status_timeout
    late = [(u, c) for u, c in rig.commands if u * 1e-6 > t_last + timeout + 0.01]
    early = [(u, c) for u, c in rig.commands if t_last < u * 1e-6 < t_last + timeout - 0.01]
    assert late and all(np.all(c == 0.0) for _, c in late)
    assert early and all(np.allclose(c, ACTION, atol=1e-7) for _, c in early)


def test_default_scenario_file_and_bad_lcm_config():
    scenario = load_scenario("diagrams/hardware_pr2.yaml")
    assert scenario.hardware
    assert scenario.lcm.url.startswith("udpm://239.241.129.92:20185")
    assert "ttl=0" in scenario.lcm.url
    bad = Scenario()
    bad.lcm.command_rate = 50.0
    with pytest.raises(ScenarioError, match="lcm.command_rate"):
        make_hardware_station(bad, DrakeLcm("memq://"))
    bad = Scenario()
    bad.lcm.ball_channel = bad.lcm.status_channel
    with pytest.raises(ScenarioError, match="channel"):
        make_hardware_station(bad, DrakeLcm("memq://"))


def test_command_message_is_a_plain_lcmt_robot_state():
    rig = Rig()
    raw = []
    rig.lcm.Subscribe(rig.scenario.lcm.command_channel, raw.append)
    rig.advance(0.05)
    message = lcmt_robot_state.decode(raw[-1])
    assert message.joint_name == ["x_dot", "z_dot", "theta_dot"]
    assert message.num_joints == 3


def test_bad_message_right_before_a_good_one_is_still_logged():
    rig = Rig()
    rig.advance(0.1)
    rig.publish(status=m.encode_robot_status(rig.utime + 1, [math.nan, 0.9, 0.0]))
    rig.simulator.AdvanceTo(rig.context.get_time() + 0.001)  # taken in, no receiver tick yet
    rig.good()
    rig.advance(0.01, status_every=0)
    assert [e.reason for e in rig.events()] == ["non_finite", "recovered"]
    assert rig.out("status_age")[0] < 0.01


def test_a_garbage_future_utime_is_rejected_and_does_not_lock_the_channel_out():
    rig = Rig()
    rig.advance(0.1)
    rig.publish(status=m.encode_robot_status(rig.utime + 10**12, POSE))  # 11.6 days ahead
    rig.advance(0.005, status_every=0)
    assert [(e.channel, e.reason) for e in rig.events()] == [("robot_status", "bad_utime")]
    rig.advance(0.1)  # the robot's normal messages are accepted again
    assert rig.events()[-1].reason == "recovered"
    assert rig.out("status_age")[0] < 0.02
    np.testing.assert_allclose(rig.commands[-1][1], ACTION, atol=1e-7)


def _ages(rig, seconds):
    """Advances with a good status every 10 ms; status_age after each step."""
    ages = []
    end = rig.context.get_time() + seconds
    while rig.context.get_time() < end - 1e-9:
        rig.advance(0.01)
        ages.append(rig.out("status_age")[0])
    return np.array(ages)


def test_one_outlier_inside_the_lead_does_not_lock_out_the_real_stream():
    """A status 0.9 s ahead is inside the 1 s lead and accepted; every real status after
    it is older. They used to be rejected until the real clock passed the outlier (0.9 s:
    the channel went stale, the run exited 3). Now REANCHOR_COUNT of them, consistent
    with each other and later than the status before the outlier, re-anchor the channel:
    zero commands for a few messages, never stale."""
    from drake_phri.hardware.status_receiver import REANCHOR_COUNT

    rig = Rig()
    rig.advance(0.1)
    rig.publish(status=m.encode_robot_status(rig.utime + 900_000, POSE))
    rig.advance(0.005, status_every=0)  # taken in before the next status replaces it
    ages = _ages(rig, 0.5)
    reasons = [e.reason for e in rig.events()]
    assert reasons == ["old_utime"] * (REANCHOR_COUNT - 1) + ["reanchored"], reasons
    held_off = np.sum(~np.isfinite(ages)) * 0.01
    assert held_off <= REANCHOR_COUNT * 0.01 + 1e-9
    assert np.all(ages[np.isfinite(ages)] < rig.scenario.lcm.status_timeout)
    np.testing.assert_allclose(rig.commands[-1][1], ACTION, atol=1e-7)
    # an older replay (before the status preceding the last accepted) never re-anchors
    before = rig.utime - 50_000
    for k in range(2 * REANCHOR_COUNT):
        rig.publish(status=m.encode_robot_status(before + k, POSE))
        rig.advance(0.005, status_every=0)
    assert {e.reason for e in rig.events()[REANCHOR_COUNT:]} == {"old_utime"}


def test_a_sender_clock_that_really_jumped_is_followed_after_a_few_messages():
    """Every message from some point on runs 5 s ahead: after REANCHOR_COUNT of them the
    channel takes the new clock ('reanchored') and the status is fresh again."""
    from drake_phri.hardware.status_receiver import REANCHOR_COUNT

    rig = Rig()
    rig.advance(0.1)
    rig.utime += 5_000_000
    rig.advance(0.2)
    reasons = [e.reason for e in rig.events() if e.channel == "robot_status"]
    assert reasons == ["bad_utime"] * (REANCHOR_COUNT - 1) + ["reanchored"], reasons
    assert rig.out("status_age")[0] < 0.02
    np.testing.assert_allclose(rig.commands[-1][1], ACTION, atol=1e-7)


def test_the_closed_loop_on_the_hardware_station_wires_status_age_into_the_safety_filter():
    from drake_phri.experiments.closed_loop import build_closed_loop

    scenario = Scenario()
    scenario.hardware = True
    scenario.lcm.url = "memq://"  # a bus of its own: no robot ever answers
    loop = build_closed_loop(scenario, "pd")
    assert loop.station.HasOutputPort("status_age")  # make_station built the LCM interface
    simulator = Simulator(loop.diagram)
    simulator.AdvanceTo(0.6)
    context = loop.safety_filter.GetMyContextFromRoot(simulator.get_context())
    # STALE (not NON_FINITE): the filter sees the station's status_age.
    assert loop.safety_filter.GetOutputPort("safety_status").Eval(context)[0] == 3
    np.testing.assert_array_equal(
        loop.safety_filter.GetOutputPort("ee_velocity_command").Eval(context), 0.0
    )
