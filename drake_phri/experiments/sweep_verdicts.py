"""The seed sweep's statistics, verdicts and markdown (docs/learning.md): per training seed
a table row of medians, the paired tests and the learning curve; per scenario the verdict
lines, computed from the numbers (rules in `verdicts`).

Per trial (seed_sweep.trial_record): return = the sum of c(s_k) after the step, true return
= the same on the true ball state, settled, overshoot (% of the step), cost per period (the
mean c(s) after the step), force stop.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

# criteria (verdict lines)
PD_MARGIN = 1.05  # learned median return at most 5 % above PD's
MAX_OVERSHOOT = 10.0  # %
SETTLED_SHARE = 0.9  # of the seeds: every trial settled
BEATS_SHARE = 0.9  # of the seeds: learned beats init and passive by > 1 SE
CURVE_SHARE = 0.8  # of the seeds: the learning curve falls


# ---------------------------------------------------------------------- statistics
def paired(other: Sequence[float], learned: Sequence[float]) -> tuple[float, float]:
    """(mean, SE) of other - learned over the same trials; SE = std(ddof=1) / sqrt(n)
    (0 for a single trial, whose difference is then compared with 0)."""
    d = np.asarray(other, dtype=float) - np.asarray(learned, dtype=float)
    se = float(d.std(ddof=1) / math.sqrt(d.size)) if d.size > 1 else 0.0
    return float(d.mean()), se


def beats(other: Sequence[float], learned: Sequence[float]) -> bool:
    """learned is lower than other: the paired difference other - learned has mean > SE."""
    mean, se = paired(other, learned)
    return bool(mean > se)


def curve_falls(costs: Sequence[Sequence[float]]) -> bool:
    """For each k >= 1 the mean of costs[k] (per trial) is not above costs[k - 1]'s by more
    than one SE of the paired difference."""
    for k in range(1, len(costs)):
        mean, se = paired(costs[k], costs[k - 1])
        if mean > se:
            return False
    return True


def curve_changes(costs: Sequence[Sequence[float]]) -> list[tuple[float, float]]:
    """For each k >= 1: (mean, SE) of the paired change costs[k] - costs[k - 1] over the
    trials, in % of costs[k - 1]'s mean (what curve_falls tests, with its size)."""
    out = []
    for k in range(1, len(costs)):
        mean, se = paired(costs[k], costs[k - 1])
        ref = float(np.mean(costs[k - 1]))
        out.append((100.0 * mean / ref, 100.0 * se / ref) if ref else (math.nan, math.nan))
    return out


def _col(records: list[dict], key: str) -> np.ndarray:
    return np.array([r[key] for r in records], dtype=float)


def true_return_medians(sc: dict) -> dict[str, float]:
    """Median true-state return over the trials: the learned policies' (all seeds x
    trials), PD's and passive's (nan where a record has none)."""
    learned = [r for res in sc["seeds"].values() for r in res["iterations"][-1]]
    groups = {"learned": learned, "pd": sc["baselines"]["pd"],
              "passive": sc["baselines"]["passive"]}
    # None: a NaN the cached JSON stored as null
    return {name: float(np.median(np.array([r.get("true_return") for r in records],
                                           dtype=float)))
            for name, records in groups.items()}


def seed_row(seed: int, res: dict, baselines: dict[str, list[dict]]) -> dict:
    """One table row: medians, settled, overshoot, the paired tests and the curve."""
    learned, init = res["iterations"][-1], res["init"]
    ret = _col(learned, "return")
    costs = [_col(it, "cost_per_period") for it in res["iterations"]]
    return {
        "seed": int(seed),
        "learned_median": float(np.median(ret)),
        "init_median": float(np.median(_col(init, "return"))),
        "pd_median": float(np.median(_col(baselines["pd"], "return"))),
        "passive_median": float(np.median(_col(baselines["passive"], "return"))),
        "model_lqr_median": (float(np.median(_col(res["model_lqr"], "return")))
                             if res.get("model_lqr") else None),
        "settled": int(sum(r["settled"] for r in learned)),
        "n": len(learned),
        "max_overshoot": float(np.nanmax(_col(learned, "overshoot"))),
        "force_stops": int(sum(r["force_stop"] for r in learned + init)),
        "beats_init": beats(_col(init, "return"), ret),
        "beats_passive": beats(_col(baselines["passive"], "return"), ret),
        "curve_falls": curve_falls(costs),
        "curve": [float(c.mean()) for c in costs],
        "curve_changes": curve_changes(costs),
    }


# ---------------------------------------------------------------------- verdicts
def _verdict(key: str, holds: bool, text: str, **numbers: Any) -> dict:
    return {"key": key, "holds": bool(holds), "text": f"({key}) {text}: "
            + ("holds" if holds else "fails"), **numbers}


def verdicts(sc: dict) -> list[dict]:
    """The criteria on one scenario's numbers:
    (a) the median over all seeds x trials of the learned return is at most 5 % above PD's
        median (ratio <= 1.05; below PD is fine);
    (b) seeds whose every learned trial settled >= 0.9 x seeds;
    (c) the max learned overshoot over all seeds and trials <= 10 %;
    (d) seeds where learned beats init and beats passive by > 1 SE >= 0.9 x seeds;
    (e) seeds whose learning curve falls >= 0.8 x seeds;
    and, for a scenario other than the equal partner: (f) every learned trial settled,
    (g) the learned median is below passive's, (h) at most 5 % above PD's, or below PD's
    when PD does not settle every trial."""
    rows, base = sc["rows"], sc["baselines"]
    n = len(rows)
    learned = [r for res in sc["seeds"].values() for r in res["iterations"][-1]]
    med = float(np.median(_col(learned, "return")))
    pd_med = float(np.median(_col(base["pd"], "return")))
    pa_med = float(np.median(_col(base["passive"], "return")))
    ratio = med / pd_med if pd_med > 0 else float("inf")
    max_os = max(r["max_overshoot"] for r in rows)

    def seeds_where(key: str, k: int, share: float, what: str) -> dict:
        return _verdict(key, k >= share * n - 1e-9, f"{what}: {k} of {n} (criterion >= "
                        f"{share:g} x {n} = {share * n:g})", count=k, seeds=n)

    out = [
        _verdict("a", ratio <= PD_MARGIN, f"median learned return {med:.3f} vs PD's "
                 f"{pd_med:.3f} over all seeds x trials: ratio {ratio:.3f} (criterion: at "
                 f"most {PD_MARGIN:.2f}, i.e. within 5 % of PD or below)",
                 learned_median=med, pd_median=pd_med, ratio=ratio),
        seeds_where("b", sum(r["settled"] == r["n"] for r in rows), SETTLED_SHARE,
                    "seeds where every learned trial settled"),
        _verdict("c", max_os <= MAX_OVERSHOOT, f"max learned overshoot over all seeds "
                 f"{max_os:.1f} % (criterion <= {MAX_OVERSHOOT:g} %)", max_overshoot=max_os),
        seeds_where("d", sum(r["beats_init"] and r["beats_passive"] for r in rows),
                    BEATS_SHARE, "seeds where learned beats init and passive by > 1 SE"),
        seeds_where("e", sum(r["curve_falls"] for r in rows), CURVE_SHARE,
                    "seeds whose learning curve falls"),
    ]
    if not sc["equal_partner"]:
        out += _other_partner_verdicts(learned, base, med, pd_med, pa_med, ratio)
    return out


def _other_partner_verdicts(learned, base, med, pd_med, pa_med, ratio) -> list[dict]:
    settled = sum(r["settled"] for r in learned)
    pd_settles = all(r["settled"] for r in base["pd"])
    out = [
        _verdict("f", settled == len(learned), f"learned trials settled: {settled} of "
                 f"{len(learned)} (criterion: all)", settled=settled, trials=len(learned)),
        _verdict("g", med < pa_med, f"median learned return {med:.3f} below passive's "
                 f"{pa_med:.3f}", passive_median=pa_med),
    ]
    if pd_settles:
        out.append(_verdict("h", ratio <= PD_MARGIN, f"median learned return at most 5 % "
                            f"above PD's (ratio {ratio:.3f}; PD settled every trial)"))
    else:
        n_pd = sum(r["settled"] for r in base["pd"])
        out.append(_verdict("h", med < pd_med, f"median learned return {med:.3f} below PD's "
                            f"{pd_med:.3f} (PD settled {n_pd} of {len(base['pd'])} trials)"))
    return out


# ---------------------------------------------------------------------- markdown
TABLE_HEAD = ("| training seed | learned (final) | initialised-only | model LQR | PD | "
              "passive | learned settled | learned max overshoot (%) | force stops | beats init | "
              "beats passive | curve falls | learned cost per period by iteration | "
              "change by iteration (% of the previous +- paired SE) |")


def _yn(b: bool) -> str:
    return "yes" if b else "no"


def scenario_markdown(stem: str, sc: dict, config: str | None, step_time: float) -> str:
    """The scenario's table and verdict lines (the goal steps at step_time s)."""
    lines = [
        f"### {stem} (`{sc['path']}`)", "",
        f"{len(sc['rows'])} training seeds x {sc['trials']} trials (make_trials"
        f"({sc['trials']}, 0), goal step at {step_time:g} s), {sc['iterations']} iterations, "
        f"learning config `{config or 'defaults'}`. Returns: median over trials of the sum "
        "of c(s_k) after the step (lower is better); model LQR: the LQR of the last "
        "iteration's learned physics mean with Q's cost (learning/model_lqr.py, a baseline: "
        "the same model and cost as Q, solved exactly); cost per period: mean over trials of "
        "the mean c(s) after the step, per iteration's policy; force stops: learned + "
        "initialised-only trials.", "",
        TABLE_HEAD, "|" + "---|" * TABLE_HEAD.count(" | ") + "---|",
    ]
    for r in sc["rows"]:
        lines.append(
            f"| {r['seed']} | {r['learned_median']:.3f} | {r['init_median']:.3f} | "
            + ("n/a" if r["model_lqr_median"] is None else f"{r['model_lqr_median']:.3f}")
            + " | "
            f"{r['pd_median']:.3f} | {r['passive_median']:.3f} | {r['settled']}/{r['n']} | "
            f"{r['max_overshoot']:.1f} | {r['force_stops']} | {_yn(r['beats_init'])} | "
            f"{_yn(r['beats_passive'])} | {_yn(r['curve_falls'])} | "
            + " → ".join(f"{c:.4g}" for c in r["curve"]) + " | "
            + (", ".join(f"{m:+.2f} +- {e:.2f}" for m, e in r["curve_changes"]) or "n/a")
            + " |"
        )
    lines.append("")
    true = true_return_medians(sc)
    lines.append(
        f"True-state return (the same sum with the true ball's d, d_dot in place of the "
        f"estimate's; median over trials): learned {true['learned']:.3f} (all seeds), PD "
        f"{true['pd']:.3f}, passive {true['passive']:.3f}."
    )
    lines.append("")
    lines += [f"- {v['text']}" for v in sc["verdicts"]]
    return "\n".join(lines) + "\n"
