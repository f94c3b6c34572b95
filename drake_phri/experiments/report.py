"""metrics.json and report.md of `drake-phri reproduce`.

metrics.json holds every number of the run (the schema is METRIC_KEYS below, one entry per
experiment plus `run` and `claims`); report.md presents them with the figures embedded.
The verdicts on the paper's claims are computed here from the numbers (evaluate_claims),
never written by hand, so a claim that does not reproduce is reported as such.

Verdict rules (documented in the report too):
- "overshoot improves with iterative Q training": reproduced when the mean overshoot of
  the Q trained by Algorithm 1 is below that of the initialised-only Q by more than one
  standard error of the difference (SE = sqrt(s1^2/n1 + s2^2/n2) over trials); "not
  reproduced" otherwise (worse, or a difference within the noise); "not measurable" when
  either policy has fewer than 2 trials with an overshoot (a ball that never reached the
  goal's 5 % band has none). Judged for the default learning config (trained_q vs
  initial_q) and for the paper preset (preset_trained_q vs preset_initial_q).
- "force compensation lowers the interaction force and its variance": the variant with
  the force term in W_c against the one without: the mean interaction force (over time
  and trials) must be lower by more than one SE of the difference of the per-trial means,
  and the across-trial std (averaged over time) must be lower by more than one SE of the
  difference (SE of a std ~ std / sqrt(2 (n - 1))). Both: reproduced; one: partly
  reproduced; neither: not reproduced. A difference within 1e-9 (relative) of zero, as
  between identical deterministic runs, is no difference.
- default learning config vs the paper preset (config_comparison, not a claim of the
  paper): "yes" when the default's trained return is below the preset's trained return by
  more than one SE of the paired difference over the same step trials (SE = std(ddof=1)
  / sqrt(n) of the per-trial differences), else "no"; the numbers say which is lower.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from drake_phri.learning.artifacts import atomic_write_bytes

METRIC_KEYS: dict[str, tuple[str, ...]] = {
    "run": ("scale", "sizes", "seeds", "scenario", "wall_time_s"),
    "forward_model": ("dims", "mean", "n_points", "held_out_seed"),
    "ard": ("outputs", "inputs", "inverse_lengthscales", "most_relevant"),
    "human_behaviour": ("state", "x_dot", "z_dot", "tau", "push_pull_range", "lift_lower_range"),
    "step_response": ("goal_from", "goal_to", "step_time", "trials", "seeds", "policies"),
    "interaction_force": ("trials", "seeds", "signal", "variants"),
    "learning_curve": ("runs",),
    "claims": ("overshoot_improves_with_training", "force_compensation_lowers_force",
               "overshoot_improves_with_training_paper_preset"),
    "config_comparison": ("default_vs_preset",),
}
"""Top-level sections of metrics.json and the keys each must hold."""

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

REPRODUCED = "reproduced"
PARTLY = "partly reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_MEASURABLE = "not measurable"


# ---------------------------------------------------------------------- JSON
def to_jsonable(obj: Any) -> Any:
    """Plain JSON types: numpy arrays and scalars as lists and numbers, nan/inf as None."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"metrics: value of type {type(obj).__name__} is not JSON-able: {obj!r}")


def _atomic_write_text(path: str | Path, text: str) -> None:
    """`text` as UTF-8, written atomically (artifacts.atomic_write_bytes)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def write_metrics(path: str | Path, metrics: Mapping) -> Path:
    """Writes metrics as JSON (nan -> null) atomically."""
    path = Path(path)
    text = json.dumps(to_jsonable(metrics), indent=2, sort_keys=False, allow_nan=False)
    _atomic_write_text(path, text + "\n")
    return path


def missing_keys(metrics: Mapping) -> list[str]:
    """The METRIC_KEYS entries absent from `metrics`, as 'section' or 'section.key'."""
    out = []
    for section, keys in METRIC_KEYS.items():
        if section not in metrics:
            out.append(section)
            continue
        out.extend(f"{section}.{k}" for k in keys if k not in metrics[section])
    return out


# ---------------------------------------------------------------------- statistics
def summary(values) -> dict[str, Any]:
    """{mean, std, n, values} of the finite entries of `values` (std with ddof = 1;
    mean and std None when there are too few), plus `n_missing` non-finite entries."""
    v = np.asarray(values, dtype=float).ravel()
    ok = v[np.isfinite(v)]
    return {
        "mean": float(ok.mean()) if ok.size else None,
        "std": float(ok.std(ddof=1)) if ok.size > 1 else (0.0 if ok.size == 1 else None),
        "n": int(ok.size),
        "n_missing": int(v.size - ok.size),
        "values": [float(x) if math.isfinite(x) else None for x in v],
    }


def _se(s: Mapping) -> float | None:
    if s.get("mean") is None or s.get("std") is None or not s.get("n"):
        return None
    return float(s["std"]) / math.sqrt(int(s["n"]))


def compare_lower(candidate: Mapping, reference: Mapping) -> dict[str, Any]:
    """Is candidate's mean below reference's by more than one SE of the difference?

    Both are summary() dicts. Returns {lower: bool | None, difference: ref - cand, se}.
    """
    if candidate.get("mean") is None or reference.get("mean") is None:
        return {"lower": None, "difference": None, "se": None}
    diff = float(reference["mean"]) - float(candidate["mean"])
    se_c, se_r = _se(candidate), _se(reference)
    se = math.sqrt((se_c or 0.0) ** 2 + (se_r or 0.0) ** 2)
    return {"lower": _clearly_positive(diff, se, float(reference["mean"])), "difference": diff,
            "se": se}


def _clearly_positive(diff: float, se: float, scale: float) -> bool:
    """diff > se, and beyond rounding (1e-9 relative), so identical runs are no change."""
    return bool(diff > se and diff > 1e-9 * max(1.0, abs(scale)))


def std_lower(candidate_std: float, candidate_n: int, reference_std: float,
              reference_n: int) -> dict[str, Any]:
    """Is candidate's std below reference's by more than one SE of the difference?

    The SE of a sample std from n samples is about std / sqrt(2 (n - 1)) (Gaussian data).
    """
    def se(s: float, n: int) -> float:
        return s / math.sqrt(2 * (n - 1)) if n > 1 else float("inf")

    diff = float(reference_std) - float(candidate_std)
    err = math.sqrt(se(candidate_std, candidate_n) ** 2 + se(reference_std, reference_n) ** 2)
    return {"lower": _clearly_positive(diff, err, reference_std), "difference": diff, "se": err}


# ---------------------------------------------------------------------- claims
def overshoot_claim(step_policies: Mapping, trained: str = "trained_q",
                    initial: str = "initial_q", label: str = "") -> dict[str, Any]:
    """Verdict on "overshoot improves with iterative Q training" (see module doc); `label`
    is appended to the claim's text (e.g. which learning config)."""
    claim = ("overshoot improves with iterative Q training (Algorithm 1 vs initialised-only Q)"
             + label)
    if trained not in step_policies or initial not in step_policies:
        return {"claim": claim, "verdict": NOT_MEASURABLE,
                "why": f"needs step-response metrics of '{trained}' and '{initial}'"}
    t = step_policies[trained]["overshoot"]
    i = step_policies[initial]["overshoot"]
    stops = _stop_note((trained, step_policies[trained].get("safety_stops")),
                       (initial, step_policies[initial].get("safety_stops")))
    few = [f"{name} in {s['n']} of {s['n'] + s['n_missing']}" for name, s in
           ((trained, t), (initial, i)) if s["n"] < 2]
    if few:
        return {"claim": claim, "verdict": NOT_MEASURABLE, "trained": t.get("mean"),
                "initial": i.get("mean"), "why": "overshoot needs >= 2 trials in which the "
                "ball reached the goal's 5 % band; it did for " + ", ".join(few) + stops}
    cmp = compare_lower(t, i)
    if cmp["lower"]:
        verdict, why = REPRODUCED, "the trained Q overshoots less, by more than one SE"
    elif cmp["difference"] < -cmp["se"]:
        verdict, why = NOT_REPRODUCED, "the trained Q overshoots MORE, by more than one SE"
    else:
        verdict, why = NOT_REPRODUCED, "the difference is within one SE (no clear change)"
    why += (f" ({t['mean']:.3g} % vs {i['mean']:.3g} %, over the trials that reached the "
            f"goal: {t['n']} and {i['n']})" + stops)
    return {"claim": claim, "verdict": verdict, "why": why, "trained": t["mean"],
            "initial": i["mean"], "difference": cmp["difference"], "se": cmp["se"]}


def force_claim(variants: Mapping, with_force: str = "with_force_term",
                without_force: str = "without_force_term") -> dict[str, Any]:
    """Verdict on "force compensation lowers the interaction force and its variance"."""
    claim = ("force compensation (W_c with a tau term) lowers the interaction force and its "
             "variance")
    if with_force not in variants or without_force not in variants:
        return {"claim": claim, "verdict": NOT_MEASURABLE,
                "why": f"needs the variants '{with_force}' and '{without_force}'"}
    w, wo = variants[with_force], variants[without_force]
    cmp = compare_lower(w["trial_means"], wo["trial_means"])
    std_w, std_wo = w.get("std"), wo.get("std")
    if cmp["lower"] is None or std_w is None or std_wo is None:
        return {"claim": claim, "verdict": NOT_MEASURABLE, "why": "a force mean or std is missing"}
    mean_lower = bool(cmp["lower"])
    std_cmp = std_lower(std_w, w["trial_means"]["n"], std_wo, wo["trial_means"]["n"])
    std_is_lower = bool(std_cmp["lower"])
    if mean_lower and std_is_lower:
        verdict = REPRODUCED
    elif mean_lower or std_is_lower:
        verdict = PARTLY
    else:
        verdict = NOT_REPRODUCED
    parts = [
        f"mean {'lower' if mean_lower else 'NOT lower'} ({w['mean']:.4g} vs {wo['mean']:.4g}, "
        f"difference {cmp['difference']:.3g}, SE {cmp['se']:.3g})",
        f"across-trial std {'lower' if std_is_lower else 'NOT lower'} ({std_w:.4g} vs "
        f"{std_wo:.4g}, SE {std_cmp['se']:.3g})",
    ]
    note = _stop_note((with_force, w.get("safety_stops")), (without_force, wo.get("safety_stops")))
    return {"claim": claim, "verdict": verdict, "why": "; ".join(parts) + note,
            "mean_lower": mean_lower, "std_lower": std_is_lower,
            "mean_with": w["mean"], "mean_without": wo["mean"],
            "std_with": std_w, "std_without": std_wo,
            "difference": cmp["difference"], "se": cmp["se"]}


PRESET_LABEL = ", paper preset config"


def evaluate_claims(metrics: Mapping) -> dict[str, Any]:
    """The claims' verdicts from the step-response and interaction-force metrics: the
    overshoot claim for the default learning config and for the paper preset, the force
    claim (default config)."""
    step = metrics.get("step_response", {}).get("policies", {})
    return {
        "overshoot_improves_with_training": overshoot_claim(step),
        "force_compensation_lowers_force": force_claim(
            metrics.get("interaction_force", {}).get("variants", {})
        ),
        "overshoot_improves_with_training_paper_preset": overshoot_claim(
            step, "preset_trained_q", "preset_initial_q", PRESET_LABEL
        ),
    }


def paired_lower(candidate, reference) -> dict[str, Any]:
    """Is candidate below reference by more than one SE of the paired difference?

    candidate, reference: per-trial values over the same trials (None/nan entries drop
    the trial from both). d = reference - candidate per trial; SE = std(d, ddof=1) /
    sqrt(n) (0 for one trial). Returns {lower: bool | None, difference: mean d, se, n}."""
    c = np.array([np.nan if x is None else x for x in candidate], dtype=float)
    r = np.array([np.nan if x is None else x for x in reference], dtype=float)
    if c.shape != r.shape:
        raise ValueError(f"paired_lower: {c.size} and {r.size} values are not the same trials")
    ok = np.isfinite(c) & np.isfinite(r)
    d = r[ok] - c[ok]
    if d.size == 0:
        return {"lower": None, "difference": None, "se": None, "n": 0}
    se = float(d.std(ddof=1) / math.sqrt(d.size)) if d.size > 1 else 0.0
    diff = float(d.mean())
    return {"lower": _clearly_positive(diff, se, float(np.mean(r[ok]))), "difference": diff,
            "se": se, "n": int(d.size)}


def config_comparison(step_policies: Mapping, default: str = "trained_q",
                      preset: str = "preset_trained_q") -> dict[str, Any]:
    """"Is the default config's trained return below the paper preset's by more than one
    SE (paired over the same trials)?": answer yes / no (or not measurable), with the
    numbers; `preset_lower` says whether the preset's is the lower one by more than 1 SE."""
    question = ("the default config's trained Q has a lower return than the paper preset's "
                "trained Q, by more than one SE of the paired difference over the same trials")
    if default not in step_policies or preset not in step_policies:
        return {"question": question, "answer": NOT_MEASURABLE,
                "why": f"needs step-response returns of '{default}' and '{preset}'"}
    d = step_policies[default]["return"]["values"]
    p = step_policies[preset]["return"]["values"]
    if len(d) != len(p):
        return {"question": question, "answer": NOT_MEASURABLE,
                "why": f"'{default}' and '{preset}' did not run the same trials"}
    cmp, rev = paired_lower(d, p), paired_lower(p, d)
    if cmp["lower"] is None:
        return {"question": question, "answer": NOT_MEASURABLE, "why": "no finite returns"}
    dm = step_policies[default]["return"]["mean"]
    pm = step_policies[preset]["return"]["mean"]
    why = (f"mean return {dm:.4g} (default) vs {pm:.4g} (paper preset) over {cmp['n']} "
           f"trials; paired difference preset - default {cmp['difference']:.3g}, SE "
           f"{cmp['se']:.3g}")
    if rev["lower"]:
        why += "; the paper preset's return is the lower one, by more than one SE"
    elif not cmp["lower"]:
        why += "; the difference is within one SE"
    return {"question": question, "answer": "yes" if cmp["lower"] else "no", "why": why,
            "default": dm, "preset": pm, "difference": cmp["difference"], "se": cmp["se"],
            "n": cmp["n"], "preset_lower": bool(rev["lower"])}


def compare_configs(metrics: Mapping) -> dict[str, Any]:
    """metrics["config_comparison"]: the default learning config against the paper preset."""
    return {"default_vs_preset": config_comparison(
        metrics.get("step_response", {}).get("policies", {}))}


# ---------------------------------------------------------------------- markdown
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


def _stop_note(*named: tuple[str, Mapping | None]) -> str:
    """' Note: ...' naming the policies some of whose trials ended in a safety stop."""
    parts = [f"{name}: {s['count']} of {s['trials']}" for name, s in named
             if s and s.get("count")]
    if not parts:
        return ""
    return ("; note: trials ended in a safety stop (robot command held at zero) for "
            + ", ".join(parts))


def _figure(name: str, caption: str) -> str:
    return f"![{caption}]({FIGURES[name]})\n"


def render_report(metrics: Mapping) -> str:
    """report.md's text from metrics (which must hold every METRIC_KEYS entry)."""
    missing = missing_keys(metrics)
    if missing:
        raise ValueError(f"report: metrics lack {', '.join(missing)}")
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


def _what_was_run(metrics: Mapping) -> list[str]:
    run = metrics["run"]
    L = ["## What was run\n"]
    add = L.append
    add(f"- scale `{run['scale']}`, scenario `{run['scenario']}`, wall time "
        f"{_f(run['wall_time_s'], '.0f')} s" + (f", {run['n_jobs']} joblib workers"
                                               if "n_jobs" in run else ""))
    add("- sizes: " + ", ".join(f"{k} = {v}" for k, v in run["sizes"].items()))
    add("- seeds: " + ", ".join(f"{k} = {v}" for k, v in run["seeds"].items()))
    if run.get("preset"):
        add(_preset_line(run["preset"]))
    if run.get("resumed"):
        add(f"- training resumed from existing artifacts (iterations found): {run['resumed']}")
    if run.get("cached_trials"):
        add(f"- {run['cached_trials']} trial logs reused from an earlier run with identical "
            "inputs")
    if run.get("artifacts"):
        add("- artifacts: " + ", ".join(f"{k} in `{v}`" for k, v in run["artifacts"].items()))
    if run.get("setup"):
        add(_setup_line(run["setup"]))
    for name, text in run.get("policies", {}).items():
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


def _comparison_line(metrics: Mapping) -> str:
    c = metrics["config_comparison"]["default_vs_preset"]
    return (f"Default learning config vs the paper preset: {c['question']}: "
            f"**{c['answer']}** ({c.get('why', '').rstrip('.')}).\n")


def _claims_section(metrics: Mapping) -> list[str]:
    L = ["## The paper's claims against this run\n", "| claim | verdict | why |", "|---|---|---|"]
    for c in metrics["claims"].values():
        L.append(f"| {c['claim']} | **{c['verdict']}** | {c.get('why', '')} |")
    L.append("")
    L.append(
        "Rules: a claim counts as reproduced only when the difference exceeds one standard "
        "error over trials (overshoot: trained vs initialised-only Q, for each learning "
        "config; force: mean over time and trials with vs without the tau term in W_c, and the "
        "across-trial std, whose SE is taken as std / sqrt(2 (n - 1))). The verdicts are "
        "computed from the numbers in metrics.json by drake_phri/experiments/report.py; with "
        "few trials (small scales) they say little either way.\n")
    L.append(_comparison_line(metrics))
    return L


def _forward_model_section(metrics: Mapping) -> list[str]:
    fm = metrics["forward_model"]
    L = ["## 1. Forward-model prediction on a held-out trajectory\n"]
    L.append(
        f"The final forward model (trained on {fm.get('training_points', 'n/a')} transitions) "
        f"predicts the change of each modelled state entry one control period ahead from "
        f"the measured (s, a) of a run it was not trained on: {fm.get('held_out', 'n/a')} "
        f"(collection seed {fm['held_out_seed']}, {fm['n_points']} transitions, policy: "
        f"{fm.get('policy', 'n/a')}). SMSE = MSE / "
        "var(truth) (1 = no better than the mean), NLPD in nats per point (lower is better), "
        "calibration = fraction of errors within 1 and 2 predicted sigma (a calibrated "
        "Gaussian: 0.683 and 0.954).\n")
    L.append(_figure("forward_model", "forward-model prediction"))
    L += ["| predicted change | SMSE | NLPD | within 1 sigma | within 2 sigma |",
          "|---|---|---|---|---|"]
    for name, m in list(fm["dims"].items()) + [("mean over dims", fm["mean"])]:
        L.append(f"| {name} | {_f(m['smse'])} | {_f(m['nlpd'])} | "
                 f"{_f(m['within_1_sigma'], '.2f')} | {_f(m['within_2_sigma'], '.2f')} |")
    L.append("")
    return L


def _ard_section(metrics: Mapping) -> list[str]:
    L = ["## 2. ARD relevance\n",
         "Inverse lengthscales of each output GP of the forward model (inputs standardised by "
         "the data's std, so the values are comparable across inputs): a large value means the "
         "prediction changes quickly with that input.\n",
         _figure("ard", "ARD relevance heatmap"),
         "| output | most relevant input |", "|---|---|"]
    for out, inp in metrics["ard"]["most_relevant"].items():
        L.append(f"| d {out} | {inp} |")
    L.append("")
    return L


def _human_behaviour_section(metrics: Mapping) -> list[str]:
    hb = metrics["human_behaviour"]
    L = ["## 3. Human behaviour through the robot's model\n",
         "The forward model's predicted interaction force tau one period ahead over a grid of "
         "actions (push/pull x_dot, lift/lower z_dot, theta_dot = 0) at a typical state (the "
         "median of the training data). The paper reports that the human resists horizontal "
         "pushing/pulling, which shows as a force that grows with |x_dot|.\n",
         _figure("human_behaviour", "predicted interaction force over actions"),
         f"- range of predicted tau along push/pull (z_dot = 0): "
         f"{_f(hb['push_pull_range'])} N m",
         f"- range of predicted tau along lift/lower (x_dot = 0): "
         f"{_f(hb['lift_lower_range'])} N m"]
    if "horizontal_dominates" in hb:
        verdict = "larger" if hb["horizontal_dominates"] else "NOT larger"
        L.append(f"- the push/pull range is {verdict} than the lift/lower range in this run")
    L.append("")
    return L


def _step_section(metrics: Mapping) -> list[str]:
    sr, claims = metrics["step_response"], metrics["claims"]
    L = ["## 4. Step responses of the ball position\n"]
    add = L.append
    add(f"Goal step d* {sr['goal_from']} -> {sr['goal_to']} at t = {sr['step_time']} s, "
        f"{sr['trials']} trials per policy on the same trials (seeds of the human's and the "
        f"vision's noise): {_seeds(sr['seeds'])}. Overshoot in % of the nominal step "
        f"{sr['goal_from']} -> {sr['goal_to']} (the ball starts at rest at the first goal), "
        "settling time to the 5 % band of it (s after the step; n/a when the ball is outside "
        "the band at the end), "
        "steady-state error = mean |d - d*| over the last 3 s, return = sum of the task cost "
        "c(s) with W_c = diag(1, 0.2, 0) over the control periods after the step (lower is "
        "better). Mean +- std over trials; d is the true ball position. initial_q / "
        "trained_q: the default learning config; preset_initial_q / preset_trained_q: the "
        "paper preset's.\n")
    add(_figure("step_response", "step responses"))
    add("| policy | overshoot (%) | settling time (s) | steady-state error | return | "
        "safety stops |")
    add("|---|---|---|---|---|---|")
    for name, m in sr["policies"].items():
        add(f"| {name} | " + " | ".join(_pm(m[k]) for k in STEP_METRICS)
            + f" | {_stops(m.get('safety_stops'))} |")
    add("")
    add("Reached the goal (trials whose ball entered the 5 % band after the step; only "
        "those have an overshoot): " + ", ".join(
            f"{name} {m['reached_goal']} of {sr['trials']}" for name, m in sr["policies"].items()
            if "reached_goal" in m) + ".\n")
    add("Safety stops: trials in which the SafetyFilter latched a stop (wrist force above "
        "safety.max_wrist_force, or a non-finite value) and held the command at zero from then "
        "on; the rest of such a trial shows the human alone.\n")
    for key, which in (("overshoot_improves_with_training", ""),
                       ("overshoot_improves_with_training_paper_preset", ", paper preset")):
        c = claims[key]
        add(f"Claim (overshoot improves with training{which}): **{c['verdict']}**: "
            f"{c.get('why', '').rstrip('.')}.\n")
    add(_comparison_line(metrics))
    return L


def _force_section(metrics: Mapping) -> list[str]:
    fo = metrics["interaction_force"]
    L = ["## 5. Interaction force with and without the force term in W_c\n"]
    add = L.append
    add(f"Signal: {fo['signal']}. {fo['trials']} trials per variant, {_seeds(fo['seeds'])}; "
        "each variant's policy was trained by Algorithm 1 with its own W_c (default learning "
        "config). Mean over time and trials, the across-trial std (averaged over time), and "
        "the means over the first, middle and last third of the trial.\n")
    add(_figure("interaction_force", "interaction force mean +- std"))
    add("| variant | W_c | mean | across-trial std | start | middle | end | human's force (N) | "
        "safety stops |")
    add("|---|---|---|---|---|---|---|---|---|")
    for name, v in fo["variants"].items():
        add(f"| {name} | diag{tuple(v.get('weights', ()))} | {_f(v['mean'])} | {_f(v['std'])} | "
            + " | ".join(_f(v[p]) for p in FORCE_PERIODS)
            + f" | {_pm(v.get('human_force', {}))} | {_stops(v.get('safety_stops'))} |")
    add("")
    c = metrics["claims"]["force_compensation_lowers_force"]
    add(f"Claim (force compensation lowers the force and its variance): **{c['verdict']}**: "
        f"{c.get('why', '').rstrip('.')}.\n")
    return L


def _curve_section(metrics: Mapping) -> list[str]:
    lc = metrics["learning_curve"]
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
    add("| run | series | data (s) | task cost |")
    add("|---|---|---|---|")
    for name, r in lc["runs"].items():
        if "trial_task_cost" in r:
            xs = ", ".join(_f(x, ".0f") for x in r["policy_data_seconds"])
            ys = ", ".join(_f(y) for y in r["trial_task_cost"])
            add(f"| {name} | goal-step trials | {xs} | {ys} |")
        xs = ", ".join(_f(x, ".0f") for x in r["data_seconds"])
        ys = ", ".join(_f(y) for y in r["task_cost"])
        add(f"| {name} | collection runs | {xs} | {ys} |")
    for key, label in (("initial_q_trial_cost", "initialised-only Q"),
                       ("preset_initial_q_trial_cost", "initialised-only Q (paper preset)")):
        if lc.get(key):
            add(f"| {label} | goal-step trials | | {_pm(lc[key])} |")
    for name, r in lc["runs"].items():
        y = [v for v in r.get("trial_task_cost", []) if v is not None]
        if len(y) >= 2:
            trend = "lower" if y[-1] < y[0] else "NOT lower"
            add(f"\n{name}: the last iteration's trial cost is {trend} than the first "
                f"iteration's ({_f(y[-1])} vs {_f(y[0])}).")
    add("")
    return L


def _replay_section(metrics: Mapping) -> list[str]:
    if not metrics.get("replay"):
        return []
    return ["## Replay\n",
            f"[{metrics['replay']}]({metrics['replay']}): a Meshcat recording of one trial of "
            "the trained policy (open it in a browser).\n"]


def write_report(out_dir: str | Path, metrics: Mapping) -> Path:
    """Writes out_dir/report.md (atomically) and returns its path."""
    path = Path(out_dir) / "report.md"
    _atomic_write_text(path, render_report(metrics))
    return path
