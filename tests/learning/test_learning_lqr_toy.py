"""Algorithm 1 on a linear-Gaussian toy whose LQR solution is known: the trained policy
approaches it.

The toy has the station's state and action vectors and the structure the forward model's
physics mean assumes (forward_model.py): the pitch follows the command, theta' = theta +
T a_theta, the measured ball velocity changes by c T theta and the ball moves by T times
the new velocity; small Gaussian noise. Its discounted LQR for the learning cost (c(s) with
the pitch term, plus the action cost) on the pivot line is the reference: the trained
policy's pitch-rate gains on [theta, delta_d, d_dot] are within 5 % of the LQR's, and its
actions at test states are within 5 % of the LQR actions' spread. (Before the backup's min
was exact and the planning variance the transitions' noise, they were 1.4-1.9x off.)
"""

import numpy as np
import pytest
import scipy.linalg

from drake_phri.learning.algorithm import Learner, LearnerState
from drake_phri.learning.config import config_from_dict
from drake_phri.learning.data import Transitions
from drake_phri.learning.station import Policy, Station

T = 0.25
C = 7.0
GOAL = 0.5


def _step(s: np.ndarray, a: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    a = np.clip(a, [-0.1, -0.1, -0.2], [0.1, 0.1, 0.2])
    x, z, th, _, d, dd, tau = s
    dd1 = dd + C * T * th + rng.normal(0, 0.01)
    d1 = d + T * dd1
    th1 = th + T * a[2] + rng.normal(0, 0.002)
    return np.array([x + T * a[0], z + T * a[1], th1, d1 - GOAL, d1, dd1, tau])


class LinearToy(Station):
    def collect(self, policy: Policy, num_steps: int, *, seed: int = 0, episode: int = 0):
        rng = np.random.default_rng(seed)
        policy.reset(seed)
        d0 = rng.uniform(0.3, 0.7)
        s = np.array([0.8, 0.9, 0.0, d0 - GOAL, d0, 0.0, 8.0])
        states, actions = [s], []
        for _ in range(num_steps):
            a = policy.decide(s).action
            s = _step(s, a, rng)
            if not 0.1 < s[4] < 0.9:  # restart inside the plank, a new episode row
                d0 = rng.uniform(0.3, 0.7)
                s = np.array([0.8, 0.9, 0.0, d0 - GOAL, d0, 0.0, 8.0])
                a = np.full(3, np.nan)  # drops the transition across the restart
            states.append(s)
            actions.append(a)
        return Transitions.from_trajectory(np.array(states), np.array(actions), episode)

    def start_pose(self):
        return np.array([0.8, 0.9, 0.0])


def lqr_gains(gamma: float, w_dd: float, w_v: float, w_th: float, r: float) -> np.ndarray:
    """K on [theta, delta_d, d_dot] of the discounted LQR of the toy (u = theta_dot)."""
    A = np.array([[1.0, 0.0, 0.0], [C * T * T, 1.0, T], [C * T, 0.0, 1.0]])
    B = np.array([[T], [0.0], [0.0]])
    # the cost is charged on the next state: c(s') = s'^T W s' = (A s + B u)^T W (A s + B u)
    W = np.diag([w_th, w_dd, w_v])
    g = np.sqrt(gamma)
    # x_{k+1}^T W x_{k+1} as a stage cost in (x_k, u_k): Q = A^T W A, N = A^T W B, R = B^T W B + r
    Q, N, R = A.T @ W @ A, A.T @ W @ B, B.T @ W @ B + r
    P = scipy.linalg.solve_discrete_are(g * A, g * B, Q, R, s=N)
    return np.linalg.solve(R + gamma * B.T @ P @ B, N.T + gamma * B.T @ P @ A)[0]


@pytest.fixture(scope="module")
def trained():
    config = config_from_dict({
        "samples_per_iteration": 200, "episodes": 0,
        "forward_model": {"n_restarts": 0},
        "q": {"n_restarts": 0, "sweeps": 150},
    })
    learner = Learner(config, LinearToy())
    state = LearnerState()
    learner.run_iteration(state)
    return config, state


def test_trained_policy_approaches_the_lqr_solution(trained):
    config, state = trained
    w = config.cost_weights
    K = lqr_gains(config.gamma, w[0], w[1] + config.d_dot_weight, config.pose_weights[2],
                  config.action_weights[2])
    policy = state.policy
    rng = np.random.default_rng(7)
    base = np.array([0.8, 0.9, 0.0, 0.0, GOAL, 0.0, 8.0])
    S, A = [], []
    for _ in range(60):
        s = base.copy()
        s[2] += rng.uniform(-0.01, 0.01)
        dd = rng.uniform(-0.1, 0.1)
        s[3] += dd
        s[4] += dd
        s[5] += rng.uniform(-0.1, 0.1)
        ref = -K @ s[[2, 3, 5]]
        if abs(ref) > 0.09:  # keep to states where the LQR action is inside the bounds
            continue
        policy.reset()
        S.append(s[[2, 3, 5]])
        A.append(policy.decide(s).action[2])
    S, A = np.array(S), np.array(A)
    assert len(A) >= 30
    gains = -np.linalg.lstsq(S, A, rcond=None)[0]
    np.testing.assert_allclose(gains, K, rtol=0.05)
    # the actions themselves: within 5 % of the LQR action's spread
    ref = -S @ K
    assert np.sqrt(np.mean((A - ref) ** 2)) < 0.05 * np.std(ref)
