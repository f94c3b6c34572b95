"""The GP forward model: 6 independent GPs predict the change of [x, z, theta, d, d_dot, tau]
over one control period from the 10-vector [s, a].

Known part (ours, off by default: `commanded_pose_change`): the action is the end-effector
velocity, so the pose entries [x, z, theta] change by about control_period * a. The GPs of
those three entries model the change minus that commanded motion (how the arm, loaded by
the plank and the partner, deviates from it); the other three model the whole change.

Conditioning: each GP works in standardised coordinates. Inputs are shifted and scaled by
the per-column mean and std of the training inputs, targets (the changes less their known
part) by their own mean and std; predictions are mapped back. The standardised targets
have a zero prior mean, so far from the data a GP predicts the known part plus the
average of the rest seen in the data.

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
    DELTA_D,
    INPUT_DIM,
    MODELLED,
    POSE_INDICES,
    STATE_DIM,
    D,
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
    control_period: float = 0.25  # s, of the data (must equal the scenario's)
    # Ours, off by default (False = the GPs model the whole change): the GPs of x, z and
    # theta model the change minus control_period * [x_dot, z_dot, theta_dot], the motion
    # the velocity command asks for, so far from the data the pose still moves as
    # commanded instead of by the data's average change. Measured with the equal partner
    # at 4 seeds it did not make the trained policy more reliable, and where the known
    # part explains the whole change the GPs fit white noise and their variance is
    # overconfident (80 points, 10 inputs).
    commanded_pose_change: bool = False
    # Ours, off by default (every GP sees [s, a]): the GPs of d and d_dot see the state
    # with the pose at mid-period, p + control_period / 2 * a, instead of the action. The
    # ball rolls with the plank's mean pitch over the period, so this ties the action's
    # effect inside its period to the well identified effect of the pitch; a separate
    # action input is second order in the period and below the vision noise in 150
    # samples (one fitted slope of d_dot on the command had the wrong sign). Measured with
    # the equal partner at 4 seeds: the initialised-only policy got better, the trained one
    # worse, so it stays off.
    ball_sees_mid_pose: bool = False


def _safe_std(a: np.ndarray) -> np.ndarray:
    s = a.std(axis=0)
    return np.where(s > 1e-9, s, 1.0)


class ForwardModel:
    """p(s' | s, a) from 6 GPs; fit(transitions), predict(s, a) -> (mean (7,), cov (7, 7))."""

    def __init__(self, config: ForwardModelConfig | None = None, seed: int = 0) -> None:
        self.config = config or ForwardModelConfig()
        self.seed = int(seed)
        self.gps: list[GaussianProcess] = []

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

    def fit(self, data: Transitions, seed: int | None = None, progress=None) -> ForwardModel:
        """Learns hyperparameters and conditions the 6 GPs on all of `data`.

        `progress`: an optional tqdm-like wrapper for the loop over the 6 GPs."""
        if len(data) < 2:
            raise ValueError(f"the forward model needs at least 2 transitions, got {len(data)}")
        seed = self.seed if seed is None else int(seed)
        X = data.inputs
        dY = data.next_states[:, MODELLED] - data.states[:, MODELLED]
        R = dY - self.commanded_change(data.actions)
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
            Zj = self._gp_inputs(j, X, Z)
            gp.fit(Zj[subset], Yz[subset, j])
            if m < n:
                gp.set_data(Zj, Yz[:, j])
            gps.append(gp)
        self.gps = gps
        self.X_raw, self.dY_raw = X.copy(), dY.copy()
        return self

    @property
    def is_fitted(self) -> bool:
        return len(self.gps) == len(MODELLED)

    def _gp_inputs(self, j: int, X: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """The standardised inputs GP j sees, for raw [s, a] X (M, 10) standardised to Z:
        Z itself, or, for the d and d_dot GPs when config.ball_sees_mid_pose, a copy with
        the pose at mid-period and the action columns at 0."""
        if not self.config.ball_sees_mid_pose or MODELLED[j] not in (D, D_DOT):
            return Z
        pose = list(POSE_INDICES)
        mid = X[:, pose] + 0.5 * self.config.control_period * X[:, STATE_DIM:]
        Zj = Z.copy()
        Zj[:, pose] = (mid - self.x_mean[pose]) / self.x_std[pose]
        Zj[:, STATE_DIM:] = 0.0
        return Zj

    def commanded_change(self, actions: np.ndarray) -> np.ndarray:
        """The known part of the change (M, 6): control_period * a on [x, z, theta] with
        config.commanded_pose_change (else 0), 0 on [d, d_dot, tau]; the GPs model the
        rest."""
        A = np.atleast_2d(np.asarray(actions, dtype=float))
        known = np.zeros((A.shape[0], len(MODELLED)))
        if self.config.commanded_pose_change:
            known[:, :ACTION_DIM] = self.config.control_period * A
        return known

    # ------------------------------------------------------------------ prediction
    def predict_change(
        self, states: np.ndarray, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Mean (M, 6) and variance (M, 6) of the change of the modelled entries."""
        if not self.is_fitted:
            raise RuntimeError("ForwardModel is not fitted: call fit(transitions) first")
        S = np.atleast_2d(np.asarray(states, dtype=float))
        A = np.atleast_2d(np.asarray(actions, dtype=float))
        if S.shape[1] != STATE_DIM or A.shape[1] != ACTION_DIM or S.shape[0] != A.shape[0]:
            raise ValueError(
                f"forward model: states must be (M, {STATE_DIM}) and actions (M, {ACTION_DIM}), "
                f"got {S.shape} and {A.shape}"
            )
        X = np.hstack([S, A])
        Z = (X - self.x_mean) / self.x_std
        mean = self.commanded_change(A)
        var = np.empty_like(mean)
        for j, gp in enumerate(self.gps):
            m, s = gp.predict(
                self._gp_inputs(j, X, Z), return_std=True, include_noise=self.config.include_noise
            )
            mean[:, j] += self.y_mean[j] + self.y_std[j] * m
            var[:, j] = (self.y_std[j] * s) ** 2
        return mean, var

    def predict_batch(
        self, states: np.ndarray, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Next-state mean (M, 7) and covariance (M, 7, 7)."""
        S = np.atleast_2d(np.asarray(states, dtype=float))
        dm, dv = self.predict_change(S, actions)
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

    def predict(self, state: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Next-state mean (7,) and covariance (7, 7) for one state (7,) and action (3,)."""
        mean, cov = self.predict_batch(np.reshape(state, (1, -1)), np.reshape(action, (1, -1)))
        return mean[0], cov[0]

    def sample_next(self, state: np.ndarray, action: np.ndarray, rng: np.random.Generator):
        """(mean (7,), cov (7, 7), a sample s' (7,)): the six modelled entries drawn
        independently, d clipped to [0, 1], delta_d following the sampled d."""
        mean, cov = self.predict(state, action)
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
        fm.x_mean, fm.x_std = arrays["x_mean"], arrays["x_std"]
        fm.y_mean, fm.y_std = arrays["y_mean"], arrays["y_std"]
        ls = arrays["lengthscales"]
        if ls.shape != (n_out, INPUT_DIM) or fm.x_mean.shape != (INPUT_DIM,):
            raise ValueError(f"array 'lengthscales' must be ({n_out}, {INPUT_DIM}), got {ls.shape}")
        Z = (X - fm.x_mean) / fm.x_std
        Yz = (dY - fm.commanded_change(X[:, STATE_DIM:]) - fm.y_mean) / fm.y_std
        for j in range(n_out):
            gp = fm._new_gp(j, seed)
            gp.set_hyperparameters(
                ls[j], float(arrays["signal_std"][j]), float(arrays["noise_std"][j])
            )
            gp.set_data(fm._gp_inputs(j, X, Z), Yz[:, j])
            fm.gps.append(gp)
        return fm
