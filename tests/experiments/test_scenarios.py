"""Every scenario file in diagrams/ loads; the partner scenarios of the seed sweep run a
short closed loop with the PD controller."""

from pathlib import Path

import numpy as np
import pytest

from drake_phri.experiments.evaluate import StepTrial, run_step_trial
from drake_phri.learning.costs import QuadraticCost
from drake_phri.station.scenario import load_scenario
from drake_phri.systems.configs import EqualPartner, LeaderPartner

DIAGRAMS = Path(__file__).resolve().parents[2] / "diagrams"
SCENARIOS = sorted(DIAGRAMS.glob("sim_*.yaml")) + [DIAGRAMS / "hardware_pr2.yaml"]


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_file_loads_and_starts_with_a_comment(path):
    sc = load_scenario(path)
    assert sc.name == path.stem
    assert path.read_text().startswith("#")  # what the scenario is for


def test_delay_and_leader_partners_are_the_equal_partner_with_one_change():
    equal = load_scenario(DIAGRAMS / "sim_equal_partner.yaml")
    delay = load_scenario(DIAGRAMS / "sim_delay_partner.yaml")
    leader = load_scenario(DIAGRAMS / "sim_leader_partner.yaml")
    assert (delay.human.role, delay.human.delay) == (EqualPartner(), 0.4)
    assert (leader.human.role, leader.human.delay) == (LeaderPartner(), equal.human.delay)
    seeds = {(s.human.seed, s.vision.seed) for s in (equal, delay, leader)}
    assert len(seeds) == 3  # each its own noise
    for sc in (delay, leader):
        assert sc.goal_steps == equal.goal_steps and sc.control_period == equal.control_period
        assert sc.vision.noise_std == equal.vision.noise_std


@pytest.mark.parametrize("name", ["sim_delay_partner", "sim_leader_partner"])
def test_partner_scenario_runs_a_short_pd_loop(name):
    sc = load_scenario(DIAGRAMS / f"{name}.yaml")
    trial = StepTrial(0, 0.3, 0.7, sc.human.seed, sc.vision.seed)
    m, log = run_step_trial(sc, "pd", trial, QuadraticCost(), duration=3.0, step_time=0.5)
    assert np.all(np.isfinite(log["s"])) and np.isfinite(m.trial_return)
    assert np.max(log["safety_status"]) == 0  # no clamp, no stop
    assert log["true_ball_state"][-1, 0] > 0.45  # on its way to the goal 0.7
