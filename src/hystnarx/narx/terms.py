"""The term algebra: the single description of a polynomial NARX model.

A model (paper eq. 3–4) is a sum of *terms*; a term is a product of *factors*; a factor is a
lagged *signal* raised to an integer power. Signals are the output ``y``, the inputs
``x1 … xm``, and signals derived from them at every sample:

============================  =======================  ==========================================
text                          kind                     meaning at sample ``k``
============================  =======================  ==========================================
``y[k-1]``                    ``Kind.OUTPUT``          output
``x1[k-1]``                   ``Kind.INPUT``           input ``i``
``sign(dx1[k-1])``            ``Kind.SIGN_DINPUT``     ``sign(x_i,k − x_i,k−1)``, the paper's φ(Δx)
``sign(dy[k-1])``             ``Kind.SIGN_DOUTPUT``    ``sign(y_k − y_k−1)`` (paper's x3 in eq. 13)
``sign(x1[k-1])``             ``Kind.SIGN_INPUT``      ``sign(x_i,k)`` (Example 8)
``sign(y[k-1])``              ``Kind.SIGN_OUTPUT``     ``sign(y_k)``
``e[k-1]``                    ``Kind.NOISE``           one-step residual (noise model, ELS)
``bw(y[k-1];g,h)``            ``Kind.OUTPUT_OPERATOR`` Bouc–Wen operator of the output (below)
============================  =======================  ==========================================

The operator signal ``w = bw(y; g, h)`` is the rate-independent Bouc–Wen (ν = 1) hysteresis
operator of the output, a hidden state with memory (Bouc 1967; Wen 1976; the benchmark's law
``ż = αẏ − β(γ|ẏ|z + δẏ|z|)`` written per unit α, ``w = z/α``, with ``g = βγ``, ``h = βδ`` in
1/output unit):

.. math::

    \\frac{dw}{dy} = 1 - \\bigl(g\\,\\mathrm{sign}(\\dot y) + h\\,\\mathrm{sign}(w)\\bigr)\\,w,
    \\qquad w_0 = 0,

integrated exactly along the straight line from ``y_{k-1}`` to ``y_k`` at every sample (see
:func:`hystnarx.narx.lowered.bouc_wen_step`). It is recomputed from the simulated output in
free run, like the sign signals of the output.

Sign signals take the values −1, 0, +1 (``sign(0) = 0``; the first sample of an increment
signal is 0). Their powers are restricted to 1 in generated candidate sets (``sign**2`` is
0 or 1 and ``sign**3 == sign``). Output-derived signals are recomputed from the simulated
output in free-run simulation.

Terms print and parse in a readable text form, e.g. ``y[k-1]*sign(dx1[k-1])`` or
``x1[k-2]^2``; the constant term prints as ``1``. :func:`Term.latex` gives a LaTeX form.

Term clusters (Def. 5) group terms that differ only by their lags: the cluster of
``y[k-1]*x1[k-2]`` is ``y*x1``, written Ω_{y x1} in the paper.
"""

from __future__ import annotations

import enum
import itertools
import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import total_ordering

from ..errors import InputError, TermSyntaxError
from ..limits import check_limit


class Kind(enum.IntEnum):
    """The kinds of signal a factor can refer to (the order is the canonical print order)."""

    OUTPUT = 0
    INPUT = 1
    SIGN_DINPUT = 2
    SIGN_DOUTPUT = 3
    SIGN_INPUT = 4
    SIGN_OUTPUT = 5
    NOISE = 6
    OUTPUT_OPERATOR = 7


_SIGN_KINDS = frozenset({Kind.SIGN_DINPUT, Kind.SIGN_DOUTPUT, Kind.SIGN_INPUT, Kind.SIGN_OUTPUT})
_OUTPUT_DERIVED = frozenset(
    {Kind.OUTPUT, Kind.SIGN_DOUTPUT, Kind.SIGN_OUTPUT, Kind.OUTPUT_OPERATOR}
)
_INPUT_KINDS = frozenset({Kind.INPUT, Kind.SIGN_DINPUT, Kind.SIGN_INPUT})


@total_ordering
@dataclass(frozen=True)
class Signal:
    """A signal a factor can refer to.

    Parameters
    ----------
    kind : Kind
        What the signal is.
    index : int
        Input number (1-based) for input kinds; 0 otherwise.
    shape : tuple of float
        ``(g, h)`` of an ``OUTPUT_OPERATOR`` (1/output unit); empty otherwise.
    """

    kind: Kind
    index: int = 0
    shape: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.kind == Kind.OUTPUT_OPERATOR:
            _check_shape(self.shape)
        elif self.shape:
            raise InputError("shape", f"{self.kind.name} takes no shape parameters")
        if self.kind in _INPUT_KINDS:
            if self.index < 1:
                raise InputError("index", f"input signals are numbered from 1, got {self.index}")
            check_limit(self.index, "MAX_INPUTS", "index", "the input number")
        elif self.index != 0:
            raise InputError("index", f"{self.kind.name} takes no input index")

    @property
    def is_sign(self) -> bool:
        """True for the ±1/0-valued sign signals."""
        return self.kind in _SIGN_KINDS

    @property
    def depends_on_output(self) -> bool:
        """True when the signal is computed from the output (``y``, ``sign(dy)``, ``sign(y)``)."""
        return self.kind in _OUTPUT_DERIVED

    @property
    def input_index(self) -> int | None:
        """The input number for input-derived signals, else ``None``."""
        return self.index if self.kind in _INPUT_KINDS else None

    @property
    def name(self) -> str:
        """Cluster-style name without lag: ``y``, ``x1``, ``sign(dx1)``, ``sign(dy)``, …"""
        return _signal_text(self, None)

    def at(self, lag: int, power: int = 1) -> Factor:
        """A factor of this signal at ``lag``."""
        return Factor(self, lag, power)

    @property
    def is_operator(self) -> bool:
        """True for a hysteresis operator with an internal state (``bw(y; g, h)``)."""
        return self.kind == Kind.OUTPUT_OPERATOR

    def _key(self) -> tuple:
        return (int(self.kind), self.index, self.shape)

    def __lt__(self, other: Signal) -> bool:
        return self._key() < other._key()

    def __str__(self) -> str:
        return self.name


def _check_shape(shape: tuple[float, ...]) -> None:
    if len(shape) != 2 or not all(isinstance(v, float) and math.isfinite(v) for v in shape):
        raise InputError("shape", f"must be two finite floats (g, h), got {shape!r}")


OUTPUT = Signal(Kind.OUTPUT)
SIGN_DOUTPUT = Signal(Kind.SIGN_DOUTPUT)
SIGN_OUTPUT = Signal(Kind.SIGN_OUTPUT)
NOISE = Signal(Kind.NOISE)


def input_signal(i: int) -> Signal:
    """The input ``x_i`` (1-based)."""
    return Signal(Kind.INPUT, i)


def sign_dinput(i: int) -> Signal:
    """``sign(x_i,k − x_i,k−1)``, the paper's φ(Δx)."""
    return Signal(Kind.SIGN_DINPUT, i)


def sign_input(i: int) -> Signal:
    """``sign(x_i,k)``."""
    return Signal(Kind.SIGN_INPUT, i)


def bouc_wen_output(g: float, h: float) -> Signal:
    """The Bouc–Wen operator of the output, ``bw(y; g, h)`` (module docstring).

    Parameters
    ----------
    g, h : float
        Shape parameters ``βγ`` and ``βδ`` (1/output unit). The loading branch
        (``w`` growing with ``y``) saturates at ``w = 1/(g + h)`` when ``g + h > 0``.
    """
    try:
        shape = (float(g), float(h))
    except (TypeError, ValueError):
        raise InputError("shape", f"g and h must be numbers, got {g!r}, {h!r}") from None
    return Signal(Kind.OUTPUT_OPERATOR, 0, shape)


def _var_text(s: Signal, reference: bool = False) -> str:
    y = "yref" if reference else "y"
    if s.kind in (Kind.OUTPUT, Kind.SIGN_OUTPUT, Kind.OUTPUT_OPERATOR):
        return y
    if s.kind == Kind.SIGN_DOUTPUT:
        return f"d{y}"
    if s.kind == Kind.NOISE:
        return "e"
    if s.kind == Kind.SIGN_DINPUT:
        return f"dx{s.index}"
    return f"x{s.index}"


def sample_text(lag: int) -> str:
    """The sample ``lag`` steps back as text: ``k``, ``k-1``, or ``k+1`` for ``lag = -1``."""
    return "k" if lag == 0 else (f"k+{-lag}" if lag < 0 else f"k-{lag}")


def _signal_text(s: Signal, lag: int | None, reference: bool = False) -> str:
    var = _var_text(s, reference)
    if lag is not None:
        var = f"{var}[{sample_text(lag)}]"
    if s.is_operator:
        return f"bw({var};{s.shape[0]!r},{s.shape[1]!r})"
    return f"sign({var})" if s.is_sign else var


def _signal_latex(s: Signal, lag: int, reference: bool = False) -> str:
    sub = sample_text(lag)
    y = r"y_{\mathrm{ref}," + sub + "}" if reference else f"y_{{{sub}}}"
    if s.kind == Kind.OUTPUT:
        return y
    if s.kind == Kind.NOISE:
        return f"e_{{{sub}}}"
    if s.kind == Kind.INPUT:
        return f"x_{{{s.index},{sub}}}"
    if s.kind == Kind.SIGN_INPUT:
        return rf"\operatorname{{sign}}(x_{{{s.index},{sub}}})"
    if s.kind == Kind.SIGN_OUTPUT:
        return rf"\operatorname{{sign}}({y})"
    if s.kind == Kind.SIGN_DINPUT:
        return rf"\operatorname{{sign}}(\Delta x_{{{s.index},{sub}}})"
    if s.is_operator:
        return rf"\operatorname{{bw}}_{{{s.shape[0]:g},{s.shape[1]:g}}}({y})"
    return rf"\operatorname{{sign}}(\Delta {y})"


def render_power(text: str, power: int, *, latex: bool = False) -> str:
    """``text`` raised to ``power`` (``x^2`` or ``x^{2}``; unchanged for power 1)."""
    if power == 1:
        return text
    return f"{text}^{{{power}}}" if latex else f"{text}^{power}"


def render_factor(factor: Factor, *, latex: bool = False, reference: bool = False) -> str:
    """Text or LaTeX of ``factor``; ``reference=True`` writes the output as the reference.

    Lags may be negative (samples ahead: ``y[k+1]``), as in the inverse law (eq. 16), where
    output values are references ``yref`` (``y_{ref,k+1}``).
    """
    if latex:
        return render_power(_signal_latex(factor.signal, factor.lag, reference), factor.power,
                            latex=True)
    return render_power(_signal_text(factor.signal, factor.lag, reference), factor.power)


@total_ordering
@dataclass(frozen=True)
class Factor:
    """A lagged signal raised to a power: ``signal[k-lag]**power``."""

    signal: Signal
    lag: int
    power: int = 1

    def __post_init__(self) -> None:
        if self.lag < 0:
            raise InputError("lag", f"must be ≥ 0, got {self.lag}")
        if self.power < 1:
            raise InputError("power", f"must be ≥ 1, got {self.power}")
        check_limit(self.lag, "MAX_LAG", "lag", "the lag")
        check_limit(self.power, "MAX_POWER", "power", "the power")
        if self.lag == 0 and self.signal.depends_on_output:
            raise InputError(
                "lag", f"{self.signal.name} at lag 0 would make the model implicit (use lag ≥ 1)"
            )
        if self.lag == 0 and self.signal.kind == Kind.NOISE:
            raise InputError("lag", "noise terms need lag ≥ 1")

    def __str__(self) -> str:
        return render_factor(self)

    def latex(self) -> str:
        """LaTeX form of the factor."""
        return render_factor(self, latex=True)

    def _key(self) -> tuple:
        return (self.signal._key(), self.lag, self.power)

    def __lt__(self, other: Factor) -> bool:
        return self._key() < other._key()


@total_ordering
@dataclass(frozen=True)
class Term:
    """A product of factors (a monomial regressor). The empty product is the constant term.

    Factors are kept canonical: sorted, with repeated ``(signal, lag)`` pairs merged into a
    single factor with the summed power. Build terms with :func:`Term.of` or
    :func:`parse_term`.
    """

    factors: tuple[Factor, ...] = ()

    @classmethod
    def of(cls, factors: Iterable[Factor]) -> Term:
        """Canonical term from any iterable of factors (merges repeated signal-lag pairs)."""
        powers: dict[tuple[Signal, int], int] = {}
        for f in factors:
            powers[(f.signal, f.lag)] = powers.get((f.signal, f.lag), 0) + f.power
        merged = sorted(Factor(s, lag, p) for (s, lag), p in powers.items())
        return cls(tuple(merged))

    @classmethod
    def parse(cls, text: str) -> Term:
        """Parse the text form; see :func:`parse_term`."""
        return parse_term(text)

    @property
    def is_constant(self) -> bool:
        """True for the constant term."""
        return not self.factors

    @property
    def degree(self) -> int:
        """Total polynomial degree (sum of powers)."""
        return sum(f.power for f in self.factors)

    @property
    def max_lag(self) -> int:
        """Largest lag among the factors (0 for the constant)."""
        return max((f.lag for f in self.factors), default=0)

    @property
    def signals(self) -> tuple[Signal, ...]:
        """The distinct signals the term reads, sorted."""
        return tuple(sorted({f.signal for f in self.factors}))

    @property
    def cluster(self) -> Cluster:
        """The term cluster (Def. 5): the term with lags forgotten."""
        powers: dict[Signal, int] = {}
        for f in self.factors:
            powers[f.signal] = powers.get(f.signal, 0) + f.power
        return Cluster(tuple(sorted(powers.items())))

    @property
    def n_inputs_needed(self) -> int:
        """The highest input number the term reads (0 if none)."""
        return max((f.signal.input_index or 0 for f in self.factors), default=0)

    def contains(self, signal: Signal, lag: int | None = None) -> bool:
        """Whether the term has a factor of ``signal`` (at ``lag`` when given)."""
        return any(f.signal == signal and (lag is None or f.lag == lag) for f in self.factors)

    def power_of(self, signal: Signal, lag: int) -> int:
        """Power of ``signal[k-lag]`` in the term (0 if absent)."""
        return sum(f.power for f in self.factors if f.signal == signal and f.lag == lag)

    def without(self, signal: Signal, lag: int) -> Term:
        """The term with every factor ``signal[k-lag]`` removed."""
        return Term(tuple(f for f in self.factors if not (f.signal == signal and f.lag == lag)))

    def shifted(self, steps: int) -> Term:
        """The term with every lag reduced by ``steps`` (``steps`` may make lags 0)."""
        return Term(tuple(_shift_factor(f, steps) for f in self.factors))

    def __str__(self) -> str:
        return "*".join(str(f) for f in self.factors) if self.factors else "1"

    def latex(self) -> str:
        """LaTeX form (factors joined by thin spaces; the constant is ``1``)."""
        return r"\,".join(f.latex() for f in self.factors) if self.factors else "1"

    def _key(self) -> tuple:
        return (self.degree, tuple(f._key() for f in self.factors))

    def __lt__(self, other: Term) -> bool:
        return self._key() < other._key()


def _shift_factor(f: Factor, steps: int) -> Factor:
    # A shifted factor may leave the admissible lag range on purpose (the inverse shifts the
    # model one step ahead), so it is built without the lag checks.
    obj = object.__new__(Factor)
    object.__setattr__(obj, "signal", f.signal)
    object.__setattr__(obj, "lag", f.lag - steps)
    object.__setattr__(obj, "power", f.power)
    return obj


@total_ordering
@dataclass(frozen=True)
class Cluster:
    """A term cluster Ω (Def. 5): signals with total powers, lags forgotten.

    ``Cluster(())`` is the constant cluster. Printed like ``y*sign(dy)`` or ``x1^2``.
    """

    powers: tuple[tuple[Signal, int], ...] = ()

    @classmethod
    def parse(cls, text: str) -> Cluster:
        """Parse ``"y*sign(dx1)*sign(dy)"``, ``"x1^2"``, ``"1"`` (lags, if written, are ignored)."""
        return parse_cluster(text)

    @property
    def degree(self) -> int:
        """Total degree of the cluster."""
        return sum(p for _, p in self.powers)

    def __str__(self) -> str:
        if not self.powers:
            return "1"
        return "*".join(s.name if p == 1 else f"{s.name}^{p}" for s, p in self.powers)

    def latex(self) -> str:
        """LaTeX name of the cluster coefficient, e.g. ``\\Sigma_{y\\,x_1}``."""
        parts = []
        for s, p in self.powers:
            base = _signal_latex(s, 0).replace("_{k}", "").replace(",k}", "}")
            parts.append(base if p == 1 else f"{base}^{{{p}}}")
        return r"\Sigma_{" + (r"\,".join(parts) if parts else "0") + "}"

    def _key(self) -> tuple:
        return (self.degree, tuple((s._key(), p) for s, p in self.powers))

    def __lt__(self, other: Cluster) -> bool:
        return self._key() < other._key()


# ----------------------------------------------------------------------------- parsing

_FACTOR_RE = re.compile(
    r"""^(?:
        bw\((?P<bvar>y)(?:\[(?P<blag>[^\];]*)\])?;(?P<bg>[^,;()]+),(?P<bh>[^,;()]+)\)
      | sign\((?P<svar>d?[a-zA-Z_][a-zA-Z_0-9]*)(?:\[(?P<slag>[^\]]*)\])?\)
      | (?P<var>[a-zA-Z_][a-zA-Z_0-9]*)(?:\[(?P<lag>[^\]]*)\])?
    )(?:\^(?P<pow>\d+))?$""",
    re.VERBOSE,
)
_LAG_RE = re.compile(r"^k(?:-(\d+))?$")
_KNOWN = "y, x1, x2, …, e, sign(dx1), sign(dy), sign(x1), sign(y), bw(y;g,h)"


def _parse_lag(raw: str | None, text: str, *, required: bool) -> int | None:
    if raw is None:
        if required:
            raise TermSyntaxError("term", f"{text!r}: missing lag, write e.g. y[k-1]")
        return None
    m = _LAG_RE.match(raw.replace(" ", ""))
    if not m:
        raise TermSyntaxError("term", f"{text!r}: lag {raw!r} must look like k, k-1, k-2, …")
    return int(m.group(1) or 0)


def _parse_signal(var: str, is_sign: bool, text: str) -> Signal:
    if is_sign:
        if var == "dy":
            return SIGN_DOUTPUT
        if var == "y":
            return SIGN_OUTPUT
        m = re.fullmatch(r"(d?)x(\d+)", var)
        if m and int(m.group(2)) >= 1:
            return sign_dinput(int(m.group(2))) if m.group(1) else sign_input(int(m.group(2)))
    else:
        if var == "y":
            return OUTPUT
        if var == "e":
            return NOISE
        m = re.fullmatch(r"x(\d+)", var)
        if m and int(m.group(1)) >= 1:
            return input_signal(int(m.group(1)))
    shown = f"sign({var})" if is_sign else var
    raise TermSyntaxError("term", f"{text!r}: unknown variable {shown!r} (known: {_KNOWN})")


def _split_factors(text: str) -> list[str]:
    cleaned = re.sub(r"\s+", "", text).replace("**", "^")
    if not cleaned:
        raise TermSyntaxError("term", "empty term")
    parts = cleaned.split("*")
    if any(p == "" for p in parts):
        raise TermSyntaxError("term", f"{text!r}: stray '*'")
    return parts


def _parse_factor(part: str, text: str, *, lag_required: bool) -> tuple[Signal, int | None, int]:
    m = _FACTOR_RE.match(part)
    if not m:
        raise TermSyntaxError("term", f"{text!r}: cannot read factor {part!r}")
    power = int(m.group("pow") or 1)
    if power < 1:
        raise TermSyntaxError("term", f"{text!r}: power must be ≥ 1 in {part!r}")
    if m.group("bvar") is not None:
        try:
            signal = bouc_wen_output(float(m.group("bg")), float(m.group("bh")))
        except (ValueError, InputError):
            raise TermSyntaxError(
                "term", f"{text!r}: bw(y[k-j];g,h) needs two finite numbers in {part!r}"
            ) from None
        lag = _parse_lag(m.group("blag"), text, required=lag_required)
    elif m.group("svar") is not None:
        signal = _parse_signal(m.group("svar"), True, text)
        lag = _parse_lag(m.group("slag"), text, required=lag_required)
    else:
        signal = _parse_signal(m.group("var"), False, text)
        lag = _parse_lag(m.group("lag"), text, required=lag_required)
    return signal, lag, power


def parse_term(text: str) -> Term:
    """Parse a term from its text form.

    Examples: ``"1"`` (constant), ``"y[k-1]"``, ``"x1[k-2]^2"``, ``"y[k-1]*sign(dx1[k-1])"``,
    ``"y[k-1]*sign(dx1[k-1])*sign(dy[k-1])"``. ``**`` may be used for powers.

    Raises
    ------
    TermSyntaxError
        On malformed text or an unknown variable.
    """
    if not isinstance(text, str):
        raise TermSyntaxError("term", f"must be a string, got {type(text).__name__}")
    if text.strip() in ("1", "const", "constant"):
        return Term()
    factors = []
    for part in _split_factors(text):
        signal, lag, power = _parse_factor(part, text, lag_required=True)
        try:
            factors.append(Factor(signal, lag, power))
        except InputError as exc:
            raise TermSyntaxError("term", f"{text!r}: {exc.problem}") from None
    return Term.of(factors)


def parse_cluster(text: str) -> Cluster:
    """Parse a cluster name such as ``"y*sign(dy)"`` (lags optional and ignored)."""
    if not isinstance(text, str):
        raise TermSyntaxError("cluster", f"must be a string, got {type(text).__name__}")
    if text.strip() in ("1", "const", "constant"):
        return Cluster()
    powers: dict[Signal, int] = {}
    for part in _split_factors(text):
        signal, _, power = _parse_factor(part, text, lag_required=False)
        powers[signal] = powers.get(signal, 0) + power
    return Cluster(tuple(sorted(powers.items())))


def as_terms(terms: Iterable[Term | str]) -> list[Term]:
    """Terms from a mix of :class:`Term` objects and strings; duplicates are an error."""
    out = [t if isinstance(t, Term) else parse_term(t) for t in terms]
    seen: set[Term] = set()
    for t in out:
        if t in seen:
            raise InputError("terms", f"term {t} appears twice")
        seen.add(t)
    return out


# ------------------------------------------------------------------------ candidates


def base_signals(
    n_inputs: int = 1,
    *,
    output: bool = True,
    inputs: bool = True,
    sign_dinput: bool = False,
    sign_doutput: bool = False,
    sign_input: bool = False,
    sign_output: bool = False,
) -> list[Signal]:
    """The signals a candidate set is built from."""
    sig: list[Signal] = []
    if output:
        sig.append(OUTPUT)
    idx = range(1, n_inputs + 1)
    if inputs:
        sig += [input_signal(i) for i in idx]
    if sign_dinput:
        sig += [Signal(Kind.SIGN_DINPUT, i) for i in idx]
    if sign_doutput:
        sig.append(SIGN_DOUTPUT)
    if sign_input:
        sig += [Signal(Kind.SIGN_INPUT, i) for i in idx]
    if sign_output:
        sig.append(SIGN_OUTPUT)
    return sig


def _lags_for(signal: Signal, y_lags: Sequence[int], x_lags: Sequence[int]) -> Sequence[int]:
    return y_lags if signal.depends_on_output else x_lags


def _as_lags(lags: int | Sequence[int], name: str, *, min_lag: int) -> list[int]:
    if isinstance(lags, int) and not isinstance(lags, bool):
        check_limit(lags, "MAX_LAG", name, "the largest lag")
    vals = (
        list(range(min_lag if min_lag > 0 else 1, lags + 1))
        if isinstance(lags, int)
        else list(lags)
    )
    if isinstance(lags, int) and lags < 1:
        raise InputError(name, f"must be ≥ 1, got {lags}")
    for v in vals:
        if not isinstance(v, (int,)) or v < min_lag:
            raise InputError(name, f"lags must be integers ≥ {min_lag}, got {v!r}")
    return sorted(set(vals))


def candidate_terms(
    n_inputs: int = 1,
    *,
    degree: int = 2,
    y_lags: int | Sequence[int] = 1,
    x_lags: int | Sequence[int] = 1,
    signals: Sequence[Signal] | None = None,
    constant: bool = True,
    max_sign_factors: int | None = None,
) -> list[Term]:
    """All monomials up to ``degree`` in the lagged ``signals``.

    Parameters
    ----------
    n_inputs : int
        Number of inputs ``x1 … xm``.
    degree : int
        Maximum total degree ℓ (eq. 4).
    y_lags, x_lags : int or sequence of int
        Lags of output-derived and input-derived signals: an integer ``n`` means ``1 … n``;
        a sequence lists them explicitly (input lags may include 0).
    signals : sequence of Signal, optional
        The base signals; default ``y`` and every input (a plain polynomial NARX).
        Use :func:`base_signals` to add sign signals.
    constant : bool
        Include the constant term.
    max_sign_factors : int, optional
        Cap on the number of sign factors per term.

    Returns
    -------
    list of Term
        Sorted by degree, then canonically. Sign signals appear with power 1 only.
    """
    if isinstance(degree, bool) or not isinstance(degree, int) or degree < 1:
        raise InputError("degree", f"must be an integer ≥ 1, got {degree!r}")
    if isinstance(n_inputs, bool) or not isinstance(n_inputs, int) or n_inputs < 0:
        raise InputError("n_inputs", f"must be an integer ≥ 0, got {n_inputs!r}")
    check_limit(degree, "MAX_DEGREE", "degree", "the degree")
    check_limit(n_inputs, "MAX_INPUTS", "n_inputs", "the number of inputs")
    ylags = _as_lags(y_lags, "y_lags", min_lag=1)
    xlags = _as_lags(x_lags, "x_lags", min_lag=0)
    sigs = list(signals) if signals is not None else base_signals(n_inputs)
    for s in sigs:
        if (s.input_index or 0) > n_inputs:
            raise InputError(
                "signals", f"{s.name} needs input x{s.input_index}; n_inputs={n_inputs}"
            )
    atoms = [Factor(s, lag) for s in sigs for lag in _lags_for(s, ylags, xlags)]
    n_sign = sum(f.signal.is_sign for f in atoms)
    count = candidate_count(len(atoms) - n_sign, n_sign, degree, constant=constant,
                            max_sign_factors=max_sign_factors)
    check_limit(count, "MAX_CANDIDATES", "degree",
                f"the number of candidate terms (degree {degree}, {len(atoms)} lagged "
                "signals)")
    terms: set[Term] = {Term()} if constant else set()
    for d in range(1, degree + 1):
        for combo in itertools.combinations_with_replacement(atoms, d):
            if _has_sign_power(combo):
                continue
            if max_sign_factors is not None and sum(f.signal.is_sign for f in combo) > (
                max_sign_factors
            ):
                continue
            terms.add(Term.of(combo))
    return sorted(terms)


def candidate_count(
    n_plain: int, n_sign: int, degree: int, *, constant: bool = True,
    max_sign_factors: int | None = None,
) -> int:
    """Number of candidates :func:`candidate_terms` generates, without generating them.

    Monomials of degree 1 … ``degree`` in ``n_plain`` lagged signals (any power) and
    ``n_sign`` lagged sign signals (power 1 each, at most ``max_sign_factors`` of them).
    """
    cap = degree if max_sign_factors is None else min(degree, max_sign_factors)
    total = 1 if constant else 0
    for d in range(1, degree + 1):
        for j in range(0, min(d, cap, n_sign) + 1):
            rest = d - j
            plain = math.comb(n_plain + rest - 1, rest) if n_plain else int(rest == 0)
            total += math.comb(n_sign, j) * plain
    return total


def _has_sign_power(combo: Sequence[Factor]) -> bool:
    seen = set()
    for f in combo:
        if f.signal.is_sign:
            if (f.signal, f.lag) in seen:
                return True
            seen.add((f.signal, f.lag))
    return False


def terms_from_clusters(
    clusters: Iterable[Cluster | str],
    *,
    y_lags: int | Sequence[int] = 1,
    x_lags: int | Sequence[int] = 1,
) -> list[Term]:
    """Every term belonging to the given clusters, with the given lags.

    With unit lags (the paper's choice, §III-B) each cluster gives exactly one term of each
    factor pattern; e.g. the clusters of eq. 13 with ``y_lags=1, x_lags=1`` give eq. 13's six
    terms.
    """
    ylags = _as_lags(y_lags, "y_lags", min_lag=1)
    xlags = _as_lags(x_lags, "x_lags", min_lag=0)
    out: set[Term] = set()
    for c in clusters:
        cl = c if isinstance(c, Cluster) else parse_cluster(c)
        if not cl.powers:
            out.add(Term())
            continue
        choices = []
        for s, p in cl.powers:
            lags = _lags_for(s, ylags, xlags)
            choices.append(list(itertools.combinations_with_replacement(lags, p)))
        for pick in itertools.product(*choices):
            factors = [Factor(s, lag) for (s, _), lags in zip(cl.powers, pick) for lag in lags]
            if _has_sign_power(factors):
                continue
            out.add(Term.of(factors))
    return sorted(out)


def max_lag_of(terms: Iterable[Term]) -> int:
    """Largest lag over a set of terms."""
    return max((t.max_lag for t in terms), default=0)
