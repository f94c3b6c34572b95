"""The GP forward model: 6 independent GPs predict the change of [x, z, theta, d, d_dot, tau]
over one control period from the 10-vector [s, a], each on top of a physics mean.

Physics mean (`mean: physics`, the default; `zero` is the paper's zero-mean GPs): a linear
function m_j(s, a) = W_j [1, s, a] of the inputs the physics says each change depends on,
its weights fitted by least squares on all data; the GPs model what it leaves (the
residual). Measured (docs/learning.md): from 160 samples the GPs alone had the wrong sign
of d theta / d a at 2 of 4 test states; the ball itself is simple and almost linear.
  - d_dot: the ball rolls down the pitch, d_ddot = c (theta - theta_level), so with the
    measured (finite-difference) d_dot its change over a period is c T theta + b: one
    slope c (`roll_gain`) and an offset, fitted;
  - d: fixed kinematics, change = T d_dot + T * (d_dot's mean change): the second
    difference of the measured d is T times the change of the measured d_dot (a fitted
    slope on d_dot would be biased low by the vision noise in it, errors in variables);
  - x, z, theta: the commanded velocity times a fitted gain (the arm's response), plus a
    linear response to the entry itself and to [delta_d, d_dot] (the partner moves the
    plank in answer to the ball), on [1, a_j, p_j, delta_d, d_dot], fitted on the
    identification data alone (Algorithm 1's open-loop exploration; ForwardModel.fit);
  - tau: [1, tau, d_dot] (the ball's weight moves along the plank);
  fitted on the transitions that stay clear of the plank's end stops (where the ball is
  blocked, d_ddot = 0 whatever the pitch; the GPs see those).

The Q update plans on the physics model: the physics mean with the GPs' noise variance
(predict(..., residual_mean=False, planning=True); q.plan_on_physics_mean), its pose rows
the command's response alone (`planning_weights`: the partner's answer to the ball is late,
not immediate as the 7-D state makes it look). Why the noise variance and not
the GPs' predictive variance: the latent part grows away from the data, so E[c(s')] grew
with the distance of s' from the data, and Q's fitted gains fell below those of the LQR of
the same physics mean and cost (delta_d gain 0.15 against 0.25 at one training seed, 0.09
against 0.18 at another; with a variance the same at every input they agree to 2 %,
docs/learning.md). The residual is mostly the partner's
answer to the ball, which comes 0.2 s (vision) + 0.4 s (reaching) late, longer than a
control period: in the 7-D state it looks immediate, and policies planned through the
GPs' mean left the ball to the partner (fitted delta_d gains near 0; one iteration at
training seeds 0-3, returns 0.71, 1.82, 7.06, 0.68 through the GPs' mean, 0.67, 0.72,
4.47, 0.69 through the physics mean; PD 0.60; docs/learning.md). The GPs still predict
the data (fig 1, the ForwardModelSystem) and give the next state's uncertainty.

Conditioning: each GP works in standardised coordinates. Inputs are shifted and scaled by
the per-column mean and std of the training inputs, targets (the residuals) by their own
mean and std; predictions are mapped back. Far from the data a GP predicts the physics
mean plus the data's average residual.

Hyperparameters are learned by marginal likelihood, on a seeded random subset of at most
`max_fit_points` transitions when there are more (the posterior always uses all data);
`warm_start` starts the optimiser from the previous fit's hyperparameters.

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

from drake_phri.gp import GaussianProcess
from drake_phri.learning import artifacts
from drake_phri.learning.data import Transitions
from drake_phri.learning.vectors import (
    ACTION_DIM,
    D_DOT,
    DEFAULT_CONTROL_PERIOD,
    DELTA_D,
    INPUT_DIM,
    MODELLED,
    POSE_INDICES,
    STATE_DIM,
    TAU,
    THETA,
    D,
    X,
    Z,
    rolling_freely,
)

KIND = "forward_model"


@dataclass
class ForwardModelConfig:
    """How the forward model's GPs are fitted (bounds in standardised units)."""

    n_restarts: int = 1
    max_fit_points: int = 300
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
    mean: str = "physics"  # "physics": the GPs model the residual of the physics mean; "zero"


MEANS = ("physics", "zero")

# The physics mean's inputs per modelled entry (indices into [s, a]); the constant is
# always there. d has none of its own: its change is fixed kinematics (module docstring).
_A = STATE_DIM  # index of x_dot in [s, a]
_MEAN_INPUTS: dict[int, tuple[int, ...]] = {
    X: (_A + 0, X, DELTA_D, D_DOT),  # x: x_dot, x, delta_d, d_dot
    Z: (_A + 1, Z, DELTA_D, D_DOT),  # z: z_dot, z, delta_d, d_dot
    THETA: (_A + 2, THETA, DELTA_D, D_DOT),  # theta: theta_dot, theta, delta_d, d_dot
    D_DOT: (THETA,),  # d_dot: c T theta
    TAU: (TAU, D_DOT),  # tau
}
_ROW = {j: MODELLED.index(j) for j in MODELLED}


def _safe_std(a: np.ndarray) -> np.ndarray:
    s = a.std(axis=0)
    return np.where(s > 1e-9, s, 1.0)


def fit_physics_mean(
    X: np.ndarray, dY: np.ndarray, period: float, previous_theta: np.ndarray | None = None,
    pose_rows: np.ndarray | None = None,
) -> np.ndarray:
    """W (6, 11): the physics mean's weights over [1, s, a] (module docstring), by least
    squares of the changes dY (N, 6) on the inputs X (N, 10), on the transitions whose
    ball rolls freely at both ends of the period (vectors.rolling_freely; all of them if
    fewer than 10 do).

    previous_theta (N,): each row's pitch one period earlier (nan where unknown,
    Transitions.previous_states). Given, the roll gain c is an instrumental-variable fit
    with it as the instrument, on the rows that have one (at least 10 and correlated with
    the pitch by at least 0.5, else least squares).
    Why: in closed loop the pitch is the policy's answer to the measured ball, so theta_k
    carries the vision noise e_{k-1} that the target (the second difference of the
    measured d) also carries, with the opposite sign: least squares on the trained
    policy's data fits c 20-40 % low (docs/learning.md), and each iteration's model was
    further off than the last. theta_{k-1} was set before e_{k-1} was drawn.

    pose_rows (N,) bool: the rows the pose rows (x, z, theta: the arm's and the partner's
    response) are fitted on, the identification data (ForwardModel.fit); all rows if None
    or if fewer than 10 of them roll freely."""
    free = rolling_freely(X[:, D]) & rolling_freely(X[:, D] + dY[:, _ROW[D]])
    if free.sum() < 10:
        free = np.ones(X.shape[0], dtype=bool)
    instrument = None if previous_theta is None else np.asarray(previous_theta, dtype=float)
    pose = np.ones(X.shape[0], dtype=bool) if pose_rows is None else np.asarray(pose_rows, bool)
    if pose.shape != (X.shape[0],):
        raise ValueError(f"pose_rows must have shape ({X.shape[0]},), got {pose.shape}")
    pose = pose[free] if (pose & free).sum() >= 10 else np.ones(int(free.sum()), dtype=bool)
    X, dY = X[free], dY[free]
    n = X.shape[0]
    F = np.hstack([np.ones((n, 1)), X])
    W = np.zeros((len(MODELLED), 1 + INPUT_DIM))
    for entry, inputs in _MEAN_INPUTS.items():
        cols = [0] + [1 + i for i in inputs]
        rows = pose if entry in POSE_INDICES else slice(None)  # the identification data
        A = F[rows][:, cols]
        scale = _safe_std(A)
        scale[0] = 1.0
        w, *_ = np.linalg.lstsq(A / scale, dY[rows, _ROW[entry]], rcond=None)
        W[_ROW[entry], cols] = w / scale
    if instrument is not None:
        z = instrument[free]
        has = np.isfinite(z)
        # a weak instrument (|corr(theta_{k-1}, theta_k)| < 0.5) would only add variance
        if has.sum() >= 10 and abs(np.corrcoef(z[has], X[has, THETA])[0, 1]) >= 0.5:
            Zi = np.column_stack([np.ones(has.sum()), z[has]])
            Xi = np.column_stack([np.ones(has.sum()), X[has, THETA]])
            w = np.linalg.lstsq(Zi.T @ Xi, Zi.T @ dY[has, _ROW[D_DOT]], rcond=None)[0]
            W[_ROW[D_DOT], [0, 1 + THETA]] = w
    # d: change = T d_dot + T * (d_dot's mean change)
    W[_ROW[D]] = period * W[_ROW[D_DOT]]
    W[_ROW[D], 1 + D_DOT] += period
    return W


class ForwardModel:
    """p(s' | s, a) from 6 GPs; fit(transitions), predict(s, a) -> (mean (7,), cov (7, 7))."""

    def __init__(self, config: ForwardModelConfig | None = None, seed: int = 0) -> None:
        self.config = config or ForwardModelConfig()
        if self.config.mean not in MEANS:
            raise ValueError(
                f"forward_model.mean must be one of {', '.join(MEANS)}, got {self.config.mean!r}"
            )
        self.seed = int(seed)
        self.gps: list[GaussianProcess] = []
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

    def fit(self, data: Transitions, seed: int | None = None, progress=None,
            identification: int | None = None) -> ForwardModel:
        """Fits the physics mean, then learns hyperparameters and conditions the 6 GPs on
        the residuals of all of `data`.

        identification: the physics mean's pose rows are fitted on data's first
        `identification` rows alone (Algorithm 1: the exploration collection, whose
        commands are open-loop excitation), the ball's rows and the GPs on all rows; None:
        every row. Why: under the trained policy's feedback the arm's lag and the partner's
        delayed answer to the ball, neither in the 7-D state, load onto the pose rows'
        terms: the state terms drifted (each later model made a worse controller while the
        plan used them), and the command's gain, the one pose term planned on
        (planning_weights), fell with the closed-loop data (0.219 -> 0.197 at one seed,
        its controller 0.2-0.5 % worse; docs/learning.md).

        `progress`: an optional tqdm-like wrapper for the loop over the 6 GPs."""
        if len(data) < 2:
            raise ValueError(f"the forward model needs at least 2 transitions, got {len(data)}")
        seed = self.seed if seed is None else int(seed)
        X = data.inputs
        dY = data.next_states[:, MODELLED] - data.states[:, MODELLED]
        if self.config.mean == "physics":
            pose_rows = None
            if identification is not None:
                pose_rows = np.arange(len(data)) < int(identification)
            self.mean_weights = fit_physics_mean(
                X, dY, self.config.control_period, data.previous_states()[:, THETA], pose_rows
            )
        R = dY - self.physics_mean(X)
        self.x_mean, self.x_std = X.mean(axis=0), _safe_std(X)
        self.y_mean, self.y_std = R.mean(axis=0), _safe_std(R)
        Z = (X - self.x_mean) / self.x_std
        Yz = (R - self.y_mean) / self.y_std
        rng = np.random.default_rng(seed)
        n = len(data)
        m = min(n, int(self.config.max_fit_points))
        subset = np.sort(rng.choice(n, size=m, replace=False)) if m < n else np.arange(n)
        old = self.gps if (self.config.warm_start and len(self.gps) == len(MODELLED)) else None
        gps = []
        outputs = range(len(MODELLED))
        if progress is not None:
            outputs = progress(outputs, desc="forward model", leave=False)
        for j in outputs:
            gp = self._new_gp(j, seed)
            if old is not None:
                gp.set_hyperparameters(old[j].lengthscales_, old[j].signal_std_, old[j].noise_std_)
            gp.fit(Z[subset], Yz[subset, j])
            if m < n:
                gp.set_data(Z, Yz[:, j])
            gps.append(gp)
        self.gps = gps
        self.X_raw, self.dY_raw = X.copy(), dY.copy()
        return self

    @property
    def is_fitted(self) -> bool:
        return len(self.gps) == len(MODELLED)

    def physics_mean(self, X: np.ndarray, planning: bool = False) -> np.ndarray:
        """The physics mean of the change (M, 6) at raw [s, a] X (M, 10) (0 for mean: zero);
        with `planning`, on the planning weights (planning_weights)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        W = self.planning_weights if planning else self.mean_weights
        return W[:, 0] + X @ W[:, 1:].T

    @property
    def planning_weights(self) -> np.ndarray:
        """The physics mean's weights (6, 11) that the Q update and the model LQR plan with:
        each pose row (x, z, theta) keeps its constant and its command's gain (the arm's own
        response) and drops its terms in the pose and the ball's state. Why: the arm is a
        velocity-commanded servo whose pose holds without a command; what those terms fit
        is the partner's answer to the ball, 0.2 s (vision) + 0.4 s (reaching) late, and
        the arm's late share of the previous command, both longer than a control period
        but immediate in the 7-D state. A plan that counted on them left the damping to the
        partner and overshot on the equal partner unless its cost weighed d_dot heavily,
        which cost return where the partner does not help (docs/learning.md). The rows are
        still fitted with those terms, so that the command's gain is not biased by them."""
        W = self.mean_weights.copy()
        for entry in POSE_INDICES:
            command = 1 + _MEAN_INPUTS[entry][0]
            keep = W[_ROW[entry], [0, command]]
            W[_ROW[entry]] = 0.0
            W[_ROW[entry], [0, command]] = keep
        return W

    @property
    def roll_gain(self) -> float:
        """c in d_ddot = c (theta - theta_level) (1/s^2 per rad, d in plank units), from the
        physics mean's d_dot slope (nan for mean: zero)."""
        if self.config.mean != "physics":
            return float("nan")
        return float(self.mean_weights[_ROW[D_DOT], 1 + THETA] / self.config.control_period)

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
        Z = (X - self.x_mean) / self.x_std
        mean = self.physics_mean(X, planning)
        var = np.empty_like(mean)
        for j, gp in enumerate(self.gps):
            if residual_mean:
                m, s = gp.predict(Z, return_std=True, include_noise=self.config.include_noise)
                mean[:, j] += self.y_mean[j] + self.y_std[j] * m
                var[:, j] = (self.y_std[j] * s) ** 2
            else:
                mean[:, j] += self.y_mean[j]
                var[:, j] = (self.y_std[j] * gp.noise_std_) ** 2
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
        return {
            "X": self.X_raw,
            "dY": self.dY_raw,
            "mean_weights": self.mean_weights,
            "x_mean": self.x_mean,
            "x_std": self.x_std,
            "y_mean": self.y_mean,
            "y_std": self.y_std,
            "lengthscales": np.array([gp.lengthscales_ for gp in self.gps]),
            "signal_std": np.array([gp.signal_std_ for gp in self.gps]),
            "noise_std": np.array([gp.noise_std_ for gp in self.gps]),
        }

    def save(self, path: str | Path) -> None:
        meta = {"config": asdict(self.config), "seed": self.seed}
        artifacts.save_npz(path, KIND, self.to_arrays(), meta)

    @staticmethod
    def load(path: str | Path) -> ForwardModel:
        arrays, meta = artifacts.load_npz(path, KIND)
        try:
            config = ForwardModelConfig(**meta["config"])
            return ForwardModel.from_arrays(arrays, config, int(meta["seed"]))
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, artifacts.ArtifactError):
                raise
            raise artifacts.ArtifactError(f"{path}: bad forward model content ({err})") from None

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
        fm.x_mean, fm.x_std = arrays["x_mean"], arrays["x_std"]
        fm.y_mean, fm.y_std = arrays["y_mean"], arrays["y_std"]
        ls = arrays["lengthscales"]
        if ls.shape != (n_out, INPUT_DIM) or fm.x_mean.shape != (INPUT_DIM,):
            raise ValueError(f"array 'lengthscales' must be ({n_out}, {INPUT_DIM}), got {ls.shape}")
        Z = (X - fm.x_mean) / fm.x_std
        Yz = (dY - fm.physics_mean(X) - fm.y_mean) / fm.y_std
        for j in range(n_out):
            gp = fm._new_gp(j, seed)
            gp.set_hyperparameters(
                ls[j], float(arrays["signal_std"][j]), float(arrays["noise_std"][j])
            )
            gp.set_data(Z, Yz[:, j])
            fm.gps.append(gp)
        return fm
