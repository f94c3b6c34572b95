"""BallPDController: a hand-tuned ball-on-plank baseline (discrete LQR state feedback).

Tuning note (also in docs/baselines.md). The gains are not hand-typed numbers: they
are the closed-form discrete LQR of the linearised, sampled ball-on-plank model

    x = [delta_d, d_dot, theta - theta_level],   u = theta_dot (held over T),
    d_ddot = c sin(theta) ~ c theta,   c = k_roll g / L_travel,

with k_roll = 5/7 (solid ball) or 3/5 (hollow), zero-order hold over the control
period T (the scenario's control_period, 0.25 s in every shipped scenario; exact
discretisation with the matrix exponential). Only the
weights Q = diag(1, 1, 1), R = 3 were tuned, in two steps:
  1. on the model: a sweep over Q = diag(1, q_v, q_theta), q_v, q_theta in
     {0, 0.1, 0.2, 0.5, 1, 2}, R in {0.1, 0.3, 1, 3, 10, 30}, each candidate simulated
     on the nonlinear sampled model with the pitch rate clipped, for goal steps of
     0.1 and 0.4, kept the candidates without overshoot beyond 5 % that reach the
     +-5 % band in under 4 s;
  2. on the simulated station with a `passive` partner (the robot alone; vision
     noise 0.01, finite-difference d_dot), a goal step 0.3 -> 0.7: among those,
     (Q, R) = (diag(1, 1, 1), 3) reaches +-0.05 in 2.5 s with 1.6 % overshoot; the
     more aggressive R = 1 rang (6 s, 6 % overshoot), because the finite-difference
     d_dot lags the true one by about half a period.
On the model it has no overshoot and reaches the +-5 % band of the step in 3.5 s;
tests/systems/test_ball_pd_controller.py re-checks that with an independent ODE
simulation (scipy solve_ivp) and the closed-loop tests check the station runs.

Geometry: the robot's end moves so that the plank turns about a pivot a fraction
`pivot` of the plank's length from the robot's grip (default 1 = about the human's
grip, who holds its height): z_dot = pivot L cos(theta) theta_dot, plus a pull
(height_gain) back onto that line. The pitch rate is limited so that this z_dot
fits its bound (0.1 rad/s for xi = [0.1, 0.1, 0.2], L = 1 m); x is held at the first
valid x (position_gain).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from drake_phri.learning.actions import check_max_velocity

GRAVITY = 9.81  # m/s^2


def roll_gain(plank_travel: float, hollow: bool = False) -> float:
    """c in d_ddot = c sin(theta) (1/s^2 per unit of sin(theta)), d scaled by plank_travel."""
    if not plank_travel > 0:
        raise ValueError(f"roll_gain: plank_travel must be > 0 m, got {plank_travel}")
    return (0.6 if hollow else 5.0 / 7.0) * GRAVITY / plank_travel


def sampled_ball_model(c: float, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of x = [delta_d, d_dot, theta], u = theta_dot, zero-order hold over period."""
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, c], [0.0, 0.0, 0.0]])
    b = np.array([[0.0], [0.0], [1.0]])
    m = scipy.linalg.expm(np.block([[a, b], [np.zeros((1, 4))]]) * period)
    return m[:3, :3], m[:3, 3:]


def lqr_gains(
    c: float, period: float, q: Sequence[float] = (1.0, 1.0, 1.0), r: float = 3.0
) -> np.ndarray:
    """K (3,) of the discrete LQR u = -K x on sampled_ball_model(c, period)."""
    ad, bd = sampled_ball_model(c, period)
    p = scipy.linalg.solve_discrete_are(ad, bd, np.diag(q), np.array([[r]]))
    return np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)[0]


class BallPDController(LeafSystem):
    """Ball error and ball velocity (and plank pitch) to a pitch-rate and height command.

    Input ports:
      state (7): s = [x, z, theta, delta_d, d, d_dot, tau] (see SensorimotorState).

    Output ports:
      action (3): a = [x_dot, z_dot, theta_dot] (m/s, m/s, rad/s, base frame),
        each entry clipped to +-max_velocity.
      invalid_input (1): 1 when the state read at the last decision had a
        non-finite entry; the action is then 0.

    Decides at t = 0, T, 2T, ... (periodic discrete update, output held). The
    references x0 and the height line are latched from the first finite state.
    theta_dot = -K [delta_d, d_dot, theta - theta_level] with K = lqr_gains(...).
    """

    def __init__(
        self,
        control_period: float,
        max_velocity: Sequence[float],
        plank_travel: float = 1.0,
        hollow_ball: bool = False,
        theta_level: float = 0.0,
        pivot: float = 1.0,
        q: Sequence[float] = (1.0, 1.0, 1.0),
        r: float = 3.0,
        position_gain: float = 1.0,
        height_gain: float = 1.0,
    ) -> None:
        super().__init__()
        if not control_period > 0:
            raise ValueError(f"BallPDController: control_period must be > 0, got {control_period}")
        xi = check_max_velocity(max_velocity, "BallPDController")
        if not 0.0 <= pivot <= 1.0:
            raise ValueError(f"BallPDController: pivot must be in [0, 1], got {pivot}")
        self.control_period = control_period
        self.max_velocity = xi
        self.plank_travel = plank_travel
        self.theta_level = theta_level
        self.pivot = pivot
        self.position_gain = position_gain
        self.height_gain = height_gain
        # The pitch rate whose pivot motion pivot L theta_dot still fits the z_dot bound.
        arm = pivot * plank_travel
        self.max_pitch_rate = float(min(xi[2], xi[1] / arm)) if arm > 0 else float(xi[2])
        self.gains = lqr_gains(roll_gain(plank_travel, hollow_ball), control_period, q, r)

        self._state = self.DeclareVectorInputPort("state", 7)
        self._action = self.DeclareDiscreteState(3)
        self._invalid = self.DeclareDiscreteState(1)
        # [latched (0/1), x0, z0 - pivot L sin(theta0 - theta_level)]
        self._reference = self.DeclareDiscreteState(3)
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._decide)
        self.DeclareStateOutputPort("action", self._action)
        self.DeclareStateOutputPort("invalid_input", self._invalid)

    def _decide(self, context: Context, discrete_state: DiscreteValues) -> None:
        s = np.asarray(self._state.Eval(context), dtype=float)
        action = discrete_state.get_mutable_vector(self._action)
        if not np.all(np.isfinite(s)):
            action.SetZero()
            discrete_state.get_mutable_vector(self._invalid).SetAtIndex(0, 1.0)
            return
        discrete_state.get_mutable_vector(self._invalid).SetAtIndex(0, 0.0)
        x, z, theta, delta_d, _, d_dot, _ = s
        tilt = theta - self.theta_level
        arm = self.pivot * self.plank_travel
        reference = discrete_state.get_mutable_vector(self._reference)
        latched, x0, z_line = reference.CopyToVector()
        if latched == 0.0:
            x0, z_line = x, z - arm * np.sin(tilt)
            reference.SetFromVector([1.0, x0, z_line])

        xi = self.max_velocity
        theta_dot = float(-self.gains @ np.array([delta_d, d_dot, tilt]))
        theta_dot = float(np.clip(theta_dot, -self.max_pitch_rate, self.max_pitch_rate))
        z_dot = arm * np.cos(tilt) * theta_dot
        z_dot += self.height_gain * (z_line + arm * np.sin(tilt) - z)
        x_dot = self.position_gain * (x0 - x)
        action.SetFromVector(np.clip([x_dot, z_dot, theta_dot], -xi, xi))
