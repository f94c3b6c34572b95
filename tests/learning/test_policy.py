"""UCBPolicy and the exploratory policy: bounds, bad states, optimality, round trip."""

import numpy as np
import pytest
from _learning_toys import toy_data
from hypothesis import given, settings
from hypothesis import strategies as st

from drake_phri.gp import GaussianProcess
from drake_phri.learning.artifacts import ArtifactError
from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.forward_model import ForwardModel, ForwardModelConfig
from drake_phri.learning.policy import (
    ExplorationPolicy,
    UCBPolicy,
    UCBSettings,
)
from drake_phri.learning.q_function import GPQFunction, QConfig
from drake_phri.learning.search import SearchSettings

XI = np.array([0.1, 0.1, 0.2])


@pytest.fixture(scope="module")
def policy():
    data = toy_data(150, seed=4)
    fm = ForwardModel(ForwardModelConfig(n_restarts=0)).fit(data)
    mu, cov = fm.predict_batch(data.states, data.actions)
    q = GPQFunction(QConfig(n_restarts=0), cost=QuadraticCost((1.0, 0.2, 0.0)), gamma=0.2)
    q.initialise(data.inputs, QuadraticCost().expected(mu, cov))
    # The paper's search over the whole box (the learning config's default is the pivot line).
    settings = UCBSettings(max_variance_points=1000, search=SearchSettings())
    return UCBPolicy.from_q(q, settings), data


@pytest.fixture(scope="module")
def pose_policy():
    """The defaults: a cost with a pitch term and an action cost (Q's quadratic mean then
    depends on the action) and the search on the pivot line about the partner's grip."""
    data = toy_data(150, seed=4)
    fm = ForwardModel(ForwardModelConfig(n_restarts=0)).fit(data)
    mu, cov = fm.predict_batch(data.states, data.actions)
    cost = QuadraticCost((1.0, 0.2, 0.0), (0.0, 0.0, 1.0), data.states[:, :3].mean(axis=0))
    q = GPQFunction(QConfig(n_restarts=0), cost=cost, gamma=0.9, action_weights=(0, 0, 3.0))
    q.initialise(data.inputs, cost.expected(mu, cov) + q.action_cost(data.actions))
    return UCBPolicy.from_q(q, UCBSettings(max_variance_points=1000)), data, cost


finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None)
@given(st.lists(finite, min_size=7, max_size=7))
def test_action_within_bounds_for_any_finite_state(policy, s):
    pol, _ = policy
    d = pol.decide(np.array(s))
    assert d.valid
    assert d.action.shape == (3,)
    assert np.all(np.isfinite(d.action)) and np.all(np.abs(d.action) <= XI)
    assert np.isfinite(d.q_mean) and d.q_sigma >= 0


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_state_gives_zero_action_and_flag(policy, bad):
    pol, data = policy
    s = data.states[0].copy()
    s[5] = bad
    for p in (pol, ExplorationPolicy()):
        d = p.decide(s)
        assert not d.valid
        np.testing.assert_array_equal(d.action, np.zeros(3))
    assert not pol.decide(np.zeros(6)).valid  # wrong size counts as unusable too


def _reference_ucb(pol, s, actions):
    """(Q_UCB, search objective) by a plain GaussianProcess built from the policy's arrays
    and mapped by hand: Q_UCB = m(s, a) + target_scale (f - delta sigma), f and sigma at
    [s, a] / input_scale, m the quadratic mean; the objective is Q_UCB / target_scale."""
    arrays = pol.to_arrays()
    gp = GaussianProcess(optimize=False)
    gp.set_hyperparameters(arrays["lengthscales"], float(arrays["signal_std"]),
                           float(arrays["noise_std"]))
    gp.set_data(arrays["Z"], arrays["y"])
    X = np.hstack([np.tile(s, (len(actions), 1)), actions])
    m, sd = gp.predict(X / arrays["input_scale"], return_std=True)
    ts = float(arrays["target_scale"])
    q_ucb = pol.mean(X) + ts * (m - pol.settings.delta * sd)
    return q_ucb, q_ucb / ts


def test_decision_is_at_least_as_good_as_a_fine_grid(policy):
    pol, data = policy
    g = np.linspace(-1, 1, 9)
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) * XI
    for k in (0, 40, 80, 120):
        pol.reset()
        s = data.states[k]
        d = pol.decide(s)
        ucb, objective = _reference_ucb(pol, s, np.vstack([d.action, grid]))
        best = objective[1:].min()
        assert objective[0] <= best + 1e-3 * abs(best) + 1e-9
        # The reported mean and sigma are those of the plain GP (+ the mean) at the action.
        assert d.q_mean - pol.settings.delta * d.q_sigma == pytest.approx(ucb[0], rel=1e-6)


def test_default_decision_turns_the_plank_about_the_partner_and_beats_the_line(pose_policy):
    """On the pivot line (x_dot = 0, z_dot = 1 m * theta_dot) the decision is at least as
    good as a fine grid of the line."""
    pol, data, cost = pose_policy
    line = np.linspace(-1, 1, 41)[:, None] * np.array([0.0, 0.1, 0.1])

    def objective(s, actions):
        return _reference_ucb(pol, s, actions)[1]

    for k in (0, 40, 80, 120):
        pol.reset()
        s = data.states[k].copy()
        s[1] += 0.02 * (k / 40 - 1.5)  # away from the reference height too
        d = pol.decide(s)
        assert d.action[0] == 0.0 and d.action[1] == pytest.approx(d.action[2], rel=1e-12)
        values = objective(s, np.vstack([d.action, line]))
        assert values[0] <= values[1:].min() + 1e-3 * abs(values[1:].min()) + 1e-9


def test_default_policy_adds_the_pivot_line_hold_to_its_searched_action(pose_policy):
    """After the first decision latches the line, a grip 1 cm forward and 2 cm above it
    gets the searched pivot-line action plus g [-0.01, -0.02, 0] (g = 1 /s, the default)."""
    pol, data, _ = pose_policy
    assert pol.settings.search.hold_gain == 1.0
    pol.reset()
    s0 = data.states[0]
    pol.decide(s0)
    s = s0.copy()
    s[0] += 0.01
    s[1] += 0.02
    d = pol.decide(s)
    searched = pol.previous
    assert searched[0] == 0.0 and searched[1] == pytest.approx(searched[2], rel=1e-12)
    np.testing.assert_allclose(d.action, np.clip(searched + [-0.01, -0.02, 0.0], -XI, XI),
                               atol=1e-12)


@pytest.mark.parametrize("which", ["policy", "pose_policy"])
def test_ucb_gradient_matches_finite_differences(which, request):
    pol, data = request.getfixturevalue(which)[:2]
    s = data.states[7].copy()
    s[1] += 0.03  # off the pose reference: the prior's action gradient is not 0
    f, _ = pol.ucb_over_actions(s)
    a = np.array([[0.02, -0.03, 0.05], [-0.08, 0.01, -0.15]])
    _, g = f(a)
    h = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        fd = (f(a + e)[0] - f(a - e)[0]) / (2 * h)
        np.testing.assert_allclose(g[:, j], fd, rtol=1e-4, atol=1e-6 * np.abs(g).max())


@pytest.mark.parametrize("which", ["policy", "pose_policy"])
def test_save_load_gives_identical_actions(which, request, tmp_path):
    pol, data = request.getfixturevalue(which)[:2]
    pol.save(tmp_path / "policy.npz")
    back = UCBPolicy.load(tmp_path / "policy.npz")
    pol.reset()
    back.reset()
    for k in range(0, 150, 15):
        a, b = pol.decide(data.states[k]), back.decide(data.states[k])
        np.testing.assert_array_equal(a.action, b.action)
        assert a.q_mean == b.q_mean and a.q_sigma == b.q_sigma
    (tmp_path / "bad.npz").write_bytes((tmp_path / "policy.npz").read_bytes()[:500])
    with pytest.raises(ArtifactError, match="bad.npz"):
        UCBPolicy.load(tmp_path / "bad.npz")


def _set_target_scale(a, m):
    a["target_scale"] = np.array(np.nan)


def _set_input_scale(a, m):
    a["input_scale"][3] = np.inf


def _set_noise(a, m):
    a["noise_std"] = np.array(-1.0)


def _set_xi(value):
    def edit(a, m):
        m["settings"]["xi"] = value
    return edit


def _set_search(key, value):
    def edit(a, m):
        m["settings"]["search"][key] = value
    return edit


@pytest.mark.parametrize("edit,field", [
    (_set_target_scale, "target_scale"),
    (_set_input_scale, "input_scale"),
    (_set_noise, "noise_std"),
    (_set_xi([0.1, 0.1]), "xi"),
    (_set_xi([0.1, -0.1, 0.2]), "xi"),
    (_set_search("deviation_fraction", 2.0), "search.deviation_fraction"),
    (_set_search("n_grid_starts", -1), "search.n_grid_starts"),
])
def test_a_policy_file_with_a_bad_value_is_refused_at_load(policy, tmp_path, edit, field):
    """Values edited with the checksums recomputed (so the checksum cannot catch them):
    ArtifactError naming the file and the field when loaded, before any decision."""
    from drake_phri.learning import artifacts

    pol, _ = policy
    good = tmp_path / "good.npz"
    pol.save(good)
    arrays, meta = artifacts.load_npz(good, "policy")
    edit(arrays, meta)
    bad = tmp_path / "bad.npz"
    artifacts.save_npz(bad, "policy", arrays, meta)
    with pytest.raises(ArtifactError, match=f"{bad}.*'{field}'"):
        UCBPolicy.load(bad)


def test_exploration_policy_is_seeded_bounded_and_pulls_back():
    s0 = np.array([0.6, 0.9, 0.0, -0.2, 0.3, 0.0, 2.0])
    runs = []
    for _ in range(2):
        p = ExplorationPolicy(seed=5)
        runs.append(np.array([p.decide(s0).action for _ in range(20)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.all(np.abs(runs[0]) <= XI)
    p = ExplorationPolicy(seed=5)
    p.decide(s0)
    far = s0.copy()
    far[2] += 1.0  # pitched far up: the pull-back saturates downwards
    assert p.decide(far).action[2] == pytest.approx(-0.2)


def test_exploration_actions_are_excitation_not_state_feedback():
    """On the station-like toy (tests/learning/_learning_toys.py) the pitch-rate command is
    mostly the open-loop excitation: the state explains little of it (R^2 < 0.15), and it
    spans most of the pivot-line range (std > 0.04 rad/s of +-0.1)."""
    from _learning_toys import ToyStation

    data = ToyStation().collect(ExplorationPolicy(seed=3), 400, seed=3)
    S = np.hstack([data.states, np.ones((len(data), 1))])
    a = data.actions[:, 2]
    w, *_ = np.linalg.lstsq(S, a, rcond=None)
    r2 = 1.0 - np.var(a - S @ w) / np.var(a)
    assert r2 < 0.15, r2
    assert np.std(a) > 0.04
