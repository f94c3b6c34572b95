"""ForwardModel on the analytic toy: accuracy, calibration, delta_d coupling, round trip."""

import numpy as np
import pytest
from _learning_toys import toy_data

from drake_phri.gp import GaussianProcess
from drake_phri.learning.artifacts import ArtifactError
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


@pytest.mark.parametrize("mid_pose", [False, True])
def test_matches_a_plain_gp_on_standardised_data(fitted, mid_pose):
    """d_dot's GP is a plain GP on the standardised inputs; with ball_sees_mid_pose its
    inputs are the state with the pose at mid-period and the action columns at 0."""
    fm, train = fitted
    if mid_pose:
        fm = ForwardModel(ForwardModelConfig(n_restarts=0, ball_sees_mid_pose=True)).fit(train)
    X = train.inputs.copy()
    dY = train.next_states[:, MODELLED] - train.states[:, MODELLED]
    mean_x, std_x = X.mean(0), X.std(0)
    if mid_pose:
        X[:, :3] += 0.5 * 0.25 * X[:, 7:]
    Z = (X - mean_x) / std_x
    if mid_pose:
        Z[:, 7:] = 0.0
    j = 4  # d_dot
    yz = (dY[:, j] - dY[:, j].mean()) / dY[:, j].std()
    gp = GaussianProcess(optimize=False)
    g = fm.gps[j]
    gp.set_hyperparameters(g.lengthscales_, g.signal_std_, g.noise_std_)
    gp.set_data(Z, yz)
    m, s = gp.predict(Z[:5], return_std=True, include_noise=True)
    mean, var = fm.predict_change(train.states[:5], train.actions[:5])
    np.testing.assert_allclose(mean[:, j], dY[:, j].mean() + dY[:, j].std() * m, rtol=1e-9)
    np.testing.assert_allclose(var[:, j], (dY[:, j].std() * s) ** 2, rtol=1e-9)


def test_pose_moves_as_commanded_far_from_the_data(fitted):
    """With commanded_pose_change the pose GPs model the change less control_period * a:
    where the GPs know nothing (a state far outside the data) x, z and theta still move
    as commanded; without the known part (the default) the model predicts the data's
    average change whatever the command."""
    plain, train = fitted
    fm = ForwardModel(ForwardModelConfig(n_restarts=1, commanded_pose_change=True)).fit(train)
    far = train.states[0] + 1e3 * fm.x_std[:7]  # beyond every lengthscale (<= 100 std)
    a = np.array([0.08, -0.06, 0.15])
    change, _ = fm.predict_change(far, a)
    residual_mean = fm.y_mean[:3]  # the GPs' prior: the data's average residual
    np.testing.assert_allclose(change[0, :3], 0.25 * a + residual_mean, atol=1e-6)
    assert not plain.config.commanded_pose_change  # the default: no known part
    change0, _ = plain.predict_change(far, a)
    dY = train.next_states[:, :3] - train.states[:, :3]
    np.testing.assert_allclose(change0[0, :3], dY.mean(axis=0), atol=1e-6)
    # Near the data both fit the toy's exact kinematics x' = x + 0.25 a
    for model in (fm, plain):
        near, _ = model.predict_change(train.states[:20], train.actions[:20])
        np.testing.assert_allclose(near[:, :3], 0.25 * train.actions[:20], atol=2e-3)
    back = ForwardModel.from_arrays(fm.to_arrays(), fm.config, fm.seed)
    np.testing.assert_array_equal(back.predict_change(far, a)[0], change)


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


def test_rejects_bad_shapes(fitted):
    fm, _ = fitted
    with pytest.raises(ValueError, match="states must be"):
        fm.predict(np.zeros(6), np.zeros(3))
    with pytest.raises(RuntimeError, match="not fitted"):
        ForwardModel().predict(np.zeros(7), np.zeros(3))
