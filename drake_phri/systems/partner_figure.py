"""PartnerFigure: the simulated human partner drawn in Meshcat (visualization only).

The HumanPartner (systems/human_partner.py) is a pair of springs acting on the plank at
its far-end grip G; it has no body in the plant. This system draws a simple human figure
holding the plank there: legs, torso, neck and head standing still at the grip's start
pose, and two arms (shoulder, upper arm, elbow, forearm, hand) whose hands are at the
grip, wherever the simulation has moved it, with the elbows solved by two-link
inverse kinematics. It reads the plant's body poses and writes Meshcat transforms
only: it has no state and changes nothing in the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Cylinder, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import Context, EventStatus, LeafSystem

DEFAULT_PREFIX = "/drake/partner"
SIDES = ("left", "right")  # the partner's own left and right (it faces -x)
ARM_PARTS = ("upper_arm", "elbow", "forearm", "hand")  # the moving parts of each arm
BODY_PARTS = ("left_leg", "right_leg", "torso", "neck", "head", "left_shoulder",
              "right_shoulder")  # the parts that stand still

SHIRT = Rgba(0.16, 0.38, 0.78, 1.0)
SKIN = Rgba(0.93, 0.74, 0.6, 1.0)
TROUSERS = Rgba(0.18, 0.2, 0.26, 1.0)


@dataclass(frozen=True)
class FigureDimensions:
    """The figure's sizes (m): a person of about 1.65 m standing `stance` m behind the
    grip (along +x), its shoulders at `shoulder_height` above the floor (z = 0)."""

    stance: float = 0.25  # grip to the torso's centre along +x
    hand_spacing: float = 0.16  # between the two hands, across the plank
    shoulder_width: float = 0.4  # between the shoulder joints
    shoulder_height: float = 1.36
    hip_height: float = 0.84
    upper_arm: float = 0.3  # shoulder to elbow
    forearm: float = 0.29  # elbow to the hand's centre
    torso_depth: float = 0.2
    head_radius: float = 0.105
    limb_radius: float = 0.045


def arm_points(
    shoulder: np.ndarray, hand: np.ndarray, upper: float, fore: float, outward: np.ndarray
) -> np.ndarray:
    """The elbow of a two-link arm from `shoulder` to `hand` (world, m).

    The elbow bends down and toward `outward` (a unit vector, the arm's side), in the
    plane of the shoulder, the hand and that direction. Out of reach (|hand - shoulder|
    >= upper + fore) the arm points straight at the hand."""
    reach = hand - shoulder
    d = float(np.linalg.norm(reach))
    if d < 1e-9:
        return shoulder + np.array([0.0, 0.0, -upper])
    u = reach / d
    if d >= upper + fore:
        return shoulder + upper * u
    d = max(d, abs(upper - fore) + 1e-9)
    along = (upper**2 - fore**2 + d**2) / (2.0 * d)
    height = float(np.sqrt(max(upper**2 - along**2, 0.0)))
    bend = np.array([0.0, 0.0, -1.0]) + 0.5 * outward
    bend = bend - float(bend @ u) * u
    norm = float(np.linalg.norm(bend))
    if norm < 1e-9:  # hand straight below or above the bend direction
        bend = np.array([1.0, 0.0, 0.0]) - float(u[0]) * u
        norm = float(np.linalg.norm(bend))
    return shoulder + along * u + height * bend / norm


def grip_hands(X_WG: RigidTransform, spacing: float) -> dict[str, np.ndarray]:
    """The hands (world, m) at the grip G, spacing apart along the grip frame's y axis
    (across the plank); "left" (the partner's left, facing -x) at -y."""
    across = X_WG.rotation().matrix()[:, 1] * (spacing / 2)
    p_WG = np.array(X_WG.translation())
    return {"left": p_WG - across, "right": p_WG + across}


def segment_pose(start: np.ndarray, end: np.ndarray) -> RigidTransform:
    """The pose of a Meshcat cylinder (axis z, centred) spanning start -> end."""
    axis = end - start
    length = float(np.linalg.norm(axis))
    R = RotationMatrix() if length < 1e-9 else RotationMatrix.MakeFromOneVector(axis, 2)
    return RigidTransform(R, 0.5 * (start + end))


class PartnerFigure(LeafSystem):
    """A human figure holding the plank's far end, drawn in Meshcat.

    Input ports:
      body_poses (abstract, list of RigidTransform): the plant's X_WB per BodyIndex
        (world frame, m), e.g. the sim station's `sim_body_poses`.

    Output ports:
      hand_positions (6): [p_W_left (3), p_W_right (3)] (m, world frame): the
        partner's hands, at the grip G (the point where the HumanPartner's springs act)
        +- hand_spacing / 2 along the plank's width (the grip frame's y axis); left is
        the partner's left (world -y, as it faces the robot along -x).
      elbow_positions (6): [p_W_left (3), p_W_right (3)] (m, world frame) of the elbows.

    Meshcat (on initialization, every `publish_period` s and when forced): the parts
    under `prefix` (default /drake/partner): the standing parts BODY_PARTS, fixed at the
    grip's start pose X_WG_start (feet on the floor z = 0, `stance` m behind the grip
    along +x, facing -x), and per arm `{side}_{part}` for ARM_PARTS, set from the
    current hand and elbow positions. Each transform is set with time_in_recording =
    the context time, so a Meshcat recording (MeshcatVisualizer.StartRecording) holds
    the arms' motion in its animation. Visualization only: no state, and the
    simulation is the same with or without it.
    """

    def __init__(
        self,
        meshcat: Meshcat,
        plank_body_index: BodyIndex | int,
        X_BG: RigidTransform,
        X_WG_start: RigidTransform,
        publish_period: float = 1 / 32,
        prefix: str = DEFAULT_PREFIX,
        dimensions: FigureDimensions = FigureDimensions(),
    ) -> None:
        super().__init__()
        if not publish_period > 0:
            raise ValueError(f"PartnerFigure: publish_period must be > 0, got {publish_period}")
        self.meshcat = meshcat
        self.prefix = prefix.rstrip("/")
        self.dims = dimensions
        self.publish_period = float(publish_period)
        self._body = int(BodyIndex(int(plank_body_index)))
        self._X_BG = RigidTransform(X_BG)
        p0 = np.array(X_WG_start.translation())
        dims = dimensions
        self.feet = np.array([p0[0] + dims.stance, p0[1], 0.0])
        half = dims.shoulder_width / 2
        # The partner faces -x: its left is world -y.
        self.shoulders = {
            "left": self.feet + [0.0, -half, dims.shoulder_height],
            "right": self.feet + [0.0, half, dims.shoulder_height],
        }
        self._outward = {"left": np.array([0.0, -1.0, 0.0]), "right": np.array([0.0, 1.0, 0.0])}
        self._objects_set = False

        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self.DeclareVectorOutputPort("hand_positions", 6, self._calc_hands)
        self.DeclareVectorOutputPort("elbow_positions", 6, self._calc_elbows)
        self.DeclareInitializationPublishEvent(self._on_initialize)
        self.DeclarePeriodicPublishEvent(self.publish_period, 0.0, self._draw)
        self.DeclareForcedPublishEvent(self._draw)

    def paths(self) -> list[str]:
        """Every Meshcat path the figure draws (standing parts, then the arms')."""
        return [f"{self.prefix}/{name}" for name in BODY_PARTS] + self.arm_paths()

    def arm_paths(self) -> list[str]:
        """The moving parts' paths, e.g. /drake/partner/left_hand."""
        return [f"{self.prefix}/{side}_{part}" for side in SIDES for part in ARM_PARTS]

    def hands(self, body_poses: list[RigidTransform]) -> dict[str, np.ndarray]:
        """The hands' world positions (m) for the plant's body poses."""
        return grip_hands(body_poses[self._body].multiply(self._X_BG), self.dims.hand_spacing)

    def elbows(self, hands: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The elbows' world positions (m) for the hands' positions."""
        return {
            side: arm_points(
                self.shoulders[side], hands[side], self.dims.upper_arm, self.dims.forearm,
                self._outward[side],
            )
            for side in SIDES
        }

    def _calc_hands(self, context: Context, output) -> None:
        hands = self.hands(self._poses.Eval(context))
        output.SetFromVector(np.concatenate([hands["left"], hands["right"]]))

    def _calc_elbows(self, context: Context, output) -> None:
        elbows = self.elbows(self.hands(self._poses.Eval(context)))
        output.SetFromVector(np.concatenate([elbows["left"], elbows["right"]]))

    def _set_objects(self) -> None:
        """The figure's shapes, and the standing parts' (fixed) transforms."""
        d, m, p = self.dims, self.meshcat, self.prefix
        legs_top = self.feet + [0.0, 0.0, d.hip_height]
        torso_height = d.shoulder_height + 0.05 - d.hip_height
        neck_base = d.shoulder_height + 0.05  # the torso's top
        head = self.feet + [0.0, 0.0, neck_base + 0.06 + d.head_radius * 0.9]
        for side, sign in (("left", -1.0), ("right", 1.0)):
            hip = legs_top + [0.0, sign * 0.1, 0.0]
            m.SetObject(f"{p}/{side}_leg", Cylinder(0.065, d.hip_height), TROUSERS)
            m.SetTransform(f"{p}/{side}_leg", segment_pose(hip - [0, 0, d.hip_height], hip))
            m.SetObject(f"{p}/{side}_shoulder", Sphere(d.limb_radius + 0.015), SHIRT)
            m.SetTransform(f"{p}/{side}_shoulder", RigidTransform(self.shoulders[side]))
            m.SetObject(f"{p}/{side}_upper_arm", Cylinder(d.limb_radius, d.upper_arm), SHIRT)
            m.SetObject(f"{p}/{side}_elbow", Sphere(d.limb_radius), SKIN)
            m.SetObject(f"{p}/{side}_forearm", Cylinder(d.limb_radius * 0.85, d.forearm), SKIN)
            m.SetObject(f"{p}/{side}_hand", Sphere(0.045), SKIN)
        m.SetObject(f"{p}/torso", Box(d.torso_depth, d.shoulder_width, torso_height), SHIRT)
        m.SetTransform(
            f"{p}/torso", RigidTransform(legs_top + [0.0, 0.0, torso_height / 2])
        )
        m.SetObject(f"{p}/neck", Cylinder(0.05, 0.08), SKIN)
        m.SetTransform(f"{p}/neck", RigidTransform(self.feet + [0.0, 0.0, neck_base + 0.03]))
        m.SetObject(f"{p}/head", Sphere(d.head_radius), SKIN)
        m.SetTransform(f"{p}/head", RigidTransform(head))
        self._objects_set = True

    def _on_initialize(self, context: Context) -> EventStatus:
        self._objects_set = False
        return self._draw(context)

    def _draw(self, context: Context) -> EventStatus:
        """Sets the arms' transforms (recorded at the context time when recording)."""
        if not self._objects_set:
            self._set_objects()
        hands = self.hands(self._poses.Eval(context))
        elbows = self.elbows(hands)
        t = context.get_time()
        for side in SIDES:
            shoulder, elbow, hand = self.shoulders[side], elbows[side], hands[side]
            poses = {
                "upper_arm": segment_pose(shoulder, elbow),
                "elbow": RigidTransform(elbow),
                "forearm": segment_pose(elbow, hand),
                "hand": RigidTransform(hand),
            }
            for part in ARM_PARTS:
                self.meshcat.SetTransform(f"{self.prefix}/{side}_{part}", poses[part], t)
        return EventStatus.Succeeded()
