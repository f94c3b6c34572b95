"""The GP Q-function: a GP over [s, a] with a fitted quadratic mean and a bounded budget of
points.

Q(s, a) = m(s, a) + f(s, a): m is the quadratic mean (q_mean.py; `mean_inputs`, empty =
the paper's zero mean), refitted by ridge regression whenever the targets change, and f is
an SE-ARD GP on the residuals Q - m with hyperparameters by marginal likelihood (`refit`,
once per Algorithm 1 iteration, on a seeded subset of at most `max_fit_points`).

Coordinates: the GP sees inputs x / input_scale (per-column std of the points, refreshed
at each refit) and targets (Q - m) / target_scale (their RMS at the refit). Only scaling,
no shift.

The cost Q learns (kept with it, so a resumed run and the policy use the same one):
c(s') (costs.py, with its pose term) + a^T W_a a (`action_weights` on the squared action,
ours: a smooth optimum instead of a bang-bang one), discounted by gamma; the update itself
is backup.py's sweep over all points.

Points and the novelty rule: a proposed [s, a] joins when no point lies within
`novelty_radius` of it in the GP's scaled coordinates (per-column std units); when the
budget is full it replaces the nearest point instead. Otherwise it is covered and skipped
(the sweeps compute every point's target, so nothing is lost). The radius is in input
units, not in the GP's predictive variance: with action lengthscales at their bound the
variance barely changes along the action, and a variance rule let 5 of 1200 proposals in
(docs/learning.md), so new actions never entered Q.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from drake_phri.gp import GaussianProcess
from drake_phri.learning import artifacts
from drake_phri.learning.action_slice import ActionSlice, SEARDModel
from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.q_mean import QuadraticMean, equilibrium, mean_columns
from drake_phri.learning.vectors import INPUT_DIM, STATE_DIM

KIND = "q_function"


@dataclass
class QConfig:
    """Settings of the GP Q-function (bounds in scaled units)."""

    budget: int = 1000
    novelty_radius: float = 0.25  # scaled input units (column stds): closer points are covered
    n_restarts: int = 1
    max_fit_points: int = 400  # hyperparameters from a seeded subset at most this big
    max_iter: int = 200
    # The residual GP is kept a correction: lengthscales at least one std of each input,
    # noise at least 5 % and signal std at most 30 % of the residuals' RMS. With (0.1, 1e-3)
    # it interpolated the residuals with lengthscales of 0.12 on the action (the policy
    # returned 1.20 instead of 0.69); with a signal std up to 100 its posterior mean and
    # sigma moved the UCB argmin away from the mean's, on the linear toy of
    # tests/learning/test_learning_lqr_toy.py to gains 1.9x the LQR's.
    lengthscale_bounds: tuple[float, float] = (1.0, 100.0)
    signal_std_bounds: tuple[float, float] = (1e-2, 0.3)
    noise_std_bounds: tuple[float, float] = (0.05, 1.0)
    prune: float = 1e-12  # ActionSlice pruning level (relative kernel value)
    # The quadratic mean's inputs (q_mean.py); () = the paper's zero-mean Q.
    mean_inputs: tuple[str, ...] = ("theta", "delta_d", "d_dot", "theta_dot")
    mean_ridge: float = 1e-3  # ridge per point on the standardised quadratic features
    sweeps: int = 60  # backup sweeps over all points per iteration, before and after the refit
    # Besides each collected [s, a], Q gets points at the same state with this many random
    # actions of the search box: Q's action dependence is then identified at every state.
    actions_per_state: int = 2
    # With bootstrap_through_gp the backup's min over a' is over a grid (backup.py; else
    # it is exact): this many actions per searched coordinate, spanning this multiple of
    # the search box (1 = the paper's bounded actions).
    backup_grid: int = 41
    backup_action_range: float = 1.0
    # The backup's min over E[m + GP residual] instead of E[m] (backup.py says why not by
    # default); the paper preset's zero-mean Q needs it.
    bootstrap_through_gp: bool = False
    # The update's next states come from the forward model's physics model (its physics
    # mean with the GPs' noise variance, shifted so that the equilibrium is a fixed point:
    # backup.planning_prediction), not the GPs' predictive mean and variance
    # (forward_model.py says why); false in the paper preset, whose forward model has no
    # physics mean.
    plan_on_physics_mean: bool = True


def _safe_scale(X: np.ndarray) -> np.ndarray:
    s = X.std(axis=0)
    return np.where(s > 1e-9, s, 1.0)


class GPQFunction:
    """Q(s, a) = quadratic mean + GP residual (module docstring)."""

    def __init__(
        self,
        config: QConfig | None = None,
        seed: int = 0,
        cost: QuadraticCost | None = None,
        gamma: float = 0.95,
        action_weights=(0.0, 0.0, 0.0),
    ) -> None:
        self.config = config or QConfig()
        self.cols = mean_columns(self.config.mean_inputs)
        self.seed = int(seed)
        self.cost = cost if cost is not None else QuadraticCost()
        self.gamma = float(gamma)
        self.action_weights = np.broadcast_to(np.asarray(action_weights, float), (3,)).copy()
        if not (0.0 <= self.gamma < 1.0 and np.all(self.action_weights >= 0)):
            raise ValueError("Q: gamma must be in [0, 1) and action_weights >= 0")
        self.mean = QuadraticMean()
        self.x_eq = equilibrium(self.cost.pose_reference)
        self.gp: GaussianProcess | None = None
        self.input_scale = np.ones(INPUT_DIM)
        self.target_scale = 1.0
        self.counts = {"joined": 0, "replaced": 0, "skipped": 0}

    def action_cost(self, actions: np.ndarray) -> np.ndarray:
        """a^T W_a a per row of actions (K, 3)."""
        a = np.atleast_2d(np.asarray(actions, dtype=float))
        return np.sum(self.action_weights * a * a, axis=1)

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
    def residuals(self) -> np.ndarray:
        """The targets minus the mean (N,), cost units: what the GP models."""
        return self.gp.y_train_ * self.target_scale

    @property
    def targets(self) -> np.ndarray:
        """The Q targets (N,) in cost units."""
        return self.residuals + self.mean(self.inputs)

    def initialise(self, inputs: np.ndarray, targets: np.ndarray, seed: int | None = None) -> None:
        """Starts Q from points [s, a] (N, 10) and targets (N,) (at most `budget` of them:
        a seeded random subset otherwise) and fits the mean and the hyperparameters."""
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
        self._fit(inputs, targets, seed)

    def refit(self, seed: int | None = None) -> None:
        """Refits the mean, the scales and the hyperparameters on the current points."""
        if self.gp is None:
            raise RuntimeError("GPQFunction is empty: call initialise first")
        self._fit(self.inputs, self.targets, self.seed if seed is None else int(seed))

    def _fit(self, inputs: np.ndarray, targets: np.ndarray, seed: int) -> None:
        old, old_scale = self.gp, self.input_scale
        self.input_scale = _safe_scale(inputs)
        self.mean = QuadraticMean.fit(self.cols, inputs, targets, self.config.mean_ridge,
                                      self.x_eq)
        residuals = targets - self.mean(inputs)
        rms = float(np.sqrt(np.mean(residuals * residuals)))
        self.target_scale = rms if rms > 1e-12 else 1.0
        Z = inputs / self.input_scale
        y = residuals / self.target_scale
        gp = self._new_gp(seed)
        if old is not None:  # warm start in the new coordinates
            gp.set_hyperparameters(
                old.lengthscales_ * old_scale / self.input_scale, old.signal_std_, old.noise_std_
            )
        m = min(Z.shape[0], int(self.config.max_fit_points))
        if m < Z.shape[0]:
            sub = np.sort(np.random.default_rng(seed + 1).choice(Z.shape[0], m, replace=False))
            gp.fit(Z[sub], y[sub])
            gp.set_data(Z, y)
        else:
            gp.fit(Z, y)
        self.gp = gp

    def set_targets(self, targets: np.ndarray) -> None:
        """New targets (N,) for the current points: the mean is refitted, the GP keeps its
        hyperparameters and scales (O(N^2), no refactorisation)."""
        targets = np.asarray(targets, dtype=float)
        if targets.shape != (self.size,) or not np.all(np.isfinite(targets)):
            raise ValueError(f"Q set_targets: need {self.size} finite targets, got {targets.shape}")
        X = self.inputs
        self.mean = QuadraticMean.fit(self.cols, X, targets, self.config.mean_ridge, self.x_eq)
        self.gp.update_targets((targets - self.mean(X)) / self.target_scale)

    # ------------------------------------------------------------------ points
    def is_novel(self, x: np.ndarray) -> bool:
        """No point within novelty_radius of x (raw [s, a] (10,)) in scaled units."""
        z = np.asarray(x, dtype=float).reshape(INPUT_DIM) / self.input_scale
        d2 = np.sum((self.gp.X_train_ - z) ** 2, axis=1)
        return bool(np.min(d2) > self.config.novelty_radius**2)

    def propose(self, x: np.ndarray) -> str:
        """The novelty rule for a new point at raw [s, a] x (10,): "joined", "replaced" (the
        nearest point, when the budget is full) or "skipped" (covered). A new point's target
        is Q's current prediction there until the next sweep."""
        x = np.asarray(x, dtype=float).reshape(INPUT_DIM)
        if not np.all(np.isfinite(x)):
            raise ValueError(f"Q propose: non-finite input {x}")
        if not self.is_novel(x):
            what = "skipped"
        else:
            z = x / self.input_scale
            y = float(self.gp.predict(z[None])[0])  # the residual, scaled
            if self.size < self.config.budget:
                self.gp.add_points(z[None], np.array([y]))
                what = "joined"
            else:
                i = int(np.argmin(np.sum((self.gp.X_train_ - z) ** 2, axis=1)))
                self.gp.replace_point(i, z, y)
                what = "replaced"
        self.counts[what] += 1
        return what

    # ------------------------------------------------------------------ evaluation
    def model(self) -> SEARDModel:
        """The GP in scaled coordinates, for ActionSlice and the backup."""
        gp = self.gp
        noise_var = gp.noise_std_**2 + gp.jitter_
        return SEARDModel(gp.X_train_, gp.alpha_, gp.lengthscales_, gp.signal_std_, noise_var)

    def predict(self, inputs: np.ndarray, return_std: bool = False):
        """Q mean (M,) (and the GP's latent std) at raw [s, a] (M, 10), in cost units."""
        X = np.atleast_2d(np.asarray(inputs, dtype=float))
        Z = X / self.input_scale
        m0 = self.mean(X)
        if return_std:
            m, s = self.gp.predict(Z, return_std=True)
            return m * self.target_scale + m0, s * self.target_scale
        return self.gp.predict(Z) * self.target_scale + m0

    def mean_over_actions(self, state_mean: np.ndarray, state_cov: np.ndarray | None = None):
        """f(a) -> (E[Q(s, a)] / target_scale (K,), gradient (K, 3)) for s ~ N(state_mean,
        state_cov) (a fixed state when state_cov is None); a in raw units."""
        sc = self.input_scale[:STATE_DIM]
        cov = None if state_cov is None else state_cov / np.outer(sc, sc)
        sl = ActionSlice(self.model(), np.asarray(state_mean) / sc, cov, prune=self.config.prune)
        sa = self.input_scale[STATE_DIM:]
        mean = self.mean.over_actions(state_mean, state_cov)
        ts = self.target_scale

        def f(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            a = np.atleast_2d(a)
            m, g = sl.mean(a / sa)
            m0, g0 = mean(a)
            return m + m0 / ts, g / sa + g0 / ts

        return f

    # ------------------------------------------------------------------ artifacts
    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            **q_model_arrays(self),
            **self.cost.to_arrays("cost_"),
            "gamma": np.array(self.gamma),
            "action_weights": self.action_weights.copy(),
        }

    def save(self, path: str | Path) -> None:
        meta = {"config": asdict(self.config), "seed": self.seed, "counts": self.counts}
        artifacts.save_npz(path, KIND, self.to_arrays(), meta)

    @staticmethod
    def from_arrays(
        arrays: dict, config: QConfig, seed: int, counts: dict | None = None
    ) -> GPQFunction:
        """Rebuilds a Q-function (fresh factorisation) from to_arrays() output."""
        q = GPQFunction(
            config, seed, QuadraticCost.from_arrays(arrays, "cost_"), float(arrays["gamma"]),
            arrays["action_weights"],
        )
        if counts:
            q.counts = {k: int(counts.get(k, 0)) for k in q.counts}
        Z, y, q.input_scale = check_q_model_arrays(arrays)
        q.mean = QuadraticMean.from_arrays(arrays)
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
            config = dict(meta["config"])
            config["mean_inputs"] = tuple(config["mean_inputs"])
            for key in ("lengthscale_bounds", "signal_std_bounds", "noise_std_bounds"):
                config[key] = tuple(config[key])
            return GPQFunction.from_arrays(
                arrays, QConfig(**config), int(meta["seed"]), meta.get("counts")
            )
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, artifacts.ArtifactError):
                raise
            raise artifacts.ArtifactError(f"{path}: bad Q-function content ({err})") from None


def q_model_arrays(q) -> dict[str, np.ndarray]:
    """The arrays that define a Q model (its GP, scalings and quadratic mean), shared by the
    Q-function and the UCB policy artifacts: q has gp, input_scale, target_scale and mean."""
    gp = q.gp
    return {
        "Z": gp.X_train_,
        "y": gp.y_train_,
        "input_scale": q.input_scale,
        "target_scale": np.array(q.target_scale),
        "lengthscales": gp.lengthscales_,
        "signal_std": np.array(gp.signal_std_),
        "noise_std": np.array(gp.noise_std_),
        **q.mean.to_arrays(),
    }


def check_q_model_arrays(arrays: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Z, y, input_scale) of q_model_arrays() output; ValueError naming a bad array."""
    Z, y = np.asarray(arrays["Z"], float), np.asarray(arrays["y"], float)
    if Z.ndim != 2 or Z.shape[1] != INPUT_DIM or y.shape != (Z.shape[0],):
        raise ValueError(f"arrays 'Z' {Z.shape} / 'y' {y.shape} must be (N, 10) / (N,)")
    input_scale = np.asarray(arrays["input_scale"], float)
    if (input_scale.shape != (INPUT_DIM,) or not np.all(np.isfinite(input_scale))
            or not np.all(input_scale > 0)):
        raise ValueError(
            f"array 'input_scale' must be ({INPUT_DIM},) finite > 0, got {input_scale}")
    for name in ("target_scale", "signal_std", "noise_std"):
        v = np.asarray(arrays[name], float)
        if v.shape != () or not (np.isfinite(v) and v > 0):
            raise ValueError(f"array '{name}' must be one finite number > 0, got {v}")
    return Z, y, input_scale

