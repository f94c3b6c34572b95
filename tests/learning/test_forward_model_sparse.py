"""The forward model's switch to sparse GPs above `sparse_above` transitions: below it the
exact fit and predictions of the code before the switch, bit for bit; above it sparse GPs
that save their M x M posterior and load without their data; on collected transitions the
cold-start white-noise collapse of the exact fit, which the sparse fit does not share."""

from dataclasses import asdict, replace

import numpy as np
import pytest
from _learning_toys import toy_data

from drake_phri.gp import GaussianProcess, SparseGaussianProcess
from drake_phri.learning import artifacts
from drake_phri.learning.artifacts import ArtifactError
from drake_phri.learning.data import Transitions
from drake_phri.learning.forward_model import KIND, ForwardModel, ForwardModelConfig
from drake_phri.learning.vectors import MODELLED

# Recorded from the exact path of commit 536fc3b (before the sparse switch), 1 BLAS thread:
# ForwardModel(ForwardModelConfig(max_iter=50), seed=3) fitted on toy_data(350, 1), then
# warm-started on toy_data(420, 2) with identification=200 (300 of the 420 rows fit the
# hyperparameters); the log hyperparameters of the 6 GPs and predict_batch at
# toy_data(6, 9)[:3]: the mean and the covariance's diagonal.
HEAD_LOG_THETA = np.array([
    1.1197360162627672, -2.995732273553991, -2.8308289010723957, 2.0462990501831904,
    -0.5652844117458072, 1.8613130756784095, 1.4930617158935942, -1.0948847459651374,
    4.604204451921548, -0.9593615064631741, -0.02707806523539268, -3.3723973977416497,
    1.7136068804367786, 0.7387162693320507, 3.0168639881192933, -0.5994187357086483,
    2.3812865014931313, -0.6948478163093268, 0.3297164025842671, -0.613169235292484,
    4.077693969688903, 0.6274464413460995, -0.4910515504092457, -0.2023827369878225,
    4.605170185988092, 2.7489568585335333, 3.1056215160225213, 1.5878864464693878,
    2.266034325423853, 2.5510711867654967, 3.2818253013158825, 2.0580054878498797,
    4.295293957630039, 2.3201811139490833, 0.37850912439934936, -0.1675467924639755,
    4.605170185988092, 4.605170185988092, 1.3180391251240733, 4.605170185988092,
    -1.0042412991949168, 0.8896689625940933, 3.572619964506507, 4.605170185988092,
    4.605170185988092, 3.577076202060014, 0.7600199966914106, -2.75238783242569,
    4.605170185988092, 4.605170185988092, 1.4486392363743468, 4.605170185988092,
    -0.6637698779246922, -1.054068542674224, 3.4840858121393925, 4.605170185988092,
    4.605170185988092, 2.5421699633623107, 0.5193008099067208, -3.5598022038434753,
    4.605170185988092, 1.7342204648940682, -0.5364155187058357, 4.605170185988092,
    4.5665284589456006, 2.088337784654694, 0.6637028416815338, 4.605170185988092,
    4.605170185988092, 0.5717660392967918, 0.38436546503669256, -2.0793975116547743
])
HEAD_MEAN = np.array([
    0.6138890602011201, 0.910748093332673, 0.05186410700413004, -0.2801309477151214,
    0.36796873387291235, -0.04688819486185413, 2.169890762865472, 0.6304628759190569,
    0.9349211317796007, 0.08027924269885665, -0.30215591556555144, 0.34594376602248234,
    -0.12122478219984281, 2.2563877493520668, 0.6547098107010483, 0.9542597448659883,
    0.12150362948238122, -0.34716419468635296, 0.3009354869016808, -0.23888454571171427,
    2.3699193910171568
])
HEAD_VAR = np.array([
    9.691534936546332e-09, 1.0815930677158099e-08, 1.2166801260644257e-08,
    9.906783474508214e-06, 9.906783474508214e-06, 0.00010593018864048234,
    0.00019046971967643156, 9.695687428832068e-09, 1.0388039723534226e-08,
    1.2125783581262168e-08, 1.0328946656664789e-05, 1.0328946656664789e-05,
    9.783665156932581e-05, 0.0001827519685852082, 9.695788737569298e-09,
    1.2260194794842553e-08, 1.2270636825992021e-08, 1.0709746863116437e-05,
    1.0709746863116437e-05, 0.00017906559253331702, 0.00020387322725298236
])


def _rows(data: Transitions, rows) -> Transitions:
    return Transitions(data.states[rows], data.actions[rows], data.next_states[rows],
                       data.episode[rows])


def test_below_the_threshold_the_fit_and_predictions_are_those_before_the_switch():
    config = ForwardModelConfig(max_iter=50)
    assert config.sparse_above >= 420
    fm = ForwardModel(config, seed=3)
    fm.fit(toy_data(350, seed=1))
    fm.fit(toy_data(420, seed=2), identification=200)
    assert not fm.sparse and all(type(gp) is GaussianProcess for gp in fm.gps)
    test = toy_data(6, seed=9)
    mean, cov = fm.predict_batch(test.states[:3], test.actions[:3])
    np.testing.assert_array_equal(np.ravel([gp.log_theta_ for gp in fm.gps]), HEAD_LOG_THETA)
    np.testing.assert_array_equal(mean.ravel(), HEAD_MEAN)
    np.testing.assert_array_equal(np.diagonal(cov, axis1=1, axis2=2).ravel(), HEAD_VAR)


SPARSE = ForwardModelConfig(n_restarts=0, max_iter=50, sparse_above=400, inducing_points=128)


@pytest.fixture(scope="module")
def sparse_model():
    return ForwardModel(SPARSE).fit(toy_data(500, seed=0))


def test_above_the_threshold_the_gps_are_sparse_and_predict_like_the_exact_ones(sparse_model):
    fm = sparse_model
    assert fm.sparse and all(isinstance(gp, SparseGaussianProcess) for gp in fm.gps)
    assert all(gp.inducing_inputs_.shape == (128, 10) for gp in fm.gps)
    exact = ForwardModel(replace(SPARSE, sparse_above=500)).fit(toy_data(500, seed=0))
    assert not exact.sparse  # N > sparse_above switches; N == sparse_above does not
    test = toy_data(300, seed=9)
    dY = test.next_states[:, MODELLED] - test.states[:, MODELLED]
    smse = {}
    for name, model in (("exact", exact), ("sparse", fm)):
        mean, var = model.predict_change(test.states, test.actions)
        smse[name] = np.mean((dY - mean) ** 2, axis=0) / np.var(dY, axis=0)
        inside = np.mean(np.abs(dY - mean) <= 2.0 * np.sqrt(var), axis=0)
        assert name == "exact" or np.all(inside > 0.85), (name, inside)
    # the pitch and the ball's position as well as the exact GPs; d_dot (the toy's end stops
    # make it discontinuous) and tau not far off
    assert np.all(smse["sparse"][[2, 3]] < 1.25 * smse["exact"][[2, 3]] + 0.01), smse
    assert np.all(smse["sparse"] < 0.5), smse


def test_a_sparse_model_loads_its_posterior_without_refactorising(sparse_model, tmp_path,
                                                                 monkeypatch):
    fm = sparse_model
    fm.save(tmp_path / "fm.npz")
    arrays, meta = artifacts.load_npz(tmp_path / "fm.npz", KIND)
    assert meta["posterior"] == "sparse"
    n = len(fm.X_raw)
    assert not any(a.ndim == 2 and a.shape[0] == n and a.shape[1] == n for a in arrays.values())
    assert arrays["precision_0"].shape == (128, 128)

    def refuse(*_, **__):
        raise AssertionError("loading a sparse model factorised something")

    import drake_phri.gp.sparse_bound as bound

    monkeypatch.setattr(bound.VariationalBound, "evaluate", refuse)
    monkeypatch.setattr(GaussianProcess, "_factorize", refuse)
    back = ForwardModel.load(tmp_path / "fm.npz", fm.config.control_period)
    assert back.sparse
    test = toy_data(20, seed=4)
    for a, b in zip(fm.predict_batch(test.states, test.actions),
                    back.predict_batch(test.states, test.actions), strict=True):
        np.testing.assert_array_equal(a, b)


def test_files_from_before_the_switch_load_and_inconsistent_ones_fail(tmp_path):
    old_config = ForwardModelConfig(n_restarts=0, max_iter=20)
    fm = ForwardModel(old_config).fit(toy_data(150, seed=3))
    config = asdict(old_config)
    del config["sparse_above"], config["inducing_points"]  # the settings before the switch
    artifacts.save_npz(tmp_path / "old.npz", KIND, fm.to_arrays(), {"config": config, "seed": 0})
    back = ForwardModel.load(tmp_path / "old.npz")
    assert not back.sparse and back.config.sparse_above == ForwardModelConfig().sparse_above
    test = toy_data(5, seed=4)
    np.testing.assert_array_equal(back.predict_batch(test.states, test.actions)[0],
                                  fm.predict_batch(test.states, test.actions)[0])
    meta = {"config": asdict(old_config), "seed": 0, "posterior": "sparse"}
    artifacts.save_npz(tmp_path / "bad.npz", KIND, fm.to_arrays(), meta)
    with pytest.raises(ArtifactError, match=r"bad.npz: bad forward model content \(posterior "
                                            r"'sparse' with arrays \['X'"):
        ForwardModel.load(tmp_path / "bad.npz")


def test_a_warm_start_passes_between_fits_of_one_kind_only():
    data = toy_data(520, seed=6)
    fm = ForwardModel(replace(SPARSE, max_iter=10)).fit(_rows(data, slice(0, 300)))
    exact = [gp.log_theta_ for gp in fm.gps]
    fm.fit(_rows(data, slice(0, 450)))  # the switch: a cold start, not the exact fit's
    for gp, old in zip(fm.gps, exact, strict=True):
        assert not np.allclose(gp.optimizer_runs_[0]["initial_log_theta"], old)
    first = [gp.log_theta_ for gp in fm.gps]
    fm.fit(data)  # sparse to sparse: warm
    for gp, old in zip(fm.gps, first, strict=True):
        np.testing.assert_allclose(gp.optimizer_runs_[0]["initial_log_theta"], old, rtol=1e-12)


def test_bad_switch_settings_are_refused():
    with pytest.raises(ValueError, match="forward_model.inducing_points must be an integer"):
        ForwardModel(ForwardModelConfig(inducing_points=0))
    with pytest.raises(ValueError, match="forward_model.sparse_above must be an integer"):
        ForwardModel(ForwardModelConfig(sparse_above=2.5))
    from drake_phri.learning.config import config_from_dict

    with pytest.raises(ValueError, match="key 'forward_model.inducing_points': must be >= 1"):
        config_from_dict({"forward_model": {"inducing_points": 0}})
    config = config_from_dict({"forward_model": {"sparse_above": 10}})
    assert config.forward_model.sparse_above == 10


def _collected(runs: range) -> Transitions:
    """Exploration runs of 150 periods on the simulated station, drawn as the benches'
    (bench/_sim_data.py) and Algorithm 1's first collection draw theirs."""
    pytest.importorskip("pydrake")
    from pathlib import Path

    from drake_phri.experiments.collection import SimulatedStation
    from drake_phri.learning.algorithm import iteration_seed
    from drake_phri.learning.policy import ExplorationPolicy
    from drake_phri.station.scenario import load_scenario

    root = Path(__file__).resolve().parents[2]
    station = SimulatedStation(load_scenario(root / "diagrams" / "sim_equal_partner.yaml"))
    return Transitions.concatenate([
        station.collect(ExplorationPolicy(seed=iteration_seed(0, k, "exploration")), 150,
                        seed=iteration_seed(0, k, "collect"), episode=k) for k in runs])


def test_on_collected_transitions_the_sparse_fit_does_not_collapse_to_white_noise():
    """1000 collected transitions, a cold start: the exact fit's hyperparameters, learned on
    300 random rows, take the ball's d_dot (and d, whose residual is T times d_dot's) for
    white noise, every lengthscale at its lower bound; the sparse fit on the same data finds
    their structure, and predicts the 200 held-out transitions far better."""
    data = _collected(range(8))
    train, held = _rows(data, slice(0, 1000)), _rows(data, slice(1000, None))
    dY = held.next_states[:, MODELLED] - held.states[:, MODELLED]
    exact = ForwardModel().fit(train)
    sparse = ForwardModel(ForwardModelConfig(sparse_above=500)).fit(train)
    assert not exact.sparse and sparse.sparse
    low = ForwardModelConfig().lengthscale_bounds[0]
    smse = {}
    for name, fm in (("exact", exact), ("sparse", sparse)):
        mean, var = fm.predict_change(held.states, held.actions)
        smse[name] = np.mean((dY - mean) ** 2, axis=0) / np.var(dY, axis=0)
        smse[name + " coverage"] = np.mean(np.abs(dY - mean) <= 2 * np.sqrt(var), axis=0)
    for j in (3, 4):  # d, d_dot
        collapsed, fitted = exact.gps[j], sparse.gps[j]
        assert np.all(collapsed.lengthscales_ < 3 * low), collapsed.lengthscales_
        assert fitted.lengthscales_.min() > 10 * low, fitted.lengthscales_
        # the white-noise fit's noise is its sn^2 plus its latent variance at lengthscale 0
        white = np.hypot(collapsed.noise_std_, collapsed.signal_std_)
        assert fitted.noise_std_ < 0.75 * white, (fitted.noise_std_, white)
    # d's change is mostly T d_dot, the physics mean's: the collapse shows in d_dot's
    assert smse["exact"][4] > 0.5 and smse["sparse"][4] < 0.5 * smse["exact"][4], smse
    assert np.all(smse["sparse"] < 0.6), smse
    assert np.all((smse["sparse coverage"] >= 0.9) & (smse["sparse coverage"] <= 0.99)), smse
