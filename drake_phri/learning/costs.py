"""The task cost c(s) and its expectation under a Gaussian state.

c(s) = v^T W_c v + (p - p_ref)^T W_p (p - p_ref), with v = [delta_d, d_dot, tau] =
s[COST_INDICES], p = [x, z, theta] = s[POSE_INDICES] and W_c, W_p diagonal. W_c is the
paper's (diag(1.0, 0.2, 0); force-compensating variant diag(1.0, 0.2, 0.01)).

The pose term is ours (W_p = 0 gives the paper's cost): it holds the end effector near a
reference pose p_ref (the station's start pose) wherever the ball does not need it to move.
Why: the actions are velocities, so any small bias of the learned policy integrates into a
pose offset, and a partner who holds its own hands' height then balances the ball against
that offset, away from the goal (a 1 cm height offset shifts the equal partner's rest
point by about 0.06 of the plank). The task cost sees this only through the slow drift of
the ball, which a discount of 0.2 cannot propagate; the pose term makes it immediate.

For s ~ N(mu, Sigma): E[c(s)] = mu_v^T W_c mu_v + trace(W_c Sigma_vv) + (mu_p - p_ref)^T
W_p (mu_p - p_ref) + trace(W_p Sigma_pp) (exact).
"""

from __future__ import annotations

import numpy as np

from drake_phri.learning.vectors import COST_INDICES, POSE_INDICES, STATE_DIM

PAPER_WEIGHTS: tuple[float, float, float] = (1.0, 0.2, 0.0)
FORCE_WEIGHTS: tuple[float, float, float] = (1.0, 0.2, 0.01)


NO_POSE: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _three(name: str, values, nonnegative: bool) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        a = np.full(0, np.nan)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or (nonnegative and np.any(a < 0)):
        what = "3 finite values >= 0" if nonnegative else "3 finite values"
        raise ValueError(f"cost '{name}' must be {what}, got {values}")
    return a


class QuadraticCost:
    """c(s) = [delta_d, d_dot, tau] diag(weights) [delta_d, d_dot, tau]^T
    + (p - pose_reference)^T diag(pose_weights) (p - pose_reference), p = [x, z, theta]."""

    def __init__(self, weights=PAPER_WEIGHTS, pose_weights=NO_POSE, pose_reference=NO_POSE) -> None:
        try:
            self.weights = _three("weights", weights, nonnegative=True)
        except ValueError:
            raise ValueError(
                "cost weights must be 3 finite values >= 0 for [delta_d, d_dot, tau], "
                f"got {weights}"
            ) from None
        self.pose_weights = _three("pose_weights", pose_weights, nonnegative=True)
        self.pose_reference = _three("pose_reference", pose_reference, nonnegative=False)
        self._idx = np.array(COST_INDICES)
        self._pose = np.array(POSE_INDICES)

    @property
    def has_pose_term(self) -> bool:
        return bool(np.any(self.pose_weights > 0))

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """The cost as named arrays (for artifacts): prefix + weights / pose_weights /
        pose_reference."""
        return {
            f"{prefix}weights": self.weights.copy(),
            f"{prefix}pose_weights": self.pose_weights.copy(),
            f"{prefix}pose_reference": self.pose_reference.copy(),
        }

    @staticmethod
    def from_arrays(arrays, prefix: str) -> QuadraticCost:
        """The inverse of to_arrays; KeyError or ValueError naming a missing or bad array."""
        return QuadraticCost(
            arrays[f"{prefix}weights"],
            arrays[f"{prefix}pose_weights"],
            arrays[f"{prefix}pose_reference"],
        )

    def __call__(self, s: np.ndarray) -> np.ndarray | float:
        """Cost of one state (7,) -> float, or of states (N, 7) -> (N,)."""
        s = np.asarray(s, dtype=float)
        if s.shape[-1] != STATE_DIM:
            raise ValueError(f"state must have {STATE_DIM} entries in its last axis, got {s.shape}")
        v = s[..., self._idx]
        c = np.sum(self.weights * v * v, axis=-1)
        if self.has_pose_term:
            e = s[..., self._pose] - self.pose_reference
            c = c + np.sum(self.pose_weights * e * e, axis=-1)
        return float(c) if c.ndim == 0 else c

    def expected(self, mean: np.ndarray, cov: np.ndarray) -> np.ndarray | float:
        """E[c(s)] for s ~ N(mean, cov); mean (7,) or (N, 7), cov (7, 7) or (N, 7, 7)."""
        mean = np.asarray(mean, dtype=float)
        cov = np.asarray(cov, dtype=float)
        if mean.shape[-1] != STATE_DIM or cov.shape[-2:] != (STATE_DIM, STATE_DIM):
            raise ValueError(
                f"mean must end in {STATE_DIM} and cov in ({STATE_DIM}, {STATE_DIM}); "
                f"got {mean.shape} and {cov.shape}"
            )
        i = self._idx
        v = mean[..., i]
        var = np.diagonal(cov, axis1=-2, axis2=-1)
        c = np.sum(self.weights * (v * v + var[..., i]), axis=-1)
        if self.has_pose_term:
            e = mean[..., self._pose] - self.pose_reference
            c = c + np.sum(self.pose_weights * (e * e + var[..., self._pose]), axis=-1)
        return float(c) if c.ndim == 0 else c
