"""The frozen posterior of a fitted zero-mean SE-ARD GP: what a prediction elsewhere needs.

An exact GP's (GaussianProcess) holds its training inputs, alpha and Cholesky factor; a
sparse GP's (SparseGaussianProcess) its inducing inputs as X, beta as alpha and the matrix
W = Kuu^-1 - Sigma as `precision`, which stands where (K + noise_var I)^-1 stands in every
formula (mean k(x, X) alpha, latent variance sf^2 - k(x, X) kinv k(X, x)).

GaussianProcess.posterior() hands one out (cached until the GP's data or hyperparameters
change); the moments under uncertain inputs (uncertain.py) and the Q model's action slice
(learning/action_slice.py) compute from it alone, never from the GP's internals. Every
array is in the GP's coordinates (`coordinates` maps them to data units). The arrays are
the GP's own at the time, not copies: the GP replaces its arrays on every change and never
writes into them (its factor's leading block is never written again either,
linalg.GrowingCholesky), so a posterior stays what it was.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .coordinates import Coordinates
from .linalg import cholesky_inverse


@dataclass(frozen=True, eq=False)
class Posterior:
    """f | data for k(x, x') = sf^2 exp(-1/2 sum_j (x_j - x'_j)^2 / ell_j^2), noise sn^2."""

    X: np.ndarray  # (N, D) training inputs (a sparse GP's inducing inputs)
    alpha: np.ndarray  # (N,) (K + noise_var I)^-1 t (a sparse GP's beta)
    lengthscales: np.ndarray  # (D,)
    signal_std: float
    noise_std: float
    jitter: float = 0.0  # what the factorisation added to the diagonal besides sn^2
    L: np.ndarray | None = None  # (N, N) lower Cholesky factor of K + noise_var I
    coordinates: Coordinates = field(default_factory=Coordinates)
    precision: np.ndarray | None = None  # (N, N): kinv given (a sparse GP's W), not from L

    @property
    def noise_var(self) -> float:
        """sn^2 plus the jitter: the diagonal term the posterior conditions with."""
        return self.noise_std**2 + self.jitter

    @cached_property
    def kinv(self) -> np.ndarray:
        """(K + noise_var I)^-1 (N, N), computed once per posterior (the precision where
        given)."""
        if self.precision is not None:
            return self.precision
        if self.L is None:
            raise ValueError("this posterior has no Cholesky factor (built without L)")
        return cholesky_inverse(self.L)
