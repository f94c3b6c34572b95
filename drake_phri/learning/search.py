"""Minimising a function of the action over the bounded action set.

The search runs iRprop+ over alpha, where a = xi tanh(alpha / 2) (the paper's action map),
with analytic gradients: df/dalpha = df/da * da/dalpha. Starts: the previous action (if
any), the zero action, and the best `n_grid_starts` points of a small grid of alpha values
(`grid_levels` per axis). The same search serves the policy (argmin Q_UCB) and the
Q update (min_a' E[Q(s', a')]).

Search coordinates (ours; SearchSettings' own defaults pivot_arm = 0, deviation_fraction = 1
are the paper's search over a itself; the learning config defaults to `pivot_search()`,
pivot_arm = 1 m, deviation_fraction = 0: with the paper's coordinates learned policies
tripped the 60 N wrist-force stop in most measured runs, with these in none).
The plank's pitch is set by the two grip heights, so of the robot's
end motions only turning the plank about the partner's grip, z_dot = L theta_dot (L =
pivot_arm, robot grip -> partner's grip), leaves the partner's grip unstrained. With
pivot_arm = L > 0 the search runs over v = [x_dot, z_dot - L theta_dot, theta_dot], each
v_j = xi'_j tanh(alpha_j / 2) (the paper's squashing), with xi' = [f xi_x, f xi_z,
min(xi_theta, (1 - f) xi_z / L)] (f = deviation_fraction), so a = [v_0, v_1 + L v_2, v_2]
stays inside +-xi: the pivot motion is one coordinate and the strain rates are bounded by
f xi. f = 0 restricts the search to the pivot family (coordinates with xi'_j = 0 are held
at 0). The action a = [x_dot, z_dot, theta_dot] itself is unchanged everywhere else.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from drake_phri.learning.actions import action_from_alpha, alpha_from_action
from drake_phri.learning.rprop import RpropSettings, irprop_plus
from drake_phri.learning.vectors import DEFAULT_PLANK_LENGTH


@dataclass
class SearchSettings:
    """Starts and iRprop+ settings of the action search."""

    grid_levels: tuple[float, ...] = (-2.0, 0.0, 2.0)  # alpha per axis: a = +-0.76 xi, 0
    n_grid_starts: int = 2
    rprop: RpropSettings = field(
        default_factory=lambda: RpropSettings(max_iter=15, step_tol=2e-2, f_tol=1e-5)
    )
    # Search about the partner's grip (the pivot coordinates, module docstring) or over a
    # itself (the paper's box).
    pivot: bool = False
    # m, L of the search coordinates: TrainingRun sets it from the scenario (the plank's
    # length when pivot, else 0); a learning config may not set it.
    pivot_arm: float = 0.0
    deviation_fraction: float = 1.0  # f: strain-rate bounds as a fraction of xi
    # 1/s, the pull back onto the pivot line beneath the searched action (PivotLineHold;
    # 0 = none, the paper's; > 0 needs pivot_arm > 0)
    hold_gain: float = 0.0


def pivot_search() -> SearchSettings:
    """The learning config's default: the pivot family about the partner's grip (the
    plank's length away, DEFAULT_PLANK_LENGTH until TrainingRun sets the scenario's), no
    strain rates, held on the pivot line (module docstring)."""
    return SearchSettings(pivot=True, pivot_arm=DEFAULT_PLANK_LENGTH, deviation_fraction=0.0,
                          hold_gain=1.0)


class PivotLineHold:
    """The pull back onto the pivot line that the policy adds to its searched action:
    h(s) = [g (x0 - x), g (z0 - L theta0 + L theta - z), 0] (m/s, base frame), with
    (x0, z0, theta0) the pose of the first state after reset() and L the pivot arm.

    Why: the pivot family z_dot = L theta_dot only keeps the partner's grip where it was
    if the arm tracks it exactly; without the hold the robot's grip drifts off the line
    (and x off its start) and strains the partner's grip. Measured on the equal partner's
    10 trials with the same pitch gains: 0.623 without, 0.591 with g = 1 /s (PD, which
    holds x and the line at 1 /s, 0.599; docs/learning.md). The searched coordinate and
    Q's mean (on theta, delta_d, d_dot, theta_dot) are unchanged by it."""

    def __init__(self, pivot_arm: float, gain: float) -> None:
        if not (np.isfinite(gain) and gain >= 0.0):
            raise ValueError(f"search 'hold_gain' must be finite and >= 0 1/s, got {gain}")
        if gain > 0.0 and not pivot_arm > 0.0:
            raise ValueError("search 'hold_gain' > 0 needs 'pivot_arm' > 0 (the line's arm)")
        self.pivot_arm = float(pivot_arm)
        self.gain = float(gain)
        self.reference: tuple[float, float] | None = None

    def reset(self) -> None:
        self.reference = None

    def __call__(self, state: np.ndarray) -> np.ndarray:
        """h(s) (3,) for a finite state (7,); latches the line at the first call."""
        if self.gain == 0.0:
            return np.zeros(3)
        x, z, theta = float(state[0]), float(state[1]), float(state[2])
        if self.reference is None:
            self.reference = (x, z - self.pivot_arm * theta)
        x0, line = self.reference
        return np.array(
            [self.gain * (x0 - x), self.gain * (line + self.pivot_arm * theta - z), 0.0]
        )


def search_coordinates(
    xi: np.ndarray, pivot_arm: float = 0.0, deviation_fraction: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """(B (3, 3), xi' (3,)): a = B v, |v_j| < xi'_j (see the module docstring)."""
    xi = np.asarray(xi, dtype=float)
    L, f = float(pivot_arm), float(deviation_fraction)
    if not (np.isfinite(L) and L >= 0.0):
        raise ValueError(f"search 'pivot_arm' must be >= 0, got {pivot_arm}")
    if not 0.0 <= f <= 1.0:
        raise ValueError(f"search 'deviation_fraction' must be in [0, 1], got {f}")
    B = np.eye(xi.shape[0])
    if L == 0.0:
        return B, xi.copy()
    if f == 1.0:
        raise ValueError("search 'deviation_fraction' must be < 1 when 'pivot_arm' > 0")
    B[1, 2] = L
    xi_v = np.array([f * xi[0], f * xi[1], min(xi[2], (1.0 - f) * xi[1] / L)])
    return B, xi_v


def _grid(levels: tuple[float, ...], dim: int) -> np.ndarray:
    g = np.meshgrid(*([np.asarray(levels, dtype=float)] * dim), indexing="ij")
    return np.stack([x.ravel() for x in g], axis=1)


def minimise_over_actions(
    value_and_grad: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    xi: np.ndarray,
    settings: SearchSettings | None = None,
    previous: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """argmin_a f(a) over |a_j| < xi_j; value_and_grad(a (K, 3)) -> f (K,), df/da (K, 3).

    Returns (a* (3,), f(a*)). The convergence tolerance f_tol is absolute in f's units, so
    f should be of order one (the callers pass the GP's scaled units).
    """
    s = settings or SearchSettings()
    xi = np.asarray(xi, dtype=float)
    action_from_alpha(np.zeros_like(xi), xi)  # validates xi once
    B, xi_v = search_coordinates(xi, s.pivot_arm, s.deviation_fraction)
    free = xi_v > 0.0  # coordinates searched; the others are held at 0
    xs = xi_v[free]
    Bf = B[:, free]
    dim = int(free.sum())
    half_xi = 0.5 * xs

    def to_action(alpha: np.ndarray) -> np.ndarray:
        return action_from_alpha(alpha, xs) @ Bf.T

    def fg(alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.tanh(0.5 * alpha)  # v = xi' t, dv/dalpha = xi' (1 - t^2) / 2 (actions.py)
        f, g = value_and_grad((xs * t) @ Bf.T)
        return f, (g @ Bf) * (half_xi * (1.0 - t * t))

    starts = [np.zeros((1, dim))]
    if previous is not None and np.all(np.isfinite(previous)):
        v_prev = np.linalg.solve(B, np.reshape(previous, xi.shape[0]))[free]
        starts.insert(0, alpha_from_action(np.reshape(v_prev, (1, dim)), xs))
    if s.n_grid_starts > 0 and s.grid_levels:
        G = _grid(s.grid_levels, dim)
        fG, _ = value_and_grad(to_action(G))
        order = np.argsort(fG, kind="stable")[: s.n_grid_starts]
        starts.append(G[order])
    res = irprop_plus(fg, np.vstack(starts), s.rprop)
    k = int(np.argmin(res.f))
    return to_action(res.x[k]), float(res.f[k])
