"""The lowered form of a NARX model: the one representation every compiled kernel reads.

A model is lowered to integer arrays (see :class:`TermTable`): for term ``t`` its factors are
``f_sig[j], f_lag[j], f_pow[j]`` for ``j in range(term_start[t], term_start[t + 1])``. One
generic kernel then serves every model, so no model is ever special-cased.

The signal matrix ``S`` has one row per sample and one column per signal; which column holds
which signal is the :class:`SignalLayout` (named rows, written once here as the compiled
``*_row`` functions that both Python and the kernels call). Input-derived columns are filled
before a simulation; output-derived columns are written by the kernels as the output is
simulated. A model's hysteresis-operator signals (``bw(y; g, h)``, states with memory) take
one row each after the fixed rows (``SignalLayout.operators``); every kernel that writes an
output updates them with :func:`bouc_wen_step` (:func:`update_operators` on a signal
matrix); the online RLS kernels do not carry them and refuse such models
(:meth:`TermTable.require_no_operators`).

Every kernel — free-run, n-step and one-step prediction here, the sensitivity kernel of
:mod:`hystnarx.narx.refine`, the plant step :func:`narx_step` and the inverse law of
:mod:`hystnarx.inverse.kernel` — evaluates terms through :func:`term_product` (one loop,
:func:`factor_product`) and signs through :func:`sign`. These helpers are inlined by numba at
compile time (``inline="always"``), and integer powers go through :func:`power`: a plain call,
or numba's own ``**`` inside the inlined loop, costs about 5× the time per sample of free-run.
Kernels that take a flat float parameter vector read the term table through
:func:`pack_terms` / :func:`unpack_terms` (the one packing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import InputError
from .terms import Kind, Signal, Term

# ------------------------------------------------------------------------- signal layout
# Rows for a model with ``m`` inputs; ``i`` is the 1-based input number.

OUTPUT_ROW = 0


@njit(cache=True, inline="always")
def input_row(m, i):  # pragma: no cover - trivial
    """Row of ``x_i``."""
    return i


@njit(cache=True, inline="always")
def sign_dinput_row(m, i):  # pragma: no cover - trivial
    """Row of ``sign(Δx_i)``."""
    return m + i


@njit(cache=True, inline="always")
def sign_doutput_row(m):  # pragma: no cover - trivial
    """Row of ``sign(Δy)``."""
    return 2 * m + 1


@njit(cache=True, inline="always")
def sign_input_row(m, i):  # pragma: no cover - trivial
    """Row of ``sign(x_i)``."""
    return 2 * m + 1 + i


@njit(cache=True, inline="always")
def sign_output_row(m):  # pragma: no cover - trivial
    """Row of ``sign(y)``."""
    return 3 * m + 2


@njit(cache=True, inline="always")
def noise_row(m):  # pragma: no cover - trivial
    """Row of the noise ``e`` (extended least squares)."""
    return 3 * m + 3


def n_signal_rows(n_inputs: int) -> int:
    """Number of rows of the signal matrix for ``n_inputs`` inputs."""
    return noise_row.py_func(n_inputs) + 1


@dataclass(frozen=True)
class SignalLayout:
    """Which row of the signal matrix holds which signal, for ``n_inputs`` inputs.

    Hysteresis-operator signals (``bw(y; g, h)``, one row each, in ``operators`` order)
    follow the fixed rows; a model without them has exactly :func:`n_signal_rows` rows.
    """

    n_inputs: int
    operators: tuple[Signal, ...] = ()

    @property
    def n_rows(self) -> int:
        """Number of rows."""
        return n_signal_rows(self.n_inputs) + len(self.operators)

    def operator(self, signal: Signal) -> int:
        """Row of the operator signal ``signal``."""
        return n_signal_rows(self.n_inputs) + self.operators.index(signal)

    output = OUTPUT_ROW

    def input(self, i: int) -> int:
        """Row of ``x_i`` (1-based ``i``)."""
        return input_row.py_func(self.n_inputs, i)

    def sign_dinput(self, i: int) -> int:
        """Row of ``sign(Δx_i)``."""
        return sign_dinput_row.py_func(self.n_inputs, i)

    def sign_input(self, i: int) -> int:
        """Row of ``sign(x_i)``."""
        return sign_input_row.py_func(self.n_inputs, i)

    @property
    def sign_doutput(self) -> int:
        """Row of ``sign(Δy)``."""
        return sign_doutput_row.py_func(self.n_inputs)

    @property
    def sign_output(self) -> int:
        """Row of ``sign(y)``."""
        return sign_output_row.py_func(self.n_inputs)

    @property
    def noise(self) -> int:
        """Row of ``e``."""
        return noise_row.py_func(self.n_inputs)

    def row(self, signal: Signal) -> int:
        """Row of ``signal``."""
        k = signal.kind
        if k == Kind.OUTPUT:
            return self.output
        if k == Kind.INPUT:
            return self.input(signal.index)
        if k == Kind.SIGN_DINPUT:
            return self.sign_dinput(signal.index)
        if k == Kind.SIGN_DOUTPUT:
            return self.sign_doutput
        if k == Kind.SIGN_INPUT:
            return self.sign_input(signal.index)
        if k == Kind.SIGN_OUTPUT:
            return self.sign_output
        if k == Kind.OUTPUT_OPERATOR:
            return self.operator(signal)
        return self.noise


def signal_row(signal: Signal, n_inputs: int) -> int:
    """Row of ``signal`` in the signal matrix."""
    return SignalLayout(n_inputs).row(signal)


# --------------------------------------------------------------------------- term table


@dataclass(frozen=True)
class TermTable:
    """A model's terms lowered to flat integer arrays for the kernels."""

    term_start: np.ndarray
    f_sig: np.ndarray
    f_lag: np.ndarray
    f_pow: np.ndarray
    n_inputs: int
    operators: tuple[Signal, ...] = ()

    @classmethod
    def from_terms(cls, terms: list[Term], n_inputs: int) -> TermTable:
        """Lower ``terms`` (for a model with ``n_inputs`` inputs).

        Lags may be negative (a term shifted ahead, as in the inverse law).
        """
        ops = tuple(sorted({f.signal for t in terms for f in t.factors if f.signal.is_operator}))
        layout = SignalLayout(n_inputs, ops)
        start = [0]
        sig, lag, pw = [], [], []
        for t in terms:
            for f in t.factors:
                sig.append(layout.row(f.signal))
                lag.append(f.lag)
                pw.append(f.power)
            start.append(len(sig))
        as_int = lambda v: np.asarray(v, dtype=np.int64)  # noqa: E731
        return cls(as_int(start), as_int(sig), as_int(lag), as_int(pw), n_inputs, ops)

    @property
    def layout(self) -> SignalLayout:
        """The signal layout the rows refer to."""
        return SignalLayout(self.n_inputs, self.operators)

    @property
    def shapes(self) -> np.ndarray:
        """``(n_operators, 2)`` array of the operators' ``(g, h)``: the kernels' ``shapes``."""
        return np.array([op.shape for op in self.operators], dtype=np.float64).reshape(-1, 2)

    def require_no_operators(self, what: str) -> None:
        """Raise :class:`~hystnarx.errors.InputError` when the model has operator signals.

        For the parts that do not carry operator states (the online RLS kernels, the
        steady-state analysis).
        """
        if self.operators:
            names = ", ".join(op.name for op in self.operators)
            raise InputError(
                "model",
                f"{what} does not support hysteresis-operator signals ({names}); they are "
                "supported in identification, simulation, refinement, the structure search, "
                "the inverse law and NARXPlant",
            )

    @property
    def n_terms(self) -> int:
        """Number of terms."""
        return len(self.term_start) - 1

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(term_start, f_sig, f_lag, f_pow)``: the ``table`` argument of the kernels."""
        return self.term_start, self.f_sig, self.f_lag, self.f_pow

    @property
    def rows(self) -> tuple[int, int, int]:
        """Rows of ``sign(dy)``, ``sign(y)`` and ``e``."""
        lay = self.layout
        return lay.sign_doutput, lay.sign_output, lay.noise


@dataclass(frozen=True)
class LoweredModel:
    """A model in the form the kernels read (:meth:`PolynomialNARX.lowered`).

    Attributes
    ----------
    table : TermTable
        The terms.
    coefficients : ndarray of float64
        θ, one per term.
    start : int
        First sample a simulation computes (``max(max_lag, 1)``).
    """

    table: TermTable
    coefficients: np.ndarray
    start: int

    @property
    def layout(self) -> SignalLayout:
        """The signal layout."""
        return self.table.layout


def pack_terms(table: TermTable) -> np.ndarray:
    """The term table as one float vector ``[term_start, f_sig, f_lag, f_pow]``.

    For kernels that take all their constants in one float parameter vector (plant steps,
    the inverse law); read it back with :func:`unpack_terms`.
    """
    return np.concatenate([a.astype(np.float64) for a in table.arrays])


@njit(cache=True, inline="always")
def unpack_terms(params, offset, n_terms, n_factors):  # pragma: no cover - compiled
    """The ``table`` tuple packed by :func:`pack_terms` at ``params[offset:]`` (views)."""
    o = offset
    ts = params[o : o + n_terms + 1]
    o += n_terms + 1
    return ts, params[o : o + n_factors], params[o + n_factors : o + 2 * n_factors], params[
        o + 2 * n_factors : o + 3 * n_factors
    ]


def packed_terms_size(table: TermTable) -> int:
    """Length of :func:`pack_terms` output."""
    return table.n_terms + 1 + 3 * len(table.f_sig)


# ------------------------------------------------------------------------ shared kernels


@njit(cache=True, inline="always")
def sign(v):  # pragma: no cover - compiled
    """``sign(v)`` as float (0 at 0)."""
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@njit(cache=True, inline="always")
def power(x, p):  # pragma: no cover - compiled
    """``x**p`` for an integer ``p ≥ 0`` by squaring (bit for bit numba's ``x**p``).

    Written out because numba's ``**`` carries error branches (negative and huge exponents)
    that make the inlined term loop several times slower.
    """
    r = 1.0
    while p != 0:
        if p & 1:
            r *= x
        p >>= 1
        x *= x
    return r


@njit(cache=True, inline="always")
def factor_product(S, n_rows, k, value, first, stop, table):  # pragma: no cover - compiled
    """``value`` times factors ``first … stop-1`` of the term table, read at sample ``k``.

    ``S`` is a signal matrix flattened (samples × ``n_rows`` signal rows, C order): factor
    ``j`` is ``S[(k - f_lag[j]) * n_rows + f_sig[j]] ** f_pow[j]`` (eq. 4). Flat, because a
    per-step ``reshape`` costs more than a whole step of a small model. ``table`` is
    ``(term_start, f_sig, f_lag, f_pow)``, integer or float (packed) arrays.
    """
    _, f_sig, f_lag, f_pow = table
    for j in range(first, stop):
        x = S[(k - int(f_lag[j])) * n_rows + int(f_sig[j])]
        p = int(f_pow[j])
        value *= x if p == 1 else power(x, p)
    return value


@njit(cache=True, inline="always")
def term_product(S, n_rows, k, t, value, table):  # pragma: no cover - compiled
    """``value`` times the regressor ψ_t at sample ``k`` (all factors of term ``t``)."""
    term_start = table[0]
    return factor_product(
        S, n_rows, k, value, int(term_start[t]), int(term_start[t + 1]), table
    )


@njit(cache=True, inline="always")
def shift_in_output(state, c, n_rows, m, y):  # pragma: no cover - compiled
    """Shift a flat signal window (newest sample at ``c``) back one sample and write output
    ``y`` with its sign rows (sign Δy, sign y) as the newest sample; input rows zeroed."""
    for i in range(c):
        state[i] = state[i + n_rows]
    for r in range(n_rows):
        state[c + r] = 0.0
    state[c + OUTPUT_ROW] = y
    state[c + sign_doutput_row(m)] = sign(y - state[c - n_rows + OUTPUT_ROW])
    state[c + sign_output_row(m)] = sign(y)


@njit(cache=True, inline="always")
def model_output(S, n_rows, k, coef, table):  # pragma: no cover - compiled
    """``Σ_t θ_t ψ_t`` at sample ``k`` (eq. 3) of the flat signal matrix ``S``."""
    acc = 0.0
    for t in range(coef.shape[0]):
        acc += term_product(S, n_rows, k, t, coef[t], table)
    return acc


@njit(cache=True, inline="always")
def _bw_branch(w, t, a):  # pragma: no cover - compiled
    """``w`` after travelling ``t`` in ``y`` on a branch ``dw/dy = 1 − a w`` (a constant)."""
    if abs(a) * abs(t) < 1e-12:
        return w + t * (1.0 - a * w)
    return 1.0 / a + (w - 1.0 / a) * np.exp(-a * t)


@njit(cache=True)
def bouc_wen_step(w, dy, g, h):  # pragma: no cover - compiled
    """One sample of the Bouc–Wen operator ``bw(y; g, h)`` (:mod:`hystnarx.narx.terms`).

    Integrates ``dw/dy = 1 − (g sign(dy) + h sign(w)) w`` exactly from state ``w`` along an
    output increment ``dy``: on each side of ``w = 0`` the slope law is linear in ``w``, so the
    branch is an exponential in ``y``; when the branch crosses ``w = 0`` inside the step, the
    rest of the step continues on the other side's branch.
    """
    if dy == 0.0:
        return w
    s = 1.0 if dy > 0.0 else -1.0
    sw = 1.0 if w >= 0.0 else -1.0
    a = g * s + h * sw
    wn = _bw_branch(w, dy, a)
    q = 1.0 - a * w
    if (wn >= 0.0) == (w >= 0.0) or q <= 0.0:
        return wn
    # the y-distance t at which the branch reaches w = 0 (0 for w = 0: the step leaves 0
    # downwards, on the w < 0 branch)
    t = -w if abs(a * w) < 1e-12 else np.log(q) / a
    return _bw_branch(0.0, dy - t, g * s - h * sw)


@njit(cache=True, inline="always")
def update_operators(S, k, y, shapes):  # pragma: no cover - compiled
    """Write the operator rows of sample ``k`` of ``S`` (2-D) from output ``y`` at ``k``."""
    n_ops = shapes.shape[0]
    r0 = S.shape[1] - n_ops
    dy = y - S[k - 1, OUTPUT_ROW]
    for r in range(n_ops):
        S[k, r0 + r] = bouc_wen_step(S[k - 1, r0 + r], dy, shapes[r, 0], shapes[r, 1])


@njit(cache=True)
def follow_operators(state, shapes, n_rows, first, stop):  # pragma: no cover - compiled
    """The operator rows (the last ``len(shapes) // 2`` rows) of samples ``first … stop-1``
    of a flat window (samples × ``n_rows``), each from the sample before it and the output
    increment. ``shapes``: packed ``(g, h)`` pairs. The step of the fixed-window kernels (the
    plant step, the inverse law); :func:`update_operators` is the signal matrix's."""
    n_ops = shapes.shape[0] // 2
    for c in range(first, stop):
        dy = state[c * n_rows + OUTPUT_ROW] - state[(c - 1) * n_rows + OUTPUT_ROW]
        for r in range(n_ops):
            row = n_rows - n_ops + r
            state[c * n_rows + row] = bouc_wen_step(
                state[(c - 1) * n_rows + row], dy, shapes[2 * r], shapes[2 * r + 1])


# ------------------------------------------------------------------------ signal matrix


def signal_matrix(
    y: np.ndarray, x: np.ndarray, shapes: np.ndarray | None = None
) -> np.ndarray:
    """Signal matrix, shape (N, rows), from measured output ``y`` (N,) and inputs ``x`` (N, m).

    Samples are rows so that every signal of one sample is contiguous in memory (the
    kernels read all of them at each step). ``shapes`` (:attr:`TermTable.shapes`) adds the
    rows of hysteresis operators of ``y``, each started at ``w = 0`` on the first sample.
    """
    n, m = x.shape
    n_ops = 0 if shapes is None else shapes.shape[0]
    S = np.zeros((n, n_signal_rows(m) + n_ops))
    ya = np.ascontiguousarray(y, dtype=np.float64)
    _fill_signals(S, ya, np.ascontiguousarray(x, dtype=np.float64))
    if n_ops:
        _fill_operators(S, ya, np.ascontiguousarray(shapes, dtype=np.float64))
    return S


@njit(cache=True)
def _fill_operators(S, y, shapes):  # pragma: no cover - compiled
    for k in range(1, y.shape[0]):
        update_operators(S, k, y[k], shapes)


@njit(cache=True)
def _fill_signals(S, y, x):  # pragma: no cover - compiled
    n, m = x.shape
    sy = sign_output_row(m)
    sdy = sign_doutput_row(m)
    for k in range(n):
        S[k, OUTPUT_ROW] = y[k]
        S[k, sy] = sign(y[k])
        if k > 0:
            S[k, sdy] = sign(y[k] - y[k - 1])
        for i in range(1, m + 1):
            S[k, input_row(m, i)] = x[k, i - 1]
            S[k, sign_input_row(m, i)] = sign(x[k, i - 1])
            if k > 0:
                S[k, sign_dinput_row(m, i)] = sign(x[k, i - 1] - x[k - 1, i - 1])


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


# ------------------------------------------------------------------------- simulations


@njit(cache=True)
def free_run_kernel(
    S, start, stop, table, coef, sdy_row, sy_row, limit, shapes
):  # pragma: no cover - compiled
    """Simulate samples ``start … stop-1`` in place; return the first diverging index or -1.

    ``shapes`` (n_operators, 2) are the operators of the last rows of ``S``.
    """
    flat = S.reshape(-1)
    n_rows = S.shape[1]
    for k in range(start, stop):
        acc = model_output(flat, n_rows, k, coef, table)
        if shapes.shape[0]:
            update_operators(S, k, acc, shapes)
        S[k, OUTPUT_ROW] = acc
        if not (abs(acc) <= limit):
            return k
        S[k, sdy_row] = sign(acc - S[k - 1, OUTPUT_ROW])
        S[k, sy_row] = sign(acc)
    return -1


@njit(cache=True)
def n_step_kernel(
    S, Smeas, start, horizon, table, coef, sdy_row, sy_row, max_lag, limit, shapes
):  # pragma: no cover - compiled
    """Block ``horizon``-step-ahead prediction: restart from measured data every block.

    Predictions are written to ``S[:, 0]`` of samples ``start …`` only at the end, so that
    each block restarts from the measured output.
    """
    n = S.shape[0]
    out = Smeas[:, OUTPUT_ROW].copy()
    b = start
    while b < n:
        for k in range(b - max_lag, b):
            S[k, OUTPUT_ROW] = Smeas[k, OUTPUT_ROW]
            S[k, sdy_row] = Smeas[k, sdy_row]
            S[k, sy_row] = Smeas[k, sy_row]
            for r in range(S.shape[1] - shapes.shape[0], S.shape[1]):
                S[k, r] = Smeas[k, r]
        stop = min(b + horizon, n)
        bad = free_run_kernel(S, b, stop, table, coef, sdy_row, sy_row, limit, shapes)
        for k in range(b, stop):
            out[k] = S[k, OUTPUT_ROW]
        if bad >= 0:
            S[:, OUTPUT_ROW] = out
            return bad
        b = stop
    S[:, OUTPUT_ROW] = out
    return -1


@njit(cache=True)
def one_step_noise_kernel(S, start, table, coef, e_row):  # pragma: no cover - compiled
    """One-step prediction with noise terms: ``e_k = y_k − ŷ_k`` computed recursively."""
    n = S.shape[0]
    yhat = S[:, OUTPUT_ROW].copy()
    flat = S.reshape(-1)
    for k in range(start, n):
        yk = model_output(flat, S.shape[1], k, coef, table)
        yhat[k] = yk
        S[k, e_row] = S[k, OUTPUT_ROW] - yk
    return yhat


# --------------------------------------------------------------------- online stepping
# Packed parameter vector for a single-input model used as a plant:
# [m, n_rows, L, n_terms, n_factors, n_operators, pack_terms(table)..., coef...,
#  (g, h) of each operator...]
_PLANT_HEAD = 6


def pack_model(lowered: LoweredModel) -> np.ndarray:
    """Pack a lowered model into one float vector for :func:`narx_step`."""
    table = lowered.table
    head = [
        table.n_inputs,
        table.layout.n_rows,
        lowered.start,
        table.n_terms,
        len(table.f_sig),
        len(table.operators),
    ]
    return np.concatenate(
        [
            np.asarray(head, dtype=np.float64),
            pack_terms(table),
            np.asarray(lowered.coefficients, dtype=np.float64),
            table.shapes.reshape(-1),
        ]
    )


def plant_state(lowered: LoweredModel, y_history: np.ndarray) -> np.ndarray:
    """Initial :func:`narx_step` state from the last ``start`` outputs (oldest first)."""
    lay = lowered.layout
    L = lowered.start
    B = np.zeros((L + 1, lay.n_rows))
    B[1:, lay.output] = y_history
    B[2:, lay.sign_doutput] = np.sign(np.diff(y_history))
    B[1:, lay.sign_output] = np.sign(y_history)
    if lay.operators:  # the operators over the history, from 0 at its first sample
        n_ops = len(lay.operators)
        B[1:, -n_ops:] = signal_matrix(B[1:, lay.output], np.zeros((L, lay.n_inputs)),
                                       lowered.table.shapes)[:, -n_ops:]
    return np.concatenate([B.reshape(-1), [1.0]])


@njit(cache=True)
def narx_step(params, state, u):  # pragma: no cover - compiled
    """Advance a single-input NARX held in ``state`` by one sample with input ``u``.

    ``state`` is the flattened history buffer of shape ``(L + 1, n_rows)`` (samples × signal
    rows, the layout of the signal matrix); its last sample is the current one, ``k`` (output
    known, input being applied). A final extra element is 1.0 until the first step: the first
    input increment counts as 0, as in free-run. Returns ``y_{k+1}``. For a model without
    output operators; :func:`narx_step_operators` otherwise.
    """
    return _narx_step(params, state, u, False)


@njit(cache=True)
def narx_step_operators(params, state, u):  # pragma: no cover - compiled
    """:func:`narx_step` for a model with output operators (their rows follow the output).

    A separate function: the operators' code in the one step every other model runs cost
    it a quarter of its speed."""
    return _narx_step(params, state, u, True)


@njit(cache=True, inline="always")
def _narx_step(params, state, u, operators):  # pragma: no cover - compiled
    m = int(params[0])
    R = int(params[1])
    L = int(params[2])
    n_terms = int(params[3])
    nf = int(params[4])
    table = unpack_terms(params, _PLANT_HEAD, n_terms, nf)
    n_ops = int(params[5])
    o = _PLANT_HEAD + n_terms + 1 + 3 * nf
    coef = params[o : o + n_terms]
    o_ops = o + n_terms
    W = L + 1
    c = (W - 1) * R  # start of the current sample k in the flat buffer
    x_row = input_row(m, 1)
    state[c + x_row] = u
    if state[R * W] != 0.0:
        state[c + sign_dinput_row(m, 1)] = 0.0
        state[R * W] = 0.0
    else:
        state[c + sign_dinput_row(m, 1)] = sign(u - state[c - R + x_row])
    state[c + sign_input_row(m, 1)] = sign(u)
    acc = model_output(state, R, W, coef, table)  # sample k + 1 = W: factor (row, lag) at W - lag
    shift_in_output(state, c, R, m, acc)
    if operators:
        follow_operators(state, params[o_ops:o_ops + 2 * n_ops], R, W - 1, W)
    return acc
