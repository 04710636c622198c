"""Compiled kernels that evaluate a model from its term table.

A model is lowered to integer arrays (see :class:`TermTable`): for term ``t`` its factors are
``f_sig[j], f_lag[j], f_pow[j]`` for ``j in range(term_start[t], term_start[t + 1])``. One
generic kernel then serves every model, so no model is ever special-cased.

The signal matrix ``S`` has one row per sample and one column per signal (layout in
:func:`signal_row`). Input-derived columns are filled before a simulation; output-derived
columns are written by the kernels as the output is simulated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .terms import Kind, Signal, Term


def n_signal_rows(n_inputs: int) -> int:
    """Number of rows of the signal matrix for ``n_inputs`` inputs."""
    return 3 * n_inputs + 4


def signal_row(signal: Signal, n_inputs: int) -> int:
    """Row of ``signal`` in the signal matrix."""
    m = n_inputs
    k = signal.kind
    if k == Kind.OUTPUT:
        return 0
    if k == Kind.INPUT:
        return signal.index
    if k == Kind.SIGN_DINPUT:
        return m + signal.index
    if k == Kind.SIGN_DOUTPUT:
        return 2 * m + 1
    if k == Kind.SIGN_INPUT:
        return 2 * m + 1 + signal.index
    if k == Kind.SIGN_OUTPUT:
        return 3 * m + 2
    return 3 * m + 3


@dataclass(frozen=True)
class TermTable:
    """A model's terms lowered to flat integer arrays for the kernels."""

    term_start: np.ndarray
    f_sig: np.ndarray
    f_lag: np.ndarray
    f_pow: np.ndarray
    n_inputs: int

    @classmethod
    def from_terms(cls, terms: list[Term], n_inputs: int) -> TermTable:
        """Lower ``terms`` (for a model with ``n_inputs`` inputs)."""
        start = [0]
        sig, lag, pw = [], [], []
        for t in terms:
            for f in t.factors:
                sig.append(signal_row(f.signal, n_inputs))
                lag.append(f.lag)
                pw.append(f.power)
            start.append(len(sig))
        as_int = lambda v: np.asarray(v, dtype=np.int64)  # noqa: E731
        return cls(as_int(start), as_int(sig), as_int(lag), as_int(pw), n_inputs)

    @property
    def rows(self) -> tuple[int, int, int]:
        """Rows of ``sign(dy)``, ``sign(y)`` and ``e``."""
        m = self.n_inputs
        return 2 * m + 1, 3 * m + 2, 3 * m + 3


def signal_matrix(y: np.ndarray, x: np.ndarray, n_rows: int | None = None) -> np.ndarray:
    """Signal matrix, shape (N, rows), from measured output ``y`` (N,) and inputs ``x`` (N, m).

    Samples are rows so that every signal of one sample is contiguous in memory (the
    kernels read all of them at each step).
    """
    n, m = x.shape
    S = np.zeros((n, n_rows or n_signal_rows(m)))
    _fill_signals(
        S, np.ascontiguousarray(y, dtype=np.float64), np.ascontiguousarray(x, dtype=np.float64)
    )
    return S


@njit(cache=True)
def _fill_signals(S, y, x):  # pragma: no cover - compiled
    n, m = x.shape
    for k in range(n):
        S[k, 0] = y[k]
        S[k, 3 * m + 2] = _sign(y[k])
        if k > 0:
            S[k, 2 * m + 1] = _sign(y[k] - y[k - 1])
        for i in range(m):
            S[k, 1 + i] = x[k, i]
            S[k, 2 * m + 2 + i] = _sign(x[k, i])
            if k > 0:
                S[k, m + 1 + i] = _sign(x[k, i] - x[k - 1, i])


def regressor_matrix(table: TermTable, S: np.ndarray, start: int) -> np.ndarray:
    """Regressor matrix Ψ (eq. 6) for samples ``start … N-1`` (vectorised over samples)."""
    n = S.shape[0]
    n_terms = len(table.term_start) - 1
    psi = np.ones((n - start, n_terms))
    for t in range(n_terms):
        for j in range(table.term_start[t], table.term_start[t + 1]):
            col = S[start - table.f_lag[j] : n - table.f_lag[j], table.f_sig[j]]
            p = table.f_pow[j]
            psi[:, t] *= col if p == 1 else col**p
    return psi


@njit(cache=True)
def _sign(v):  # pragma: no cover - compiled
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@njit(cache=True)
def _eval_model(S, k, term_start, f_sig, f_lag, f_pow, coef):  # pragma: no cover - compiled
    acc = 0.0
    for t in range(coef.shape[0]):
        v = coef[t]
        for j in range(term_start[t], term_start[t + 1]):
            x = S[k - f_lag[j], f_sig[j]]
            p = f_pow[j]
            if p == 1:
                v *= x
            else:
                v *= x**p
        acc += v
    return acc


@njit(cache=True)
def free_run_kernel(
    S, start, stop, term_start, f_sig, f_lag, f_pow, coef, sdy_row, sy_row, limit
):  # pragma: no cover - compiled
    """Simulate samples ``start … stop-1`` in place; return the first diverging index or -1."""
    # The term loop of _eval_model is written out here on purpose: calling it costs 5× the
    # time per sample (13 ms against 2.7 ms for 100k samples of eq. 13; numba does not inline).
    nt = coef.shape[0]
    for k in range(start, stop):
        acc = 0.0
        for t in range(nt):
            v = coef[t]
            for j in range(term_start[t], term_start[t + 1]):
                x = S[k - f_lag[j], f_sig[j]]
                p = f_pow[j]
                if p == 1:
                    v *= x
                else:
                    v *= x**p
            acc += v
        S[k, 0] = acc
        if not (abs(acc) <= limit):
            return k
        S[k, sdy_row] = _sign(acc - S[k - 1, 0])
        S[k, sy_row] = _sign(acc)
    return -1


@njit(cache=True)
def n_step_kernel(
    S,
    Smeas,
    start,
    horizon,
    term_start,
    f_sig,
    f_lag,
    f_pow,
    coef,
    sdy_row,
    sy_row,
    max_lag,
    limit,
):  # pragma: no cover - compiled
    """Block ``horizon``-step-ahead prediction: restart from measured data every block.

    Predictions are written to ``S[:, 0]`` of samples ``start …`` only at the end, so that
    each block restarts from the measured output.
    """
    n = S.shape[0]
    out = Smeas[:, 0].copy()
    b = start
    while b < n:
        for k in range(b - max_lag, b):
            S[k, 0] = Smeas[k, 0]
            S[k, sdy_row] = Smeas[k, sdy_row]
            S[k, sy_row] = Smeas[k, sy_row]
        stop = min(b + horizon, n)
        bad = free_run_kernel(
            S, b, stop, term_start, f_sig, f_lag, f_pow, coef, sdy_row, sy_row, limit
        )
        for k in range(b, stop):
            out[k] = S[k, 0]
        if bad >= 0:
            S[:, 0] = out
            return bad
        b = stop
    S[:, 0] = out
    return -1


@njit(cache=True)
def one_step_noise_kernel(
    S, start, term_start, f_sig, f_lag, f_pow, coef, e_row
):  # pragma: no cover - compiled
    """One-step prediction with noise terms: ``e_k = y_k − ŷ_k`` computed recursively."""
    n = S.shape[0]
    yhat = S[:, 0].copy()
    for k in range(start, n):
        yk = _eval_model(S, k, term_start, f_sig, f_lag, f_pow, coef)
        yhat[k] = yk
        S[k, e_row] = S[k, 0] - yk
    return yhat


# --------------------------------------------------------------------- online stepping
# Packed parameter vector for a single-input model used as a plant:
# [m, n_rows, L, n_terms, n_factors, term_start..., f_sig..., f_lag..., f_pow..., coef...]


def pack_model(table: TermTable, coef: np.ndarray, max_lag: int) -> np.ndarray:
    """Pack a term table and coefficients into one float vector for :func:`narx_step`."""
    n_terms = len(coef)
    nf = len(table.f_sig)
    head = [table.n_inputs, n_signal_rows(table.n_inputs), max_lag, n_terms, nf]
    return np.concatenate(
        [
            np.asarray(head, dtype=np.float64),
            table.term_start.astype(np.float64),
            table.f_sig.astype(np.float64),
            table.f_lag.astype(np.float64),
            table.f_pow.astype(np.float64),
            np.asarray(coef, dtype=np.float64),
        ]
    )


@njit(cache=True)
def narx_step(params, state, u):  # pragma: no cover - compiled
    """Advance a single-input NARX held in ``state`` by one sample with input ``u``.

    ``state`` is the flattened history buffer of shape ``(n_rows, L + 1)``; its last column is
    the current sample ``k`` (output known, input being applied). A final extra element is
    1.0 until the first step: the first input increment counts as 0, as in free-run.
    Returns ``y_{k+1}``.
    """
    m = int(params[0])
    n_rows = int(params[1])
    L = int(params[2])
    n_terms = int(params[3])
    nf = int(params[4])
    o = 5
    ts = params[o : o + n_terms + 1]
    o += n_terms + 1
    fs = params[o : o + nf]
    fl = params[o + nf : o + 2 * nf]
    fp = params[o + 2 * nf : o + 3 * nf]
    coef = params[o + 3 * nf : o + 3 * nf + n_terms]
    W = L + 1
    B = state[: n_rows * W].reshape((n_rows, W))
    c = W - 1
    B[1, c] = u
    if state[n_rows * W] != 0.0:
        B[m + 1, c] = 0.0
        state[n_rows * W] = 0.0
    else:
        B[m + 1, c] = _sign(u - B[1, c - 1])
    B[2 * m + 2, c] = _sign(u)
    acc = 0.0
    for t in range(n_terms):
        v = coef[t]
        for j in range(int(ts[t]), int(ts[t + 1])):
            x = B[int(fs[j]), c + 1 - int(fl[j])]
            p = int(fp[j])
            v *= x if p == 1 else x**p
        acc += v
    for r in range(n_rows):
        for col in range(W - 1):
            B[r, col] = B[r, col + 1]
        B[r, c] = 0.0
    B[0, c] = acc
    B[2 * m + 1, c] = _sign(acc - B[0, c - 1])
    B[3 * m + 2, c] = _sign(acc)
    return acc
