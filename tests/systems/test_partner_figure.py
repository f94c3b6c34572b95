"""PartnerFigure: the human partner drawn in Meshcat, in the recorded HTML, moving with the
simulated hands; visualization only (the simulation is the same with or without it).

Whatever starts a Meshcat runs in a child process: in this pydrake a diagram holding a
Python LeafSystem is never freed (drake issue #22515), so its MeshcatVisualizer's server
would stay up until the test process ends.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix

from drake_phri.experiments.scene_check import animation_tracks, object_paths
from drake_phri.experiments.simulate import run_simulation
from drake_phri.experiments.viewer import VISUALIZER_PERIOD
from drake_phri.station.scenario import load_scenario
from drake_phri.systems.partner_figure import (
    ARM_PARTS,
    BODY_PARTS,
    SIDES,
    FigureDimensions,
    arm_points,
    grip_hands,
)

PARTNER = "diagrams/sim_equal_partner.yaml"
GOALS = "0:0.3,1:0.7"
DURATION = 2.5
PREFIX = "/drake/partner"


def _run(*argv: str) -> subprocess.CompletedProcess:
    """A child Python process (exits, and its Meshcat with it); fails the test on error."""
    done = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def _simulate(html: Path, log: Path | None, scenario: str, controller: str, duration: float,
              goals: str | None = None) -> None:
    argv = ["-m", "drake_phri.cli", "simulate", "--scenario", scenario, "--controller",
            controller, "--duration", str(duration), "--record", str(html)]
    if log is not None:
        argv += ["--log", str(log)]
    if goals is not None:
        argv += ["--goal-steps", goals]
    _run(*argv)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """`drake-phri simulate --record --log`, PD on the equal partner, goal 0.3 -> 0.7 at
    1 s: the HTML text and the log."""
    out = tmp_path_factory.mktemp("scene")
    _simulate(out / "sim.html", out / "log.npz", PARTNER, "pd", DURATION, GOALS)
    log = np.load(out / "log.npz")
    return (out / "sim.html").read_text(), {name: log[name] for name in log.files}


def test_arm_points_keep_the_segment_lengths_and_bend_the_elbow_down():
    shoulder = np.array([2.0, -0.2, 1.36])
    outward = np.array([0.0, -1.0, 0.0])
    for hand in ([1.8, -0.1, 0.95], [1.75, -0.08, 1.2], [1.9, -0.1, 0.85]):
        hand = np.array(hand)
        elbow = arm_points(shoulder, hand, 0.3, 0.29, outward)
        assert np.linalg.norm(elbow - shoulder) == pytest.approx(0.3, abs=1e-9)
        assert np.linalg.norm(hand - elbow) == pytest.approx(0.29, abs=1e-9)
        # Below the shoulder-hand line, toward the arm's side.
        mid = 0.5 * (shoulder + hand)
        assert elbow[2] < mid[2] and elbow[1] < mid[1]
    far = np.array([1.0, -0.1, 0.9])  # out of reach: straight at the hand
    elbow = arm_points(shoulder, far, 0.3, 0.29, outward)
    direction = (far - shoulder) / np.linalg.norm(far - shoulder)
    assert elbow == pytest.approx(shoulder + 0.3 * direction)


def test_hands_are_at_the_grip_across_the_plank():
    X_WB = RigidTransform(RotationMatrix.MakeYRotation(-0.1), [0.8, 0.188, 0.96])
    X_WG = X_WB.multiply(RigidTransform([1.0, 0.0, 0.0]))
    hands = grip_hands(X_WG, 0.2)
    p_WG = X_WB.multiply([1.0, 0.0, 0.0])
    assert 0.5 * (hands["left"] + hands["right"]) == pytest.approx(p_WG)
    assert hands["right"] - hands["left"] == pytest.approx([0.0, 0.2, 0.0])


def _grip_from_plank_track(tracks, k: int, length: float) -> tuple[np.ndarray, np.ndarray]:
    """(p_WG, R_WB) at keyframe k of the plank body's recorded pose."""
    plank = tracks["/drake/visualizer/plank/plank"]
    x, y, z, w = plank[".quaternion"].values[k]  # Meshcat's order
    R = RotationMatrix(Quaternion(w, x, y, z)).matrix()
    return plank[".position"].values[k] + R @ [length, 0.0, 0.0], R


def test_recorded_html_has_the_figure_and_its_arms_move_with_the_simulated_hands(recorded):
    html, log = recorded
    drawn = {path for path in object_paths(html) if path.startswith(PREFIX)}
    expected = {f"{PREFIX}/{name}" for name in BODY_PARTS}
    expected |= {f"{PREFIX}/{side}_{part}" for side in SIDES for part in ARM_PARTS}
    assert drawn == expected

    tracks = animation_tracks(html)
    plank_times = tracks["/drake/visualizer/plank/plank"][".position"].times
    L = load_scenario(PARTNER).plank.length
    spacing = FigureDimensions().hand_spacing
    for side, sign in (("left", -1.0), ("right", 1.0)):
        hand = tracks[f"{PREFIX}/{side}_hand"][".position"]
        # One keyframe per visualizer frame, over the whole run, for every moving part.
        assert hand.times == pytest.approx(plank_times)
        assert hand.times[-1] == pytest.approx(DURATION, abs=VISUALIZER_PERIOD)
        for part in ARM_PARTS:
            assert len(tracks[f"{PREFIX}/{side}_{part}"][".position"].times) == len(hand.times)
        # At every frame: at the grip (d = 1) of the plank as the visualizer drew it.
        for k in range(len(hand.times)):
            p_WG, R = _grip_from_plank_track(tracks, k, L)
            assert hand.values[k] == pytest.approx(p_WG + sign * R[:, 1] * spacing / 2, abs=1e-9)
        # At every decision: at the grip of the simulation's own log (ee_pose [x, z, theta]
        # of the robot's grip, theta > 0 lowers the far end).
        frames = np.round(log["t"] / VISUALIZER_PERIOD).astype(int)
        x, z, theta = log["ee_pose"].T
        far_end = np.column_stack([x + L * np.cos(theta), z - L * np.sin(theta)])
        assert hand.values[frames][:, [0, 2]] == pytest.approx(far_end, abs=2e-3)
        # The hands move: the partner and the robot tilt the plank for the new goal; the
        # elbows follow.
        assert np.ptp(hand.values[:, 2]) > 0.01
        elbow = tracks[f"{PREFIX}/{side}_elbow"][".position"]
        assert np.linalg.norm(elbow.values - elbow.values[0], axis=1).max() > 0.005


def test_the_figure_changes_nothing_in_the_simulation(recorded):
    _, shown = recorded
    goals = [[float(v) for v in step.split(":")] for step in GOALS.split(",")]
    plain = run_simulation(load_scenario(PARTNER), "pd", DURATION, goal_steps=goals).log
    assert set(shown) == set(plain)
    for name in plain:
        np.testing.assert_array_equal(shown[name], plain[name], err_msg=name)


def test_no_figure_without_a_partner(tmp_path):
    html = tmp_path / "fixture.html"
    _simulate(html, None, "diagrams/sim_default.yaml", "passive", 0.5)
    assert not [p for p in object_paths(html.read_text()) if p.startswith(PREFIX)]


def _figure_in_a_diagram(out: Path) -> None:
    """(child process) The station (arm held still) and a PartnerFigure in one diagram,
    0.5 s recorded:
    out/diagram.html, and out/diagram.npz with the figure's outputs and the plant's grip
    pose at the end."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from drake_phri.experiments.viewer import start_meshcat
    from drake_phri.station import models
    from drake_phri.station.sim_station import make_sim_station
    from drake_phri.systems.partner_figure import PartnerFigure

    meshcat = start_meshcat()
    builder = DiagramBuilder()
    station = builder.AddNamedSystem(
        "station", make_sim_station(load_scenario(PARTNER), meshcat=meshcat)
    )
    human = station.GetSubsystemByName("human_partner")
    figure = builder.AddNamedSystem(
        "partner_figure", PartnerFigure(meshcat, human.body_index, human.X_BG, human.X_WG_start)
    )
    builder.Connect(station.GetOutputPort("sim_body_poses"), figure.GetInputPort("body_poses"))
    simulator = Simulator(builder.Build())
    station.GetInputPort("ee_velocity_command").FixValue(
        station.GetMyMutableContextFromRoot(simulator.get_mutable_context()), np.zeros(3)
    )
    visualizer = station.GetSubsystemByName("meshcat_visualizer")
    visualizer.StartRecording()
    simulator.AdvanceTo(0.5)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    (out / "diagram.html").write_text(meshcat.StaticHtml())
    context = simulator.get_context()
    plant = station.GetSubsystemByName("plant")
    X_WG = plant.GetFrameByName(models.HUMAN_GRIP_FRAME).CalcPoseInWorld(
        plant.GetMyContextFromRoot(context)
    )
    figure_context = figure.GetMyContextFromRoot(context)
    np.savez(
        out / "diagram.npz",
        hands=figure.GetOutputPort("hand_positions").Eval(figure_context),
        elbows=figure.GetOutputPort("elbow_positions").Eval(figure_context),
        p_WG=X_WG.translation(),
        R_WG=X_WG.rotation().matrix(),
    )


def test_partner_figure_in_a_diagram_publishes_and_reports_its_hands(tmp_path):
    _run(__file__, "figure-in-a-diagram", str(tmp_path))
    tracks = animation_tracks((tmp_path / "diagram.html").read_text())
    hand = tracks[f"{PREFIX}/right_hand"][".position"]
    assert hand.times == pytest.approx(np.arange(0, 0.5 + 1e-9, VISUALIZER_PERIOD))

    out = np.load(tmp_path / "diagram.npz")
    across = out["R_WG"][:, 1] * FigureDimensions().hand_spacing / 2
    assert out["hands"][3:] == pytest.approx(out["p_WG"] + across, abs=1e-12)
    assert out["hands"][:3] == pytest.approx(out["p_WG"] - across, abs=1e-12)
    assert hand.values[-1] == pytest.approx(out["hands"][3:], abs=1e-12)
    dims = FigureDimensions()
    for i in (0, 3):
        assert np.linalg.norm(out["hands"][i : i + 3] - out["elbows"][i : i + 3]) == (
            pytest.approx(dims.forearm, abs=1e-9)
        )


if __name__ == "__main__":
    if sys.argv[1:2] == ["figure-in-a-diagram"]:
        _figure_in_a_diagram(Path(sys.argv[2]))
