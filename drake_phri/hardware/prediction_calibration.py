"""The forward model's online calibration and the partner monitor's events, from a log.

The share of the outcomes s_k that fell within 1 and 2 predicted stds of the forward
model's one-period-ahead prediction (made at t_{k-1}), per modelled entry (x, z, theta,
d, d_dot, tau; delta_d is d's and steps with the goal) and overall (every entry's
outcomes pooled). A calibrated Gaussian prediction gives 68.3 % and 95.4 %. Rows compare
where the entry's prediction, std and outcome are finite and the SafetyFilter did not
stop at t_{k-1} or t_k (the period's command was then not the one predicted from; the
training drops those periods too: collection.executed_actions).

Both logs hold the prediction beside its outcome: the simulated closed loop's
(ClosedLoop.log: s, predicted_mean, predicted_std, safety_status) and the run-hardware
log's arrays (states, predicted_mean, predicted_std, safety_status). `drake-phri
evaluate` and `drake-phri run-hardware` print `format_calibration`; evaluate's --out
holds `Calibration.as_dict()`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from drake_phri.learning.vectors import MODELLED, STATE_NAMES
from drake_phri.systems.safety_filter import SafetyStatus

GAUSSIAN_WITHIN = {1: 0.682689492137, 2: 0.954499736104}  # P(|N(0,1)| <= k)
SOURCE = "forward_model"  # the run log's events of the monitor


@dataclass(frozen=True)
class Calibration:
    """Counts per entry: outcomes compared (n) and those within 1 and 2 sigma."""

    entries: tuple[str, ...]
    n: np.ndarray  # (E,) int
    within_1: np.ndarray  # (E,) int
    within_2: np.ndarray  # (E,) int

    def share(self, sigmas: int) -> np.ndarray:
        """(E,) the share within `sigmas` (1 or 2) per entry; nan where n = 0."""
        within = self.within_1 if sigmas == 1 else self.within_2
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.n > 0, within / np.maximum(self.n, 1), np.nan)

    def overall(self, sigmas: int) -> float:
        """The share within `sigmas` over every entry's outcomes; nan when none."""
        within = self.within_1 if sigmas == 1 else self.within_2
        total = int(self.n.sum())
        return float(within.sum() / total) if total else float("nan")

    def merge(self, other: Calibration) -> Calibration:
        """The counts of both (the same entries)."""
        if other.entries != self.entries:
            raise ValueError("Calibration.merge: other entries")
        return Calibration(self.entries, self.n + other.n, self.within_1 + other.within_1,
                           self.within_2 + other.within_2)

    def as_dict(self) -> dict:
        """JSON-ready: per entry and overall, n and the shares within 1 and 2 sigma."""
        s1, s2 = self.share(1), self.share(2)
        return {
            "entries": {
                name: {"n": int(self.n[i]), "within_1_sigma": float(s1[i]),
                       "within_2_sigma": float(s2[i])}
                for i, name in enumerate(self.entries)
            },
            "overall": {"n": int(self.n.sum()), "within_1_sigma": self.overall(1),
                        "within_2_sigma": self.overall(2)},
            "gaussian": {"within_1_sigma": GAUSSIAN_WITHIN[1],
                         "within_2_sigma": GAUSSIAN_WITHIN[2]},
        }


def calibration(
    states: np.ndarray,
    predicted_mean: np.ndarray,
    predicted_std: np.ndarray,
    safety_status: np.ndarray | None = None,
    entries: Sequence[int] = MODELLED,
) -> Calibration:
    """Counts of row k's outcome states[k] against its prediction predicted_*[k] (N, 7
    each), per entry of `entries` (indices of s); safety_status (N,): rows k with a stop
    at k - 1 or k are left out (row 0 is compared when its prediction is finite)."""
    idx = list(entries)
    s = np.asarray(states, dtype=float).reshape(-1, len(STATE_NAMES))[:, idx]
    m = np.asarray(predicted_mean, dtype=float).reshape(-1, len(STATE_NAMES))[:, idx]
    sd = np.asarray(predicted_std, dtype=float).reshape(-1, len(STATE_NAMES))[:, idx]
    if not s.shape == m.shape == sd.shape:
        raise ValueError(f"calibration: states {s.shape}, mean {m.shape}, std {sd.shape}")
    ok = np.isfinite(s) & np.isfinite(m) & np.isfinite(sd)
    if safety_status is not None:
        stop = np.asarray(safety_status, dtype=float).reshape(-1) >= SafetyStatus.NON_FINITE
        stopped = stop | np.concatenate([[False], stop[:-1]])
        ok &= ~stopped[:, None]
    err = np.where(ok, np.abs(s - m), np.inf)
    sd = np.where(ok, sd, 0.0)
    return Calibration(
        tuple(STATE_NAMES[i] for i in idx),
        ok.sum(axis=0),
        (ok & (err <= sd)).sum(axis=0),
        (ok & (err <= 2.0 * sd)).sum(axis=0),
    )


def log_calibration(log: dict) -> Calibration | None:
    """calibration() of a closed-loop log (ClosedLoop.log) or a run-hardware log's arrays
    (load_hardware_log); None when the log holds no prediction."""
    if "predicted_mean" not in log:
        return None
    states = log["s"] if "s" in log else log["states"]
    return calibration(states, log["predicted_mean"], log["predicted_std"],
                       log.get("safety_status"))


def monitor_fired_at(log: dict) -> float:
    """The time (s) of the first row whose partner_changed is 1; nan when none (or no
    monitor in the log)."""
    flag = np.asarray(log.get("partner_changed", []), dtype=float).reshape(-1)
    fired = np.flatnonzero(flag > 0.5)
    return float(np.asarray(log["t"]).reshape(-1)[fired[0]]) if fired.size else float("nan")


def format_calibration(rows: dict[str, Calibration]) -> str:
    """A table: per name (e.g. a controller), the share within 1 / 2 sigma per entry and
    overall, and how many outcomes."""
    entries = next(iter(rows.values())).entries
    head = f"{'':12s}" + "".join(f"{e:>12s}" for e in (*entries, "overall")) + f"{'n':>8s}"
    lines = [
        "forward model: outcomes within 1 / 2 sigma of the one-period-ahead prediction "
        f"(a calibrated Gaussian: {GAUSSIAN_WITHIN[1]:.3f} / {GAUSSIAN_WITHIN[2]:.3f})",
        head,
    ]
    for name, c in rows.items():
        s1, s2 = c.share(1), c.share(2)
        cells = [f"{a:.2f}/{b:.2f}" for a, b in zip(s1, s2, strict=True)]
        cells.append(f"{c.overall(1):.2f}/{c.overall(2):.2f}")
        lines.append(f"{name:12s}" + "".join(f"{x:>12s}" for x in cells) + f"{int(c.n.sum()):>8d}")
    return "\n".join(lines)
