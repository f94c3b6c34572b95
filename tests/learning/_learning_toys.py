"""A small analytic ball-on-beam (pure NumPy) for testing Algorithm 1's pieces without Drake.

Not a model of the station: it only has the same state and action vectors.
"""

import numpy as np

from drake_phri.learning.data import Transitions
from drake_phri.learning.station import Policy, Station

DT = 0.25


def toy_step(s: np.ndarray, a: np.ndarray, goal: float, rng: np.random.Generator | None = None):
    x, z, th, _, d, dd, _ = s
    a = np.clip(a, [-0.1, -0.1, -0.2], [0.1, 0.1, 0.2])
    th1 = th + DT * a[2]
    acc = -5.0 * np.sin(0.5 * (th + th1))
    dd1 = dd + DT * acc
    d1 = d + DT * 0.5 * (dd + dd1)
    if d1 < 0.0 or d1 > 1.0:
        d1, dd1 = float(np.clip(d1, 0.0, 1.0)), 0.0
    tau = 2.0 + 3.0 * abs(th1) + 0.5 * abs(z - 0.9)
    s1 = np.array([x + DT * a[0], z + DT * a[1], th1, d1 - goal, d1, dd1, tau])
    if rng is not None:
        s1 += rng.normal(0, [1e-4, 1e-4, 1e-4, 0, 2e-3, 5e-3, 1e-2])
        s1[3] = s1[4] - goal
    return s1


def toy_start(rng: np.random.Generator, goal: float | None = None):
    goal = rng.uniform(0.3, 0.7) if goal is None else goal
    d = rng.uniform(0.2, 0.8)
    return np.array([0.6, 0.9, rng.uniform(-0.05, 0.05), d - goal, d, 0.0, 2.0]), goal


class ToyStation(Station):
    def collect(self, policy: Policy, num_steps: int, *, seed: int = 0, episode: int = 0):
        rng = np.random.default_rng(seed)
        s, goal = toy_start(rng)
        policy.reset(seed)
        states, actions = [s], []
        for _ in range(num_steps):
            a = policy.decide(s).action
            s = toy_step(s, a, goal, rng)
            states.append(s)
            actions.append(a)
        return Transitions.from_trajectory(np.array(states), np.array(actions), episode)


def toy_data(n: int, seed: int = 0) -> Transitions:
    rng = np.random.default_rng(seed)
    S, A, S1 = [], [], []
    while len(S) < n:
        s, goal = toy_start(rng)
        for _ in range(20):
            a = rng.uniform([-0.1, -0.1, -0.2], [0.1, 0.1, 0.2])
            s1 = toy_step(s, a, goal, rng)
            S.append(s)
            A.append(a)
            S1.append(s1)
            s = s1
    return Transitions(np.array(S[:n]), np.array(A[:n]), np.array(S1[:n]))
