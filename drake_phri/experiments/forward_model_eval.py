"""How good a probabilistic prediction is: SMSE, NLPD and calibration (Gaussian predictions).

For targets y (N,) and Gaussian predictions N(mean, std^2) (N,):
  SMSE = mean((y - mean)^2) / var(y)        (1 = as good as predicting y's own mean;
                                              Rasmussen & Williams 2006, sec. 2.5)
  NLPD = mean(0.5 log(2 pi std^2) + (y - mean)^2 / (2 std^2))   (nats per point; lower is better)
  calibration(k) = fraction of points with |y - mean| <= k std  (a calibrated Gaussian
                                              gives 0.683 at k = 1 and 0.954 at k = 2)

evaluate_forward_model() applies them to a learned ForwardModel on held-out transitions:
one-step-ahead predictions of the change of each modelled entry [x, z, theta, d, d_dot,
tau] from the measured (s, a), compared with the measured change.

Pure NumPy (no pydrake), so the learning code and notebooks can use it too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_phri.learning.vectors import MODELLED, STATE_NAMES

# Calibration of an exactly Gaussian error: P(|e| <= k sigma) = erf(k / sqrt(2)).
GAUSSIAN_COVERAGE = {1: math.erf(1 / math.sqrt(2)), 2: math.erf(2 / math.sqrt(2))}


def _check(y, mean, std=None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    y = np.asarray(y, dtype=float)
    mean = np.asarray(mean, dtype=float)
    if y.ndim != 1 or y.shape != mean.shape:
        raise ValueError(
            f"prediction metrics: 'y' and 'mean' must be 1-D of equal length, "
            f"got {y.shape} and {mean.shape}"
        )
    if y.size == 0:
        raise ValueError("prediction metrics: 'y' is empty")
    for name, a in (("y", y), ("mean", mean)):
        if not np.all(np.isfinite(a)):
            raise ValueError(
                f"prediction metrics: '{name}' has a non-finite value at row "
                f"{int(np.argmax(~np.isfinite(a)))}"
            )
    if std is None:
        return y, mean, None
    std = np.asarray(std, dtype=float)
    if std.shape != y.shape:
        raise ValueError(f"prediction metrics: 'std' must have shape {y.shape}, got {std.shape}")
    bad = ~(np.isfinite(std) & (std > 0))
    if np.any(bad):
        raise ValueError(
            f"prediction metrics: 'std' must be finite and > 0, row {int(np.argmax(bad))} "
            f"is {std[int(np.argmax(bad))]}"
        )
    return y, mean, std


def smse(y, mean) -> float:
    """Standardised mean squared error: MSE / var(y) (nan if y is constant)."""
    y, mean, _ = _check(y, mean)
    var = float(np.var(y))
    if var <= 0.0:
        return float("nan")
    return float(np.mean((y - mean) ** 2) / var)


def nlpd(y, mean, std) -> float:
    """Mean negative log predictive density of y under N(mean, std^2), nats per point."""
    y, mean, std = _check(y, mean, std)
    z = (y - mean) / std
    return float(np.mean(0.5 * np.log(2.0 * np.pi) + np.log(std) + 0.5 * z * z))


def calibration(y, mean, std, k: float) -> float:
    """Fraction of points whose error |y - mean| is at most k std."""
    if not k > 0:
        raise ValueError(f"calibration: k must be > 0, got {k}")
    y, mean, std = _check(y, mean, std)
    return float(np.mean(np.abs(y - mean) <= k * std))


@dataclass
class PredictionEvaluation:
    """One-step predictions of the modelled changes on held-out transitions.

    names (6): the modelled state entries; truth, mean, std (N, 6): the measured change,
    the predicted mean change and its predictive std (noise included where the model
    includes it); metrics: per name {smse, nlpd, within_1_sigma, within_2_sigma}.
    """

    names: tuple[str, ...]
    truth: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    metrics: dict[str, dict[str, float]]


def prediction_metrics(truth: np.ndarray, mean: np.ndarray, std: np.ndarray, names) -> dict:
    """{name: {smse, nlpd, within_1_sigma, within_2_sigma}} for columns of (N, K) arrays."""
    truth, mean, std = (np.asarray(a, dtype=float) for a in (truth, mean, std))
    if truth.ndim != 2 or truth.shape != mean.shape or truth.shape != std.shape:
        raise ValueError(
            f"prediction metrics: truth, mean and std must be equal (N, K) arrays, got "
            f"{truth.shape}, {mean.shape}, {std.shape}"
        )
    if truth.shape[1] != len(names):
        raise ValueError(f"prediction metrics: {truth.shape[1]} columns but {len(names)} names")
    out = {}
    for j, name in enumerate(names):
        y, m, s = truth[:, j], mean[:, j], std[:, j]
        out[name] = {
            "smse": smse(y, m),
            "nlpd": nlpd(y, m, s),
            "within_1_sigma": calibration(y, m, s, 1.0),
            "within_2_sigma": calibration(y, m, s, 2.0),
        }
    return out


def evaluate_forward_model(model, transitions) -> PredictionEvaluation:
    """One-step-ahead predictions of a fitted ForwardModel on held-out Transitions."""
    if len(transitions) < 2:
        raise ValueError(
            f"evaluate_forward_model: needs at least 2 held-out transitions, got {len(transitions)}"
        )
    idx = np.array(MODELLED)
    truth = transitions.next_states[:, idx] - transitions.states[:, idx]
    mean, var = model.predict_change(transitions.states, transitions.actions)
    std = np.sqrt(np.maximum(var, 1e-300))
    names = tuple(STATE_NAMES[i] for i in MODELLED)
    metrics = prediction_metrics(truth, mean, std, names)
    return PredictionEvaluation(names, truth, mean, std, metrics)
