"""GPQFunction: the update against Monte Carlo, the novelty rule, incremental == refit."""

import numpy as np
import pytest
from _learning_toys import toy_data

from drake_phri.gp import GaussianProcess
from drake_phri.learning.costs import FORCE_WEIGHTS, QuadraticCost
from drake_phri.learning.forward_model import ForwardModel, ForwardModelConfig
from drake_phri.learning.q_function import GPQFunction, QConfig

XI = np.array([0.1, 0.1, 0.2])


def _setup(with_pose: bool):
    data = toy_data(160, seed=3)
    fm = ForwardModel(ForwardModelConfig(n_restarts=0)).fit(data)
    pose = ((20.0, 30.0, 5.0), data.states[:, :3].mean(axis=0)) if with_pose else ()
    cost = QuadraticCost(FORCE_WEIGHTS, *pose)
    mu, cov = fm.predict_batch(data.states, data.actions)
    # The paper's backup (min_a' E[Q]), which the Monte Carlo test below checks.
    q = GPQFunction(QConfig(budget=200, n_restarts=0, backup_pessimism=0.0), cost=cost)
    q.initialise(data.inputs, cost.expected(mu, cov))
    return data, fm, cost, q


@pytest.fixture(scope="module")
def setup():
    return _setup(with_pose=False)


@pytest.fixture(scope="module")
def pose_setup():
    """A cost with a pose term: Q's prior mean then depends on the action (q_prior.py)."""
    return _setup(with_pose=True)


def test_initial_targets_are_the_immediate_expected_costs(setup):
    data, fm, cost, q = setup
    mu, cov = fm.predict(data.states[7], data.actions[7])
    assert q.size == len(data)
    assert q.targets[7] == pytest.approx(cost.expected(mu, cov), rel=1e-12)


@pytest.mark.parametrize("which", ["setup", "pose_setup"])
def test_update_target_matches_monte_carlo(which, request):
    data, fm, cost, q = request.getfixturevalue(which)
    rng = np.random.default_rng(0)
    gamma = 0.5
    s, a = data.states[11], data.actions[11]
    mu, cov = fm.predict(s, a)
    value = q.backup(mu, cov, cost, gamma, XI)
    v_min, a_star = q.min_expected(mu, cov, XI)
    # Monte Carlo over s' ~ N(mu, cov) (delta_d and d move together: cov is singular).
    w, V = np.linalg.eigh(cov)
    n = 20_000
    sp = mu + rng.normal(size=(n, 7)) @ (V * np.sqrt(np.clip(w, 0, None))).T
    c = cost(sp)
    assert abs(c.mean() - cost.expected(mu, cov)) < 5 * c.std() / np.sqrt(n)

    def mc_q(action):
        vals = q.predict(np.hstack([sp, np.tile(action, (n, 1))]))
        return vals.mean(), vals.std() / np.sqrt(n)

    m_star, se_star = mc_q(a_star)
    assert abs(m_star - v_min) < 5 * se_star + 1e-9
    # The minimiser is at least as good as every action of a 5 x 5 x 5 grid.
    grid = np.stack(np.meshgrid(*[np.linspace(-1, 1, 5)] * 3, indexing="ij"), -1).reshape(-1, 3)
    grid_vals = [mc_q(g * XI * 0.999)[0] for g in grid]
    assert v_min <= min(grid_vals) + 5 * se_star + 1e-9
    # And the full backup: E[c] + gamma min E[Q], both by Monte Carlo.
    assert abs(value - (c.mean() + gamma * m_star)) < 5 * (c.std() / np.sqrt(n) + gamma * se_star)


def test_pessimistic_backup_adds_k_sigma_at_the_mean_next_state(setup):
    """backup_pessimism k: min_a' E[Q(s', a')] + k sigma(mean s', a'), against the mean-only
    objective (checked by Monte Carlo above) plus the GP's own latent std, on a grid."""
    data, fm, cost, q0 = setup
    config = QConfig(budget=200, n_restarts=0, backup_pessimism=1.0)
    small = GPQFunction(config, cost=cost)  # 100 points: sigma is exact (< 128 nearest)
    mu_all, cov_all = fm.predict_batch(data.states[:100], data.actions[:100])
    small.initialise(data.inputs[:100], cost.expected(mu_all, cov_all))
    mean_only = GPQFunction.from_arrays(
        small.to_arrays(), QConfig(budget=200, n_restarts=0, backup_pessimism=0.0), 0
    )
    mu, cov = fm.predict(data.states[11], data.actions[11])
    v, a_star = small.min_expected(mu, cov, XI)
    f0 = mean_only.mean_over_actions(mu, cov)

    def reference(actions):
        eq = f0(actions)[0] * small.target_scale
        _, sd = small.predict(np.hstack([np.tile(mu, (len(actions), 1)), actions]), True)
        return eq + 1.0 * sd

    assert v == pytest.approx(reference(a_star[None])[0], rel=1e-6)
    grid = np.stack(np.meshgrid(*[np.linspace(-1, 1, 7)] * 3, indexing="ij"), -1).reshape(-1, 3)
    assert v <= reference(grid * XI * 0.999).min() + 1e-9
    assert v > mean_only.min_expected(mu, cov, XI)[0]  # pessimism only raises the value


def _fresh_gp_predictions(q, X):
    gp = GaussianProcess(optimize=False)
    g = q.gp
    gp.set_hyperparameters(g.lengthscales_, g.signal_std_, g.noise_std_)
    gp.set_data(g.X_train_, g.y_train_)
    return gp.predict(X / q.input_scale) * q.target_scale + q.prior_mean(X)


def test_novelty_rule_and_incremental_updates_match_a_refactorised_gp(setup):
    data, _, _, q0 = setup
    q = GPQFunction.from_arrays(q0.to_arrays(), QConfig(budget=170, novelty_threshold=0.05), 0)
    far = data.inputs[0] + np.array([5, 5, 5, 5, 5, 5, 5, 0, 0, 0]) * q.input_scale
    assert q.update(far, 0.3) == "joined"
    assert q.size == 161
    idx = np.argmin(np.sum((q.gp.X_train_ - data.inputs[20] / q.input_scale) ** 2, axis=1))
    assert q.update(data.inputs[20], 0.7) == "retargeted"  # an existing point: not novel
    assert q.targets[idx] == pytest.approx(0.7)
    for k in range(1, 10):
        q.update(far + k * 3 * q.input_scale * np.r_[np.ones(7), 0, 0, 0], 0.1 * k)
    assert q.size == 170
    assert q.update(far - 40 * q.input_scale * np.r_[np.ones(7), 0, 0, 0], 0.2) == "replaced"
    assert q.size == 170
    X = data.inputs[:30] + 0.01
    np.testing.assert_allclose(q.predict(X), _fresh_gp_predictions(q, X), rtol=1e-7, atol=1e-9)
    assert q.counts == {"joined": 10, "replaced": 1, "retargeted": 1}


def test_callable_backup_refreshes_the_nearest_point_at_its_own_input(setup):
    data, _, _, q0 = setup
    q = GPQFunction.from_arrays(q0.to_arrays(), QConfig(novelty_threshold=0.05), 0)
    seen = []

    def backup(x):
        seen.append(x.copy())
        return 0.123

    x = data.inputs[20] + 1e-4 * q.input_scale  # next to point 20: not novel
    assert q.update(x, backup) == "retargeted"
    np.testing.assert_allclose(seen[0], data.inputs[20], rtol=1e-12)  # evaluated at the point
    assert q.targets[20] == pytest.approx(0.123)
    assert q.last_value == 0.123


def test_zero_prior_is_the_papers_zero_mean_gp(setup):
    data, fm, cost, _ = setup
    mu, cov = fm.predict_batch(data.states, data.actions)
    q = GPQFunction(QConfig(n_restarts=0, prior="zero"))
    q.initialise(data.inputs, cost.expected(mu, cov))
    assert q.prior.gain == 0.0
    far = data.inputs[0] + 100 * q.input_scale * np.r_[np.ones(7), 0, 0, 0]
    assert abs(q.predict(far[None])[0]) < 1e-9  # far from data: the prior mean 0
    q2 = GPQFunction(QConfig(n_restarts=0), cost=cost, gamma=0.2)
    q2.initialise(data.inputs, cost.expected(mu, cov))
    assert q2.predict(far[None])[0] == pytest.approx(cost(far[:7]) / 0.8, rel=1e-9)


def test_prior_mean_is_the_cost_at_the_commanded_pose(pose_setup):
    """Far from the data Q is m0(s, a) = c(s + T [a, 0]) / (1 - gamma): the pose term's pull
    toward the reference acts through the action even where the GP knows nothing."""
    data, _, cost, q = pose_setup
    far = data.inputs[0] + 100 * q.input_scale * np.r_[0, 0, 0, 1, 1, 1, 1, 0, 0, 0]
    T = q.config.prior_period
    for a in (np.zeros(3), np.array([0.05, -0.08, 0.15])):
        x = np.r_[far[:7], a]
        moved = x[:7].copy()
        moved[:3] += T * a
        assert q.predict(x[None])[0] == pytest.approx(cost(moved) / 0.8, rel=1e-9)


def test_refit_keeps_points_and_predicts_the_targets(setup):
    data, _, _, q0 = setup
    q = GPQFunction.from_arrays(q0.to_arrays(), QConfig(n_restarts=0), 0)
    X_before = q.inputs.copy()
    q.refit()
    np.testing.assert_allclose(q.inputs, X_before, rtol=1e-12)
    resid = q.predict(q.inputs) - q.targets
    assert np.sqrt(np.mean(resid**2)) < 0.3 * np.sqrt(np.mean(q.targets**2))


def test_save_load_round_trip(setup, tmp_path):
    data, _, _, q = setup
    q.save(tmp_path / "q.npz")
    back = GPQFunction.load(tmp_path / "q.npz")
    np.testing.assert_array_equal(back.predict(data.inputs[:10]), q.predict(data.inputs[:10]))


def test_update_rejects_non_finite(setup):
    _, _, _, q = setup
    with pytest.raises(ValueError, match="non-finite"):
        q.update(np.full(10, np.nan), 1.0)
