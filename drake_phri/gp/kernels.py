"""Squared-exponential ARD kernel k(x, x') = sf^2 exp(-1/2 (x - x')^T Lambda^-1 (x - x')).

Lambda = diag(lengthscales^2). Hyperparameters are parameterised in log space as
log_theta = log([ell_1, ..., ell_D, sf]) for the kernel (the GP appends log sn).
"""

from __future__ import annotations

import numpy as np

from ._validation import check_positive, check_X
from .linalg import matmul


def scaled_sqdist(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Pairwise squared Euclidean distances between the rows of A (M, D) and B (N, D), >= 0.

    Inputs should already be divided by the lengthscales (and ideally centred).
    """
    a2 = np.einsum("ij,ij->i", A, A)
    b2 = np.einsum("ij,ij->i", B, B)
    d = matmul(A, B.T)
    d *= -2.0
    d += a2[:, None]
    d += b2[None, :]
    np.maximum(d, 0.0, out=d)
    return d


def _se_ard(X1: np.ndarray, X2: np.ndarray, ell: np.ndarray, sf: float) -> np.ndarray:
    """Kernel matrix without input checks (X1, X2 already float64 and validated)."""
    center = X2.mean(axis=0)
    d = scaled_sqdist((X1 - center) / ell, (X2 - center) / ell)
    d *= -0.5
    np.exp(d, out=d)
    d *= sf * sf
    return d


def se_ard_kernel(X1, X2=None, lengthscales=1.0, signal_std: float = 1.0) -> np.ndarray:
    """SE-ARD kernel matrix K[i, j] = k(X1[i], X2[j]) of shape (M, N); X2 defaults to X1."""
    X1 = check_X("X1", X1)
    X2 = X1 if X2 is None else check_X("X2", X2, X1.shape[1])
    ell = check_positive("lengthscales", lengthscales, X1.shape[1])
    sf = float(check_positive("signal_std", signal_std, 1)[0])
    return _se_ard(X1, X2, ell, sf)


def se_ard_kernel_gradient(X, lengthscales=1.0, signal_std: float = 1.0) -> np.ndarray:
    """dK/dlog_theta for K = se_ard_kernel(X), shape (N, N, D + 1).

    Slices 0..D-1 are d/dlog ell_d = K * (x_id - x_jd)^2 / ell_d^2, slice D is
    d/dlog sf = 2 K. Materialises the full tensor: meant for checks and small N
    (GaussianProcess uses a contraction that never builds it).
    """
    X = check_X("X", X)
    ell = check_positive("lengthscales", lengthscales, X.shape[1])
    sf = float(check_positive("signal_std", signal_std, 1)[0])
    K = _se_ard(X, X, ell, sf)
    diff = (X[:, None, :] - X[None, :, :]) / ell
    grad = np.empty(K.shape + (X.shape[1] + 1,))
    grad[..., :-1] = K[..., None] * diff**2
    grad[..., -1] = 2.0 * K
    return grad


def se_ard_kernel_input_gradient(Xs, X, lengthscales=1.0, signal_std: float = 1.0) -> np.ndarray:
    """d k(Xs[m], X[n]) / d Xs[m] of shape (M, N, D): -k (xs - x) / ell^2."""
    Xs = check_X("Xs", Xs)
    X = check_X("X", X, Xs.shape[1])
    ell = check_positive("lengthscales", lengthscales, X.shape[1])
    sf = float(check_positive("signal_std", signal_std, 1)[0])
    K = _se_ard(Xs, X, ell, sf)
    return -K[..., None] * (Xs[:, None, :] - X[None, :, :]) / ell**2
