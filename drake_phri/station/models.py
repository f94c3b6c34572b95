"""Where the station's models live, their names, and the plank-and-ball SDF.

The plank and ball are written as SDF from the scenario's PlankConfig and BallConfig
(`plank_and_ball_sdf`); models/plank_and_ball.sdf is that text for the default
configs (a test keeps the two equal).

Plank frame (the `plank` body frame): origin at the robot's grip (d = 0) on the
plank's mid-plane, x along the plank toward the human's grip (d = 1, at x = length),
z normal to the plank's top face. The ball's centre rides a prismatic joint
`ball_slide` at height thickness/2 + radius, whose coordinate s is the distance from
the robot's grip along the plank, so d = s / length. The spin joint `ball_spin`
(about the plank's y axis) is tied to s by a coupler constraint s = radius * phi
(rolling without slipping); joint limits stop the ball at the rims.
"""

from __future__ import annotations

import os
from pathlib import Path

from drake_phri.station.scenario_schema import BallConfig, PlankConfig

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
PACKAGE_XML = MODELS_DIR / "package.xml"
PACKAGE_NAME = "drake_phri"
SCENE_DIRECTIVES = MODELS_DIR / "sim_station.dmd.yaml"
PLANK_SDF = MODELS_DIR / "plank_and_ball.sdf"
PLANK_SDF_URL = "package://drake_phri/plank_and_ball.sdf"

# Model instance, body, joint and frame names.
ARM_MODEL = "pr2_left_arm"
BASE_MODEL = "pr2_base"
PLANK_MODEL = "plank"
PLANK_BODY = "plank"
BALL_BODY = "ball"
BALL_SLIDE_JOINT = "ball_slide"
BALL_SPIN_JOINT = "ball_spin"
ROBOT_GRIP_FRAME = "robot_grip"  # on the plank, d = 0
HUMAN_GRIP_FRAME = "human_grip"  # on the plank, d = 1
TOOL_FRAME = "l_gripper_tool_frame"  # on the arm's palm
TORSO_LINK = "torso_lift_link"
FT_SENSOR_JOINT = "l_force_torque_joint"  # the sensor weld
ARM_JOINTS = (
    "l_shoulder_pan_joint",
    "l_shoulder_lift_joint",
    "l_upper_arm_roll_joint",
    "l_elbow_flex_joint",
    "l_forearm_roll_joint",
    "l_wrist_flex_joint",
    "l_wrist_roll_joint",
)
# The torso_lift_link pose in the robot base frame at torso_lift = 0 (m).
TORSO_ORIGIN = (-0.05, 0.0, 0.739675)

# Rim thickness along the plank (m); the ball stops when it touches a rim.
RIM_THICKNESS = 0.01


def make_parser(plant):
    """A pydrake Parser for `plant` whose package map holds `drake` and `drake_phri` only.

    Drake's default PackageMap declares the remote package `drake_models`, and
    refuses to be constructed when DRAKE_ALLOW_NETWORK denies `package_map` and
    that package is not in the download cache. So the Parser is constructed with
    `package_map` allowed for that moment only, and `drake_models` is then removed:
    a model that refers to it (or to any other remote package) fails at once,
    whatever the network setting.
    """
    from pydrake.multibody.parsing import Parser

    key = "DRAKE_ALLOW_NETWORK"
    policy = os.environ.get(key)
    denied = policy is not None and "package_map" not in policy.split(":")
    if denied:
        os.environ[key] = "package_map" if policy in ("", "none") else policy + ":package_map"
    try:
        parser = Parser(plant)
    finally:
        if denied:
            os.environ[key] = policy
    package_map = parser.package_map()
    if package_map.Contains("drake_models"):
        package_map.Remove("drake_models")
    package_map.AddPackageXml(str(PACKAGE_XML))
    return parser


def ball_travel_limits(plank: PlankConfig, ball: BallConfig) -> tuple[float, float]:
    """The range [s_min, s_max] (m) of the ball's centre along the plank."""
    lo = RIM_THICKNESS + ball.radius
    hi = plank.length - RIM_THICKNESS - ball.radius
    if hi <= lo:
        raise ValueError(
            f"plank.length {plank.length} m is too short for a ball of radius {ball.radius} m"
        )
    return lo, hi


def ball_start(plank: PlankConfig, ball: BallConfig) -> float:
    """The ball's start position s (m along the plank): ball.initial_d * length, clipped
    to its travel (ball_travel_limits)."""
    lo, hi = ball_travel_limits(plank, ball)
    return min(max(ball.initial_d * plank.length, lo), hi)


def ball_spin_inertia_factor(ball: BallConfig) -> float:
    """I = factor * m r^2: 2/5 for a solid ball, 2/3 for a thin hollow one."""
    return 2.0 / 3.0 if ball.hollow else 2.0 / 5.0


def plank_inertia(plank: PlankConfig) -> tuple[float, float, float]:
    """(Ixx, Iyy, Izz) (kg m^2) of the plank's board about its centre, plank frame axes:
    a solid box of length x width x thickness (the rims' mass is not modelled)."""
    m, x, y, z = plank.mass, plank.length, plank.width, plank.thickness
    return (m * (y * y + z * z) / 12.0, m * (x * x + z * z) / 12.0, m * (x * x + y * y) / 12.0)


def _inertia_xml(ixx: float, iyy: float, izz: float) -> str:
    return (
        f"<inertia><ixx>{ixx:.9g}</ixx><iyy>{iyy:.9g}</iyy><izz>{izz:.9g}</izz>"
        "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>"
    )


def plank_and_ball_sdf(plank: PlankConfig, ball: BallConfig) -> str:
    """SDF text of the plank (with rims and grip frames) and the ball on its joints."""
    L, W, T, h = plank.length, plank.width, plank.thickness, plank.rim_height
    r, mb = ball.radius, ball.mass
    return f"""<?xml version="1.0"?>
<!-- Generated by drake_phri.station.models.plank_and_ball_sdf; do not edit by hand.
     Plank {L} x {W} x {T} m, {plank.mass} kg, rims {h} m high; ball radius {r} m,
     {mb} kg, {"hollow" if ball.hollow else "solid"}. Frames: see models.py. -->
<sdf version="1.9">
  <model name="{PLANK_MODEL}">
{_plank_xml(plank)}
{_ball_xml(plank, ball)}
  </model>
</sdf>
"""


def _plank_xml(plank: PlankConfig) -> str:
    """The plank's link (board, rims) and its two grip frames."""
    L, W, T, h = plank.length, plank.width, plank.thickness, plank.rim_height
    rim_z = T / 2 + h / 2
    return f"""    <link name="{PLANK_BODY}">
      <inertial>
        <pose>{L / 2:.9g} 0 0 0 0 0</pose>
        <mass>{plank.mass:.9g}</mass>
        {_inertia_xml(*plank_inertia(plank))}
      </inertial>
      <visual name="board">
        <pose>{L / 2:.9g} 0 0 0 0 0</pose>
        <geometry><box><size>{L:.9g} {W:.9g} {T:.9g}</size></box></geometry>
        <material><diffuse>0.78 0.6 0.38 1</diffuse></material>
      </visual>
      <collision name="board">
        <pose>{L / 2:.9g} 0 0 0 0 0</pose>
        <geometry><box><size>{L:.9g} {W:.9g} {T:.9g}</size></box></geometry>
      </collision>
      <visual name="rim_robot">
        <pose>{RIM_THICKNESS / 2:.9g} 0 {rim_z:.9g} 0 0 0</pose>
        <geometry><box><size>{RIM_THICKNESS:.9g} {W:.9g} {h:.9g}</size></box></geometry>
        <material><diffuse>0.45 0.3 0.18 1</diffuse></material>
      </visual>
      <visual name="rim_human">
        <pose>{L - RIM_THICKNESS / 2:.9g} 0 {rim_z:.9g} 0 0 0</pose>
        <geometry><box><size>{RIM_THICKNESS:.9g} {W:.9g} {h:.9g}</size></box></geometry>
        <material><diffuse>0.45 0.3 0.18 1</diffuse></material>
      </visual>
    </link>
    <frame name="{ROBOT_GRIP_FRAME}" attached_to="{PLANK_BODY}">
      <pose relative_to="{PLANK_BODY}">0 0 0 0 0 0</pose>
    </frame>
    <frame name="{HUMAN_GRIP_FRAME}" attached_to="{PLANK_BODY}">
      <pose relative_to="{PLANK_BODY}">{L:.9g} 0 0 0 0 0</pose>
    </frame>"""


def _ball_xml(plank: PlankConfig, ball: BallConfig) -> str:
    """The ball's massless carrier on the slide joint and the ball on the spin joint."""
    r, mb = ball.radius, ball.mass
    lo, hi = ball_travel_limits(plank, ball)
    ib = ball_spin_inertia_factor(ball) * mb * r * r
    zc = plank.thickness / 2 + r
    stripe = f"{0.4 * r:.9g} {0.4 * r:.9g} {0.4 * r:.9g}"
    return f"""    <!-- Massless carrier: the ball's translation along the plank. -->
    <link name="ball_carrier">
      <pose relative_to="{PLANK_BODY}">0 0 {zc:.9g} 0 0 0</pose>
      <inertial>
        <mass>0</mass>
        {_inertia_xml(0.0, 0.0, 0.0)}
      </inertial>
    </link>
    <joint name="{BALL_SLIDE_JOINT}" type="prismatic">
      <parent>{PLANK_BODY}</parent>
      <child>ball_carrier</child>
      <axis>
        <xyz expressed_in="{PLANK_BODY}">1 0 0</xyz>
        <limit><lower>{lo:.9g}</lower><upper>{hi:.9g}</upper><effort>0</effort></limit>
        <dynamics><damping>0</damping></dynamics>
      </axis>
    </joint>
    <link name="{BALL_BODY}">
      <pose relative_to="ball_carrier">0 0 0 0 0 0</pose>
      <inertial>
        <mass>{mb:.9g}</mass>
        {_inertia_xml(ib, ib, ib)}
      </inertial>
      <visual name="ball">
        <geometry><sphere><radius>{r:.9g}</radius></sphere></geometry>
        <material><diffuse>0.85 0.1 0.1 1</diffuse></material>
      </visual>
      <visual name="stripe">
        <pose>0 0 {0.85 * r:.9g} 0 0 0</pose>
        <geometry><box><size>{stripe}</size></box></geometry>
        <material><diffuse>0.95 0.95 0.95 1</diffuse></material>
      </visual>
    </link>
    <joint name="{BALL_SPIN_JOINT}" type="continuous">
      <parent>ball_carrier</parent>
      <child>{BALL_BODY}</child>
      <axis>
        <xyz expressed_in="{PLANK_BODY}">0 1 0</xyz>
        <limit><effort>0</effort></limit>
        <dynamics><damping>0</damping></dynamics>
      </axis>
    </joint>"""
