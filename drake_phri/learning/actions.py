"""The bounded action map of the paper and its derivative.

a_j = xi_j (1 - exp(-alpha_j)) / (1 + exp(-alpha_j)) = xi_j tanh(alpha_j / 2), so any real
alpha gives an action strictly inside (-xi_j, xi_j); da_j/dalpha_j = xi_j (1 - tanh^2) / 2.
"""

from __future__ import annotations

import numpy as np


def _xi(xi) -> np.ndarray:
    xi = np.asarray(xi, dtype=float)
    if xi.ndim != 1 or not np.all(np.isfinite(xi)) or np.any(xi <= 0):
        raise ValueError(f"action bounds xi must be positive finite values, got {xi}")
    return xi


def check_max_velocity(max_velocity, owner: str = "") -> np.ndarray:
    """The action bounds xi = [x_dot, z_dot, theta_dot] (the scenario's
    command_limits.max_velocity) as a float array, or ValueError naming `owner` (the
    system that takes them): 3 finite values > 0. The one check of every system that
    clamps or validates a command by them."""
    xi = np.asarray(max_velocity, dtype=float)
    if xi.shape != (3,) or not np.all(np.isfinite(xi)) or not np.all(xi > 0):
        where = f"{owner}: " if owner else ""
        raise ValueError(f"{where}max_velocity: needs 3 finite values > 0, got {max_velocity}")
    return xi


def action_from_alpha(alpha: np.ndarray, xi) -> np.ndarray:
    """a = xi (1 - e^-alpha) / (1 + e^-alpha), elementwise; alpha (..., 3)."""
    return _xi(xi) * np.tanh(0.5 * np.asarray(alpha, dtype=float))


def action_jacobian(alpha: np.ndarray, xi) -> np.ndarray:
    """da/dalpha, elementwise (the map is diagonal); same shape as alpha."""
    t = np.tanh(0.5 * np.asarray(alpha, dtype=float))
    return 0.5 * _xi(xi) * (1.0 - t * t)


def alpha_from_action(a: np.ndarray, xi, margin: float = 1e-6) -> np.ndarray:
    """Inverse map; actions at or beyond the bounds are pulled inside by `margin` (relative)."""
    xi = _xi(xi)
    r = np.clip(np.asarray(a, dtype=float) / xi, -1.0 + margin, 1.0 - margin)
    return 2.0 * np.arctanh(r)
