"""Cholesky helpers: a jitter ladder, in-place extension (GrowingCholesky), row removal and
insertion in O(N^2)."""

from __future__ import annotations

import numpy as np
from scipy.linalg import blas, lapack, solve_triangular

#: Relative jitter levels tried (times the mean diagonal) when a Cholesky factorisation fails.
JITTER_LADDER = (0.0, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4)


class CholeskyError(np.linalg.LinAlgError):
    """The matrix is not positive definite even after the largest jitter of the ladder."""


def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ B through SciPy's BLAS (float64, C-ordered result for C-ordered inputs).

    NumPy and SciPy wheels ship separate OpenBLAS builds with separate thread pools;
    alternating NumPy matrix products with SciPy factorisations makes the pools fight for
    the cores (about 10 ms per switch on 2 cores). The GP therefore keeps its matrix-matrix
    products on SciPy's BLAS, like its LAPACK calls.
    """
    return blas.dgemm(1.0, np.asarray(B, dtype=np.float64).T, np.asarray(A, dtype=np.float64).T).T


def _potrf(A: np.ndarray) -> tuple[np.ndarray, int]:
    """Lower Cholesky factor of A (LAPACK potrf, no finiteness check) and the info code."""
    L, info = lapack.dpotrf(A, lower=1, clean=1, overwrite_a=0)
    return L, info


def jittered_cholesky(K: np.ndarray, name: str = "K") -> tuple[np.ndarray, float]:
    """Lower Cholesky factor of K + jitter * I with the smallest jitter of JITTER_LADDER that works.

    Returns (L, jitter). Raises CholeskyError naming `name` when every level fails or K is not
    finite (never returns NaN).
    """
    if not np.all(np.isfinite(K)):
        raise CholeskyError(f"{name} has non-finite entries; cannot factorise")
    scale = float(np.mean(np.diag(K))) if K.shape[0] else 1.0
    scale = scale if scale > 0 else 1.0
    n = K.shape[0]
    for rel in JITTER_LADDER:
        jitter = rel * scale
        A = K if jitter == 0.0 else K + jitter * np.eye(n)
        L, info = _potrf(A)
        if info == 0 and np.all(np.isfinite(L)) and np.all(np.diag(L) > 0):
            return L, jitter
    raise CholeskyError(
        f"{name} ({n} x {n}) is not positive definite even with jitter "
        f"{JITTER_LADDER[-1]:g} x mean diagonal ({JITTER_LADDER[-1] * scale:.3g})"
    )


def cholesky_inverse(L: np.ndarray) -> np.ndarray:
    """(L L^T)^-1 from the lower Cholesky factor L (LAPACK potri), symmetric."""
    Kinv, info = lapack.dpotri(L, lower=1)
    if info != 0:
        raise CholeskyError(f"potri failed with info={info}")
    Kinv = np.tril(Kinv)
    Kinv += np.tril(Kinv, -1).T
    return Kinv


def solve_lower(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """L^-1 b for lower-triangular L."""
    return solve_triangular(L, b, lower=True, check_finite=False)


def cho_solve_lower(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(L L^T)^-1 b for lower-triangular L, as two triangular solves, which take L in either
    memory order (scipy's cho_solve copies a C-ordered factor to Fortran order on every call:
    444 ms at N = 4000 against 15 ms for the two solves)."""
    return solve_triangular(L, solve_lower(L, b), lower=True, trans="T", check_finite=False)


def _trtrs(A: np.ndarray, n: int, b: np.ndarray, trans: int) -> np.ndarray:
    """L^-1 b (trans 0) or L^-T b (trans 1) for the lower factor L = A[:n, :n] of a
    Fortran-ordered A, passed to LAPACK as its first n columns with leading dimension
    A.shape[0] (no copy of A)."""
    x, info = lapack.dtrtrs(A[:, :n], b, lower=1, trans=trans)
    if info != 0:
        raise CholeskyError(f"triangular solve failed with info={info}")
    return x


class GrowingCholesky:
    """Lower Cholesky factor L (n x n) of a matrix that grows by appended rows and columns.

    L is the leading block of a Fortran-ordered (capacity x capacity) buffer: `append`
    writes the new rows in place, O(N^2 M) with no copy of L, and the capacity grows by
    GROWTH when full (one O(N^2) copy, amortised O(N) per appended row). Solves hand the
    buffer to LAPACK with its leading dimension, so they copy nothing either. Rows below n
    are never read, and the leading n x n block is never written again: a view `L` taken
    earlier stays valid after later appends.
    """

    GROWTH = 1.5

    def __init__(self, L: np.ndarray) -> None:
        if L.ndim != 2 or L.shape[0] != L.shape[1]:
            raise ValueError(f"L must be square, got shape {L.shape}")
        self._buf = np.asfortranarray(L, dtype=np.float64)  # potrf's output: no copy
        self.n = int(L.shape[0])

    @property
    def capacity(self) -> int:
        return int(self._buf.shape[0])

    @property
    def L(self) -> np.ndarray:
        """The factor (n, n), a read-only view of the buffer."""
        view = self._buf[: self.n, : self.n]
        view.flags.writeable = False
        return view

    def solve(self, b: np.ndarray) -> np.ndarray:
        """L^-1 b for b (n,) or (n, k)."""
        return _trtrs(self._buf, self.n, b, 0)

    def solve_transposed(self, b: np.ndarray) -> np.ndarray:
        """L^-T b for b (n,) or (n, k)."""
        return _trtrs(self._buf, self.n, b, 1)

    def cho_solve(self, b: np.ndarray) -> np.ndarray:
        """(L L^T)^-1 b for b (n,) or (n, k)."""
        return self.solve_transposed(self.solve(b))

    def append(
        self, B: np.ndarray, C: np.ndarray, min_pivot2: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Extend L to the factor of [[A, B], [B^T, C]] (B (n, m), C (m, m)) in place, O(N^2 M).

        Returns the new blocks (L21 (m, n), L22 (m, m)). Raises CholeskyError, leaving L as
        it was, when the Schur complement is not positive definite or a new squared pivot is
        <= min_pivot2 (the caller then refactorises with the jitter ladder).
        """
        n, m = self.n, C.shape[0]
        L21 = self.solve(B).T if n else np.zeros((m, 0))
        schur = C - matmul(L21, L21.T)
        L22, info = _potrf(schur)
        if info != 0 or not np.all(np.isfinite(L22)) or not np.all(np.diag(L22) ** 2 > min_pivot2):
            raise CholeskyError("Schur complement of the appended block is not positive definite")
        if n + m > self.capacity:
            cap = max(n + m, int(self.GROWTH * self.capacity) + 1)
            buf = np.zeros((cap, cap), order="F")
            buf[:n, :n] = self._buf[:n, :n]
            self._buf = buf
        # rows n.. of columns ..n+m are zero above the diagonal: the buffer is zeroed when
        # allocated and those entries were never written
        self._buf[n : n + m, :n] = L21
        self._buf[n : n + m, n : n + m] = L22
        self.n = n + m
        return L21, L22


def _rank_one_update(
    L: np.ndarray, x: np.ndarray, sign: float, min_pivot2: float = 0.0
) -> np.ndarray:
    """Lower factor of L L^T + sign * x x^T (sign = +1 update, -1 downdate), O(N^2).

    Raises CholeskyError if a squared pivot drops to <= min_pivot2.
    """
    L = L.copy()
    x = x.copy()
    n = L.shape[0]
    for k in range(n):
        lkk = L[k, k]
        r2 = lkk * lkk + sign * x[k] * x[k]
        if not r2 > min_pivot2:
            raise CholeskyError("rank-one downdate made the matrix indefinite")
        r = np.sqrt(r2)
        c, s = r / lkk, x[k] / lkk
        L[k, k] = r
        if k + 1 < n:
            col = L[k + 1 :, k]
            col[:] = (col + sign * s * x[k + 1 :]) / c
            x[k + 1 :] = c * x[k + 1 :] - s * col
    return L


def cholesky_delete(L: np.ndarray, i: int) -> np.ndarray:
    """Cholesky factor of A with row and column i removed, given L = chol(A), in O(N^2)."""
    n = L.shape[0]
    out = np.delete(np.delete(L, i, axis=0), i, axis=1)
    if i < n - 1:
        out[i:, i:] = _rank_one_update(L[i + 1 :, i + 1 :], L[i + 1 :, i], +1.0)
    return out


def cholesky_insert(
    L: np.ndarray, i: int, b: np.ndarray, c: float, min_pivot2: float = 0.0
) -> np.ndarray:
    """Cholesky factor of A with a row/column inserted at index i, given L = chol(A), O(N^2).

    b (N,) are the new off-diagonal entries against the old rows (in old order), c the new
    diagonal entry. Raises CholeskyError when a squared pivot is <= min_pivot2.
    """
    n = L.shape[0]
    L11, L31, L33 = L[:i, :i], L[i:, :i], L[i:, i:]
    l21 = solve_lower(L11, b[:i]) if i else np.zeros(0)
    d2 = c - l21 @ l21
    if not d2 > min_pivot2:
        raise CholeskyError("inserted row makes the matrix indefinite")
    l22 = np.sqrt(d2)
    l32 = (b[i:] - L31 @ l21) / l22
    out = np.zeros((n + 1, n + 1))
    out[:i, :i] = L11
    out[i, :i] = l21
    out[i, i] = l22
    out[i + 1 :, :i] = L31
    out[i + 1 :, i] = l32
    if i < n:
        out[i + 1 :, i + 1 :] = _rank_one_update(L33, l32, -1.0, min_pivot2)
    return out
