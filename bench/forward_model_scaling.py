"""The forward model at growing N: its sparse GPs (Titsias' bound, M inducing inputs) beside
its exact GPs, in the same run, wherever the exact GPs still fit in memory.

Data: exploration runs of 150 periods on diagrams/sim_equal_partner.yaml (bench/_sim_data.py,
cached in out/bench_cache; collected on first use, about 2 s a run): the first N transitions
of the training seed's runs train, 16 runs of another seed (2,400 transitions) are held out.

Per N and model (`ForwardModel(ForwardModelConfig(sparse_above=...))` forced to one kind):
- refit s: ForwardModel.fit from scratch (physics mean, hyperparameters, posterior), cold;
  "warm s" (sparse): the same fit started from the previous size's sparse model, as the
  training's refits start (warm_start);
- MiB held: what the fit allocated and the fitted model still holds (tracemalloc, a second
  fit), and its peak during the fit;
- predict ms: ForwardModel.predict of one state and action, mean and covariance (median of
  50 calls);
- load s: ForwardModel.load of the saved file (median of 3; the exact model refactorises);
- held-out SMSE per output and the share of held-out changes within 2 sigma (coverage).

Targets (at N = 14,400: refit <= 10 s, <= 1 GiB held after the fit, one prediction <= 5 ms,
load <= 2 s; N = 28,800 runs; SMSE per output within 5 % of the exact GPs' (or below) at
N = 2,000, 4,000 and 8,000, with the 2-sigma coverage of every output in [0.90, 0.98]):
printed with the ratios sparse / exact. BLAS runs with --blas-threads (1) threads
(threadpoolctl), as in the other benches.

Usage: .venv/bin/python bench/forward_model_scaling.py [--sizes 2000 4000 8000 14400 28800]
       [--exact-max 8000] [--inducing 512] [--blas-threads 1]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
import tracemalloc
import warnings
from dataclasses import replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _sim_data import sim_transitions  # noqa: E402

from drake_phri.learning.data import Transitions  # noqa: E402
from drake_phri.learning.forward_model import ForwardModel, ForwardModelConfig  # noqa: E402
from drake_phri.learning.vectors import MODELLED, STATE_NAMES  # noqa: E402

STEPS = 150  # periods per collection run
HELD_OUT_RUNS = 16
OUTPUTS = [STATE_NAMES[i] for i in MODELLED]
MIB = 2.0**20


def _rows(data: Transitions, n: int) -> Transitions:
    return Transitions(data.states[:n], data.actions[:n], data.next_states[:n], data.episode[:n])


def load_data(n_max: int, seed: int) -> tuple[Transitions, Transitions]:
    runs = -(-n_max // STEPS)
    train = Transitions.concatenate(sim_transitions(runs, STEPS, seed))
    held = Transitions.concatenate(sim_transitions(HELD_OUT_RUNS, STEPS, seed + 1))
    return _rows(train, n_max), held


def config_for(kind: str, n: int, m: int) -> ForwardModelConfig:
    """The default settings with the switch forced to `kind` at N = n."""
    base = ForwardModelConfig(inducing_points=m)
    return replace(base, sparse_above=max(2, n - 1) if kind == "sparse" else n)


def held_bytes(config: ForwardModelConfig, data: Transitions) -> tuple[float, float]:
    """(MiB the fitted model holds of what its fit allocated, the fit's peak MiB)."""
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    model = ForwardModel(config).fit(data)
    held, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert model.is_fitted
    return (held - before) / MIB, (peak - before) / MIB


def measure(kind: str, config: ForwardModelConfig, data: Transitions, held: Transitions,
            warm_from: ForwardModel | None) -> tuple[dict, ForwardModel]:
    name = kind if kind == "exact" else f"sparse M={config.inducing_points}"
    row = {"N": len(data), "model": name}
    t0 = time.perf_counter()
    fm = ForwardModel(config).fit(data)
    row["refit"] = time.perf_counter() - t0
    assert fm.sparse == (kind == "sparse")
    if warm_from is not None:
        t0 = time.perf_counter()
        warm_from.config = config
        warm_from.fit(data)
        row["warm"] = time.perf_counter() - t0
    row["held_mib"], row["peak_mib"] = held_bytes(config, data)
    s, a = held.states[7], held.actions[7]
    times = []
    for _ in range(50):
        t0 = time.perf_counter()
        fm.predict(s, a)
        times.append(time.perf_counter() - t0)
    row["predict_ms"] = 1e3 * float(np.median(times))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fm.npz"
        fm.save(path)
        row["file_mib"] = path.stat().st_size / MIB
        loads = []
        for _ in range(3 if kind == "sparse" else 1):
            t0 = time.perf_counter()
            ForwardModel.load(path)
            loads.append(time.perf_counter() - t0)
        row["load"] = float(np.median(loads))
    dY = held.next_states[:, MODELLED] - held.states[:, MODELLED]
    mean, var = fm.predict_change(held.states, held.actions)
    row["smse"] = np.mean((dY - mean) ** 2, axis=0) / np.var(dY, axis=0)
    row["coverage"] = np.mean(np.abs(dY - mean) <= 2.0 * np.sqrt(var), axis=0)
    return row, fm


def _f(v, fmt: str) -> str:
    return "" if v is None else format(v, fmt)


def print_tables(rows: list[dict]) -> None:
    print("| N | model | refit s | warm s | MiB held | peak MiB | predict ms | file MiB | "
          "load s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['N']} | {r['model']} | {r['refit']:.2f} | {_f(r.get('warm'), '.2f')} | "
              f"{r['held_mib']:.1f} | {r['peak_mib']:.0f} | {r['predict_ms']:.2f} | "
              f"{r['file_mib']:.1f} | {r['load']:.3f} |")
    print()
    names = " | ".join(OUTPUTS)
    print(f"| N | model | SMSE {names} | 2-sigma coverage {names} |")
    print("|---|---|" + "---|" * 2 * len(OUTPUTS))
    for r in rows:
        smse = " | ".join(f"{v:.4f}" for v in r["smse"])
        cov = " | ".join(f"{v:.3f}" for v in r["coverage"])
        print(f"| {r['N']} | {r['model']} | {smse} | {cov} |")


def print_ratios(rows: list[dict]) -> None:
    print("\nsparse / exact in the same run:")
    exact = {r["N"]: r for r in rows if r["model"] == "exact"}
    for r in rows:
        e = exact.get(r["N"])
        if r["model"] == "exact" or e is None:
            continue
        ratio = r["smse"] / e["smse"]
        print(f"  N {r['N']} {r['model']}: refit {r['refit'] / e['refit']:.3f}, held memory "
              f"{r['held_mib'] / e['held_mib']:.4f}, peak {r['peak_mib'] / e['peak_mib']:.3f}, "
              f"predict {r['predict_ms'] / e['predict_ms']:.3f}, load {r['load'] / e['load']:.4f}"
              f"; SMSE per output " + ", ".join(f"{v:.3f}" for v in ratio))


def print_verdicts(rows: list[dict]) -> None:
    print("\ntargets:")
    exact = {r["N"]: r for r in rows if r["model"] == "exact"}
    for r in rows:
        if r["model"] == "exact":
            continue
        if r["N"] == 14400:
            checks = [("refit <= 10 s", r["refit"] <= 10.0), ("<= 1 GiB held",
                      r["held_mib"] <= 1024.0), ("predict <= 5 ms", r["predict_ms"] <= 5.0),
                      ("load <= 2 s", r["load"] <= 2.0)]
            for name, ok in checks:
                print(f"  N 14400 {r['model']}: {name}: {'holds' if ok else 'FAILS'}")
        if r["N"] == 28800:
            print(f"  N 28800 {r['model']}: runs: holds (refit {r['refit']:.1f} s)")
        e = exact.get(r["N"])
        if r["N"] in (2000, 4000, 8000) and e is not None:
            ratio = r["smse"] / e["smse"]
            bad = [n for n, v in zip(OUTPUTS, ratio, strict=True) if v > 1.05]
            print(f"  N {r['N']} {r['model']}: SMSE within 5 % of the exact GPs' (or below): "
                  + ("holds" if not bad else "FAILS for " + ", ".join(bad))
                  + f" (ratios {', '.join(f'{v:.3f}' for v in ratio)})")
        cov = r["coverage"]
        ok = bool(np.all((cov >= 0.90) & (cov <= 0.98)))
        print(f"  N {r['N']} {r['model']}: 2-sigma coverage in [0.90, 0.98]: "
              f"{'holds' if ok else 'FAILS'} ({cov.min():.3f}-{cov.max():.3f})")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[2000, 4000, 8000, 14400, 28800])
    p.add_argument("--exact-max", type=int, default=8000, help="largest N of the exact GPs")
    p.add_argument("--inducing", type=int, nargs="+",
                   default=[ForwardModelConfig().inducing_points])
    p.add_argument("--blas-threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0, help="the training runs' seed")
    args = p.parse_args()
    warnings.simplefilter("ignore")  # hyperparameters at the forward model's given bounds
    print(f"# forward_model_scaling, {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load "
          f"{os.getloadavg()[0]:.2f}, BLAS threads {args.blas_threads}")
    train, held = load_data(max(args.sizes), args.seed)
    rows = []
    previous: dict[int, ForwardModel] = {}
    with threadpool_limits(args.blas_threads):
        for n in sorted(args.sizes):
            data = _rows(train, n)
            if n <= args.exact_max:
                row, _ = measure("exact", config_for("exact", n, 512), data, held, None)
                rows.append(row)
                print(f"  N {n} exact: refit {row['refit']:.1f} s", flush=True)
            for m in args.inducing:
                row, fm = measure("sparse", config_for("sparse", n, m), data, held,
                                  previous.get(m))
                previous[m] = fm
                rows.append(row)
                print(f"  N {n} sparse M={m}: refit {row['refit']:.1f} s", flush=True)
    print(f"(load {os.getloadavg()[0]:.2f} at the end)\n")
    print_tables(rows)
    print_ratios(rows)
    print_verdicts(rows)


if __name__ == "__main__":
    main()
