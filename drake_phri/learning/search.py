"""Minimising a function of the action over the bounded action set.

The search runs iRprop+ over alpha, where a = xi tanh(alpha / 2) (the paper's action map),
with analytic gradients: df/dalpha = df/da * da/dalpha. Starts: the previous action (if
any), the zero action, and the best `n_grid_starts` points of a small grid of alpha values
(`grid_levels` per axis). The same search serves the policy (argmin Q_UCB) and the
Q update (min_a' E[Q(s', a')]).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from drake_phri.learning.actions import action_from_alpha, alpha_from_action
from drake_phri.learning.rprop import RpropSettings, irprop_plus


@dataclass
class SearchSettings:
    """Starts and iRprop+ settings of the action search."""

    grid_levels: tuple[float, ...] = (-2.0, 0.0, 2.0)  # alpha per axis: a = +-0.76 xi, 0
    n_grid_starts: int = 2
    rprop: RpropSettings = field(
        default_factory=lambda: RpropSettings(max_iter=15, step_tol=2e-2, f_tol=1e-5)
    )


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
    dim = xi.shape[0]
    half_xi = 0.5 * xi

    def fg(alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.tanh(0.5 * alpha)  # a = xi t, da/dalpha = xi (1 - t^2) / 2 (actions.py)
        f, g = value_and_grad(xi * t)
        return f, g * (half_xi * (1.0 - t * t))

    starts = [np.zeros((1, dim))]
    if previous is not None and np.all(np.isfinite(previous)):
        starts.insert(0, alpha_from_action(np.reshape(previous, (1, dim)), xi))
    if s.n_grid_starts > 0 and s.grid_levels:
        G = _grid(s.grid_levels, dim)
        fG, _ = value_and_grad(action_from_alpha(G, xi))
        order = np.argsort(fG, kind="stable")[: s.n_grid_starts]
        starts.append(G[order])
    res = irprop_plus(fg, np.vstack(starts), s.rprop)
    k = int(np.argmin(res.f))
    return action_from_alpha(res.x[k], xi), float(res.f[k])
