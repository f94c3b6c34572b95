"""report.md of `drake-phri reproduce`: the numbers of metrics.json (ReportMetrics,
report_metrics.py) with the figures embedded, one function per section of the report.
The verdicts it states are claims.py's, computed from those numbers.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from drake_phri.experiments.claims import OVERSHOOT_RESOLUTION
from drake_phri.experiments.report_metrics import ReportMetrics, atomic_write_text

STEP_METRICS = ("overshoot", "settling_time", "steady_state_error", "return")
FORCE_PERIODS = ("start", "middle", "end")

FIGURES: dict[str, str] = {
    "forward_model": "fig1_forward_model.png",
    "ard": "fig2_ard_relevance.png",
    "human_behaviour": "fig3_human_behaviour.png",
    "step_response": "fig4_step_response.png",
    "interaction_force": "fig5_interaction_force.png",
    "learning_curve": "fig6_learning_curve.png",
}
"""The figure file of each experiment (in the report's folder)."""

REPLAY = "replay.html"


def _f(x: Any, fmt: str = ".3g") -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float) and not math.isfinite(x):
        return "n/a"
    return format(x, fmt)


def _pm(s: Mapping, fmt: str = ".3g") -> str:
    if s.get("mean") is None:
        return "n/a"
    txt = f"{_f(s['mean'], fmt)} +- {_f(s.get('std'), fmt)}"
    if s.get("n_missing"):
        txt += f" ({s['n_missing']} of {s['n'] + s['n_missing']} n/a)"
    return txt


def _seeds(trials: Any) -> str:
    """'0 (human 12, vision 34), 1 (...)' from a list of StepTrial dicts."""
    if not isinstance(trials, list):
        return str(trials)
    parts = []
    for t in trials:
        if isinstance(t, Mapping) and {"index", "human_seed", "vision_seed"} <= set(t):
            parts.append(f"{t['index']} (human {t['human_seed']}, vision {t['vision_seed']})")
        else:
            parts.append(str(t))
    return ", ".join(parts)


def _stops(s: Mapping | None) -> str:
    if not s:
        return "n/a"
    times = [t for t in s.get("first_times", []) if t is not None]
    when = f" (first at t = {min(times):.2f} s)" if times else ""
    return f"{s['count']} of {s['trials']}{when}"


def _figure(name: str, caption: str) -> str:
    return f"![{caption}]({FIGURES[name]})\n"


def _na(x: Any) -> str:
    return "n/a" if x is None else str(x)


def _head(*cells: str) -> list[str]:
    """A markdown table's header and rule lines."""
    return [_row(*cells), "|" + "---|" * len(cells)]


def _row(*cells: Any) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def render_report(metrics: ReportMetrics) -> str:
    """report.md's text from the metrics."""
    L: list[str] = [
        "# Reproduction of Ghadirzadeh et al., IROS 2016, in simulation\n",
        "\"A Sensorimotor Reinforcement Learning Framework for Physical Human-Robot "
        "Interaction\": GP forward model + GP Q-learning (Algorithm 1) + UCB action choice, "
        "on drake_phri's simulated PR2-like arm carrying a plank with a rolling ball "
        "together with a simulated human partner.\n",
    ]
    for section in (_what_was_run, _claims_section, _forward_model_section, _ard_section,
                    _human_behaviour_section, _step_section, _force_section, _curve_section,
                    _replay_section):
        L += section(metrics)
    return "\n".join(L) + "\n"


def _what_was_run(metrics: ReportMetrics) -> list[str]:
    run = metrics.run
    L = ["## What was run\n"]
    add = L.append
    add(f"- scale `{run.scale}`, scenario `{run.scenario}`, wall time "
        f"{_f(run.wall_time_s, '.0f')} s" + (f", {run.n_jobs} joblib workers"
                                            if run.n_jobs is not None else ""))
    add("- sizes: " + ", ".join(f"{k} = {v}" for k, v in run.sizes.items()))
    add("- seeds: " + ", ".join(f"{k} = {v}" for k, v in run.seeds.items()))
    if run.preset:
        add(_preset_line(run.preset))
    if run.resumed:
        add(f"- training resumed from existing artifacts (iterations found): {run.resumed}")
    if run.cached_trials:
        add(f"- {run.cached_trials} trial logs reused from an earlier run with identical "
            "inputs")
    if run.artifacts:
        add("- artifacts: " + ", ".join(f"{k} in `{v}`" for k, v in run.artifacts.items()))
    if run.setup:
        add(_setup_line(run.setup))
    for name, text in (run.policies or {}).items():
        add(f"- `{name}`: {text}")
    add("- everything is simulated (Drake MultibodyPlant, SAP); the numbers below are this "
        "run's, not the paper's.\n")
    return L


def _preset_line(preset: Mapping) -> str:
    diff = preset.get("differs_from_default") or {}
    keys = ", ".join(f"{k} = {_value(v[1])} (default {_value(v[0])})" for k, v in diff.items())
    return (f"- learning configs: the defaults (LearningConfig(); runs without_force_term and "
            f"with_force_term) and the paper preset `{preset.get('path')}` (run paper_preset, "
            f"W_c = diag(1, 0.2, 0)), both with this scale's sizes on top; the preset differs "
            f"from the defaults in: {keys or 'nothing'}")


def _value(v: Any) -> str:
    return json.dumps(v) if isinstance(v, (list, dict, bool)) or v is None else str(v)


def _setup_line(st: Mapping) -> str:
    hu, vi = st["human"], st["vision"]
    return (f"- setup: simulated human role `{hu['role']}` (grip K = {hu['stiffness_N_per_m']} "
            f"N/m, B = {hu['damping_Ns_per_m']} N s/m, ball-vision delay {hu['delay_s']} s, "
            f"noise {hu['noise_std']}); robot vision every {vi['period_s']} s, noise "
            f"{vi['noise_std']}, dropout {vi['dropout_probability']}; control period "
            f"{st['control_period_s']} s, |a| <= {st['max_velocity']}; the SafetyFilter stops "
            f"the robot above {st['max_wrist_force_N']} N at the wrist")


def _comparison_line(metrics: ReportMetrics) -> str:
    c = metrics.config_comparison.default_vs_preset
    return (f"Default learning config vs the paper preset: {c['question']}: "
            f"**{c['answer']}** ({c.get('why', '').rstrip('.')}).\n")


def _claims_section(metrics: ReportMetrics) -> list[str]:
    L = ["## The paper's claims against this run\n", *_head("claim", "verdict", "why")]
    for c in _values(metrics.claims):
        L.append(_row(c["claim"], f"**{c['verdict']}**", c.get("why", "")))
    L.append("")
    L.append(
        "Rules: a claim counts as reproduced only when the difference exceeds one standard "
        "error over trials (overshoot: trained vs initialised-only Q, for each learning "
        f"config, and by more than {OVERSHOOT_RESOLUTION} percentage points; force: mean "
        "over time and trials with vs without the tau term in W_c, and the "
        "across-trial std, whose SE is taken as std / sqrt(2 (n - 1))). The verdicts are "
        "computed from the numbers in metrics.json by drake_phri/experiments/claims.py; with "
        "few trials (small scales) they say little either way.\n")
    L.append(_comparison_line(metrics))
    return L


def _forward_model_section(metrics: ReportMetrics) -> list[str]:
    fm = metrics.forward_model
    L = ["## 1. Forward-model prediction on a held-out trajectory\n"]
    L.append(
        f"The final forward model (trained on {_na(fm.training_points)} transitions) "
        f"predicts the change of each modelled state entry one control period ahead from "
        f"the measured (s, a) of a run it was not trained on: {_na(fm.held_out)} "
        f"(collection seed {fm.held_out_seed}, {fm.n_points} transitions, policy: "
        f"{_na(fm.policy)}). SMSE = MSE / "
        "var(truth) (1 = no better than the mean), NLPD in nats per point (lower is better), "
        "calibration = fraction of errors within 1 and 2 predicted sigma (a calibrated "
        "Gaussian: 0.683 and 0.954).\n")
    L.append(_figure("forward_model", "forward-model prediction"))
    L += _head("predicted change", "SMSE", "NLPD", "within 1 sigma", "within 2 sigma")
    for name, m in list(fm.dims.items()) + [("mean over dims", fm.mean)]:
        L.append(_row(name, _f(m["smse"]), _f(m["nlpd"]), _f(m["within_1_sigma"], ".2f"),
                      _f(m["within_2_sigma"], ".2f")))
    L.append("")
    return L


def _ard_section(metrics: ReportMetrics) -> list[str]:
    L = ["## 2. ARD relevance\n",
         "Inverse lengthscales of each output GP of the forward model (inputs standardised by "
         "the data's std, so the values are comparable across inputs): a large value means the "
         "prediction changes quickly with that input.\n",
         _figure("ard", "ARD relevance heatmap"),
         *_head("output", "most relevant input")]
    for out, inp in metrics.ard.most_relevant.items():
        L.append(_row(f"d {out}", inp))
    L.append("")
    return L


def _human_behaviour_section(metrics: ReportMetrics) -> list[str]:
    hb = metrics.human_behaviour
    L = ["## 3. Human behaviour through the robot's model\n",
         "The forward model's predicted interaction force tau one period ahead over a grid of "
         "actions (push/pull x_dot, lift/lower z_dot, theta_dot = 0) at a typical state (the "
         "median of the training data). The paper reports that the human resists horizontal "
         "pushing/pulling, which shows as a force that grows with |x_dot|.\n",
         _figure("human_behaviour", "predicted interaction force over actions"),
         f"- range of predicted tau along push/pull (z_dot = 0): "
         f"{_f(hb.push_pull_range)} N m",
         f"- range of predicted tau along lift/lower (x_dot = 0): "
         f"{_f(hb.lift_lower_range)} N m"]
    if hb.horizontal_dominates is not None:
        verdict = "larger" if hb.horizontal_dominates else "NOT larger"
        L.append(f"- the push/pull range is {verdict} than the lift/lower range in this run")
    L.append("")
    return L


def _step_section(metrics: ReportMetrics) -> list[str]:
    sr, claims = metrics.step_response, metrics.claims
    L = ["## 4. Step responses of the ball position\n"]
    add = L.append
    add(f"Goal step d* {sr.goal_from} -> {sr.goal_to} at t = {sr.step_time} s, "
        f"{sr.trials} trials per policy on the same trials (seeds of the human's and the "
        f"vision's noise): {_seeds(sr.seeds)}. Overshoot in % of the nominal step "
        f"{sr.goal_from} -> {sr.goal_to} (the ball starts at rest at the first goal), "
        "settling time to the 5 % band of it (s after the step; n/a when the ball is outside "
        "the band at the end), "
        "steady-state error = mean |d - d*| over the last 3 s, return = sum of the task cost "
        "c(s) with W_c = diag(1, 0.2, 0) over the control periods after the step (lower is "
        "better). Mean +- std over trials; d is the true ball position. initial_q / "
        "trained_q: the default learning config; preset_initial_q / preset_trained_q: the "
        "paper preset's.\n")
    add(_figure("step_response", "step responses"))
    L += _head("policy", "overshoot (%)", "settling time (s)", "steady-state error", "return",
               "safety stops")
    for name, m in sr.policies.items():
        add(_row(name, *(_pm(m[k]) for k in STEP_METRICS), _stops(m.get("safety_stops"))))
    add("")
    add("Reached the goal (trials whose ball entered the 5 % band after the step; only "
        "those have an overshoot): " + ", ".join(
            f"{name} {m['reached_goal']} of {sr.trials}" for name, m in sr.policies.items()
            if "reached_goal" in m) + ".\n")
    add("Safety stops: trials in which the SafetyFilter latched a stop (wrist force above "
        "safety.max_wrist_force, or a non-finite value) and held the command at zero from then "
        "on; the rest of such a trial shows the human alone.\n")
    for key, which in (("overshoot_improves_with_training", ""),
                       ("overshoot_improves_with_training_paper_preset", ", paper preset")):
        c = getattr(claims, key)
        add(f"Claim (overshoot improves with training{which}): **{c['verdict']}**: "
            f"{c.get('why', '').rstrip('.')}.\n")
    add(_comparison_line(metrics))
    return L


def _force_section(metrics: ReportMetrics) -> list[str]:
    fo = metrics.interaction_force
    L = ["## 5. Interaction force with and without the force term in W_c\n"]
    add = L.append
    add(f"Signal: {fo.signal}. {fo.trials} trials per variant, {_seeds(fo.seeds)}; "
        "each variant's policy was trained by Algorithm 1 with its own W_c (default learning "
        "config). Mean over time and trials, the across-trial std (averaged over time), and "
        "the means over the first, middle and last third of the trial.\n")
    add(_figure("interaction_force", "interaction force mean +- std"))
    L += _head("variant", "W_c", "mean", "across-trial std", "start", "middle", "end",
               "human's force (N)", "safety stops")
    for name, v in fo.variants.items():
        add(_row(name, f"diag{tuple(v.get('weights', ()))}", _f(v["mean"]), _f(v["std"]),
                 *(_f(v[p]) for p in FORCE_PERIODS), _pm(v.get("human_force", {})),
                 _stops(v.get("safety_stops"))))
    add("")
    c = metrics.claims.force_compensation_lowers_force
    add(f"Claim (force compensation lowers the force and its variance): **{c['verdict']}**: "
        f"{c.get('why', '').rstrip('.')}.\n")
    share = fo.tau_action_share
    if share and share.get("r2_state") is not None:
        x_dot, z_dot, theta_dot = share["mean_abs_action"]
        add(f"What the force term can act on: in the force-term run's {share['n']} "
            "collected transitions, a least-squares fit of tau's change over a period on "
            f"the state terms [{', '.join(share['state_terms'])}] explains (adjusted R^2) "
            f"{100 * share['r2_state']:.1f} % of its variance, and "
            f"{100 * share['r2_with_action']:.1f} % with the action added (a, |a|, a^2, "
            f"|a| tau); the mean |action| was [{x_dot:.2g}, {z_dot:.2g}, {theta_dot:.2g}] "
            "(x_dot, z_dot, theta_dot). The cost's tau term can steer the policy only by "
            "what the action adds (docs/learning.md, \"What the learning reaches\").\n")
    return L


def _curve_section(metrics: ReportMetrics) -> list[str]:
    lc = metrics.learning_curve
    L = ["## 6. Learning curve\n"]
    add = L.append
    add("Task cost per control period (W_c = diag(1, 0.2, 0) for every run, so they compare) "
        "against the seconds of robot data each policy was trained on. Solid: the policy of "
        "each iteration on the goal-step trials of experiment 4 (same seeds for every "
        "iteration; mean over trials of the mean cost after the step). Dashed: the "
        "collection runs of Algorithm 1 itself (iteration k runs the policy of iteration "
        "k - 1 in a newly drawn situation; the first runs the exploratory policy, the last is "
        "one extra run of the final policy), which mixes policy and situation. The "
        "paper_preset run uses the paper preset's learning config, the others the "
        "defaults.\n")
    add(_figure("learning_curve", "learning curve"))
    L += _head("run", "series", "data (s)", "task cost")
    for name, r in lc.runs.items():
        if "trial_task_cost" in r:
            add(_row(name, "goal-step trials", _series(r["policy_data_seconds"], ".0f"),
                     _series(r["trial_task_cost"])))
        add(_row(name, "collection runs", _series(r["data_seconds"], ".0f"),
                 _series(r["task_cost"])))
    for cost, label in ((lc.initial_q_trial_cost, "initialised-only Q"),
                        (lc.preset_initial_q_trial_cost, "initialised-only Q (paper preset)")):
        if cost:
            add(f"| {label} | goal-step trials | | {_pm(cost)} |")
    for name, r in lc.runs.items():
        y = [v for v in r.get("trial_task_cost", []) if v is not None]
        if len(y) >= 2:
            trend = "lower" if y[-1] < y[0] else "NOT lower"
            add(f"\n{name}: the last iteration's trial cost is {trend} than the first "
                f"iteration's ({_f(y[-1])} vs {_f(y[0])}).")
    add("")
    return L


def _series(values: Sequence, fmt: str = ".3g") -> str:
    return ", ".join(_f(v, fmt) for v in values)


def _replay_section(metrics: ReportMetrics) -> list[str]:
    if not metrics.replay:
        return []
    return ["## Replay\n",
            f"[{metrics.replay}]({metrics.replay}): a Meshcat recording of one trial of "
            "the trained policy (open it in a browser).\n"]


def _values(section: Any) -> list:
    """A section dataclass's field values, in order."""
    return [getattr(section, f.name) for f in dataclasses.fields(section)]


def write_report(out_dir: str | Path, metrics: ReportMetrics) -> Path:
    """Writes out_dir/report.md (atomically) and returns its path."""
    path = Path(out_dir) / "report.md"
    atomic_write_text(path, render_report(metrics))
    return path
