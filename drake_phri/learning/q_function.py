"""The GP Q-function: a GP over [s, a] with a fitted quadratic mean and a bounded budget of
points.

Q(s, a) = m(s, a) + f(s, a): m is the quadratic mean (q_mean.py; `mean_inputs`, empty =
the paper's zero mean), refitted by ridge regression whenever the targets change, and f is
an SE-ARD GP on the residuals Q - m with hyperparameters by marginal likelihood (`refit`,
once per Algorithm 1 iteration, on a seeded subset of at most `max_fit_points`).

The GP's coordinates (q_model.py): its inputs divided by the per-column std of the points
and the residuals by their RMS, both set at each refit (gp.scaled_coordinates); only
scaling, no shift.

The cost Q learns (kept with it, so a resumed run and the policy use the same one):
c(s') (costs.py, with its pose term) + a^T W_a a (`action_weights` on the squared action,
ours: a smooth optimum instead of a bang-bang one), discounted by gamma; the update itself
is backup.py's sweep over all points.

Points and the novelty rule: a proposed [s, a] joins when no point lies within
`novelty_radius` of it in the GP's scaled coordinates (per-column std units); when the
budget is full it replaces the nearest point instead. Otherwise it is covered and skipped
(the sweeps compute every point's target, so nothing is lost). The radius is in input
units, not in the GP's predictive variance: with action lengthscales at their bound the
variance barely changes along the action, so a variance rule keeps new actions out of Q
(docs/learning.md, "Q points").
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from drake_phri.gp import GaussianProcess, scaled_coordinates
from drake_phri.learning import artifacts
from drake_phri.learning.costs import QuadraticCost
from drake_phri.learning.q_mean import QuadraticMean, equilibrium, mean_columns
from drake_phri.learning.q_model import QModel
from drake_phri.learning.vectors import INPUT_DIM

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
    # noise at least 5 % and signal std at most 30 % of the residuals' RMS. Looser, it
    # interpolates the targets along the action and its mean and sigma move the UCB argmin
    # away from the quadratic mean's (docs/learning.md, "Q's GP residual").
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
        self.x_eq = equilibrium(self.cost.pose_reference)
        self.model: QModel | None = None  # set by initialise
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
        return 0 if self.model is None else self.model.size

    @property
    def gp(self) -> GaussianProcess | None:
        """The residual's GP (the Q model's)."""
        return None if self.model is None else self.model.gp

    @property
    def mean(self) -> QuadraticMean:
        """The quadratic mean (the Q model's; zero before initialise)."""
        return QuadraticMean() if self.model is None else self.model.mean

    @property
    def inputs(self) -> np.ndarray:
        """The Q points [s, a] (N, 10) in raw units."""
        return self.model.inputs

    @property
    def targets(self) -> np.ndarray:
        """The Q targets (N,) in cost units."""
        return self.model.targets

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
        self.model = None
        self._fit(inputs, targets, seed)

    def refit(self, seed: int | None = None) -> None:
        """Refits the mean, the GP's coordinates and the hyperparameters on the current
        points."""
        if self.model is None:
            raise RuntimeError("GPQFunction is empty: call initialise first")
        self._fit(self.inputs, self.targets, self.seed if seed is None else int(seed))

    def _fit(self, inputs: np.ndarray, targets: np.ndarray, seed: int) -> None:
        old = self.gp
        mean = QuadraticMean.fit(self.cols, inputs, targets, self.config.mean_ridge, self.x_eq)
        residuals = targets - mean(inputs)
        coordinates = scaled_coordinates(inputs, residuals)
        gp = self._new_gp(seed)
        if old is not None:  # warm start, the lengthscales kept in data units
            gp.set_hyperparameters(*old.warm_start_hyperparameters(coordinates))
        n = inputs.shape[0]
        m = min(n, int(self.config.max_fit_points))
        rows = None  # the hyperparameters from a seeded subset of at most max_fit_points
        if m < n:
            rows = np.sort(np.random.default_rng(seed + 1).choice(n, m, replace=False))
        gp.fit(inputs, residuals, coordinates, fit_rows=rows)
        self.model = QModel(gp, mean)

    def set_targets(self, targets: np.ndarray) -> None:
        """New targets (N,) for the current points: the mean is refitted, the GP keeps its
        hyperparameters and coordinates (O(N^2), no refactorisation)."""
        targets = np.asarray(targets, dtype=float)
        if targets.shape != (self.size,) or not np.all(np.isfinite(targets)):
            raise ValueError(f"Q set_targets: need {self.size} finite targets, got {targets.shape}")
        X = self.inputs
        mean = QuadraticMean.fit(self.cols, X, targets, self.config.mean_ridge, self.x_eq)
        self.model.mean = mean
        self.model.gp.update_targets(targets - mean(X))

    # ------------------------------------------------------------------ points
    def is_novel(self, x: np.ndarray) -> bool:
        """No point within novelty_radius of x (raw [s, a] (10,)) in the GP's coordinates."""
        return bool(np.min(self.gp.squared_distances(x)) > self.config.novelty_radius**2)

    def propose(self, x: np.ndarray) -> str:
        """The novelty rule for a new point at raw [s, a] x (10,): "joined", "replaced" (the
        nearest point, when the budget is full) or "skipped" (covered). A new point's target
        is Q's current prediction there (its GP residual: the posterior mean) until the
        next sweep."""
        x = np.asarray(x, dtype=float).reshape(INPUT_DIM)
        if not np.all(np.isfinite(x)):
            raise ValueError(f"Q propose: non-finite input {x}")
        if not self.is_novel(x):
            what = "skipped"
        elif self.size < self.config.budget:
            self.gp.add_points(x[None])
            what = "joined"
        else:
            self.gp.replace_point(int(np.argmin(self.gp.squared_distances(x))), x)
            what = "replaced"
        self.counts[what] += 1
        return what

    # ------------------------------------------------------------------ evaluation
    def predict(self, inputs: np.ndarray, return_std: bool = False):
        """Q mean (M,) (and the GP's latent std) at raw [s, a] (M, 10), in cost units."""
        return self.model.predict(inputs, return_std)

    def mean_over_actions(self, state_mean: np.ndarray, state_cov: np.ndarray | None = None):
        """f(a) -> (E[Q(s, a)] / the GP's target scale (K,), gradient (K, 3)) for s ~
        N(state_mean, state_cov) (a fixed state when state_cov is None); a in raw units."""
        return self.model.mean_over_actions(state_mean, state_cov, self.config.prune)

    # ------------------------------------------------------------------ artifacts
    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            **self.model.to_arrays(),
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
        q.model = QModel.from_arrays(arrays)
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

