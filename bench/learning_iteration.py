"""One learning iteration's wall time (forward model fit + Q + simulated episodes) at 150
and 600 samples, and the cost of one Q update versus the number of Q points.

Part 1: Algorithm 1 (default LearningConfig: T = 160, E = 0, Q budget 1000, 2 x 60 sweeps) on a
station that replays transitions collected beforehand by the exploratory policy on the
simulated station (diagrams/sim_equal_partner.yaml, cached in out/bench_cache), so the
collection time is not counted. Iteration 0 has 150 samples, iteration 3 has 600.
Target: < 20 s per iteration.

Part 2: the Q operations at N Q points: "set targets" (one backup sweep's refit: the
quadratic mean and the GP's weights for new targets, no refactorisation) and "join" (the
novelty rule admits a point: Cholesky extension in place), against the peer "full refit per
update": set_data on the updated targets (Cholesky from scratch, O(N^3)). The slope of
log(time) over log(N) shows the order (2 vs 3). "first join" is the first of the joins
after the factorisation, which also grows the factor's buffer (GrowingCholesky: one O(N^2)
copy per 1.5x growth); the other columns are medians (refit: of every fourth repeat). The
sizes are measured round robin, one repeat of each size in turn.
Target: a join costs at most 4.5x more per doubling of N from 1000 to 4000 points (O(N^2)
is 4x), both sizes measured in the same run (from the smallest to the largest size when
1000 or 4000 is not among --sizes).

Usage: .venv/bin/python bench/learning_iteration.py [--sizes 250 500 1000 2000 4000]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _sim_data import sim_transitions  # noqa: E402

from drake_phri.gp import GaussianProcess  # noqa: E402
from drake_phri.learning.algorithm import Learner, LearnerState  # noqa: E402
from drake_phri.learning.config import config_from_dict  # noqa: E402
from drake_phri.learning.costs import QuadraticCost  # noqa: E402
from drake_phri.learning.data import Transitions  # noqa: E402
from drake_phri.learning.q_function import GPQFunction, QConfig  # noqa: E402
from drake_phri.learning.station import Station  # noqa: E402


class ReplayStation(Station):
    """Returns prepared collection runs in order (the policy is not run)."""

    def __init__(self, runs: list[Transitions]) -> None:
        self.runs = list(runs)

    def collect(self, policy, num_steps, *, seed=0, episode=0):
        return self.runs[episode]


def part_iterations() -> None:
    runs = sim_transitions(4)
    learner = Learner(config_from_dict({}), ReplayStation(runs))
    state = LearnerState()
    print("| iteration | samples | forward model s | Q update s | episodes s | total s | target |")
    print("|---|---|---|---|---|---|---|")
    for k in range(4):
        t0 = time.perf_counter()
        entry = learner.run_iteration(state)
        total = time.perf_counter() - t0 - entry["timings"]["collect"]
        t = entry["timings"]
        print(
            f"| {k} | {entry['total_data']} | {t['forward_model']:.2f} | {t['q_update']:.2f} | "
            f"{t['episodes']:.2f} | {total:.2f} | {'ok' if total < 20 else 'MISSED'} (< 20) |",
            flush=True,
        )


def _novel_point(q: GPQFunction, rng: np.random.Generator, k: int) -> np.ndarray:
    """A point the novelty rule lets join: a Q point moved 4 + 0.7 k input scales along x,
    far from every other point."""
    x = q.inputs[rng.integers(q.size)].copy()
    x[0] += (4.0 + 0.7 * k) * q.gp.coordinates_.x_scale[0]
    return x


def part_updates(sizes: list[int], repeats: int) -> None:
    runs = sim_transitions(int(np.ceil(max(sizes) / 150)) + 1)
    data = Transitions.concatenate(runs)
    cost = QuadraticCost()
    targets = cost(data.next_states)
    qs, peers, rngs = {}, {}, {}
    for n in sizes:
        q = GPQFunction(QConfig(budget=n + repeats + 5, n_restarts=0, max_fit_points=300))
        q.initialise(data.inputs[:n], targets[:n])
        qs[n], rngs[n] = q, np.random.default_rng(n)
        g = q.gp
        peers[n] = GaussianProcess(optimize=False)
        peers[n].set_hyperparameters(g.lengthscales_, g.signal_std_, g.noise_std_)
    # Round robin over the sizes, so that a change of the machine's load (other jobs on the
    # cores and the memory bus) falls on every size alike.
    t_re = {n: [] for n in sizes}
    t_join = {n: [] for n in sizes}
    t_full = {n: [] for n in sizes}
    for k in range(repeats):
        for n in sizes:
            q, rng = qs[n], rngs[n]
            y = q.targets * rng.uniform(0.9, 1.1, q.size)
            t0 = time.perf_counter()
            q.set_targets(y)
            t_re[n].append(time.perf_counter() - t0)
            x = _novel_point(q, rng, k)
            t0 = time.perf_counter()
            assert q.propose(x) == "joined"
            t_join[n].append(time.perf_counter() - t0)
            if k % 4 == 0:
                g = q.gp
                y = g.y_train_.copy()
                y[rng.integers(len(y))] = 0.1
                t0 = time.perf_counter()
                peers[n].set_data(g.X_train_, y)
                t_full[n].append(time.perf_counter() - t0)
    print(
        "\n| Q points | set targets ms | join ms | first join ms | full refit per update ms "
        "| refit / set targets | local slope set targets / join / refit |"
    )
    print("|---|---|---|---|---|---|---|")
    rows = []
    for n in sizes:
        re, jo, fu = (np.median(v[n]) * 1e3 for v in (t_re, t_join, t_full))
        rows.append((n, re, jo, fu))
        if len(rows) > 1:
            (n0, *a), (n1, *b) = rows[-2], rows[-1]
            sl = [np.log(y / x) / np.log(n1 / n0) for x, y in zip(a, b, strict=True)]
            local = " / ".join(f"{v:.2f}" for v in sl)
        else:
            local = "-"
        first = t_join[n][0] * 1e3
        print(
            f"| {n} | {re:.2f} | {jo:.2f} | {first:.2f} | {fu:.2f} | {fu / re:.1f} | {local} |",
            flush=True,
        )
    logn = np.log([r[0] for r in rows])
    for name, col in (("set targets", 1), ("join", 2), ("full refit", 3)):
        slope = np.polyfit(logn, np.log([r[col] for r in rows]), 1)[0]
        print(f"log-log slope {name}: {slope:.2f}")
    if len(rows) > 1:
        by_n = {r[0]: r for r in rows}
        lo, hi = (1000, 4000) if 1000 in by_n and 4000 in by_n else (rows[0][0], rows[-1][0])
        doublings = np.log2(hi / lo)
        for name, col, target in (("join", 2, 4.5), ("set targets", 1, None)):
            per = (by_n[hi][col] / by_n[lo][col]) ** (1.0 / doublings)
            verdict = "" if target is None else (
                f" (target <= {target}x: {'met' if per <= target else 'MISSED'})"
            )
            print(
                f"{name}: {by_n[hi][col] / by_n[lo][col]:.1f}x from {lo} to {hi} points, "
                f"{per:.2f}x per doubling{verdict}"
            )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[250, 500, 1000, 2000, 4000])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--skip-iterations", action="store_true")
    args = parser.parse_args()
    print(
        f"# {platform.platform()}, nproc {os.cpu_count()}, load {os.getloadavg()[0]:.1f}, "
        "BLAS 1 thread"
    )
    with threadpool_limits(1):
        if not args.skip_iterations:
            part_iterations()
        part_updates(args.sizes, args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
