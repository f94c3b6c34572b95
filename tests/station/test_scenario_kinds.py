"""The scenario's typed choices: the partner's role is a tagged mapping
(`role: !EqualPartner {}`), the plant is a MultibodyPlantConfig; each loads with its own
parameters, an old, removed or bad form is one ScenarioError naming the key,
and a scenario survives save_scenario / load_scenario and scenario_to_dict."""

import json
import pickle

import pytest

from drake_phri.station.scenario import (
    Scenario,
    ScenarioError,
    load_scenario,
    save_scenario,
    scenario_to_dict,
)
from drake_phri.station.sim_station import make_sim_station
from drake_phri.systems.configs import (
    EqualPartner,
    FollowerPartner,
    LeaderPartner,
    NoPartner,
    PassivePartner,
)


def _load(tmp_path, text: str) -> Scenario:
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    return load_scenario(path)


@pytest.mark.parametrize("text,role", [
    ("human:\n  seed: 2\n", NoPartner()),
    ("human:\n  role: !NoPartner {}\n", NoPartner()),
    ("human:\n  role: !EqualPartner {}\n", EqualPartner(kp=0.175, kd=0.175)),
    ("human:\n  role: !LeaderPartner {}\n", LeaderPartner(kp=0.35, kd=0.35)),
    ("human:\n  role: !EqualPartner\n    kp: 0.3\n", EqualPartner(kp=0.3, kd=0.175)),
    ("human:\n  role: !FollowerPartner {follow_time_constant: 0.2}\n",
     FollowerPartner(follow_time_constant=0.2)),
    ("human:\n  role: !PassivePartner {}\n", PassivePartner()),
])
def test_each_role_loads_with_its_own_defaults(tmp_path, text, role):
    assert _load(tmp_path, text).human.role == role


def test_the_plant_config_is_drakes_with_the_stations_defaults(tmp_path):
    plant = _load(tmp_path, "plant_config:\n  time_step: 0.005\n").plant_config
    assert (plant.time_step, plant.discrete_contact_approximation) == (0.005, "sap")
    default = Scenario().plant_config
    assert (default.time_step, default.discrete_contact_approximation) == (0.01, "sap")
    station = make_sim_station(_load(tmp_path, "plant_config:\n  time_step: 0.005\n"))
    assert station.GetSubsystemByName("plant").time_step() == 0.005


@pytest.mark.parametrize("text,message", [
    # The old string forms name the key and the tagged form that replaces them.
    ("human:\n  role: equal\n",
     r"key 'human.role': must be a tagged mapping, one of !NoPartner, !EqualPartner, "
     r"!LeaderPartner, !FollowerPartner, !PassivePartner \(e.g. `role: !EqualPartner \{\}`\), "
     r"got str 'equal'"),
    ("human:\n  role: none\n", r"key 'human.role': .*\(e.g. `role: !NoPartner \{\}`\)"),
    ("human:\n  role: follower\n",
     r"key 'human.role': .*\(e.g. `role: !FollowerPartner \{\}`\), got str 'follower'"),
    ("time_step: 0.01\n", r"key 'time_step': is now plant_config.time_step"),
    ("human:\n  role: !EqualPartner {}\n  kp: 0.3\n", r"key 'human.kp': is now human.role.kp"),
    ("human:\n  follow_time_constant: 0.3\n",
     r"key 'human.follow_time_constant': is now human.role.follow_time_constant"),
    # Keys that were removed say so and where the measurement is.
    ("vision:\n  velocity_estimator: !KalmanFilter {}\n",
     r"key 'vision.velocity_estimator': was removed: d_dot is the raw finite difference .* "
     r"measured no better \(docs/baselines.md"),
    ("vision:\n  kalman_acceleration_std: 0.3\n",
     r"key 'vision.kalman_acceleration_std': was removed"),
    ("vision:\n  velocity_smoothing: 0.3\n", r"key 'vision.velocity_smoothing': was removed"),
    # A tag that is no kind, a parameter of another kind, a tag where none belongs.
    ("human:\n  role: !Boss {}\n", r"key 'human.role': !Boss is not one of !NoPartner, "),
    ("human:\n  role: !EqualPartner {follow_time_constant: 1.0}\n",
     r"key 'human.role.follow_time_constant': is not a scenario key \(the keys of "
     r"human.role: kp, kd\)"),
    ("human:\n  role: {kp: 0.3}\n",
     r"key 'human.role.kp': is not a scenario key \(the keys of human.role: none\)"),
    ("human:\n  role: !EqualPartner\n    kp: 0.1\n    kp: 0.2\n",
     r"line 4: key 'kp' repeated \(first at line 3\)"),
    ("human:\n  role: !EqualPartner equal\n", r"line 2: the tag !EqualPartner must tag a mapping"),
    ("plank: !Plank {length: 1.0}\n", r"key 'plank': takes no tag, got !Plank"),
    ("human:\n  role: !EqualPartner {kp: fast}\n",
     r"key 'human.role.kp': must be a number, got str 'fast'"),
    # Values.
    ("human:\n  role: !EqualPartner {kd: -0.1}\n", r"key 'human.role.kd': must be >= 0, got -0.1"),
    ("human:\n  role: !FollowerPartner {follow_time_constant: 0}\n",
     r"key 'human.role.follow_time_constant': must be > 0, got 0"),
    ("plant_config:\n  discrete_contact_approximation: lagged\n",
     r"key 'plant_config.discrete_contact_approximation': must be sap \(the ball's rolling "
     r"coupler constraint and the fixture's pin need the SAP solver\), got 'lagged'"),
    ("plant_config:\n  time_step: 0.0\n",
     r"key 'plant_config.time_step': must be in \(0, control_period\] s \(a discrete plant\)"),
    ("plant_config:\n  time_step: 0.3\n", r"key 'plant_config.time_step': must be in"),
    ("plant_config:\n  time_step: .nan\n",
     r"key 'plant_config.time_step': must be a finite number, got nan"),
    ("plant_config:\n  contact_model: soft\n",
     r"key 'plant_config.contact_model': 'soft' is not one of point, hydroelastic, "),
    ("plant_config:\n  stiction_tolerance: 0.0\n",
     r"key 'plant_config.stiction_tolerance': must be > 0, got 0"),
    ("plant_config:\n  time_stepp: 0.01\n",
     r"key 'plant_config.time_stepp': is not a scenario key \(the keys of plant_config: "
     r"time_step, "),
])
def test_a_bad_choice_is_one_error_naming_the_key(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}: ")
    assert len(str(err.value).splitlines()) == 1


def test_a_scenario_built_in_python_with_a_string_role_is_refused():
    from drake_phri.station.scenario import validate_scenario

    scenario = Scenario()
    scenario.human.role = "equal"
    with pytest.raises(ScenarioError, match=r"key 'human.role': must be one of NoPartner, "):
        validate_scenario(scenario)


def test_save_and_load_keep_every_kind(tmp_path):
    scenario = Scenario()
    scenario.human.role = FollowerPartner(follow_time_constant=0.3)
    scenario.vision.noise_std = 0.02
    scenario.plant_config.time_step = 0.005
    save_scenario(scenario, tmp_path / "saved.yaml")
    assert "!FollowerPartner" in (tmp_path / "saved.yaml").read_text()
    again = load_scenario(tmp_path / "saved.yaml")
    assert again.human.role == scenario.human.role
    assert again.vision == scenario.vision
    assert again.plant_config.time_step == 0.005
    assert scenario_to_dict(again) == scenario_to_dict(scenario)


def test_a_scenario_pickles_with_its_plant_config():
    """The process pools of reproduce and the seed sweep send scenarios to their workers;
    pydrake's MultibodyPlantConfig alone does not pickle."""
    scenario = load_scenario("sim_leader_partner")
    scenario.plant_config.time_step = 0.005
    again = pickle.loads(pickle.dumps(scenario))
    assert scenario_to_dict(again) == scenario_to_dict(scenario)
    assert again.plant_config.time_step == 0.005 and again.human.role == LeaderPartner()
    assert scenario.plant_config.time_step == 0.005  # the original is left as it was


def test_scenario_to_dict_is_plain_json_with_each_kind_tagged():
    plain = scenario_to_dict(load_scenario("sim_equal_partner"))
    assert json.loads(json.dumps(plain)) == plain
    assert plain["human"]["role"] == {"_tag": "!EqualPartner", "kp": 0.175, "kd": 0.175}
    assert plain["vision"]["noise_std"] == 0.01 and "velocity_estimator" not in plain["vision"]
    assert plain["plant_config"]["time_step"] == 0.01
    assert plain["plant_config"]["discrete_contact_approximation"] == "sap"
    assert plain["goal_steps"] == [[0.0, 0.3], [10.0, 0.7]]
