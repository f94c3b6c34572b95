"""HumanPartner: the simulated human holding the plank's far end (d = 1) with both hands."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from drake_phri.systems.configs import HumanPartnerConfig

# Default ball-controller gains per role: tilt of the human's end (rad) per unit of
# d - d* and per unit of d_dot (1/s). `leader` can do the task alone; `equal` shares
# it (half the leader's gains); `follower` and `passive` only hold the plank.
ROLE_GAINS: dict[str, tuple[float, float]] = {
    "leader": (0.35, 0.35),
    "equal": (0.175, 0.175),
    "follower": (0.0, 0.0),
    "passive": (0.0, 0.0),
}


def role_gains(config: HumanPartnerConfig) -> tuple[float, float]:
    """(kp, kd) of the human's ball controller: the config's, or the role's default for 0."""
    if config.role not in ROLE_GAINS:
        raise ValueError(
            f"HumanPartner: human.role '{config.role}' is not one of {', '.join(ROLE_GAINS)}"
        )
    kp_default, kd_default = ROLE_GAINS[config.role]
    return (config.kp or kp_default, config.kd or kd_default)


class HumanPartner(LeafSystem):
    """An impedance-controlled pair of hands with its own delayed, noisy ball controller.

    Input ports:
      body_poses (abstract, list of RigidTransform): the plant's X_WB per BodyIndex.
      body_spatial_velocities (abstract, list of SpatialVelocity): the plant's V_WB.
      ball_state (2): true [d, d_dot] (d scaled to [0, 1], d_dot in 1/s).
      goal (1): the goal d* the human knows. Optional: left unconnected, the
        human follows `goal_steps` ([[t, d*], ...], the first from t = 0).

    Output ports:
      spatial_force (abstract, list of one ExternallyAppliedSpatialForce): on the
        plank body at the grip point G. Translational: K (p_ref - p_WG) +
        B (v_ref - v_WG) + [0, 0, support] (N, world frame); rotational:
        K_r * (angle-axis of R_ref R_WG^T) - B_r w_WG (N m, world frame).
      wrench (6): the same force as [tx, ty, tz, fx, fy, fz], world frame, at G.
      reference (3): [x_ref, z_ref, tilt_ref] of the hand: world x, z (m) and the
        tilt of the plank the human aims at (rad, > 0 = its end raised).

    Behaviour (discrete update every config.update_period s):
      - sees [d, d_dot] plus Gaussian noise (noise_std, velocity_noise_std) through
        a delay line of config.delay s; sees nothing during a look_away interval,
        before the delay line has filled, or when an input is not finite;
      - when it sees the ball: tilt target phi = clip(kp (d - d*) + kd d_dot,
        +-max_tilt), i.e. it raises its end (z up at d = 1, the ball rolls toward
        the robot) when the ball is beyond the goal; when it does not see the ball
        it relaxes to the level plank (phi = 0);
      - the hand's height offset L sin(phi) is reached through a critically damped
        second-order filter (95 % after config.reach_time s), a smooth stand-in
        for minimum-jerk reaching; the reference pitch follows the tilt;
      - holds its horizontal position (role follower: the horizontal reference
        yields to the plank with time constant follow_time_constant).
    Noise of update k comes from numpy.random.default_rng([seed, k]). A
    non-finite pose or velocity gives a zero force (never an exception).
    """

    def __init__(
        self,
        config: HumanPartnerConfig,
        plank_body_index: BodyIndex | int,
        X_BG: RigidTransform,
        X_WG_start: RigidTransform,
        plank_travel: float = 1.0,
        support_force: float = 0.0,
        goal_steps: Sequence[Sequence[float]] = ((0.0, 0.5),),
    ) -> None:
        super().__init__()
        self.kp, self.kd = role_gains(config)
        if not config.update_period > 0 or config.delay < 0:
            raise ValueError("HumanPartner: need human.update_period > 0 and human.delay >= 0")
        if not config.reach_time > 0 or not config.follow_time_constant > 0:
            raise ValueError("HumanPartner: human.reach_time, follow_time_constant must be > 0")
        if config.seed < 0:
            raise ValueError(f"HumanPartner: human.seed must be >= 0, got {config.seed}")
        if not plank_travel > 0:
            raise ValueError(f"HumanPartner: plank_travel must be > 0, got {plank_travel}")
        for i, interval in enumerate(config.look_away):
            if len(interval) != 2 or interval[1] < interval[0]:
                raise ValueError(f"HumanPartner: look_away[{i}] needs [t_start, t_end]")
        if not goal_steps or any(len(step) != 2 for step in goal_steps):
            raise ValueError(f"HumanPartner: goal_steps needs [[t, d*], ...], got {goal_steps}")
        self._goal_steps = [(float(t), float(g)) for t, g in goal_steps]
        self.config = config
        self.body_index = BodyIndex(int(plank_body_index))
        self.X_BG = RigidTransform(X_BG)
        self.X_WG_start = RigidTransform(X_WG_start)
        self.plank_travel = float(plank_travel)
        self.support_force = float(support_force)
        self._delay_steps = int(round(config.delay / config.update_period))
        self._body = int(self.body_index)
        self._p_BG = np.array(self.X_BG.translation())
        self._R_BG = self.X_BG.rotation().matrix()

        # Reaching filter h'' = w^2 (h* - h) - 2 w h', exact zero-order-hold discretisation.
        w = 4.744 / config.reach_time  # critically damped: 95 % of a step after reach_time
        a = np.array([[0.0, 1.0], [-(w**2), -2.0 * w]])
        b = np.array([[0.0], [w**2]])
        m = scipy.linalg.expm(np.block([[a, b], [np.zeros((1, 3))]]) * config.update_period)
        self._reach_a, self._reach_b = m[:2, :2], m[:2, 2]

        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self._body_velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", AbstractValue.Make([SpatialVelocity.Zero()])
        )
        self._ball = self.DeclareVectorInputPort("ball_state", 2)
        self._goal = self.DeclareVectorInputPort("goal", 1)

        # Delay line of observations [d, d_dot, seen], newest first.
        self._seen = self.DeclareDiscreteState(np.zeros(3 * (self._delay_steps + 1)))
        # Hand reference [height offset h, h_dot, x_ref, x_ref_dot].
        p0 = self.X_WG_start.translation()
        self._hand = self.DeclareDiscreteState(np.array([0.0, 0.0, p0[0], 0.0]))
        # The same reference as a pose: [p_ref (3), R_ref (9, row-major), v_ref (3)].
        self._target = self.DeclareDiscreteState(self._reference(0.0, 0.0, p0[0], 0.0))
        self._count = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(config.update_period, 0.0, self._update)

        force_tickets = {
            self.input_port_ticket(self._body_poses.get_index()),
            self.input_port_ticket(self._body_velocities.get_index()),
            self.xd_ticket(),
        }
        self._wrench_port = self.DeclareVectorOutputPort(
            "wrench", 6, self._calc_wrench, prerequisites_of_calc=force_tickets
        )
        self.DeclareAbstractOutputPort(
            "spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_force,
            prerequisites_of_calc={self._wrench_port.cache_entry().ticket()},
        )
        self.DeclareVectorOutputPort(
            "reference", 3, self._calc_reference, prerequisites_of_calc={self.xd_ticket()}
        )

    # --- the human's own loop -------------------------------------------------------
    def looking_away(self, t: float) -> bool:
        """True while t is inside one of the config's look_away intervals."""
        return any(t0 <= t < t1 for t0, t1 in self.config.look_away)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        cfg = self.config
        t = context.get_time()
        count = context.get_discrete_state(self._count).GetAtIndex(0) + 1.0
        discrete_state.get_mutable_vector(self._count).SetAtIndex(0, count)
        rng = np.random.default_rng([cfg.seed, int(count)])
        noise = rng.standard_normal(2)

        ball = np.asarray(self._ball.Eval(context), dtype=float)
        goal = self._goal_now(context, t)
        seen = bool(np.all(np.isfinite(ball)) and not self.looking_away(t))
        observation = np.array(
            [
                ball[0] + cfg.noise_std * noise[0],
                ball[1] + cfg.velocity_noise_std * noise[1],
                1.0,
            ]
            if seen
            else [0.0, 0.0, 0.0]
        )
        line = context.get_discrete_state(self._seen).CopyToVector()
        line = np.concatenate([observation, line[:-3]])
        discrete_state.get_mutable_vector(self._seen).SetFromVector(line)

        d_seen, d_dot_seen, was_seen = line[-3:]
        phi = 0.0
        if was_seen == 1.0 and np.isfinite(goal):
            phi = self.kp * (d_seen - goal) + self.kd * d_dot_seen
            phi = float(np.clip(phi, -cfg.max_tilt, cfg.max_tilt))
        target = self.plank_travel * np.sin(phi)

        h, h_dot, x_ref, _ = context.get_discrete_state(self._hand).CopyToVector()
        h, h_dot = self._reach_a @ np.array([h, h_dot]) + self._reach_b * target
        x_ref_dot = 0.0
        if cfg.role == "follower":
            x_grip = self._grip_position(context)[0]
            if np.isfinite(x_grip):
                x_ref_dot = (x_grip - x_ref) / cfg.follow_time_constant
                x_ref += cfg.update_period * x_ref_dot
        discrete_state.get_mutable_vector(self._hand).SetFromVector([h, h_dot, x_ref, x_ref_dot])
        discrete_state.get_mutable_vector(self._target).SetFromVector(
            self._reference(h, h_dot, x_ref, x_ref_dot)
        )

    def _goal_now(self, context: Context, t: float) -> float:
        if self._goal.HasValue(context):
            return float(self._goal.Eval(context)[0])
        goal = self._goal_steps[0][1]
        for t_step, d_star in self._goal_steps:
            if t >= t_step:
                goal = d_star
        return float(goal)

    def _grip_position(self, context: Context) -> np.ndarray:
        X_WB = self._body_poses.Eval(context)[self._body]
        return X_WB.translation() + X_WB.rotation().matrix() @ self._p_BG

    # --- the hand's impedance -------------------------------------------------------
    def _reference(self, h: float, h_dot: float, x_ref: float, x_ref_dot: float) -> np.ndarray:
        """[p_ref (3), R_ref (9, row-major), v_ref (3)] of the hand, world frame."""
        p0 = self.X_WG_start.translation()
        p_ref = np.array([x_ref, p0[1], p0[2] + h])
        alpha = float(np.arcsin(np.clip(h / self.plank_travel, -1.0, 1.0)))
        R_ref = RotationMatrix.MakeYRotation(-alpha) @ self.X_WG_start.rotation()
        return np.concatenate([p_ref, R_ref.matrix().reshape(-1), [x_ref_dot, 0.0, h_dot]])

    def _calc_wrench(self, context: Context, output: BasicVector) -> None:
        """[tau, f] at G, world frame; zeros when the plant's pose or velocity is not finite."""
        cfg = self.config
        X_WB = self._body_poses.Eval(context)[self._body]
        V_WB = self._body_velocities.Eval(context)[self._body]
        R_WB = X_WB.rotation().matrix()
        p_WB = X_WB.translation()
        w = V_WB.rotational()
        v = V_WB.translational()
        if not (np.isfinite(R_WB.sum() + p_WB.sum() + w.sum() + v.sum())):
            output.SetZero()
            return
        target = context.get_discrete_state(self._target).get_value()
        p_ref, R_ref, v_ref = target[:3], target[3:12].reshape(3, 3), target[12:]
        r = R_WB @ self._p_BG
        p_WG = p_WB + r
        v_WG = v + _cross(w, r)
        force = cfg.stiffness * (p_ref - p_WG) + cfg.damping * (v_ref - v_WG)
        force[2] += self.support_force
        torque = cfg.rotational_stiffness * _rotation_vector(R_ref @ (R_WB @ self._R_BG).T)
        torque -= cfg.rotational_damping * w
        output.SetFromVector(np.concatenate([torque, force]))

    def _calc_spatial_force(self, context: Context, output: AbstractValue) -> None:
        wrench = self._wrench_port.Eval(context)  # cached by the wrench output port
        force = ExternallyAppliedSpatialForce()
        force.body_index = self.body_index
        force.p_BoBq_B = self._p_BG
        force.F_Bq_W = SpatialForce(tau=wrench[:3], f=wrench[3:])
        output.set_value([force])

    def _calc_reference(self, context: Context, output: BasicVector) -> None:
        target = context.get_discrete_state(self._target).get_value()
        h = context.get_discrete_state(self._hand).GetAtIndex(0)
        tilt = float(np.arcsin(np.clip(h / self.plank_travel, -1.0, 1.0)))
        output.SetFromVector([target[0], target[2], tilt])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _rotation_vector(R: np.ndarray) -> np.ndarray:
    """angle * axis of the rotation matrix R (the log map), angle in [0, pi]."""
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    cos_angle = min(1.0, max(-1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    angle = float(np.arccos(cos_angle))
    if angle < 1e-6:
        return 0.5 * vee
    if angle > np.pi - 1e-3:  # near a half turn the vee part vanishes: use Drake's
        aa = RotationMatrix(R).ToAngleAxis()
        return aa.angle() * np.asarray(aa.axis())
    return angle / (2.0 * np.sin(angle)) * vee
