"""The numbers of the paper's experiments 1-6 (reproduce's step C), from the trained
runs' artifacts and the goal-step trials (trials.TrialResult); report_data.py puts them
into metrics.json's sections and draws the figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drake_phri.experiments.claims import summary
from drake_phri.experiments.trials import TrialMetrics, TrialResult
from drake_phri.learning.costs import PAPER_WEIGHTS, QuadraticCost
from drake_phri.learning.vectors import (
    ACTION_NAMES,
    D_DOT,
    MODELLED,
    STATE_NAMES,
    TAU,
    THETA,
    D,
    X,
    Z,
)


def forward_model_experiment(fm, held_out, control_period: float) -> tuple[dict, dict]:
    """Experiment 1 on held-out Transitions: (metrics, arrays for the figure)."""
    from drake_phri.experiments.forward_model_eval import evaluate_forward_model

    ev = evaluate_forward_model(fm, held_out)
    keys = ("smse", "nlpd", "within_1_sigma", "within_2_sigma")
    mean = {k: float(np.nanmean([np.nan if m[k] is None else m[k] for m in ev.metrics.values()]))
            for k in keys}
    metrics = {"dims": ev.metrics, "mean": mean, "n_points": len(held_out),
               "training_points": int(fm.X_raw.shape[0])}
    t = np.arange(len(held_out)) * control_period
    return metrics, {"t": t, "names": ev.names, "truth": ev.truth, "mean": ev.mean,
                     "std": ev.std}


def ard_experiment(fm) -> dict:
    """Experiment 2: inverse lengthscales (standardised inputs) of each output GP."""
    rel = np.array([gp.relevance() for gp in fm.gps])
    outputs = [STATE_NAMES[i] for i in MODELLED]
    inputs = list(STATE_NAMES) + list(ACTION_NAMES)
    return {
        "outputs": outputs,
        "inputs": inputs,
        "inverse_lengthscales": rel,
        "most_relevant": {o: inputs[int(np.argmax(rel[j]))] for j, o in enumerate(outputs)},
    }


def human_behaviour_experiment(fm, xi: Sequence[float], n: int = 11) -> dict:
    """Experiment 3: predicted tau after one period over (x_dot, z_dot) at the median
    training state (theta_dot = 0)."""
    state = np.median(fm.X_raw[:, : len(STATE_NAMES)], axis=0)
    x_dot = np.linspace(-xi[0], xi[0], n)
    z_dot = np.linspace(-xi[1], xi[1], n)
    Xg, Zg = np.meshgrid(x_dot, z_dot)  # [i, j] = (x_dot[j], z_dot[i])
    actions = np.stack([Xg.ravel(), Zg.ravel(), np.zeros(Xg.size)], axis=1)
    states = np.repeat(state[None], actions.shape[0], axis=0)
    dm, _ = fm.predict_change(states, actions)
    tau = (state[TAU] + dm[:, MODELLED.index(TAU)]).reshape(Xg.shape)
    i0, j0 = n // 2, n // 2
    push_pull = float(np.ptp(tau[i0, :]))
    lift_lower = float(np.ptp(tau[:, j0]))
    return {"state": state, "x_dot": x_dot, "z_dot": z_dot, "tau": tau,
            "push_pull_range": push_pull, "lift_lower_range": lift_lower,
            "horizontal_dominates": bool(push_pull > lift_lower)}


def step_response_experiment(results: dict[str, list[TrialResult]]) -> dict:
    """Experiment 4: summaries of the trials' metrics, per policy."""
    out = {}
    for name, trials in results.items():
        ms = [r.metrics for r in trials]
        out[name] = {
            "overshoot": summary([m.overshoot for m in ms]),
            "settling_time": summary([m.settling_time for m in ms]),
            "steady_state_error": summary([m.step.steady_state_error for m in ms]),
            "return": summary([m.step.trial_return for m in ms]),
            "human_force": summary([m.step.mean_force for m in ms]),
            "safety_stops": _stops(ms),
            "reached_goal": int(sum(m.reached_goal for m in ms)),
        }
    return out


def _stops(ms: list[TrialMetrics]) -> dict:
    """{count, trials, first_times}: trials whose command the SafetyFilter stopped."""
    times = [m.safety_stop_time for m in ms]
    return {"count": int(sum(np.isfinite(times))), "trials": len(ms),
            "first_times": [t if np.isfinite(t) else None for t in times]}


def force_statistics(t: np.ndarray, signals: np.ndarray) -> dict:
    """Experiment 5 numbers of one variant; signals (n_trials, K) sampled at t (K,)."""
    sig = np.asarray(signals, dtype=float)
    if sig.ndim != 2 or sig.shape[1] != t.size or sig.shape[0] < 1:
        raise ValueError(f"force statistics: signals must be (n, {t.size}), got {sig.shape}")
    mean_t = sig.mean(axis=0)
    std_t = sig.std(axis=0, ddof=1) if sig.shape[0] > 1 else np.zeros_like(mean_t)
    thirds = np.array_split(np.arange(t.size), 3)
    return {
        "mean": float(sig.mean()),
        "std": float(std_t.mean()),
        "pooled_std": float(sig.std()),
        "trial_means": summary(sig.mean(axis=1)),
        **{p: float(mean_t[idx].mean()) for p, idx in zip(("start", "middle", "end"), thirds,
                                                           strict=True)},
        "t": t,
        "mean_over_time": mean_t,
        "std_over_time": std_t,
    }


def force_experiment(results: dict[str, list[TrialResult]],
                     weights: dict[str, tuple[float, float, float]]) -> dict:
    """Experiment 5: tau (the wrist's sum of |torques|, the W_c force term) per variant
    (its trials and its W_c `weights`)."""
    variants = {}
    for name, trials in results.items():
        t = trials[0].log["t"][1:]  # skip t = 0 (wrist not read yet)
        tau = np.array([r.log["s"][1:, TAU] for r in trials])
        v = force_statistics(t, tau)
        v["weights"] = list(weights[name])
        v["human_force"] = summary([r.metrics.step.mean_force for r in trials])
        v["safety_stops"] = _stops([r.metrics for r in trials])
        variants[name] = v
    return variants


def collection_files(out_dir: Path, iterations: int) -> list[Path]:
    """A training run's collections in order: iter_NNN/collected.npz for each iteration
    (iteration k ran the policy of k - 1, k = 0 the exploratory one), then the final
    policy's extra run, final_collection.npz."""
    files = [out_dir / f"iter_{k:03d}" / "collected.npz" for k in range(iterations)]
    return [*files, out_dir / "final_collection.npz"]


def tau_action_share(files: Sequence[Path]) -> dict:
    """How much of tau's change over a period the action explains, in the transitions of
    `files` (collected.npz): the adjusted variance share (R^2 adjusted for the number of
    fitted terms, so that more terms gain nothing by chance) of least-squares fits of
    tau' - tau on the state terms [1, tau, d_dot, x, z, theta, d], and on those with the
    action a, |a|, a^2 and |a| tau added. A cost on tau can steer the policy only through
    what the action adds (docs/learning.md, "What the learning reaches")."""
    from drake_phri.learning.data import Transitions

    data = [Transitions.load(f) for f in files]
    s = np.concatenate([d.states for d in data])
    a = np.concatenate([d.actions for d in data])
    s1 = np.concatenate([d.next_states for d in data])
    ok = np.all(np.isfinite(np.c_[s, a, s1]), axis=1)
    s, a, s1 = s[ok], a[ok], s1[ok]
    change = s1[:, TAU] - s[:, TAU]
    columns = [TAU, D_DOT, X, Z, THETA, D]
    state_terms = np.c_[np.ones(len(s)), s[:, columns]]
    with_action = np.c_[state_terms, a, np.abs(a), a * a, np.abs(a) * s[:, [TAU]]]

    variance = change.var()

    def r2(inputs: np.ndarray) -> float:
        w, *_ = np.linalg.lstsq(inputs, change, rcond=None)
        residual = change - inputs @ w
        n, p = inputs.shape
        return float(1.0 - residual.var() / variance * (n - 1) / (n - p))

    names = ["1", *(STATE_NAMES[j] for j in columns)]
    if len(s) <= with_action.shape[1] or not variance > 0:
        return {"n": int(len(s)), "state_terms": names, "r2_state": None,
                "r2_with_action": None}
    return {"n": int(len(s)), "state_terms": names, "r2_state": r2(state_terms),
            "r2_with_action": r2(with_action),
            "mean_abs_action": [float(v) for v in np.abs(a).mean(axis=0)]}


def learning_curve(out_dir: Path, iterations: int, control_period: float, weights) -> dict:
    """Experiment 6 of one training run: the mean cost of each collection run (iteration
    k ran the policy of iteration k - 1; k = 0 the exploratory one; the last is the final
    policy's extra run) against the seconds of data that policy was trained on. task_cost
    uses W_c = diag(1, 0.2, 0) for every run (comparable); own_cost the run's own W_c."""
    from drake_phri.learning.data import Transitions

    task, own_cost = QuadraticCost(PAPER_WEIGHTS), QuadraticCost(weights)
    files = collection_files(out_dir, iterations)
    cost, own, seconds, used = [], [], [], 0
    for f in files:
        data = Transitions.load(f)
        cost.append(float(np.mean(task(data.next_states))))
        own.append(float(np.mean(own_cost(data.next_states))))
        seconds.append(used * control_period)
        used += len(data)
    return {"iteration": list(range(len(files))), "data_seconds": seconds, "task_cost": cost,
            "own_cost": own, "weights": list(weights)}


def trial_cost(log: dict, step_time: float) -> float:
    """Mean task cost c(s) (W_c = diag(1, 0.2, 0)) over a trial's periods after the step."""
    after = np.asarray(log["t"]) >= step_time
    return float(np.mean(QuadraticCost(PAPER_WEIGHTS)(np.asarray(log["s"])[after])))


def trial_curve(per_iteration: list[list[TrialResult]], data_seconds: list[float],
                step_time: float) -> dict:
    """The learning curve on fixed trials: per iteration k, the mean over its policy's
    goal-step trials of trial_cost, at the seconds of data that policy was trained on."""
    sums = [summary([trial_cost(r.log, step_time) for r in rs]) for rs in per_iteration]
    return {"policy_iteration": list(range(len(per_iteration))),
            "policy_data_seconds": list(data_seconds[: len(per_iteration)]),
            "trial_task_cost": [s["mean"] for s in sums],
            "trial_task_cost_std": [s["std"] for s in sums]}
