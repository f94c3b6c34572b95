"""The statistics and the verdicts of `drake-phri reproduce`: summaries over trials, the
one-SE comparisons, the claims of the paper and the default-vs-preset comparison. The
verdicts are computed from the numbers, never written by hand, so a claim that does not
reproduce is reported as such.

Verdict rules (documented in the report too):
- "overshoot improves with iterative Q training": reproduced when the mean overshoot of
  the Q trained by Algorithm 1 is below that of the initialised-only Q by more than one
  standard error of the difference (SE = sqrt(s1^2/n1 + s2^2/n2) over trials); "not
  reproduced" otherwise (worse, or a difference within the noise or within
  OVERSHOOT_RESOLUTION); "not measurable" when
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

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from drake_phri.experiments.report_metrics import Claims, ConfigComparison

REPRODUCED = "reproduced"
PARTLY = "partly reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_MEASURABLE = "not measurable"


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


# Overshoot differences below this (percentage points) are no difference: two policies
# that both leave the ball against the plank's end stop overshoot by the same 65 % up to
# the contact's penetration (1e-6 points apart, with an across-trial spread of 5e-7, so
# one SE alone called it a change in the paper preset's report).
OVERSHOOT_RESOLUTION = 0.01


def compare_lower(candidate: Mapping, reference: Mapping,
                  resolution: float = 0.0) -> dict[str, Any]:
    """Is candidate's mean below reference's by more than one SE of the difference (and by
    more than `resolution`, in the summaries' units)?

    Both are summary() dicts. Returns {lower: bool | None, difference: ref - cand, se}.
    """
    if candidate.get("mean") is None or reference.get("mean") is None:
        return {"lower": None, "difference": None, "se": None}
    diff = float(reference["mean"]) - float(candidate["mean"])
    se_c, se_r = _se(candidate), _se(reference)
    se = math.sqrt((se_c or 0.0) ** 2 + (se_r or 0.0) ** 2)
    lower = _clearly_positive(diff, se, float(reference["mean"])) and diff > resolution
    return {"lower": lower, "difference": diff, "se": se}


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
    cmp = compare_lower(t, i, OVERSHOOT_RESOLUTION)
    if cmp["lower"]:
        verdict, why = REPRODUCED, "the trained Q overshoots less, by more than one SE"
    elif cmp["difference"] < -max(cmp["se"], OVERSHOOT_RESOLUTION):
        verdict, why = NOT_REPRODUCED, "the trained Q overshoots MORE, by more than one SE"
    else:
        verdict, why = NOT_REPRODUCED, ("the difference is within one SE or within "
                                        f"{OVERSHOOT_RESOLUTION} % (no clear change)")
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


def evaluate_claims(step_policies: Mapping, force_variants: Mapping) -> Claims:
    """The claims' verdicts from experiment 4's per-policy summaries and experiment 5's
    variants: the overshoot claim for the default learning config and for the paper
    preset, the force claim (default config)."""
    return Claims(
        overshoot_improves_with_training=overshoot_claim(step_policies),
        force_compensation_lowers_force=force_claim(force_variants),
        overshoot_improves_with_training_paper_preset=overshoot_claim(
            step_policies, "preset_trained_q", "preset_initial_q", PRESET_LABEL
        ),
    )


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


def compare_configs(step_policies: Mapping) -> ConfigComparison:
    """The metrics' config_comparison: the default learning config against the paper
    preset, from experiment 4's per-policy summaries."""
    return ConfigComparison(default_vs_preset=config_comparison(step_policies))


def _stop_note(*named: tuple[str, Mapping | None]) -> str:
    """' Note: ...' naming the policies some of whose trials ended in a safety stop."""
    parts = [f"{name}: {s['count']} of {s['trials']}" for name, s in named
             if s and s.get("count")]
    if not parts:
        return ""
    return ("; note: trials ended in a safety stop (robot command held at zero) for "
            + ", ".join(parts))
