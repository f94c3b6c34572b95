"""models/: parse offline with only the drake_phri package; no remote packages;
the arm's published numbers; the grip frames; the nominal posture."""

import re

import numpy as np
import pytest
from pydrake.multibody.parsing import LoadModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from drake_phri.station import models
from drake_phri.station.scenario import BallConfig, PlankConfig, Scenario
from drake_phri.station.sim_plant import NOMINAL_ARM_Q, make_arm_plant

# From ../shared/reference/PR2_AND_TASK_FACTS.md: (lower, upper) rad, None = continuous.
PR2_LIMITS = {
    "l_shoulder_pan_joint": (-0.715, 2.285),
    "l_shoulder_lift_joint": (-0.5236, 1.3963),
    "l_upper_arm_roll_joint": (-0.8, 3.9),
    "l_elbow_flex_joint": (-2.3213, 0.0),
    "l_forearm_roll_joint": None,
    "l_wrist_flex_joint": (-2.18, 0.0),
    "l_wrist_roll_joint": None,
}
PR2_EFFORT = [30, 30, 30, 30, 30, 10, 10]


def test_model_files_refer_to_no_remote_package():
    files = [p for p in models.MODELS_DIR.rglob("*") if p.is_file()]
    assert {p.name for p in files} >= {
        "package.xml",
        "pr2_left_arm.urdf",
        "pr2_base.sdf",
        "plank_and_ball.sdf",
        "sim_station.dmd.yaml",
    }
    for path in files:
        text = path.read_text()
        for scheme, rest in re.findall(r"([a-z]+)://([^\s\"'<>]*)", text):
            if scheme == "package":
                assert rest.startswith(models.PACKAGE_NAME + "/"), f"{path.name}: {rest}"
            else:  # only the URDF's drake namespace name, never a download
                assert (scheme, rest) == ("http", "drake.mit.edu"), f"{path.name}: {scheme}://"


def test_plank_sdf_file_is_the_generated_default():
    assert models.PLANK_SDF.read_text() == models.plank_and_ball_sdf(PlankConfig(), BallConfig())


def test_the_ball_starts_at_initial_d_within_its_travel():
    plank = PlankConfig(length=1.2)
    lo, hi = models.ball_travel_limits(plank, BallConfig())
    assert models.ball_start(plank, BallConfig(initial_d=0.3)) == pytest.approx(0.36)
    assert models.ball_start(plank, BallConfig(initial_d=0.0)) == lo == 0.01 + 0.03
    assert models.ball_start(plank, BallConfig(initial_d=1.0)) == hi


def test_the_plank_inertia_is_a_solid_box_of_its_size():
    ixx, iyy, izz = models.plank_inertia(PlankConfig(length=1.2, width=0.3, thickness=0.02,
                                                     mass=2.0))
    assert (ixx, iyy, izz) == pytest.approx(
        (2.0 * (0.09 + 0.0004) / 12, 2.0 * (1.44 + 0.0004) / 12, 2.0 * (1.44 + 0.09) / 12)
    )


def test_scene_parses_with_only_the_drake_phri_package():
    plant = MultibodyPlant(time_step=0.005)
    parser = models.make_parser(plant)
    assert sorted(parser.package_map().GetPackageNames()) == ["drake", "drake_phri"]
    ProcessModelDirectives(LoadModelDirectives(str(models.SCENE_DIRECTIVES)), plant, parser)
    plant.Finalize()
    arm = plant.GetModelInstanceByName(models.ARM_MODEL)
    assert plant.num_actuated_dofs(arm) == 7
    assert plant.num_positions() == 9  # 7 arm joints + ball slide + ball spin
    for name, limits in PR2_LIMITS.items():
        joint = plant.GetJointByName(name, arm)
        lo, hi = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        if limits is None:
            assert np.isinf(lo) and np.isinf(hi), name
        else:
            assert (lo, hi) == pytest.approx(limits), name
    efforts = [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()]
    assert efforts == PR2_EFFORT
    assert plant.GetBodyByName("l_gripper_palm_link").default_mass() == pytest.approx(0.58)
    # The F/T weld and the tool frame: +0.0356 m adapter, +0.18 m tool.
    ft = plant.GetJointByName(models.FT_SENSOR_JOINT, arm)
    assert ft.frame_on_parent().GetFixedPoseInBodyFrame().translation() == pytest.approx(
        [0.0356, 0, 0]
    )
    tool = plant.GetFrameByName(models.TOOL_FRAME, arm)
    assert tool.GetFixedPoseInBodyFrame().translation() == pytest.approx([0.18, 0, 0])
    # The grip frames: d = 0 at the robot's, d = 1 (plank length) at the human's.
    plank = plant.GetModelInstanceByName(models.PLANK_MODEL)
    robot = plant.GetFrameByName(models.ROBOT_GRIP_FRAME, plank)
    human = plant.GetFrameByName(models.HUMAN_GRIP_FRAME, plank)
    context = plant.CreateDefaultContext()
    p = human.CalcPose(context, robot).translation()
    assert p == pytest.approx([PlankConfig().length, 0, 0])


def test_a_remote_package_reference_fails():
    parser = models.make_parser(MultibodyPlant(time_step=0.0))
    with pytest.raises(RuntimeError, match="unknown package 'drake_models'"):
        parser.AddModelsFromUrl("package://drake_models/iiwa_description/urdf/iiwa14.urdf")


def test_nominal_posture_holds_the_plank_level_in_front_at_table_height():
    plant = make_arm_plant(Scenario(), with_payload=False)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, NOMINAL_ARM_Q)
    X = plant.GetFrameByName(models.TOOL_FRAME).CalcPoseInWorld(context)
    x, y, z = X.translation()
    assert 0.9 <= z <= 1.0
    assert y == pytest.approx(0.188)  # in front of the left shoulder
    assert x > 0.6
    # Hand level and pointing forward (+X), its z up.
    assert X.rotation().matrix() == pytest.approx(np.eye(3), abs=1e-9)
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    margin = np.minimum(NOMINAL_ARM_Q - lo, hi - NOMINAL_ARM_Q)
    assert margin.min() >= 0.15  # away from every limit (pan: 0.715, lift: 0.67, ...)
    # Away from singularities: the 6x7 Jacobian has a healthy smallest singular value.
    J = plant.CalcJacobianSpatialVelocity(
        context,
        JacobianWrtVariable.kV,
        plant.GetFrameByName(models.TOOL_FRAME),
        np.zeros(3),
        plant.world_frame(),
        plant.world_frame(),
    )
    assert np.linalg.svd(J, compute_uv=False).min() > 0.05
