"""An SE-ARD GP seen as a function of its last three inputs (the action) only.

With the SE-ARD kernel k(x, x_i) = sf^2 exp(-1/2 sum_j (x_j - x_ij)^2 / l_j^2) and an input
x = [s, a] whose state part s is fixed, or Gaussian s ~ N(mu_s, Sigma_s) while a is
deterministic (input covariance diag(Sigma_s, 0)), every quantity the action search needs
factors into a per-point state weight u_i times an action kernel e_i(a):

  mean          m(a)    = sum_i w_i e_i(a),     w_i = alpha_i u_i
  expected mean E[m](a) = sum_i w_i e_i(a),     u_i = sf^2 |Sigma_s L_s^-1 + I|^(-1/2)
                                                      exp(-1/2 r_i^T (Sigma_s + L_s)^-1 r_i)
  variance      v(a)    = sf^2 - k_V^T (K_VV + sn^2 I)^-1 k_V,   k_V = u_V * e_V(a)

with e_i(a) = exp(-1/2 sum_j (a_j - A_ij)^2 / l_j^2), r_i = mu_s - S_i, L_s = diag(l_s^2)
(the expected-kernel formula of Girard et al. 2003 / PILCO; for a fixed state Sigma_s = 0).
The state part is computed once per state, so an evaluation at K actions costs O(K N) for
the mean and O(K M^2) for the variance (products with the inverse Cholesky factor of K_VV,
computed once per state in O(M^3 / 2)).

Mean: points whose state weight u_i is below `prune` * sf^2 are dropped; their kernel value
is at most that small for every action (the action factor is <= 1), so the dropped part of
the mean is at most prune * sf^2 * sum |alpha_i|.

Variance (fixed state only): V = the `max_variance_points` points with the largest state
weights u_i (all points when there are no more than that). v(a) is then the exact
posterior variance of the GP conditioned on V alone. With all points it is the full GP's
variance; with a subset it can only be larger (conditioning on fewer observations never
lowers the posterior variance), so a UCB that penalises uncertainty stays conservative.
The dropped points are those least correlated with every action at this state.

Gradients with respect to a are analytic: de_i/da_j = e_i (A_ij - a_j) / l_j^2.

The slice is built from the GP's frozen posterior (gp.Posterior, the action in the last
ACTION_DIM inputs) and works in the GP's coordinates: the state and the actions are given
in data units and mapped by the posterior's coordinates, gradients are with respect to the
data-unit action, and the values m, E[m] and sigma are in the GP's target coordinates (its
t, before the target map; the Q model's search objective is in these units, q_model.py).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cholesky
from scipy.linalg.lapack import dtrtri

from drake_phri.gp import Posterior
from drake_phri.learning.vectors import ACTION_DIM


class ActionSlice:
    """m, E[m] and optionally sigma of a GP as functions of the action a (K, 3), for the
    state s = state_mean (ns,) or s ~ N(state_mean, state_cov) (data units)."""

    def __init__(
        self,
        posterior: Posterior,
        state_mean: np.ndarray,
        state_cov: np.ndarray | None = None,
        with_variance: bool = False,
        prune: float = 1e-12,
        max_variance_points: int = 256,
    ) -> None:
        X = posterior.X
        ns = X.shape[1] - ACTION_DIM
        ls = np.asarray(posterior.lengthscales, dtype=float)
        sf2 = float(posterior.signal_std) ** 2
        state = posterior.coordinates.columns(slice(0, ns))
        self.action_coordinates = posterior.coordinates.columns(slice(ns, None))
        mu = state.to_inputs(np.asarray(state_mean, dtype=float).reshape(ns))
        R = X[:, :ns] - mu  # (N, ns)
        if state_cov is None:
            quad = np.sum((R / ls[:ns]) ** 2, axis=1)
            logc = 0.0
        else:
            if with_variance:
                raise ValueError("the variance is only available for a fixed state (no state_cov)")
            S = state.to_input_cov(np.asarray(state_cov, dtype=float).reshape(ns, ns))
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
        self.inv_l2 = 1.0 / ls[ns:] ** 2
        self.A = np.ascontiguousarray(X[keep, ns:])  # (N', 3)
        self.A2 = np.sum(self.A * self.A * self.inv_l2, axis=1)
        self.w = np.asarray(posterior.alpha, dtype=float)[keep] * u[keep]
        self.sf2 = sf2
        self.L_inv = None
        self.n_variance = 0
        if with_variance:
            n = X.shape[0]
            m = min(n, int(max_variance_points))
            V = np.arange(n) if m == n else np.argpartition(-u, m - 1)[:m]
            XV = X[V] / ls
            sq = np.sum(XV * XV, axis=1)
            K = sf2 * np.exp(-0.5 * np.maximum(sq[:, None] + sq[None, :] - 2.0 * XV @ XV.T, 0.0))
            K[np.diag_indices_from(K)] += posterior.noise_var
            L = cholesky(K, lower=True, check_finite=False)
            self.L_inv, info = dtrtri(L, lower=1)
            if info != 0:
                raise np.linalg.LinAlgError(f"inverting the Cholesky factor failed (info {info})")
            self.uV = u[V]
            self.AV = np.ascontiguousarray(X[V, ns:])
            self.AV2 = np.sum(self.AV * self.AV * self.inv_l2, axis=1)
            self.n_variance = m

    def _e(self, a: np.ndarray, A: np.ndarray, A2: np.ndarray) -> np.ndarray:
        """e (K, n) for actions a (K, 3) and centres A (n, 3), by expanded squared distances."""
        al = a * self.inv_l2
        quad = A2[None, :] - 2.0 * (al @ A.T) + np.sum(a * al, axis=1)[:, None]
        return np.exp(-0.5 * np.maximum(quad, 0.0))

    def _actions(self, a: np.ndarray) -> np.ndarray:
        """Data-unit actions (K, 3) in the GP's coordinates."""
        return self.action_coordinates.to_inputs(np.atleast_2d(np.asarray(a, dtype=float)))

    def mean(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """m(a) (K,) (or E[m](a) when built with state_cov) and dm/da (K, 3)."""
        z = self._actions(a)
        we = self._e(z, self.A, self.A2) * self.w
        m = we.sum(axis=1)
        # dm/dz_j = sum_i w_i e_i (A_ij - z_j) / l_j^2
        g = (we @ self.A - m[:, None] * z) * self.inv_l2
        return m, self.action_coordinates.input_gradient(g)

    def _mean_std(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """m, sigma and their gradients with respect to the GP's action coordinates z."""
        if self.L_inv is None:
            raise ValueError("built without the variance (with_variance=False)")
        we = self._e(z, self.A, self.A2) * self.w
        m = we.sum(axis=1)
        gm = (we @ self.A - m[:, None] * z) * self.inv_l2
        k = self._e(z, self.AV, self.AV2) * self.uV  # k(x, X_V) (K, M)
        v = k @ self.L_inv.T  # (L^-1 k)^T, (K, M)
        beta = v @ self.L_inv  # (K^-1 k)^T
        P = beta * k
        p = P.sum(axis=1)
        var = self.sf2 - p
        var_floor = 1e-12 * self.sf2
        sigma = np.sqrt(np.maximum(var, var_floor))
        # dvar/dz_j = -2 sum_i (K^-1 k)_i k_i (A_ij - z_j) / l_j^2
        gvar = -2.0 * (P @ self.AV - p[:, None] * z) * self.inv_l2
        gs = np.where((var > var_floor)[:, None], gvar / (2.0 * sigma[:, None]), 0.0)
        return m, sigma, gm, gs

    def mean_std(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """m (K,), sigma (K,), dm/da (K, 3), dsigma/da (K, 3); needs with_variance=True."""
        m, sigma, gm, gs = self._mean_std(self._actions(a))
        c = self.action_coordinates
        return m, sigma, c.input_gradient(gm), c.input_gradient(gs)

    def ucb(self, a: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """m (K,), sigma (K,) and d(m - delta sigma)/da (K, 3); needs with_variance=True."""
        m, sigma, gm, gs = self._mean_std(self._actions(a))
        return m, sigma, self.action_coordinates.input_gradient(gm - delta * gs)
