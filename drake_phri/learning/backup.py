"""The Q update over all of Q's points at once (fitted Q iteration on the forward model).

One sweep sets every Q point's target to

  y_i = E[c(s')] + a_i^T W_a a_i + gamma min_a' E[m(s', a')], s' ~ N(mu_i, Sigma_i) = fm(s_i, a_i),

clipped to [0, cap], and refits Q's quadratic mean m (q_mean.py) and its GP residual's
weights to the new targets: the paper's update with analytic expectations under the
Gaussian next state (E[c] in closed form, QuadraticCost.expected; E[m] in closed form,
QuadraticMean.expected_grid), applied to all points together instead of one visited point
at a time. Repeating the sweep carries the cost of what an action leads to back one more
control period each time; with gamma 0.95 the targets see the 1-3 s the ball needs (one
period after a pitch-rate change the measured d_dot has hardly moved: docs/learning.md,
"gamma").

The next state's value bootstraps through Q's mean, not through its GP residual
(`q.bootstrap_through_gp`, on in the paper preset, whose zero-mean Q has only the GP): a min
over actions of a flexible GP finds its errors (the maximisation bias of Q-learning) and
the sweeps feed on them (docs/learning.md, "bootstrap"). The residual still fits what the
mean leaves of the targets and gives the UCB policy its sigma.

min_a' is exact and unbounded over the search's directions (search.py: the pivot line by
default): E[m(s', a')] is a quadratic in a' (QuadraticMean.min_over_actions). Unbounded:
the next state's value as if its actions were not bounded, which keeps Q a quadratic (the
policy itself stays within the bounds): a bounded or gridded min bends Q where the best
action is at the bound, and the fitted gains leave the LQR's (docs/learning.md, "backup's
min"; the linear toy of tests/learning/test_learning_lqr_toy.py checks them). With
`q.bootstrap_through_gp` (the paper preset) the min is over a grid of the search
coordinates (41 actions on the pivot line; the paper's box with at most 12 per axis),
`q.backup_action_range` times the search box.
"""

from __future__ import annotations

import numpy as np

from drake_phri.gp import Posterior
from drake_phri.learning.search import SearchSettings, search_coordinates
from drake_phri.learning.vectors import (
    ACTION_DIM,
    D_DOT,
    DELTA_D,
    POSE_INDICES,
    STATE_DIM,
    D,
)

MAX_GRID = 2000  # actions in the backup's grid at most


def action_grid(xi, search: SearchSettings | None, points_per_axis: int,
                range_factor: float = 1.0) -> np.ndarray:
    """The backup's candidate actions (G, 3): a regular grid, endpoints included, of the
    search coordinates' box times range_factor (coordinates with zero range held at 0)."""
    s = search or SearchSettings()
    B, xi_v = search_coordinates(np.asarray(xi, dtype=float), s.pivot_arm, s.deviation_fraction)
    xi_v = xi_v * float(range_factor)
    free = np.flatnonzero(xi_v > 0.0)
    n = int(points_per_axis)
    while free.size and n > 2 and n ** free.size > MAX_GRID:
        n -= 1
    axes = [np.linspace(-xi_v[j], xi_v[j], n) for j in free]
    V = np.zeros((n ** free.size if free.size else 1, ACTION_DIM))
    if free.size:
        mesh = np.meshgrid(*axes, indexing="ij")
        V[:, free] = np.stack([m.ravel() for m in mesh], axis=1)
    return V @ B.T


def planning_prediction(fm, q_config, pose_reference, states: np.ndarray,
                        actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The next-state distribution (M, 7), (M, 7, 7) the Q update plans with.

    With `plan_on_physics_mean` (the default): the physics model (the physics mean with the
    GPs' noise variance, forward_model.py) on its planning weights (the pose rows the
    command's response alone, without the partner's answer to the ball:
    ForwardModel.planning_weights), shifted so that the task's equilibrium (the pose at
    pose_reference, delta_d = d_dot = 0, no action) is a fixed point of the pose, d (with
    delta_d) and d_dot. The physics mean is linear, so the shift is one constant:
    it drops the model's constant terms (its intercepts and the residuals' mean), as
    model_lqr.py does. Why: Q's quadratic mean is centred at the equilibrium without a
    linear term (q_mean.py); with the constants, Q's targets are a quadratic plus a linear
    part, which that fit aliases into its quadratic weights, far from the model LQR's gains
    where the exploration leaves the ball at the end stops (docs/learning.md, "planning
    model"). Without it (the paper preset): the GPs' predictive mean and variance as they
    are."""
    S = np.atleast_2d(np.asarray(states, dtype=float))
    A = np.atleast_2d(np.asarray(actions, dtype=float))
    if not q_config.plan_on_physics_mean:
        return fm.predict_batch(S, A, residual_mean=True)
    mu, cov = fm.predict_batch(S, A, residual_mean=False, planning=True)
    s_eq = S[0].copy()
    s_eq[list(POSE_INDICES)] = np.asarray(pose_reference, dtype=float)
    s_eq[DELTA_D] = 0.0
    s_eq[D_DOT] = 0.0
    mu_eq, _ = fm.predict_batch(s_eq[None], np.zeros((1, ACTION_DIM)), residual_mean=False,
                               planning=True)
    shifted = list(POSE_INDICES) + [DELTA_D, D, D_DOT]
    mu = mu.copy()
    mu[:, shifted] -= (mu_eq[0] - s_eq)[shifted]
    return mu, cov


def search_directions(xi, search: SearchSettings | None) -> np.ndarray:
    """D (3, k): the action directions the search moves along (search.py: the columns of B
    whose coordinate has a nonzero range; the pivot line by default)."""
    s = search or SearchSettings()
    B, xi_v = search_coordinates(np.asarray(xi, dtype=float), s.pivot_arm, s.deviation_fraction)
    return B[:, xi_v > 0.0]


def expected_state_weights(
    posterior: Posterior, means: np.ndarray, covs: np.ndarray, chunk: int = 256
) -> np.ndarray:
    """U (M, N): u_i(s) = sf^2 |Sigma L^-1 + I|^(-1/2) exp(-1/2 r_i^T (Sigma + L)^-1 r_i) of
    every state distribution N(means[m], covs[m]) ((M, 7) and (M, 7, 7), data units, in the
    GP's coordinates here) against every point's state part (action_slice.py)."""
    state = posterior.coordinates.columns(slice(0, STATE_DIM))
    means, covs = state.to_inputs(means), state.to_input_cov(covs)
    Xs = posterior.X[:, :STATE_DIM]
    l2 = np.asarray(posterior.lengthscales, dtype=float)[:STATE_DIM] ** 2
    sf2 = float(posterior.signal_std) ** 2
    out = np.empty((means.shape[0], Xs.shape[0]))
    for k in range(0, means.shape[0], chunk):
        mu, S = means[k : k + chunk], covs[k : k + chunk]
        A = S + np.diag(l2)
        Lc = np.linalg.cholesky(A)
        logdet = 2.0 * np.sum(np.log(np.diagonal(Lc, axis1=1, axis2=2)), axis=1)
        logc = -0.5 * (logdet - np.sum(np.log(l2)))
        R = mu[:, None, :] - Xs[None, :, :]  # (m, N, 7)
        quad = np.einsum("mni,mij,mnj->mn", R, np.linalg.inv(A), R, optimize=True)
        out[k : k + chunk] = sf2 * np.exp(logc[:, None] - 0.5 * quad)
    return out


def action_weights(posterior: Posterior, actions: np.ndarray) -> np.ndarray:
    """E (G, N): exp(-1/2 sum_j (a_j - A_ij)^2 / l_j^2) for actions (G, 3) (data units, in
    the GP's coordinates here)."""
    actions = posterior.coordinates.columns(slice(STATE_DIM, None)).to_inputs(actions)
    A = posterior.X[:, STATE_DIM:]
    inv_l2 = 1.0 / np.asarray(posterior.lengthscales, dtype=float)[STATE_DIM:] ** 2
    d2 = np.sum((actions[:, None, :] - A[None, :, :]) ** 2 * inv_l2, axis=2)
    return np.exp(-0.5 * d2)


def sweep_targets(q, fm, xi, search: SearchSettings | None, sweeps: int,
                  grid_points: int, cap: float) -> np.ndarray:
    """Runs `sweeps` sweeps on GPQFunction q (its targets set in place after each) with the
    forward model fm; returns the last targets (N,). The min is exact over E[m]; with
    q.config.bootstrap_through_gp it is a grid min over E[m + GP residual] (the paper's
    zero-mean Q has nothing else). grid_points: the grid's actions per coordinate."""
    X = q.inputs
    mu, cov = planning_prediction(fm, q.config, q.cost.pose_reference, X[:, :STATE_DIM],
                                  X[:, STATE_DIM:])
    immediate = q.cost.expected(mu, cov) + q.action_cost(X[:, STATE_DIM:])
    targets = np.clip(immediate, 0.0, cap)
    if q.gamma == 0.0:
        q.set_targets(targets)
        return targets
    if not q.config.bootstrap_through_gp:
        directions = search_directions(xi, search)
        for _ in range(int(sweeps)):
            values = q.mean.min_over_actions(mu, cov, directions)
            targets = np.clip(immediate + q.gamma * values, 0.0, cap)
            q.set_targets(targets)
        return targets
    # through the GP: a grid min over E[m + GP residual]
    grid = action_grid(xi, search, grid_points, q.config.backup_action_range)
    posterior = q.gp.posterior()  # points and hyperparameters stay fixed during the sweeps
    U = expected_state_weights(posterior, mu, cov)
    E = action_weights(posterior, grid)
    for _ in range(int(sweeps)):
        values = q.mean.expected_grid(mu, cov, grid)  # (M, G)
        # set_targets changes the GP's alpha: its posterior is taken per sweep
        alpha = q.gp.posterior().alpha
        values = values + posterior.coordinates.from_targets(U @ (alpha[:, None] * E.T))
        targets = np.clip(immediate + q.gamma * values.min(axis=1), 0.0, cap)
        q.set_targets(targets)
    return targets
