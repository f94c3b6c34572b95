"""The Q model: Q(s, a) = m(s, a) + f(s, a), Q's quadratic mean (q_mean.py) plus an SE-ARD GP
on the residual Q - m; one type for the GP Q-function (q_function.py, which updates it) and
the UCB policy (policy.py, which searches it).

The GP owns its coordinates (gp.scaled_coordinates: inputs over their std, the residual
over its RMS, no shift; the Q-function sets them at each refit): the methods here take and
return data units (cost units for Q), except the objectives the action search minimises,
which are Q / target_scale (O(1) whatever the cost's scale, as the search's tolerances
assume): the GP's residual in its own target units plus the quadratic mean over the GP's
target scale.

Arrays (to_arrays: the Q part of a policy file and of a Q-function file): Z and y, the
points and residuals in the GP's coordinates; input_scale and target_scale, the
coordinates; lengthscales, signal_std and noise_std; the mean's (QuadraticMean.to_arrays).
from_arrays factorises afresh from them, so a model saved and loaded predicts and decides
bit-identically to the one it was saved from; q_arrays.check_q_model_content checks a
file's.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from drake_phri.gp import Coordinates, GaussianProcess
from drake_phri.learning.action_slice import ActionSlice
from drake_phri.learning.q_mean import QuadraticMean
from drake_phri.learning.vectors import ACTION_DIM, INPUT_DIM


class QModel:
    """Q = quadratic mean + GP residual (module docstring)."""

    def __init__(self, gp: GaussianProcess, mean: QuadraticMean | None = None) -> None:
        c = gp.coordinates_
        if c.x_offset is not None or c.y_offset is not None:
            raise ValueError("Q model: its GP's coordinates scale but do not shift (a shift "
                             "would move the residual's zero prior mean)")
        self.gp = gp
        self.mean = mean if mean is not None else QuadraticMean()

    @staticmethod
    def restore(Z, y, lengthscales, signal_std: float, noise_std: float, input_scale,
                target_scale: float, mean: QuadraticMean | None = None) -> QModel:
        """A Q model factorised afresh from its arrays' values (module docstring)."""
        gp = GaussianProcess(optimize=False)
        gp.set_hyperparameters(lengthscales, signal_std, noise_std)
        gp.set_mapped_data(Z, y, Coordinates(x_scale=input_scale, y_scale=target_scale))
        return QModel(gp, mean)

    def refactorised(self) -> QModel:
        """A copy with its own fresh factorisation of the same points, residuals and
        hyperparameters: what this model decides with once saved and loaded."""
        gp, c = self.gp, self.gp.coordinates_
        return QModel.restore(gp.X_train_, gp.y_train_, gp.lengthscales_, gp.signal_std_,
                              gp.noise_std_, c.x_scale, c.y_scale, self.mean)

    @property
    def size(self) -> int:
        return int(self.gp.X_train_.shape[0])

    @property
    def objective_scale(self) -> float:
        """The search objectives' unit in cost units: the GP's target scale."""
        return self.gp.coordinates_.y_scale

    @property
    def inputs(self) -> np.ndarray:
        """The Q points [s, a] (N, 10), data units."""
        return self.gp.training_inputs()

    @property
    def targets(self) -> np.ndarray:
        """The Q targets (N,), cost units: the GP's residuals plus the mean."""
        return self.gp.training_targets() + self.mean(self.inputs)

    # ------------------------------------------------------------------ evaluation
    def predict(self, inputs: np.ndarray, return_std: bool = False):
        """Q mean (M,) (and the GP's latent std) at [s, a] (M, 10), cost units."""
        X = np.atleast_2d(np.asarray(inputs, dtype=float))
        m0 = self.mean(X)
        if return_std:
            m, s = self.gp.predict(X, return_std=True)
            return m + m0, s
        return self.gp.predict(X) + m0

    def mean_at(self, state: np.ndarray, action: np.ndarray) -> float:
        """The quadratic mean m(s, a) (q_mean.py; 0 for the paper's zero-mean Q)."""
        return float(self.mean(np.concatenate([state, action])))

    def mean_over_actions(self, state_mean: np.ndarray, state_cov: np.ndarray | None = None,
                          prune: float = 1e-12):
        """f(a) -> (E[Q(s, a)] / target_scale (K,), gradient (K, 3)) for s ~ N(state_mean,
        state_cov) (a fixed state when state_cov is None)."""
        sl = ActionSlice(self.gp.posterior(), state_mean, state_cov, prune=prune)
        mean = self.mean.over_actions(state_mean, state_cov)
        ts = self.objective_scale

        def f(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            a = np.atleast_2d(a)
            m, g = sl.mean(a)
            m0, g0 = mean(a)
            return m + m0 / ts, g + g0 / ts

        return f

    def action_slice(self, state: np.ndarray, prune: float, max_variance_points: int
                     ) -> ActionSlice:
        """Q's GP as a function of the action at a fixed state (7,), with its variance."""
        return ActionSlice(self.gp.posterior(), state, with_variance=True, prune=prune,
                           max_variance_points=max_variance_points)

    def ucb_over_actions(self, state: np.ndarray, delta: float, prune: float,
                         max_variance_points: int):
        """(f, the slice): f(a) -> (J (K,), dJ/da (K, 3)), J = Q_UCB / target_scale = the
        GP's residual - delta sigma in its target units plus m(s, a) / target_scale, at a
        fixed state (7,)."""
        sl = self.action_slice(state, prune, max_variance_points)
        mean = self.mean.over_actions(state)
        ts = self.objective_scale

        def f(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            a = np.atleast_2d(a)
            m, s, g = sl.ucb(a, delta)
            m0, g0 = mean(a)
            return m + m0 / ts - delta * s, g + g0 / ts

        return f, sl

    def at(self, sl: ActionSlice, state: np.ndarray, action: np.ndarray) -> tuple[float, float]:
        """(m, sigma) of Q at one state (7,) and action (3,) from its slice, cost units."""
        m, s, _, _ = sl.mean_std(np.reshape(action, (1, ACTION_DIM)))
        c = self.gp.coordinates_
        m0 = self.mean_at(state, np.reshape(action, ACTION_DIM))
        return float(c.from_targets(m[0]) + m0), float(c.target_spread(s[0]))

    # ------------------------------------------------------------------ arrays
    def to_arrays(self) -> dict[str, np.ndarray]:
        gp, c = self.gp, self.gp.coordinates_
        return {
            "Z": gp.X_train_,
            "y": gp.y_train_,
            "input_scale": c.x_scale,
            "target_scale": np.array(c.y_scale),
            "lengthscales": gp.lengthscales_,
            "signal_std": np.array(gp.signal_std_),
            "noise_std": np.array(gp.noise_std_),
            **self.mean.to_arrays(),
        }

    @staticmethod
    def from_arrays(arrays: Mapping[str, np.ndarray]) -> QModel:
        """The inverse of to_arrays (a fresh factorisation); ValueError or KeyError naming a
        bad or missing array."""
        Z, y = np.asarray(arrays["Z"], float), np.asarray(arrays["y"], float)
        if Z.ndim != 2 or Z.shape[1] != INPUT_DIM or y.shape != (Z.shape[0],):
            raise ValueError(f"arrays 'Z' {Z.shape} / 'y' {y.shape} must be (N, 10) / (N,)")
        input_scale = np.asarray(arrays["input_scale"], float)
        if (input_scale.shape != (INPUT_DIM,) or not np.all(np.isfinite(input_scale))
                or not np.all(input_scale > 0)):
            raise ValueError(
                f"array 'input_scale' must be ({INPUT_DIM},) finite > 0, got {input_scale}")
        scalars = {}
        for name in ("target_scale", "signal_std", "noise_std"):
            v = np.asarray(arrays[name], float)
            if v.shape != () or not (np.isfinite(v) and v > 0):
                raise ValueError(f"array '{name}' must be one finite number > 0, got {v}")
            scalars[name] = float(v)
        return QModel.restore(Z, y, arrays["lengthscales"], scalars["signal_std"],
                              scalars["noise_std"], input_scale, scalars["target_scale"],
                              QuadraticMean.from_arrays(arrays))
