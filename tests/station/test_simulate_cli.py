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
