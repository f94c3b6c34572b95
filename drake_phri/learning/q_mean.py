"""The GP Q-function's mean: a quadratic form about the task's equilibrium, fitted to Q's
targets.

m(x) = b + u^T H u,   u = (x[cols] - x_eq[cols]) / sd,

over the columns `cols` of x = [s, a] (by default theta, delta_d, d_dot and theta_dot),
about the equilibrium x_eq where the task is done and nothing moves (the ball at the goal
and at rest, delta_d = d_dot = 0; the pose at the cost's pose reference; no action) and
scaled by the spread sd of Q's points; b and H come from ridge regression of Q's targets
on [1, u_i u_j] (b is not penalised), H then projected onto the positive semidefinite
forms (negative eigenvalues set to 0) and b refitted. PSD: the Q of a linear system with
a PSD cost is a PSD form about its equilibrium; a noisy fit that bends the wrong way
along the action lets the backup's min run to the edge of its grid and the sweeps feed
on it. No linear term: with one, the fitted mean's argmin over the action is not 0 at the
equilibrium, and the policy holds the ball short of the goal (both measured:
docs/learning.md, "Q's mean"). This is a GP with explicit
basis functions (Rasmussen & Williams 2006, sec. 2.7, with the basis weights fixed at
their regression estimate): the GP models Q - m. Why: with a near-linear ball and a
quadratic cost, Q is close to a quadratic in the state and the action, and its action
dependence is a small part of its range. An SE GP alone spends its fit on the large state
part and sets the action lengthscales at their bound (docs/learning.md), so its argmin
does not see the action's effect; the
quadratic carries the action's effect, including the state-action cross terms, and the
GP the rest. An empty `cols` is the paper's zero mean.

For s ~ N(mu_s, Sigma_s) and a fixed action the expectation is exact:
  E[m] = b + ubar^T H ubar + trace(H Sigma_u),
with ubar the standardised mean input and Sigma_u the standardised state covariance on
the mean's state columns; its gradient in a is 2 H ubar on the action columns / sd.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from drake_phri.learning.vectors import ACTION_DIM, INPUT_DIM, STATE_DIM, D, rolling_freely

INPUT_NAMES: tuple[str, ...] = (
    "x", "z", "theta", "delta_d", "d", "d_dot", "tau", "x_dot", "z_dot", "theta_dot",
)
# The inputs with a known equilibrium value (d and tau have none).
EQUILIBRIUM_INPUTS = ("x", "z", "theta", "delta_d", "d_dot", "x_dot", "z_dot", "theta_dot")


def mean_columns(names) -> np.ndarray:
    """Indices into [s, a] of the named inputs; ValueError naming an unknown one."""
    cols = []
    for name in names:
        if name not in EQUILIBRIUM_INPUTS:
            raise ValueError(
                f"q.mean_inputs: '{name}' is not one of {EQUILIBRIUM_INPUTS} (the inputs "
                "with a known equilibrium)"
            )
        cols.append(INPUT_NAMES.index(name))
    if len(set(cols)) != len(cols):
        raise ValueError(f"q.mean_inputs: repeated input in {list(names)}")
    return np.array(sorted(cols), dtype=int)


def equilibrium(pose_reference) -> np.ndarray:
    """x_eq (10,): the pose reference [x, z, theta], 0 elsewhere (d and tau are not used)."""
    x = np.zeros(INPUT_DIM)
    x[:3] = np.asarray(pose_reference, dtype=float).reshape(3)
    return x


def _features(U: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(U.shape[1])
    return np.hstack([np.ones((U.shape[0], 1)), U[:, i] * U[:, j]])


class QuadraticMean:
    """m(x) = b + u^T H u over x[cols] (module docstring); zero when cols is empty. `mu`
    holds the equilibrium x_eq[cols]."""

    def __init__(self, cols=(), mu=None, sd=None, b: float = 0.0, H=None) -> None:
        self.cols = np.asarray(cols, dtype=int).reshape(-1)
        k = self.cols.size
        if np.any(self.cols < 0) or np.any(self.cols >= INPUT_DIM):
            raise ValueError(f"Q mean: columns must be in [0, {INPUT_DIM}), got {self.cols}")
        self.mu = np.zeros(k) if mu is None else np.asarray(mu, dtype=float).reshape(k)
        self.sd = np.ones(k) if sd is None else np.asarray(sd, dtype=float).reshape(k)
        self.b = float(b)
        self.H = np.zeros((k, k)) if H is None else np.asarray(H, dtype=float).reshape(k, k)
        if not (np.all(self.sd > 0) and np.all(np.isfinite(self.H)) and np.isfinite(self.b)):
            raise ValueError("Q mean: sd must be > 0 and the weights finite")
        state = self.cols < STATE_DIM
        self._s = np.flatnonzero(state)  # positions in cols of state inputs
        self._a = np.flatnonzero(~state)  # positions in cols of action inputs
        self._a_idx = self.cols[~state] - STATE_DIM  # which action entries

    @property
    def is_zero(self) -> bool:
        return self.cols.size == 0

    @staticmethod
    def fit(cols, X: np.ndarray, y: np.ndarray, ridge: float, x_eq: np.ndarray) -> QuadraticMean:
        """Ridge regression of targets y (N,) on the quadratic features of X[:, cols]
        (N, 10) about x_eq (10,); ridge is per point on the standardised features. Only the
        points whose ball rolls freely (vectors.rolling_freely; all if fewer than 10 do)
        count: at the plank's end stops Q is nothing like a quadratic."""
        cols = np.asarray(cols, dtype=int).reshape(-1)
        if cols.size == 0:
            return QuadraticMean()
        X = np.asarray(X, dtype=float)
        free = rolling_freely(X[:, D])
        if free.sum() >= 10:
            X, y = X[free], np.asarray(y, dtype=float)[free]
        Xc = X[:, cols]
        mu = np.asarray(x_eq, dtype=float)[cols]
        sd = Xc.std(axis=0)
        sd = np.where(sd > 1e-9, sd, 1.0)
        F = _features((Xc - mu) / sd)
        P = np.eye(F.shape[1]) * ridge * F.shape[0]
        P[0, 0] = 0.0
        w = np.linalg.solve(F.T @ F + P, F.T @ np.asarray(y, dtype=float))
        k = cols.size
        i, j = np.triu_indices(k)
        H = np.zeros((k, k))
        H[i, j] = w[1:]
        H = 0.5 * (H + H.T)  # u^T H u with the off-diagonal weight split in two
        lam, vec = np.linalg.eigh(H)
        H = (vec * np.maximum(lam, 0.0)) @ vec.T  # the nearest PSD form (module docstring)
        U = (Xc - mu) / sd
        b = float(np.mean(y - np.einsum("ni,ij,nj->n", U, H, U)))
        return QuadraticMean(cols, mu, sd, b, H)

    def __call__(self, inputs: np.ndarray) -> np.ndarray | float:
        """m at raw [s, a] (10,) -> float, or (N, 10) -> (N,)."""
        x = np.asarray(inputs, dtype=float)
        if x.shape[-1] != INPUT_DIM:
            raise ValueError(f"Q mean: inputs must end in {INPUT_DIM} entries, got {x.shape}")
        X = np.atleast_2d(x)
        U = (X[:, self.cols] - self.mu) / self.sd
        v = self.b + np.einsum("ni,ij,nj->n", U, self.H, U)
        return float(v[0]) if x.ndim == 1 else v

    def _state_terms(self, means: np.ndarray, covs: np.ndarray | None):
        """Per state (M,): standardised state part us (M, ks) and the constant part of E[m]
        (b + us H_ss us + trace(H_ss Sigma_u))."""
        s, sd = self._s, self.sd
        us = (means[:, self.cols[s]] - self.mu[s]) / sd[s]
        Hss = self.H[np.ix_(s, s)]
        const = self.b + np.einsum("mi,ij,mj->m", us, Hss, us)
        if covs is not None and s.size:
            c = self.cols[s]
            C = covs[:, c][:, :, c] / np.outer(sd[s], sd[s])
            const = const + np.einsum("ij,mji->m", Hss, C)
        return us, const

    def expected_grid(self, means: np.ndarray, covs: np.ndarray | None,
                      actions: np.ndarray) -> np.ndarray:
        """E[m(s, a)] (M, G) for states s ~ N(means (M, 7), covs (M, 7, 7)) (fixed states
        when covs is None) and actions (G, 3)."""
        means = np.atleast_2d(np.asarray(means, dtype=float))
        actions = np.atleast_2d(np.asarray(actions, dtype=float))
        if self.is_zero:
            return np.zeros((means.shape[0], actions.shape[0]))
        us, const = self._state_terms(means, covs)
        a, sd = self._a, self.sd
        ua = (actions[:, self._a_idx] - self.mu[a]) / sd[a]  # (G, ka)
        Haa = self.H[np.ix_(a, a)]
        Hsa = self.H[np.ix_(self._s, a)]
        act = np.einsum("gi,ij,gj->g", ua, Haa, ua)
        return const[:, None] + act[None, :] + 2.0 * (us @ Hsa) @ ua.T

    def min_over_actions(self, means: np.ndarray, covs: np.ndarray | None,
                         directions: np.ndarray) -> np.ndarray:
        """min over v of E[m(s, D v)] (M,) for states s ~ N(means (M, 7), covs (M, 7, 7))
        (fixed states when covs is None), the actions a = D v spanning the columns of
        directions D (3, k), v unbounded: exact, the mean being a quadratic in v with the
        Hessian P^T H_aa P (PSD; P maps v to the standardised action inputs). A direction
        along which m does not change leaves it unchanged (with H PSD, H_aa P v = 0 gives
        H_sa P v = 0 as well, so the pseudo-inverse is the minimiser)."""
        means = np.atleast_2d(np.asarray(means, dtype=float))
        if self.is_zero:
            return np.zeros(means.shape[0])
        us, const = self._state_terms(means, covs)
        a, sd = self._a, self.sd
        if a.size == 0:
            return const
        D = np.asarray(directions, dtype=float).reshape(ACTION_DIM, -1)
        P = D[self._a_idx] / sd[a][:, None]  # (ka, k)
        c0 = -self.mu[a] / sd[a]  # the standardised action inputs at v = 0
        Haa = self.H[np.ix_(a, a)]
        Hsa = self.H[np.ix_(self._s, a)]
        lin = us @ Hsa + c0 @ Haa  # (M, ka): half the gradient in ua at v = 0
        at_zero = const + 2.0 * (us @ Hsa) @ c0 + c0 @ Haa @ c0
        G = P.T @ Haa @ P
        g = lin @ P  # (M, k)
        return at_zero - np.einsum("mi,ij,mj->m", g, np.linalg.pinv(G), g)

    def over_actions(
        self, state_mean: np.ndarray, state_cov: np.ndarray | None = None
    ) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """f(a (K, 3)) -> (E[m(s, a)] (K,), gradient (K, 3)) for s ~ N(state_mean,
        state_cov) (a fixed state when state_cov is None)."""
        mean = np.asarray(state_mean, dtype=float).reshape(1, STATE_DIM)
        cov = None if state_cov is None else np.asarray(state_cov, dtype=float)[None]
        if self.is_zero:
            def zero(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                k = np.atleast_2d(a).shape[0]
                return np.zeros(k), np.zeros((k, ACTION_DIM))
            return zero
        us, const = self._state_terms(mean, cov)
        a_pos, sd = self._a, self.sd
        Haa = self.H[np.ix_(a_pos, a_pos)]
        lin = 2.0 * (us[0] @ self.H[np.ix_(self._s, a_pos)])
        scale = 1.0 / sd[a_pos]

        def f(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            a = np.atleast_2d(np.asarray(a, dtype=float))
            ua = (a[:, self._a_idx] - self.mu[a_pos]) * scale
            value = const[0] + ua @ lin + np.einsum("ki,ij,kj->k", ua, Haa, ua)
            grad = np.zeros((a.shape[0], ACTION_DIM))
            grad[:, self._a_idx] = (lin + 2.0 * ua @ Haa) * scale
            return value, grad

        return f

    # ------------------------------------------------------------------ artifacts
    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "mean_cols": self.cols.astype(np.int64),
            "mean_mu": self.mu,
            "mean_sd": self.sd,
            "mean_b": np.array(self.b),
            "mean_H": self.H,
        }

    @staticmethod
    def from_arrays(arrays) -> QuadraticMean:
        """The inverse of to_arrays; KeyError or ValueError naming a missing or bad array."""
        cols = np.asarray(arrays["mean_cols"]).reshape(-1)
        if cols.dtype.kind not in "iu":
            raise ValueError("array 'mean_cols' must hold integers")
        return QuadraticMean(
            cols, arrays["mean_mu"], arrays["mean_sd"], float(arrays["mean_b"]), arrays["mean_H"]
        )
