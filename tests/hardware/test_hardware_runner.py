"""`drake-phri run-hardware` as a real process against a scripted robot on udpm LCM."""

import io
import math
import time
import zipfile

import numpy as np
import pytest
from hardware_rig import (
    CommandListener,
    ScriptedRobot,
    drake_phri,
    finish,
    make_test_policy,
    scenario_file,
    wait_for,
)
from pydrake.systems.analysis import Simulator

from drake_phri.hardware import lcm_messages as m
from drake_phri.hardware.decision_log import load_hardware_log
from drake_phri.hardware.runner import EXIT_FORCE_STOP, EXIT_TERMINATED
from drake_phri.systems.ball_pd_controller import BallPDController
from drake_phri.systems.safety_filter import SafetyStatus


def _first_command_after(utimes, twists, t):
    index = int(np.searchsorted(utimes, t * 1e6, side="right"))
    return twists[index] if index < len(utimes) else None


def _inject_until_answered(robot, channel, data, timeout=30.0):
    """Injects `data` on `channel` until the runner answers it with a zero twist. The bus
    keeps one pending message per channel, so a runner slowed by a loaded machine may read
    the next good message first; the message is then sent again (after 1 s without an
    answer)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        n = len(robot.commands)
        robot.inject(channel, data)
        if wait_for(lambda n=n: any(not np.any(c[1]) for c in robot.commands[n:]), 1.0):
            return
    raise AssertionError(f"the runner never answered the message injected on {channel}")


def _wait_for_motion(robot, count=30, timeout=30.0):
    """True once the runner has sent `count` non-zero twists again (30 = 0.15 s at the
    scripted robot's 200 Hz)."""
    n = len(robot.commands)
    return wait_for(lambda: sum(bool(np.any(c[1])) for c in robot.commands[n:]) >= count,
                    timeout)


def _offline_ball_pd(scenario, states):
    """BallPDController decisions for the logged states, one control period apart."""
    controller = BallPDController(
        scenario.control_period,
        scenario.command_limits.max_velocity,
        plank_travel=scenario.plank.length,
        hollow_ball=scenario.ball.hollow,
    )
    context = controller.CreateDefaultContext()
    simulator = Simulator(controller, context)
    actions = []
    for k, state in enumerate(states):
        controller.GetInputPort("state").FixValue(context, state)
        simulator.AdvanceTo(k * scenario.control_period + 1e-6)  # the update at k T
        actions.append(controller.GetOutputPort("action").Eval(context).copy())
    return np.array(actions)


def _policy_with_xi(tmp_path, name, xi):
    """make_test_policy's file (tmp_path/good.npz) and a copy recording the action bounds
    `xi` instead (checksums recomputed, so only the xi check can refuse it)."""
    return _policy_with_setting(tmp_path, name, "xi", list(xi))


def _policy_with_setting(tmp_path, name, key, value):
    """make_test_policy's file and a copy recording settings[key] = value instead."""
    from drake_phri.learning import artifacts

    arrays, meta = artifacts.load_npz(make_test_policy(tmp_path / "good.npz"), "policy")
    meta["settings"][key] = value
    path = tmp_path / f"{name}.npz"
    artifacts.save_npz(path, "policy", arrays, meta)
    return path


def test_bad_status_gives_zero_commands_and_events_and_force_latches_a_stop(tmp_path):
    scenario, path = scenario_file(tmp_path, 1)
    ch = scenario.lcm
    robot = ScriptedRobot(scenario)
    robot.start()
    log = tmp_path / "hw.npz"
    # 12 s leaves room for the injections below (each waits for the runner's answer)
    # when a loaded 2-core machine slows the subprocess's start-up and its bus reads.
    runner = drake_phri(
        "run-hardware", "--controller", "ball_pd", "--scenario", str(path),
        "--duration", "12", "--log", str(log),
    )  # fmt: skip
    try:
        assert wait_for(lambda: len(robot.commands) > 60, 30), "runner never commanded"
        for bad in (
            m.encode_robot_status(1, [math.nan, 0.9, 0.0]),
            m.encode_robot_status(1, [0.6, 0.9, 0.0])[:-2],
            m.encode_robot_status(1, [0.6, 7.0, 0.0]),
        ):
            _inject_until_answered(robot, ch.status_channel, bad)
            assert _wait_for_motion(robot), "commands never resumed after a bad status"
        # One valid wrench message with |f| = 100 N > max_wrist_force, then normal again.
        _inject_until_answered(
            robot, ch.wrench_channel, lambda u: m.encode_wrist_wrench(u, [0, 0, 0, 0, 0, -100])
        )
        code, out, err = finish(runner, 30)
    finally:
        robot.stop()
    assert code == EXIT_FORCE_STOP, err  # not "done": the run ended in a latched stop
    assert "FORCE_STOP latched" in err and "Traceback" not in err
    arrays, meta = load_hardware_log(log)
    assert meta["exit"] == "force_stop"
    events = meta["events"]
    # Every row and event carries its wall-clock time (s since the log opened).
    assert np.all(np.diff(arrays["wall_time"]) > 0) and arrays["wall_time"][0] >= 0
    assert all(e["wall_time"] >= 0 for e in events)
    status_events = [e["reason"] for e in events if e["source"] == "robot_status"]
    # The scripted robot shares a loaded machine with the runner: when its thread is
    # starved past the silence timeout the runner rightly reports 'stale' (and its
    # recovery); those are not the injections checked here.
    for i in reversed([i for i, r in enumerate(status_events) if r == "stale"]):
        del status_events[i : i + 2]
    # A bad status is sent again when a loaded machine's runner read a later one first
    # (_inject_until_answered), so each kind may come more than once, each recovered.
    rejections, answers = status_events[0::2], status_events[1::2]
    assert answers == ["recovered"] * len(rejections), events
    kinds = [r for i, r in enumerate(rejections) if i == 0 or rejections[i - 1] != r]
    assert kinds == ["non_finite", "truncated", "out_of_range"], events
    rejected = [e for e in events if e["source"] == "robot_status"
                and e["reason"] not in ("recovered", "stale")]  # fmt: skip
    utimes, twists = robot.arrays()
    assert robot.bad == 0
    assert np.all(np.diff(utimes) > 0)
    status_log = [e for e in events if e["source"] == "robot_status"]
    for event in rejected:  # the next command after each rejection is zero ...
        answer = status_log[status_log.index(event) + 1]
        if answer["t"] == event["t"]:
            # ... unless a runner behind a loaded machine read a valid status in the same
            # step: its command then rests on that newer status.
            continue
        np.testing.assert_array_equal(_first_command_after(utimes, twists, event["t"]), 0.0)
    # ... and commands resume in between (the ball controller is active).
    t0, t1 = rejected[0]["t"], rejected[1]["t"]
    between = twists[(utimes > (t0 + 0.05) * 1e6) & (utimes < (t1 - 0.01) * 1e6)]
    assert len(between) and np.any(between != 0.0)
    # The force stop: from its event on, every command is zero, to the end of the run.
    stop = [e for e in events if e["source"] == "safety_filter" and e["reason"] == "FORCE_STOP"]
    assert len(stop) == 1, events
    after = twists[utimes > stop[0]["t"] * 1e6]
    assert len(after) > 100 and np.all(after == 0.0)
    rows_after = arrays["t"] >= stop[0]["t"]
    assert np.all(arrays["safety_status"][rows_after] == SafetyStatus.FORCE_STOP)
    assert np.all(arrays["commands"][rows_after] == 0.0)
    assert "FORCE_STOP" in err  # also in the process's log output
    # Transitions before the stop: the logged actions are what the controller computes.
    np.testing.assert_allclose(
        arrays["actions"], _offline_ball_pd(scenario, arrays["states"]), atol=1e-9
    )


def test_silent_robot_zero_commands_then_exit_with_a_stale_message(tmp_path):
    scenario, path = scenario_file(tmp_path, 2)
    robot = ScriptedRobot(scenario)
    robot.start()
    log = tmp_path / "hw.npz"
    runner = drake_phri(
        "run-hardware", "--controller", "ball_pd", "--scenario", str(path),
        "--duration", "60", "--log", str(log),
    )  # fmt: skip
    try:
        assert wait_for(lambda: len(robot.commands) > 100, 30), "runner never commanded"
        robot.silence()
        code, out, err = finish(runner, 30)
        time.sleep(0.1)
    finally:
        robot.stop()
    assert code == 3, err
    assert "robot status went stale" in err
    arrays, meta = load_hardware_log(log)
    assert meta["exit"] == "robot_silent"
    status = [e for e in meta["events"] if e["source"] == "robot_status"]
    # The silence is the last stale event, never recovered (a scripted robot starved on a
    # loaded machine may have gone stale and recovered before it).
    assert status and status[-1]["reason"] == "stale", status
    stale = status[-1:]
    last_valid = stale[0]["t"] - stale[0]["age"]  # runner clock
    utimes, twists = robot.arrays()
    nonzero = utimes[np.any(twists != 0.0, axis=1)]
    assert len(nonzero) > 50
    assert nonzero[-1] * 1e-6 >= last_valid - 0.05  # the controller acted until the silence
    # Zero commands from the moment the status went stale (runner clock) ...
    first_zero = utimes[utimes > nonzero[-1]][0] * 1e-6
    assert first_zero - last_valid <= 0.5
    assert first_zero <= stale[0]["t"] + 1.0 / scenario.lcm.command_rate + 1e-6
    # ... to the end: the runner keeps sending zeros, then exits.
    assert np.all(twists[utimes > first_zero * 1e6] == 0.0)
    assert len(utimes[utimes > first_zero * 1e6]) >= 0.5 * scenario.lcm.command_rate


def test_truncated_edited_or_foreign_policy_file_is_a_clear_error_and_nothing_is_sent(tmp_path):
    scenario, path = scenario_file(tmp_path, 6)
    good = make_test_policy(tmp_path / "policy.npz").read_bytes()
    (tmp_path / "truncated.npz").write_bytes(good[: len(good) // 2])
    corrupted = bytearray(good)
    with zipfile.ZipFile(io.BytesIO(good)) as z:  # flip one byte inside array 'Z'
        info = z.getinfo("Z.npy")
    corrupted[info.header_offset + 30 + len(info.filename) + len(info.extra) + 200] ^= 0x01
    (tmp_path / "corrupted.npz").write_bytes(bytes(corrupted))
    with np.load(tmp_path / "policy.npz") as z:  # a consistent zip, one value changed
        entries = {name: z[name] for name in z.files}
    entries["y"] = entries["y"].copy()
    entries["y"][0] += 1.0
    np.savez(tmp_path / "edited.npz", **entries)
    np.savez(tmp_path / "foreign.npz", weights=np.ones((3, 3)))
    listener = CommandListener(scenario)
    listener.start()
    names = ["truncated", "corrupted", "edited", "foreign"]
    runners = [
        drake_phri(
            "run-hardware",
            "--policy",
            str(tmp_path / f"{name}.npz"),
            "--scenario",
            str(path),
            "--duration",
            "5",
            "--log",
            str(tmp_path / f"{name}_log.npz"),
        )  # fmt: skip
        for name in names
    ]
    try:
        results = [finish(runner, 60) for runner in runners]
        time.sleep(0.2)
    finally:
        listener.stop()
    for name, (code, _, err) in zip(names, results, strict=True):
        assert code == 2, (name, err)
        assert f"{name}.npz" in err and "nothing was sent" in err, (name, err)
        assert "Traceback" not in err, (name, err)
        assert not (tmp_path / f"{name}_log.npz").exists()
    assert "checksum" in results[2][2]  # edited: array 'y' fails its checksum
    assert listener.commands == [] and listener.bad == 0  # nothing reached the bus


def test_sigterm_sends_zero_twists_and_closes_the_log_with_its_own_exit_code(tmp_path):
    import signal

    scenario, path = scenario_file(tmp_path, 8)
    robot = ScriptedRobot(scenario)
    robot.start()
    log = tmp_path / "hw.npz"
    runner = drake_phri(
        "run-hardware", "--controller", "ball_pd", "--scenario", str(path),
        "--duration", "60", "--log", str(log),
    )  # fmt: skip
    try:
        assert wait_for(lambda: any(np.any(t != 0) for _, t in list(robot.commands)), 30), (
            "runner never commanded a motion")
        runner.send_signal(signal.SIGTERM)
        code, out, err = finish(runner, 30)
        time.sleep(0.2)
    finally:
        robot.stop()
    assert code == EXIT_TERMINATED, err
    assert "terminated (SIGTERM)" in err and "Traceback" not in err
    arrays, meta = load_hardware_log(log)
    assert meta["exit"] == "terminated" and len(arrays["t"]) >= 1
    utimes, twists = robot.arrays()
    assert np.all(twists[-5:] == 0.0)  # it stopped the robot on the way out


class _FailingController(BallPDController):
    """The ball PD controller, whose decisions raise from t = 1 s on (a bug in a policy)."""

    def __init__(self, scenario):
        super().__init__(control_period=scenario.control_period,
                         max_velocity=scenario.command_limits.max_velocity)
        self.DeclarePeriodicDiscreteUpdateEvent(scenario.control_period, 0.0, self._fail)

    def _fail(self, context, state):
        if context.get_time() >= 1.0:
            raise RuntimeError("policy bug")


def test_an_error_inside_the_loop_sends_zero_twists_and_closes_the_log(tmp_path):
    from pydrake.lcm import DrakeLcm

    from drake_phri.hardware.decision_log import DecisionLog
    from drake_phri.hardware.hardware_loop import run_on_robot

    scenario, _ = scenario_file(tmp_path, 9)
    robot = ScriptedRobot(scenario)
    robot.start()
    try:
        assert wait_for(lambda: robot.is_alive(), 5)
        log = DecisionLog(tmp_path / "hw.npz", {"source": "test"})
        result = run_on_robot(scenario, _FailingController(scenario), DrakeLcm(scenario.lcm.url),
                              log, 30.0)
        time.sleep(0.2)
    finally:
        robot.stop()
    assert result.outcome == "error" and "RuntimeError: policy bug" in result.error
    assert 0.9 <= result.t_end < 5.0
    assert "policy bug" in result.describe(scenario)
    arrays, meta = load_hardware_log(tmp_path / "hw.npz")
    assert meta["exit"] == "error" and "policy bug" in meta["error"]
    utimes, twists = robot.arrays()
    assert len(utimes) and np.all(twists[-5:] == 0.0)


def test_bad_duration_or_log_path_exits_2_before_any_traffic(tmp_path, capsys):
    from drake_phri import cli

    scenario, path = scenario_file(tmp_path, 10)
    listener = CommandListener(scenario)
    listener.start()
    try:
        base = ["run-hardware", "--controller", "ball_pd", "--scenario", str(path)]
        assert cli.main(base + ["--duration", "inf"]) == 2
        assert "--duration must be a finite number" in capsys.readouterr().err
        assert cli.main(base + ["--duration", "5", "--log", str(tmp_path)]) == 2
        assert "is a folder" in capsys.readouterr().err
    finally:
        listener.stop()
    assert listener.commands == []


def test_run_hardware_exits_2_with_one_line_when_lcm_cannot_open_the_bus(
    tmp_path, capsys, monkeypatch
):
    """A valid URL the host cannot serve (no multicast route: DrakeLcm raises "LCM self
    test failed"): exit 2 and one line naming lcm.url, no traceback, no log opened."""
    from drake_phri import cli
    from drake_phri.hardware import runner

    def unopenable(url):
        raise RuntimeError("LCM self test failed!!\nCheck your routing tables and firewall")

    monkeypatch.setattr(runner, "DrakeLcm", unopenable)
    log = tmp_path / "hw.npz"
    argv = ["run-hardware", "--controller", "pd", "--scenario", "hardware_pr2",
            "--duration", "1", "--log", str(log)]  # fmt: skip
    assert cli.main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [
        "drake-phri run-hardware: lcm.url 'udpm://239.241.129.92:20185?ttl=0': LCM cannot "
        "open the bus (LCM self test failed!!); nothing was sent"
    ]
    assert not log.exists() and not log.with_name("hw.npz.jsonl").exists()


def test_a_policy_whose_xi_exceeds_the_scenario_max_velocity_is_refused_at_load(
    tmp_path, capsys, monkeypatch
):
    """The policy's xi [0.2, 0.1, 0.2] against the scenario's command_limits.max_velocity
    [0.1, 0.1, 0.2]: it was accepted (only (0, 1] checked) and the SafetyFilter clamped
    every such action; now exit 2 with one line naming the file and 'xi', before any bus."""
    from drake_phri import cli
    from drake_phri.hardware import runner

    def no_bus(*args):
        raise AssertionError("an LCM bus was opened for a policy the scenario cannot run")

    monkeypatch.setattr(runner, "DrakeLcm", no_bus)
    # inside (0, 1], above the scenario's 0.1
    fast = _policy_with_xi(tmp_path, "fast", [0.2, 0.1, 0.2])
    log = tmp_path / "hw.npz"
    base = ["run-hardware", "--scenario", "hardware_pr2", "--duration", "1", "--log", str(log)]
    capsys.readouterr()
    assert cli.main(base + ["--policy", str(fast)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"drake-phri run-hardware: {fast}: setting 'xi' entry 0 (x_dot) "
                               "is 0.2, above the scenario's command_limits.max_velocity 0.1")
    assert not log.exists()
    # The same policy with xi inside the scenario's passes the check (and reaches the bus).
    with pytest.raises(AssertionError, match="LCM bus was opened"):
        cli.main(base + ["--policy", str(tmp_path / "good.npz")])


def test_every_run_hardware_option_has_real_help():
    import argparse

    parser = argparse.ArgumentParser()
    from drake_phri.hardware.runner import add_arguments

    add_arguments(parser)
    helps = {a.dest: a.help or "" for a in parser._actions if a.dest != "help"}
    assert "every decision and every event" in helps["log"] and ".jsonl" in helps["log"]
    assert all(len(text.split()) >= 3 for text in helps.values()), helps


@pytest.mark.parametrize("how", ["interrupted", "terminated"])
def test_ctrl_c_or_sigterm_while_waiting_for_the_robot_closes_the_log_and_sends_nothing(
    tmp_path, monkeypatch, how
):
    """The wait for the first status is inside the exit paths too: the log closes with
    its reason (it was left open, and SIGTERM's handler came only after the wait)."""
    import signal

    from hardware_rig import REPO, ConstantAction
    from pydrake.lcm import DrakeLcm

    from drake_phri.hardware import hardware_loop
    from drake_phri.hardware.decision_log import DecisionLog
    from drake_phri.station.scenario import load_scenario

    def signalled_wait(scenario, lcm, timeout):
        if how == "interrupted":
            raise KeyboardInterrupt
        signal.raise_signal(signal.SIGTERM)  # the handler raises inside the wait
        raise AssertionError("SIGTERM did not stop the wait")

    monkeypatch.setattr(hardware_loop, "wait_for_status", signalled_wait)
    scenario = load_scenario(REPO / "diagrams" / "hardware_pr2.yaml")
    scenario.lcm.url = "memq://"
    lcm = DrakeLcm("memq://")
    sent = []
    lcm.Subscribe(scenario.lcm.command_channel, sent.append)
    before = signal.getsignal(signal.SIGTERM)
    log = DecisionLog(tmp_path / "hw.npz", {"source": "test"})
    result = hardware_loop.run_on_robot(scenario, ConstantAction([0.05, 0, 0]), lcm, log, 1.0)
    lcm.HandleSubscriptions(0)
    assert result.outcome == how and result.decisions == 0
    assert "nothing was sent" in result.describe(scenario)
    assert sent == []
    _, meta = load_hardware_log(tmp_path / "hw.npz")
    assert meta["exit"] == how
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is restored


def test_evaluate_refuses_a_policy_whose_xi_exceeds_the_scenario_max_velocity(tmp_path, capsys):
    """evaluate checks the policy's xi against its scenario as run-hardware does: exit 2,
    one line naming the file and 'xi', before any trial."""
    from drake_phri import cli

    # the scenario's theta_dot bound is 0.2
    fast = _policy_with_xi(tmp_path, "fast", [0.1, 0.1, 0.3])
    capsys.readouterr()
    argv = ["evaluate", "--policy", str(fast), "--scenario", "sim_equal_partner",
            "--trials", "1", "--no-progress", "--out", str(tmp_path / "eval.json")]
    assert cli.main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"drake-phri evaluate: {fast}: setting 'xi' entry 2 (theta_dot)")
    assert not (tmp_path / "eval.json").exists()


@pytest.mark.parametrize(
    "key, value, message",
    [
        # the scenario's z_dot bound is 0.1: Q learned other bounds than the task's
        ("xi", [0.1, 0.05, 0.2], "setting 'xi' entry 1 (z_dot) is 0.05, below the "
                                 "scenario's command_limits.max_velocity 0.1"),
        # Q values periods of another length
        ("control_period", 0.5, "setting 'control_period' is 0.5 s, the scenario's "
                                "control_period is 0.25 s"),
    ],
)
@pytest.mark.parametrize("command", ["run-hardware", "evaluate"])
def test_a_policy_trained_for_another_xi_or_period_is_refused(
    tmp_path, capsys, monkeypatch, command, key, value, message
):
    """The policy file records the xi and the control period it was trained with; one that
    differs from the scenario's (a smaller xi was accepted once) is refused: exit 2 with
    one line naming the file and the setting, before any bus or trial."""
    from drake_phri import cli
    from drake_phri.hardware import runner

    def no_bus(*args):
        raise AssertionError("an LCM bus was opened for a policy the scenario cannot run")

    monkeypatch.setattr(runner, "DrakeLcm", no_bus)
    other = _policy_with_setting(tmp_path, "other", key, value)
    if command == "run-hardware":
        argv = ["run-hardware", "--scenario", "hardware_pr2", "--duration", "1",
                "--log", str(tmp_path / "hw.npz"), "--policy", str(other)]
    else:
        argv = ["evaluate", "--policy", str(other), "--scenario", "sim_equal_partner",
                "--trials", "1", "--no-progress", "--out", str(tmp_path / "eval.json")]
    capsys.readouterr()
    assert cli.main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"drake-phri {command}: {other}: {message}"), lines[0]
    assert not (tmp_path / "hw.npz").exists() and not (tmp_path / "eval.json").exists()
