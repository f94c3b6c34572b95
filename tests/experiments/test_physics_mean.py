"""The forward model's physics mean on the simulated station: from the exploratory
policy's 40 s of data (160 samples, the first iteration of Algorithm 1) the fitted roll
gain c in d_ddot = c theta is within 10 % of the rolling ball's 5/7 g / L, and the fitted
pitch response to the command is near 1 (the plank turns as commanded)."""

from pathlib import Path

import numpy as np
import pytest

from drake_phri.experiments.collection import SimulatedStation
from drake_phri.learning.algorithm import iteration_seed
from drake_phri.learning.forward_model import ForwardModel, ForwardModelConfig
from drake_phri.learning.policy import ExplorationPolicy
from drake_phri.station.scenario import load_scenario
from drake_phri.systems.ball_pd_controller import roll_gain

SCENARIO = Path(__file__).resolve().parents[2] / "diagrams" / "sim_equal_partner.yaml"


def test_physics_mean_recovers_the_roll_gain_from_station_data():
    sc = load_scenario(SCENARIO)
    seed = iteration_seed(0, 0, "collect")
    data = SimulatedStation(sc).collect(ExplorationPolicy(seed=seed), 160, seed=seed)
    assert len(data) >= 150
    fm = ForwardModel(ForwardModelConfig(n_restarts=0)).fit(data)
    c_true = roll_gain(sc.plank.length)
    assert fm.roll_gain == pytest.approx(c_true, rel=0.10), (fm.roll_gain, c_true)
    beta = fm.mean_weights[2, 1 + 9] / sc.control_period  # d theta / (T theta_dot)
    assert 0.5 < beta < 1.2, beta
    assert np.isfinite(fm.mean_weights).all()
