"""An SE-ARD GP seen as a function of its last three inputs (the action) only.

With the SE-ARD kernel k(x, x_i) = sf^2 exp(-1/2 sum_j (x_j - x_ij)^2 / l_j^2) and an input
x = [s, a] whose state part s is fixed, or Gaussian s ~ N(mu_s, Sigma_s) while a is
deterministic (input covariance diag(Sigma_s, 0)), every quantity the action search needs
factors into a per-point state weight times an action kernel e_i(a):

  mean          m(a)    = sum_i w_i e_i(a),     w_i = alpha_i u_i
  expected mean E[m](a) = sum_i w_i e_i(a),     u_i = sf^2 |Sigma_s L_s^-1 + I|^(-1/2)
                                                      exp(-1/2 r_i^T (Sigma_s + L_s)^-1 r_i)
  variance      v(a)    = sf^2 - e^T B e,       B = diag(u) K^-1 diag(u)   (fixed s only)

with e_i(a) = exp(-1/2 sum_j (a_j - A_ij)^2 / l_j^2), r_i = mu_s - S_i, L_s = diag(l_s^2)
(the expected-kernel formula of Girard et al. 2003 / PILCO). The state part is computed
once per state, so each evaluation at K actions costs O(K N) for the mean and O(K N'^2)
for the variance. Points whose state weight u_i is below `prune` * sf^2 are dropped; their
kernel values are at most that small for every action (the action factor is <= 1), so the
dropped part of the mean is at most prune * sf^2 * sum |alpha_i| (documented bound).

Gradients with respect to a are analytic: de_i/da_j = e_i (A_ij - a_j) / l_j^2.
All inputs here are in the GP's own (scaled) coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_phri.learning.vectors import ACTION_DIM


@dataclass
class SEARDModel:
    """What the action search needs from a fitted zero-mean SE-ARD GP (scaled inputs)."""

    X: np.ndarray  # (N, D) training inputs, action in the last ACTION_DIM columns
    alpha: np.ndarray  # (N,) K^-1 y
    lengthscales: np.ndarray  # (D,)
    signal_std: float
    K_inv: np.ndarray | None = None  # (N, N) (K + sn^2 I)^-1, needed for the variance


class ActionSlice:
    """m, E[m] and optionally sigma of a GP as functions of the action a (K, 3)."""

    def __init__(
        self,
        model: SEARDModel,
        state_mean: np.ndarray,
        state_cov: np.ndarray | None = None,
        with_variance: bool = False,
        prune: float = 1e-12,
    ) -> None:
        X = model.X
        ns = X.shape[1] - ACTION_DIM
        ls = np.asarray(model.lengthscales, dtype=float)
        sf2 = float(model.signal_std) ** 2
        mu = np.asarray(state_mean, dtype=float).reshape(ns)
        R = X[:, :ns] - mu  # (N, ns)
        if state_cov is None:
            quad = np.sum((R / ls[:ns]) ** 2, axis=1)
            logc = 0.0
        else:
            if with_variance:
                raise ValueError("the variance is only available for a fixed state (no state_cov)")
            S = np.asarray(state_cov, dtype=float).reshape(ns, ns)
            M = S + np.diag(ls[:ns] ** 2)
            Lc = np.linalg.cholesky(M)
            Y = np.linalg.solve(Lc, R.T)  # (ns, N)
            quad = np.sum(Y * Y, axis=0)
            # |S L^-1 + I| = |S + L| / |L|
            logc = -0.5 * (2.0 * np.sum(np.log(np.diag(Lc))) - 2.0 * np.sum(np.log(ls[:ns])))
        u = sf2 * np.exp(logc - 0.5 * quad)
        keep = u > prune * sf2
        self.n_total = X.shape[0]
        self.n_active = int(keep.sum())
        self.A = np.ascontiguousarray(X[keep, ns:])  # (N', 3)
        self.inv_l2 = 1.0 / ls[ns:] ** 2
        self.w = np.asarray(model.alpha, dtype=float)[keep] * u[keep]
        self.sf2 = sf2
        self.B = None
        if with_variance:
            if model.K_inv is None:
                raise ValueError("the variance needs model.K_inv")
            uk = u[keep]
            idx = np.flatnonzero(keep)
            self.B = (uk[:, None] * model.K_inv[np.ix_(idx, idx)]) * uk[None, :]

    def _e(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """e (K, N') and the differences D = A - a (K, N', 3)."""
        D = self.A[None, :, :] - a[:, None, :]
        e = np.exp(-0.5 * np.einsum("knj,j->kn", D * D, self.inv_l2))
        return e, D

    def mean(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """m(a) (K,) (or E[m](a) when built with state_cov) and dm/da (K, 3)."""
        a = np.atleast_2d(np.asarray(a, dtype=float))
        e, D = self._e(a)
        we = e * self.w
        m = we.sum(axis=1)
        g = np.einsum("kn,knj->kj", we, D) * self.inv_l2
        return m, g

    def mean_std(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """m (K,), sigma (K,), dm/da (K, 3), dsigma/da (K, 3); needs with_variance=True."""
        if self.B is None:
            raise ValueError("built without the variance (with_variance=False)")
        a = np.atleast_2d(np.asarray(a, dtype=float))
        e, D = self._e(a)
        we = e * self.w
        m = we.sum(axis=1)
        gm = np.einsum("kn,knj->kj", we, D) * self.inv_l2
        Be = e @ self.B  # (K, N'), B symmetric
        var = self.sf2 - np.sum(Be * e, axis=1)
        var_floor = 1e-12 * self.sf2
        sigma = np.sqrt(np.maximum(var, var_floor))
        # dvar/da_j = -2 sum_i (B e)_i e_i (A_ij - a_j) / l_j^2
        gvar = -2.0 * np.einsum("kn,knj->kj", Be * e, D) * self.inv_l2
        gs = np.where((var > var_floor)[:, None], gvar / (2.0 * sigma[:, None]), 0.0)
        return m, sigma, gm, gs
