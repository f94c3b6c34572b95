"""`drake-phri train` on a hardware scenario: Algorithm 1 collects on the robot.

The emulator (a real process on udpm LCM) stands in for the PR2; train runs one small
iteration against it through HardwareDataStation.
"""

import numpy as np
from hardware_rig import drake_phri, finish, scenario_file

from drake_phri.experiments.train import META_KIND
from drake_phri.learning import artifacts
from drake_phri.learning.data import Transitions


def test_train_collects_on_the_emulated_robot(tmp_path):
    scenario, path = scenario_file(tmp_path, 7)
    config = tmp_path / "learning.yaml"
    config.write_text("samples_per_iteration: 12\nepisodes: 2\nhorizon: 3\nseed: 3\n")
    out = tmp_path / "run"
    emulator = drake_phri("emulate-robot", "--scenario", str(path))
    try:
        trainer = drake_phri(
            "train", "--scenario", str(path), "--iterations", "1", "--config", str(config),
            "--out", str(out), "--no-progress",
        )  # fmt: skip
        code, _, err = finish(trainer, 180)
    finally:
        emulator.kill()
        finish(emulator, 5)
    assert code == 0, err
    meta = artifacts.load_json(out / "metadata.json", META_KIND)
    assert meta["scenario"]["hardware"] is True
    # The collection went over the bus: the robot-side decision logs are there ...
    logs = sorted((out / "hardware_logs").iterdir())
    assert logs, "no hardware log written"
    # ... and the collected transitions are states the emulated robot reported.
    states = Transitions.load(out / "iter_000" / "collected.npz").states
    assert 6 <= len(states) <= 12, len(states)
    assert np.all(np.isfinite(states))
    # The hand holds the plank near its nominal height (0.9-1.0 m), not zeros.
    assert np.all((states[:, 1] > 0.8) & (states[:, 1] < 1.1)), states[:, 1]
    assert (out / "policy.npz").is_file()
