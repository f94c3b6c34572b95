"""The learned-model LQR baseline (model_lqr.py): its Riccati solution against SciPy's, its
model against a known linear system, and the policy's guards."""

import numpy as np
import pytest
import scipy.linalg

from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.data import Transitions
from drake_phri.learning.forward_model import ForwardModel, ForwardModelConfig
from drake_phri.learning.model_lqr import ModelLQRPolicy, discounted_lqr, pivot_line_model

T, C, GOAL = 0.25, 7.0, 0.5


def _scipy_gains(A, B, W, r, gamma):
    """The same problem as a standard DARE: the cost on the next state x'^T W x' + r u^2 is
    the stage cost [x, u] [[A'WA, A'WB], [B'WA, B'WB + r]] [x, u]', discounted."""
    B = B.reshape(-1, 1)
    Q, N, R = A.T @ W @ A, A.T @ W @ B, B.T @ W @ B + r
    g = np.sqrt(gamma)
    P = scipy.linalg.solve_discrete_are(g * A, g * B, Q, R, s=N)
    return np.linalg.solve(R + gamma * B.T @ P @ B, N.T + gamma * B.T @ P @ A)[0]


def test_discounted_lqr_matches_scipy():
    rng = np.random.default_rng(0)
    for _ in range(5):
        A = np.eye(3) + 0.2 * rng.normal(size=(3, 3))
        B = rng.normal(size=3)
        W = np.diag(rng.uniform(0.1, 2.0, 3))
        r, gamma = rng.uniform(0.5, 3.0), rng.uniform(0.5, 0.98)
        K, P = discounted_lqr(A, B, W, r, gamma)
        np.testing.assert_allclose(K, _scipy_gains(A, B, W, r, gamma), rtol=1e-7)
        assert np.all(np.linalg.eigvalsh(P) > -1e-12)
    with pytest.raises(ValueError, match="gamma"):
        discounted_lqr(A, B, W, 1.0, 1.0)


def _linear_ball_data(n: int, seed: int) -> Transitions:
    """theta' = theta + T theta_dot, d_dot' = d_dot + C T theta, d' = d + T d_dot', small
    noise; the pivot-line actions a = [0, v, v]."""
    rng = np.random.default_rng(seed)
    S, A, S1 = [], [], []
    s = np.array([0.6, 0.9, 0.0, 0.0, GOAL, 0.0, 5.0])
    for _ in range(n):
        v = rng.uniform(-0.1, 0.1) - 3.0 * s[2] - 0.4 * s[3] - 0.6 * s[5]  # stabilised
        a = np.array([0.0, v, v])
        s1 = s.copy()
        s1[2] = s[2] + T * v + rng.normal(0, 1e-4)
        s1[5] = s[5] + C * T * s[2] + rng.normal(0, 1e-3)
        s1[4] = s[4] + T * s1[5]
        s1[3] = s1[4] - GOAL
        s1[1] = s[1] + T * v
        S.append(s), A.append(a), S1.append(s1)
        s = s1
    S, A, S1 = map(np.array, (S, A, S1))
    return Transitions(S, A, S1, np.zeros(n, dtype=int))


def test_the_pivot_line_model_of_a_fitted_forward_model_is_the_system():
    data = _linear_ball_data(300, 1)
    assert np.all((data.states[:, 4] > 0.05) & (data.states[:, 4] < 0.95))
    fm = ForwardModel(ForwardModelConfig(n_restarts=0, max_iter=20)).fit(data)
    A, B = pivot_line_model(fm, 1.0)
    want_A = np.array([[1.0, 0.0, 0.0], [C * T * T, 1.0, T], [C * T, 0.0, 1.0]])
    np.testing.assert_allclose(A, want_A, atol=0.02)
    np.testing.assert_allclose(B, [T, 0.0, 0.0], atol=0.01)


def test_policy_follows_the_gains_within_the_bound_and_stops_on_bad_input():
    data = _linear_ball_data(300, 2)
    fm = ForwardModel(ForwardModelConfig(n_restarts=0, max_iter=20)).fit(data)
    cost = QuadraticCost((1.0, 0.5, 0.0), (0.0, 0.0, 0.5), (0.6, 0.9, 0.01))
    pol = ModelLQRPolicy.from_model(fm, cost, 0.95, (0.0, 0.0, 1.5), (0.1, 0.1, 0.2), 1.0)
    A, B = pivot_line_model(fm, 1.0)
    K, _ = discounted_lqr(A, B, np.diag([0.5, 1.0, 0.5]), 1.5, 0.95)
    np.testing.assert_allclose(pol.gains, K)
    s = np.array([0.6, 0.9, 0.02, 0.05, GOAL + 0.05, -0.1, 5.0])
    d = pol.decide(s)
    v = -K @ [0.01, 0.05, -0.1]
    assert abs(v) < 0.1
    np.testing.assert_allclose(d.action, [0.0, v, v])
    far = s.copy()
    far[3] = 5.0
    assert pol.decide(far).action[2] == pytest.approx(-0.1)  # clipped: z_dot = L v <= 0.1
    bad = s.copy()
    bad[5] = np.nan
    out = pol.decide(bad)
    assert not out.valid and np.all(out.action == 0.0)
