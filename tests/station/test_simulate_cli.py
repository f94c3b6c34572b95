"""`drake-phri simulate` (record, log, bad input) and `drake-phri render-diagram`."""

import base64
import re
import shutil

import numpy as np
import pytest

from drake_phri import cli

SCENARIO = "diagrams/sim_default.yaml"


def meshcat_commands(html: str) -> list[bytes]:
    """The msgpack commands a Meshcat StaticHtml page replays (base64 data URLs)."""
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [base64.b64decode(b) for b in blobs]


def test_simulate_record_writes_a_standalone_animation(tmp_path):
    html_path = tmp_path / "out" / "sim.html"
    log_path = tmp_path / "out" / "log.npz"
    duration = 1.0
    argv = ["simulate", "--scenario", SCENARIO, "--duration", str(duration)]
    argv += ["--controller", "passive", "--record", str(html_path), "--log", str(log_path)]
    assert cli.main(argv) == 0
    html = html_path.read_text()
    assert html.lstrip().lower().startswith("<!doctype html") or "<html" in html[:500].lower()
    animations = [c for c in meshcat_commands(html) if b"set_animation" in c]
    assert len(animations) == 1
    (animation,) = animations
    for path in (b"/drake/visualizer/plank/ball", b"/drake/visualizer/pr2_left_arm"):
        assert path in animation
    # Keyframes at 32 Hz over the whole run: one per frame per animated track.
    tracks = animation.count(b".position")
    assert tracks >= 10
    assert animation.count(b"\xa4time") >= tracks * int(duration * 32)
    assert not list(tmp_path.glob("out/*.tmp*"))  # written atomically

    log = np.load(log_path)
    assert log["t"][-1] == pytest.approx(duration)
    assert log["ee_pose"].shape == (len(log["t"]), 3)
    assert log["ball_measurement"][:, 2] == pytest.approx(1.0)


def test_simulate_rejects_bad_input(capsys):
    argv = ["simulate", "--scenario", SCENARIO, "--duration", "0.1", "--controller", "constant"]
    assert cli.main(argv + ["--command", "0,nan"]) == 2
    assert "--command" in capsys.readouterr().err
    assert cli.main(["simulate", "--scenario", "no/such.yaml"]) == 2
    assert "no/such.yaml" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz 'dot' not installed")
def test_render_diagram_writes_svg(tmp_path):
    svg = tmp_path / "station.svg"
    assert cli.main(["render-diagram", "--scenario", SCENARIO, "--output", str(svg)]) == 0
    text = svg.read_text()
    assert "<svg" in text
    for name in ("ee_velocity_command", "ee_pose", "wrist_wrench", "ball_measurement"):
        assert name in text


def test_progress_steps_add_up_and_do_not_change_the_run():
    """run_simulation's progress callback gets steps of at most PROGRESS_STEP summing to
    the duration, and the log equals the one of a run without it."""
    from drake_phri.experiments.simulate import PROGRESS_STEP, run_simulation
    from drake_phri.station.scenario import load_scenario

    scenario = load_scenario("diagrams/sim_equal_partner.yaml")
    steps = []
    with_bar = run_simulation(scenario, "pd", 2.5, progress=steps.append)
    plain = run_simulation(scenario, "pd", 2.5)
    assert sum(steps) == pytest.approx(2.5) and max(steps) <= PROGRESS_STEP
    assert len(steps) == 3
    for key in ("t", "s", "a", "true_ball_state"):
        np.testing.assert_array_equal(with_bar.log[key], plain.log[key])


def test_bad_outputs_and_durations_fail_before_the_run(tmp_path, capsys):
    """A folder given as --log, an unwritable --record folder and an infinite duration are
    refused at once (exit 2, the option named), not after the simulation."""
    import os

    base = ["simulate", "--scenario", SCENARIO, "--duration", "0.5"]
    assert cli.main(base + ["--log", str(tmp_path)]) == 2
    assert f"--log {tmp_path}: is a folder" in capsys.readouterr().err
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if not os.access(locked, os.W_OK):  # (root may write anywhere)
            assert cli.main(base + ["--record", str(locked / "sim.html")]) == 2
            assert "is not writable" in capsys.readouterr().err
    finally:
        locked.chmod(0o700)
    file = tmp_path / "a_file"
    file.write_text("x")
    assert cli.main(base + ["--log", str(file / "log.npz")]) == 2
    assert "cannot create its folder" in capsys.readouterr().err
    assert cli.main(["simulate", "--scenario", SCENARIO, "--duration", "inf"]) == 2
    assert "--duration must be a finite number" in capsys.readouterr().err


def test_version(capsys):
    with pytest.raises(SystemExit) as done:
        cli.main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.startswith("drake-phri ")
