"""Analytical inverse compensation derived from any identified polynomial NARX (§III-C).

The inverse (paper eq. 9, 12, 16; READING §3 fixes the printed typos) is obtained from the
model's terms alone, never from a hand-written formula:

1. Every term that reads the chosen input ``x_i`` — as ``x_i`` itself, as ``sign(Δx_i)`` or
   as ``sign(x_i)`` — is collected at the smallest lag ``L`` at which ``x_i`` appears.
2. The model is shifted ``L`` steps ahead (``k → k+L``), so that lag ``L`` becomes lag 0:
   ``y_{k+L} = Σ_j θ_j ψ_j`` (eq. 16 is eq. 13 shifted one step).
3. ``y_{k+L}`` is replaced by the reference ``y_ref,k+L`` (known in advance: the
   anticipatory scheme), every other output value by the reference (``output_source=
   "reference"``) or, for samples ``≤ k``, by the measured output (``"measured"``), and the
   equation is solved for ``x_i,k``. What remains unknown is a polynomial in ``x_i,k``

       Σ_p a_p(s_k, σ_k) x_i,k^p = 0,   a_0 includes −y_ref,k+L,

   whose coefficients ``a_p`` are sums of known products (references, past inputs, other
   inputs, output signs) and may depend on ``s_k = sign(x_i,k − x_i,k−1)`` and
   ``σ_k = sign(x_i,k)``, which depend on the unknown itself.

The sign self-reference is resolved either as in the paper (``sign_mode="previous"``:
``s_k ≈ s_{k−1}``, ``σ_k ≈ σ_{k−1}``) or exactly (``"consistent"``: the equation is solved on
every sign branch ``s, σ ∈ {+1, −1, 0}`` and the branch whose solution reproduces its own
assumed signs is kept). See :class:`InverseCompensator` for the selection rules, the
actuator limits, and the guard for divisions by small signals (Example 8, eq. 12).

The derived law is lowered to flat arrays (like :class:`hystnarx.narx.lowered.TermTable`) and
evaluated by one generic compiled kernel, :func:`inverse_step`, for every model.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ._validation import as_inputs, as_signal, check_choice, check_scalar
from .errors import InputError, NotInvertibleError
from .narx.lowered import n_signal_rows, signal_row
from .narx.model import PolynomialNARX
from .narx.terms import Factor, Kind, Signal, Term

__all__ = [
    "CompiledInverse",
    "InverseCompensator",
    "InverseFlag",
    "InverseLaw",
    "LawTerm",
    "derive_inverse",
    "inverse_step",
]

SIGN_MODES = ("consistent", "previous")
OUTPUT_SOURCES = ("reference", "measured")


class InverseFlag(enum.IntFlag):
    """Per-sample status bits of the compensator (``flags_``, ``last_flag_``).

    OK
        The law was solved exactly on a sign-consistent branch, inside the admissible range.
    GUARDED
        Every coefficient of ``x_k`` was below ``min_gain`` in magnitude (a division by a
        vanishing signal, e.g. the velocity ``x2`` of Example 8): the previous input is held.
    CLIPPED
        No real root lay in the admissible range (actuator limits and rate limit): the
        admissible input of least model residual was applied.
    INCONSISTENT
        The sign assumption could not be met. In ``"previous"`` mode: the applied input's own
        increment sign differs from the assumed one (the paper's approximation was wrong at
        this sample). In ``"consistent"`` mode: no branch solution agreed with its own assumed
        signs; the sign-consistent point of least model residual was applied.
    """

    OK = 0
    GUARDED = 1
    CLIPPED = 2
    INCONSISTENT = 4


# ------------------------------------------------------------------------------ derivation


@dataclass(frozen=True)
class LawTerm:
    """One model term after the shift, split into its known and unknown parts.

    The term contributes ``coefficient · known · x_k^x_power · s_k^s_power · σ_k^sigma_power``
    to the shifted model, where ``known`` (a :class:`~hystnarx.terms.Term` whose lags are the
    shifted ones: lag ``−1`` means sample ``k+1``) holds only quantities known at sample ``k``.
    """

    coefficient: float
    known: Term
    x_power: int
    s_power: int
    sigma_power: int


@dataclass(frozen=True)
class InverseLaw:
    """The inverse of a polynomial NARX for one input (see the module docstring).

    Attributes
    ----------
    model : PolynomialNARX
        The (process) model the law was derived from.
    input : int
        The solved input number ``i`` (1-based).
    lead : int
        ``L``, the smallest lag of ``x_i`` in the model: the law at sample ``k`` uses the
        reference ``y_ref,k+L``.
    terms : tuple of LawTerm
        Every model term, shifted by ``L``; those with ``x_power == 0`` and no unknown sign
        form the numerator, the others the coefficients of the powers of ``x_i,k``.
    degree : int
        Highest power of ``x_i,k`` (1: closed form; ≥ 2: a polynomial root is selected).
    sign_mode, output_source : str
        How the sign self-reference is resolved and where output values come from.
    """

    model: PolynomialNARX
    input: int
    lead: int
    terms: tuple[LawTerm, ...]
    degree: int
    sign_mode: str
    output_source: str

    @property
    def has_increment_sign(self) -> bool:
        """Whether ``s_k = sign(x_i,k − x_i,k−1)`` appears (the paper's φ(Δx), eq. 16)."""
        return any(t.s_power > 0 for t in self.terms)

    @property
    def has_input_sign(self) -> bool:
        """Whether ``σ_k = sign(x_i,k)`` appears."""
        return any(t.sigma_power > 0 for t in self.terms)

    @property
    def max_past_lag(self) -> int:
        """Largest lag (after the shift) of any known factor."""
        return max((f.lag for t in self.terms for f in t.known.factors), default=0)

    def coefficient_terms(self, power: int) -> list[tuple[float, Term, int, int]]:
        """Terms multiplying ``x_i,k^power``: ``(θ, known term, s power, σ power)``.

        ``coefficient_terms(0)`` lists the known terms of the numerator (before they move to
        the other side of the equation).
        """
        return [
            (t.coefficient, t.known, t.s_power, t.sigma_power)
            for t in self.terms
            if t.x_power == power
        ]

    def equation(self, style: str = "text", *, precision: int = 4) -> str:
        """The derived law as an equation, like eq. 16.

        For ``degree == 1`` it is the closed form
        ``x1[k] = (yref[k+1] − … ) / (gain)``; for higher degrees the polynomial equation
        that the compensator solves. ``s[k]`` stands for ``sign(x_i[k] − x_i[k−1])`` and
        ``q[k]`` for ``sign(x_i[k])`` (resolved as ``sign_mode`` says).

        Parameters
        ----------
        style : {"text", "latex"}
        precision : int
            Digits after the decimal point of the coefficients.
        """
        check_choice(style, "style", ("text", "latex"))
        latex = style == "latex"
        xname = rf"x_{{{self.input},k}}" if latex else f"x{self.input}[k]"
        ahead = _time(-self.lead)
        ref = r"y_{\mathrm{ref}," + ahead + "}" if latex else f"yref[{ahead}]"

        def monomial(t: LawTerm, with_x: bool) -> str:
            parts = [self._factor_text(f, latex) for f in t.known.factors]
            if t.s_power:
                parts.append(_pow("s_{k}" if latex else "s[k]", t.s_power, latex))
            if t.sigma_power:
                parts.append(_pow(r"\sigma_{k}" if latex else "q[k]", t.sigma_power, latex))
            if with_x and t.x_power:
                parts.append(_pow(xname, t.x_power, latex))
            return (r"\," if latex else "*").join(parts)

        def signed_sum(items: list[tuple[float, str]], first_sign: bool) -> str:
            out = []
            for n, (c, body) in enumerate(items):
                mag = f"{abs(c):.{precision}f}"
                piece = mag if not body else (f"{mag}\\,{body}" if latex else f"{mag}*{body}")
                if n == 0 and not first_sign:
                    out.append(f"-{piece}" if c < 0 else piece)
                else:
                    out.append(f" {'-' if c < 0 else '+'} {piece}")
            return "".join(out)

        if self.degree == 1:
            num = [(-t.coefficient, monomial(t, False)) for t in self.terms if t.x_power == 0]
            den = [(t.coefficient, monomial(t, False)) for t in self.terms if t.x_power == 1]
            numerator = ref + signed_sum(num, True)
            if len(den) == 1 and not den[0][1]:
                denominator = f"{den[0][0]:.{precision}f}"
            else:
                denominator = signed_sum(den, False)
            if latex:
                body = rf"{xname} = \frac{{{numerator}}}{{{denominator}}}"
            else:
                body = f"{xname} = ({numerator}) / ({denominator})"
                if len(den) == 1 and not den[0][1]:
                    body = f"{xname} = ({numerator}) / {denominator}"
        else:
            items = [(t.coefficient, monomial(t, True)) for t in self.terms]
            body = f"0 = {signed_sum(items, False)} - {ref}"
            body += "  (solved for " + xname + ")"
        i = self.input
        prev = self.sign_mode == "previous"
        legend = []
        if self.has_increment_sign:
            if latex:
                rule = r" \approx s_{k-1}" if prev else r"\ \text{(consistent branch)}"
                legend.append(rf"s_k = \operatorname{{sign}}(x_{{{i},k}} - x_{{{i},k-1}})" + rule)
            else:
                rule = " ≈ s[k-1]" if prev else " (consistent branch)"
                legend.append(f"s[k] = sign(x{i}[k] - x{i}[k-1])" + rule)
        if self.has_input_sign:
            if latex:
                rule = r" \approx \sigma_{k-1}" if prev else r"\ \text{(consistent branch)}"
                legend.append(rf"\sigma_k = \operatorname{{sign}}(x_{{{i},k}})" + rule)
            else:
                rule = " ≈ previous" if prev else " (consistent branch)"
                legend.append(f"q[k] = sign(x{i}[k])" + rule)
        if legend:
            body += (r",\quad " if latex else ",  where ") + ("; ".join(legend))
        return body

    def _factor_text(self, f: Factor, latex: bool) -> str:
        s = f.signal
        ahead = f.lag < 0  # future sample: always the reference
        use_ref = s.depends_on_output and (self.output_source == "reference" or ahead)
        if latex:
            sub = "k" if f.lag == 0 else (f"k+{-f.lag}" if f.lag < 0 else f"k-{f.lag}")
            yv = r"y_{\mathrm{ref}," + sub + "}" if use_ref else f"y_{{{sub}}}"
            if s.kind == Kind.OUTPUT:
                txt = yv
            elif s.kind == Kind.SIGN_OUTPUT:
                txt = rf"\operatorname{{sign}}({yv})"
            elif s.kind == Kind.SIGN_DOUTPUT:
                txt = rf"\operatorname{{sign}}(\Delta {yv})"
            elif s.kind == Kind.INPUT:
                txt = f"x_{{{s.index},{sub}}}"
            elif s.kind == Kind.SIGN_INPUT:
                txt = rf"\operatorname{{sign}}(x_{{{s.index},{sub}}})"
            else:
                txt = rf"\operatorname{{sign}}(\Delta x_{{{s.index},{sub}}})"
            return _pow(txt, f.power, True)
        t = _time(f.lag)
        yv = "yref" if use_ref else "y"
        if s.kind == Kind.OUTPUT:
            txt = f"{yv}[{t}]"
        elif s.kind == Kind.SIGN_OUTPUT:
            txt = f"sign({yv}[{t}])"
        elif s.kind == Kind.SIGN_DOUTPUT:
            txt = f"sign(d{yv}[{t}])"
        elif s.kind == Kind.INPUT:
            txt = f"x{s.index}[{t}]"
        elif s.kind == Kind.SIGN_INPUT:
            txt = f"sign(x{s.index}[{t}])"
        else:
            txt = f"sign(dx{s.index}[{t}])"
        return _pow(txt, f.power, False)

    def __str__(self) -> str:
        return self.equation()


def _time(lag: int) -> str:
    return "k" if lag == 0 else (f"k+{-lag}" if lag < 0 else f"k-{lag}")


def _pow(txt: str, p: int, latex: bool) -> str:
    if p == 1:
        return txt
    return f"{txt}^{{{p}}}" if latex else f"{txt}^{p}"


def _input_number(model: PolynomialNARX, input: int | str) -> int:
    if isinstance(input, str):
        name = input.strip()
        if not (name.startswith("x") and name[1:].isdigit()):
            raise InputError("input", f"must be an input number or a name like 'x1', got {input!r}")
        number = int(name[1:])
    elif isinstance(input, (int, np.integer)) and not isinstance(input, bool):
        number = int(input)
    else:
        raise InputError("input", f"must be an input number or a name like 'x1', got {input!r}")
    if not 1 <= number <= model.n_inputs:
        raise InputError(
            "input", f"x{number} is not an input of the model (it has x1 … x{model.n_inputs})"
        )
    return number


def derive_inverse(
    model: PolynomialNARX,
    input: int | str = 1,
    *,
    sign_mode: str = "consistent",
    output_source: str = "reference",
) -> InverseLaw:
    """Derive the analytical inverse of ``model`` for one input (§III-C, eq. 9, 12, 16).

    Parameters
    ----------
    model : PolynomialNARX
        An identified model (noise terms are dropped: the law uses the process model).
    input : int or str
        The input to solve for: its number (1-based) or its name (``"x1"``).
    sign_mode : {"consistent", "previous"}
        How ``s_k = sign(Δx_i,k)`` and ``σ_k = sign(x_i,k)``, which depend on the unknown
        ``x_i,k``, are resolved: ``"previous"`` is the paper's approximation
        ``s_k ≈ s_{k−1}`` (§IV-B); ``"consistent"`` solves every sign branch and keeps the one
        whose solution has the assumed signs (see :class:`InverseCompensator`).
    output_source : {"reference", "measured"}
        Where output values at samples ``≤ k`` come from: the reference (the paper's
        anticipatory scheme) or the plant's measured output. Samples after ``k`` always come
        from the reference.

    Returns
    -------
    InverseLaw

    Raises
    ------
    InputError
        ``input`` is not an input of the model, or a bad option.
    NotInvertibleError
        The input does not appear in the model, appears at its smallest lag only through a
        sign (so its value cannot be solved), or the law would need future values of another
        input.

    Examples
    --------
    >>> from hystnarx.narx.model import paper_model
    >>> print(derive_inverse(paper_model(), sign_mode="previous").equation())  # doctest: +SKIP
    x1[k] = (yref[k+1] - 0.3790*yref[k] - 0.2166*s[k] - ... ) / 0.2721, where s[k] = ...
    """
    if not isinstance(model, PolynomialNARX):
        raise InputError("model", f"must be a PolynomialNARX, got {type(model).__name__}")
    check_choice(sign_mode, "sign_mode", SIGN_MODES)
    check_choice(output_source, "output_source", OUTPUT_SOURCES)
    number = _input_number(model, input)
    proc = model.process_model() if model.has_noise_terms else model
    x_sig = Signal(Kind.INPUT, number)
    s_sig = Signal(Kind.SIGN_DINPUT, number)
    q_sig = Signal(Kind.SIGN_INPUT, number)
    own = (x_sig, s_sig, q_sig)
    lags = [f.lag for t in proc.terms for f in t.factors if f.signal in own]
    if not lags:
        raise NotInvertibleError(
            f"input x{number} does not appear in the model (terms: "
            f"{', '.join(map(str, proc.terms))}); it cannot be solved for"
        )
    lead = min(lags)
    law_terms = []
    for term, coef in zip(proc.terms, proc.coefficients):
        px = term.power_of(x_sig, lead)
        ps = term.power_of(s_sig, lead)
        pq = term.power_of(q_sig, lead)
        known = term.without(x_sig, lead).without(s_sig, lead).without(q_sig, lead)
        known = known.shifted(lead)
        for f in known.factors:
            if f.lag < 0 and not f.signal.depends_on_output:
                raise NotInvertibleError(
                    f"term {term} read {f.signal.name} {-f.lag} sample(s) after x{number}; "
                    f"the law at sample k would need future values of {f.signal.name}"
                )
        law_terms.append(LawTerm(float(coef), known, px, ps, pq))
    degree = max(t.x_power for t in law_terms)
    if degree == 0:
        raise NotInvertibleError(
            f"x{number} enters the model at its smallest lag {lead} only through a sign "
            f"(sign(dx{number}) or sign(x{number})); its value cannot be solved for"
        )
    return InverseLaw(proc, number, lead, tuple(law_terms), degree, sign_mode, output_source)


# ----------------------------------------------------------------------------- lowering
# Parameter vector of the compiled law (all float64):
_H_M, _H_ROWS, _H_W, _H_C0, _H_NT, _H_NF, _H_XROW, _H_SROW, _H_QROW = range(9)
_H_HAS_S, _H_HAS_Q, _H_MODE, _H_SOURCE, _H_UMIN, _H_UMAX, _H_RATE = range(9, 16)
_H_MINGAIN, _H_MINSTEP, _H_DEG, _H_NOTHER, _H_SDY, _H_SY = range(16, 22)
_HEAD = 22
# followed by: term_start (nt+1), f_row (nf), f_col (nf), f_pow (nf), coef (nt), px (nt),
# ps (nt), pq (nt), other input numbers (n_other).
# State vector: history buffer H (rows × W, columns = samples k−W+L+1 … k+L), then
# [first-step flag (1.0 before the first step), last status flag, steps taken], then
# scratch space (known parts, polynomial coefficients, the 9 sign branches).


def _lower(law: InverseLaw, settings: dict[str, float]) -> tuple[np.ndarray, int, int]:
    m = law.model.n_inputs
    rows = n_signal_rows(m)
    past = max(law.max_past_lag, 1)
    width = past + law.lead + 2
    c0 = width - 1 - law.lead
    ts, frow, fcol, fpow = [0], [], [], []
    for t in law.terms:
        for f in t.known.factors:
            frow.append(signal_row(f.signal, m))
            fcol.append(c0 - f.lag)
            fpow.append(f.power)
        ts.append(len(frow))
    others = [j for j in range(1, m + 1) if j != law.input]
    head = np.zeros(_HEAD)
    head[_H_M], head[_H_ROWS], head[_H_W], head[_H_C0] = m, rows, width, c0
    head[_H_NT], head[_H_NF] = len(law.terms), len(frow)
    head[_H_XROW] = signal_row(Signal(Kind.INPUT, law.input), m)
    head[_H_SROW] = signal_row(Signal(Kind.SIGN_DINPUT, law.input), m)
    head[_H_QROW] = signal_row(Signal(Kind.SIGN_INPUT, law.input), m)
    head[_H_HAS_S] = float(law.has_increment_sign)
    head[_H_HAS_Q] = float(law.has_input_sign)
    head[_H_MODE] = 1.0 if law.sign_mode == "consistent" else 0.0
    head[_H_SOURCE] = 1.0 if law.output_source == "measured" else 0.0
    head[_H_UMIN], head[_H_UMAX] = settings["u_min"], settings["u_max"]
    head[_H_RATE] = settings["rate_limit"]
    head[_H_MINGAIN], head[_H_MINSTEP] = settings["min_gain"], settings["min_step"]
    head[_H_DEG], head[_H_NOTHER] = law.degree, len(others)
    head[_H_SDY] = signal_row(Signal(Kind.SIGN_DOUTPUT), m)
    head[_H_SY] = signal_row(Signal(Kind.SIGN_OUTPUT), m)
    f64 = lambda v: np.asarray(v, dtype=np.float64)  # noqa: E731
    params = np.concatenate(
        [
            head,
            f64(ts),
            f64(frow),
            f64(fcol),
            f64(fpow),
            f64([t.coefficient for t in law.terms]),
            f64([t.x_power for t in law.terms]),
            f64([t.s_power for t in law.terms]),
            f64([t.sigma_power for t in law.terms]),
            f64(others),
        ]
    )
    return params, rows, width


# ------------------------------------------------------------------------------ kernel


@njit(cache=True)
def _sgn(v):  # pragma: no cover - compiled
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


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
def _true_residual(K, px, ps, pq, r_next, x, x_prev, first):  # pragma: no cover - compiled
    s = 0.0 if first else _sgn(x - x_prev)
    q = _sgn(x)
    acc = -r_next
    for t in range(K.shape[0]):
        acc += K[t] * _ipow(s, int(ps[t])) * _ipow(q, int(pq[t])) * _ipow(x, int(px[t]))
    return abs(acc)


@njit(cache=True)
def _consistent(x, s, q, x_prev, check_s, check_q):  # pragma: no cover - compiled
    if check_s and _sgn(x - x_prev) != s:
        return False
    if check_q and _sgn(x) != q:
        return False
    return True


@njit(cache=True)
def _solve_branch(
    a, deg, lo, hi, x_prev, s, q, check_s, check_q, prefer, min_gain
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
        rank = 0 if (not prefer or _consistent(x, s, q, x_prev, check_s, check_q)) else 1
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
def _law_step(params, state, r_next, y_meas, others):  # pragma: no cover - compiled
    """One sample of the compiled inverse law (any model, any number of inputs)."""
    m = int(params[_H_M])
    n_rows = int(params[_H_ROWS])
    W = int(params[_H_W])
    c0 = int(params[_H_C0])
    nt = int(params[_H_NT])
    nf = int(params[_H_NF])
    xrow = int(params[_H_XROW])
    srow = int(params[_H_SROW])
    qrow = int(params[_H_QROW])
    has_s = params[_H_HAS_S] != 0.0
    has_q = params[_H_HAS_Q] != 0.0
    consistent_mode = params[_H_MODE] != 0.0
    measured = params[_H_SOURCE] != 0.0
    u_min = params[_H_UMIN]
    u_max = params[_H_UMAX]
    rate = params[_H_RATE]
    min_gain = params[_H_MINGAIN]
    min_step = params[_H_MINSTEP]
    deg = int(params[_H_DEG])
    n_other = int(params[_H_NOTHER])
    sdy = int(params[_H_SDY])
    sy = int(params[_H_SY])
    o_ts = _HEAD
    o_fr = o_ts + nt + 1
    o_fc = o_fr + nf
    o_fp = o_fc + nf
    o_cf = o_fp + nf
    o_px = o_cf + nt
    o_ps = o_px + nt
    o_pq = o_ps + nt
    o_ot = o_pq + nt

    # history buffer H[r, c] = state[r * W + c] (indexed directly: no views in the hot path)
    nH = n_rows * W
    first = state[nH] != 0.0
    # advance time by one sample
    for i in range(nH - 1):
        state[i] = state[i + 1]
    state[W - 1] = r_next
    if first and c0 == W - 1:  # lead 0: no reference was known before this one
        for c in range(W):
            state[c] = r_next
    for i in range(n_other):
        j = int(params[o_ot + i])
        v = others[i]
        if first:
            for c in range(c0 + 1):
                state[j * W + c] = v
                state[(m + j) * W + c] = 0.0
                state[(2 * m + 1 + j) * W + c] = _sgn(v)
        else:
            state[j * W + c0] = v
            state[(m + j) * W + c0] = _sgn(v - state[j * W + c0 - 1])
            state[(2 * m + 1 + j) * W + c0] = _sgn(v)
    if measured:
        if first:
            for c in range(c0 + 1):
                state[c] = y_meas
        else:
            state[c0] = y_meas
    for c in range(1, W):
        state[sdy * W + c] = _sgn(state[c] - state[c - 1])
        state[sy * W + c] = _sgn(state[c])
    state[sy * W] = _sgn(state[0])

    # scratch space lives in the state vector (no allocation per step)
    oK = nH + 3
    oa = oK + nt
    ob = oa + deg + 1  # branches: x, status, s, q at ob + 9 * field + branch

    # known part of every term
    for t in range(nt):
        v = params[o_cf + t]
        for j in range(int(params[o_ts + t]), int(params[o_ts + t + 1])):
            v *= _ipow(
                state[int(params[o_fr + j]) * W + int(params[o_fc + j])], int(params[o_fp + j])
            )
        state[oK + t] = v

    x_prev = state[xrow * W + c0 - 1]
    lo = u_min
    hi = u_max
    if rate < np.inf:
        lo = max(lo, x_prev - rate)
        hi = min(hi, x_prev + rate)
    check_s = has_s and not first
    # branches of (s, q): +1, -1, 0 in consistent mode, the previous sign otherwise
    n_s = 3 if (has_s and not first and consistent_mode) else 1
    n_q = 3 if (has_q and consistent_mode) else 1
    s_prev = state[srow * W + c0 - 1] if (has_s and not first) else 0.0
    q_prev = state[qrow * W + c0 - 1] if has_q else 0.0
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
                a, deg, lo, hi, x_prev, s, q, check_s, has_q, consistent_mode, min_gain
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
        if bst[0] != 1 and not _consistent(x, bs[0], bq[0], x_prev, check_s, has_q):
            flag |= 4
    else:
        found = False
        best = 0.0
        best_dist = np.inf
        for i in range(nb):
            if bst[i] == 0 and _consistent(bx[i], bs[i], bq[i], x_prev, check_s, has_q):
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
            best_res = _true_residual(K, px, ps, pq, r_next, hold, x_prev, first)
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
                            if bs[i] > 0.0:
                                xc = max(xc, x_prev + step)
                            elif bs[i] < 0.0:
                                xc = min(xc, x_prev - step)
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
                    res = _true_residual(K, px, ps, pq, r_next, xc, x_prev, first)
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
                if chosen % 2 == 1 or not _consistent(x, bs[i], bq[i], x_prev, check_s, has_q):
                    flag |= 4  # a projection (or an inconsistent raw solution) was applied
    # commit the applied input to the history
    state[xrow * W + c0] = x
    state[srow * W + c0] = 0.0 if first else _sgn(x - x_prev)
    state[qrow * W + c0] = _sgn(x)
    n = nH
    state[n] = 0.0
    state[n + 1] = flag
    state[n + 2] += 1.0
    return x


_NO_OTHERS = np.zeros(0)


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
    return _law_step(params, state, r_next, y_meas, state[:0])


@njit(cache=True)
def _compensate_kernel(params, state, r_ahead, y, others, u, flags):  # pragma: no cover
    n_rows = int(params[_H_ROWS])
    W = int(params[_H_W])
    for k in range(r_ahead.shape[0]):
        u[k] = _law_step(params, state, r_ahead[k], y[k], others[k])
        flags[k] = int(state[n_rows * W + 1])


# --------------------------------------------------------------------------- compensator


class CompiledInverse(NamedTuple):
    """The compensator in a form compiled closed loops can call.

    Attributes
    ----------
    step : numba dispatcher
        :func:`inverse_step` — ``step(params, state, r_next, y_meas) -> u``; mutates ``state``.
    params : ndarray of float64
        Constant parameters (the lowered law and the actuator settings).
    state : ndarray of float64
        A copy of the compensator's current state (owned by the caller). The status flag of
        the last step is ``state[flag_index]``.
    flag_index : int
        Where the last status flag (:class:`InverseFlag` bits) sits in ``state``.
    """

    step: Any
    params: np.ndarray
    state: np.ndarray
    flag_index: int


class InverseCompensator:
    """Online and batch analytical inverse compensation (§III-C, §IV-B, eq. 16).

    At sample ``k`` the compensator receives the reference ``L`` samples ahead,
    ``r_{k+L} = y_ref,k+L`` (``L = law_.lead``, 1 for eq. 13), and returns the input ``u_k``
    that makes the model's output at ``k+L`` equal to it, given everything known at ``k``.

    Parameters
    ----------
    model : PolynomialNARX
        The identified model (a plant model; noise terms are ignored).
    input : int or str
        The input to compensate (``1`` or ``"x1"``); the others are supplied at every step.
    sign_mode : {"consistent", "previous"}
        ``"previous"``: the paper's ``s_k ≈ s_{k−1}`` (and ``σ_k ≈ σ_{k−1}`` for ``sign(x_k)``
        terms). ``"consistent"``: the law is solved on each branch ``s ∈ {+1, −1, 0}`` (× the
        same for σ) and a branch whose solution has the assumed signs is kept. Rules:
        several consistent branches → the one nearest the previous input (the smallest
        actuator move, which keeps the input continuous); none → among the branch solutions,
        their projections onto the sign-consistent side (``x_{k−1} ± min_step``, or
        ``x_{k−1}`` for ``s = 0``) and the held input, the one with the least one-step model
        residual ``|y_ref,k+L − ŷ_{k+L}|`` evaluated with its *true* signs, flagged
        ``INCONSISTENT`` (only ``CLIPPED`` when it is a sign-consistent branch solution that
        the limits clipped). The projection matters for held references: a model with
        ``sign(Δx)`` terms (eq. 13) leaves its loading branch when the input stops
        (``sign(0) = 0``), so it can hold a constant output only with an input that keeps
        creeping by ``min_step`` per sample.
    output_source : {"reference", "measured"}
        ``"reference"``: every output value in the law is the reference (the paper's
        anticipatory scheme). ``"measured"``: output values at samples ``≤ k`` are the
        measured ``y`` passed to :meth:`step` (future ones still come from the reference).
    u_min, u_max : float
        Actuator limits; the law's roots are searched inside them.
    rate_limit : float, optional
        Largest ``|u_k − u_{k−1}|`` per sample (input units per sample).
    u0 : float
        The input held before the first sample (its history). It must lie in the limits.
    min_gain : float
        Guard: when every coefficient of ``x_k`` (e.g. ``c·x2_k`` in Example 8) is below it in
        magnitude, the previous input is held and the sample is flagged ``GUARDED``.
    min_step : float
        Relative smallest input increment (× ``max(1, |u_{k−1}|)``) used by the projection
        described under ``sign_mode``.

    Attributes
    ----------
    law_ : InverseLaw
        The derived law (print it with ``law_.equation()``).
    flags_ : ndarray of uint8
        Per-sample :class:`InverseFlag` bits of the last :meth:`compensate` call.
    last_flag_ : InverseFlag
        Status of the last :meth:`step`.

    Notes
    -----
    Timing (that of :mod:`hystnarx.plants.base`): ``y_k`` is read, then ``u_k`` is applied.
    At the first step the input increment counts as 0 (the convention of free-run
    simulation and of :class:`~hystnarx.narx.model.NARXPlant`), so ``s_0 = 0`` in both modes.
    References before the first one given are held at it, as are the measured outputs
    before the first measurement and the other inputs before their first value.
    A real root nearest the previous input is chosen when the input enters with a power
    ≥ 2; with no real root in range the admissible input of least residual is applied and
    flagged ``CLIPPED``.
    """

    def __init__(
        self,
        model: PolynomialNARX,
        *,
        input: int | str = 1,
        sign_mode: str = "consistent",
        output_source: str = "reference",
        u_min: float = -math.inf,
        u_max: float = math.inf,
        rate_limit: float | None = None,
        u0: float = 0.0,
        min_gain: float = 1e-9,
        min_step: float = 1e-12,
    ) -> None:
        self.law_ = derive_inverse(model, input, sign_mode=sign_mode, output_source=output_source)
        self.model = self.law_.model
        self.input = self.law_.input
        self.sign_mode = sign_mode
        self.output_source = output_source
        self.u_min = _limit(u_min, "u_min")
        self.u_max = _limit(u_max, "u_max")
        if not self.u_min < self.u_max:
            raise InputError("u_max", f"must exceed u_min ({self.u_min:g}), got {self.u_max:g}")
        self.rate_limit = (
            None if rate_limit is None else check_scalar(rate_limit, "rate_limit", positive=True)
        )
        self.u0 = check_scalar(u0, "u0", low=self.u_min, high=self.u_max)
        self.min_gain = check_scalar(min_gain, "min_gain", nonnegative=True)
        self.min_step = check_scalar(min_step, "min_step", nonnegative=True)
        settings = {
            "u_min": self.u_min,
            "u_max": self.u_max,
            "min_gain": self.min_gain,
            "rate_limit": math.inf if self.rate_limit is None else self.rate_limit,
            "min_step": self.min_step,
        }
        self._params, self._rows, self._width = _lower(self.law_, settings)
        self._n_other = self.model.n_inputs - 1
        self.flags_ = np.zeros(0, dtype=np.uint8)
        self.last_flag_ = InverseFlag.OK
        self.reset()

    # ----------------------------------------------------------------- state
    @property
    def lead(self) -> int:
        """``L``: :meth:`step` at sample ``k`` takes the reference at ``k + L``."""
        return self.law_.lead

    def _fresh_state(self, reference_initial: ArrayLike, u0: float) -> np.ndarray:
        L = self.lead
        r = np.asarray(reference_initial, dtype=np.float64)
        if r.ndim == 0:
            r = np.full(L, float(r))
        r = as_signal(r, "reference_initial", min_length=L)
        if r.shape[0] != L:
            raise InputError(
                "reference_initial",
                f"needs the {L} reference value(s) y_ref,0 … y_ref,{L - 1}, got {r.shape[0]}",
            )
        m, rows, W = self.model.n_inputs, self._rows, self._width
        c0 = W - 1 - L
        H = np.zeros((rows, W))
        # column c holds sample c - c0 - 1 before the first step (time k = -1)
        times = np.arange(W) - c0 - 1
        if L > 0:
            H[0] = np.where(times <= 0, r[0], r[np.clip(times, 0, L - 1)])
        H[2 * m + 1, 1:] = np.sign(np.diff(H[0]))
        H[3 * m + 2] = np.sign(H[0])
        xrow = self.input
        H[xrow] = u0
        H[2 * m + 1 + xrow] = np.sign(u0)
        scratch = np.zeros(len(self.law_.terms) + self.law_.degree + 1 + 36)
        return np.concatenate([H.reshape(-1), [1.0, 0.0, 0.0], scratch])

    def reset(self, reference_initial: float | ArrayLike = 0.0, *, u0: float | None = None) -> None:
        """Return to the initial state before sample 0.

        Parameters
        ----------
        reference_initial : float or array_like
            The references known before the first step, ``y_ref,0 … y_ref,L−1`` (a scalar
            for all of them); earlier ones are held at ``y_ref,0``. Ignored when ``L = 0``
            (then the first reference given to :meth:`step` is held backwards). For exact
            tracking it should equal the plant's initial output.
        u0 : float, optional
            Input held before sample 0 (default: the constructor's ``u0``).
        """
        if u0 is not None:
            u0 = check_scalar(u0, "u0", low=self.u_min, high=self.u_max)
        self._state = self._fresh_state(reference_initial, self.u0 if u0 is None else u0)
        self.last_flag_ = InverseFlag.OK

    # ----------------------------------------------------------------- stepping
    def _others(self, other_inputs: ArrayLike | None, name: str = "other_inputs") -> np.ndarray:
        if self._n_other == 0:
            if other_inputs is not None and np.size(other_inputs) != 0:
                raise InputError(name, "the model has a single input; pass None")
            return _NO_OTHERS
        if other_inputs is None:
            raise InputError(
                name, f"the model has {self._n_other} other input(s); pass their values at k"
            )
        v = as_signal(other_inputs, name)
        if v.shape[0] != self._n_other:
            raise InputError(name, f"needs {self._n_other} value(s), got {v.shape[0]}")
        return v

    def step(
        self, r_next: float, *, y: float | None = None, other_inputs: ArrayLike | None = None
    ) -> float:
        """Compute the input ``u_k`` for sample ``k``.

        Parameters
        ----------
        r_next : float
            The reference ``L`` samples ahead, ``y_ref,k+L`` (output units).
        y : float, optional
            The measured output ``y_k``; required when ``output_source="measured"``.
        other_inputs : array_like, optional
            The other inputs at sample ``k`` (in input-number order, the solved one left out).

        Returns
        -------
        float
            ``u_k``. Its status is in :attr:`last_flag_`.
        """
        r = _finite(r_next, "r_next")
        if self.output_source == "measured":
            if y is None:
                raise InputError("y", "output_source='measured' needs the measured output y_k")
            ym = _finite(y, "y")
        else:
            ym = 0.0 if y is None else _finite(y, "y")
        if self._n_other == 0 and other_inputs is None:
            u = inverse_step(self._params, self._state, r, ym)
        else:
            u = _law_step(self._params, self._state, r, ym, self._others(other_inputs))
        self.last_flag_ = InverseFlag(int(self._state[self._rows * self._width + 1]))
        return float(u)

    def compensate(
        self,
        reference: ArrayLike,
        *,
        y: ArrayLike | None = None,
        other_inputs: ArrayLike | None = None,
    ) -> np.ndarray:
        """Inputs ``u`` for a whole reference, from the reset state (batch).

        Alignment: ``u[k]`` is applied at sample ``k`` and aims at ``y[k + L] = reference[k + L]``
        (``L = lead``); hence ``plant.simulate(u)`` tracks ``reference`` from sample ``L`` on
        (and from sample 0 when the plant starts at ``reference[0]``). The last ``L`` inputs
        aim at the reference held at its last value. The compensator is reset with
        ``reference_initial = reference[:L]`` and the result equals calling :meth:`step`
        with ``reference[k + L]`` for ``k = 0 … N−1``, bit for bit.

        Parameters
        ----------
        reference : array_like, shape (N,)
            ``y_ref,0 … y_ref,N−1`` (N ≥ L + 1, at least 2).
        y : array_like, shape (N,), optional
            Measured outputs ``y_0 … y_{N−1}`` (``output_source="measured"``, e.g. a replay).
        other_inputs : array_like, shape (N, m − 1), optional
            The other inputs at every sample.

        Returns
        -------
        ndarray, shape (N,)
            The inputs; per-sample status bits in :attr:`flags_`.
        """
        L = self.lead
        r = as_signal(reference, "reference", min_length=max(2, L + 1))
        n = r.shape[0]
        r_ahead = np.concatenate([r[L:], np.full(L, r[-1])])
        if self.output_source == "measured":
            if y is None:
                raise InputError("y", "output_source='measured' needs the measured output")
            ya = as_signal(y, "y")
            if ya.shape[0] != n:
                raise InputError("y", f"has {ya.shape[0]} samples but reference has {n}")
        else:
            ya = np.zeros(n)
        if self._n_other:
            if other_inputs is None:
                raise InputError("other_inputs", f"the model needs {self._n_other} other input(s)")
            oth = as_inputs(other_inputs, "other_inputs", n_samples=n)
            if oth.shape[1] != self._n_other:
                raise InputError(
                    "other_inputs", f"has {oth.shape[1]} column(s); needs {self._n_other}"
                )
        else:
            oth = np.zeros((n, 0))
        self.reset(r[:L])
        u = np.empty(n)
        flags = np.empty(n, dtype=np.uint8)
        _compensate_kernel(self._params, self._state, r_ahead, ya, oth, u, flags)
        self.flags_ = flags
        self.last_flag_ = InverseFlag(int(flags[-1]))
        return u

    def compiled(self) -> CompiledInverse:
        """The compiled step with its parameters and a copy of the current state.

        Only for single-input models (the step signature has no other inputs).
        """
        if self._n_other:
            raise InputError(
                "model",
                f"compiled() needs a single-input model; this one has "
                f"{self.model.n_inputs} inputs (use step(..., other_inputs=...))",
            )
        return CompiledInverse(
            inverse_step, self._params.copy(), self._state.copy(), self._rows * self._width + 1
        )

    def __repr__(self) -> str:
        return (
            f"InverseCompensator(input=x{self.input}, lead={self.lead}, "
            f"sign_mode={self.sign_mode!r}, output_source={self.output_source!r})"
        )


def _limit(v: Any, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise InputError(name, f"must be a number, got {type(v).__name__}")
    v = float(v)
    if math.isnan(v):
        raise InputError(name, "must not be NaN")
    return v


def _finite(v: Any, name: str) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise InputError(name, f"must be a number, got {type(v).__name__}") from None
    if not math.isfinite(f):
        raise InputError(name, f"must be finite, got {f}")
    return f
