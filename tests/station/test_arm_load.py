"""The arm's static load against its effort limits (station/arm_load.py) and
validate_scenario's warning, checked against closed-form torques of a level plank."""

import dataclasses
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from drake_phri.station import models
from drake_phri.station.arm_load import static_arm_torque, static_load
from drake_phri.station.scenario import (
    DIAGRAMS_DIR,
    Scenario,
    ScenarioError,
    StaticLoadWarning,
    load_scenario,
)

G = 9.81
# Wrist flex axis -> tool frame along the hand (m): the F/T adapter and the tool offset
# (../shared/reference/PR2_AND_TASK_FACTS.md); at the nominal posture the hand and the
# plank are level along +X.
WRIST_TO_GRIP = 0.0356 + 0.18
WRIST_FLEX = models.ARM_JOINTS.index("l_wrist_flex_joint")


def wrist_flex_closed_form(plank_mass: float, length: float, ball_mass: float, s: float) -> float:
    """|tau| (N m) about the horizontal wrist flex axis of a level plank (centre of mass
    at L/2 from the grip) and a ball s from the grip."""
    return G * (plank_mass * (WRIST_TO_GRIP + length / 2) + ball_mass * (WRIST_TO_GRIP + s))


def urdf_effort_limits() -> np.ndarray:
    root = ET.parse(models.MODELS_DIR / "pr2_left_arm.urdf").getroot()
    effort = {j.get("name"): float(j.find("limit").get("effort")) for j in root.iter("joint")
              if j.find("limit") is not None}
    return np.array([effort[name] for name in models.ARM_JOINTS])


def scenario(**plank) -> Scenario:
    sc = load_scenario("sim_default")
    sc.plank = dataclasses.replace(sc.plank, **plank)
    return sc


def test_static_torque_of_a_level_plank_is_the_closed_form_moment():
    sc = scenario()
    for s in (0.1, 0.5, 0.9):
        tau, limits = static_arm_torque(sc, s)
        expected = wrist_flex_closed_form(sc.plank.mass, sc.plank.length, sc.ball.mass, s)
        assert abs(tau[WRIST_FLEX]) == pytest.approx(expected, rel=1e-9)
        # The load lies along the hand: no moment about the wrist roll axis.
        assert tau[models.ARM_JOINTS.index("l_wrist_roll_joint")] == pytest.approx(0, abs=1e-9)
    np.testing.assert_array_equal(limits, urdf_effort_limits())
    # A longer, heavier plank: the same lever-arm law.
    sc = scenario(length=1.5, mass=1.5)
    tau, _ = static_arm_torque(sc, 0.75)
    assert abs(tau[WRIST_FLEX]) == pytest.approx(wrist_flex_closed_form(1.5, 1.5, 0.1, 0.75))


def test_the_partners_weight_support_is_taken_off_at_the_far_end():
    sc = load_scenario("sim_equal_partner")
    sc.human.weight_support = 0.5
    tau, _ = static_arm_torque(sc, 0.5)
    weight = (sc.plank.mass + sc.ball.mass) * G
    expected = wrist_flex_closed_form(sc.plank.mass, 1.0, sc.ball.mass, 0.5) - 0.5 * weight * (
        WRIST_TO_GRIP + 1.0
    )
    assert abs(tau[WRIST_FLEX]) == pytest.approx(expected, rel=1e-9)


def test_static_load_is_the_worst_over_the_balls_travel():
    sc = scenario()
    _, hi = models.ball_travel_limits(sc.plank, sc.ball)
    tau, _ = static_load(sc)
    assert abs(tau[WRIST_FLEX]) == pytest.approx(wrist_flex_closed_form(1.0, 1.0, 0.1, hi))


def write(tmp_path, name: str, text: str):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_warning_fires_for_a_1_5_m_plank(tmp_path):
    """A partner who carries none of a 1.5 m, 1.5 kg plank leaves the wrist 15.9 N m; with
    the default share (half) it holds 2.4 N m and nothing warns."""
    text = ("human:\n  role: !EqualPartner {}\n  weight_support: 0.0\n"
            "plank:\n  length: 1.5\n  mass: 1.5\n")
    path = write(tmp_path, "long.yaml", text)
    with pytest.warns(StaticLoadWarning, match=r"l_wrist_flex_joint .* 1[0-9]\.[0-9] N m") as rec:
        load_scenario(path)
    assert len(rec) == 1  # the other joints are within their limits
    assert str(path) in str(rec[0].message)
    shared = write(tmp_path, "shared.yaml", text.replace("  weight_support: 0.0\n", ""))
    with warnings.catch_warnings():
        warnings.simplefilter("error", StaticLoadWarning)
        assert load_scenario(shared).human.weight_support == 0.5


def test_no_warning_for_the_shipped_scenarios():
    with warnings.catch_warnings():
        warnings.simplefilter("error", StaticLoadWarning)
        for path in sorted(DIAGRAMS_DIR.glob("sim_*.yaml")):
            load_scenario(path)


def test_warning_threshold_is_the_closed_form_limit(tmp_path):
    """A plank whose worst case (ball at the far end) asks 1 % below / above the wrist's
    10 N m: no warning / a warning."""
    sc = scenario()
    _, hi = models.ball_travel_limits(sc.plank, sc.ball)
    ball_part = G * sc.ball.mass * (WRIST_TO_GRIP + hi)
    for factor, warns in ((0.99, False), (1.01, True)):
        mass = (factor * 10.0 - ball_part) / (G * (WRIST_TO_GRIP + 0.5))
        path = write(tmp_path, f"m{factor}.yaml", f"plank:\n  mass: {mass:.6f}\n")
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always")
            load_scenario(path)
        assert [issubclass(w.category, StaticLoadWarning) for w in rec] == ([True] if warns else [])


def test_a_plank_too_short_for_the_ball_is_refused(tmp_path):
    path = write(tmp_path, "short.yaml", "plank:\n  length: 0.05\n")
    with pytest.raises(ScenarioError, match="plank.length"):
        load_scenario(path)


def test_hardware_scenarios_are_not_checked():
    from drake_phri.station.arm_load import static_load_warnings

    sc = scenario(length=1.5, mass=1.5)
    assert static_load_warnings(sc)
    sc.hardware = True
    assert static_load_warnings(sc) == []


def test_validate_scenario_command_prints_the_load_and_warns(tmp_path, capsys):
    from drake_phri import cli

    long_plank = write(tmp_path, "long.yaml", "plank:\n  length: 1.5\n  mass: 1.5\n")
    assert cli.main(["validate-scenario", "sim_equal_partner"]) == 0
    out, err = capsys.readouterr()
    # ball at the far rim, less the partner's half of the plank and ball at the far end
    expected = (wrist_flex_closed_form(1.0, 1.0, 0.1, 1.0 - 0.01 - 0.03)
                - 0.5 * (1.0 + 0.1) * G * (WRIST_TO_GRIP + 1.0))
    (row,) = [line.split() for line in out.splitlines() if "l_wrist_flex_joint" in line]
    assert float(row[1]) == pytest.approx(expected, abs=0.005)  # static N m
    assert float(row[2]) == 10.0 and row[3] == f"{expected / 10:.0%}"
    assert "warning" not in err
    assert cli.main(["validate-scenario", str(long_plank)]) == 0
    out, err = capsys.readouterr()
    assert "warning:" in err and "l_wrist_flex_joint" in err
    assert cli.main(["validate-scenario", "--strict", str(long_plank)]) == 1
    assert cli.main(["validate-scenario", str(tmp_path / "missing.yaml")]) == 2
