"""The prior mean of the GP Q-function (ours; the paper's Q has a zero mean).

m0(s, a) = gain * c(s + period * [a, 0, 0, 0, 0])

is the discounted cost (gain = 1 / (1 - gamma)) of staying for ever at the state the
command reaches after `period` seconds if only the commanded pose changes: the action is
the end-effector velocity [x_dot, z_dot, theta_dot], so it moves the pose entries
[x, z, theta] of s by period * a, and nothing else is known without the forward model.
With period = 0 it is c(s) / (1 - gamma), the cost of staying in s, independent of a.

Only the cost's pose term (costs.py) depends on the pose, so the action enters m0 as an
exact quadratic:
  m0(s, a) = m0(s, 0) + gain * sum_j w_j (2 (p_j - r_j) period a_j + period^2 a_j^2),
and for s ~ N(mu, Sigma) the same with p = mu_p on top of gain * E[c(s)] (closed form).
That puts the pose term's pull toward the reference, which does not need learning, into
the prior, and leaves the GP the part of Q that the forward model and the backups teach.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.vectors import ACTION_DIM, INPUT_DIM, POSE_INDICES, STATE_DIM

_POSE = np.array(POSE_INDICES)


class QPrior:
    """m0(s, a) = gain * c(s + period [a, 0]) (see the module docstring)."""

    def __init__(self, cost: QuadraticCost, gain: float, period: float) -> None:
        if not (np.isfinite(gain) and gain >= 0.0):
            raise ValueError(f"Q prior: gain must be >= 0, got {gain}")
        if not (np.isfinite(period) and period >= 0.0):
            raise ValueError(f"Q prior: period must be >= 0 s, got {period}")
        self.cost = cost
        self.gain = float(gain)
        self.period = float(period)

    @property
    def is_zero(self) -> bool:
        return self.gain == 0.0

    def _action_part(self, pose: np.ndarray, actions: np.ndarray):
        """(values (K,), gradients (K, 3)) of gain * sum_j w_j [(p_j + T a_j - r_j)^2 -
        (p_j - r_j)^2] for a pose p (3,) and actions (K, 3)."""
        w = self.cost.pose_weights
        T = self.period
        e = pose - self.cost.pose_reference
        value = self.gain * np.sum(w * (2.0 * e * T * actions + T * T * actions * actions), axis=1)
        grad = self.gain * w * (2.0 * e * T + 2.0 * T * T * actions)
        return value, grad

    def __call__(self, inputs: np.ndarray) -> np.ndarray | float:
        """m0 at raw [s, a] (10,) -> float, or (N, 10) -> (N,)."""
        x = np.asarray(inputs, dtype=float)
        if x.shape[-1] != INPUT_DIM:
            raise ValueError(f"Q prior: inputs must end in {INPUT_DIM} entries, got {x.shape}")
        if self.is_zero:
            return 0.0 if x.ndim == 1 else np.zeros(x.shape[0])
        s = x[..., :STATE_DIM].copy()
        s[..., _POSE] += self.period * x[..., STATE_DIM:]
        return self.gain * self.cost(s)

    def over_actions(
        self, state_mean: np.ndarray, state_cov: np.ndarray | None = None
    ) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """f(a (K, 3)) -> (E[m0(s, a)] (K,), gradient (K, 3)) for s ~ N(state_mean,
        state_cov) (a fixed state when state_cov is None)."""
        mean = np.asarray(state_mean, dtype=float).reshape(STATE_DIM)
        cov = np.zeros((STATE_DIM, STATE_DIM)) if state_cov is None else np.asarray(state_cov)
        base = 0.0 if self.is_zero else self.gain * float(self.cost.expected(mean, cov))
        moving = not self.is_zero and self.period > 0.0 and self.cost.has_pose_term
        pose = mean[_POSE]

        def f(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            a = np.atleast_2d(np.asarray(a, dtype=float))
            if not moving:
                return np.full(a.shape[0], base), np.zeros((a.shape[0], ACTION_DIM))
            value, grad = self._action_part(pose, a)
            return base + value, grad

        return f

    # ------------------------------------------------------------------ artifacts
    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            **self.cost.to_arrays("prior_"),
            "prior_gain": np.array(self.gain),
            "prior_period": np.array(self.period),
        }

    @staticmethod
    def from_arrays(arrays) -> QPrior:
        """The inverse of to_arrays; KeyError or ValueError naming a missing or bad array."""
        return QPrior(
            QuadraticCost.from_arrays(arrays, "prior_"),
            float(arrays["prior_gain"]),
            float(arrays["prior_period"]),
        )
