"""HumanPartner: the simulated human holding the plank's far end (d = 1) with both hands."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce, SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from drake_phri.systems.configs import (
    EqualPartner,
    FollowerPartner,
    HumanPartnerConfig,
    LeaderPartner,
    PartnerRole,
    PassivePartner,
)


def role_gains(role: PartnerRole) -> tuple[float, float]:
    """(kp, kd) of the human's ball controller: the role's (0, 0 for a role that does not
    control the ball); ValueError for NoPartner or anything not a partner role."""
    if isinstance(role, (EqualPartner, LeaderPartner)):
        return role.kp, role.kd
    if isinstance(role, (FollowerPartner, PassivePartner)):
        return 0.0, 0.0
    raise ValueError(
        "HumanPartner: human.role must be EqualPartner, LeaderPartner, FollowerPartner or "
        f"PassivePartner (systems/configs.py), got {role!r}"
    )


def check_partner_config(config: HumanPartnerConfig) -> None:
    """ValueError naming the human.* setting that HumanPartner cannot run with."""
    role_gains(config.role)
    if not config.update_period > 0 or config.delay < 0:
        raise ValueError("HumanPartner: need human.update_period > 0 and human.delay >= 0")
    if not config.reach_time > 0:
        raise ValueError("HumanPartner: human.reach_time must be > 0")
    if isinstance(config.role, FollowerPartner) and not config.role.follow_time_constant > 0:
        raise ValueError("HumanPartner: human.role.follow_time_constant must be > 0")
    if config.seed < 0:
        raise ValueError(f"HumanPartner: human.seed must be >= 0, got {config.seed}")
    for i, interval in enumerate(config.look_away):
        if len(interval) != 2 or interval[1] < interval[0]:
            raise ValueError(f"HumanPartner: look_away[{i}] needs [t_start, t_end]")


def reaching_filter(reach_time: float, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of the reaching filter h'' = w^2 (h* - h) - 2 w h' over one period (exact
    zero-order-hold discretisation): [h, h_dot] <- A [h, h_dot] + b h*."""
    w = 4.744 / reach_time  # critically damped: 95 % of a step after reach_time
    a = np.array([[0.0, 1.0], [-(w**2), -2.0 * w]])
    b = np.array([[0.0], [w**2]])
    m = scipy.linalg.expm(np.block([[a, b], [np.zeros((1, 3))]]) * period)
    return m[:2, :2], m[:2, 2]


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
      - holds its horizontal position (FollowerPartner: the horizontal reference
        yields to the plank with time constant role.follow_time_constant).
    kp, kd are the role's (role_gains: EqualPartner's, LeaderPartner's; 0 for the
    FollowerPartner and the PassivePartner).
    Noise of update k comes from numpy.random.default_rng([seed, k]). A
    non-finite pose or velocity gives a zero force (never an exception).
    """

    def __init__(
        self,
        config: HumanPartnerConfig,
        plank_body_index: BodyIndex | int,
        X_BG: RigidTransform,
        X_WG_start: RigidTransform,
        goal_steps: Sequence[Sequence[float]] = ((0.0, 0.5),),
        plank_travel: float = 1.0,
        support_force: float = 0.0,
    ) -> None:
        super().__init__()
        check_partner_config(config)
        if not plank_travel > 0:
            raise ValueError(f"HumanPartner: plank_travel must be > 0, got {plank_travel}")
        if not goal_steps or any(len(step) != 2 for step in goal_steps):
            raise ValueError(f"HumanPartner: goal_steps needs [[t, d*], ...], got {goal_steps}")
        self.kp, self.kd = role_gains(config.role)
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
        self._p0 = np.array(self.X_WG_start.translation())
        self._R0 = self.X_WG_start.rotation()
        self._look_away = [(float(t0), float(t1)) for t0, t1 in config.look_away]
        # The follower's horizontal time constant (None: the hand holds its x).
        self._follow_time = None
        if isinstance(config.role, FollowerPartner):
            self._follow_time = config.role.follow_time_constant
        self._reach_a, self._reach_b = reaching_filter(config.reach_time, config.update_period)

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
        self._declare_outputs()

    def _declare_outputs(self) -> None:
        # The plant reads spatial_force once per plant step: the force is computed there
        # (one Python call per step) and the wrench output is read from its cache.
        force_tickets = {
            self.input_port_ticket(self._body_poses.get_index()),
            self.input_port_ticket(self._body_velocities.get_index()),
            self.xd_ticket(),
        }
        self._force_port = self.DeclareAbstractOutputPort(
            "spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_spatial_force,
            prerequisites_of_calc=force_tickets,
        )
        self._wrench_port = self.DeclareVectorOutputPort(
            "wrench",
            6,
            self._calc_wrench,
            prerequisites_of_calc={self._force_port.cache_entry().ticket()},
        )
        self._force = ExternallyAppliedSpatialForce()  # the output's template
        self._force.body_index = self.body_index
        self._force.p_BoBq_B = self._p_BG
        self.DeclareVectorOutputPort(
            "reference", 3, self._calc_reference, prerequisites_of_calc={self.xd_ticket()}
        )

    # --- the human's own loop -------------------------------------------------------
    def looking_away(self, t: float) -> bool:
        """True while t is inside one of the config's look_away intervals."""
        return any(t0 <= t < t1 for t0, t1 in self._look_away)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        # Runs every plant step: plain floats and views into the state where that
        # gives the same numbers; NumPy's sin, arcsin and matrix products are kept.
        cfg = self.config
        t = context.get_time()
        state = context.get_discrete_state()
        count = state.get_value(self._count)[0] + 1.0
        discrete_state.get_mutable_value(self._count)[0] = count
        noise = np.random.default_rng([cfg.seed, int(count)]).standard_normal(2)

        d, d_dot = self._ball.Eval(context)
        goal = self._goal_now(context, t)
        line = discrete_state.get_mutable_value(self._seen)  # [newest, ..., oldest]
        line[3:] = state.get_value(self._seen)[:-3]
        if math.isfinite(d) and math.isfinite(d_dot) and not self.looking_away(t):
            line[0] = d + cfg.noise_std * noise[0]
            line[1] = d_dot + cfg.velocity_noise_std * noise[1]
            line[2] = 1.0
        else:
            line[:3] = 0.0
        d_seen, d_dot_seen, was_seen = line[-3:]

        phi = 0.0
        if was_seen == 1.0 and math.isfinite(goal):
            phi = self.kp * (d_seen - goal) + self.kd * d_dot_seen
            phi = float(min(max(phi, -cfg.max_tilt), cfg.max_tilt))  # = np.clip's
        target = self.plank_travel * np.sin(phi)

        h, h_dot, x_ref, _ = state.get_value(self._hand)
        h, h_dot = self._reach_a @ np.array([h, h_dot]) + self._reach_b * target
        x_ref_dot = 0.0
        if self._follow_time is not None:
            x_grip = self._grip_position(context)[0]
            if np.isfinite(x_grip):
                x_ref_dot = (x_grip - x_ref) / self._follow_time
                x_ref += cfg.update_period * x_ref_dot
        hand = discrete_state.get_mutable_value(self._hand)
        hand[0], hand[1], hand[2], hand[3] = h, h_dot, x_ref, x_ref_dot
        self._write_reference(
            h, h_dot, x_ref, x_ref_dot, discrete_state.get_mutable_value(self._target)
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
        out = np.empty(15)
        self._write_reference(h, h_dot, x_ref, x_ref_dot, out)
        return out

    def _write_reference(
        self, h: float, h_dot: float, x_ref: float, x_ref_dot: float, out: np.ndarray
    ) -> None:
        """_reference's vector written into `out` (15)."""
        p0 = self._p0
        alpha = float(np.arcsin(min(max(h / self.plank_travel, -1.0), 1.0)))  # = np.clip's
        R_ref = RotationMatrix.MakeYRotation(-alpha) @ self._R0
        out[0], out[1], out[2] = x_ref, p0[1], p0[2] + h
        out[3:12] = R_ref.matrix().reshape(-1)
        out[12], out[13], out[14] = x_ref_dot, 0.0, h_dot

    def _calc_spatial_force(self, context: Context, output: AbstractValue) -> None:
        """The hand's force on the plank at G, world frame (zero when the plant's pose
        or velocity is not finite); read by the plant once per step.

        K (p_ref - p_WG) + B (v_ref - v_WG) + [0, 0, support] and K_r log(R_ref R_WG^T)
        - B_r w: the matrix products in NumPy (BLAS), the rest in plain floats, which
        round the same as NumPy's elementwise operations."""
        cfg = self.config
        X_WB = self._body_poses.Eval(context)[self._body]
        V_WB = self._body_velocities.Eval(context)[self._body]
        R_WB = X_WB.rotation().matrix()
        p_WB = X_WB.translation()
        w = V_WB.rotational()
        v = V_WB.translational()
        if not math.isfinite(R_WB.sum() + p_WB.sum() + w.sum() + v.sum()):
            self._force.F_Bq_W = SpatialForce.Zero()
            output.set_value([self._force])
            return
        target = context.get_discrete_state(self._target).get_value()
        r = R_WB @ self._p_BG
        R_err = target[3:12].reshape(3, 3) @ (R_WB @ self._R_BG).T  # R_ref R_WG^T
        p0, p1, p2 = p_WB.tolist()
        r0, r1, r2 = r.tolist()
        w0, w1, w2 = w.tolist()
        v0, v1, v2 = v.tolist()
        t = target.tolist()  # [p_ref (3), R_ref (9), v_ref (3)]
        k, b = cfg.stiffness, cfg.damping
        # p_WG = p_WB + r, v_WG = v + w x r
        f0 = k * (t[0] - (p0 + r0)) + b * (t[12] - (v0 + (w1 * r2 - w2 * r1)))
        f1 = k * (t[1] - (p1 + r1)) + b * (t[13] - (v1 + (w2 * r0 - w0 * r2)))
        f2 = k * (t[2] - (p2 + r2)) + b * (t[14] - (v2 + (w0 * r1 - w1 * r0)))
        f2 += self.support_force
        e0, e1, e2 = _rotation_vector_of(R_err)
        kr, br = cfg.rotational_stiffness, cfg.rotational_damping
        torque = [kr * e0 - br * w0, kr * e1 - br * w1, kr * e2 - br * w2]
        self._force.F_Bq_W = SpatialForce(tau=torque, f=[f0, f1, f2])
        output.set_value([self._force])

    def _calc_wrench(self, context: Context, output: BasicVector) -> None:
        """[tau, f] at G, world frame: the spatial_force output's, from its cache."""
        (force,) = self._force_port.Eval(context)
        output.SetFromVector(force.F_Bq_W.get_coeffs())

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
    return np.array(_rotation_vector_of(np.asarray(R, dtype=float)))


def _rotation_vector_of(R: np.ndarray) -> tuple[float, float, float]:
    """_rotation_vector's entries as floats."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    vee = (r21 - r12, r02 - r20, r10 - r01)
    cos_angle = min(1.0, max(-1.0, 0.5 * (r00 + r11 + r22 - 1.0)))
    angle = float(np.arccos(cos_angle))
    if angle < 1e-6:
        return (0.5 * vee[0], 0.5 * vee[1], 0.5 * vee[2])
    if angle > np.pi - 1e-3:  # near a half turn the vee part vanishes: use Drake's
        aa = RotationMatrix(R).ToAngleAxis()
        return tuple(float(x) for x in aa.angle() * np.asarray(aa.axis()))
    scale = angle / (2.0 * float(np.sin(angle)))
    return (scale * vee[0], scale * vee[1], scale * vee[2])
