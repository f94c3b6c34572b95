"""The forward model's physics mean: a linear function m_j(s, a) = W_j [1, s, a] of the
inputs the physics says each modelled change depends on (forward_model.py puts its GPs on
what it leaves, the residual); why a physics mean at all: docs/learning.md ("forward model
mean": from 160 samples the GPs alone had the wrong sign of d theta / d a).

  - d_dot: the ball rolls down the pitch, d_ddot = c (theta - theta_level), so with the
    measured (finite-difference) d_dot its change over a period is c T theta + b: one
    slope c (the roll gain) and an offset, fitted;
  - d: fixed kinematics, change = T d_dot + T * (d_dot's mean change): the second
    difference of the measured d is T times the change of the measured d_dot (a fitted
    slope on d_dot would be biased low by the vision noise in it, errors in variables);
  - x, z, theta: the commanded velocity times a fitted gain (the arm's response), plus a
    linear response to the entry itself and to [delta_d, d_dot] (the partner moves the
    plank in answer to the ball), on [1, a_j, p_j, delta_d, d_dot];
  - tau: [1, tau, d_dot] (the ball's weight moves along the plank);
  fitted on the identification data alone (Algorithm 1's open-loop exploration;
  ForwardModel.fit), on the transitions that stay clear of the plank's end stops (where
  the ball is blocked, d_ddot = 0 whatever the pitch; the GPs see those).

planning_weights: the weights the Q update and the model LQR plan with (the pose rows the
command's response alone).
"""

from __future__ import annotations

import numpy as np

from drake_phri.learning.vectors import (
    D_DOT,
    DELTA_D,
    INPUT_DIM,
    MODELLED,
    POSE_INDICES,
    STATE_DIM,
    TAU,
    THETA,
    D,
    X,
    Z,
    rolling_freely,
)

# The physics mean's inputs per modelled entry (indices into [s, a]); the constant is
# always there. d has none of its own: its change is fixed kinematics (module docstring).
A0 = STATE_DIM  # index of x_dot in [s, a]
MEAN_INPUTS: dict[int, tuple[int, ...]] = {
    X: (A0 + 0, X, DELTA_D, D_DOT),  # x: x_dot, x, delta_d, d_dot
    Z: (A0 + 1, Z, DELTA_D, D_DOT),  # z: z_dot, z, delta_d, d_dot
    THETA: (A0 + 2, THETA, DELTA_D, D_DOT),  # theta: theta_dot, theta, delta_d, d_dot
    D_DOT: (THETA,),  # d_dot: c T theta
    TAU: (TAU, D_DOT),  # tau
}
ROW = {j: MODELLED.index(j) for j in MODELLED}


def _safe_std(a: np.ndarray) -> np.ndarray:
    s = a.std(axis=0)
    return np.where(s > 1e-9, s, 1.0)


def fit_physics_mean(
    X: np.ndarray, dY: np.ndarray, period: float, previous_theta: np.ndarray | None = None,
    identification: np.ndarray | None = None,
) -> np.ndarray:
    """W (6, 11): the physics mean's weights over [1, s, a] (module docstring), by least
    squares of the changes dY (N, 6) on the inputs X (N, 10), on the transitions whose
    ball rolls freely at both ends of the period (vectors.rolling_freely; all of them if
    fewer than 10 do).

    previous_theta (N,): each row's pitch one period earlier (nan where unknown,
    Transitions.previous_states). Given, the roll gain c is an instrumental-variable fit
    with it as the instrument, on the rows that have one (at least 10 and correlated with
    the pitch by at least 0.5, else least squares).
    Why: in closed loop the pitch is the policy's answer to the measured ball, so theta_k
    carries the vision noise e_{k-1} that the target (the second difference of the
    measured d) also carries, with the opposite sign, and least squares on the trained
    policy's data fits c low (docs/learning.md, "forward model mean"). theta_{k-1} was set
    before e_{k-1} was drawn.

    identification (N,) bool: the rows every row of the mean is fitted on, the open-loop
    exploration (ForwardModel.fit); all rows if None or if fewer than 10 of them roll
    freely."""
    free = rolling_freely(X[:, D]) & rolling_freely(X[:, D] + dY[:, ROW[D]])
    if free.sum() < 10:
        free = np.ones(X.shape[0], dtype=bool)
    instrument = None if previous_theta is None else np.asarray(previous_theta, dtype=float)
    rows = np.ones(X.shape[0], dtype=bool) if identification is None else np.asarray(
        identification, bool)
    if rows.shape != (X.shape[0],):
        raise ValueError(f"identification must have shape ({X.shape[0]},), got {rows.shape}")
    if (rows & free).sum() >= 10:
        free = free & rows
    X, dY = X[free], dY[free]
    n = X.shape[0]
    F = np.hstack([np.ones((n, 1)), X])
    W = np.zeros((len(MODELLED), 1 + INPUT_DIM))
    for entry, inputs in MEAN_INPUTS.items():
        cols = [0] + [1 + i for i in inputs]
        A = F[:, cols]
        scale = _safe_std(A)
        scale[0] = 1.0
        w, *_ = np.linalg.lstsq(A / scale, dY[:, ROW[entry]], rcond=None)
        W[ROW[entry], cols] = w / scale
    if instrument is not None:
        z = instrument[free]
        has = np.isfinite(z)
        # a weak instrument (|corr(theta_{k-1}, theta_k)| < 0.5) would only add variance
        if has.sum() >= 10 and abs(np.corrcoef(z[has], X[has, THETA])[0, 1]) >= 0.5:
            Zi = np.column_stack([np.ones(has.sum()), z[has]])
            Xi = np.column_stack([np.ones(has.sum()), X[has, THETA]])
            w = np.linalg.lstsq(Zi.T @ Xi, Zi.T @ dY[has, ROW[D_DOT]], rcond=None)[0]
            W[ROW[D_DOT], [0, 1 + THETA]] = w
    # d: change = T d_dot + T * (d_dot's mean change)
    W[ROW[D]] = period * W[ROW[D_DOT]]
    W[ROW[D], 1 + D_DOT] += period
    return W


def planning_weights(mean_weights: np.ndarray) -> np.ndarray:
    """The physics mean's weights (6, 11) that the Q update and the model LQR plan with:
    each pose row (x, z, theta) keeps its constant and its command's gain (the arm's own
    response) and drops its terms in the pose and the ball's state. Why: the arm is a
    velocity-commanded servo whose pose holds without a command; what those terms fit
    is the partner's answer to the ball, 0.2 s (vision) + 0.4 s (reaching) late, and
    the arm's late share of the previous command, both longer than a control period
    but immediate in the 7-D state: a plan that counts on them leaves the damping to the
    partner (docs/learning.md, "planning model"). The rows are still fitted with those
    terms, so that the command's gain is not biased by them."""
    W = np.array(mean_weights, dtype=float)
    for entry in POSE_INDICES:
        command = 1 + MEAN_INPUTS[entry][0]
        keep = W[ROW[entry], [0, command]]
        W[ROW[entry]] = 0.0
        W[ROW[entry], [0, command]] = keep
    return W
