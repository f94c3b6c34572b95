"""The forward model in run-hardware's loop (LoopRig: memq, stepped by hand): each row holds
the prediction of its state from the previous state and the command sent, and the
monitor's flag, whose rise is an event (source forward_model); the end-of-run calibration;
logs written before the prediction was logged still load; a bad model file sends nothing."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "learning"))
from _learning_toys import toy_data  # noqa: E402
from hardware_rig import LoopRig, scenario_file  # noqa: E402

from drake_phri import cli  # noqa: E402
from drake_phri.hardware.decision_log import load_hardware_log  # noqa: E402
from drake_phri.hardware.hardware_loop import _collect_last_events  # noqa: E402
from drake_phri.hardware.runner import print_calibration  # noqa: E402
from drake_phri.learning import artifacts  # noqa: E402
from drake_phri.learning.forward_model import ForwardModel, ForwardModelConfig  # noqa: E402
from drake_phri.systems import model_monitor as mm  # noqa: E402

OLD_ARRAYS = ("t", "wall_time", "states", "actions", "commands", "safety_status", "status_age")


@pytest.fixture(scope="module")
def model():
    return ForwardModel(ForwardModelConfig(n_restarts=0)).fit(toy_data(80, seed=2))


@pytest.fixture(scope="module")
def logged(model, tmp_path_factory):
    """11 s of LoopRig with the toy model: the robot holds still while the model (the toy's
    x' = x + T x_dot) predicts it moving at the commanded 0.05 m/s, so x misses."""
    path = tmp_path_factory.mktemp("hw") / "hw.npz"
    rig = LoopRig(path, forward_model=model)
    rig.run_normally(11.0)
    _collect_last_events(rig.loop, rig.collector, rig.context)
    rig.log.close(exit="done")
    return path, load_hardware_log(path)


def test_rows_hold_the_prediction_of_their_state_from_the_last_state_and_command(
    model, logged
):
    _, (arrays, _) = logged
    states, commands = arrays["states"], arrays["commands"]
    assert np.all(np.isnan(arrays["predicted_mean"][:2]))  # rows 0, 1: no state before
    for k in range(2, len(states)):
        mean, cov = model.predict(states[k - 1], commands[k - 1])
        np.testing.assert_allclose(arrays["predicted_mean"][k], mean, rtol=1e-12)
        np.testing.assert_allclose(arrays["predicted_std"][k], np.sqrt(np.diag(cov)),
                                   rtol=1e-12)


def test_the_monitor_fires_once_its_window_is_full_and_the_run_log_has_the_event(logged):
    _, (arrays, meta) = logged
    t, flag, share = arrays["t"], arrays["partner_changed"], arrays["miss_share"]
    assert share[-1] == pytest.approx(1 / 3)  # x misses every period, z and theta do not
    first = int(np.flatnonzero(flag)[0])
    assert first == mm.WINDOW + 1  # the 40th prediction (rows 2 ... 41)
    assert np.all(flag[first:] == 1.0)
    events = [e for e in meta["events"] if e["source"] == "forward_model"]
    assert len(events) == 1 and events[0]["reason"] == "partner_changed"
    assert events[0]["t"] == pytest.approx(t[first])
    assert "miss share 0.333 > 0.25 over the last 40" in events[0]["detail"]


def test_the_end_of_the_run_prints_the_calibration_from_the_log(logged, capsys):
    path, _ = logged
    print_calibration(path)
    out = capsys.readouterr().out
    assert "within 1 / 2 sigma" in out and f"fired at t = {mm.WINDOW * 0.25 + 0.25:.2f} s" in out
    row = next(line for line in out.splitlines() if line.startswith("run"))
    assert row.split()[1] == "0.00/0.00"  # x: never within 2 sigma


def test_a_log_without_a_forward_model_and_an_older_log_load_with_nan_predictions(tmp_path):
    rig = LoopRig(tmp_path / "plain.npz")
    rig.run_normally(1.0)
    rig.log.close(exit="done")
    arrays, _ = load_hardware_log(tmp_path / "plain.npz")
    assert np.all(np.isnan(arrays["predicted_mean"])) and np.all(np.isnan(arrays["miss_share"]))
    old = {name: arrays[name] for name in OLD_ARRAYS}
    artifacts.save_npz(tmp_path / "old.npz", "hardware_log", old, {"events": []})
    loaded, _ = load_hardware_log(tmp_path / "old.npz")
    assert set(loaded) == set(arrays)
    assert loaded["predicted_std"].shape == (len(old["t"]), 7)
    assert np.all(np.isnan(loaded["partner_changed"]))
    # A crashed run's .jsonl of an older version: rows without the fields.
    lines = [json.dumps({"meta": {}})]
    for k in range(3):
        lines.append(json.dumps({"row": {"t": 0.25 * k, "wall_time": 0.25 * k,
                                         "state": [0.0] * 7, "action": [0.0] * 3,
                                         "command": [0.0] * 3, "safety_status": [0.0],
                                         "status_age": [0.0]}}))
    (tmp_path / "crashed.npz.jsonl").write_text("\n".join(lines) + "\n")
    crashed, meta = load_hardware_log(tmp_path / "crashed.npz")
    assert meta["crashed"] and crashed["predicted_mean"].shape == (3, 7)
    assert np.all(np.isnan(crashed["predicted_mean"]))


def test_a_bad_forward_model_file_is_refused_before_anything_is_sent(tmp_path, capsys):
    _, path = scenario_file(tmp_path, 15)
    bad = tmp_path / "model.npz"
    bad.write_bytes(b"not an artifact")
    code = cli.main(["run-hardware", "--controller", "pd", "--scenario", str(path),
                     "--forward-model", str(bad), "--log", str(tmp_path / "hw.npz")])
    assert code == 2
    err = capsys.readouterr().err
    assert "--forward-model" in err and "model.npz" in err and "nothing was sent" in err
    assert not (tmp_path / "hw.npz").exists()
