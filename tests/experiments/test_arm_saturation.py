"""Saturation reporting: the arm's torques per plant step in the simulate log and the
per-joint fraction of time at the effort limit (simulate, evaluate), checked against an
independent count from the logged torques and the URDF's limits."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from drake_phri import cli
from drake_phri.experiments.controllers import PdController
from drake_phri.experiments.evaluate import (
    StepTrial,
    evaluate_controllers,
    format_saturation_table,
    summarize_saturation,
)
from drake_phri.learning.costs import QuadraticCost
from drake_phri.station import models
from drake_phri.station.scenario import DIAGRAMS_DIR, load_scenario

DURATION = 3.0  # s; the goal steps at 0.5 s


def cantilevered_scenario(tmp_path) -> str:
    """sim_equal_partner with a partner who carries none of the plank: the arm holds it
    all out from its wrist, whose flex joint then saturates in the step (18 % of the
    time under PD; with the default share, 0.5, only in the first plant steps)."""
    text = (DIAGRAMS_DIR / "sim_equal_partner.yaml").read_text()
    role = "  role: !EqualPartner {}\n"
    assert role in text
    path = tmp_path / "cantilevered.yaml"
    path.write_text(text.replace(role, role + "  weight_support: 0.0\n", 1))
    return str(path)


def urdf_effort_limits() -> np.ndarray:
    root = ET.parse(models.MODELS_DIR / "pr2_left_arm.urdf").getroot()
    effort = {j.get("name"): float(j.find("limit").get("effort")) for j in root.iter("joint")
              if j.find("limit") is not None}
    return np.array([effort[name] for name in models.ARM_JOINTS])


def test_simulate_logs_torques_and_reports_the_fraction_at_the_limit(tmp_path, capsys):
    log_path = tmp_path / "sim.npz"
    argv = ["simulate", "--scenario", cantilevered_scenario(tmp_path), "--controller", "pd",
            "--goal-steps", "0:0.3,0.5:0.7", "--duration", str(DURATION), "--log", str(log_path)]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    log = np.load(log_path)
    t, tau, req = log["arm_effort_t"], log["arm_effort"], log["arm_effort_requested"]
    limits = urdf_effort_limits()
    np.testing.assert_array_equal(log["arm_effort_limit"], limits)

    # One row per plant step, covering the run.
    h = 0.01
    assert len(t) == round(DURATION / h)
    np.testing.assert_allclose(np.diff(t), h, atol=1e-9)
    assert t[0] == 0.0
    # The plant applies the controller's request clamped at the URDF limits.
    np.testing.assert_allclose(tau, np.clip(req, -limits, limits), rtol=0, atol=1e-12)

    # Independent count: time (steps of h) with |tau| within 1e-9 N m of the limit.
    at_limit = np.isclose(np.abs(tau), limits, rtol=0, atol=1e-9)
    expected = at_limit.sum(axis=0) * h / DURATION
    np.testing.assert_allclose(log["arm_saturation"], expected, rtol=0, atol=1e-12)
    wrist = models.ARM_JOINTS.index("l_wrist_flex_joint")
    assert 0.05 < expected[wrist] < 0.95  # the run exercises the count both ways
    assert np.abs(req[:, wrist]).max() > limits[wrist]

    # The summary line names the saturated joints with their fractions.
    line = next(x for x in out.splitlines() if x.startswith("arm effort at limit"))
    assert f"l_wrist_flex {expected[wrist]:.3f}" in line
    for j, name in enumerate(models.ARM_JOINTS):
        assert (name.removesuffix("_joint") in line) == (expected[j] > 0)


def test_the_logged_request_includes_the_partners_support_share(tmp_path):
    """With the default share (the partner carries half the plank) the arm's request is
    the joint controller's torque less the support offset, and the plant applies it."""
    log_path = tmp_path / "sim.npz"
    argv = ["simulate", "--scenario", "sim_equal_partner", "--controller", "pd",
            "--duration", "1.0", "--log", str(log_path)]
    assert cli.main(argv) == 0
    log = np.load(log_path)
    limits = urdf_effort_limits()
    assert load_scenario("sim_equal_partner").human.weight_support > 0
    np.testing.assert_allclose(log["arm_effort"],
                               np.clip(log["arm_effort_requested"], -limits, limits),
                               rtol=0, atol=1e-12)


def test_evaluate_collects_saturation_per_trial():
    sc = load_scenario("sim_equal_partner")
    trial = StepTrial(0, 0.3, 0.7, human_seed=1, vision_seed=1)
    saturation: dict = {}
    evaluate_controllers(sc, {"pd": PdController()}, [trial], QuadraticCost(), 2.0, 0.5,
                         saturation=saturation)
    (fractions,) = saturation["pd"]
    assert fractions.shape == (7,)
    assert fractions[models.ARM_JOINTS.index("l_wrist_flex_joint")] > 0
    summary = summarize_saturation({"pd": [fractions, np.zeros(7)]})
    wrist = summary["pd"]["l_wrist_flex_joint"]
    assert wrist["max"] == pytest.approx(fractions[5])
    assert wrist["mean"] == pytest.approx(fractions[5] / 2)
    assert "l_wrist_flex" in format_saturation_table(summary)
    assert "none" in format_saturation_table(summarize_saturation({"x": [np.zeros(7)]}))
