"""Algorithm 1 on the analytic toy station: bookkeeping, determinism, the Station contract."""

import numpy as np
import pytest
from _learning_toys import ToyStation

from drake_phri.learning.algorithm import Learner, LearnerState, iteration_seed
from drake_phri.learning.config import LearningConfig, config_from_dict, config_to_dict
from drake_phri.learning.data import Transitions
from drake_phri.learning.policy import ExplorationPolicy, UCBPolicy

SMALL = {
    "samples_per_iteration": 40,
    "episodes": 4,
    "horizon": 4,
    "forward_model": {"n_restarts": 0},
    "q": {"n_restarts": 0, "budget": 70},
}


class RecordingStation(ToyStation):
    def __init__(self):
        self.calls = []

    def collect(self, policy, num_steps, *, seed=0, episode=0):
        self.calls.append((type(policy).__name__, num_steps, seed, episode))
        return super().collect(policy, num_steps, seed=seed, episode=episode)


def _run(iterations=2, **over):
    station = RecordingStation()
    learner = Learner(config_from_dict({**SMALL, **over}), station)
    state = LearnerState()
    for _ in range(iterations):
        learner.run_iteration(state)
    return state, station


def test_iterations_use_exploration_then_the_ucb_policy():
    """Iteration 0 explores; later ones run the UCB policy as it is."""
    state, station = _run(3)
    assert [c[0] for c in station.calls] == ["ExplorationPolicy", "UCBPolicy", "UCBPolicy"]
    assert [c[1] for c in station.calls] == [40, 40, 40]
    assert [c[3] for c in station.calls] == [0, 1, 2]
    assert len({c[2] for c in station.calls}) == 3  # a fresh seed per iteration
    assert state.iteration == 3 and len(state.data) == 3 and len(state.all_data) == 120
    assert isinstance(state.policy, UCBPolicy) and isinstance(state.initial_policy, UCBPolicy)
    assert state.q.size <= 70
    assert sum(state.curve[-1]["q_counts"].values()) > 0
    for e in state.curve:
        assert np.isfinite(e["collected_mean_cost"]) and np.isfinite(e["mean_target"])


def test_the_same_seed_gives_the_same_run_and_another_seed_does_not():
    a, _ = _run(2)
    b, _ = _run(2)
    c, _ = _run(2, seed=1)
    np.testing.assert_array_equal(a.q.to_arrays()["y"], b.q.to_arrays()["y"])
    np.testing.assert_array_equal(a.all_data.states, b.all_data.states)
    assert not np.array_equal(a.all_data.states, c.all_data.states)


def test_q_targets_stay_in_the_cap():
    state, _ = _run(2)
    data = state.all_data
    q = state.q
    worst = q.cost(data.next_states).max() + q.action_cost(np.array([[0.1, 0.1, 0.2]]))[0]
    cap = 2 * worst / (1 - q.gamma)  # the cost Q learns, discounted
    assert np.all(state.q.targets >= -1e-6) and np.all(state.q.targets <= cap + 1e-6)


def test_iteration_seeds_differ_by_purpose_and_iteration():
    seeds = {iteration_seed(0, k, p) for k in range(3) for p in ("collect", "episodes", "q")}
    assert len(seeds) == 9
    assert iteration_seed(5, 1, "collect") == iteration_seed(5, 1, "collect")


def test_station_must_return_data():
    class Empty(ToyStation):
        def collect(self, policy, num_steps, *, seed=0, episode=0):
            return Transitions.empty()

    with pytest.raises(RuntimeError, match="usable transitions"):
        Learner(config_from_dict(SMALL), Empty()).run_iteration(LearnerState())


def test_config_round_trip_and_validation():
    c = config_from_dict(SMALL)
    assert config_from_dict(config_to_dict(c)) == c
    with pytest.raises(ValueError, match="gamma"):
        config_from_dict({"gamma": 1.0})
    with pytest.raises(ValueError, match="unknown key 'ucb.delt'"):
        config_from_dict({"ucb": {"delt": 1}})
    with pytest.raises(ValueError, match="'exploration.noise_fraction' needs 3 values"):
        config_from_dict({"exploration": {"noise_fraction": [0.1]}})


def test_exploration_policy_differs_per_iteration():
    learner = Learner(config_from_dict(SMALL), ToyStation())
    s = np.array([0.6, 0.9, 0.0, -0.2, 0.3, 0.0, 2.0])
    a0 = learner.exploration_policy(0).decide(s).action
    a1 = learner.exploration_policy(1).decide(s).action
    assert isinstance(learner.exploration_policy(0), ExplorationPolicy)
    assert not np.array_equal(a0, a1)


class StartPoseStation(RecordingStation):
    def start_pose(self):
        return np.array([0.61, 0.92, 0.01])


def test_pose_reference_is_the_start_pose_and_survives_a_rebuild():
    """The cost's pose term pulls toward config.pose_reference, else the station's start
    pose, else the first collected state's pose; Q and the policy carry it."""
    state, _ = _run(1)
    np.testing.assert_array_equal(state.q.cost.pose_reference, state.data[0].states[0, :3])
    np.testing.assert_array_equal(state.q.cost.pose_weights, LearningConfig().pose_weights)
    # Q's quadratic mean (and so the policy's) is centred at the reference pitch
    assert state.policy.mean.mu[0] == state.data[0].states[0, 2]
    learner = Learner(config_from_dict(SMALL), StartPoseStation())
    s = LearnerState()
    learner.run_iteration(s)
    np.testing.assert_array_equal(s.q.cost.pose_reference, [0.61, 0.92, 0.01])
    # later iterations (and a resumed run, whose Q comes from its artifact) keep Q's cost
    learner.run_iteration(s)
    np.testing.assert_array_equal(learner.cost(s).pose_reference, [0.61, 0.92, 0.01])
    given, _ = _run(1, pose_reference=[0.5, 1.0, 0.0])
    np.testing.assert_array_equal(given.q.cost.pose_reference, [0.5, 1.0, 0.0])
    with pytest.raises(ValueError, match="pose_weights"):
        config_from_dict({"pose_weights": [1.0, -1.0, 0.0]})
    with pytest.raises(ValueError, match="pose_reference"):
        config_from_dict({"pose_reference": [0.5, float("nan"), 0.0]})


def test_the_physics_mean_is_identified_on_the_exploration_collection():
    """After later iterations the forward model's physics mean is that of the
    exploration's data alone (a fit on every collection differs)."""
    from drake_phri.learning.forward_model import fit_physics_mean
    from drake_phri.learning.vectors import MODELLED, THETA

    state, _ = _run(3)
    first, every = state.data[0], state.all_data

    def fit(t):
        dY = t.next_states[:, MODELLED] - t.states[:, MODELLED]
        return fit_physics_mean(t.inputs, dY, 0.25, t.previous_states()[:, THETA])

    W = state.forward_model.mean_weights
    np.testing.assert_allclose(W, fit(first), rtol=1e-9, atol=1e-12)
    assert not np.allclose(W, fit(every))


def test_the_cost_q_learns_adds_d_dot_weight_to_the_task_cost():
    from drake_phri.learning.algorithm import Learner, LearnerState

    config = config_from_dict({"d_dot_weight": 0.3, "pose_reference": [0.5, 1.0, 0.0]})
    cost = Learner(config, station=None).cost(LearnerState())
    np.testing.assert_allclose(cost.weights, np.add(config.cost_weights, [0.0, 0.3, 0.0]))
    assert tuple(config.cost_weights) == (1.0, 0.2, 0.0)  # the task cost stays the paper's
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="d_dot_weight"):
            config_from_dict({"d_dot_weight": bad})
