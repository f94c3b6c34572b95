"""make_sim_station / make_station: the station ports (docs/architecture.md),
scenario-sized models, the fixture, and the scenario YAML (defaults load, a bad key
names itself)."""

import numpy as np
import pytest
from _sim_helpers import run_station, window_velocities
from pydrake.systems.analysis import Simulator

from drake_phri.hardware.make_station import make_station
from drake_phri.station import models
from drake_phri.station.scenario import Scenario, ScenarioError, load_scenario
from drake_phri.station.sim_station import make_sim_station
from drake_phri.systems.configs import EqualPartner, NoPartner

DEFAULT_YAML = "diagrams/sim_default.yaml"


def test_ports_match_the_design_contract():
    station = make_station(Scenario())
    assert station.num_input_ports() == 1
    assert station.GetInputPort("ee_velocity_command").size() == 3
    sizes = {"ee_pose": 3, "wrist_wrench": 6, "ball_measurement": 3, "true_ball_state": 2}
    for name, size in sizes.items():
        assert station.GetOutputPort(name).size() == size, name
    plant = station.GetSubsystemByName("plant")
    assert station.GetOutputPort("sim_plant_state").size() == plant.num_multibody_states()
    for name in ("sim_body_poses", "sim_body_spatial_velocities"):
        assert station.HasOutputPort(name)


def test_initial_outputs():
    scenario = Scenario()
    station = make_sim_station(scenario)
    context = station.CreateDefaultContext()
    station.GetInputPort("ee_velocity_command").FixValue(context, np.zeros(3))
    d0 = scenario.ball.initial_d
    np.testing.assert_allclose(station.GetOutputPort("true_ball_state").Eval(context), [d0, 0])
    np.testing.assert_allclose(
        station.GetOutputPort("ball_measurement").Eval(context), [d0, 0.0, 1.0]
    )
    x, z, theta = station.GetOutputPort("ee_pose").Eval(context)
    assert 0.9 <= z <= 1.0 and abs(theta) < 1e-9 and x > 0.6


def test_scenario_sizes_the_plank_and_ball():
    scenario = Scenario()
    scenario.plank.length = 0.8
    scenario.ball.radius = 0.025
    scenario.ball.initial_d = 0.5
    scenario.fixture.enabled = False
    station = make_sim_station(scenario)
    plant = station.GetSubsystemByName("plant")
    context = station.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    robot = plant.GetFrameByName(models.ROBOT_GRIP_FRAME)
    human = plant.GetFrameByName(models.HUMAN_GRIP_FRAME)
    assert human.CalcPose(plant_context, robot).translation() == pytest.approx([0.8, 0, 0])
    slide = plant.GetJointByName(models.BALL_SLIDE_JOINT)
    assert slide.get_translation(plant_context) == pytest.approx(0.4)
    assert slide.position_upper_limits()[0] == pytest.approx(0.8 - models.RIM_THICKNESS - 0.025)
    station.GetInputPort("ee_velocity_command").FixValue(context, np.zeros(3))
    assert station.GetOutputPort("true_ball_state").Eval(context)[0] == pytest.approx(0.5)


def far_end_sag(scenario: Scenario, duration: float = 2.0) -> np.ndarray:
    """Displacement (m) of the plank's far end after `duration` s at zero command."""
    station = make_sim_station(scenario)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.GetInputPort("ee_velocity_command").FixValue(context, np.zeros(3))
    plant = station.GetSubsystemByName("plant")
    human = plant.GetFrameByName(models.HUMAN_GRIP_FRAME)
    plant_context = plant.GetMyContextFromRoot(context)
    p0 = human.CalcPoseInWorld(plant_context).translation()
    simulator.AdvanceTo(duration)
    return human.CalcPoseInWorld(plant_context).translation() - p0


def test_fixture_holds_the_far_end_and_yields_to_commands():
    scenario = Scenario()  # fixture on, no human partner
    scenario.ball.initial_d = 0.9  # a load the arm's control model does not expect
    assert make_sim_station(scenario).HasSubsystemNamed("fixture")
    held = far_end_sag(scenario)
    scenario.fixture.enabled = False
    free = far_end_sag(scenario)
    assert abs(free[2]) > 1e-3  # the arm alone gives a little under the ball
    assert np.linalg.norm(held) < 0.1 * np.linalg.norm(free)
    # A commanded motion is tracked with the fixture on, too (it moves with it).
    scenario.fixture.enabled = True
    command = np.array([0.03, 0.02, -0.08])
    out = run_station(scenario, command, duration=1.5)
    v = window_velocities(out["t"], out["ee_pose"], start=0.5, window=1.0)[0]
    assert np.all(np.abs(v - command) <= 0.05 * np.abs(command)), v
    # No fixture when a human partner holds the far end.
    scenario.human.role = EqualPartner()
    assert not make_sim_station(scenario).HasSubsystemNamed("fixture")


def test_default_scenario_loads():
    scenario = load_scenario(DEFAULT_YAML)
    assert scenario.name == "sim_default"
    assert scenario.plant_config.time_step == Scenario().plant_config.time_step == 0.01
    assert scenario.plant_config.discrete_contact_approximation == "sap"
    assert scenario.plank == Scenario().plank and scenario.arm == Scenario().arm
    assert scenario.fixture.enabled and scenario.human.role == NoPartner()


def test_a_mistyped_key_is_named(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("plank:\n  lenght: 1.2\n")
    with pytest.raises(ScenarioError, match="lenght"):
        load_scenario(path)
    path.write_text("arm:\n  diff_ik_period: 0.0\n")
    with pytest.raises(ScenarioError, match="arm.diff_ik_period"):
        load_scenario(path)
    path.write_text("safety:\n  max_wrist_force: -5\n")
    with pytest.raises(ScenarioError, match="safety.max_wrist_force"):
        load_scenario(path)
    path.write_text("human:\n  role: !Equal {}\n")
    with pytest.raises(ScenarioError, match="human.role': !Equal is not one of"):
        load_scenario(path)
    path.write_text("lcm:\n  max_wrist_force: 60\n")  # moved to safety:
    with pytest.raises(ScenarioError, match="max_wrist_force"):
        load_scenario(path)


@pytest.mark.parametrize("text,message", [
    ("name: x\ncontrol_period: [1\n", r"YAML syntax error at line 3, column 1"),
    ("name: a\nhardware: false\nname: b\n", r"line 3: key 'name' repeated \(first at line 1\)"),
    ("plank:\n  length: 1.0\n  length: 2.0\n", r"line 3: key 'length' repeated"),
    ("- 1\n- 2\n", r"must hold a mapping"),
    ("command_limits:\n  max_velocity: [0.1, .inf, 0.2]\n",
     r"key 'command_limits.max_velocity\[1\]': must be a finite number, got inf"),
    ("control_period: .inf\n", r"key 'control_period': must be a finite number"),
    ("goal_steps: [[.nan, 0.5]]\n", r"key 'goal_steps\[0\]\[0\]': must be a finite number"),
])
def test_a_bad_file_is_one_clear_error(tmp_path, text, message):
    """Syntax errors, repeated keys, a non-mapping and non-finite numbers: ScenarioError
    naming the file and the line or key (no traceback from the YAML parser)."""
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(path)
    assert str(err.value).startswith(str(path))


def test_a_binary_file_is_refused(tmp_path):
    path = tmp_path / "bin.yaml"
    path.write_bytes(bytes(range(256)))
    with pytest.raises(ScenarioError, match="not a text"):
        load_scenario(path)


def test_torso_lift_raises_the_plant_and_the_control_model_alike():
    poses = []
    for lift in (0.0, 0.1):
        scenario = Scenario()
        scenario.arm.torso_lift = lift
        station = make_sim_station(scenario)
        context = station.CreateDefaultContext()
        station.GetInputPort("ee_velocity_command").FixValue(context, np.zeros(3))
        controller = station.GetSubsystemByName("arm_controller")
        desired = controller.GetOutputPort("desired_ee_pose").Eval(
            controller.GetMyContextFromRoot(context)
        )
        measured = station.GetOutputPort("ee_pose").Eval(context)
        assert desired[[0, 2, 4]] == pytest.approx(measured, abs=1e-9)
        poses.append(measured)
    assert poses[1] - poses[0] == pytest.approx([0.0, 0.1, 0.0], abs=1e-9)
