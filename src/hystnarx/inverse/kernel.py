"""The compiled inverse law: the lowered form of an :class:`~hystnarx.inverse.law.InverseLaw`.

The law is lowered to one float parameter vector: a header (named indices ``H_*`` below:
signal rows, actuator settings, modes), the known part of every law term as the packed term
table of :mod:`hystnarx.narx.lowered` (:func:`~hystnarx.narx.lowered.pack_terms`, lags after
the shift, so lag ``-1`` is sample ``k+1``), and the per-term coefficient and powers of the
unknowns. :func:`law_step` evaluates it for every model; terms go through
:func:`~hystnarx.narx.lowered.term_product` and signs through
:func:`~hystnarx.narx.lowered.sign`, the helpers every NARX kernel shares.

State vector: the history buffer ``H`` (``W × rows``, samples × signal rows as in the signal
matrix; sample ``c`` is ``k − c0 + c``, so ``c0`` is the current sample ``k`` and the last
``L`` samples are references ahead), then ``[first-step flag (1.0 before the first step), last
status flag, steps taken]``, then scratch space (known parts, polynomial coefficients, the 9
sign branches), then the output's turning points (one per sample of ``H``, read only with
an ``output_dead_band``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..narx.lowered import (
    OUTPUT_ROW,
    SignalLayout,
    TermTable,
    follow_operators,
    input_row,
    pack_terms,
    sign,
    sign_dinput_row,
    sign_input_row,
    term_product,
    unpack_terms,
)
from .law import InverseLaw

__all__ = [
    "compensate_kernel",
    "initial_state",
    "inverse_step",
    "inverse_step_operators",
    "law_step",
    "law_step_operators",
    "lower",
]

# Header of the parameter vector (all float64)
H_M, H_ROWS, H_W, H_C0, H_NT, H_NF, H_XROW, H_SROW, H_QROW = range(9)
H_HAS_S, H_HAS_Q, H_MODE, H_SOURCE, H_UMIN, H_UMAX, H_RATE = range(9, 16)
H_MINGAIN, H_MINSTEP, H_DEG, H_NOTHER, H_SDY, H_SY, H_BAND, H_YBAND = range(16, 24)
H_NOPS = 24
HEAD = 25
# followed by: pack_terms(known parts) (nt + 1 + 3 nf), coef (nt), px (nt), ps (nt), pq (nt),
# other input numbers (n_other), the (g, h) of each output operator (2 n_ops; their rows
# are the last n_ops rows of H).
N_BRANCHES = 9


def lower(law: InverseLaw, settings: dict[str, float]) -> tuple[np.ndarray, int, int]:
    """Parameter vector of ``law`` with actuator ``settings``; also ``(rows, W)`` of ``H``."""
    m = law.model.n_inputs
    past = max(law.max_past_lag, 1)
    width = past + law.lead + 2
    c0 = width - 1 - law.lead
    table = TermTable.from_terms([t.known for t in law.terms], m)
    lay = table.layout
    others = [j for j in range(1, m + 1) if j != law.input]
    head = np.zeros(HEAD)
    head[H_M], head[H_ROWS], head[H_W], head[H_C0] = m, lay.n_rows, width, c0
    head[H_NT], head[H_NF] = table.n_terms, len(table.f_sig)
    head[H_XROW] = lay.input(law.input)
    head[H_SROW] = lay.sign_dinput(law.input)
    head[H_QROW] = lay.sign_input(law.input)
    head[H_HAS_S] = float(law.has_increment_sign)
    head[H_HAS_Q] = float(law.has_input_sign)
    head[H_MODE] = 1.0 if law.sign_mode == "consistent" else 0.0
    head[H_SOURCE] = 1.0 if law.output_source == "measured" else 0.0
    head[H_UMIN], head[H_UMAX] = settings["u_min"], settings["u_max"]
    head[H_RATE] = settings["rate_limit"]
    head[H_MINGAIN], head[H_MINSTEP] = settings["min_gain"], settings["min_step"]
    head[H_DEG], head[H_NOTHER] = law.degree, len(others)
    head[H_SDY] = lay.sign_doutput
    head[H_SY] = lay.sign_output
    head[H_BAND] = settings.get("dead_band", 0.0)
    head[H_YBAND] = settings.get("output_dead_band", 0.0)
    head[H_NOPS] = len(table.operators)
    f64 = lambda v: np.asarray(v, dtype=np.float64)  # noqa: E731
    params = np.concatenate(
        [
            head,
            pack_terms(table),
            f64([t.coefficient for t in law.terms]),
            f64([t.x_power for t in law.terms]),
            f64([t.s_power for t in law.terms]),
            f64([t.sigma_power for t in law.terms]),
            f64(others),
            table.shapes.reshape(-1),
        ]
    )
    return params, lay.n_rows, width


def initial_state(law: InverseLaw, rows: int, width: int, reference: np.ndarray, u0: float):
    """State before sample 0: references ``reference`` (``L`` values) and input ``u0`` held."""
    L = law.lead
    lay = SignalLayout(law.model.n_inputs)  # the fixed rows; operator rows start at 0
    c0 = width - 1 - L
    H = np.zeros((width, rows))  # samples × rows
    # sample c holds time c - c0 - 1 before the first step (time k = -1)
    times = np.arange(width) - c0 - 1
    if L > 0:
        H[:, lay.output] = np.where(times <= 0, reference[0], reference[np.clip(times, 0, L - 1)])
    H[1:, lay.sign_doutput] = np.sign(np.diff(H[:, lay.output]))
    H[:, lay.sign_output] = np.sign(H[:, lay.output])
    H[:, lay.input(law.input)] = u0
    H[:, lay.sign_input(law.input)] = np.sign(u0)
    scratch = np.zeros(len(law.terms) + law.degree + 1 + 4 * N_BRANCHES)
    # turning points of the output direction (``output_dead_band``), one per sample of H
    anchors = H[:, lay.output].copy()
    return np.concatenate([H.reshape(-1), [1.0, 0.0, 0.0], scratch, anchors])


# ------------------------------------------------------------------------------ kernel


@njit(cache=True)
def _ipow(v, p):  # pragma: no cover - compiled
    out = 1.0
    for _ in range(p):
        out *= v
    return out


@njit(cache=True)
def _poly(a, d, x):  # pragma: no cover - compiled
    acc = 0.0
    for p in range(d, -1, -1):
        acc = acc * x + a[p]
    return acc


@njit(cache=True)
def _eff_sign(x, x_prev, band, s_prev):  # pragma: no cover - compiled
    """Increment sign with direction memory: inside the dead band the last direction holds."""
    d = x - x_prev
    if band > 0.0 and abs(d) <= band:
        return s_prev
    return sign(d)


@njit(cache=True)
def _output_direction(y, s_prev, anchor, band):  # pragma: no cover - compiled
    """``(sign, anchor)`` of an output increment with direction memory (a play of width band).

    ``anchor`` is the extreme reached since the last turn; the direction turns only when the
    output moves back from it by more than ``band``, and holds otherwise.
    """
    if s_prev > 0.0:
        anchor = max(anchor, y)
        if y < anchor - band:
            return -1.0, y
        return 1.0, anchor
    if s_prev < 0.0:
        anchor = min(anchor, y)
        if y > anchor + band:
            return 1.0, y
        return -1.0, anchor
    if abs(y - anchor) > band:
        return sign(y - anchor), y
    return 0.0, anchor


@njit(cache=True)
def _true_residual(K, px, ps, pq, r_next, x, x_prev, first, band, s_prev):  # pragma: no cover
    s = 0.0 if first else _eff_sign(x, x_prev, band, s_prev)
    q = sign(x)
    acc = -r_next
    for t in range(K.shape[0]):
        acc += K[t] * _ipow(s, int(ps[t])) * _ipow(q, int(pq[t])) * _ipow(x, int(px[t]))
    return abs(acc)


@njit(cache=True)
def _consistent(x, s, q, x_prev, check_s, check_q, band, s_prev):  # pragma: no cover
    if check_s and _eff_sign(x, x_prev, band, s_prev) != s:
        return False
    if check_q and sign(x) != q:
        return False
    return True


@njit(cache=True)
def _solve_branch(
    a, deg, lo, hi, x_prev, s, q, check_s, check_q, prefer, min_gain, band, s_prev
):  # pragma: no cover - compiled
    """Solve ``Σ a_p x^p = 0`` on ``[lo, hi]``; return (x, status).

    Status 0: exact root in range; 1: guarded (no coefficient of x above ``min_gain``);
    2: no real root in range, the admissible point of least |P| is returned.
    Among several roots in range, those consistent with the branch signs come first
    (when ``prefer``), then the one nearest the previous input.
    """
    d = 0
    for p in range(deg, 0, -1):
        if abs(a[p]) > min_gain:
            d = p
            break
    if d == 0:
        return x_prev, 1
    if d == 1:
        x = -a[0] / a[1]
        if lo <= x <= hi:
            return x, 0
        return min(max(x, lo), hi), 2
    if d == 2:
        disc = a[1] * a[1] - 4.0 * a[2] * a[0]
        n_roots = 0
        r1 = 0.0
        r2 = 0.0
        if disc >= 0.0:
            sq = math.sqrt(disc)
            qq = -0.5 * (a[1] + (sq if a[1] >= 0.0 else -sq))
            if qq != 0.0:
                r1 = qq / a[2]
                r2 = a[0] / qq
            else:
                r1 = -a[1] / (2.0 * a[2])
                r2 = r1
            n_roots = 2
        roots = np.array([r1, r2])
        crit = np.array([-a[1] / (2.0 * a[2])])
    else:
        coeffs = np.empty(d + 1, dtype=np.complex128)
        for p in range(d + 1):
            coeffs[p] = a[d - p]
        z = np.roots(coeffs)
        roots = np.empty(z.shape[0])
        n_roots = 0
        for z_i in z:
            if abs(z_i.imag) <= 1e-9 * (1.0 + abs(z_i.real)):
                roots[n_roots] = z_i.real
                n_roots += 1
        dcoef = np.empty(d, dtype=np.complex128)
        for p in range(d):
            dcoef[p] = (d - p) * a[d - p]
        zc = np.roots(dcoef)
        crit = np.empty(zc.shape[0] + z.shape[0])
        for i in range(zc.shape[0]):
            crit[i] = zc[i].real
        for i in range(z.shape[0]):
            crit[zc.shape[0] + i] = z[i].real
    best = 0.0
    best_rank = 3
    best_dist = np.inf
    for i in range(n_roots):
        x = roots[i]
        if not (lo <= x <= hi):
            continue
        rank = 0 if (
            not prefer or _consistent(x, s, q, x_prev, check_s, check_q, band, s_prev)
        ) else 1
        dist = abs(x - x_prev)
        if rank < best_rank or (rank == best_rank and dist < best_dist):
            best, best_rank, best_dist = x, rank, dist
    if best_rank < 3:
        return best, 0
    # no real root in range: minimise |P| over the admissible interval (endpoints,
    # critical points, real parts of roots, all clipped)
    best_res = np.inf
    for i in range(crit.shape[0] + 2 + n_roots):
        if i < crit.shape[0]:
            x = crit[i]
        elif i == crit.shape[0]:
            x = lo
        elif i == crit.shape[0] + 1:
            x = hi
        else:
            x = roots[i - crit.shape[0] - 2]
        if not math.isfinite(x):
            continue
        x = min(max(x, lo), hi)
        res = abs(_poly(a, d, x))
        dist = abs(x - x_prev)
        if res < best_res or (res == best_res and dist < best_dist):
            best, best_res, best_dist = x, res, dist
    return best, 2


@njit(cache=True)
def law_step(params, state, r_next, y_meas, others):  # pragma: no cover - compiled
    """One sample of the compiled inverse law (any model without output operators, any
    number of inputs)."""
    return _law_step(params, state, r_next, y_meas, others, False)


@njit(cache=True)
def law_step_operators(params, state, r_next, y_meas, others):  # pragma: no cover
    """:func:`law_step` for a model with output operators (``bw(y; g, h)``), whose rows
    follow the output path at every step. A separate function: the operators' code in the
    one step every other model runs cost it 13 % of its speed."""
    return _law_step(params, state, r_next, y_meas, others, True)


@njit(cache=True, inline="always")
def _law_step(params, state, r_next, y_meas, others, operators):  # pragma: no cover
    """The body of :func:`law_step` (``operators`` a constant at each call site)."""
    m = int(params[H_M])
    n_rows = int(params[H_ROWS])
    W = int(params[H_W])
    c0 = int(params[H_C0])
    nt = int(params[H_NT])
    nf = int(params[H_NF])
    xrow = int(params[H_XROW])
    srow = int(params[H_SROW])
    qrow = int(params[H_QROW])
    has_s = params[H_HAS_S] != 0.0
    has_q = params[H_HAS_Q] != 0.0
    consistent_mode = params[H_MODE] != 0.0
    measured = params[H_SOURCE] != 0.0
    u_min = params[H_UMIN]
    u_max = params[H_UMAX]
    rate = params[H_RATE]
    min_gain = params[H_MINGAIN]
    min_step = params[H_MINSTEP]
    deg = int(params[H_DEG])
    n_other = int(params[H_NOTHER])
    sdy = int(params[H_SDY])
    sy = int(params[H_SY])
    band = params[H_BAND]
    yband = params[H_YBAND]
    table = unpack_terms(params, HEAD, nt, nf)
    o_cf = HEAD + nt + 1 + 3 * nf
    o_px = o_cf + nt
    o_ps = o_px + nt
    o_pq = o_ps + nt
    o_ot = o_pq + nt
    n_ops = int(params[H_NOPS])
    o_ops = o_ot + n_other

    # history buffer H[c, r] = state[c * n_rows + r]: samples × rows, as the signal matrix
    # (indexed flat: a per-step reshape costs more than the rest of the step)
    nH = n_rows * W
    first = state[nH] != 0.0
    # advance time by one sample (the last sample keeps stale values that are never read)
    for i in range(nH - n_rows):
        state[i] = state[i + n_rows]
    state[(W - 1) * n_rows + OUTPUT_ROW] = r_next
    if first and c0 == W - 1:  # lead 0: no reference was known before this one
        for c in range(W):
            state[c * n_rows + OUTPUT_ROW] = r_next
    for i in range(n_other):
        j = int(params[o_ot + i])
        v = others[i]
        xj = input_row(m, j)
        if first:
            for c in range(c0 + 1):
                state[c * n_rows + xj] = v
                state[c * n_rows + sign_dinput_row(m, j)] = 0.0
                state[c * n_rows + sign_input_row(m, j)] = sign(v)
        else:
            state[c0 * n_rows + xj] = v
            state[c0 * n_rows + sign_dinput_row(m, j)] = sign(v - state[(c0 - 1) * n_rows + xj])
            state[c0 * n_rows + sign_input_row(m, j)] = sign(v)
    if measured:
        if first:
            for c in range(c0 + 1):
                state[c * n_rows + OUTPUT_ROW] = y_meas
        else:
            state[c0 * n_rows + OUTPUT_ROW] = y_meas
    # scratch space lives in the state vector (no allocation per step)
    oK = nH + 3
    oa = oK + nt
    ob = oa + deg + 1  # branches: x, status, s, q at ob + 9 * field + branch
    oA = ob + 4 * N_BRANCHES  # output turning points, one per sample of H
    if yband > 0.0:
        for c in range(W - 1):
            state[oA + c] = state[oA + c + 1]
        if first:
            state[oA] = state[OUTPUT_ROW]
    for c in range(1, W):
        y_c = state[c * n_rows + OUTPUT_ROW]
        if yband > 0.0:
            s_c, state[oA + c] = _output_direction(
                y_c, state[(c - 1) * n_rows + sdy], state[oA + c - 1], yband)
            state[c * n_rows + sdy] = s_c
        else:
            state[c * n_rows + sdy] = sign(y_c - state[(c - 1) * n_rows + OUTPUT_ROW])
        state[c * n_rows + sy] = sign(y_c)
    state[sy] = sign(state[OUTPUT_ROW])
    if operators:
        # samples before c0 are final (a reference, or the measured output written at its
        # step); from c0 on the operators follow this step's outputs
        follow_operators(state, params[o_ops:o_ops + 2 * n_ops], n_rows, max(c0, 1), W)

    # known part of every term, read at the current sample c0
    for t in range(nt):
        state[oK + t] = term_product(state, n_rows, c0, t, params[o_cf + t], table)

    x_prev = state[(c0 - 1) * n_rows + xrow]
    lo = u_min
    hi = u_max
    if rate < np.inf:
        lo = max(lo, x_prev - rate)
        hi = min(hi, x_prev + rate)
    check_s = has_s and not first
    # branches of (s, q): +1, -1, 0 in consistent mode, the previous sign otherwise
    n_s = 3 if (has_s and not first and consistent_mode) else 1
    n_q = 3 if (has_q and consistent_mode) else 1
    s_prev = state[(c0 - 1) * n_rows + srow] if not first else 0.0
    q_prev = state[(c0 - 1) * n_rows + qrow] if has_q else 0.0
    nb = n_s * n_q
    a = state[oa : oa + deg + 1]
    b = 0
    for i_s in range(n_s):
        s = s_prev if n_s == 1 else (1.0 if i_s == 0 else (-1.0 if i_s == 1 else 0.0))
        for i_q in range(n_q):
            q = q_prev if n_q == 1 else (1.0 if i_q == 0 else (-1.0 if i_q == 1 else 0.0))
            for p in range(deg + 1):
                a[p] = 0.0
            for t in range(nt):
                a[int(params[o_px + t])] += (
                    state[oK + t]
                    * _ipow(s, int(params[o_ps + t]))
                    * _ipow(q, int(params[o_pq + t]))
                )
            a[0] -= r_next
            x, st = _solve_branch(
                a, deg, lo, hi, x_prev, s, q, check_s, has_q, consistent_mode, min_gain,
                band, s_prev,
            )
            state[ob + b] = x
            state[ob + 9 + b] = st
            state[ob + 18 + b] = s
            state[ob + 27 + b] = q
            b += 1
    bx = state[ob : ob + 9]
    bst = state[ob + 9 : ob + 18]
    bs = state[ob + 18 : ob + 27]
    bq = state[ob + 27 : ob + 36]
    K = state[oK : oK + nt]
    px = params[o_px : o_px + nt]
    ps = params[o_ps : o_ps + nt]
    pq = params[o_pq : o_pq + nt]

    flag = 0
    if not consistent_mode:
        x = bx[0]
        if bst[0] == 1:
            flag = 1
        elif bst[0] == 2:
            flag = 2
        if bst[0] != 1 and not _consistent(
            x, bs[0], bq[0], x_prev, check_s, has_q, band, s_prev
        ):
            flag |= 4
    else:
        found = False
        best = 0.0
        best_dist = np.inf
        for i in range(nb):
            if bst[i] == 0 and _consistent(
                bx[i], bs[i], bq[i], x_prev, check_s, has_q, band, s_prev
            ):
                d = abs(bx[i] - x_prev)
                if d < best_dist:
                    best, best_dist, found = bx[i], d, True
        if found:
            x = best
        else:
            # no exact consistent branch: least true residual among branch solutions,
            # their projections onto the sign-consistent side, and the held input
            all_guarded = True
            hold = min(max(x_prev, lo), hi)
            x = hold
            best_res = _true_residual(K, px, ps, pq, r_next, hold, x_prev, first, band, s_prev)
            best_dist = abs(hold - x_prev)
            chosen = -1  # -1: the held input; else 2 * branch + variant
            step = min_step * max(1.0, abs(x_prev))
            for i in range(nb):
                if bst[i] == 1:
                    continue
                all_guarded = False
                for variant in range(2):
                    xc = bx[i]
                    if variant == 1:
                        if check_s:
                            # the side where the effective sign is bs[i]; inside the dead
                            # band the last direction s_prev holds
                            if bs[i] > 0.0:
                                if band > 0.0 and s_prev > 0.0:
                                    xc = max(xc, x_prev - band)
                                else:
                                    xc = max(xc, x_prev + band + step)
                            elif bs[i] < 0.0:
                                if band > 0.0 and s_prev < 0.0:
                                    xc = min(xc, x_prev + band)
                                else:
                                    xc = min(xc, x_prev - band - step)
                            elif band > 0.0 and s_prev == 0.0:
                                xc = min(max(xc, x_prev - band), x_prev + band)
                            else:
                                xc = x_prev
                        if has_q:
                            if bq[i] > 0.0:
                                xc = max(xc, step)
                            elif bq[i] < 0.0:
                                xc = min(xc, -step)
                            else:
                                xc = 0.0
                        xc = min(max(xc, lo), hi)
                    res = _true_residual(
                        K, px, ps, pq, r_next, xc, x_prev, first, band, s_prev
                    )
                    d = abs(xc - x_prev)
                    if res < best_res or (res == best_res and d < best_dist):
                        x, best_res, best_dist = xc, res, d
                        chosen = 2 * i + variant
            if chosen < 0:
                flag = 1 if all_guarded else 4
            else:
                i = chosen // 2
                if bst[i] == 2:
                    flag = 2  # the branch had no root in the admissible range
                if chosen % 2 == 1 or not _consistent(
                    x, bs[i], bq[i], x_prev, check_s, has_q, band, s_prev
                ):
                    flag |= 4  # a projection (or an inconsistent raw solution) was applied
    # commit the applied input to the history
    state[c0 * n_rows + xrow] = x
    state[c0 * n_rows + srow] = 0.0 if first else _eff_sign(x, x_prev, band, s_prev)
    state[c0 * n_rows + qrow] = sign(x)
    state[nH] = 0.0
    state[nH + 1] = flag
    state[nH + 2] += 1.0
    return x


@njit(cache=True)
def inverse_step(params, state, r_next, y_meas):  # pragma: no cover - compiled
    """Compiled inverse law of a single-input model: one sample.

    Parameters
    ----------
    params : ndarray
        From :meth:`InverseCompensator.compiled`.
    state : ndarray
        Mutated in place (history of references, applied inputs and measured outputs).
    r_next : float
        The reference ``y_ref,k+L`` (``L`` = :attr:`InverseLaw.lead`, 1 for eq. 13).
    y_meas : float
        The measured output ``y_k`` (read only when ``output_source="measured"``).

    Returns
    -------
    float
        The input ``u_k`` to apply now (held until ``k+1``).
    """
    return law_step(params, state, r_next, y_meas, state[:0])


@njit(cache=True)
def inverse_step_operators(params, state, r_next, y_meas):  # pragma: no cover - compiled
    """:func:`inverse_step` for a model with output operators (:func:`law_step_operators`)."""
    return law_step_operators(params, state, r_next, y_meas, state[:0])


@njit(cache=True)
def compensate_kernel(params, state, r_ahead, y, others, u, flags):  # pragma: no cover
    """:func:`law_step` over whole signals: ``u[k]`` and its status bits ``flags[k]``."""
    n_rows = int(params[H_ROWS])
    W = int(params[H_W])
    if params[H_NOPS] != 0.0:
        for k in range(r_ahead.shape[0]):
            u[k] = law_step_operators(params, state, r_ahead[k], y[k], others[k])
            flags[k] = int(state[n_rows * W + 1])
        return
    for k in range(r_ahead.shape[0]):
        u[k] = law_step(params, state, r_ahead[k], y[k], others[k])
        flags[k] = int(state[n_rows * W + 1])
