"""PredictedBallBand: the forward model's predicted ball drawn on the plank in Meshcat
(visualization only)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import Context, EventStatus, LeafSystem

from drake_phri.learning.vectors import STATE_DIM, D

DEFAULT_PREFIX = "/drake/forward_model"
BAND = "ball_band"  # the 2-sigma band along the plank
BALL = "predicted_ball"  # a small sphere at the predicted d
BAND_COLOR = Rgba(1.0, 0.55, 0.0, 0.35)
BALL_COLOR = Rgba(1.0, 0.55, 0.0, 0.6)
SIGMAS = 2.0


class PredictedBallBand(LeafSystem):
    """The predicted ball position d and its +-2 sigma band, drawn along the plank.

    Input ports:
      body_poses (abstract, list of RigidTransform): the plant's X_WB per BodyIndex
        (world frame, m), e.g. the sim station's `sim_body_poses`.
      next_state_mean (7): the forward model's predicted s (ForwardModelSystem); its d
        (entry 4, scaled: 0 robot grip, 1 partner grip) is drawn.
      next_state_std (7): its std; d's sets the band's half-length (sigmas std).

    Output ports:
      band_ends (6): [p_W_low (3), p_W_high (3)] (m, world frame): the ball centre's
        points at d - sigmas std and d + sigmas std, clipped to [0, 1], on the plank as
        it is now; nan when there is no prediction.
      predicted_ball (3): p_W (m, world frame) of the ball centre at the predicted d.

    Meshcat (on initialization, every `publish_period` s and when forced): under
    `prefix`, a translucent box BAND spanning band_ends (as thick as the ball) and a
    sphere BALL at predicted_ball, each transform and the band's scale set with
    time_in_recording = the context time (a recording animates them); hidden while
    there is no prediction. No state; the simulation is the same with or without it.
    """

    def __init__(
        self,
        meshcat: Meshcat,
        plank_body_index: BodyIndex | int,
        plank_length: float,
        ball_height: float,
        ball_radius: float,
        publish_period: float = 1 / 32,
        prefix: str = DEFAULT_PREFIX,
    ) -> None:
        super().__init__()
        if not (plank_length > 0 and ball_radius > 0 and publish_period > 0):
            raise ValueError("PredictedBallBand: plank_length, ball_radius, publish_period > 0")
        self.meshcat = meshcat
        self.prefix = prefix.rstrip("/")
        self.publish_period = float(publish_period)
        self._body = int(BodyIndex(int(plank_body_index)))
        self._length = float(plank_length)
        self._height = float(ball_height)  # ball centre above the plank frame's x axis
        self._radius = float(ball_radius)
        self._objects_set = False
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self._mean = self.DeclareVectorInputPort("next_state_mean", STATE_DIM)
        self._std = self.DeclareVectorInputPort("next_state_std", STATE_DIM)
        self.DeclareVectorOutputPort("band_ends", 6, self._calc_ends)
        self.DeclareVectorOutputPort("predicted_ball", 3, self._calc_ball)
        self.DeclareInitializationPublishEvent(self._on_initialize)
        self.DeclarePeriodicPublishEvent(self.publish_period, 0.0, self._draw)
        self.DeclareForcedPublishEvent(self._draw)

    def paths(self) -> list[str]:
        """The Meshcat paths it draws."""
        return [f"{self.prefix}/{BAND}", f"{self.prefix}/{BALL}"]

    def _band(self, context: Context) -> tuple[RigidTransform, float, float, float]:
        """(X_WP, d, d_low, d_high): the plank's pose and the clipped band (nan: none)."""
        X_WP = self._poses.Eval(context)[self._body]
        d = float(self._mean.Eval(context)[D])
        half = SIGMAS * float(self._std.Eval(context)[D])
        if not (np.isfinite(d) and np.isfinite(half)):
            return X_WP, np.nan, np.nan, np.nan
        return X_WP, d, min(max(d - half, 0.0), 1.0), min(max(d + half, 0.0), 1.0)

    def _point(self, X_WP: RigidTransform, d: float) -> np.ndarray:
        return np.array(X_WP.multiply([d * self._length, 0.0, self._height]))

    def _calc_ends(self, context: Context, output) -> None:
        X_WP, _, low, high = self._band(context)
        output.SetFromVector(np.concatenate([self._point(X_WP, low), self._point(X_WP, high)]))

    def _calc_ball(self, context: Context, output) -> None:
        X_WP, d, _, _ = self._band(context)
        output.SetFromVector(self._point(X_WP, d))

    def _on_initialize(self, context: Context) -> EventStatus:
        self._objects_set = False
        return self._draw(context)

    def _draw(self, context: Context) -> EventStatus:
        m, t = self.meshcat, context.get_time()
        band, ball = self.paths()
        if not self._objects_set:
            size = 2 * self._radius
            m.SetObject(band, Box(1.0, size * 1.2, size * 1.2), BAND_COLOR)
            m.SetObject(ball, Sphere(self._radius * 0.6), BALL_COLOR)
            self._objects_set = True
        X_WP, d, low, high = self._band(context)
        shown = bool(np.isfinite(d))
        m.SetProperty(band, "visible", shown, t)
        m.SetProperty(ball, "visible", shown, t)
        if not shown:
            return EventStatus.Succeeded()
        centre = self._point(X_WP, 0.5 * (low + high))
        m.SetTransform(band, RigidTransform(X_WP.rotation(), centre), t)
        # The unit box's x along the plank, scaled to the band's length (at least 1 mm).
        m.SetProperty(band, "scale", [max((high - low) * self._length, 1e-3), 1.0, 1.0], t)
        m.SetTransform(ball, RigidTransform(X_WP.rotation(), self._point(X_WP, d)), t)
        return EventStatus.Succeeded()
