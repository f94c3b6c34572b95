"""GP fit: drake_phri.gp vs scikit-learn on the same data, kernel, bounds and restarts.

Kernel: SE-ARD + white noise (scikit-learn: ConstantKernel * RBF(ARD) + WhiteKernel) with the
same hyperparameter bounds. Data: scikit-learn's diabetes set (442 x 10, seeded 80/20 split)
and synthetic dynamics data (D = 10 like the forward-model input [s, a]) at several N.
X and y are standardised with the training statistics for both libraries.
Prints: N, fit time ours / sklearn / ratio, both log marginal likelihoods, test RMSE and
negative log predictive density (NLPD, noisy predictive) for both.
Target: ratio <= 0.25 at N >= 500 with LML(ours) >= LML(sklearn) - 0.5.

Both libraries run with the same number of restarts: --restarts (2) below N = --large-n (2000)
and --large-restarts (0) from there on, so that the whole bench stays under about 10 minutes
on 2 cores (scikit-learn needs several minutes per optimiser run at N = 2000). BLAS runs with
--blas-threads (1) threads for both libraries (threadpoolctl), which on a small shared machine
is faster and much steadier than letting NumPy's and SciPy's separate OpenBLAS pools compete.

Usage: .venv/bin/python bench/gp_vs_sklearn.py [--sizes 150 500 1000 2000] [--restarts 2]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import warnings
from datetime import datetime, timezone

import numpy as np
from sklearn.datasets import load_diabetes
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C
from threadpoolctl import threadpool_limits

from drake_phri.gp import GaussianProcess

LENGTHSCALE_BOUNDS = (1e-2, 1e3)
SIGNAL_STD_BOUNDS = (1e-3, 1e3)
NOISE_STD_BOUNDS = (1e-4, 1e2)


def synthetic_dynamics(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Smooth nonlinear map of a 10-vector [s (7), a (3)] plus Gaussian noise (std 0.05)."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1.0, 1.0, size=(n, 10))
    s, a = X[:, :7], X[:, 7:]
    f = (
        np.sin(2.0 * s[:, 0] + a[:, 0])
        + 0.5 * s[:, 1] * a[:, 1]
        + np.tanh(1.5 * (s[:, 3] - s[:, 4]))
        + 0.3 * np.cos(3.0 * s[:, 5]) * a[:, 2]
        + 0.2 * s[:, 2] ** 2
    )
    return X, f + 0.05 * rng.standard_normal(n)


def standardise(Xtr, ytr, Xte, yte):
    mx, sx = Xtr.mean(0), Xtr.std(0)
    sx[sx == 0] = 1.0
    my, sy = ytr.mean(), ytr.std()
    return (Xtr - mx) / sx, (ytr - my) / sy, (Xte - mx) / sx, (yte - my) / sy


def nlpd(y, mean, std) -> float:
    var = std**2
    return float(np.mean(0.5 * np.log(2 * np.pi * var) + 0.5 * (y - mean) ** 2 / var))


def fit_ours(X, y, restarts):
    gp = GaussianProcess(
        n_restarts=restarts,
        seed=0,
        lengthscale_bounds=LENGTHSCALE_BOUNDS,
        signal_std_bounds=SIGNAL_STD_BOUNDS,
        noise_std_bounds=NOISE_STD_BOUNDS,
    )
    t0 = time.perf_counter()
    gp.fit(X, y)
    return gp, time.perf_counter() - t0


def fit_sklearn(X, y, restarts):
    d = X.shape[1]
    kernel = C(1.0, tuple(b**2 for b in SIGNAL_STD_BOUNDS)) * RBF(
        np.ones(d), LENGTHSCALE_BOUNDS
    ) + WhiteKernel(1.0, tuple(b**2 for b in NOISE_STD_BOUNDS))
    sk = GaussianProcessRegressor(kernel, n_restarts_optimizer=restarts, random_state=0)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        sk.fit(X, y)
    return sk, time.perf_counter() - t0


def run_case(name, Xtr, ytr, Xte, yte, restarts):
    Xtr, ytr, Xte, yte = standardise(Xtr, ytr, Xte, yte)
    gp, t_ours = fit_ours(Xtr, ytr, restarts)
    sk, t_sk = fit_sklearn(Xtr, ytr, restarts)
    m1, s1 = gp.predict(Xte, return_std=True, include_noise=True)
    m2, s2 = sk.predict(Xte, return_std=True)
    row = {
        "case": name,
        "N": Xtr.shape[0],
        "restarts": restarts,
        "t_ours": t_ours,
        "t_sk": t_sk,
        "ratio": t_ours / t_sk,
        "lml_ours": gp.log_marginal_likelihood_,
        "lml_sk": sk.log_marginal_likelihood_value_,
        "rmse_ours": float(np.sqrt(np.mean((m1 - yte) ** 2))),
        "rmse_sk": float(np.sqrt(np.mean((m2 - yte) ** 2))),
        "nlpd_ours": nlpd(yte, m1, s1),
        "nlpd_sk": nlpd(yte, m2, s2),
        "iters_ours": sum(r["n_iterations"] for r in gp.optimizer_runs_),
    }
    row["ok"] = (row["N"] < 500) or (
        row["ratio"] <= 0.25 and row["lml_ours"] >= row["lml_sk"] - 0.5
    )
    return row


HEADER = (
    "| data | N | restarts | fit ours (s) | fit sklearn (s) | ratio | LML ours | LML sklearn "
    "| RMSE ours | RMSE sklearn | NLPD ours | NLPD sklearn | target |"
)


def format_row(r) -> str:
    target = "-" if r["N"] < 500 else ("met" if r["ok"] else "MISSED")
    return (
        f"| {r['case']} | {r['N']} | {r['restarts']} | {r['t_ours']:.2f} | {r['t_sk']:.2f} "
        f"| {r['ratio']:.3f} "
        f"| {r['lml_ours']:.2f} | {r['lml_sk']:.2f} | {r['rmse_ours']:.4f} "
        f"| {r['rmse_sk']:.4f} | {r['nlpd_ours']:.3f} | {r['nlpd_sk']:.3f} | {target} |"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[150, 500, 1000, 2000])
    parser.add_argument("--restarts", type=int, default=2)
    parser.add_argument("--large-n", type=int, default=2000)
    parser.add_argument("--large-restarts", type=int, default=0)
    parser.add_argument("--blas-threads", type=int, default=1)
    parser.add_argument("--no-diabetes", action="store_true")
    args = parser.parse_args()
    with threadpool_limits(limits=args.blas_threads):
        return run(args)


def run(args) -> int:
    print(f"date: {datetime.now(timezone.utc).isoformat(timespec='seconds')}")
    print(f"machine: {' '.join(platform.uname())}; nproc {os.cpu_count()}")
    print(f"load average at start: {os.getloadavg()}; BLAS threads: {args.blas_threads}")
    print("restarts = extra optimiser runs after the first, the same for both libraries")
    print(HEADER)
    print("|" + "---|" * 13)
    rows = []
    if not args.no_diabetes:
        X, y = load_diabetes(return_X_y=True)
        perm = np.random.default_rng(0).permutation(X.shape[0])
        ntr = int(0.8 * X.shape[0])
        tr, te = perm[:ntr], perm[ntr:]
        rows.append(run_case("diabetes", X[tr], y[tr], X[te], y[te], args.restarts))
        print(format_row(rows[-1]), flush=True)
    for n in args.sizes:
        Xtr, ytr = synthetic_dynamics(n, seed=n)
        Xte, yte = synthetic_dynamics(500, seed=10_000 + n)
        restarts = args.restarts if n < args.large_n else args.large_restarts
        rows.append(run_case("synthetic", Xtr, ytr, Xte, yte, restarts))
        print(format_row(rows[-1]), flush=True)
    missed = [r for r in rows if not r["ok"]]
    print(f"target met for {len(rows) - len(missed)} of {len(rows)} rows")
    print(f"load average at end: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
