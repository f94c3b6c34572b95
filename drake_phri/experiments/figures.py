"""The report's figures (matplotlib, Agg canvas; no pyplot, no display needed).

Each function takes plain arrays, draws one PNG and writes it atomically
(artifacts.atomic_write_bytes); it returns the path. They hold no experiment logic:
reproduce.py computes, these only draw, so they can be tested on synthetic data.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from drake_phri.learning.artifacts import atomic_write_bytes

DPI = 110
COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
POINT_MARKERS = ("*", "P", "X", "D")


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Renders `fig` as PNG to `path` atomically."""
    path = Path(path)
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    atomic_write_bytes(path, buf.getvalue())
    return path


def _finish_grid(fig: Figure, axes, used: int, title: str, legend_loc: str, path) -> Path:
    """Hides the grid's unused panels, labels the bottom row's time axes, puts the legend
    in the first panel, titles and saves the figure."""
    cols = len(axes[0])
    for k in range(used, len(axes) * cols):
        axes[k // cols][k % cols].set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    axes[0][0].legend(loc=legend_loc, fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def _finish(fig: Figure, ax, xlabel: str, ylabel: str, legend_size: int, set_title, title: str,
            path) -> Path:
    """Labels `ax`, draws its grid and legend, titles the figure (`set_title`: the axes'
    set_title or the figure's suptitle) and saves it."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=legend_size)
    set_title(title)
    fig.tight_layout()
    return save_figure(fig, path)


def _array(name: str, a, ndim: int) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != ndim:
        raise ValueError(f"figure: array '{name}' must be {ndim}-D, got shape {a.shape}")
    return a


def forward_model_prediction(
    path: str | Path,
    t,
    names: Sequence[str],
    truth,
    mean,
    std,
    title: str = "Forward model, one-step prediction on a held-out trajectory",
) -> Path:
    """One panel per predicted dimension: measured change, predicted mean, +-2 sigma band.

    t (N,), truth/mean/std (N, K) with K = len(names).
    """
    t = _array("t", t, 1)
    truth, mean, std = (_array(n, a, 2) for n, a in (("truth", truth), ("mean", mean),
                                                     ("std", std)))
    if not truth.shape == mean.shape == std.shape == (t.size, len(names)):
        raise ValueError(
            f"figure: truth/mean/std must be ({t.size}, {len(names)}), got "
            f"{truth.shape}, {mean.shape}, {std.shape}"
        )
    cols = 2
    rows = int(np.ceil(len(names) / cols))
    fig = Figure(figsize=(10, 2.3 * rows + 0.6))
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True)
    for j, name in enumerate(names):
        ax = axes[j // cols][j % cols]
        ax.fill_between(t, mean[:, j] - 2 * std[:, j], mean[:, j] + 2 * std[:, j],
                        color="tab:blue", alpha=0.25, lw=0, label="mean +- 2 sigma")
        ax.plot(t, mean[:, j], color="tab:blue", lw=1.2, label="predicted")
        ax.plot(t, truth[:, j], color="black", lw=0.9, ls="--", label="measured")
        ax.set_ylabel(f"change of {name}")
        ax.grid(alpha=0.3)
    return _finish_grid(fig, axes, len(names), title, "upper right", path)


def ard_heatmap(
    path: str | Path,
    inverse_lengthscales,
    output_names: Sequence[str],
    input_names: Sequence[str],
    title: str = "ARD relevance: inverse lengthscales (standardised inputs)",
) -> Path:
    """Heatmap (log colour scale) of inverse lengthscales, outputs (rows) x inputs (cols)."""
    rel = _array("inverse_lengthscales", inverse_lengthscales, 2)
    if rel.shape != (len(output_names), len(input_names)):
        raise ValueError(
            f"figure: inverse_lengthscales must be ({len(output_names)}, {len(input_names)}), "
            f"got {rel.shape}"
        )
    if not np.all(np.isfinite(rel) & (rel > 0)):
        raise ValueError("figure: inverse_lengthscales must be finite and > 0")
    fig = Figure(figsize=(1.0 + 0.75 * len(input_names), 1.2 + 0.55 * len(output_names)))
    ax = fig.subplots()
    lo, hi = float(rel.min()), float(rel.max())
    norm = LogNorm(vmin=lo, vmax=hi if hi > lo else lo * 10)
    im = ax.imshow(rel, cmap="viridis", norm=norm, aspect="auto")
    ax.set_xticks(range(len(input_names)), labels=list(input_names), rotation=45, ha="right")
    ax.set_yticks(range(len(output_names)), labels=[f"d {n}" for n in output_names])
    ax.set_xlabel("input of [s, a]")
    ax.set_ylabel("predicted change")
    for i in range(rel.shape[0]):
        for j in range(rel.shape[1]):
            bright = norm(rel[i, j]) > 0.6
            ax.text(j, i, f"{rel[i, j]:.2g}", ha="center", va="center", fontsize=7,
                    color="black" if bright else "white")
    fig.colorbar(im, ax=ax, label="1 / lengthscale")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def human_behaviour(
    path: str | Path,
    x_dot,
    z_dot,
    tau,
    title: str = "Interaction force predicted by the robot's forward model",
) -> Path:
    """Left: predicted tau over the (x_dot, z_dot) action grid; right: the two slices
    through zero (push/pull with z_dot = 0, lift/lower with x_dot = 0).

    x_dot (nx,), z_dot (nz,), tau (nz, nx): tau[i, j] at (x_dot[j], z_dot[i]).
    """
    x_dot, z_dot = _array("x_dot", x_dot, 1), _array("z_dot", z_dot, 1)
    tau = _array("tau", tau, 2)
    if tau.shape != (z_dot.size, x_dot.size):
        raise ValueError(f"figure: tau must be ({z_dot.size}, {x_dot.size}), got {tau.shape}")
    fig = Figure(figsize=(11, 4.2))
    ax, ax2 = fig.subplots(1, 2)
    cs = ax.contourf(x_dot, z_dot, tau, levels=15, cmap="magma")
    fig.colorbar(cs, ax=ax, label="predicted tau after one period (N m)")
    ax.set_xlabel("x_dot (m/s): pull toward robot <  0  > push toward human")
    ax.set_ylabel("z_dot (m/s): lower <  0  > lift")
    ax.set_xticks(np.linspace(x_dot[0], x_dot[-1], 5))
    ax.set_yticks(np.linspace(z_dot[0], z_dot[-1], 5))
    ax.axhline(0, color="white", lw=0.6, alpha=0.6)
    ax.axvline(0, color="white", lw=0.6, alpha=0.6)
    i0 = int(np.argmin(np.abs(z_dot)))
    j0 = int(np.argmin(np.abs(x_dot)))
    ax2.plot(x_dot, tau[i0, :], color="tab:red", marker="o", ms=3,
             label=f"push/pull (z_dot = {z_dot[i0]:.2g})")
    ax2.plot(z_dot, tau[:, j0], color="tab:blue", marker="s", ms=3,
             label=f"lift/lower (x_dot = {x_dot[j0]:.2g})")
    return _finish(fig, ax2, "action (m/s)", "predicted tau (N m)", 8, fig.suptitle, title, path)


def step_responses(
    path: str | Path,
    responses: Mapping[str, Sequence[tuple[np.ndarray, np.ndarray]]],
    goal_t,
    goal_d,
    band: float = 0.05,
    title: str = "Step response of the ball position d",
) -> Path:
    """One panel per policy with every trial's d(t), the goal d*(t) and the final goal's
    +-band (fraction of the step) settling band.

    responses: {policy: [(t (N,), d (N,)), ...]}; goal_t, goal_d: the goal schedule
    (piecewise constant, goal_d[i] from goal_t[i]).
    """
    goal_t, goal_d = _array("goal_t", goal_t, 1), _array("goal_d", goal_d, 1)
    if goal_t.shape != goal_d.shape or goal_t.size == 0:
        raise ValueError("figure: goal_t and goal_d must be non-empty and of equal length")
    if not responses:
        raise ValueError("figure: responses is empty")
    n = len(responses)
    cols = min(n, 2)
    rows = int(np.ceil(n / cols))
    fig = Figure(figsize=(5.2 * cols, 3.2 * rows + 0.5))
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True)
    step = abs(goal_d[-1] - goal_d[-2]) if goal_d.size > 1 else 1.0
    for k, (name, trials) in enumerate(responses.items()):
        ax = axes[k // cols][k % cols]
        t_end = max([float(np.max(t)) for t, _ in trials] + [float(goal_t[-1])])
        gt = np.append(goal_t, t_end)
        gd = np.append(goal_d, goal_d[-1])
        ax.axhspan(goal_d[-1] - band * step, goal_d[-1] + band * step, xmin=0, xmax=1,
                   color="tab:green", alpha=0.15, lw=0, label=f"+-{band:.0%} band")
        ax.step(gt, gd, where="post", color="black", lw=1.0, ls="--", label="goal d*")
        for i, (t, d) in enumerate(trials):
            t, d = _array("t", t, 1), _array("d", d, 1)
            ax.plot(t, d, lw=1.0, color=COLORS[i % len(COLORS)], alpha=0.85)
        ax.set_title(f"{name} ({len(trials)} trials)", fontsize=10)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.set_ylabel("d")
    return _finish_grid(fig, axes, n, title, "lower right", path)


def interaction_force(
    path: str | Path,
    t,
    series: Mapping[str, tuple[np.ndarray, np.ndarray]],
    ylabel: str = "tau (N m)",
    title: str = "Interaction force over trials (mean +- std)",
) -> Path:
    """Mean +- std over trials against time, one curve per variant.

    t (N,); series: {variant: (mean (N,), std (N,))}.
    """
    t = _array("t", t, 1)
    if not series:
        raise ValueError("figure: series is empty")
    fig = Figure(figsize=(9, 4))
    ax = fig.subplots()
    for k, (name, (mean, std)) in enumerate(series.items()):
        mean, std = _array("mean", mean, 1), _array("std", std, 1)
        if mean.shape != t.shape or std.shape != t.shape:
            raise ValueError(f"figure: series '{name}' must have {t.size} samples")
        c = COLORS[k % len(COLORS)]
        ax.fill_between(t, mean - std, mean + std, color=c, alpha=0.2, lw=0)
        ax.plot(t, mean, color=c, lw=1.4, label=name)
    return _finish(fig, ax, "t (s)", ylabel, 8, ax.set_title, title, path)


def learning_curve(
    path: str | Path,
    curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
    dashed: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    points: Mapping[str, tuple[float, float]] | None = None,
    xlabel: str = "robot data used to train the policy (s)",
    ylabel: str = "mean task cost per control period",
    title: str = "Learning curve",
) -> Path:
    """Task cost against robot data used: one solid line (markers numbered by iteration)
    per entry of `curves`, one dashed line per entry of `dashed` (same colours in order),
    and single labelled black markers `points` {label: (x, y)} (one marker shape each).

    curves, dashed: {run: (data_seconds (K,), cost (K,))}.
    """
    if not curves:
        raise ValueError("figure: curves is empty")
    fig = Figure(figsize=(8, 4.2))
    ax = fig.subplots()

    def draw(series, style, marker):
        for k, (name, (x, y)) in enumerate(series.items()):
            x = _array("data_seconds", x, 1)
            y = np.asarray([np.nan if v is None else v for v in np.atleast_1d(y)], dtype=float)
            if x.shape != y.shape:
                raise ValueError(f"figure: curve '{name}': x {x.shape} and y {y.shape} differ")
            ax.plot(x, y, ls=style, marker=marker, color=COLORS[k % len(COLORS)], label=name)
            if style == "-":
                for i, (xi, yi) in enumerate(zip(x, y, strict=True)):
                    ax.annotate(str(i), (xi, yi), textcoords="offset points", xytext=(3, 4),
                                fontsize=7)

    draw(curves, "-", "o")
    draw(dashed or {}, "--", ".")
    for k, (name, (x, y)) in enumerate((points or {}).items()):
        if y is not None and np.isfinite(y):
            ax.plot([x], [y], marker=POINT_MARKERS[k % len(POINT_MARKERS)], ms=11, ls="none",
                    color="black", label=name)
    return _finish(fig, ax, xlabel, ylabel, 7, ax.set_title, title, path)
