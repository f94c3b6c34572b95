"""ForwardModel on the analytic toy: accuracy, calibration, delta_d coupling, round trip."""

import numpy as np
import pytest
from _learning_toys import toy_data

from drake_phri.gp import GaussianProcess
from drake_phri.learning.artifacts import ArtifactError
from drake_phri.learning.data import Transitions
from drake_phri.learning.forward_model import ForwardModel, ForwardModelConfig
from drake_phri.learning.vectors import DELTA_D, MODELLED, D


@pytest.fixture(scope="module")
def fitted():
    train = toy_data(200, seed=0)
    return ForwardModel(ForwardModelConfig(n_restarts=0, max_fit_points=150)).fit(train), train


def test_predicts_held_out_transitions_with_calibrated_variance(fitted):
    fm, _ = fitted
    test = toy_data(150, seed=9)
    mean, cov = fm.predict_batch(test.states, test.actions)
    err = test.next_states - mean
    var = np.diagonal(cov, axis1=1, axis2=2)
    # Better than predicting "no change" on the pitch and ball entries (d_dot has the toy's
    # discontinuous stops at the plank's ends, hence the looser margin)...
    still = test.next_states - test.states
    for j, factor in ((2, 0.5), (4, 0.5), (5, 0.8)):
        assert np.sqrt(np.mean(err[:, j] ** 2)) < factor * np.sqrt(np.mean(still[:, j] ** 2))
    # ...and the variance is calibrated: about 95 % of the errors within 2 sigma (not all:
    # an overconfident model fails; not a far too wide one either, the median z^2 ~ 0.45).
    z2 = err[:, list(MODELLED)] ** 2 / var[:, list(MODELLED)]
    inside = np.mean(z2 < 4.0, axis=0)
    assert np.all(inside > 0.85), inside
    assert np.all(np.median(z2, axis=0) > 0.1), np.median(z2, axis=0)


def test_delta_d_follows_d(fitted):
    fm, train = fitted
    mean, cov = fm.predict(train.states[3], train.actions[3])
    assert mean[DELTA_D] - train.states[3, DELTA_D] == pytest.approx(mean[D] - train.states[3, D])
    np.testing.assert_array_equal(cov[DELTA_D], cov[D])
    np.testing.assert_array_equal(cov[:, DELTA_D], cov[:, D])
    assert np.all(np.linalg.eigvalsh(cov) > -1e-15)


def test_gps_are_plain_gps_on_the_physics_mean_residuals(fitted):
    """d_dot's GP is a plain GP on the standardised inputs and the residuals of the physics
    mean; without residual_mean the prediction is the physics mean + the residuals' mean,
    with the GP's noise variance."""
    fm, train = fitted
    X = train.inputs
    dY = train.next_states[:, MODELLED] - train.states[:, MODELLED]
    R = dY - fm.physics_mean(X)
    Z = (X - X.mean(0)) / X.std(0)
    j = 4  # d_dot
    yz = (R[:, j] - R[:, j].mean()) / R[:, j].std()
    gp = GaussianProcess(optimize=False)
    g = fm.gps[j]
    gp.set_hyperparameters(g.lengthscales_, g.signal_std_, g.noise_std_)
    gp.set_data(Z, yz)
    m, s = gp.predict(Z[:5], return_std=True, include_noise=True)
    mean, var = fm.predict_change(train.states[:5], train.actions[:5])
    physics = fm.physics_mean(X[:5])[:, j] + R[:, j].mean()
    np.testing.assert_allclose(mean[:, j], physics + R[:, j].std() * m, rtol=1e-9)
    np.testing.assert_allclose(var[:, j], (R[:, j].std() * s) ** 2, rtol=1e-9)
    mean0, var0 = fm.predict_change(train.states[:5], train.actions[:5], residual_mean=False)
    np.testing.assert_allclose(mean0[:, j], physics, rtol=1e-12)
    np.testing.assert_allclose(var0[:, j], (R[:, j].std() * g.noise_std_) ** 2, rtol=1e-9)
    assert np.all(var0[:, j] < var[:, j])  # the latent variance is left out


def test_physics_mean_recovers_the_rolling_structure():
    """On data from d_ddot = c theta (the measured-velocity kinematics the physics mean
    assumes, forward_model.py), the fitted slope gives c within 3 %, the ball's position
    change is T d_dot + T * its velocity change, and the pitch follows the command."""
    rng = np.random.default_rng(0)
    T, c = 0.25, 6.5
    S = np.zeros((300, 7))
    S[:, 2] = rng.uniform(-0.05, 0.05, 300)
    S[:, 4] = rng.uniform(0.2, 0.8, 300)
    S[:, 3] = S[:, 4] - 0.5
    S[:, 5] = rng.uniform(-0.3, 0.3, 300)
    A = np.c_[np.zeros(300), rng.uniform(-0.1, 0.1, (300, 2))]
    S1 = S.copy()
    S1[:, 5] = S[:, 5] + c * T * S[:, 2] + rng.normal(0, 0.01, 300)
    S1[:, 4] = S[:, 4] + T * S1[:, 5]
    S1[:, 3] = S1[:, 4] - 0.5
    S1[:, 2] = S[:, 2] + 0.9 * T * A[:, 2]
    S1[:, 1] = S[:, 1] + T * A[:, 1]
    fm = ForwardModel(ForwardModelConfig(n_restarts=0)).fit(Transitions(S, A, S1))
    assert fm.roll_gain == pytest.approx(c, rel=0.03)
    W = fm.mean_weights
    np.testing.assert_allclose(W[MODELLED.index(D)], 0.25 * W[MODELLED.index(5)]
                               + 0.25 * np.eye(11)[1 + 5], atol=1e-12)
    assert W[2, 1 + 9] == pytest.approx(0.9 * T, rel=0.02)
    zero_mean = ForwardModelConfig(n_restarts=0, physics_mean=False)
    zero = ForwardModel(zero_mean).fit(Transitions(S, A, S1))
    assert np.isnan(zero.roll_gain) and not np.any(zero.mean_weights)


def test_save_load_gives_identical_predictions(fitted, tmp_path):
    fm, train = fitted
    fm.save(tmp_path / "fm.npz")
    back = ForwardModel.load(tmp_path / "fm.npz")
    a = fm.predict_batch(train.states[:20], train.actions[:20])
    b = back.predict_batch(train.states[:20], train.actions[:20])
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    with pytest.raises(ArtifactError, match="kind is 'forward_model', expected 'q_function'"):
        from drake_phri.learning.q_function import GPQFunction

        GPQFunction.load(tmp_path / "fm.npz")


def test_load_refuses_a_model_fitted_at_another_control_period(fitted, tmp_path):
    fm, _ = fitted
    fm.save(tmp_path / "fm.npz")
    period = fm.config.control_period
    assert ForwardModel.load(tmp_path / "fm.npz", period).is_fitted
    with pytest.raises(ArtifactError, match=rf"fm.npz: setting 'control_period' is {period:g} s, "
                                            r"the scenario's control_period is 0.5 s"):
        ForwardModel.load(tmp_path / "fm.npz", 0.5)


def test_rejects_bad_shapes(fitted):
    fm, _ = fitted
    with pytest.raises(ValueError, match="states must be"):
        fm.predict(np.zeros(6), np.zeros(3))
    with pytest.raises(RuntimeError, match="not fitted"):
        ForwardModel().predict(np.zeros(7), np.zeros(3))


def _closed_loop_ball(c: float, n: int, seed: int, lag: float = 0.0) -> Transitions:
    """A ball on a plank under the measured-state feedback of a trained policy: d_ddot = c
    theta integrated finely, d measured with noise 0.01 every T, d_dot their finite
    difference, theta_dot = -K [delta_d, d_dot, theta] (measured) plus an excitation of
    +-0.1 rad/s held 2 periods (the exploration's). With `lag` the arm
    realises that share of each command one period late (the station's arm: about 1/4)."""
    rng = np.random.default_rng(seed)
    T, sub, K, goal = 0.25, 50, (0.4, 0.6, 3.0), 0.5
    d, v, theta, d_prev, kick, late = 0.3, 0.0, 0.0, None, 0.0, 0.0
    states, actions = [], []
    for k in range(n + 1):
        measured = d + rng.normal(0.0, 0.01)
        d_dot = 0.0 if d_prev is None else (measured - d_prev) / T
        d_prev = measured
        states.append([0.0, 0.0, theta, measured - goal, measured, d_dot, 0.0])
        if k % 40 == 0:
            goal = rng.uniform(0.3, 0.7)
        rate = -(K[0] * (measured - goal) + K[1] * d_dot + K[2] * theta)
        if k % 2 == 0:
            kick = rng.uniform(-0.1, 0.1)
        rate = float(np.clip(rate + kick, -0.2, 0.2))
        actions.append([0.0, 0.0, rate])
        realised, late = (1.0 - lag) * rate + late, lag * rate
        for _ in range(sub):
            v += c * theta * T / sub
            d += v * T / sub
            theta += realised * T / sub
    return Transitions.from_trajectory(np.array(states), np.array(actions[:-1]))


def test_roll_gain_from_closed_loop_data_is_not_biased_by_the_feedback():
    """On the trained policy's own data the pitch answers the measured ball, whose noise
    the target carries too: least squares fits c far low; the instrumental-variable fit
    (the previous pitch as the instrument, physics_mean.fit_physics_mean) gets it within
    10 % at each of 3 seeds."""
    from drake_phri.learning.physics_mean import fit_physics_mean
    from drake_phri.learning.vectors import THETA

    c = 7.0
    for seed in range(3):
        data = _closed_loop_ball(c, 480, seed)
        dY = data.next_states[:, MODELLED] - data.states[:, MODELLED]
        row = MODELLED.index(5)
        ols = fit_physics_mean(data.inputs, dY, 0.25)[row, 1 + THETA] / 0.25
        iv = fit_physics_mean(data.inputs, dY, 0.25, data.previous_states()[:, THETA])
        assert ols < 0.85 * c, (seed, ols)
        assert iv[row, 1 + THETA] / 0.25 == pytest.approx(c, rel=0.10), seed


def test_previous_states_follow_the_episode_and_skip_gaps():
    s = np.arange(7 * 6, dtype=float).reshape(6, 7)
    a = np.zeros((5, 3))
    s[3, 0] = np.nan  # a dropout removes the transitions into and out of row 3
    data = Transitions.concatenate(
        [Transitions.from_trajectory(s, a, episode=0), Transitions.from_trajectory(s, a, episode=1)]
    )
    prev = data.previous_states()
    # rows per episode: 0 -> 1, 1 -> 2, 4 -> 5; only the first two are joined
    assert len(data) == 6 and np.isnan(prev[[0, 2, 3, 5]]).all()
    np.testing.assert_array_equal(prev[[1, 4]], s[[0, 0]])


def test_a_weak_instrument_falls_back_to_least_squares():
    """An instrument uncorrelated with the pitch (noise) leaves the least-squares fit."""
    from drake_phri.learning.physics_mean import fit_physics_mean
    from drake_phri.learning.vectors import THETA

    data = _closed_loop_ball(7.0, 200, 0)
    dY = data.next_states[:, MODELLED] - data.states[:, MODELLED]
    noise = np.random.default_rng(1).normal(0.0, 0.05, len(data))
    np.testing.assert_array_equal(fit_physics_mean(data.inputs, dY, 0.25, noise),
                                  fit_physics_mean(data.inputs, dY, 0.25))
    assert not np.array_equal(fit_physics_mean(data.inputs, dY, 0.25),
                              fit_physics_mean(data.inputs, dY, 0.25,
                                               data.previous_states()[:, THETA]))


def test_the_physics_mean_comes_from_the_identification_rows_alone():
    """ForwardModel.fit(identification=n): the physics mean is the fit of the first n rows
    alone (open-loop excitation), the GPs see all rows; a closed-loop batch from a lagging
    arm (which the 7-D state does not show) then leaves the pitch row as it was."""
    from drake_phri.learning.physics_mean import fit_physics_mean
    from drake_phri.learning.vectors import POSE_INDICES, THETA

    open_loop = toy_data(160, seed=3)
    closed = _closed_loop_ball(7.0, 320, 0, lag=0.25)
    data = Transitions.concatenate([open_loop, closed])
    config = ForwardModelConfig(n_restarts=0, max_iter=20)
    fm = ForwardModel(config).fit(data, identification=len(open_loop))
    dY = lambda t: t.next_states[:, MODELLED] - t.states[:, MODELLED]  # noqa: E731
    alone = fit_physics_mean(open_loop.inputs, dY(open_loop), 0.25,
                             open_loop.previous_states()[:, THETA])
    every = fit_physics_mean(data.inputs, dY(data), 0.25, data.previous_states()[:, THETA])
    pose = [MODELLED.index(j) for j in POSE_INDICES]
    np.testing.assert_allclose(fm.mean_weights, alone, rtol=1e-9, atol=1e-12)
    assert fm.gps[0].X_train_.shape[0] == len(data)  # the GPs: every row
    # fitted on every row, the lagging arm's closed-loop batch moves the pitch row
    assert not np.allclose(every[pose[2]], alone[pose[2]], rtol=0.05, atol=1e-3)
    with pytest.raises(ValueError, match="identification"):
        fit_physics_mean(data.inputs, dY(data), 0.25, identification=np.ones(3, bool))


def test_the_planning_weights_are_the_pose_rows_command_response_alone():
    """The pose rows are fitted with their terms in the pose and the ball's state (a
    partner that tilts the plank in answer to the ball, a drift), and the planning weights
    (the Q update's and the model LQR's model) keep of them the constant and the command's
    gain, every other row unchanged."""
    from drake_phri.learning.vectors import D_DOT, POSE_INDICES, THETA

    toy = toy_data(300, seed=5)
    S1 = toy.next_states.copy()
    S1[:, THETA] += (-0.05 * toy.states[:, DELTA_D] - 0.02 * toy.states[:, D_DOT]
                     + 0.04 * toy.states[:, THETA])
    data = Transitions(toy.states, toy.actions, S1, toy.episode)
    fm = ForwardModel(ForwardModelConfig(n_restarts=0, max_iter=20)).fit(data)
    W, P = fm.mean_weights, fm.planning_weights
    row = MODELLED.index(THETA)
    assert W[row, 1 + DELTA_D] == pytest.approx(-0.05, abs=0.01)
    assert W[row, 1 + D_DOT] == pytest.approx(-0.02, abs=0.01)
    assert W[row, 1 + THETA] == pytest.approx(0.04, abs=0.01)
    assert W[row, 1 + 9] == pytest.approx(0.25, rel=0.02)  # T theta_dot
    kept = np.ones_like(W, dtype=bool)
    for j, command in zip(POSE_INDICES, (7, 8, 9), strict=True):
        kept[MODELLED.index(j), 1:] = False
        kept[MODELLED.index(j), 1 + command] = True
    assert not np.any(P[~kept]) and np.any(W[~kept])
    np.testing.assert_array_equal(P[kept], W[kept])
    S, A = data.states[:5], data.actions[:5]
    full, cov_full = fm.predict_batch(S, A, residual_mean=False)
    plan, cov_plan = fm.predict_batch(S, A, residual_mean=False, planning=True)
    state_terms = [1 + i for i in range(7)]
    np.testing.assert_allclose(full[:, THETA] - plan[:, THETA],
                               S @ W[row, state_terms], rtol=1e-12)
    np.testing.assert_array_equal(full[:, [DELTA_D, D, D_DOT]], plan[:, [DELTA_D, D, D_DOT]])
    np.testing.assert_array_equal(cov_full, cov_plan)
    with pytest.raises(ValueError, match="planning"):
        fm.predict_batch(S, A, planning=True)
