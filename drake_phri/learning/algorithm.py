"""Algorithm 1 of the paper: sensorimotor GP Q-learning.

One iteration:
  1. collect: run the current policy on the station for T control periods (the first
     iteration runs the exploratory initial policy);
  2. retrain the forward model on all data collected so far (its physics mean on the
     exploration's collection alone, ForwardModel.fit);
  3. Q points: each new data pair [s, a], plus `q.actions_per_state` random actions of the
     search box at the same state, goes through the novelty rule (q_function.py); in the
     first iteration they initialise Q with the immediate expected cost E[c(s')] + the
     action cost as targets (the initialised-only Q, whose policy is kept as the
     reference);
  4. the Q update: `q.sweeps` sweeps of E[c(s')] + a^T W_a a + gamma min_a' E[m(s', a')]
     over all Q points (backup.py; m = Q's quadratic mean, the min exact, s' from the
     physics model shifted to the equilibrium, backup.planning_prediction); then E
     simulated episodes of H steps on the forward
     model from start states drawn from the data: epsilon-greedy actions (greedy = argmin_a
     of the Q mean, random = uniform over the search coordinates' box), s' sampled from
     the forward model; every visited [s, a] goes through the novelty rule;
  5. a refit of Q's mean and hyperparameters on all points, and the sweeps again;
  6. the new policy is argmin_a Q_UCB(s, a) (UCBPolicy).

Every random draw comes from a generator seeded by (config.seed, iteration, purpose), so a
run resumed from the artifacts of its last finished iteration repeats the uninterrupted run
exactly. The state carried from one iteration to the next is exactly what is saved: the
data, the forward model's hyperparameters and the Q points, targets and hyperparameters
(the Q-function is rebuilt from its saved arrays at the end of each iteration).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from drake_phri.learning.backup import planning_prediction, sweep_targets
from drake_phri.learning.config import LearningConfig
from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.data import Transitions
from drake_phri.learning.forward_model import ForwardModel
from drake_phri.learning.policy import (
    ExplorationPolicy,
    GreedyQPolicy,
    UCBPolicy,
)
from drake_phri.learning.q_function import GPQFunction
from drake_phri.learning.search import search_coordinates
from drake_phri.learning.station import Policy, Station
from drake_phri.learning.vectors import POSE_INDICES, STATE_DIM

_PURPOSES = {"collect": 1, "forward_model": 2, "q": 3, "episodes": 4, "exploration": 5}


def iteration_seed(seed: int, iteration: int, purpose: str) -> int:
    """A 32-bit seed for one purpose of one iteration (collect, forward_model, q, ...)."""
    ss = np.random.SeedSequence([int(seed), int(iteration), _PURPOSES[purpose]])
    return int(ss.generate_state(1)[0])


@dataclass
class LearnerState:
    """Everything Algorithm 1 carries between iterations."""

    iteration: int = 0  # number of finished iterations
    data: list[Transitions] = field(default_factory=list)  # collected per iteration
    forward_model: ForwardModel | None = None
    q: GPQFunction | None = None
    policy: Policy | None = None
    initial_policy: UCBPolicy | None = None  # argmin Q_UCB of the initialised-only Q
    curve: list[dict] = field(default_factory=list)  # one entry per iteration

    @property
    def all_data(self) -> Transitions:
        return Transitions.concatenate(self.data)


Progress = Callable[..., object]  # tqdm-like factory: progress(iterable, desc=..., total=...)


def _no_progress(iterable, **_):
    return iterable


class Learner:
    """Runs Algorithm 1 iterations against any Station."""

    def __init__(self, config: LearningConfig, station: Station, progress: Progress | None = None):
        config.validate()
        self.config = config
        self.station = station
        self.task_cost = QuadraticCost(config.cost_weights)  # the paper's c(s), for the curve
        self.xi = np.asarray(config.ucb.xi, dtype=float)
        self.progress = progress or _no_progress
        self.progress_or_none = progress

    def cost(self, state: LearnerState) -> QuadraticCost:
        """The cost Q learns: the task cost plus the pose term (costs.py) about
        config.pose_reference, or, when that is None, about the station's start pose
        (Station.start_pose after the first collect, else the pose of the first collected
        state). Once Q exists it is Q's own cost, which its artifact stores, so a resumed
        run keeps the reference it started with."""
        if state.q is not None:
            return state.q.cost
        c = self.config
        if c.pose_reference is not None:
            reference = np.asarray(c.pose_reference, dtype=float)
        else:
            reference = self.station.start_pose()
            if reference is None:
                if not state.data:
                    raise RuntimeError("the pose reference comes from the data: collect first")
                reference = state.data[0].states[0, list(POSE_INDICES)]
        weights = np.asarray(c.cost_weights, dtype=float) + [0.0, c.d_dot_weight, 0.0]
        return QuadraticCost(weights, c.pose_weights, reference)

    def exploration_policy(self, iteration: int) -> ExplorationPolicy:
        return ExplorationPolicy(
            self.config.exploration, iteration_seed(self.config.seed, iteration, "exploration")
        )

    def run_iteration(self, state: LearnerState) -> dict:
        """Runs one iteration in place on `state`; returns its learning-curve entry."""
        it = state.iteration
        timings: dict[str, float] = {}

        # 1. collect
        t0 = time.perf_counter()
        new = self._collect(state)
        data = state.all_data
        cost = self.cost(state)
        timings["collect"] = time.perf_counter() - t0

        # 2. forward model
        t0 = time.perf_counter()
        fm = self._retrain_forward_model(state, data)
        timings["forward_model"] = time.perf_counter() - t0

        # 3. Q points from the new data
        t0 = time.perf_counter()
        q = self._add_q_points(state, new, fm, cost)
        timings["q_points"] = time.perf_counter() - t0

        # 4. and 5. the Q update, around the simulated episodes
        targets = self._update_q(q, fm, data, cost, it, timings)

        # 6. the new policy; canonicalise Q (rebuild from its saved arrays)
        state.q = GPQFunction.from_arrays(q.to_arrays(), q.config, q.seed, q.counts)
        state.policy = UCBPolicy.from_q(state.q, self.config.ucb)
        state.iteration = it + 1
        entry = {
            "iteration": it,
            "collected": len(new),
            "total_data": len(data),
            "collected_mean_cost": float(np.mean(self.task_cost(new.next_states))),
            "q_points": state.q.size,
            "q_counts": dict(q.counts),
            "mean_target": float(np.mean(targets)),
            "roll_gain": fm.roll_gain if np.isfinite(fm.roll_gain) else None,  # JSON: no nan
            "timings": timings,
        }
        state.curve.append(entry)
        return entry

    def _collect(self, state: LearnerState) -> Transitions:
        """Step 1: this iteration's policy (the exploration's first, then the latest
        policy) on the station; appends to state.data."""
        c = self.config
        it = state.iteration
        policy = self.exploration_policy(it) if state.policy is None else state.policy
        new = self.station.collect(
            policy, c.samples_per_iteration, seed=iteration_seed(c.seed, it, "collect"), episode=it
        )
        if len(new) < 2:
            raise RuntimeError(
                f"iteration {it}: the station returned {len(new)} usable transitions"
            )
        state.data.append(new)
        return new

    def _retrain_forward_model(self, state: LearnerState, data: Transitions) -> ForwardModel:
        """Step 2: the forward model refit on all data (state.forward_model)."""
        c = self.config
        fm = state.forward_model or ForwardModel(c.forward_model, c.seed)
        fm.fit(
            data, seed=iteration_seed(c.seed, state.iteration, "forward_model"),
            progress=self.progress_or_none,
            identification=len(state.data[0]),  # iteration 0: the exploration's collection
        )
        state.forward_model = fm
        return fm

    def _add_q_points(
        self, state: LearnerState, new: Transitions, fm: ForwardModel, cost: QuadraticCost
    ) -> GPQFunction:
        """Step 3: the new data's Q points; in the first iteration they initialise Q
        (targets: the immediate expected cost) and state.initial_policy."""
        c = self.config
        q_seed = iteration_seed(c.seed, state.iteration, "q")
        points = self.data_points(new, np.random.default_rng(q_seed))
        if state.q is not None:
            for x in points:
                state.q.propose(x)
            return state.q
        q = GPQFunction(c.q, c.seed, cost, c.gamma, c.action_weights)
        mu, cov = planning_prediction(fm, c.q, cost.pose_reference,
                                      points[:, :STATE_DIM], points[:, STATE_DIM:])
        immediate = cost.expected(mu, cov) + q.action_cost(points[:, STATE_DIM:])
        q.initialise(points, immediate, seed=q_seed)
        state.initial_policy = UCBPolicy.from_q(q, c.ucb)
        return q

    def _update_q(
        self, q: GPQFunction, fm: ForwardModel, data: Transitions, cost: QuadraticCost,
        it: int, timings: dict[str, float],
    ) -> np.ndarray:
        """Steps 4 and 5: sweeps on the new points, then the simulated episodes with the
        swept Q's greedy policy (the initialised-only Q's is myopic and runs the episodes
        off to the plank's ends, where Q is far from quadratic), then a refit of Q's mean
        and hyperparameters on all points and the sweeps again. Returns the last targets;
        adds the q_update and episodes times (s) to `timings`."""
        t0 = time.perf_counter()
        cap = self.target_cap(q, data, cost)
        self.sweep(q, fm, cap)
        timings["q_update"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self.simulate_episodes(q, fm, data, it)
        timings["episodes"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        q.refit(seed=iteration_seed(self.config.seed, it, "q"))
        targets = self.sweep(q, fm, cap)
        timings["q_update"] += time.perf_counter() - t0
        return targets

    def data_points(self, new: Transitions, rng: np.random.Generator) -> np.ndarray:
        """Q points from collected pairs: each [s, a] with a projected onto the actions the
        search can choose (search_projection), then config.q.actions_per_state random
        actions (random_action) at the same state, (N (1 + k), 10)."""
        k = self.config.q.actions_per_state
        rows = [np.hstack([new.states, self.search_projection(new.actions)])]
        for _ in range(k):
            A = np.array([self.random_action(rng) for _ in range(len(new))])
            rows.append(np.hstack([new.states, A]))
        return np.vstack(rows)

    def target_cap(self, q: GPQFunction, data: Transitions, cost: QuadraticCost) -> float:
        """Q's targets are kept in [0, cap], cap = 2 max (c(s' in data) + the largest action
        cost) / (1 - gamma): costs are >= 0, and a bad GP extrapolation cannot feed on
        itself."""
        worst = float(np.max(cost(data.next_states))) + float(q.action_cost(self.xi[None])[0])
        return max(2.0 * worst / (1.0 - self.config.gamma), 1e-12)

    def sweep(self, q: GPQFunction, fm: ForwardModel, cap: float) -> np.ndarray:
        """config.q.sweeps sweeps of the Q update over all of Q's points (backup.py)."""
        c = self.config
        return sweep_targets(q, fm, self.xi, c.ucb.search, c.q.sweeps, c.q.backup_grid, cap)

    def search_projection(self, actions: np.ndarray) -> np.ndarray:
        """Actions (N, 3) mapped onto the set the search chooses from (search.py): their
        search coordinates, those the search holds at 0 set to 0, clipped to the box. Q is
        a function of the actions the policy can take; collected commands also carry the
        exploration's pull-back and the SafetyFilter's clamp, which with the pivot search
        lie off that set: unprojected, Q's GP would spend its fit telling the two kinds of
        point apart (docs/learning.md, the "Q points" row)."""
        s = self.config.ucb.search
        B, xi_v = search_coordinates(self.xi, s.pivot_arm, s.deviation_fraction)
        V = np.linalg.solve(B, np.atleast_2d(actions).T).T
        V = np.clip(V, -xi_v, xi_v)
        return V @ B.T

    def random_action(self, rng: np.random.Generator) -> np.ndarray:
        """The episodes' exploratory action: uniform over the search coordinates' box
        (search.py; = uniform in +-xi for the paper's coordinates)."""
        s = self.config.ucb.search
        B, xi_v = search_coordinates(self.xi, s.pivot_arm, s.deviation_fraction)
        v = rng.uniform(-xi_v, xi_v)
        return v if s.pivot_arm == 0.0 else B @ v

    def simulate_episodes(self, q: GPQFunction, fm: ForwardModel, data: Transitions, it: int):
        """E epsilon-greedy episodes of H steps on the forward model; every visited [s, a]
        is proposed to q (novelty rule)."""
        c = self.config
        rng = np.random.default_rng(iteration_seed(c.seed, it, "episodes"))
        greedy = GreedyQPolicy(q, self.xi, c.ucb.search)
        for _ in self.progress(range(c.episodes), desc=f"iteration {it}: episodes", leave=False):
            s = data.states[rng.integers(len(data))].copy()
            for _ in range(c.horizon):
                if rng.random() < c.epsilon:
                    a = self.random_action(rng)
                else:
                    a = greedy.decide(s).action
                _, _, s_next = fm.sample_next(s, a, rng, not c.q.plan_on_physics_mean)
                q.propose(np.concatenate([s, a]))
                s = s_next
