"""QPolicySystem decision latency at 250 / 500 / 1000 Q points, p50 and p99.

Q: a GPQFunction initialised (immediate expected cost targets, hyperparameters by marginal
likelihood) on N state-action pairs collected by the exploratory policy on the simulated
station (diagrams/sim_equal_partner.yaml, cached in out/bench_cache). Decisions are timed
on held-out states from another collection run, through the Drake system (a
QPolicySystem's periodic update, evaluated with the system's discrete-update method, so the
timing is the decision itself and not the plant).

Rows, all in the same run on the same states:
  ours            UCBPolicy: analytic gradients, variance on the 256 nearest Q points
  ours, exact     the same with the variance on all N points (exact Q_UCB)
  FD-Rprop        the paper's way: the same iRprop+ and starts with central finite-difference
                  gradients of Q_UCB from drake_phri.gp's full predict (mean, std)
  FD-Rprop sklearn  the same finite differences on scikit-learn GaussianProcessRegressor
                  .predict(return_std=True) with the same kernel and hyperparameters
"gap" = mean over states of [Q_UCB(peer's action) - Q_UCB(row's action)] under the exact
Q_UCB (> 0: the row found better actions than FD-Rprop). Target: ours p99 < 5 ms.

Usage: .venv/bin/python bench/policy_latency.py [--sizes 250 500 1000] [--decisions 200]
"""

from __future__ import annotations

import argparse
import dataclasses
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
from drake_phri.learning.costs import QuadraticCost  # noqa: E402
from drake_phri.learning.data import Transitions  # noqa: E402
from drake_phri.learning.forward_model import ForwardModel  # noqa: E402
from drake_phri.learning.policy import UCBPolicy, UCBSettings  # noqa: E402
from drake_phri.learning.q_function import GPQFunction, QConfig  # noqa: E402
from drake_phri.learning.search import minimise_over_actions  # noqa: E402
from drake_phri.learning.station import Decision, Policy  # noqa: E402
from drake_phri.station.scenario import Scenario  # noqa: E402


class FDPolicy(Policy):
    """argmin Q_UCB by the same iRprop+ search with central finite-difference gradients."""

    def __init__(self, ucb: UCBPolicy, predict, h: float = 1e-5) -> None:
        self.ucb, self.predict, self.h = ucb, predict, h

    def objective(self, s: np.ndarray):
        u = self.ucb
        delta = u.settings.delta
        c = u.gp.coordinates_  # predict takes the GP's coordinates and returns its units

        def value(a: np.ndarray) -> np.ndarray:
            X = np.hstack([np.tile(s, (len(a), 1)), a])
            m, sd = self.predict(c.to_inputs(X))
            return m - delta * sd + u.mean(X) / c.y_scale

        def f(a: np.ndarray):
            a = np.atleast_2d(a)
            k, n = a.shape
            pts = [a]
            for j in range(n):
                for sign in (1.0, -1.0):
                    b = a.copy()
                    b[:, j] += sign * self.h
                    pts.append(b)
            v = value(np.vstack(pts)).reshape(1 + 2 * n, k)
            g = np.stack([(v[1 + 2 * j] - v[2 + 2 * j]) / (2 * self.h) for j in range(n)], 1)
            return v[0], g

        return f

    def decide(self, state, previous=None):
        a, _ = minimise_over_actions(
            self.objective(state), self.ucb.xi, self.ucb.settings.search, previous
        )
        return Decision(a)


def exact_objective(ucb: UCBPolicy, gp: GaussianProcess, s: np.ndarray, a: np.ndarray) -> float:
    """The search objective by `gp`, a plain GP in the policy GP's coordinates."""
    X = np.hstack([s, a])[None]
    c = ucb.gp.coordinates_
    m, sd = gp.predict(c.to_inputs(X), return_std=True)
    return float(m[0] - ucb.settings.delta * sd[0] + ucb.mean(X)[0] / c.y_scale)


def time_system(policy: Policy, states: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Times the QPolicySystem's discrete update (the decision) at each state."""
    from drake_phri.systems.q_policy_system import QPolicySystem

    system = QPolicySystem(policy, Scenario().control_period)
    context = system.CreateDefaultContext()
    port = system.GetInputPort("state")
    times, actions = [], []
    policy.reset()
    for s in states:
        port.FixValue(context, s)
        t0 = time.perf_counter()
        values = system.EvalUniquePeriodicDiscreteUpdate(context)
        times.append(time.perf_counter() - t0)
        context.SetDiscreteState(values)
        actions.append(np.array(values.get_vector(0).CopyToVector()))
    return np.array(times), actions


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[250, 500, 1000])
    parser.add_argument("--decisions", type=int, default=200)
    parser.add_argument("--peer-decisions", type=int, default=40)
    args = parser.parse_args()
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    n_max = max(args.sizes)
    runs = sim_transitions(int(np.ceil(n_max / 150)) + 1)
    held_out = runs[-1]
    data = Transitions.concatenate(runs[:-1])
    rng = np.random.default_rng(0)
    states = held_out.states[rng.choice(len(held_out), args.decisions, replace=True)]
    cost = QuadraticCost()
    print(
        f"# {platform.platform()}, nproc {os.cpu_count()}, load {os.getloadavg()[0]:.1f}, "
        f"BLAS 1 thread; {len(data)} training rows, {args.decisions} decisions "
        f"({args.peer_decisions} for the finite-difference peers)"
    )
    print("| Q points | method | p50 ms | p99 ms | mean ms | p99 / ours | gap vs FD-Rprop |")
    print("|---|---|---|---|---|---|---|")
    with threadpool_limits(1):
        fm = ForwardModel().fit(
            data.__class__(data.states[:600], data.actions[:600], data.next_states[:600])
        )
        mu, cov = fm.predict_batch(data.states, data.actions)
        targets = cost.expected(mu, cov)
        for n in args.sizes:
            q = GPQFunction(QConfig(budget=n, n_restarts=0, max_fit_points=400))
            q.initialise(data.inputs, targets)
            ours = UCBPolicy.from_q(q)
            exact = UCBPolicy.from_q(q, dataclasses.replace(UCBSettings(), max_variance_points=n))
            g = ours.gp
            gp = GaussianProcess(optimize=False)  # the same GP on its coordinates' data as is
            gp.set_hyperparameters(g.lengthscales_, g.signal_std_, g.noise_std_)
            gp.set_data(g.X_train_, g.y_train_)
            kern = ConstantKernel(gp.signal_std_**2, "fixed") * RBF(gp.lengthscales_, "fixed")
            skl = GaussianProcessRegressor(
                kern, alpha=gp.noise_std_**2 + gp.jitter_, optimizer=None
            ).fit(gp.X_train_, gp.y_train_)
            fd = FDPolicy(ours, lambda Z, gp=gp: gp.predict(Z, return_std=True))
            fd_skl = FDPolicy(ours, lambda Z, skl=skl: skl.predict(Z, return_std=True))
            rows = {}
            for name, pol, k in (
                ("ours", ours, args.decisions),
                ("ours, exact variance", exact, args.decisions),
                ("FD-Rprop (drake_phri.gp)", fd, args.peer_decisions),
                ("FD-Rprop (sklearn)", fd_skl, args.peer_decisions),
            ):
                rows[name] = time_system(pol, states[:k])
            ref_actions = rows["FD-Rprop (drake_phri.gp)"][1]
            k = args.peer_decisions
            ref_val = [
                exact_objective(ours, gp, s, a)
                for s, a in zip(states[:k], ref_actions, strict=True)
            ]
            p99_ours = np.percentile(rows["ours"][0], 99)
            for name, (t, acts) in rows.items():
                val = [
                    exact_objective(ours, gp, s, a)
                    for s, a in zip(states[:k], acts[:k], strict=True)
                ]
                gap = np.mean(np.array(ref_val) - np.array(val)) * q.model.objective_scale
                p50, p99 = np.percentile(t, 50) * 1e3, np.percentile(t, 99) * 1e3
                print(
                    f"| {n} | {name} | {p50:.2f} | {p99:.2f} | {t.mean() * 1e3:.2f} | "
                    f"{p99 / (p99_ours * 1e3):.1f} | {gap:+.2e} |",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
