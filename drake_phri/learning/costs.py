"""The task cost c(s) and its expectation under a Gaussian state.

c(s) = v^T W_c v with v = [delta_d, d_dot, tau] = s[COST_INDICES] and W_c diagonal
(paper: diag(1.0, 0.2, 0); force-compensating variant diag(1.0, 0.2, 0.01)).
For s ~ N(mu, Sigma): E[c(s)] = mu_v^T W_c mu_v + trace(W_c Sigma_vv) (exact).
"""

from __future__ import annotations

import numpy as np

from drake_phri.learning.vectors import COST_INDICES, STATE_DIM

PAPER_WEIGHTS: tuple[float, float, float] = (1.0, 0.2, 0.0)
FORCE_WEIGHTS: tuple[float, float, float] = (1.0, 0.2, 0.01)


class QuadraticCost:
    """c(s) = [delta_d, d_dot, tau] diag(weights) [delta_d, d_dot, tau]^T."""

    def __init__(self, weights=PAPER_WEIGHTS) -> None:
        w = np.asarray(weights, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(
                "cost weights must be 3 finite values >= 0 for [delta_d, d_dot, tau], "
                f"got {weights}"
            )
        self.weights = w
        self._idx = np.array(COST_INDICES)

    def __call__(self, s: np.ndarray) -> np.ndarray | float:
        """Cost of one state (7,) -> float, or of states (N, 7) -> (N,)."""
        s = np.asarray(s, dtype=float)
        if s.shape[-1] != STATE_DIM:
            raise ValueError(f"state must have {STATE_DIM} entries in its last axis, got {s.shape}")
        v = s[..., self._idx]
        c = np.sum(self.weights * v * v, axis=-1)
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
        var = np.diagonal(cov, axis1=-2, axis2=-1)[..., i]
        c = np.sum(self.weights * (v * v + var), axis=-1)
        return float(c) if c.ndim == 0 else c
