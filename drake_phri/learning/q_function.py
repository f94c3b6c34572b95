"""The GP Q-function: a GP over [s, a] with a known prior mean and a bounded budget of points.

Prior mean (our improvement; `QConfig.prior`): "zero" is the paper's zero-mean GP. The
default "state_cost" gives Q the prior mean m0(s, a) = c(s + T [a, 0]) / (1 - gamma)
(q_prior.py): the discounted cost of staying for ever where the command's pose change
over T = `prior_period` leads (T = 0: the cost of staying in s), and the GP models the
residual Q - m0. The action changes Q by a small fraction of Q's range over the states
(one control period moves the ball little), and a zero-mean GP spends its fit on the
large state-dependent part; the residual keeps the state-dependent part of the range out
of the GP. Away from the data Q falls back to m0 instead of 0 (a zero mean makes
unexplored actions look free), and m0 carries the cost's pose term (costs.py) exactly,
also as a function of the action. m0 is known in closed form, also in expectation, with
its action gradient, so every search over actions minimises the GP part plus m0.

Coordinates: the GP sees inputs x / input_scale (per-column scale, refreshed at each
hyperparameter refit from the current points' spread) and targets (Q - m0) / target_scale
(the RMS of the residuals at the refit). Only scaling, no shift.

Update (model-based Q-learning, as in the paper):
  Q(s, a) <- E[c(s')] + gamma min_a' E[Q(s', a')],  s' ~ N(mu, Sigma) from the forward model,
with E[c] in closed form (QuadraticCost.expected) and E[Q(s', a')] in closed form (the
expected SE kernel with input covariance diag(Sigma, 0), see action_slice.py), minimised
over a' by the iRprop+ action search with analytic gradients. Ours: with
`backup_pessimism` k > 0 (default 1) the minimised function is E[Q(s', a')] + k sigma(mean
s', a'), a pessimistic backup against the optimism of a min over noisy estimates.

Budget and novelty rule (our improvement over refitting the GP after every update): a new
(x, value) with predictive variance v(x) of the latent Q (relative to sf^2):
  - v(x) / sf^2 > novelty_threshold and fewer than `budget` points: x joins (O(N^2)
    Cholesky extension);
  - v(x) / sf^2 > novelty_threshold and the budget is full: the nearest point (distance in
    lengthscales) is replaced by (x, value) (O(N^2) Cholesky delete + insert);
  - otherwise x is well covered: the nearest point's target is refreshed (O(N^2)
    triangular solves, no refactorisation) with the backup computed at that point's own
    input (when the caller passes the backup as a function), so targets never drift away
    from their inputs.
Hyperparameters are refit (marginal likelihood, O(N^3)) once per iteration by `refit`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from drake_phri.gp import GaussianProcess
from drake_phri.learning import artifacts
from drake_phri.learning.action_slice import ActionSlice, SEARDModel
from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.q_prior import QPrior
from drake_phri.learning.search import SearchSettings, minimise_over_actions
from drake_phri.learning.vectors import INPUT_DIM, STATE_DIM

KIND = "q_function"


@dataclass
class QConfig:
    """Settings of the GP Q-function (bounds in scaled units)."""

    budget: int = 600
    novelty_threshold: float = 0.05
    n_restarts: int = 1
    max_fit_points: int = 400  # hyperparameters from a seeded subset at most this big
    max_iter: int = 200
    lengthscale_bounds: tuple[float, float] = (0.1, 100.0)
    signal_std_bounds: tuple[float, float] = (1e-2, 100.0)
    noise_std_bounds: tuple[float, float] = (1e-3, 1.0)
    prune: float = 1e-12  # ActionSlice pruning level (relative kernel value)
    prior: str = "state_cost"  # "state_cost": prior mean (q_prior.py); "zero": the paper's
    # s: the state_cost prior takes c at the pose the command reaches after this long (the
    # control period; must equal the scenario's); 0 = c(s) / (1 - gamma) at s itself.
    prior_period: float = 0.25
    # Ours (0 = the paper's min_a' E[Q]): the backup takes min_a' E[Q(s', a')] + k sigma,
    # sigma = Q's latent std at the mean next state (on its 128 nearest points, an upper
    # bound beyond that), so thinly covered regions do not look good through a min over
    # noisy estimates. With k = 1 the trained policy met the acceptance criterion at 4 of 6
    # training seeds, with k = 0 at 2 of 6 (docs/learning.md).
    backup_pessimism: float = 1.0


def _safe_scale(X: np.ndarray) -> np.ndarray:
    s = X.std(axis=0)
    return np.where(s > 1e-9, s, 1.0)


class GPQFunction:
    """Q(s, a) as a GP; see the module docstring for the prior mean, the update and the budget."""

    def __init__(
        self,
        config: QConfig | None = None,
        seed: int = 0,
        cost: QuadraticCost | None = None,
        gamma: float = 0.2,
    ) -> None:
        self.config = config or QConfig()
        if self.config.prior not in ("state_cost", "zero"):
            raise ValueError(f"q.prior must be 'state_cost' or 'zero', got {self.config.prior!r}")
        self.seed = int(seed)
        self.gp: GaussianProcess | None = None
        self.input_scale = np.ones(INPUT_DIM)
        self.target_scale = 1.0
        self.counts = {"joined": 0, "replaced": 0, "retargeted": 0}
        self.last_value = float("nan")  # the target the last update wrote
        gain = 1.0 / (1.0 - gamma) if self.config.prior == "state_cost" else 0.0
        cost = cost if cost is not None else QuadraticCost()
        self.prior = QPrior(cost, gain, self.config.prior_period)

    @property
    def prior_cost(self) -> QuadraticCost:
        """The cost Q was built with (its prior's; also with the zero prior)."""
        return self.prior.cost

    def prior_mean(self, inputs: np.ndarray) -> np.ndarray | float:
        """m0(s, a) (q_prior.py) at raw [s, a] (10,) or (N, 10)."""
        return self.prior(inputs)

    # ------------------------------------------------------------------ set-up
    def _new_gp(self, seed: int) -> GaussianProcess:
        c = self.config
        return GaussianProcess(
            n_restarts=c.n_restarts,
            seed=seed,
            lengthscale_bounds=tuple(c.lengthscale_bounds),
            signal_std_bounds=tuple(c.signal_std_bounds),
            noise_std_bounds=tuple(c.noise_std_bounds),
            optimize=True,
            max_iter=c.max_iter,
        )

    @property
    def size(self) -> int:
        return 0 if self.gp is None else int(self.gp.X_train_.shape[0])

    @property
    def inputs(self) -> np.ndarray:
        """The Q points [s, a] (N, 10) in raw units."""
        return self.gp.X_train_ * self.input_scale

    @property
    def targets(self) -> np.ndarray:
        """The Q targets (N,) in cost units (residual + prior mean)."""
        return self.residuals + self.prior_mean(self.inputs)

    @property
    def residuals(self) -> np.ndarray:
        """The targets minus the prior mean (N,), cost units: what the GP models."""
        return self.gp.y_train_ * self.target_scale

    def initialise(self, inputs: np.ndarray, targets: np.ndarray, seed: int | None = None) -> None:
        """Starts Q from points [s, a] (N, 10) and targets (N,) (at most `budget` of them:
        a seeded random subset otherwise) and fits the hyperparameters."""
        inputs = np.asarray(inputs, dtype=float)
        targets = np.asarray(targets, dtype=float)
        if inputs.ndim != 2 or inputs.shape[1] != INPUT_DIM or targets.shape != (inputs.shape[0],):
            raise ValueError(
                f"Q initialise: inputs must be (N, {INPUT_DIM}) and targets (N,), got "
                f"{inputs.shape} and {targets.shape}"
            )
        seed = self.seed if seed is None else int(seed)
        n = inputs.shape[0]
        if n > self.config.budget:
            keep = np.sort(np.random.default_rng(seed).choice(n, self.config.budget, replace=False))
            inputs, targets = inputs[keep], targets[keep]
        self.gp = None
        self._fit(inputs, targets - self.prior_mean(inputs), seed)

    def refit(self, seed: int | None = None) -> None:
        """Refits the hyperparameters (and the scales) on the current points and targets."""
        if self.gp is None:
            raise RuntimeError("GPQFunction is empty: call initialise first")
        self._fit(self.inputs, self.residuals, self.seed if seed is None else int(seed))

    def _fit(self, inputs: np.ndarray, residuals: np.ndarray, seed: int) -> None:
        old = self.gp
        old_scale = self.input_scale
        self.input_scale = _safe_scale(inputs)
        rms = float(np.sqrt(np.mean(residuals * residuals)))
        self.target_scale = rms if rms > 1e-12 else 1.0
        Z = inputs / self.input_scale
        y = residuals / self.target_scale
        gp = self._new_gp(seed)
        if old is not None:  # warm start in the new coordinates
            gp.set_hyperparameters(
                old.lengthscales_ * old_scale / self.input_scale, old.signal_std_, old.noise_std_
            )
        n = Z.shape[0]
        m = min(n, int(self.config.max_fit_points))
        if m < n:
            sub = np.sort(np.random.default_rng(seed + 1).choice(n, m, replace=False))
            gp.fit(Z[sub], y[sub])
            gp.set_data(Z, y)
        else:
            gp.fit(Z, y)
        self.gp = gp

    # ------------------------------------------------------------------ evaluation
    def model(self) -> SEARDModel:
        """The GP in scaled coordinates, for ActionSlice."""
        gp = self.gp
        noise_var = gp.noise_std_**2 + gp.jitter_
        return SEARDModel(gp.X_train_, gp.alpha_, gp.lengthscales_, gp.signal_std_, noise_var)

    def predict(self, inputs: np.ndarray, return_std: bool = False):
        """Q mean (M,) (and latent std) at raw [s, a] (M, 10), in cost units."""
        X = np.atleast_2d(np.asarray(inputs, dtype=float))
        Z = X / self.input_scale
        m0 = self.prior_mean(X)
        if return_std:
            m, s = self.gp.predict(Z, return_std=True)
            return m * self.target_scale + m0, s * self.target_scale
        return self.gp.predict(Z) * self.target_scale + m0

    def _slice(self, state_mean: np.ndarray, state_cov: np.ndarray | None) -> ActionSlice:
        sc = self.input_scale[:STATE_DIM]
        cov = None if state_cov is None else state_cov / np.outer(sc, sc)
        return ActionSlice(self.model(), np.asarray(state_mean) / sc, cov, prune=self.config.prune)

    def mean_over_actions(self, state_mean: np.ndarray, state_cov: np.ndarray | None = None):
        """f(a) -> (E[Q(s, a)] / target_scale (K,), gradient (K, 3)) for s ~ N(state_mean,
        state_cov) (a fixed state when state_cov is None); a in raw units: the GP's
        residual in its scaled units plus E[m0(s, a)] / target_scale."""
        sl = self._slice(state_mean, state_cov)
        sa = self.input_scale[STATE_DIM:]
        prior = self.prior.over_actions(state_mean, state_cov)
        ts = self.target_scale

        def f(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            a = np.atleast_2d(a)
            m, g = sl.mean(a / sa)
            m0, g0 = prior(a)
            return m + m0 / ts, g / sa + g0 / ts

        return f

    def min_expected(
        self, state_mean, state_cov, xi, search: SearchSettings | None = None
    ) -> tuple[float, np.ndarray]:
        """min_a' E[Q(s', a')] for s' ~ N(state_mean, state_cov): (value, a'); with
        config.backup_pessimism k > 0, min_a' E[Q(s', a')] + k sigma(mean s', a')."""
        f = self.mean_over_actions(state_mean, state_cov)
        k = float(self.config.backup_pessimism)
        if k > 0.0:
            sl = ActionSlice(
                self.model(),
                np.asarray(state_mean) / self.input_scale[:STATE_DIM],
                with_variance=True,
                prune=self.config.prune,
                max_variance_points=128,
            )
            sa = self.input_scale[STATE_DIM:]
            mean_f = f

            def f(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                m, g = mean_f(a)
                _, sd, _, gs = sl.mean_std(np.atleast_2d(a) / sa)
                return m + k * sd, g + k * gs / sa

        a, v = minimise_over_actions(f, xi, search)
        return v * self.target_scale, a

    def backup(
        self,
        state_mean: np.ndarray,
        state_cov: np.ndarray,
        cost: QuadraticCost,
        gamma: float,
        xi,
        search: SearchSettings | None = None,
    ) -> float:
        """E[c(s')] + gamma min_a' E[Q(s', a')] for s' ~ N(state_mean, state_cov)."""
        value = cost.expected(state_mean, state_cov)
        if gamma != 0.0:
            value += gamma * self.min_expected(state_mean, state_cov, xi, search)[0]
        return float(value)

    # ------------------------------------------------------------------ update
    def update(self, x: np.ndarray, value) -> str:
        """Applies the novelty rule to a new target at raw [s, a] `x` (10,).

        `value` is the target at x (a float), or a function value(x_raw (10,)) -> float that
        computes the target anywhere (the backup): then a point that is not novel refreshes
        the nearest Q point's target with the value at that point's own input, so every
        target always belongs to its own input. Returns "joined", "replaced" or
        "retargeted"."""
        x = np.asarray(x, dtype=float).reshape(INPUT_DIM)
        value_at = value if callable(value) else None
        if not np.all(np.isfinite(x)):
            raise ValueError(f"Q update: non-finite input {x}")
        gp = self.gp
        z = x / self.input_scale
        _, sd = gp.predict(z[None], return_std=True)
        novel = sd[0] ** 2 > self.config.novelty_threshold * gp.signal_std_**2
        i = None
        if not (novel and self.size < self.config.budget):
            d2 = np.sum(((gp.X_train_ - z) / gp.lengthscales_) ** 2, axis=1)
            i = int(np.argmin(d2))
        if novel or value_at is None:
            v = float(value_at(x) if value_at is not None else value)
            at = x
        else:
            at = gp.X_train_[i] * self.input_scale
            v = float(value_at(at))
        if not np.isfinite(v):
            raise ValueError(f"Q update: non-finite value {v} at {at}")
        y = (v - self.prior_mean(at)) / self.target_scale
        if i is None:
            gp.add_points(z[None], np.array([y]))
            what = "joined"
        elif novel:
            gp.replace_point(i, z, y)
            what = "replaced"
        else:
            gp.update_target(i, y)
            what = "retargeted"
        self.counts[what] += 1
        self.last_value = v
        return what

    # ------------------------------------------------------------------ artifacts
    def to_arrays(self) -> dict[str, np.ndarray]:
        return q_model_arrays(self)

    def save(self, path: str | Path) -> None:
        meta = {"config": asdict(self.config), "seed": self.seed, "counts": self.counts}
        artifacts.save_npz(path, KIND, self.to_arrays(), meta)

    @staticmethod
    def from_arrays(
        arrays: dict, config: QConfig, seed: int, counts: dict | None = None
    ) -> GPQFunction:
        """Rebuilds a Q-function (fresh factorisation) from to_arrays() output."""
        q = GPQFunction(config, seed)
        q.prior = QPrior.from_arrays(arrays)
        if counts:
            q.counts = {k: int(counts.get(k, 0)) for k in q.counts}
        Z, y, q.input_scale = check_q_model_arrays(arrays)
        q.target_scale = float(arrays["target_scale"])
        gp = q._new_gp(q.seed)
        gp.set_hyperparameters(
            arrays["lengthscales"], float(arrays["signal_std"]), float(arrays["noise_std"])
        )
        gp.set_data(Z, y)
        q.gp = gp
        return q

    @staticmethod
    def load(path: str | Path) -> GPQFunction:
        arrays, meta = artifacts.load_npz(path, KIND)
        try:
            return GPQFunction.from_arrays(
                arrays, QConfig(**meta["config"]), int(meta["seed"]), meta.get("counts")
            )
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, artifacts.ArtifactError):
                raise
            raise artifacts.ArtifactError(f"{path}: bad Q-function content ({err})") from None


def q_model_arrays(q) -> dict[str, np.ndarray]:
    """The arrays that define a Q model (its GP, scalings and prior mean), shared by the
    Q-function and the UCB policy artifacts: q has gp, input_scale, target_scale and
    prior (QPrior)."""
    gp = q.gp
    return {
        "Z": gp.X_train_,
        "y": gp.y_train_,
        "input_scale": q.input_scale,
        "target_scale": np.array(q.target_scale),
        "lengthscales": gp.lengthscales_,
        "signal_std": np.array(gp.signal_std_),
        "noise_std": np.array(gp.noise_std_),
        **q.prior.to_arrays(),
    }


def check_q_model_arrays(arrays: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Z, y, input_scale) of q_model_arrays() output; ValueError naming a bad array."""
    Z, y = np.asarray(arrays["Z"], float), np.asarray(arrays["y"], float)
    if Z.ndim != 2 or Z.shape[1] != INPUT_DIM or y.shape != (Z.shape[0],):
        raise ValueError(f"arrays 'Z' {Z.shape} / 'y' {y.shape} must be (N, 10) / (N,)")
    input_scale = np.asarray(arrays["input_scale"], float)
    if input_scale.shape != (INPUT_DIM,):
        raise ValueError(f"array 'input_scale' must be ({INPUT_DIM},), got {input_scale.shape}")
    return Z, y, input_scale
