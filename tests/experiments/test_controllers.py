"""The controller variants (experiments/controllers.py): parsed once from the command line
with a clear error, each building the system it names."""

import pickle

import numpy as np
import pytest

from drake_phri.experiments.controllers import (
    BASELINES,
    ConstantCommand,
    LearnedPolicy,
    PassiveController,
    PdController,
    controller_system,
    label,
    parse_baseline,
    parse_controller,
)
from drake_phri.experiments.simulate import simulate_controller
from drake_phri.station.scenario import Scenario


def test_parsing_gives_the_variants_and_names_what_is_wrong():
    assert parse_controller("pd") == PdController()
    assert parse_controller("passive") == PassiveController()
    assert parse_controller("runs/a/policy.npz") == LearnedPolicy("runs/a/policy.npz")
    with pytest.raises(ValueError, match="'lqr' is neither a baseline"):
        parse_controller("lqr")
    assert parse_baseline("pd") is BASELINES["pd"]
    with pytest.raises(ValueError, match="--baselines: unknown baseline 'ball' \\(pd, passive\\)"):
        parse_baseline("ball")
    assert [label(c) for c in (PdController(), PassiveController(), LearnedPolicy("p.npz"),
                               ConstantCommand((0.0, 0.0, 0.1)))] == \
        ["pd", "passive", "p.npz", "constant"]


def test_constant_command_and_simulate_names():
    assert ConstantCommand([0, 0, 1]).velocity == (0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="3 finite values"):
        ConstantCommand((0.0, np.nan, 0.0))
    with pytest.raises(ValueError, match="3 finite values"):
        ConstantCommand((0.0, 0.0))
    assert simulate_controller("pd") == PdController()
    assert simulate_controller("constant", np.array([0.0, 0.0, 0.05])) == \
        ConstantCommand((0.0, 0.0, 0.05))
    with pytest.raises(ValueError, match="needs a command"):
        simulate_controller("constant")
    with pytest.raises(ValueError, match="'lqr' is not one of passive, pd, constant"):
        simulate_controller("lqr")


def test_variants_are_picklable_and_build_their_systems():
    for config in (PdController(), PassiveController(), LearnedPolicy("x.npz"),
                   ConstantCommand((0.0, 0.0, 0.1))):
        assert pickle.loads(pickle.dumps(config)) == config
    sc = Scenario()
    assert type(controller_system(PdController(), sc)).__name__ == "BallPDController"
    assert type(controller_system(PassiveController(), sc)).__name__ == "PassiveRobot"
    assert type(controller_system(ConstantCommand((0, 0, 0.1)), sc)).__name__ == \
        "ConstantVectorSource"
    with pytest.raises(TypeError, match="not a controller config"):
        controller_system("pd", sc)
