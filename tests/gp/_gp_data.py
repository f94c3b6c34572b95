"""Shared small data sets and GP builders for the GP tests."""

from __future__ import annotations

import numpy as np

from drake_phri.gp import GaussianProcess

ELL = np.array([0.7, 1.3, 2.0])
SF = 1.2
SN = 0.15


def smooth_data(n: int = 30, d: int = 3, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth nonlinear function of d inputs plus small noise (seeded)."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, d))
    y = np.sin(X[:, 0]) + 0.5 * X[:, 1] ** 2 - 0.3 * X[:, -1] + 0.05 * rng.normal(size=n)
    return X, y


def fixed_gp(X, y, ell=ELL, sf=SF, sn=SN) -> GaussianProcess:
    """A GP factorised with given hyperparameters (no optimisation)."""
    gp = GaussianProcess(optimize=False)
    gp.set_hyperparameters(ell, sf, sn)
    return gp.fit(X, y)
