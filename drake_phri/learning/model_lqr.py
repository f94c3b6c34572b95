"""A baseline: LQR on the forward model's learned physics mean (issue 11's "learned
structured model + LQR" row). It tells how much of the learned policy's gap to PD is the
model and how much the Q-function: both plan with the same fitted model and the same cost.

The physics mean (forward_model.py) is linear in [1, s, a]; like Q, the LQR plans on its
planning weights (ForwardModel.planning_weights: the pose rows are the command's response
alone, without the partner's answer to the ball). On the pivot line (search.py:
a = [0, L v, v]) its rows for theta, delta_d (= d's) and d_dot give, in the deviation
x = [theta - theta_ref, delta_d, d_dot] from the task's equilibrium, x' = A x + B v (the
constant terms dropped, as Q's quadratic mean drops its linear term, q_mean.py). The cost
is the one Q learns: c(s') (costs.py: the weights on delta_d and d_dot, the pose term's on
theta) plus the action cost a^T W_a a = (W_a[1] L^2 + W_a[2]) v^2, discounted by gamma:

  Q(x, v) = x'^T M x' + r v^2,  M = W + gamma P,  P = the fixed point of
  P = A^T M A - A^T M B (r + B^T M B)^-1 B^T M A,  K = (r + B^T M B)^-1 B^T M A,

and the policy is v = clip(-K x, +-xi_v) (xi_v = the pivot coordinate's bound).
"""

from __future__ import annotations

import numpy as np

from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.forward_model import ForwardModel
from drake_phri.learning.search import PivotLineHold, search_coordinates
from drake_phri.learning.station import Decision, Policy
from drake_phri.learning.vectors import (
    D_DOT,
    DELTA_D,
    MODELLED,
    STATE_DIM,
    THETA,
    D,
)

_A = STATE_DIM  # index of x_dot in [s, a]
# the reduced state's entries in s: theta, delta_d, d_dot
REDUCED = (THETA, DELTA_D, D_DOT)


def pivot_line_model(fm: ForwardModel, pivot_arm: float) -> tuple[np.ndarray, np.ndarray]:
    """(A (3, 3), B (3,)) of x' = A x + B v on x = [theta, delta_d, d_dot] from the forward
    model's physics mean, actions a = [0, L v, v] (L = pivot_arm)."""
    W = np.asarray(fm.planning_weights, dtype=float)[:, 1:]  # (6, 10) over [s, a]
    rows = {THETA: W[MODELLED.index(THETA)], DELTA_D: W[MODELLED.index(D)],
            D_DOT: W[MODELLED.index(D_DOT)]}
    A = np.zeros((3, 3))
    B = np.zeros(3)
    for i, entry in enumerate(REDUCED):
        w = rows[entry]
        # delta_d and d differ by the goal only: a weight on d acts on delta_d
        A[i] = [w[THETA], w[DELTA_D] + w[D], w[D_DOT]]
        A[i, i] += 1.0  # the rows predict the change
        B[i] = w[_A + 1] * pivot_arm + w[_A + 2]
    return A, B


def discounted_lqr(A: np.ndarray, B: np.ndarray, W: np.ndarray, r: float, gamma: float,
                   iterations: int = 10_000, tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """(K (n,), P (n, n)) of the discounted LQR with the cost on the next state (module
    docstring), by value iteration from P = 0; RuntimeError if it does not converge."""
    if not (r > 0.0 and 0.0 <= gamma < 1.0):
        raise ValueError(f"discounted_lqr: need r > 0 and gamma in [0, 1), got {r}, {gamma}")
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, 1)
    P = np.zeros((n, n))
    for _ in range(int(iterations)):
        M = W + gamma * P
        G = r + float((B.T @ M @ B)[0, 0])
        K = (B.T @ M @ A) / G
        P_new = A.T @ M @ A - G * (K.T @ K)
        P_new = 0.5 * (P_new + P_new.T)
        if np.max(np.abs(P_new - P)) <= tol * max(1.0, np.max(np.abs(P_new))):
            return K.ravel(), P_new
        P = P_new
    raise RuntimeError("discounted_lqr: the value iteration did not converge")


class ModelLQRPolicy(Policy):
    """v = clip(-K [theta - theta_ref, delta_d, d_dot], +-xi_v) on the pivot line, a = [0, L v,
    v]; zero with valid = False on a non-finite state."""

    def __init__(self, gains: np.ndarray, theta_ref: float, pivot_arm: float,
                 bound: float, hold_gain: float = 0.0, xi=None) -> None:
        self.gains = np.asarray(gains, dtype=float).reshape(3)
        self.theta_ref = float(theta_ref)
        self.pivot_arm = float(pivot_arm)
        self.bound = float(bound)
        self.hold = PivotLineHold(pivot_arm, hold_gain)
        self.xi = np.full(3, np.inf) if xi is None else np.asarray(xi, dtype=float)

    def reset(self, seed: int | None = None) -> None:
        self.hold.reset()

    @staticmethod
    def from_model(fm: ForwardModel, cost: QuadraticCost, gamma: float, action_weights,
                   xi, pivot_arm: float, hold_gain: float = 0.0) -> ModelLQRPolicy:
        """The discounted LQR of fm's physics mean on the pivot line with Q's cost, with
        the learned policy's pivot-line hold (search.PivotLineHold)."""
        A, B = pivot_line_model(fm, pivot_arm)
        W = np.diag([cost.pose_weights[2], cost.weights[0], cost.weights[1]])
        aw = np.asarray(action_weights, dtype=float)
        r = float(aw[1] * pivot_arm**2 + aw[2])
        K, _ = discounted_lqr(A, B, W, r, gamma)
        _, xi_v = search_coordinates(np.asarray(xi, dtype=float), pivot_arm, 0.0)
        return ModelLQRPolicy(K, cost.pose_reference[2], pivot_arm, float(xi_v[2]), hold_gain, xi)

    def decide(self, state: np.ndarray, previous: np.ndarray | None = None) -> Decision:
        state = np.asarray(state, dtype=float)
        if state.shape != (STATE_DIM,) or not np.all(np.isfinite(state)):
            return Decision.invalid()
        x = np.array([state[THETA] - self.theta_ref, state[DELTA_D], state[D_DOT]])
        v = float(np.clip(-self.gains @ x, -self.bound, self.bound))
        a = np.array([0.0, self.pivot_arm * v, v]) + self.hold(state)
        return Decision(np.clip(a, -self.xi, self.xi))
