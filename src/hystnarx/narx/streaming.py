"""Identification in bounded memory: the regressor matrix streamed in row blocks (TSQR).

FROLS (eq. 6–7 with the ERR) and least squares only ever need inner products of the
columns of ``[Ψ | y]``. Let ``A = [Ψ | y | 1]`` (N × (M+2), the column of ones carries the
residual mean) and ``A = Q R`` its thin QR factorisation. Since ``Q`` has orthonormal
columns, every inner product of combinations of columns of ``A`` equals the inner product of
the same combinations of columns of ``R``: ``⟨A c, A d⟩ = ⟨R c, R d⟩``. So

* ``R`` is accumulated block by block — ``R ← qr([R; A_block])`` (the "tall-skinny QR",
  Demmel et al., *SIAM J. Sci. Comput.* 34(1), 2012) — with one block of rows of Ψ in
  memory at a time (:func:`stacked_r`);
* FROLS runs its modified Gram–Schmidt on the (M+2)-row columns of ``R`` instead of the
  N-row columns of ``A`` (:func:`frols_on_r`): the same ERR values, the same selection and
  the same residual variances, to rounding;
* least squares on the selected columns is the pivoted QR of those columns of ``R``
  (``R`` is a valid "data matrix" for them: same Gram matrix, same right-hand side).

Memory: the signal matrix (N × a few rows) plus one block of ``BLOCK_BYTES`` plus ``R``,
instead of N × M × 8 bytes for Ψ (14 GB for 10⁷ samples and 85 candidates before).
``benchmarks/bench_memory.py`` measures it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..limits import IDENTIFY_BLOCK_BYTES
from .lowered import TermTable, regressor_matrix

__all__ = ["block_rows", "frols_on_r", "stacked_r"]


def block_rows(n_columns: int, block_bytes: int = IDENTIFY_BLOCK_BYTES) -> int:
    """Rows per block so that one block of ``n_columns`` float64 columns fits ``block_bytes``."""
    return max(n_columns, block_bytes // (8 * n_columns))


def stacked_r(
    table: TermTable, S: np.ndarray, start: int, target: np.ndarray, *, rows: int | None = None
) -> np.ndarray:
    """Triangular factor ``R`` of ``[Ψ | y | 1]`` for samples ``start … N−1``, block by block.

    Parameters
    ----------
    table : TermTable
        The candidate terms (lowered).
    S : ndarray, shape (N, rows)
        Signal matrix (:func:`~hystnarx.narx.lowered.signal_matrix`).
    start : int
        First sample with every lag available.
    target : ndarray, shape (N − start,)
        ``y[start:]``.
    rows : int, optional
        Rows per block (default :func:`block_rows`).

    Returns
    -------
    ndarray, shape (K, M + 2)
        Upper-triangular ``R`` (``K = min(N − start, M + 2)``); column ``M`` is the target,
        column ``M + 1`` the ones.
    """
    n = S.shape[0]
    m = len(table.term_start) - 1
    step = rows or block_rows(m + 2)
    R = np.zeros((0, m + 2))
    for a in range(start, n, step):
        b = min(a + step, n)
        block = np.empty((R.shape[0] + b - a, m + 2))
        block[: R.shape[0]] = R
        low = R.shape[0]
        block[low:, :m] = regressor_matrix(table, S[a - start : b], start)
        block[low:, m] = target[a - start : b - start]
        block[low:, m + 1] = 1.0
        R = np.linalg.qr(block, mode="r")
    return np.ascontiguousarray(R)


def frols_on_r(R: np.ndarray, n_samples: int, kmax: int, err_tol: float):
    """FROLS on the stacked ``R`` (module docstring): ``(order, err, residual variance)``.

    ``n_samples`` is the number of rows of the original regressor matrix.
    """
    m = R.shape[1] - 2
    W = np.array(R[:, :m].T, order="C", copy=True)
    b = np.ascontiguousarray(R[:, m])
    ones = np.ascontiguousarray(R[:, m + 1])
    return frols_kernel(W, b, ones, float(n_samples), kmax, err_tol, False)


@njit(cache=True)
def frols_kernel(W, b, ones, n, kmax, err_tol, on_samples):  # pragma: no cover - compiled
    """Modified Gram–Schmidt FROLS on the rows of ``W`` (candidates × columns), in place.

    ``on_samples``: the columns are the N samples themselves (``ones`` unused); the residual
    variance is ``Σ (r − mean)² / (N − 1)``. Otherwise the columns are those of the stacked R
    (module docstring): the residual mean is ``⟨1, r⟩ / n`` and its sum of squares
    ``⟨r, r⟩ − n·mean²``, the column of ones of R standing in for the N samples.
    """
    m, p = W.shape
    yy = 0.0
    for i in range(p):
        yy += b[i] * b[i]
    if yy == 0.0:
        yy = 2.220446049250313e-16
    ww = np.empty(m)
    wb = np.empty(m)
    norm0 = np.empty(m)
    for j in range(m):
        s1 = 0.0
        s2 = 0.0
        for i in range(p):
            s1 += W[j, i] * W[j, i]
            s2 += W[j, i] * b[i]
        ww[j] = s1
        wb[j] = s2
        norm0[j] = max(s1, 1e-300)
    active = np.ones(m, dtype=np.bool_)
    r = b.copy()
    order = np.empty(kmax, dtype=np.int64)
    errs = np.empty(kmax)
    var = np.empty(kmax)
    total = 0.0
    count = 0
    for _step in range(kmax):
        best = -1
        best_err = -1.0
        for j in range(m):
            if active[j] and ww[j] > 1e-10 * norm0[j]:
                e = wb[j] * wb[j] / (ww[j] * yy)
                if e > best_err:
                    best_err = e
                    best = j
        if best < 0:
            break
        active[best] = False
        q = W[best]
        qq = ww[best]
        qr = 0.0
        for i in range(p):
            qr += q[i] * r[i]
        c = qr / qq
        s1r = 0.0
        rr = 0.0
        for i in range(p):
            r[i] -= c * q[i]
            s1r += r[i] if on_samples else ones[i] * r[i]
            rr += r[i] * r[i]
        mean = s1r / n
        if on_samples:
            ss = 0.0
            for i in range(p):
                ss += (r[i] - mean) ** 2
        else:
            ss = max(rr - n * mean * mean, 0.0)
        order[count] = best
        errs[count] = best_err
        var[count] = ss / (n - 1)
        count += 1
        total += best_err
        for j in range(m):
            if not active[j]:
                continue
            w = W[j]
            d = 0.0
            for i in range(p):
                d += q[i] * w[i]
            f = d / qq
            s1 = 0.0
            s2 = 0.0
            for i in range(p):
                w[i] -= f * q[i]
                s1 += w[i] * w[i]
                s2 += w[i] * b[i]
            ww[j] = s1
            wb[j] = s2
        if err_tol >= 0.0 and total >= err_tol:
            break
    return order[:count], errs[:count], var[:count]
