"""GPQFunction and its quadratic mean: the novelty rule, the mean against closed forms and
Monte Carlo, the batch backup against a point-by-point one, round trips."""

import numpy as np
import pytest
from _learning_toys import toy_data
from scipy.optimize import minimize, minimize_scalar

from drake_phri.learning.backup import planning_prediction, sweep_targets
from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.forward_model import ForwardModel, ForwardModelConfig
from drake_phri.learning.q_function import GPQFunction, QConfig
from drake_phri.learning.q_mean import QuadraticMean, equilibrium, mean_columns
from drake_phri.learning.search import pivot_search

XI = np.array([0.1, 0.1, 0.2])
COLS = mean_columns(("theta", "delta_d", "d_dot", "theta_dot"))


def _quadratic_targets(X: np.ndarray) -> np.ndarray:
    """A PSD quadratic form about the equilibrium x = 0 in [theta, delta_d, d_dot, theta_dot]."""
    u = X[:, COLS]
    A = np.array([[4.0, 1.0, 0.5, 2.0], [1.0, 3.0, 0.2, 0.5], [0.5, 0.2, 1.0, 0.3],
                  [2.0, 0.5, 0.3, 5.0]])
    return 1.5 + np.einsum("ni,ij,nj->n", u, A, u)


@pytest.fixture(scope="module")
def setup():
    data = toy_data(160, seed=3)
    fm = ForwardModel(ForwardModelConfig(n_restarts=0)).fit(data)
    cost = QuadraticCost((1.0, 0.2, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    q = GPQFunction(QConfig(budget=300, n_restarts=0), cost=cost, gamma=0.9,
                    action_weights=(0.0, 0.0, 3.0))
    mu, cov = fm.predict_batch(data.states, data.actions)
    q.initialise(data.inputs, cost.expected(mu, cov) + q.action_cost(data.actions))
    return data, fm, cost, q


def test_quadratic_mean_recovers_a_quadratic_form_and_its_argmin():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(400, 10)) * 0.3
    m = QuadraticMean.fit(COLS, X, _quadratic_targets(X), 1e-9, np.zeros(10))
    Xt = rng.normal(size=(50, 10)) * 0.3
    np.testing.assert_allclose(m(Xt), _quadratic_targets(Xt), rtol=1e-6, atol=1e-8)
    # Centred: at the equilibrium state the argmin over the action is 0.
    f = m.over_actions(np.zeros(7))
    value, grad = f(np.zeros((1, 3)))
    assert value[0] == pytest.approx(1.5, abs=1e-6)
    np.testing.assert_allclose(grad, 0.0, atol=1e-9)


def test_quadratic_mean_is_projected_onto_psd_forms():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(300, 10))
    y = X[:, 2] ** 2 - 0.5 * X[:, 9] ** 2  # indefinite
    m = QuadraticMean.fit(COLS, X, y, 1e-9, np.zeros(10))
    assert np.all(np.linalg.eigvalsh(m.H) >= -1e-12)


def test_quadratic_mean_expectation_and_gradient():
    rng = np.random.default_rng(2)
    X = rng.normal(size=(300, 10)) * 0.2
    m = QuadraticMean.fit(COLS, X, _quadratic_targets(X), 1e-9, equilibrium((0.0, 0.0, 0.01)))
    mean = rng.normal(size=7) * 0.1
    cov = np.diag(rng.uniform(0.001, 0.01, 7))
    cov[3, 4] = cov[4, 3] = cov[4, 4] = cov[3, 3]  # delta_d and d move together
    actions = rng.uniform(-0.1, 0.1, (5, 3))
    draws = rng.multivariate_normal(mean, cov, 200_000)
    mc = [np.mean(m(np.hstack([draws, np.tile(a, (len(draws), 1))]))) for a in actions]
    exact = m.expected_grid(mean[None], cov[None], actions)[0]
    np.testing.assert_allclose(exact, mc, rtol=2e-3)
    f = m.over_actions(mean, cov)
    v, g = f(actions)
    np.testing.assert_allclose(v, exact, rtol=1e-12)
    eps = 1e-6
    for j in range(3):
        d = np.zeros(3)
        d[j] = eps
        fd = (f(actions + d)[0] - f(actions - d)[0]) / (2 * eps)
        np.testing.assert_allclose(g[:, j], fd, rtol=1e-5, atol=1e-9)


def test_novelty_rule_admits_new_actions(setup):
    """A new action at a state Q already has joins. The rule it replaces (predictive
    variance above 0.05 sf^2) keeps it out once the action lengthscales sit at their bound
    (as they did: docs/learning.md), since the variance then hardly changes along the
    action; the distance rule does not depend on the hyperparameters."""
    data, _, _, q0 = setup
    q = GPQFunction.from_arrays(q0.to_arrays(), q0.config, q0.seed)
    ls = q.gp.lengthscales_.copy()
    ls[7:] = 100.0
    q.gp.set_hyperparameters(ls, 2.8, 0.3)  # refactorises, in the GP's coordinates
    x = data.inputs[10].copy()
    x[7:] = [0.0, 0.08, 0.08]
    _, sd = q.gp.predict(x[None], return_std=True)
    sd = sd / q.gp.coordinates_.y_scale  # the GP's own units, as its signal_std_
    assert not sd[0] ** 2 > 0.05 * q.gp.signal_std_**2  # the old rule: covered
    n = q.size
    assert q.propose(x) == "joined"
    assert q.size == n + 1
    assert q.propose(x) == "skipped"  # now it is covered


def test_budget_full_replaces_the_nearest_point():
    data = toy_data(60, seed=5)
    q = GPQFunction(QConfig(budget=60, n_restarts=0))
    q.initialise(data.inputs, np.ones(60))
    x = data.inputs[3] + 3.0 * q.gp.coordinates_.x_scale  # far from everything
    assert q.propose(x) == "replaced"
    assert q.size == 60
    assert np.min(np.sum((q.inputs - x) ** 2, axis=1)) < 1e-18
    with pytest.raises(ValueError, match="non-finite"):
        q.propose(np.full(10, np.nan))


def test_sweep_matches_a_point_by_point_backup(setup):
    data, fm, cost, q0 = setup
    q = GPQFunction.from_arrays(q0.to_arrays(), q0.config, q0.seed)
    search = pivot_search()
    targets = sweep_targets(q, fm, XI, search, 1, 21, cap=1e9)
    X = q0.inputs
    for i in (0, 17, 99):
        mu, cov = planning_prediction(fm, q0.config, cost.pose_reference, X[i:i + 1, :7],
                                      X[i:i + 1, 7:])
        mu, cov = mu[0], cov[0]

        def on_pivot_line(v, mu=mu, cov=cov):  # a = [0, L v, v], L = 1 m
            return q0.mean.expected_grid(mu[None], cov[None], np.array([[0.0, v, v]]))[0, 0]

        best = minimize_scalar(on_pivot_line, bracket=(-1.0, 1.0), tol=1e-12).fun
        want = cost.expected(mu, cov) + q0.action_cost(X[i, 7:])[0] + 0.9 * best
        assert targets[i] == pytest.approx(want, rel=1e-9)
    # the targets are Q's new targets (mean refitted, GP conditioned on the residuals)
    np.testing.assert_allclose(q.targets, targets, rtol=1e-9, atol=1e-12)


def test_bootstrap_through_the_gp_adds_the_expected_residual(setup):
    """With bootstrap_through_gp the min also sees E[GP residual(s', a')], checked against
    Monte Carlo over s' for one point and action."""
    data, fm, cost, q0 = setup
    from dataclasses import replace

    cfg = replace(q0.config, bootstrap_through_gp=True)
    q = GPQFunction.from_arrays(q0.to_arrays(), cfg, q0.seed)
    X = q.inputs
    grid = np.array([[0.0, 0.05, 0.05]])
    search = pivot_search()
    from drake_phri.learning import backup

    mu, cov = fm.predict(X[5, :7], X[5, 7:], residual_mean=False)
    posterior = q.gp.posterior()
    U = backup.expected_state_weights(posterior, mu[None], cov[None])  # data units
    E = backup.action_weights(posterior, grid)
    exact = posterior.coordinates.y_scale * float((U @ (posterior.alpha * E[0]))[0])
    rng = np.random.default_rng(0)
    draws = rng.multivariate_normal(mu, cov, 100_000)
    mc = np.mean(q.gp.predict(np.hstack([draws, np.tile(grid, (len(draws), 1))])))
    assert exact == pytest.approx(mc, rel=0.02, abs=1e-4)
    sweep_targets(q, fm, XI, search, 1, 21, cap=1e9)  # runs end to end


def test_save_load_round_trip(setup, tmp_path):
    _, _, _, q = setup
    q.save(tmp_path / "q.npz")
    r = GPQFunction.load(tmp_path / "q.npz")
    X = q.inputs[:20] * 1.01
    np.testing.assert_allclose(r.predict(X), q.predict(X), rtol=1e-10)
    assert r.gamma == q.gamma
    np.testing.assert_array_equal(r.action_weights, q.action_weights)
    np.testing.assert_array_equal(r.cost.pose_weights, q.cost.pose_weights)


def test_zero_mean_is_the_papers_zero_mean_gp():
    data = toy_data(80, seed=1)
    q = GPQFunction(QConfig(n_restarts=0, mean_inputs=()))
    q.initialise(data.inputs, np.linspace(0, 1, 80))
    assert q.mean.is_zero
    np.testing.assert_allclose(q.mean(data.inputs), 0.0)


def test_mean_inputs_must_have_an_equilibrium():
    with pytest.raises(ValueError, match="'d'"):
        mean_columns(("theta", "d"))


def test_min_over_actions_is_the_exact_unbounded_minimum():
    """QuadraticMean.min_over_actions against a numerical minimisation of E[m(s, D v)]
    (expected_grid, itself checked against Monte Carlo) over one and two directions, with a
    rank-deficient PSD H (a direction m does not see)."""
    rng = np.random.default_rng(3)
    cols = mean_columns(("theta", "delta_d", "d_dot", "z_dot", "theta_dot"))
    R = rng.normal(size=(5, 4))
    H = R @ R.T  # PSD, rank 4
    mean = QuadraticMean(cols, mu=np.zeros(5), sd=rng.uniform(0.5, 2.0, 5), b=0.3, H=H)
    means = rng.normal(scale=0.2, size=(4, 7))
    A = rng.normal(scale=0.05, size=(4, 7, 7))
    covs = A @ np.transpose(A, (0, 2, 1))
    for D in (np.array([[0.0], [1.0], [1.0]]), np.array([[0, 0], [1.0, 0], [0, 1.0]])):
        got = mean.min_over_actions(means, covs, D)
        for m in range(4):
            def f(v, m=m, D=D):
                return mean.expected_grid(means[m][None], covs[m][None], (D @ v)[None])[0, 0]

            want = minimize(f, np.zeros(D.shape[1]), method="BFGS", options={"gtol": 1e-10}).fun
            assert got[m] == pytest.approx(want, rel=1e-7, abs=1e-10)
            assert got[m] <= f(np.zeros(D.shape[1])) + 1e-12
    # the zero mean, and a mean without action inputs, have nothing to minimise
    np.testing.assert_array_equal(QuadraticMean().min_over_actions(means, covs, D), 0.0)
    state_only = QuadraticMean(cols[:3], np.zeros(3), np.ones(3), 0.1, np.eye(3))
    np.testing.assert_allclose(state_only.min_over_actions(means, covs, D),
                               state_only.expected_grid(means, covs, np.zeros((1, 3)))[:, 0])


def test_the_planning_model_is_the_physics_model_with_the_equilibrium_a_fixed_point(setup):
    """planning_prediction: the physics model (noise variance) on its planning weights
    (ForwardModel.planning_weights) shifted by one constant, so
    that the equilibrium (pose reference, delta_d = d_dot = 0, no action) maps to itself
    in the pose, d, delta_d and d_dot; tau is not shifted; the paper's planning (the GP)
    is unchanged."""
    from dataclasses import replace

    data, fm, cost, q0 = setup
    S, A = data.states[:20], data.actions[:20]
    mu, cov = planning_prediction(fm, q0.config, cost.pose_reference, S, A)
    mu0, cov0 = fm.predict_batch(S, A, residual_mean=False, planning=True)
    np.testing.assert_array_equal(cov, cov0)
    shift = mu0 - mu
    np.testing.assert_allclose(shift, np.broadcast_to(shift[0], shift.shape), atol=1e-12)
    assert np.all(shift[:, 6] == 0.0)  # tau
    np.testing.assert_allclose(shift[:, 3], shift[:, 4], atol=1e-15)  # delta_d follows d
    eq = S[5].copy()
    eq[:3] = cost.pose_reference
    eq[3] = eq[5] = 0.0
    nxt, _ = planning_prediction(fm, q0.config, cost.pose_reference, eq[None], np.zeros((1, 3)))
    np.testing.assert_allclose(nxt[0][[0, 1, 2, 3, 5]], eq[[0, 1, 2, 3, 5]], atol=1e-12)
    paper = replace(q0.config, plan_on_physics_mean=False)
    gp_mu, _ = planning_prediction(fm, paper, cost.pose_reference, S, A)
    np.testing.assert_array_equal(gp_mu, fm.predict_batch(S, A, residual_mean=True)[0])
