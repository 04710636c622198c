"""Recursive least squares for a fixed NARX structure (online identification).

:class:`OnlineNARX` re-estimates the coefficients θ of a :class:`PolynomialNARX` sample by
sample, keeping its terms. At sample ``k`` the regressor vector ψ_k (eq. 3–4, 6) is built
from the measured signals with the model's lowered form (:mod:`hystnarx.narx.lowered`:
:func:`~hystnarx.narx.lowered.term_product`, :func:`~hystnarx.narx.lowered.sign`), and the
estimate is updated by exponentially weighted recursive least squares

.. math::

    e_k = y_k - ψ_k^T \\hat θ_{k-1}, \\qquad
    K_k = \\frac{P_{k-1} ψ_k}{λ_k + ψ_k^T P_{k-1} ψ_k}, \\qquad
    \\hat θ_k = \\hat θ_{k-1} + K_k e_k, \\qquad
    P_k = \\frac{P_{k-1} - K_k ψ_k^T P_{k-1}}{λ_k}

(Ljung & Söderström 1983, §2.6), which minimises ``Σ_j λ^{k-j} e_j²`` (the weighted form of
eq. 6–7).

Numerically safe form. ``P`` is never formed: it is carried as ``P = U D Uᵀ`` (``U`` unit
upper triangular, ``D`` diagonal and positive) and updated by Bierman's UD measurement
update (Bierman 1977, ch. V; Ljung & Söderström 1983, §6.2), which keeps ``P`` symmetric and
positive definite in floating point, where the textbook ``P`` update loses both.

No wind-up under poor excitation. With ``λ < 1`` and a regressor that stops varying (a
constant reference), ``P`` grows like ``λ^{-k}`` in the unexcited directions — covariance
wind-up, after which the next excitation throws the estimate about. Two guards:

* covariance bound: forgetting is switched off (``λ_k = 1``) at any sample at which
  ``trace P ≥ trace_max`` (a bounded-trace variant of exponential forgetting, cf. Ljung &
  Söderström 1983, §5.6), so ``trace P`` never exceeds ``trace_max`` by more than one
  step's ``1/λ`` (default ``trace_max`` = the initial trace ``n p0``);
* dead zone: no update at all (neither the estimate nor ``P``) when ``|e_k| ≤ dead_zone``,
  so data that carry no information beyond the noise level do not move anything.

Data filtering (``prefilter``): ``y_k`` and ψ_k pass through the same low-pass filter
before the update (Åström & Wittenmark 1995, §11.2; Ljung 1999, §14.4), so input content
outside the band the model was identified in — where its structural error lives — does not
move the estimate.

Timing: ``update(u_k, y_k)`` takes the samples of the input and output *at the same
index* ``k``, as ``identify(x, y)`` does; ``y_k`` is then predicted from the history
(samples before ``k``, and ``x_k`` only for lag-0 input terms). The first ``model.start``
samples only fill the history (no update), as the regressor matrix starts at row ``start``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from .._validation import as_inputs, as_signal, check_scalar
from ..errors import InputError
from .lowered import (
    OUTPUT_ROW,
    SignalLayout,
    input_row,
    n_signal_rows,
    pack_terms,
    packed_terms_size,
    shift_in_output,
    sign,
    sign_dinput_row,
    sign_input_row,
    sign_output_row,
    term_product,
    unpack_terms,
)
from .model import PolynomialNARX
from .terms import as_terms

__all__ = [
    "OnlineNARX",
    "adapted_terms",
    "check_forgetting",
    "check_reset_error",
    "check_structure",
    "default_holdoff",
    "one_step_rms",
    "rls_fit_kernel",
    "rls_observe",
    "rls_reset_covariance",
    "rls_set_input",
    "rls_update",
    "steady_state_covariance",
]

# ------------------------------------------------------------------ parameter vector
# [m, rows, W, n_terms, n_factors, start, forgetting, trace_max, dead_zone, n_adapted,
#  offset of the adapted indices, reset threshold, reset hold-off, p0, prefilter pole]
#  + packed terms + adapted term indices (n_adapted)
(R_M, R_ROWS, R_W, R_NT, R_NF, R_START, R_LAM, R_TRMAX, R_DZ, R_NA, R_OIDX, R_RTHR, R_RHOLD,
 R_P0, R_PF) = range(15)
R_HEAD = 15
# ------------------------------------------------------------------ state vector
# [history W × rows][k, last e, updates, forgetting-off count][θ (n)][U (a×a)][D (a)][ψ (n)]
# [ψ_a][f][g][L] (a each)[prefilter: 2 stages × (ψ (n), y)]: n terms, a of them adapted
S_K, S_E, S_UPD, S_HELD, S_LASTRESET, S_NRESET = range(6)
N_SCALARS = 6


def state_offsets(n_terms: int, width: int, rows: int, n_adapted: int | None = None
                  ) -> dict[str, int]:
    """Offsets of the blocks of the RLS state vector (see the module source)."""
    a = n_terms if n_adapted is None else n_adapted
    o: dict[str, int] = {}
    o["scalars"] = width * rows
    o["theta"] = o["scalars"] + N_SCALARS
    o["U"] = o["theta"] + n_terms
    o["D"] = o["U"] + a * a
    o["psi"] = o["D"] + a
    o["psi_a"] = o["psi"] + n_terms
    o["filter"] = o["psi_a"] + 4 * a
    o["size"] = o["filter"] + 2 * (n_terms + 1)
    return o


@njit(cache=True, inline="always")
def _layout(params):  # pragma: no cover - compiled
    m = int(params[R_M])
    rows = int(params[R_ROWS])
    W = int(params[R_W])
    nt = int(params[R_NT])
    return m, rows, W, nt


@njit(cache=True, inline="always")
def _offsets(nt, na, W, rows):  # pragma: no cover - compiled
    o_sc = W * rows
    o_th = o_sc + N_SCALARS
    o_u = o_th + nt
    o_d = o_u + na * na
    o_psi = o_d + na
    return o_sc, o_th, o_u, o_d, o_psi


@njit(cache=True)
def rls_observe(params, state, y):  # pragma: no cover - compiled
    """Advance the history by one sample and write the output ``y_k`` into it.

    The input signals of the new sample are zero until :func:`rls_set_input`. Before the
    first sample the history is the output held at ``y_0`` (signs of increments 0).
    """
    m, rows, W, _nt = _layout(params)
    o_sc = W * rows
    c = (W - 1) * rows
    k = state[o_sc + S_K]
    if k == 0.0:
        for i in range(W * rows):
            state[i] = 0.0
        for w in range(W):
            state[w * rows + OUTPUT_ROW] = y
            state[w * rows + sign_output_row(m)] = sign(y)
    else:
        shift_in_output(state, c, rows, m, y)
    state[o_sc + S_K] = k + 1.0


@njit(cache=True)
def rls_set_input(params, state, i, u):  # pragma: no cover - compiled
    """Write input ``x_i`` (1-based ``i``) of the current sample into the history.

    At the first sample the input history is ``u`` held (increment sign 0).
    """
    m, rows, W, _nt = _layout(params)
    c = (W - 1) * rows
    xr = input_row(m, i)
    first = state[W * rows + S_K] <= 1.0
    if first:
        for w in range(W):
            state[w * rows + xr] = u
            state[w * rows + sign_input_row(m, i)] = sign(u)
            state[w * rows + sign_dinput_row(m, i)] = 0.0
    else:
        state[c + xr] = u
        state[c + sign_dinput_row(m, i)] = sign(u - state[c - rows + xr])
        state[c + sign_input_row(m, i)] = sign(u)


@njit(cache=True, inline="always")
def _trace(state, o_u, o_d, n):  # pragma: no cover - compiled
    tr = 0.0
    for j in range(n):
        s = 1.0
        for i in range(j):
            u = state[o_u + i * n + j]
            s += u * u
        tr += state[o_d + j] * s
    return tr


@njit(cache=True, inline="always")
def _bierman(state, o_u, o_d, o_a, n, lam):  # pragma: no cover - compiled
    """Bierman's UD update of ``P = U D Uᵀ`` with forgetting ``lam`` for the regressor at
    ``state[o_a:o_a+n]``; leaves the unnormalised gain in ``L`` and returns β (K = L/β)."""
    o_f = o_a + n
    o_g = o_f + n
    o_l = o_g + n
    for j in range(n):  # f = Uᵀ ψ, g = D f
        s = state[o_a + j]
        for i in range(j):
            s += state[o_u + i * n + j] * state[o_a + i]
        state[o_f + j] = s
        state[o_g + j] = state[o_d + j] * s
    beta = lam
    for j in range(n):
        fj = state[o_f + j]
        gj = state[o_g + j]
        beta_prev = beta
        beta = beta_prev + fj * gj
        state[o_d + j] = state[o_d + j] * beta_prev / (beta * lam)
        state[o_l + j] = gj
        mu = -fj / beta_prev
        for i in range(j):
            uij = state[o_u + i * n + j]
            state[o_u + i * n + j] = uij + state[o_l + i] * mu
            state[o_l + i] += uij * gj
    return beta


@njit(cache=True)
def rls_update(params, state):  # pragma: no cover - compiled
    """One RLS step on the current sample of the history; returns the a-priori error ``e_k``.

    Returns 0.0 (no update) while fewer than ``start + 1`` samples have been seen. Terms that
    are not adapted keep their coefficients (their contribution is part of the prediction).
    """
    _m, rows, W, nt = _layout(params)
    nf = int(params[R_NF])
    na = int(params[R_NA])
    o_idx = int(params[R_OIDX])
    start = int(params[R_START])
    lam = params[R_LAM]
    trmax = params[R_TRMAX]
    dz = params[R_DZ]
    table = unpack_terms(params, R_HEAD, nt, nf)
    o_sc, o_th, o_u, o_d, o_psi = _offsets(nt, na, W, rows)
    o_a = o_psi + nt
    k = int(state[o_sc + S_K]) - 1  # index of the current sample
    if k < start:
        state[o_sc + S_E] = 0.0
        return 0.0
    c = W - 1
    pred = 0.0
    for t in range(nt):
        p = term_product(state, rows, c, t, 1.0, table)
        state[o_psi + t] = p
        pred += p * state[o_th + t]
    e = state[c * rows + OUTPUT_ROW] - pred
    state[o_sc + S_E] = e
    alpha = params[R_PF]
    ef = e
    if alpha > 0.0:
        ef = _prefilter(state, o_psi, o_a + 4 * na, o_th, nt, c * rows + OUTPUT_ROW, alpha,
                        k == start)
    if dz > 0.0 and not (abs(e) > dz):
        return e
    o_src = o_psi if alpha <= 0.0 else o_a + 4 * na + nt + 1
    for j in range(na):
        state[o_a + j] = state[o_src + int(params[o_idx + j])]
    e_raw = e
    e = ef
    if abs(e_raw) > params[R_RTHR] and k - state[o_sc + S_LASTRESET] >= params[R_RHOLD]:
        _reset_ud(state, o_u, o_d, na, params[R_P0])  # a change detected: P ← p0 I
        state[o_sc + S_LASTRESET] = k
        state[o_sc + S_NRESET] += 1.0
    lk = lam
    if lam < 1.0 and _trace(state, o_u, o_d, na) >= trmax:
        lk = 1.0
        state[o_sc + S_HELD] += 1.0
    beta = _bierman(state, o_u, o_d, o_a, na, lk)
    o_l = o_a + 3 * na
    for j in range(na):
        state[o_th + int(params[o_idx + j])] += state[o_l + j] / beta * e
    state[o_sc + S_UPD] += 1.0
    return e_raw


@njit(cache=True, inline="always")
def _prefilter(state, o_psi, o_f, o_th, nt, o_y, alpha, first):  # pragma: no cover
    """Data filtering: ψ_k and y_k through two first-order low-pass stages of pole
    ``alpha`` (started at the first values); returns the filtered error ȳ − ψ̄ᵀθ̂.
    Stage 1 at ``o_f`` (ψ̄ then ȳ), stage 2 after it (nt + 1 each)."""
    b = 1.0 - alpha
    o2 = o_f + nt + 1
    pred = 0.0
    for t in range(nt + 1):
        w = state[o_psi + t] if t < nt else state[o_y]
        if first:
            state[o_f + t] = w
            state[o2 + t] = w
        else:
            state[o_f + t] = alpha * state[o_f + t] + b * w
            state[o2 + t] = alpha * state[o2 + t] + b * state[o_f + t]
        if t < nt:
            pred += state[o2 + t] * state[o_th + t]
    return state[o2 + nt] - pred


@njit(cache=True, inline="always")
def _reset_ud(state, o_u, o_d, na, p0):  # pragma: no cover - compiled
    for i in range(na):
        for j in range(na):
            state[o_u + i * na + j] = 1.0 if i == j else 0.0
        state[o_d + i] = p0


@njit(cache=True)
def rls_reset_covariance(params, state, p0):  # pragma: no cover - compiled
    """``P ← p0 I`` (``U = I``, ``D = p0``); the estimate is kept."""
    _m, rows, W, nt = _layout(params)
    na = int(params[R_NA])
    _o_sc, _o_th, o_u, o_d, _o_psi = _offsets(nt, na, W, rows)
    _reset_ud(state, o_u, o_d, na, p0)


@njit(cache=True)
def rls_fit_kernel(params, state, x, y, errors):  # pragma: no cover - compiled
    """:func:`rls_observe`, :func:`rls_set_input` (every input), :func:`rls_update` per sample."""
    n, m = x.shape
    for k in range(n):
        rls_observe(params, state, y[k])
        for i in range(m):
            rls_set_input(params, state, i + 1, x[k, i])
        errors[k] = rls_update(params, state)


def rls_params(
    model: PolynomialNARX,
    forgetting: float,
    trace_max: float,
    dead_zone: float,
    adapted: list[int] | None = None,
    *,
    reset_error: float = math.inf,
    reset_holdoff: int = 0,
    p0: float = 1.0,
    prefilter: float = 0.0,
) -> np.ndarray:
    """The RLS parameter vector of ``model``'s structure (header, packed terms, adapted)."""
    low = model.lowered()
    table = low.table
    table.require_no_operators("online adaptation (OnlineNARX)")
    idx = list(range(model.n_terms)) if adapted is None else list(adapted)
    head = np.zeros(R_HEAD)
    head[R_M] = model.n_inputs
    head[R_ROWS] = n_signal_rows(model.n_inputs)
    head[R_W] = low.start + 1
    head[R_NT] = table.n_terms
    head[R_NF] = len(table.f_sig)
    head[R_START] = low.start
    head[R_LAM] = forgetting
    head[R_TRMAX] = trace_max
    head[R_DZ] = dead_zone
    head[R_NA] = len(idx)
    head[R_OIDX] = R_HEAD + packed_terms_size(table)
    head[R_RTHR] = reset_error
    head[R_RHOLD] = reset_holdoff
    head[R_P0] = p0
    head[R_PF] = prefilter_pole(prefilter)
    return np.concatenate([head, pack_terms(table), np.asarray(idx, dtype=np.float64)])


def rls_state(
    model: PolynomialNARX, theta: np.ndarray, p0: float, n_adapted: int | None = None
) -> np.ndarray:
    """A fresh RLS state: empty history, estimate ``theta``, ``P = p0 I``."""
    n = model.n_terms
    a = n if n_adapted is None else n_adapted
    width = model.start + 1
    rows = n_signal_rows(model.n_inputs)
    o = state_offsets(n, width, rows, a)
    state = np.zeros(o["size"])
    state[o["scalars"] + S_LASTRESET] = -1e300
    state[o["theta"] : o["theta"] + n] = theta
    state[o["U"] : o["U"] + a * a] = np.eye(a).reshape(-1)
    state[o["D"] : o["D"] + a] = p0
    return state


def adapted_terms(model: PolynomialNARX, adapt: Any) -> list[int]:
    """Indices of the terms RLS re-estimates.

    ``adapt`` is ``"all"``, ``"input"`` (the terms with an input-derived factor: ``x_i``,
    ``sign(dx_i)``, ``sign(x_i)``; the others keep their coefficients) or a sequence of
    terms (strings or :class:`~hystnarx.narx.terms.Term`) of the model.
    """
    if isinstance(adapt, str):
        if adapt == "all":
            return list(range(model.n_terms))
        if adapt == "input":
            idx = [j for j, t in enumerate(model.terms)
                   if any(f.signal.input_index is not None for f in t.factors)]
            if not idx:
                raise InputError("adapt", "the model has no term that reads an input")
            return idx
        raise InputError("adapt", f"must be 'all', 'input' or a list of terms, got {adapt!r}")
    try:
        wanted = as_terms(list(adapt))
    except TypeError:
        raise InputError("adapt", f"must be 'all', 'input' or a list of terms, got "
                                  f"{type(adapt).__name__}") from None
    idx = []
    for t in wanted:
        if t not in model.terms:
            raise InputError("adapt", f"term {t} is not in the model")
        idx.append(model.terms.index(t))
    if not idx or len(set(idx)) != len(idx):
        raise InputError("adapt", "needs at least one term, each once")
    return sorted(idx)


def steady_state_covariance(
    model: PolynomialNARX, x: ArrayLike, y: ArrayLike, *, forgetting: float, adapt: Any = "all"
) -> np.ndarray:
    """``(1 − λ) R⁻¹``, ``R = mean ψψᵀ`` over a record: what ``P`` settles to under it.

    With forgetting λ and a stationary excitation like the record's, ``P_k → (1 − λ) R⁻¹``
    (Ljung & Söderström 1983, §5.6). Its trace is a natural covariance bound
    (``trace_max``) and ``trace / n`` a natural ``p0``: ``P`` may then not grow beyond what
    the identification data would keep it at. Rows and columns: the adapted terms.
    """
    lam = check_forgetting(forgetting)
    idx = adapted_terms(model, adapt)
    psi = model.regressor_matrix(x, y)[:, idx]
    r = np.linalg.qr(psi / np.sqrt(psi.shape[0]), mode="r")  # R = rᵀ r, never formed
    d = np.abs(np.diag(r))
    if np.min(d) <= 1e-12 * np.max(d):
        raise InputError("x", "the record does not excite every adapted term (R is singular)")
    rinv = np.linalg.solve(r, np.eye(r.shape[0]))
    return (1.0 - lam) * (rinv @ rinv.T)


def prefilter_pole(cutoff: float | None) -> float:
    """Pole ``exp(−2π f)`` of the data filter's stages for a cutoff ``f`` in cycles per
    sample (0 or None: no filter)."""
    if cutoff is None or cutoff == 0.0:
        return 0.0
    f = check_scalar(cutoff, "prefilter", positive=True)
    if not f < 0.5:
        raise InputError("prefilter", f"must be below 0.5 cycles/sample (Nyquist), got {f:g}")
    return math.exp(-2.0 * math.pi * f)


def one_step_rms(model: PolynomialNARX, x: ArrayLike, y: ArrayLike) -> float:
    """RMS of the one-step prediction residual ``y_k − ψ_kᵀ θ`` over a record (eq. 6).

    The size of the error the model makes on its own identification (or validation) data:
    noise plus structural error. A data-derived threshold for the adaptive compensator's
    excitation test (``excitation``) or for a dead zone, in output units.
    """
    ya = as_signal(y, "y")
    psi = model.regressor_matrix(x, ya)
    e = ya[model.start :] - psi @ model.coefficients
    if e.size == 0:
        raise InputError("y", f"needs more than {model.start} samples")
    return float(np.sqrt(np.mean(e * e)))


def check_structure(model: Any, name: str = "model") -> PolynomialNARX:
    """Validate a model whose structure RLS can re-estimate (no noise terms)."""
    if not isinstance(model, PolynomialNARX):
        raise InputError(name, f"must be a PolynomialNARX, got {type(model).__name__}")
    if model.has_noise_terms:
        raise InputError(
            name,
            "has noise (e) terms; recursive least squares here re-estimates a process model "
            "(pass model.process_model())",
        )
    return model


def check_reset_error(v: Any) -> float:
    """Validate a reset threshold (> 0, ``inf`` for none)."""
    if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) \
            and math.isinf(v) and v > 0:
        return math.inf
    return check_scalar(v, "reset_error", positive=True)


def default_holdoff(v: Any, forgetting: float) -> int:
    """``reset_holdoff`` or its default, the forgetting memory ``1/(1 − λ)`` samples."""
    if v is None:
        return 10**6 if forgetting >= 1.0 else math.ceil(1.0 / (1.0 - forgetting))
    return int(check_scalar(v, "reset_holdoff", integer=True, nonnegative=True))


def check_forgetting(v: Any) -> float:
    """Validate a forgetting factor λ ∈ [0.5, 1]."""
    lam = check_scalar(v, "forgetting", positive=True, high=1.0)
    if lam < 0.5:
        raise InputError("forgetting", f"must be in [0.5, 1] (memory ≥ 2 samples), got {lam:g}")
    return lam


class OnlineNARX:
    """Recursive least squares (Bierman UD form) for a fixed NARX structure.

    Parameters
    ----------
    model : PolynomialNARX
        The structure (terms) and the initial estimate θ_0 (its coefficients). No noise
        terms (use ``model.process_model()``).
    forgetting : float
        Forgetting factor λ in [0.5, 1] (1: ordinary RLS). The memory is about
        ``1/(1 − λ)`` samples.
    p0 : float
        Initial covariance ``P_0 = p0 I`` (> 0): large (1e6) to let the data decide, small to
        trust θ_0. Also the covariance after :meth:`reset_covariance`.
    trace_max : float, optional
        Covariance bound: no forgetting at samples with ``trace P ≥ trace_max``. Default
        ``n · p0`` for ``n`` adapted coefficients (``P`` never grows beyond its initial size).
    dead_zone : float
        No update when the a-priori error ``|e_k| ≤ dead_zone`` (output units, ≥ 0).
    adapt : "all", "input" or sequence of terms
        Which coefficients are re-estimated (:func:`adapted_terms`); the others are held at
        the model's values. ``"input"`` keeps the output dynamics and adapts the terms that
        read the input (where a drifting gain or hysteresis width shows up).
    reset_error : float
        Covariance resetting on a detected change: when ``|e_k| > reset_error`` (output
        units), ``P ← p0 I`` before the update, at most once every ``reset_holdoff``
        samples. Default ``inf`` (off). With a threshold above the noise level a step change
        of the coefficients is tracked in a few regressor dimensions' worth of samples
        instead of the forgetting memory ``1/(1 − λ)``.
    reset_holdoff : int, optional
        Samples between automatic resets (default ``1/(1 − λ)``, 10⁶ for λ = 1).
    prefilter : float, optional
        Data filtering: cutoff ``f`` in cycles per sample (0 < f < 0.5) of a low-pass
        filter (two first-order stages of pole ``exp(−2π f)``) applied to ``y_k`` and to
        every regressor before the update, so the estimate is fitted only to the band
        where the model is valid (e.g. the identification excitation's band). For a model
        that is exact the filtered equation ``ȳ = ψ̄ᵀθ`` holds too. The returned error is
        still the unfiltered ``e_k``. Default None (off).

    Attributes
    ----------
    coefficients_ : ndarray
        The current estimate θ̂_k.
    adapted_ : list of int
        Indices of the re-estimated terms.
    n_updates_ : int
        Samples at which the estimate was updated.
    last_error_ : float
        The a-priori prediction error of the last sample.

    Examples
    --------
    >>> import numpy as np, hystnarx as hx
    >>> from hystnarx.narx.online import OnlineNARX
    >>> true = hx.paper_model()
    >>> x = np.sin(np.arange(2000) / 30.0) * (1 + 0.5 * np.sin(np.arange(2000) / 97.0))
    >>> y = true.free_run(x)
    >>> start = hx.PolynomialNARX(true.terms, np.zeros(true.n_terms))
    >>> rls = OnlineNARX(start, forgetting=1.0, p0=1e8).fit(x, y)
    >>> bool(np.max(np.abs(rls.coefficients_ - true.coefficients)) < 1e-6)
    True
    """

    def __init__(
        self,
        model: PolynomialNARX,
        *,
        forgetting: float = 0.995,
        p0: float = 1e3,
        trace_max: float | None = None,
        dead_zone: float = 0.0,
        adapt: Any = "all",
        reset_error: float = math.inf,
        reset_holdoff: int | None = None,
        prefilter: float | None = None,
    ) -> None:
        self.structure = check_structure(model)
        self.adapted_ = adapted_terms(model, adapt)
        self.forgetting = check_forgetting(forgetting)
        self.p0 = check_scalar(p0, "p0", positive=True)
        n = len(self.adapted_)
        self.trace_max = (
            n * self.p0 if trace_max is None else check_scalar(trace_max, "trace_max",
                                                              positive=True)
        )
        self.dead_zone = check_scalar(dead_zone, "dead_zone", nonnegative=True)
        self.reset_error = check_reset_error(reset_error)
        self.reset_holdoff = default_holdoff(reset_holdoff, self.forgetting)
        self._params = rls_params(model, self.forgetting, self.trace_max, self.dead_zone,
                                  self.adapted_, reset_error=self.reset_error,
                                  reset_holdoff=self.reset_holdoff, p0=self.p0,
                                  prefilter=prefilter)
        self.prefilter = prefilter
        self._rows = n_signal_rows(model.n_inputs)
        self._width = model.start + 1
        self._o = state_offsets(model.n_terms, self._width, self._rows, n)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, coefficients: ArrayLike | None = None) -> OnlineNARX:
        """Forget everything: empty history, θ̂ = ``coefficients`` (default θ_0), P = p0 I."""
        if coefficients is None:
            theta = self.structure.coefficients
        else:
            theta = as_signal(coefficients, "coefficients")
            if theta.shape[0] != self.structure.n_terms:
                raise InputError("coefficients", f"needs {self.structure.n_terms} values, "
                                                 f"got {theta.shape[0]}")
        self._state = rls_state(self.structure, theta, self.p0, len(self.adapted_))
        return self

    def reset_covariance(self, p0: float | None = None) -> None:
        """``P ← p0 I`` keeping the estimate and the history (after a known change)."""
        p = self.p0 if p0 is None else check_scalar(p0, "p0", positive=True)
        rls_reset_covariance(self._params, self._state, p)

    @property
    def coefficients_(self) -> np.ndarray:
        """The current estimate θ̂ (a copy)."""
        o = self._o["theta"]
        return self._state[o : o + self.structure.n_terms].copy()

    @property
    def covariance_(self) -> np.ndarray:
        """``P = U D Uᵀ`` of the adapted coefficients (formed on request, never by the update)."""
        n = len(self.adapted_)
        U = self._state[self._o["U"] : self._o["U"] + n * n].reshape(n, n)
        D = self._state[self._o["D"] : self._o["D"] + n]
        return (U * D) @ U.T

    @property
    def n_updates_(self) -> int:
        """Samples at which the estimate was updated."""
        return int(self._state[self._o["scalars"] + S_UPD])

    @property
    def n_resets_(self) -> int:
        """Automatic covariance resets so far (``reset_error``)."""
        return int(self._state[self._o["scalars"] + S_NRESET])

    @property
    def last_error_(self) -> float:
        """A-priori prediction error ``e_k`` of the last sample."""
        return float(self._state[self._o["scalars"] + S_E])

    def model(self) -> PolynomialNARX:
        """The structure with the current estimate, as a :class:`PolynomialNARX` snapshot."""
        s = self.structure
        meta = dict(s.metadata)
        meta["online"] = {"forgetting": self.forgetting, "n_updates": self.n_updates_}
        return PolynomialNARX(s.terms, self.coefficients_, n_inputs=s.n_inputs, metadata=meta)

    # ------------------------------------------------------------------ updating
    def update(self, u_k: float | ArrayLike, y_k: float) -> float:
        """Take the samples ``u_k`` (input(s)) and ``y_k`` at sample ``k``; return ``e_k``.

        ``e_k = y_k − ψ_kᵀ θ̂_{k−1}`` is the a-priori prediction error (0.0 while the history
        is filling, the first ``model.start`` samples).
        """
        y = check_scalar(y_k, "y_k")
        m = self.structure.n_inputs
        if m == 1 and np.ndim(u_k) == 0:
            u = np.array([check_scalar(u_k, "u_k")])
        else:
            u = as_signal(u_k, "u_k")
            if u.shape[0] != m:
                raise InputError("u_k", f"needs {m} input value(s), got {u.shape[0]}")
        rls_observe(self._params, self._state, y)
        for i in range(m):
            rls_set_input(self._params, self._state, i + 1, float(u[i]))
        return float(rls_update(self._params, self._state))

    def fit(self, u: ArrayLike, y: ArrayLike) -> OnlineNARX:
        """Run the recursion over whole records (continuing from the current state).

        ``u`` (N,) or (N, m) and ``y`` (N,) are aligned as for ``identify(x, y)``. The
        a-priori errors are kept in ``errors_``. Call :meth:`reset` first for a fresh start.
        """
        xa = as_inputs(u, "u")
        if xa.shape[1] != self.structure.n_inputs:
            raise InputError("u", f"has {xa.shape[1]} input column(s); the model has "
                                  f"{self.structure.n_inputs}")
        ya = as_signal(y, "y")
        if ya.shape[0] != xa.shape[0]:
            raise InputError("y", f"has {ya.shape[0]} samples but u has {xa.shape[0]}")
        errors = np.empty(ya.shape[0])
        rls_fit_kernel(self._params, self._state, xa, ya, errors)
        self.errors_ = errors
        return self

    # ------------------------------------------------------------------ compiled form
    @property
    def params(self) -> np.ndarray:
        """The constant parameter vector the compiled kernels read (a copy)."""
        return self._params.copy()

    @property
    def state(self) -> np.ndarray:
        """A copy of the state vector (history, estimate, UD factors, scratch)."""
        return self._state.copy()

    @property
    def layout(self) -> SignalLayout:
        """The signal layout of the history buffer."""
        return SignalLayout(self.structure.n_inputs)

    def __repr__(self) -> str:
        return (f"OnlineNARX(n_terms={self.structure.n_terms}, forgetting={self.forgetting:g}, "
                f"p0={self.p0:g}, trace_max={self.trace_max:g}, dead_zone={self.dead_zone:g}, "
                f"reset_error={self.reset_error:g})")

