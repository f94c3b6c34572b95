"""Bad input raises ValueError naming the array (and first bad row/column); ill-conditioned
data gives finite results; Cholesky failure is a clear LinAlgError, never a silent NaN."""

import numpy as np
import pytest
from _gp_data import fixed_gp, smooth_data

from drake_phri.gp import JITTER_LADDER, CholeskyError, GaussianProcess, NotFittedError
from drake_phri.gp.linalg import jittered_cholesky


def test_non_finite_inputs_name_array_row_and_column():
    X, y = smooth_data(10, 3)
    X[3, 1] = np.nan
    with pytest.raises(ValueError, match="X has a non-finite value at row 3, column 1"):
        GaussianProcess().fit(X, y)
    X, y = smooth_data(10, 3)
    y[6] = np.inf
    with pytest.raises(ValueError, match="y has a non-finite value at row 6"):
        GaussianProcess().fit(X, y)
    gp = fixed_gp(*smooth_data(10, 3))
    Xs = np.zeros((4, 3))
    Xs[2, 0] = -np.inf
    with pytest.raises(ValueError, match="Xs has a non-finite value at row 2, column 0"):
        gp.predict(Xs)
    with pytest.raises(ValueError, match="Xs has a non-finite value at row 2, column 0"):
        gp.predict_with_gradients(Xs)
    with pytest.raises(ValueError, match="X_new has a non-finite value at row 2, column 0"):
        gp.add_points(Xs, np.zeros(4))
    with pytest.raises(ValueError, match="mu has a non-finite value at row 1"):
        gp.predict_uncertain(np.array([0.0, np.nan, 0.0]), np.eye(3))


def test_wrong_shapes_and_lengths():
    X, y = smooth_data(10, 3)
    with pytest.raises(ValueError, match=r"X must be 2-D with shape \(N, D\), got shape \(10,\)"):
        GaussianProcess().fit(X[:, 0], y)
    with pytest.raises(ValueError, match=r"y must be 1-D with shape \(N,\), got shape \(10, 1\)"):
        GaussianProcess().fit(X, y[:, None])
    with pytest.raises(ValueError, match="y has 9 entries but X has 10 rows"):
        GaussianProcess().fit(X, y[:9])
    with pytest.raises(ValueError, match="X must have at least one row"):
        GaussianProcess().fit(X[:0], y[:0])
    with pytest.raises(ValueError, match="X must be a numeric array"):
        GaussianProcess().fit([["a", "b"]], [1.0])
    gp = fixed_gp(X, y)
    with pytest.raises(ValueError, match="Xs has 2 columns but the GP was trained with 3"):
        gp.predict(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="mu has 2 entries"):
        gp.predict_uncertain(np.zeros(2), np.eye(2))
    with pytest.raises(ValueError, match=r"S must have shape \(3, 3\)"):
        gp.predict_uncertain(np.zeros(3), np.eye(2))
    with pytest.raises(ValueError, match="at most one of return_std and return_cov"):
        gp.predict(X, return_std=True, return_cov=True)


def test_complex_input_is_refused_not_truncated_to_its_real_part():
    X, y = smooth_data(10, 3)
    with pytest.raises(ValueError, match="X must be real, got a complex array"):
        GaussianProcess().fit(X + 1e-3j, y)
    with pytest.raises(ValueError, match="y must be real"):
        GaussianProcess().fit(X, y.astype(complex))
    gp = fixed_gp(X, y)
    with pytest.raises(ValueError, match="Xs must be real"):
        gp.predict(X[:2] * (1 + 0j))


def test_bad_input_covariance():
    gp = fixed_gp(*smooth_data(10, 3))
    S = np.eye(3)
    S[0, 2] = 0.5
    with pytest.raises(ValueError, match=r"S is not symmetric: S\[0, 2\] != S\[2, 0\]"):
        gp.predict_uncertain(np.zeros(3), S)
    with pytest.raises(ValueError, match="S is not positive semi-definite"):
        gp.expected_mean_and_gradient(np.zeros(3), -np.eye(3))


def test_bad_hyperparameters_and_settings():
    gp = GaussianProcess(optimize=False)
    with pytest.raises(ValueError, match="lengthscales must be positive and finite, entry 1"):
        gp.set_hyperparameters([1.0, -2.0], 1.0, 0.1)
    with pytest.raises(ValueError, match="noise_std must be positive"):
        gp.set_hyperparameters([1.0], 1.0, 0.0)
    gp.set_hyperparameters([1.0, 2.0], 1.0, 0.1)
    with pytest.raises(ValueError, match="lengthscales has 2 entries but X has 3 columns"):
        gp.fit(*smooth_data(10, 3))
    warm = GaussianProcess(optimize=True)
    warm.set_hyperparameters([1.0, 2.0], 1.0, 0.1)
    with pytest.raises(ValueError, match="lengthscales has 2 entries but X has 3 columns"):
        warm.fit(*smooth_data(10, 3))
    with pytest.raises(ValueError, match="noise_std_bounds must satisfy 0 < low <= high"):
        GaussianProcess(noise_std_bounds=(0.0, 1.0))
    with pytest.raises(ValueError, match="n_restarts must be a non-negative integer"):
        GaussianProcess(n_restarts=-1)
    with pytest.raises(ValueError, match="log_theta must be a finite vector of length 5"):
        fixed_gp(*smooth_data(10, 3)).log_marginal_likelihood(np.zeros(4))


def test_not_fitted_errors():
    with pytest.raises(NotFittedError, match="not fitted"):
        GaussianProcess().predict(np.zeros((1, 2)))
    with pytest.raises(NotFittedError, match="set_hyperparameters first"):
        GaussianProcess(optimize=False).fit(*smooth_data(5, 2))
    with pytest.raises(NotFittedError, match="set_hyperparameters first"):
        GaussianProcess().set_data(*smooth_data(5, 2))
    assert issubclass(NotFittedError, RuntimeError)


def test_jitter_ladder_and_clear_cholesky_error():
    assert issubclass(CholeskyError, np.linalg.LinAlgError)
    assert JITTER_LADDER[1] == 1e-10 and JITTER_LADDER[-1] == 1e-4
    # rank-deficient PSD matrix: needs jitter, gets the smallest that works
    v = np.random.default_rng(0).normal(size=(6, 2))
    K = v @ v.T
    L, jitter = jittered_cholesky(K)
    assert jitter > 0 and np.all(np.isfinite(L))
    np.testing.assert_allclose(L @ L.T, K + jitter * np.eye(6), atol=1e-10)
    # clearly indefinite: every level fails -> CholeskyError, no NaN
    with pytest.raises(CholeskyError, match="not positive definite even with jitter"):
        jittered_cholesky(np.diag([1.0, -1.0, 1.0]), "test matrix")
    with pytest.raises(CholeskyError, match="non-finite"):
        jittered_cholesky(np.full((2, 2), np.nan))


@pytest.mark.filterwarnings("ignore::drake_phri.gp.HyperparameterBoundWarning")  # degenerate data
def test_duplicate_and_nearly_identical_points_give_finite_results():
    X, y = smooth_data(20, 3, seed=5)
    Xd = np.vstack([X, X[:5], X[:5] + 1e-12])  # exact duplicates and 1e-12-close points
    yd = np.concatenate([y, y[:5], y[:5]])
    Xs = np.random.default_rng(6).normal(size=(5, 3))
    for sn in (1e-3, 1e-8):  # the second needs the jitter ladder
        gp = fixed_gp(Xd, yd, sn=sn)
        m, s = gp.predict(Xs, return_std=True)
        out = gp.predict_with_gradients(Xs)
        mu_m, mu_v = gp.predict_uncertain(Xs[0], 0.1 * np.eye(3))
        for arr in (m, s, *out, [gp.log_marginal_likelihood_, mu_m, mu_v]):
            assert np.all(np.isfinite(arr))
    assert gp.jitter_ > 0
    fitted = GaussianProcess(n_restarts=1, seed=0).fit(Xd, yd)
    assert np.isfinite(fitted.log_marginal_likelihood_)
    assert np.all(np.isfinite(fitted.predict(Xs)))


@pytest.mark.filterwarnings("ignore::drake_phri.gp.HyperparameterBoundWarning")  # degenerate data
def test_constant_targets_and_single_point_fit():
    X, _ = smooth_data(15, 2, seed=7)
    for c in (0.0, 2.5):
        gp = GaussianProcess(n_restarts=1, seed=0).fit(X, np.full(15, c))
        m, s = gp.predict(X[:3], return_std=True)
        assert np.all(np.isfinite(m)) and np.all(np.isfinite(s))
        np.testing.assert_allclose(m, c, atol=1e-2 + 1e-2 * abs(c))
    gp = GaussianProcess(n_restarts=2, seed=0).fit(X[:1], np.array([0.4]))
    m, s = gp.predict(X[:1], return_std=True)
    assert np.isfinite(gp.log_marginal_likelihood_) and np.isfinite(m[0]) and np.isfinite(s[0])
    assert np.all(np.isfinite(gp.predict_with_gradients(X[:2])[3]))


def test_noiseless_training_point_has_zero_std_gradient_not_nan():
    X, y = smooth_data(5, 2, seed=8)
    gp = fixed_gp(X, y, ell=np.array([1.0, 1.0]), sn=1e-6)
    _, std, dmean, dstd = gp.predict_with_gradients(X)
    assert np.all(np.isfinite(dstd)) and np.all(np.isfinite(dmean))
    assert np.all(std < 1e-4)
