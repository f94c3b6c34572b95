"""emulate-robot and run-hardware as two real processes on udpm LCM (loopback)."""

import signal
import time

import numpy as np
from hardware_rig import (
    CommandListener,
    drake_phri,
    finish,
    make_test_policy,
    scenario_file,
    wait_for,
)

from drake_phri.hardware.decision_log import load_hardware_log
from drake_phri.learning.policy import UCBPolicy


def test_emulator_and_runner_for_10_s_then_the_emulator_is_killed(tmp_path):
    scenario, path = scenario_file(tmp_path, 3)
    policy_path = make_test_policy(tmp_path / "policy.npz")
    log = tmp_path / "hw.npz"
    listener = CommandListener(scenario)
    listener.start()
    emulator = drake_phri("emulate-robot", "--scenario", str(path))
    try:
        # The runner waits 10 s for the robot; a loaded machine can take longer to start
        # the emulator, so the runner starts once the robot is on the bus.
        assert wait_for(lambda: listener.statuses > 0, 120), "the emulator never published"
        runner = drake_phri(
            "run-hardware", "--policy", str(policy_path), "--scenario", str(path),
            "--duration", "60", "--log", str(log),
        )  # fmt: skip
        assert wait_for(lambda: len(listener.commands) > 0, 60), "no command on the bus"
        wall_start, n_start = time.monotonic(), len(listener.commands)
        time.sleep(10.0)
        wall_kill, n_kill = time.monotonic(), len(listener.commands)
        emulator.send_signal(signal.SIGKILL)  # no goodbye: the robot just goes silent
        code, out, err = finish(runner, 30)
        time.sleep(0.05)
    finally:
        listener.stop()
        if emulator.poll() is None:
            emulator.kill()
        finish(emulator, 5)

    # The runner noticed the silence and said so.
    assert code == 3, err
    assert "robot status went stale" in err

    # Commands arrived at >= 100 Hz (the protocol's floor; the runner sends 200 Hz).
    assert (n_kill - n_start) / (wall_kill - wall_start) >= 100.0
    utimes, twists = listener.arrays()
    assert np.all(np.diff(utimes) > 0) and listener.bad == 0

    # Status flowed: ~40 decisions, each (after the first) on a fresh, valid status.
    arrays, meta = load_hardware_log(log)
    rows = len(arrays["t"])
    assert 36 <= rows <= 52, rows
    np.testing.assert_allclose(np.diff(arrays["t"]), scenario.control_period, atol=1e-9)
    alive = arrays["status_age"] < scenario.lcm.status_timeout
    assert alive[1:].sum() >= 36
    # Every alive row is finite once the ball has been seen; before the first ball
    # message (later than the first status on a loaded machine) the ball entries are NaN
    # by design and the policy commands zero (checked below).
    ball_seen = np.flatnonzero(np.isfinite(arrays["states"][:, 4]))
    assert ball_seen.size and rows - ball_seen[0] >= 30, "the ball was seen late or never"
    after = np.arange(rows) >= ball_seen[0]
    assert np.all(np.isfinite(arrays["states"][alive & after]))
    assert np.all(np.isfinite(arrays["states"][1:][alive[1:], :3]))  # the pose from the start
    # ... the ball moved and the policy acted on it (over the rows that saw it: ptp of a
    # column with a NaN is NaN, and the first rows may precede the first ball message).
    assert np.ptp(arrays["states"][alive & after, 4]) > 0.01
    assert np.ptp(arrays["actions"][:, 2]) > 0.01

    # The logged actions are what the policy computes offline for the logged states
    # (QPolicySystem warm-starts each decision from the held action).
    policy = UCBPolicy.load(policy_path)
    held = np.zeros(3)
    for state, action in zip(arrays["states"], arrays["actions"], strict=True):
        decision = policy.decide(state, previous=held)
        expected = decision.action if decision.valid else np.zeros(3)
        np.testing.assert_allclose(action, expected, rtol=0, atol=1e-12)
        held = action

    # Killed: zero commands within 0.5 s of the last valid status (runner clock), and
    # from then on only zeros until the runner exited.
    stale = [e for e in meta["events"] if e["source"] == "robot_status" and e["reason"] == "stale"]
    assert len(stale) == 1
    last_valid = stale[0]["t"] - stale[0]["age"]
    assert not [e for e in meta["events"] if e["reason"] == "FORCE_STOP"]  # no other stop
    nonzero = utimes[np.any(twists != 0.0, axis=1)]
    assert nonzero[-1] * 1e-6 >= last_valid - 0.05  # the policy was acting until the kill
    first_zero = utimes[utimes > nonzero[-1]][0] * 1e-6
    assert first_zero - last_valid <= 0.5
    assert len(utimes[utimes > first_zero * 1e6]) >= 0.5 * scenario.lcm.command_rate
