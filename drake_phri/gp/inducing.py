"""Inducing inputs for the sparse GP: a k-means++ seeding (D^2 sampling) of the training inputs
in the kernel's own metric, deterministic from a seed.

The first point is drawn uniformly, each next one with probability proportional to its
squared distance, in lengthscale units, to the nearest point chosen so far: O(N M D), no
kernel matrix. Against a random subset, farthest-point selection and greedy conditional
variance (a pivoted Cholesky, O(N M^2)), on collected transitions, it measured as good or
better for the same M (docs/decisions.md, 2026-12-24).
"""

from __future__ import annotations

import numpy as np


def kmeanspp_inducing(X: np.ndarray, m: int, lengthscales: np.ndarray, seed: int | None
                      ) -> np.ndarray:
    """Row indices (m,) of X (N, D) chosen by k-means++ seeding in the metric of the
    lengthscales (D,): sorted, distinct; all rows when m >= N. Duplicated inputs are chosen
    once: sampling stops early when every remaining row coincides with a chosen one."""
    n = X.shape[0]
    if m >= n:
        return np.arange(n)
    if m < 1:
        raise ValueError(f"the number of inducing points must be >= 1, got {m}")
    Xs = X / np.asarray(lengthscales, dtype=float)
    rng = np.random.default_rng(seed)
    chosen = [int(rng.integers(n))]
    nearest = np.full(n, np.inf)
    for _ in range(m - 1):
        diff = Xs - Xs[chosen[-1]]
        np.minimum(nearest, np.einsum("ij,ij->i", diff, diff), out=nearest)
        total = float(nearest.sum())
        if not total > 0.0:
            break
        # inverse-CDF draw: one uniform number per point (rng.choice would renormalise)
        i = int(np.searchsorted(np.cumsum(nearest), rng.uniform(0.0, total), side="right"))
        chosen.append(min(i, n - 1))
    return np.unique(np.array(chosen))
