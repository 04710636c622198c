"""Analytical inverse compensation derived from any identified polynomial NARX (§III-C).

The inverse (paper eq. 9, 12, 16; docs/inverse.md notes the printed typos it corrects) is
obtained from the model's terms alone, never from a hand-written formula:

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

This module derives and prints the law; :mod:`hystnarx.inverse.kernel` lowers it to the
lowered NARX form (:mod:`hystnarx.narx.lowered`) and evaluates it with one generic compiled
kernel for every model; :mod:`hystnarx.inverse.compensator` holds the stateful
:class:`~hystnarx.inverse.compensator.InverseCompensator`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import check_choice, check_scalar
from ..errors import InputError, NotInvertibleError
from ..limits import check_limit
from ..narx.model import PolynomialNARX
from ..narx.terms import Factor, Kind, Signal, Term, render_factor, render_power, sample_text

__all__ = ["OUTPUT_SOURCES", "SIGN_MODES", "InverseLaw", "LawTerm", "derive_inverse"]

SIGN_MODES = ("consistent", "previous")
OUTPUT_SOURCES = ("reference", "measured")


# ------------------------------------------------------------------------------ derivation


@dataclass(frozen=True)
class LawTerm:
    """One model term after the shift, split into its known and unknown parts.

    The term contributes ``coefficient · known · x_k^x_power · s_k^s_power · σ_k^sigma_power``
    to the shifted model, where ``known`` (a :class:`~hystnarx.narx.terms.Term` whose lags are the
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
        precision = int(check_scalar(precision, "precision", integer=True, low=0))
        check_limit(precision, "MAX_PRECISION", "precision", "the precision (digits)")
        latex = style == "latex"
        xname = rf"x_{{{self.input},k}}" if latex else f"x{self.input}[k]"
        ahead = sample_text(-self.lead)
        ref = r"y_{\mathrm{ref}," + ahead + "}" if latex else f"yref[{ahead}]"

        def monomial(t: LawTerm, with_x: bool) -> str:
            parts = [self._factor_text(f, latex) for f in t.known.factors]
            if t.s_power:
                parts.append(render_power("s_{k}" if latex else "s[k]", t.s_power, latex=latex))
            if t.sigma_power:
                sigma = r"\sigma_{k}" if latex else "q[k]"
                parts.append(render_power(sigma, t.sigma_power, latex=latex))
            if with_x and t.x_power:
                parts.append(render_power(xname, t.x_power, latex=latex))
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
        # future samples (lag < 0) are always the reference
        ref = f.signal.depends_on_output and (self.output_source == "reference" or f.lag < 0)
        return render_factor(f, latex=latex, reference=ref)

    def __str__(self) -> str:
        return self.equation()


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
    on_not_invertible: str = "warn",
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
    on_not_invertible : {"warn", "raise", "ignore"}
        When the law's zero dynamics are unstable (a model linear in the input whose input
        polynomial has a zero with ``|z| ≥ 1``, see :func:`~hystnarx.inverse.invertibility`):
        warn with :class:`~hystnarx.errors.NotInvertibleWarning`, raise
        :class:`NotInvertibleError`, or nothing. (The range-dependent checks need an input
        range: :func:`~hystnarx.inverse.invertibility`, or
        :class:`InverseCompensator` with finite limits.)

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
    law = InverseLaw(proc, number, lead, tuple(law_terms), degree, sign_mode, output_source)
    if on_not_invertible != "ignore":
        from .invertibility import check_invertible

        check_invertible(proc, input=number, x_range=None, action=on_not_invertible,
                         stacklevel=3)
    return law
