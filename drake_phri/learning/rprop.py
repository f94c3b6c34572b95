"""iRprop+ (Igel and Huesken, 2000), batched over independent starts.

Each row of x is one independent minimisation; each parameter has its own step size.
Settings as in the paper's implementation: eta+ = 1.2, eta- = 0.5, initial step 0.1,
step bounds [1e-6, 50]. On a sign change of the gradient the step shrinks and, if the
objective got worse, the previous move is undone (the "+" of iRprop+). Stops after
max_iter iterations or when every entry has converged (step below step_tol, or
|gradient| * step below f_tol).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass
class RpropSettings:
    """Settings of iRprop+."""

    eta_plus: float = 1.2
    eta_minus: float = 0.5
    step0: float = 0.1
    step_min: float = 1e-6
    step_max: float = 50.0
    max_iter: int = 30
    step_tol: float = 1e-4  # an entry has converged when its step size is below this
    f_tol: float = 0.0  # ... or when |gradient| * step (the change a step makes) is below this


@dataclass
class RpropResult:
    """Best point and value found per row, and the number of iterations run."""

    x: np.ndarray  # (K, P)
    f: np.ndarray  # (K,)
    n_iter: int
    n_evals: int


def irprop_plus(
    fun_and_grad: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    settings: RpropSettings | None = None,
) -> RpropResult:
    """Minimises each row of x0 (K, P) independently; fun_and_grad(x) -> f (K,), g (K, P)."""
    s = settings or RpropSettings()
    x = np.array(x0, dtype=float, copy=True)
    if x.ndim != 2:
        raise ValueError(f"x0 must be (K, P), got shape {x.shape}")
    f, g = fun_and_grad(x)
    f = np.asarray(f, dtype=float).copy()
    g = np.asarray(g, dtype=float).copy()
    n_evals = 1
    best_x, best_f = x.copy(), f.copy()
    step = np.full_like(x, s.step0)
    g_prev = np.zeros_like(x)
    dx_prev = np.zeros_like(x)
    f_prev = np.full(x.shape[0], np.inf)
    it = 0
    for it in range(1, s.max_iter + 1):  # noqa: B007 (it is returned)
        prod = g * g_prev
        inc, dec = prod > 0, prod < 0
        step = np.where(inc, np.minimum(step * s.eta_plus, s.step_max), step)
        step = np.where(dec, np.maximum(step * s.eta_minus, s.step_min), step)
        dx = np.where(dec, 0.0, -np.sign(g) * step)
        worse = dec & (f > f_prev)[:, None]
        dx = np.where(worse, -dx_prev, dx)
        g = np.where(dec, 0.0, g)
        x = x + dx
        g_prev, dx_prev, f_prev = g, dx, f
        f, g = fun_and_grad(x)
        f = np.asarray(f, dtype=float).copy()
        g = np.asarray(g, dtype=float).copy()
        n_evals += 1
        better = f < best_f
        best_x[better] = x[better]
        best_f[better] = f[better]
        if np.all((step < s.step_tol) | (np.abs(g) * step < s.f_tol)):
            break
    return RpropResult(x=best_x, f=best_f, n_iter=it, n_evals=n_evals)
