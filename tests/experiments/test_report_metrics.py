"""The reproduce run's metric functions, claim verdicts, report and figures on hand-made data.

Forward-model metrics are checked against closed-form values and scipy / Monte Carlo;
the claim verdicts and the report on synthetic metrics in which a claim does and does
not hold (the verdict must follow the numbers).
"""

import dataclasses
import json
import math

import numpy as np
import pytest
from matplotlib.image import imread
from scipy import stats

from drake_phri.experiments import claims as cl
from drake_phri.experiments import figures
from drake_phri.experiments import report as rep
from drake_phri.experiments import report_metrics as rm
from drake_phri.experiments.forward_model_eval import (
    GAUSSIAN_COVERAGE,
    calibration,
    evaluate_forward_model,
    nlpd,
    prediction_metrics,
    smse,
)
from drake_phri.experiments.paper_experiments import force_statistics, tau_action_share
from drake_phri.experiments.reproduce_config import SCALES, goal_step_of
from drake_phri.experiments.trials import make_step_trials, trial_metrics
from drake_phri.learning.costs import PAPER_WEIGHTS, QuadraticCost
from drake_phri.learning.data import Transitions
from drake_phri.learning.forward_model import ForwardModel, ForwardModelConfig
from drake_phri.learning.vectors import MODELLED
from drake_phri.station.scenario import Scenario


# ---------------------------------------------------------------------- SMSE, NLPD, calibration
def test_smse_known_values():
    y = np.array([1.0, 2.0, 3.0, 4.0])  # var = 1.25
    assert smse(y, y) == 0.0
    assert smse(y, np.full(4, 2.5)) == pytest.approx(1.0)  # predicting the mean
    assert smse(y, y + 1.0) == pytest.approx(1.0 / 1.25)
    assert smse(y, y - np.array([0.5, -0.5, 0.5, -0.5])) == pytest.approx(0.25 / 1.25)
    assert math.isnan(smse(np.ones(3), np.zeros(3)))  # constant truth: undefined


def test_nlpd_known_values_and_scipy():
    assert nlpd([0.0], [0.0], [1.0]) == pytest.approx(0.5 * math.log(2 * math.pi))
    # one point two sigma away with sigma 0.5: 0.5 log(2 pi 0.25) + 2
    assert nlpd([1.0], [0.0], [0.5]) == pytest.approx(0.5 * math.log(2 * math.pi * 0.25) + 2.0)
    rng = np.random.default_rng(0)
    y, m, s = rng.normal(size=50), rng.normal(size=50), rng.uniform(0.1, 2.0, 50)
    assert nlpd(y, m, s) == pytest.approx(-np.mean(stats.norm.logpdf(y, m, s)), rel=1e-12)


def test_nlpd_of_a_calibrated_gaussian_is_its_entropy():
    rng = np.random.default_rng(1)
    sigma = 0.3
    y = rng.normal(0.0, sigma, 200_000)
    expected = 0.5 * math.log(2 * math.pi * sigma**2) + 0.5  # differential entropy
    assert nlpd(y, np.zeros_like(y), np.full_like(y, sigma)) == pytest.approx(expected, abs=5e-3)
    # an overconfident model (half the std) is penalised
    assert nlpd(y, np.zeros_like(y), np.full_like(y, sigma / 2)) > expected + 0.5


def test_calibration_hand_made():
    errors = np.array([0.5, -0.9, 1.0, 1.5, -2.5])  # std 1: |e| <= 1 for 3, <= 2 for 4
    y = errors + 3.0
    mean, std = np.full(5, 3.0), np.ones(5)
    assert calibration(y, mean, std, 1.0) == pytest.approx(3 / 5)
    assert calibration(y, mean, std, 2.0) == pytest.approx(4 / 5)
    assert calibration(y, mean, 2 * std, 1.0) == pytest.approx(4 / 5)  # wider bands cover more


def test_calibration_monte_carlo_matches_gaussian_coverage():
    rng = np.random.default_rng(2)
    y = rng.normal(size=100_000)
    z, one = np.zeros_like(y), np.ones_like(y)
    assert calibration(y, z, one, 1) == pytest.approx(GAUSSIAN_COVERAGE[1], abs=0.005)
    assert calibration(y, z, one, 2) == pytest.approx(GAUSSIAN_COVERAGE[2], abs=0.005)
    # overconfident by 2x: within "1 sigma" is P(|e| <= 0.5) = erf(0.5 / sqrt 2)
    assert calibration(y, z, one / 2, 1) == pytest.approx(math.erf(0.5 / math.sqrt(2)), abs=0.005)


@pytest.mark.parametrize(
    "args, word",
    [
        (([1.0, 2.0], [1.0]), "'mean'"),
        (([1.0, np.nan], [1.0, 2.0]), "'y'"),
        (([1.0, 2.0], [1.0, 2.0], [1.0, 0.0]), "'std'"),
        (([1.0, 2.0], [1.0, 2.0], [1.0]), "'std'"),
    ],
)
def test_metric_input_errors_name_the_array(args, word):
    fn = nlpd if len(args) == 3 else smse
    with pytest.raises(ValueError, match=word):
        fn(*args)


def test_prediction_metrics_per_column():
    truth = np.array([[0.0, 1.0], [1.0, 3.0], [2.0, 5.0]])
    out = prediction_metrics(truth, truth, np.ones_like(truth), ["a", "b"])
    assert set(out) == {"a", "b"}
    assert out["a"]["smse"] == 0.0 and out["b"]["within_1_sigma"] == 1.0
    with pytest.raises(ValueError, match="names"):
        prediction_metrics(truth, truth, np.ones_like(truth), ["a"])


def _linear_transitions(n: int, seed: int) -> Transitions:
    """s' = s + 0.25 [a_x, a_z, a_th, ., 0.5 th, 2 th, 0.1 z] + small noise."""
    rng = np.random.default_rng(seed)
    s = np.column_stack([rng.uniform(0.6, 0.9, n), rng.uniform(0.8, 1.0, n),
                         rng.uniform(-0.1, 0.1, n), np.zeros(n), rng.uniform(0.2, 0.8, n),
                         rng.uniform(-0.3, 0.3, n), rng.uniform(6, 8, n)])
    s[:, 3] = s[:, 4] - 0.5
    a = rng.uniform(-1, 1, (n, 3)) * [0.1, 0.1, 0.2]
    s1 = s.copy()
    s1[:, 0] += 0.25 * a[:, 0]
    s1[:, 1] += 0.25 * a[:, 1]
    s1[:, 2] += 0.25 * a[:, 2]
    s1[:, 4] += 0.5 * s[:, 2]
    s1[:, 5] += 2.0 * s[:, 2]
    s1[:, 6] += 0.1 * a[:, 1] * 10
    s1 += rng.normal(0, 1e-3, s1.shape)
    s1[:, 3] = s1[:, 4] - 0.5
    return Transitions(s, a, s1)


def test_evaluate_forward_model_on_a_learnable_system():
    train, test = _linear_transitions(80, 0), _linear_transitions(40, 1)
    # a generic linear map, not the plank's physics: the plain GPs (physics_mean false)
    cfg = ForwardModelConfig(n_restarts=0, max_iter=80, physics_mean=False)
    fm = ForwardModel(cfg, seed=0).fit(train)
    ev = evaluate_forward_model(fm, test)
    idx = np.array(MODELLED)
    np.testing.assert_allclose(ev.truth, test.next_states[:, idx] - test.states[:, idx])
    assert ev.names == ("x", "z", "theta", "d", "d_dot", "tau")
    assert ev.mean.shape == ev.std.shape == (40, 6)
    for name in ev.names:  # a linear map with 1e-3 noise: near-perfect and not overconfident
        assert ev.metrics[name]["smse"] < 0.05, (name, ev.metrics[name])
        assert ev.metrics[name]["within_2_sigma"] >= 0.85, (name, ev.metrics[name])
    # a model trained on unrelated data is worse on the same held-out set
    shuffled = Transitions(train.states, train.actions[::-1], train.next_states)
    bad = evaluate_forward_model(
        ForwardModel(cfg, seed=0).fit(shuffled), test
    )
    assert bad.metrics["x"]["smse"] > 10 * ev.metrics["x"]["smse"]


# ---------------------------------------------------------------------- reproduce helpers
def test_force_statistics_hand_made():
    t = np.arange(9) * 0.25
    sig = np.array([[1, 1, 1, 3, 3, 3, 5, 5, 5], [3, 3, 3, 5, 5, 5, 7, 7, 7]], dtype=float)
    st = force_statistics(t, sig)
    assert st["mean"] == pytest.approx(4.0)
    assert (st["start"], st["middle"], st["end"]) == pytest.approx((2.0, 4.0, 6.0))
    assert st["std"] == pytest.approx(math.sqrt(2.0))  # two trials 2 apart, ddof = 1
    assert st["trial_means"]["values"] == pytest.approx([3.0, 5.0])
    assert st["pooled_std"] == pytest.approx(np.std(sig))
    np.testing.assert_allclose(st["mean_over_time"], sig.mean(axis=0))
    with pytest.raises(ValueError, match="signals"):
        force_statistics(t, sig[:, :5])


def _tau_transitions(rng, n, action_gain):
    """Transitions whose tau changes by action_gain * |theta_dot| (+ a state term and noise)."""
    s = rng.normal(size=(n, 7))
    a = rng.uniform(-0.2, 0.2, size=(n, 3))
    s1 = s.copy()
    s1[:, 6] = s[:, 6] + 0.3 * s[:, 5] + action_gain * np.abs(a[:, 2]) + 0.05 * rng.normal(size=n)
    return Transitions(s, a, s1)


def test_tau_action_share_sees_an_action_driven_force_and_no_more(tmp_path):
    rng = np.random.default_rng(0)
    for gain, name in ((10.0, "driven"), (0.0, "free")):
        files = []
        for k in range(2):  # two collections, pooled
            f = tmp_path / f"{name}_{k}.npz"
            _tau_transitions(rng, 200, gain).save(f)
            files.append(f)
        share = tau_action_share(files)
        assert share["n"] == 400
        if gain:
            # |theta_dot| ~ U(0, 0.2): 10 |theta_dot| has variance 1/3, the d_dot term 0.09,
            # the noise 0.0025: the state terms explain ~21 %, with the action ~99 %.
            assert share["r2_state"] == pytest.approx(0.09 / (0.09 + 1 / 3 + 0.0025), abs=0.06)
            assert share["r2_with_action"] > 0.98
        else:  # the state terms explain it all; the action adds only chance
            assert share["r2_state"] > 0.95
            assert share["r2_with_action"] - share["r2_state"] < 0.01
        assert share["mean_abs_action"] == pytest.approx([0.1, 0.1, 0.1], abs=0.02)


def test_goal_step_and_trials():
    sc = Scenario()
    sc.goal_steps = [[0.0, 0.3], [10.0, 0.7]]
    assert goal_step_of(sc) == (0.3, 0.7)
    sc.goal_steps = [[0.0, 0.6]]
    sc.ball.initial_d = 0.2
    assert goal_step_of(sc) == (0.2, 0.6)
    sc.ball.initial_d = 0.6
    with pytest.raises(ValueError, match="goal_steps"):
        goal_step_of(sc)
    a, b = make_step_trials(4, 0.3, 0.7, seed=5), make_step_trials(4, 0.3, 0.7, seed=5)
    assert a == b  # seeded
    assert len({t.human_seed for t in a}) == 4 and all(t.goal == 0.7 for t in a)
    assert make_step_trials(4, 0.3, 0.7, seed=6)[0].human_seed != a[0].human_seed


def test_trial_metrics_on_a_hand_made_log():
    t = np.arange(12) * 0.25
    d = np.array([0.3, 0.3, 0.3, 0.3, 0.5, 0.7, 0.8, 0.75, 0.7, 0.7, 0.7, 0.7])
    s = np.zeros((12, 7))
    s[:, 4], s[:, 3] = d, d - 0.7
    status = np.zeros((12, 1))
    status[7:] = 4  # FORCE_STOP from t = 1.75 s
    log = {"t": t, "s": s, "true_ball_state": np.column_stack([d, 0 * d]),
           "safety_status": status}
    trial = make_step_trials(1, 0.3, 0.7, 0)[0]
    cost = QuadraticCost(PAPER_WEIGHTS)
    m = trial_metrics(log, trial, 0.75, cost)
    assert m.overshoot == pytest.approx(25.0)  # 0.1 beyond a 0.4 step
    assert m.settling_time == pytest.approx(2.0 - 0.75)  # inside 0.7 +- 0.02 from t = 2
    assert m.safety_stop_time == pytest.approx(1.75)
    assert m.force_stop is True and m.periods_after_step == 9  # t = 0.75 .. 2.75
    assert m.cost_per_period == pytest.approx(m.step.trial_return / 9)
    status[:] = 1  # CLAMPED is not a stop
    m = trial_metrics(log, trial, 0.75, cost)
    assert math.isnan(m.safety_stop_time) and m.force_stop is False
    # the ball drifted to 0.5 before the step: overshoot still of the nominal 0.4 step
    d[:4] = 0.5
    log["true_ball_state"] = np.column_stack([d, 0 * d])
    m = trial_metrics(log, trial, 0.75, cost)
    assert m.overshoot == pytest.approx(25.0)
    assert m.step.overshoot == pytest.approx(50.0)  # measured start: 0.1 of 0.2
    assert m.reached_goal is True
    # a ball that never gets within 5 % of the step of the goal has no overshoot
    d[:] = np.linspace(0.3, 0.67, 12)
    log["true_ball_state"] = np.column_stack([d, 0 * d])
    m = trial_metrics(log, trial, 0.75, cost)
    assert m.reached_goal is False and math.isnan(m.overshoot)
    assert math.isnan(m.settling_time)
    # without the true ball state (a hardware log) d is the measured one in s: the first d
    del log["true_ball_state"]
    m = trial_metrics(log, trial, 0.75, cost)
    assert m.reached_goal is True and m.overshoot == pytest.approx(25.0)


def test_scales_grow():
    s, d, p = SCALES["smoke"], SCALES["demo"], SCALES["paper"]
    assert p.samples_per_iteration == 150 and d.samples_per_iteration == 160
    # demo and paper use each config's own E and H (the default's 0, the preset's 30 x 10)
    assert d.episodes is p.episodes is d.horizon is p.horizon is None
    for key in ("iterations", "force_trials"):
        assert getattr(s, key) <= getattr(d, key) <= getattr(p, key)
    assert s.samples_per_iteration < d.samples_per_iteration
    assert d.force_trials == 10


# ---------------------------------------------------------------------- summaries and claims
def test_summary_and_compare():
    s = cl.summary([1.0, 2.0, np.nan, 3.0])
    assert s["mean"] == 2.0 and s["std"] == pytest.approx(1.0) and s["n"] == 3
    assert s["n_missing"] == 1 and s["values"][2] is None
    assert cl.summary([np.nan])["mean"] is None
    lo, hi = cl.summary([1.0, 1.2, 0.8]), cl.summary([5.0, 5.2, 4.8])
    assert cl.compare_lower(lo, hi)["lower"] is True
    assert cl.compare_lower(hi, lo)["lower"] is False
    close = cl.summary([1.1, 1.3, 0.9])  # 0.1 lower, SE about 0.16: not clearly lower
    assert cl.compare_lower(lo, close)["lower"] is False
    # deterministic runs (SE 0): a real difference counts, rounding noise does not
    same = cl.summary([2.0, 2.0])
    assert cl.compare_lower(cl.summary([1.9, 1.9]), same)["lower"] is True
    assert cl.compare_lower(cl.summary([2.0 - 1e-14] * 2), same)["lower"] is False


def test_std_lower_uses_the_standard_error_of_a_std():
    # n = 10: SE of a std ~ std / sqrt(18); 0.5 vs 1.0 -> diff 0.5 > SE 0.26
    assert cl.std_lower(0.5, 10, 1.0, 10)["lower"] is True
    assert cl.std_lower(0.9, 10, 1.0, 10)["lower"] is False  # within the noise
    assert cl.std_lower(0.5, 1, 1.0, 1)["lower"] is False  # one trial: no std to compare
    assert cl.std_lower(1e-15, 10, 2e-15, 10)["lower"] is False  # rounding noise
    se = cl.std_lower(0.5, 10, 1.0, 10)["se"]
    assert se == pytest.approx(math.sqrt(0.25 / 18 + 1.0 / 18))


def _step(overshoots):
    return {k: cl.summary(overshoots if k == "overshoot" else [1.0] * len(overshoots))
            for k in rep.STEP_METRICS}


def test_overshoot_claim_follows_the_numbers():
    good = {"initial_q": _step([30, 35, 25]), "trained_q": _step([5, 6, 4])}
    assert cl.overshoot_claim(good)["verdict"] == cl.REPRODUCED
    worse = {"initial_q": _step([5, 6, 4]), "trained_q": _step([30, 35, 25])}
    c = cl.overshoot_claim(worse)
    assert c["verdict"] == cl.NOT_REPRODUCED and "MORE" in c["why"]
    noisy = {"initial_q": _step([10, 30, 20]), "trained_q": _step([25, 5, 15])}
    c = cl.overshoot_claim(noisy)
    assert c["verdict"] == cl.NOT_REPRODUCED and "within" in c["why"]
    stopped = {"initial_q": {**_step([30, 35, 25]),
                             "safety_stops": {"count": 2, "trials": 3, "first_times": []}},
               "trained_q": _step([5, 6, 4])}
    c = cl.overshoot_claim(stopped)
    assert c["verdict"] == cl.REPRODUCED and "initial_q: 2 of 3" in c["why"]
    missing = {"initial_q": _step([np.nan]), "trained_q": _step([5.0])}
    assert cl.overshoot_claim(missing)["verdict"] == cl.NOT_MEASURABLE
    # 0 % because the trained Q never got there is no improvement
    unreached = {"initial_q": _step([30, 35, 25]), "trained_q": _step([np.nan, np.nan, 0.0])}
    c = cl.overshoot_claim(unreached)
    assert c["verdict"] == cl.NOT_MEASURABLE and "trained_q in 1 of 3" in c["why"]
    assert cl.overshoot_claim({})["verdict"] == cl.NOT_MEASURABLE
    # both at the end stop: apart by more than their (numerically zero) SE, but by far
    # less than the resolution (the paper preset's demo report: 65 % vs 65 %)
    at_stop = {"initial_q": _step([65.0000020, 65.0000030, 65.0000025]),
               "trained_q": _step([65.0000005, 65.0000010, 65.0000008])}
    c = cl.overshoot_claim(at_stop)
    assert cl.compare_lower(at_stop["trained_q"]["overshoot"],
                            at_stop["initial_q"]["overshoot"])["lower"]  # one SE alone
    assert c["verdict"] == cl.NOT_REPRODUCED and "within" in c["why"]


def _variant(trial_means, std):
    s = cl.summary(trial_means)
    return {"mean": s["mean"], "std": std, "trial_means": s, "start": 0.0, "middle": 0.0,
            "end": 0.0, "weights": [1.0, 0.2, 0.0], "human_force": cl.summary([1.0])}


@pytest.mark.parametrize(
    "with_means, with_std, verdict",
    [
        ([5.0, 5.1, 4.9], 0.1, cl.REPRODUCED),
        ([5.0, 5.1, 4.9], 0.5, cl.PARTLY),  # lower mean, larger spread
        ([7.0, 7.1, 6.9], 0.1, cl.PARTLY),  # same mean, smaller spread
        ([7.5, 7.6, 7.4], 0.5, cl.NOT_REPRODUCED),
    ],
)
def test_force_claim_follows_the_numbers(with_means, with_std, verdict):
    variants = {"without_force_term": _variant([7.0, 7.1, 6.9], 0.3),
                "with_force_term": _variant(with_means, with_std)}
    assert cl.force_claim(variants)["verdict"] == verdict


def synthetic_metrics(trained_overshoot, with_force_means, with_force_std=0.1
                      ) -> rm.ReportMetrics:
    """Complete metrics (every required key, built from a metrics.json-like dict) with
    chosen claim outcomes."""
    names = ["x", "z", "theta", "d", "d_dot", "tau"]
    dims = {n: {"smse": 0.1, "nlpd": -1.0, "within_1_sigma": 0.7, "within_2_sigma": 0.95}
            for n in names}
    m = {
        "run": {"scale": "smoke", "sizes": {"iterations": 2}, "seeds": {"training": 0},
                "scenario": "diagrams/sim_equal_partner.yaml", "wall_time_s": 1.0},
        "forward_model": {"dims": dims, "mean": dims["x"], "n_points": 20,
                          "held_out_seed": 123},
        "ard": {"outputs": names, "inputs": names, "inverse_lengthscales": np.eye(6) + 0.1,
                "most_relevant": {n: n for n in names}},
        "human_behaviour": {"state": np.zeros(7), "x_dot": [-0.1, 0, 0.1], "z_dot": [-0.1, 0, 0.1],
                            "tau": np.ones((3, 3)), "push_pull_range": 0.5,
                            "lift_lower_range": 0.1, "horizontal_dominates": True},
        "step_response": {"goal_from": 0.3, "goal_to": 0.7, "step_time": 1.0, "trials": 3,
                          "seeds": [{"index": i, "human_seed": i, "vision_seed": i}
                                    for i in range(3)],
                          "policies": {"initial_q": _step([30, 35, 25]),
                                       "trained_q": _step(trained_overshoot),
                                       "preset_initial_q": _step([30, 35, 25]),
                                       "preset_trained_q": _step([28, 36, 26]),
                                       "pd": _step([5, 5, 5]), "passive": _step([0, 0, 0])}},
        "interaction_force": {"trials": 3, "seeds": [], "signal": "tau",
                              "variants": {"without_force_term": _variant([7.0, 7.1, 6.9], 0.3),
                                           "with_force_term": _variant(with_force_means,
                                                                              with_force_std)}},
        "learning_curve": {"runs": {"without_force_term": {"data_seconds": [0, 10],
                                                           "task_cost": [0.3, 0.1]}}},
    }
    policies, variants = m["step_response"]["policies"], m["interaction_force"]["variants"]
    m["claims"] = dataclasses.asdict(cl.evaluate_claims(policies, variants))
    m["config_comparison"] = dataclasses.asdict(cl.compare_configs(policies))
    return rm.ReportMetrics.from_json(m)


def test_report_reports_a_claim_that_does_not_reproduce():
    ok = rep.render_report(synthetic_metrics([5, 6, 4], [5.0, 5.1, 4.9]))
    bad = rep.render_report(synthetic_metrics([40, 45, 50], [7.5, 7.6, 7.4], 0.5))
    assert ok.count(f"**{cl.REPRODUCED}**") == 4  # table + section line, both claims
    # the paper preset's trained Q overshoots as much as its initialised-only Q
    assert ok.count(f"**{cl.NOT_REPRODUCED}**") == 2
    assert bad.count(f"**{cl.NOT_REPRODUCED}**") == 6
    assert "overshoots MORE" in bad
    assert "| overshoot improves with iterative Q training (Algorithm 1 vs initialised-only Q)" \
        ", paper preset config | **not reproduced** |" in ok
    # every return is 1.0 in the synthetic data: the configs do not differ
    assert ok.count("Default learning config vs the paper preset: ") == 2
    assert "paper preset's trained Q, by more than one SE of the paired difference over the " \
        "same trials: **no**" in ok
    for text in (ok, bad):
        for name in rep.FIGURES.values():
            assert f"]({name})" in text
        assert "collection seed 123" in text  # the held-out run's seed is stated
        assert "2 (human 2, vision 2)" in text  # and the trials' seeds


def test_report_and_metrics_files(tmp_path):
    m = synthetic_metrics([5, 6, 4], [5.0, 5.1, 4.9])
    m.forward_model.dims["x"]["smse"] = float("nan")  # -> null in JSON, n/a in report
    rm.write_metrics(tmp_path / "metrics.json", m)
    back = json.loads((tmp_path / "metrics.json").read_text())
    assert back["forward_model"]["dims"]["x"]["smse"] is None
    assert back["ard"]["inverse_lengthscales"][0][0] == pytest.approx(1.1)
    assert list(back) == ["forward_model", "ard", "human_behaviour", "step_response",
                          "interaction_force", "learning_curve", "claims",
                          "config_comparison", "replay", "run"]
    loaded = rm.load_metrics(tmp_path / "metrics.json")
    assert loaded.to_json() == back  # the file round-trips
    path = rep.write_report(tmp_path, m)
    assert "| x | n/a |" in path.read_text()
    assert not list(tmp_path.glob(".*tmp"))  # atomic writes leave no temporaries
    del back["ard"]["most_relevant"], back["learning_curve"]
    back["run"]["unknown_key"] = 1  # keys of other versions are left out
    with pytest.raises(rm.MetricsError, match="metrics lack ard.most_relevant, learning_curve$"):
        rm.ReportMetrics.from_json(back)
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(rm.MetricsError, match="bad.json"):
        rm.load_metrics(tmp_path / "bad.json")


def test_to_jsonable():
    out = rm.to_jsonable({"a": np.float32(1.5), "b": np.arange(3), "c": (np.nan, np.inf),
                           "d": np.bool_(True), "e": None})
    assert out == {"a": 1.5, "b": [0, 1, 2], "c": [None, None], "d": True, "e": None}
    with pytest.raises(TypeError, match="object"):
        rm.to_jsonable({"x": object()})


# ---------------------------------------------------------------------- figures
def _png(path):
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert float(img[..., :3].std()) > 0.01  # something was drawn
    return img


def test_figures_on_synthetic_data(tmp_path):
    rng = np.random.default_rng(0)
    t = np.arange(40) * 0.25
    truth = rng.normal(size=(40, 6))
    names = ["x", "z", "theta", "d", "d_dot", "tau"]
    _png(figures.forward_model_prediction(tmp_path / "f1.png", t, names, truth, truth + 0.1,
                                          np.full((40, 6), 0.2)))
    _png(figures.ard_heatmap(tmp_path / "f2.png", rng.uniform(0.01, 5, (6, 10)), names,
                             [f"in{i}" for i in range(10)]))
    xd = np.linspace(-0.1, 0.1, 7)
    _png(figures.human_behaviour(tmp_path / "f3.png", xd, xd, 7 + np.add.outer(xd**2, xd)))
    d = 0.3 + 0.4 * (1 - np.exp(-t))
    _png(figures.step_responses(tmp_path / "f4.png", {"pd": [(t, d), (t, d + 0.01)],
                                                      "passive": [(t, 0 * d + 0.3)]},
                                [0.0, 1.0], [0.3, 0.7]))
    _png(figures.interaction_force(tmp_path / "f5.png", t, {"a": (np.ones(40), 0.1 * np.ones(40)),
                                                            "b": (2 * np.ones(40), np.ones(40))}))
    _png(figures.learning_curve(tmp_path / "f6.png", {"run": ([0, 10, 20], [0.3, 0.2, 0.1])},
                                dashed={"collected": ([0, 10], [0.4, None])},
                                points={"init": (10.0, 0.35)}))
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"f{i}.png" for i in range(1, 7)]


def test_figure_input_errors(tmp_path):
    t = np.arange(5.0)
    with pytest.raises(ValueError, match="truth/mean/std"):
        figures.forward_model_prediction(tmp_path / "x.png", t, ["a"], np.zeros((5, 2)),
                                         np.zeros((5, 2)), np.ones((5, 2)))
    with pytest.raises(ValueError, match="inverse_lengthscales"):
        figures.ard_heatmap(tmp_path / "x.png", np.zeros((2, 2)), ["a", "b"], ["c", "d"])
    with pytest.raises(ValueError, match="tau"):
        figures.human_behaviour(tmp_path / "x.png", t, t[:3], np.zeros((5, 5)))
    with pytest.raises(ValueError, match="responses"):
        figures.step_responses(tmp_path / "x.png", {}, [0.0], [0.5])
    assert not (tmp_path / "x.png").exists()


# ---------------------------------------------------------------------- default vs paper preset
def test_paired_lower_uses_the_paired_difference():
    # default 1.0, 2.0, 3.0 vs preset 1.2, 2.3, 3.1: differences 0.2, 0.3, 0.1, SE 0.0577
    cmp = cl.paired_lower([1.0, 2.0, 3.0], [1.2, 2.3, 3.1])
    assert cmp["lower"] is True and cmp["n"] == 3
    assert cmp["difference"] == pytest.approx(0.2)
    assert cmp["se"] == pytest.approx(0.1 / math.sqrt(3))
    # the unpaired SE (about 0.6) would call the same numbers no difference
    assert cl.compare_lower(cl.summary([1.0, 2.0, 3.0]),
                             cl.summary([1.2, 2.3, 3.1]))["lower"] is False
    assert cl.paired_lower([1.2, 2.3, 3.1], [1.0, 2.0, 3.0])["lower"] is False
    assert cl.paired_lower([1.0, 2.0], [1.0, 2.0])["lower"] is False  # identical
    nan = cl.paired_lower([1.0, None, 3.0], [1.5, 2.0, 3.5])  # trial 1 dropped
    assert nan["n"] == 2 and nan["difference"] == pytest.approx(0.5) and nan["lower"] is True
    assert cl.paired_lower([None], [1.0])["lower"] is None
    with pytest.raises(ValueError, match="same trials"):
        cl.paired_lower([1.0], [1.0, 2.0])


def _returns(values):
    return {"return": cl.summary(values)}


@pytest.mark.parametrize(
    "default, preset, answer, preset_lower",
    [
        ([1.0, 2.0, 3.0], [1.2, 2.3, 3.1], "yes", False),
        ([1.2, 2.3, 3.1], [1.0, 2.0, 3.0], "no", True),
        ([1.0, 2.0, 3.0], [1.1, 1.9, 3.05], "no", False),  # within one SE
    ],
)
def test_config_comparison_follows_the_numbers(default, preset, answer, preset_lower):
    c = cl.config_comparison({"trained_q": _returns(default),
                               "preset_trained_q": _returns(preset)})
    assert c["answer"] == answer and c["preset_lower"] is preset_lower
    assert f"mean return {np.mean(default):.4g} (default) vs {np.mean(preset):.4g}" in c["why"]
    assert ("the paper preset's return is the lower one" in c["why"]) is preset_lower
    assert cl.config_comparison({"trained_q": _returns(default)})["answer"] == \
        cl.NOT_MEASURABLE
    short = {"trained_q": _returns(default), "preset_trained_q": _returns(preset[:2])}
    assert cl.config_comparison(short)["answer"] == cl.NOT_MEASURABLE


def test_preset_overshoot_claim_and_report_lines():
    m = synthetic_metrics([5, 6, 4], [5.0, 5.1, 4.9])
    policies = m.step_response.policies
    policies["preset_trained_q"] = _step([5, 6, 4])
    policies["preset_trained_q"]["return"] = cl.summary([0.5, 0.6, 0.7])
    m.claims = cl.evaluate_claims(policies, m.interaction_force.variants)
    m.config_comparison = cl.compare_configs(policies)
    preset = m.claims.overshoot_improves_with_training_paper_preset
    assert preset["verdict"] == cl.REPRODUCED and preset["claim"].endswith(cl.PRESET_LABEL)
    c = m.config_comparison.default_vs_preset
    assert c["answer"] == "no" and c["preset_lower"] is True  # 0.6 vs 1.0, SE 0.058
    m.run.preset = {"path": "diagrams/learning_paper.yaml",
                    "differs_from_default": {"gamma": [0.2, 0.5]}}
    text = rep.render_report(m)
    assert "Claim (overshoot improves with training, paper preset): **reproduced**" in text
    assert "the paper preset `diagrams/learning_paper.yaml`" in text
    assert "gamma = 0.5 (default 0.2)" in text
    assert "| preset_trained_q | " in text and "| preset_initial_q | " in text
    data = m.to_json()
    del data["config_comparison"]
    with pytest.raises(rm.MetricsError, match="metrics lack config_comparison$"):
        rm.ReportMetrics.from_json(data)


def test_trial_plan_runs_both_configs_on_the_same_trials(tmp_path):
    from drake_phri.experiments.controllers import LearnedPolicy, PdController
    from drake_phri.experiments.reproduce_config import (
        FINAL_POLICY,
        POLICIES,
        PRESET_VARIANT,
        RUNS,
    )
    from drake_phri.experiments.reproduce_schedule import run_of, trial_plan

    scale = SCALES["demo"]
    controllers, counts = trial_plan(tmp_path, scale)
    assert set(POLICIES) <= set(controllers) and set(FINAL_POLICY.values()) <= set(controllers)
    assert controllers["preset_trained_q"] == LearnedPolicy(
        str(tmp_path / PRESET_VARIANT / "policy.npz"))
    assert controllers["preset_initial_q"] == LearnedPolicy(
        str(tmp_path / PRESET_VARIANT / "policy_init.npz"))
    assert controllers["pd"] == PdController()
    assert run_of(controllers["pd"], tmp_path) is None
    assert run_of(controllers["preset_trained_q"], tmp_path) == PRESET_VARIANT
    for p in POLICIES:
        assert counts[p] >= scale.step_trials
    for run in RUNS:
        for k in range(scale.iterations - 1):
            assert controllers[f"{run}_iter_{k}"].path.endswith(
                f"{run}/iter_{k:03d}/policy.npz")
    assert len(counts) == 7 + len(RUNS) * (scale.iterations - 1)


def test_preset_config_gets_the_scale_sizes_on_top(tmp_path):
    from drake_phri.experiments.reproduce_config import preset_differences, run_config
    from drake_phri.experiments.train import TrainingError, load_training_config
    from drake_phri.learning.config import config_from_dict, config_to_dict

    preset = tmp_path / "preset.yaml"
    preset.write_text("gamma: 0.5\nsamples_per_iteration: 999\ncost_weights: [2.0, 0, 0]\n")
    scale = SCALES["smoke"]
    config, _ = run_config(scale, PAPER_WEIGHTS, 3, str(preset))
    # the same config as the file's dict with the sizes on top
    base = config_to_dict(load_training_config(str(preset))[0])
    merged = {**base, "seed": 3, "samples_per_iteration": scale.samples_per_iteration,
              "cost_weights": list(PAPER_WEIGHTS), "episodes": scale.episodes,
              "horizon": scale.horizon,
              "forward_model": {**base["forward_model"],
                                "max_fit_points": scale.max_fit_points}}
    assert json.dumps(config_to_dict(config)) == json.dumps(
        config_to_dict(config_from_dict(merged)))
    assert config.gamma == 0.5 and config.seed == 3
    assert config.samples_per_iteration == scale.samples_per_iteration
    assert config.forward_model.max_fit_points == scale.max_fit_points
    assert tuple(config.cost_weights) == PAPER_WEIGHTS
    default, collection = run_config(scale, PAPER_WEIGHTS, 3)
    assert collection is None and default.gamma != 0.5
    assert preset_differences(scale, 3, str(preset)) == {"gamma": [default.gamma, 0.5]}
    with pytest.raises(TrainingError, match="not found"):
        preset_differences(scale, 3, str(tmp_path / "nope.yaml"))
