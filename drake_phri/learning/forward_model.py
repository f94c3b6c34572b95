"""The GP forward model: 6 independent GPs predict the change of [x, z, theta, d, d_dot, tau]
over one control period from the 10-vector [s, a], each on top of a physics mean.

Physics mean (`physics_mean: true`, the default; false is the paper's zero-mean GPs): a linear
function of the inputs the physics says each change depends on, fitted by least squares
(physics_mean.py); the GPs model what it leaves (the residual).

The Q update plans on the physics model: the physics mean with the GPs' noise variance
(predict(..., residual_mean=False, planning=True); q.plan_on_physics_mean), its pose rows
the command's response alone (physics_mean.planning_weights). Why the noise variance and
not the GPs' predictive variance: the latent part grows away from the data, so E[c(s')]
would grow with the distance of s' from the data and bias Q's gains low against the LQR
of the same physics mean and cost. Why not the GPs' mean: the residual is mostly the
partner's answer to the ball, which comes 0.2 s (vision) + 0.4 s (reaching) late, longer
than a control period; in the 7-D state it looks immediate, and a policy planned through
it leaves the ball to the partner (both measured: docs/learning.md, "planning model").
The GPs still predict the data (fig 1, the ForwardModelSystem) and give the next state's
uncertainty.

Conditioning: each GP works in standardised coordinates, which it owns
(gp.standardised_coordinates): inputs shifted and scaled by the per-column mean and std of
the training inputs, targets (the residuals) by their mean and std, the statistics over all
six outputs' data at once. Far from the data a GP predicts the physics mean plus the data's
average residual.

Hyperparameters are learned by marginal likelihood, on a seeded random subset of at most
`max_fit_points` transitions when there are more (the posterior always uses all data);
`warm_start` starts the optimiser from the previous fit's hyperparameters (as numbers in
the GPs' coordinates).

Above `sparse_above` transitions the GPs are sparse (gp.SparseGaussianProcess, Titsias'
bound, `inducing_points` inducing inputs): O(N M^2) to fit, M x M to keep and to save (a
load refactorises nothing), hyperparameters from the bound on 2000 rows, which on
collected data did not fall into the white-noise optimum that the exact GPs' 300-row fit
found (docs/decisions.md, 2026-12-24). A warm start passes between fits of one kind only.
At or below the threshold the exact GPs fit and predict as before the switch existed.

The next-state prediction for a deterministic [s, a] is Gaussian with mean s + E[change]
and a covariance that is diagonal over the six modelled entries (independent GPs; the
latent variance plus the GP's noise variance, since the transitions themselves are noisy);
delta_d follows d: its mean moves by d's change and its row and column of the covariance
equal d's.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from drake_phri.gp import (
    Coordinates,
    GaussianProcess,
    SparseGaussianProcess,
    standardised_coordinates,
)
from drake_phri.learning import artifacts
from drake_phri.learning.data import Transitions
from drake_phri.learning.physics_mean import ROW, fit_physics_mean, planning_weights
from drake_phri.learning.vectors import (
    ACTION_DIM,
    D_DOT,
    DEFAULT_CONTROL_PERIOD,
    DELTA_D,
    INPUT_DIM,
    MODELLED,
    STATE_DIM,
    THETA,
    D,
)

KIND = "forward_model"


@dataclass
class ForwardModelConfig:
    """How the forward model's GPs are fitted (bounds in standardised units)."""

    n_restarts: int = 1  # the exact GPs' (the sparse GPs' one start: docs/decisions.md)
    max_fit_points: int = 300  # the exact GPs' (the sparse GPs fit on 2000 rows)
    warm_start: bool = True
    max_iter: int = 200
    lengthscale_bounds: tuple[float, float] = (0.05, 100.0)
    signal_std_bounds: tuple[float, float] = (1e-3, 10.0)
    noise_std_bounds: tuple[float, float] = (1e-3, 2.0)
    include_noise: bool = True  # the next-state covariance includes the GP noise variance
    # s, of the data: the scenario's control_period, which TrainingRun sets here (the
    # learning layer has no scenario; a learning config file may not set it). The saved
    # model records it.
    control_period: float = DEFAULT_CONTROL_PERIOD
    # True: the GPs model the residual of the physics mean; False: zero-mean GPs (the
    # paper's)
    physics_mean: bool = True
    # Above this many transitions the GPs are sparse (the module docstring): the sparse
    # refit is 1.33x the exact's at 3000, 0.89x at 3500 (docs/decisions.md, 2026-12-24).
    sparse_above: int = 3000
    inducing_points: int = 512  # M of the sparse GPs (measured: docs/decisions.md)


class ForwardModel:
    """p(s' | s, a) from 6 GPs; fit(transitions), predict(s, a) -> (mean (7,), cov (7, 7))."""

    def __init__(self, config: ForwardModelConfig | None = None, seed: int = 0) -> None:
        self.config = config or ForwardModelConfig()
        if not isinstance(self.config.physics_mean, bool):
            raise ValueError("forward_model.physics_mean must be true or false, got "
                             f"{self.config.physics_mean!r}")
        for key, low in (("sparse_above", 2), ("inducing_points", 1)):
            v = getattr(self.config, key)
            if isinstance(v, bool) or int(v) != v or v < low:
                raise ValueError(f"forward_model.{key} must be an integer >= {low}, got {v!r}")
        self.seed = int(seed)
        self.gps: list[GaussianProcess | SparseGaussianProcess] = []
        self.mean_weights = np.zeros((len(MODELLED), 1 + INPUT_DIM))

    # ------------------------------------------------------------------ fitting
    def _new_gp(self, j: int, seed: int) -> GaussianProcess:
        c = self.config
        return GaussianProcess(
            n_restarts=c.n_restarts,
            seed=seed + 7919 * j,
            lengthscale_bounds=tuple(c.lengthscale_bounds),
            signal_std_bounds=tuple(c.signal_std_bounds),
            noise_std_bounds=tuple(c.noise_std_bounds),
            optimize=True,
            max_iter=c.max_iter,
        )

    def _new_sparse_gp(self, j: int, seed: int) -> SparseGaussianProcess:
        c = self.config
        return SparseGaussianProcess(
            inducing_points=c.inducing_points, seed=seed + 7919 * j,
            lengthscale_bounds=tuple(c.lengthscale_bounds),
            signal_std_bounds=tuple(c.signal_std_bounds),
            noise_std_bounds=tuple(c.noise_std_bounds), max_iter=c.max_iter,
        )

    @property
    def sparse(self) -> bool:
        """Whether the fitted GPs are sparse (fit: more than sparse_above transitions)."""
        return self.is_fitted and isinstance(self.gps[0], SparseGaussianProcess)

    def fit(self, data: Transitions, seed: int | None = None, progress=None,
            identification: int | None = None) -> ForwardModel:
        """Fits the physics mean, then learns hyperparameters and conditions the 6 GPs on
        the residuals of all of `data`.

        identification: the physics mean is fitted on data's first `identification` rows
        alone (Algorithm 1: the exploration collection, whose commands are open-loop
        excitation), the GPs on all rows; None: every row. Why: under the trained policy's
        feedback the arm's lag and the partner's delayed answer to the ball, neither in the
        7-D state, load onto the mean's terms: the pose rows' command gain falls and the
        roll gain c rises with closed-loop data, and the plans made with them return less
        (docs/learning.md: "physics mean's data", with both measurements).

        `progress`: an optional tqdm-like wrapper for the loop over the 6 GPs."""
        if len(data) < 2:
            raise ValueError(f"the forward model needs at least 2 transitions, got {len(data)}")
        seed = self.seed if seed is None else int(seed)
        X = data.inputs
        dY = data.next_states[:, MODELLED] - data.states[:, MODELLED]
        if self.config.physics_mean:
            rows = None
            if identification is not None:
                rows = np.arange(len(data)) < int(identification)
            self.mean_weights = fit_physics_mean(
                X, dY, self.config.control_period, data.previous_states()[:, THETA], rows
            )
        R = dY - self.physics_mean(X)
        coordinates = standardised_coordinates(X, R)
        n = len(data)
        sparse = n > self.config.sparse_above
        if not sparse:
            rng = np.random.default_rng(seed)
            m = min(n, int(self.config.max_fit_points))
            subset = np.sort(rng.choice(n, size=m, replace=False)) if m < n else None
        old = self.gps if (self.config.warm_start and self.is_fitted) else None
        if old is not None and self.sparse != sparse:
            old = None  # a warm start passes between fits of one kind only
        gps = []
        outputs = range(len(MODELLED))
        if progress is not None:
            outputs = progress(outputs, desc="forward model", leave=False)
        for j in outputs:
            gp = self._new_sparse_gp(j, seed) if sparse else self._new_gp(j, seed)
            if old is not None:
                gp.set_hyperparameters(old[j].lengthscales_, old[j].signal_std_, old[j].noise_std_)
            if sparse:
                gp.fit(X, R[:, j], coordinates[j])
            else:
                gp.fit(X, R[:, j], coordinates[j], fit_rows=subset)
            gps.append(gp)
        self.gps = gps
        self.X_raw, self.dY_raw = X.copy(), dY.copy()
        return self

    @property
    def is_fitted(self) -> bool:
        return len(self.gps) == len(MODELLED)

    def physics_mean(self, X: np.ndarray, planning: bool = False) -> np.ndarray:
        """The physics mean of the change (M, 6) at raw [s, a] X (M, 10) (0 without physics_mean);
        with `planning`, on the planning weights (planning_weights)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        W = self.planning_weights if planning else self.mean_weights
        return W[:, 0] + X @ W[:, 1:].T

    @property
    def planning_weights(self) -> np.ndarray:
        """The physics mean's weights (6, 11) that the Q update and the model LQR plan with
        (physics_mean.planning_weights)."""
        return planning_weights(self.mean_weights)

    @property
    def roll_gain(self) -> float:
        """c in d_ddot = c (theta - theta_level) (1/s^2 per rad, d in plank units), from the
        physics mean's d_dot slope (nan without physics_mean)."""
        if not self.config.physics_mean:
            return float("nan")
        return float(self.mean_weights[ROW[D_DOT], 1 + THETA] / self.config.control_period)

    # ------------------------------------------------------------------ prediction
    def predict_change(
        self, states: np.ndarray, actions: np.ndarray, residual_mean: bool = True,
        planning: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Mean (M, 6) and variance (M, 6) of the change of the modelled entries: the GPs'
        predictive mean and variance on top of the physics mean; without residual_mean the
        physics model alone, the physics mean plus the residuals' average with the GPs'
        noise variance (the transitions' own scatter about it, the same at every input);
        with `planning` also on the planning weights (the model the Q update plans with)."""
        if not self.is_fitted:
            raise RuntimeError("ForwardModel is not fitted: call fit(transitions) first")
        if residual_mean and planning:
            raise ValueError("forward model: planning=True is the physics model's "
                             "(residual_mean=False): the GPs' residual holds the partner too")
        S = np.atleast_2d(np.asarray(states, dtype=float))
        A = np.atleast_2d(np.asarray(actions, dtype=float))
        if S.shape[1] != STATE_DIM or A.shape[1] != ACTION_DIM or S.shape[0] != A.shape[0]:
            raise ValueError(
                f"forward model: states must be (M, {STATE_DIM}) and actions (M, {ACTION_DIM}), "
                f"got {S.shape} and {A.shape}"
            )
        X = np.hstack([S, A])
        mean = self.physics_mean(X, planning)
        var = np.empty_like(mean)
        for j, gp in enumerate(self.gps):
            if residual_mean:
                m, s = gp.predict(X, return_std=True, include_noise=self.config.include_noise)
                mean[:, j] += m
                var[:, j] = s**2
            else:
                mean[:, j] += gp.prior_mean
                var[:, j] = gp.data_noise_std() ** 2
        return mean, var

    def predict_batch(
        self, states: np.ndarray, actions: np.ndarray, residual_mean: bool = True,
        planning: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Next-state mean (M, 7) and covariance (M, 7, 7) (residual_mean, planning:
        predict_change)."""
        S = np.atleast_2d(np.asarray(states, dtype=float))
        dm, dv = self.predict_change(S, actions, residual_mean, planning)
        mean = S.copy()
        idx = np.array(MODELLED)
        mean[:, idx] += dm
        mean[:, DELTA_D] = S[:, DELTA_D] + dm[:, MODELLED.index(D)]
        cov = np.zeros((S.shape[0], STATE_DIM, STATE_DIM))
        cov[:, idx, idx] = dv
        dvar = dv[:, MODELLED.index(D)]
        cov[:, DELTA_D, DELTA_D] = dvar
        cov[:, DELTA_D, D] = dvar
        cov[:, D, DELTA_D] = dvar
        return mean, cov

    def predict(
        self, state: np.ndarray, action: np.ndarray, residual_mean: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """Next-state mean (7,) and covariance (7, 7) for one state (7,) and action (3,)."""
        mean, cov = self.predict_batch(
            np.reshape(state, (1, -1)), np.reshape(action, (1, -1)), residual_mean
        )
        return mean[0], cov[0]

    def sample_next(
        self, state: np.ndarray, action: np.ndarray, rng: np.random.Generator,
        residual_mean: bool = True,
    ):
        """(mean (7,), cov (7, 7), a sample s' (7,)): the six modelled entries drawn
        independently, d clipped to [0, 1], delta_d following the sampled d."""
        mean, cov = self.predict(state, action, residual_mean)
        idx = np.array(MODELLED)
        s1 = mean.copy()
        s1[idx] = mean[idx] + np.sqrt(np.diag(cov)[idx]) * rng.standard_normal(len(idx))
        s1[D] = min(max(s1[D], 0.0), 1.0)  # the ball stays on the plank: d in [0, 1]
        s1[DELTA_D] = state[DELTA_D] + (s1[D] - state[D])
        return mean, cov, s1

    # ------------------------------------------------------------------ artifacts
    def to_arrays(self) -> dict[str, np.ndarray]:
        if not self.is_fitted:
            raise RuntimeError("ForwardModel is not fitted")
        coordinates = [gp.coordinates_ for gp in self.gps]  # the GPs' standardisation
        sparse = {f"{k}_{j}": v for j, gp in enumerate(self.gps) if self.sparse
                  for k, v in gp.posterior_arrays().items()}  # what a prediction needs
        return sparse | {
            "X": self.X_raw,
            "dY": self.dY_raw,
            "mean_weights": self.mean_weights,
            "x_mean": coordinates[0].x_offset,
            "x_std": coordinates[0].x_scale,
            "y_mean": np.array([c.y_offset for c in coordinates]),
            "y_std": np.array([c.y_scale for c in coordinates]),
            "lengthscales": np.array([gp.lengthscales_ for gp in self.gps]),
            "signal_std": np.array([gp.signal_std_ for gp in self.gps]),
            "noise_std": np.array([gp.noise_std_ for gp in self.gps]),
        }

    def save(self, path: str | Path) -> None:
        meta = {"config": asdict(self.config), "seed": self.seed,
                "posterior": "sparse" if self.sparse else "exact"}
        artifacts.save_npz(path, KIND, self.to_arrays(), meta)

    @staticmethod
    def load(path: str | Path, control_period: float | None = None) -> ForwardModel:
        """A saved model; ArtifactError naming the file for bad content, or when
        `control_period` (s, the scenario's) is given and the model was fitted to changes
        over another period."""
        arrays, meta = artifacts.load_npz(path, KIND)
        try:
            config = ForwardModelConfig(**meta["config"])
            kind = meta.get("posterior", "exact")  # files before the sparse GPs: exact
            if kind not in ("exact", "sparse") or (kind == "sparse") != ("beta_0" in arrays):
                raise ValueError(f"posterior {kind!r} with arrays {sorted(arrays)}")
            model = ForwardModel.from_arrays(arrays, config, int(meta["seed"]))
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, artifacts.ArtifactError):
                raise
            raise artifacts.ArtifactError(f"{path}: bad forward model content ({err})") from None
        period = model.config.control_period
        if control_period is not None and not np.isclose(period, control_period, rtol=1e-9):
            raise artifacts.ArtifactError(
                f"{path}: setting 'control_period' is {period:g} s, the scenario's "
                f"control_period is {control_period:g} s (the model predicts one period's change)"
            )
        return model

    @staticmethod
    def from_arrays(arrays: dict, config: ForwardModelConfig, seed: int) -> ForwardModel:
        fm = ForwardModel(config, seed)
        n_out = len(MODELLED)
        X, dY = np.asarray(arrays["X"], float), np.asarray(arrays["dY"], float)
        if X.ndim != 2 or X.shape[1] != INPUT_DIM or dY.shape != (X.shape[0], n_out):
            raise ValueError(f"arrays 'X' {X.shape} / 'dY' {dY.shape} do not fit (N, 10) / (N, 6)")
        fm.X_raw, fm.dY_raw = X, dY
        W = np.asarray(arrays["mean_weights"], float)
        if W.shape != (n_out, 1 + INPUT_DIM) or not np.all(np.isfinite(W)):
            raise ValueError(f"array 'mean_weights' must be finite ({n_out}, {1 + INPUT_DIM})")
        fm.mean_weights = W
        coordinates = _saved_coordinates(arrays, n_out)
        ls = arrays["lengthscales"]
        if ls.shape != (n_out, INPUT_DIM):
            raise ValueError(f"array 'lengthscales' must be ({n_out}, {INPUT_DIM}), got {ls.shape}")
        R = dY - fm.physics_mean(X)
        for j in range(n_out):
            if "beta_0" in arrays:  # a sparse model: its posterior as saved, no data
                gp = fm._new_sparse_gp(j, seed).set_posterior(
                    **{k: arrays[f"{k}_{j}"] for k in SparseGaussianProcess.POSTERIOR_ARRAYS},
                    lengthscales=ls[j], signal_std=float(arrays["signal_std"][j]),
                    noise_std=float(arrays["noise_std"][j]), coordinates=coordinates[j])
                fm.gps.append(gp)
                continue
            gp = fm._new_gp(j, seed)
            gp.set_hyperparameters(
                ls[j], float(arrays["signal_std"][j]), float(arrays["noise_std"][j])
            )
            gp.set_data(X, R[:, j], coordinates[j])
            fm.gps.append(gp)
        return fm


def _saved_coordinates(arrays: dict, n_out: int) -> list[Coordinates]:
    """The GPs' standardisation from a saved model's x_mean, x_std (10,), y_mean, y_std (6,);
    ValueError naming a bad array."""
    x_mean, x_std = np.asarray(arrays["x_mean"], float), np.asarray(arrays["x_std"], float)
    y_mean, y_std = np.asarray(arrays["y_mean"], float), np.asarray(arrays["y_std"], float)
    for name, a, n in (("x_mean", x_mean, INPUT_DIM), ("x_std", x_std, INPUT_DIM),
                       ("y_mean", y_mean, n_out), ("y_std", y_std, n_out)):
        if a.shape != (n,):
            raise ValueError(f"array {name!r} must have shape ({n},), got {a.shape}")
    return [Coordinates(x_std, float(s), x_mean, float(m))
            for m, s in zip(y_mean, y_std, strict=True)]
