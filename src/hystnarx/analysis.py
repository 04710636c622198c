"""Steady-state analysis of polynomial NARX models: clusters, equilibria, bounding structure.

This module reads a :class:`~hystnarx.narx.model.PolynomialNARX` and derives everything from its
terms (paper §II-B and §IV-A):

* cluster coefficients Σ (Def. 5, eq. 5): :func:`cluster_coefficients`, :func:`cluster_table`;
* the steady-state polynomial in ȳ (eq. 5, 14) and its real roots with their local
  stability: :func:`equilibrium_polynomial`, :func:`equilibria`;
* the paper's stability interval of a free variable (eq. 15): :func:`stability_interval`;
* the bounding structure H (Def. 6): :func:`bounding_structure`;
* the sufficient condition of Lemma 7 with a numerical confirmation (loop area of a slow
  loading–unloading simulation): :func:`hysteresis_check`.

Steady-state substitution
-------------------------
In steady state every lag of a signal takes the same value (eq. 5):

=====================  ============================================================
signal                 steady-state value
=====================  ============================================================
``y[k-τ]``             ȳ (the unknown)
``x_i[k-τ]``           x̄_i
``sign(dx_i[k-τ])``    φ_i, the regime of input i: +1 loading, −1 unloading, 0 held
``sign(dy[k-τ])``      chosen by ``output_direction`` (see below) or the free variable
``sign(x_i[k-τ])``     sign(x̄_i)
``sign(y[k-τ])``       sign(ȳ): solved for each sign s ∈ {+1, −1, 0}, roots kept only when
                       sign(root) = s
``e[k-τ]``             0 (noise terms drop out)
=====================  ============================================================

``output_direction`` fixes sign(Δy) in steady state: ``"follow"`` (default) sets it to the
regime φ of the analysed input — in a quasi-static loading the output moves with the input,
which is what a model with a positive static gain does; ``"opposite"`` sets it to −φ (a
model whose output falls when the input rises); a number sets it to that value (the paper's
eq. 14 keeps it as the free variable x̄3).

Linearisation
-------------
Local stability uses the derivatives a_i = ∂F/∂y_{k−i} at the equilibrium, where F is the
right-hand side of the model. The sign signals ``sign(dy)`` and ``sign(y)`` are piecewise
constant in y, so they are held at their steady-state values when differentiating (their
derivative is zero except on the switching surface). For n_y = 1 the equilibrium is locally
stable when |a_1| < 1; for n_y > 1 when every root of the characteristic polynomial
z^n − Σ_i a_i z^{n−i} lies strictly inside the unit circle.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import brentq

from ._validation import as_signal, check_scalar
from .errors import InputError
from .limits import (
    MAX_RANGE_MAGNITUDE,
    check_limit,
)
from .narx.terms import SIGN_DOUTPUT, Cluster, Kind, Signal, Term

if TYPE_CHECKING:  # pragma: no cover
    from .narx.model import PolynomialNARX

__all__ = [
    "BoundingStructure",
    "Equilibrium",
    "HysteresisVerdict",
    "StabilityInterval",
    "bounding_structure",
    "check_analysable",
    "cluster_coefficients",
    "cluster_table",
    "equilibria",
    "equilibrium_polynomial",
    "hysteresis_check",
    "stability_interval",
]

_REGIME_NAME = {1: "loading", -1: "unloading", 0: "held"}
_TRIM_RTOL = 1e-12  # relative size below which a polynomial coefficient counts as zero
_IMAG_TOL = 1e-7  # relative imaginary part below which a root counts as real


# =============================================================================== clusters


def cluster_coefficients(model: PolynomialNARX) -> dict[Cluster, float]:
    """Cluster coefficients Σ_Ω (Def. 5, eq. 5): the sum of the coefficients in each cluster.

    Parameters
    ----------
    model : PolynomialNARX
        The model.

    Returns
    -------
    dict of Cluster to float
        Sorted by cluster (degree first). For eq. 13 (unit lags) each cluster has one term,
        so Σ_y = 0.3790, Σ_{x1} = 0.2721, … as printed after eq. 14.
    """
    out: dict[Cluster, float] = {}
    for t, c in zip(model.terms, model.coefficients):
        out[t.cluster] = out.get(t.cluster, 0.0) + float(c)
    return dict(sorted(out.items()))


def cluster_table(model: PolynomialNARX, *, precision: int = 4, latex: bool = False) -> str:
    """A printable table of the cluster coefficients (Def. 5).

    Columns: cluster, name ``Σ_…`` (compact text such as ``Σ_{y sign(dy)}``, or the LaTeX form
    ``\\Sigma_{y\\,\\operatorname{sign}(\\Delta y)}`` with ``latex=True``), coefficient,
    member terms.
    """
    _check_model(model)
    precision = int(check_scalar(precision, "precision", integer=True, low=0))
    check_limit(precision, "MAX_PRECISION", "precision", "the precision (digits)")
    members: dict[Cluster, list[Term]] = {}
    for t in model.terms:
        members.setdefault(t.cluster, []).append(t)
    coefs = cluster_coefficients(model)
    rows = [
        (
            str(cl),
            cl.latex() if latex else _sigma_text(cl),
            f"{val:.{precision}f}",
            ", ".join(str(t) for t in members[cl]),
        )
        for cl, val in coefs.items()
    ]
    head = ("cluster", "name", "coefficient", "terms")
    widths = [max(len(head[j]), *(len(r[j]) for r in rows)) for j in range(3)]
    fmt = f"{{:<{widths[0]}}}  {{:<{widths[1]}}}  {{:>{widths[2]}}}  {{}}"
    body = [fmt.format(*r) for r in rows]
    rule = "-" * max(len(line) for line in [fmt.format(*head), *body])
    return "\n".join([fmt.format(*head), rule, *body])


def _sigma_text(cl: Cluster) -> str:
    body = str(cl).replace("*", " ")
    return f"Σ_{body}" if len(cl.powers) <= 1 and "^" not in body else f"Σ_{{{body}}}"


# ======================================================================= steady-state core


@dataclass(frozen=True)
class _SteadyTerm:
    coef: float
    y_powers: tuple[int, ...]  # power of y[k-i] for i = 1 … n_y
    sign_y_power: int
    others: tuple[tuple[Signal, int], ...]  # every other signal with its total power

    @property
    def y_degree(self) -> int:
        return sum(self.y_powers)


@dataclass(frozen=True)
class _Compiled:
    terms: tuple[_SteadyTerm, ...]
    n_y: int
    n_inputs: int
    has_sign_y: bool
    signals: frozenset[Signal]


def _compile(model: PolynomialNARX) -> _Compiled:
    n_y = max(
        (f.lag for t in model.terms for f in t.factors if f.signal.kind == Kind.OUTPUT), default=0
    )
    out = []
    signals: set[Signal] = set()
    for t, c in zip(model.terms, model.coefficients):
        signals.update(t.signals)
        if any(f.signal.kind == Kind.NOISE for f in t.factors):
            continue  # noise terms are zero in steady state
        ypow = [0] * n_y
        sy = 0
        others: dict[Signal, int] = {}
        for f in t.factors:
            if f.signal.kind == Kind.OUTPUT:
                ypow[f.lag - 1] += f.power
            elif f.signal.kind == Kind.SIGN_OUTPUT:
                sy += f.power
            else:
                others[f.signal] = others.get(f.signal, 0) + f.power
        out.append(_SteadyTerm(float(c), tuple(ypow), sy, tuple(sorted(others.items()))))
    return _Compiled(
        tuple(out), n_y, model.n_inputs, any(s.sign_y_power for s in out), frozenset(signals)
    )


def check_analysable(model: Any) -> None:
    """Raise :class:`~hystnarx.errors.InputError` unless the steady-state analysis of this
    module applies to ``model``: a polynomial NARX model without hysteresis-operator signals
    (at a held output an operator keeps whatever value its path left, so such a model has
    no steady-state polynomial)."""
    _check_model(model)


def _check_model(model: Any) -> None:
    if not (hasattr(model, "terms") and hasattr(model, "coefficients")):
        raise InputError("model", f"must be a PolynomialNARX, got {type(model).__name__}")
    if getattr(model, "has_operators", False):
        model.lowered().table.require_no_operators("the steady-state (bounding-structure) analysis")


def _check_input(model: PolynomialNARX, input: Any) -> int:
    return int(check_scalar(input, "input", integer=True, low=1, high=model.n_inputs))


def _check_input_key(model: PolynomialNARX, key: Any, name: str) -> None:
    """Raise unless ``key`` is an input number 1 … m of ``model``."""
    if (
        isinstance(key, bool)
        or not isinstance(key, (int, np.integer))
        or not (1 <= key <= model.n_inputs)
    ):
        raise InputError(name, f"keys must be input numbers 1…{model.n_inputs}, got {key!r}")


def _regime_map(model: PolynomialNARX, regime: Any, input: int) -> dict[int, int]:
    """Per-input regimes φ_i; inputs not given are held (φ = 0)."""
    if isinstance(regime, Mapping):
        out: dict[int, int] = {}
        for k, v in regime.items():
            _check_input_key(model, k, "regime")
            if isinstance(v, bool) or v not in (-1, 0, 1):
                raise InputError("regime", f"values must be +1, -1 or 0 (held), got {v!r}")
            out[int(k)] = int(v)
        return out
    if isinstance(regime, bool) or regime not in (-1, 1):
        raise InputError("regime", f"must be +1 (loading) or -1 (unloading), got {regime!r}")
    return {input: int(regime)}


def _x_vector(
    model: PolynomialNARX, x_bar: Any, input: int, held: Mapping[int, float] | None
) -> np.ndarray:
    """Steady input values x̄ (one per input)."""
    xv = np.zeros(model.n_inputs)
    if held is not None:
        if not isinstance(held, Mapping):
            raise InputError("held", "must be a dict {input number: value}")
        for k, v in held.items():
            _check_input_key(model, k, "held")
            xv[int(k) - 1] = check_scalar(v, f"held[{k}]")
    if np.ndim(x_bar) == 0:
        xv[input - 1] = check_scalar(
            x_bar.item() if isinstance(x_bar, np.ndarray) else x_bar, "x_bar"
        )
        return xv
    arr = as_signal(x_bar, "x_bar")
    if arr.size != model.n_inputs:
        raise InputError("x_bar", f"has {arr.size} values; the model has {model.n_inputs} input(s)")
    return arr


def _direction_value(output_direction: Any, phi: int) -> float:
    if isinstance(output_direction, str):
        if output_direction == "follow":
            return float(phi)
        if output_direction == "opposite":
            return float(-phi)
        raise InputError(
            "output_direction",
            f"must be 'follow', 'opposite' or a number, got {output_direction!r}",
        )
    return check_scalar(output_direction, "output_direction")


def _values(
    cm: _Compiled, x: np.ndarray, regimes: Mapping[int, int], dy: float
) -> dict[Signal, float]:
    vals: dict[Signal, float] = {SIGN_DOUTPUT: dy}
    for i in range(1, cm.n_inputs + 1):
        vals[Signal(Kind.INPUT, i)] = float(x[i - 1])
        vals[Signal(Kind.SIGN_DINPUT, i)] = float(regimes.get(i, 0))
        vals[Signal(Kind.SIGN_INPUT, i)] = float(np.sign(x[i - 1]))
    return vals


def _polys(
    cm: _Compiled, vals: Mapping[Signal, float], sign_y: float
) -> tuple[np.ndarray, list[np.ndarray]]:
    """P(ȳ) = F(ȳ) − ȳ and the derivatives a_i(ȳ), as ascending coefficient arrays."""
    deg = max([1, *(t.y_degree for t in cm.terms)])
    P = np.zeros(deg + 1)
    A = [np.zeros(max(deg, 1)) for _ in range(cm.n_y)]
    for t in cm.terms:
        w = t.coef * sign_y**t.sign_y_power
        for s, p in t.others:
            w *= vals[s] ** p
        if w == 0.0:
            continue
        d = t.y_degree
        P[d] += w
        for i, p in enumerate(t.y_powers):
            if p:
                A[i][d - 1] += w * p
    P[1] -= 1.0
    return P, A


def _trim(c: np.ndarray) -> np.ndarray:
    scale = np.max(np.abs(c)) if c.size else 0.0
    if scale == 0.0:
        return c[:0]
    keep = np.nonzero(np.abs(c) > _TRIM_RTOL * scale)[0]
    return c[: keep[-1] + 1]


def _real_roots(P: np.ndarray) -> np.ndarray | None:
    """Real roots of the ascending polynomial P; ``None`` if P vanishes identically."""
    c = _trim(P.copy())
    if c.size == 0:
        return None
    if c.size == 1:
        return np.empty(0)
    r = np.polynomial.polynomial.polyroots(c)
    real = np.sort(r[np.abs(r.imag) <= _IMAG_TOL * np.maximum(1.0, np.abs(r))].real)
    dP = np.polynomial.polynomial.polyder(c)
    for _ in range(3):  # Newton polish (roots of multiplicity 1)
        d = np.polynomial.polynomial.polyval(real, dP)
        ok = np.abs(d) > 1e-12
        real[ok] -= np.polynomial.polynomial.polyval(real[ok], c) / d[ok]
    out: list[float] = []
    for v in np.sort(real):
        if not out or abs(v - out[-1]) > 1e-9 * max(1.0, abs(v)):
            out.append(float(v))
    return np.array(out)


@dataclass(frozen=True)
class Equilibrium:
    """A real equilibrium ȳ of the steady-state polynomial (eq. 5, 14) and its stability.

    Attributes
    ----------
    y : float
        Equilibrium output ȳ (units of the model's output).
    x_bar : tuple of float
        The steady inputs x̄_i.
    regime : dict of int to int
        φ_i per input (+1 loading, −1 unloading, 0 held).
    output_direction : float
        The value used for sign(Δy).
    jacobian : tuple of float
        a_i = ∂F/∂y_{k−i} at the equilibrium, i = 1 … n_y (sign factors held constant).
    eigenvalues : tuple of complex
        Roots of z^n − Σ a_i z^{n−i}.
    spectral_radius : float
        max |eigenvalue| (0 for a model without output terms).
    stable : bool
        ``spectral_radius < 1`` (local asymptotic stability).
    """

    y: float
    x_bar: tuple[float, ...]
    regime: dict[int, int]
    output_direction: float
    jacobian: tuple[float, ...]
    eigenvalues: tuple[complex, ...]
    spectral_radius: float
    stable: bool

    @property
    def derivative(self) -> float:
        """∂F/∂y_{k−1} at the equilibrium (the n_y = 1 stability quantity)."""
        return self.jacobian[0] if self.jacobian else 0.0

    def __str__(self) -> str:
        reg = ", ".join(f"φ{i}={v:+d}" for i, v in sorted(self.regime.items())) or "no regime"
        return (
            f"ȳ = {self.y:.6g} ({reg}, sign(Δy)={self.output_direction:g}): "
            f"{'stable' if self.stable else 'unstable'}, spectral radius "
            f"{self.spectral_radius:.4g}"
        )


def _linearise(A: list[np.ndarray], y: float) -> tuple[tuple[float, ...], np.ndarray, float]:
    a = tuple(float(np.polynomial.polynomial.polyval(y, ai)) for ai in A)
    if not a:
        return a, np.empty(0, dtype=complex), 0.0
    eig = np.roots(np.concatenate([[1.0], -np.asarray(a)])).astype(complex)
    rho = float(np.max(np.abs(eig))) if eig.size else 0.0
    return a, eig, rho


def _solve(
    cm: _Compiled, vals: Mapping[Signal, float]
) -> tuple[list[tuple[float, tuple[float, ...], np.ndarray, float]], bool]:
    """All real equilibria for the given signal values; flag for a continuum (P ≡ 0)."""
    found: list[tuple[float, tuple[float, ...], np.ndarray, float]] = []
    continuum = False
    cases = (1.0, -1.0, 0.0) if cm.has_sign_y else (None,)
    for s in cases:
        P, A = _polys(cm, vals, 1.0 if s is None else s)
        roots = _real_roots(P)
        if roots is None:
            continuum = True
            continue
        if s == 0.0:
            roots = np.array([0.0]) if abs(P[0]) <= 1e-12 * max(1.0, np.max(np.abs(P))) else []
        elif s is not None:
            roots = roots[np.sign(roots) == s]
        for y in roots:
            a, eig, rho = _linearise(A, float(y))
            found.append((float(y), a, eig, rho))
    found.sort(key=lambda r: r[0])
    return found, continuum


def equilibrium_polynomial(
    model: PolynomialNARX,
    x_bar: float | Sequence[float],
    regime: int | Mapping[int, int],
    *,
    input: int = 1,
    held: Mapping[int, float] | None = None,
    output_direction: str | float = "follow",
    output_sign: int | None = None,
) -> np.ndarray:
    """The steady-state polynomial P(ȳ) = F(ȳ) − ȳ whose roots are the equilibria (eq. 5, 14).

    Parameters
    ----------
    model : PolynomialNARX
        The model (noise terms are ignored).
    x_bar : float or sequence of float
        Steady value of the analysed input (a number), or of every input (a sequence).
    regime : {+1, -1} or dict
        +1 loading, −1 unloading for input ``input``; a dict ``{i: φ_i}`` sets each input's
        regime (values ±1 or 0 for a held input; inputs not listed are held, φ = 0).
    input : int
        The input (1-based) whose regime is analysed.
    held : dict, optional
        Steady values of the other inputs (default 0) when ``x_bar`` is a number.
    output_direction : {"follow", "opposite"} or float
        Steady value of sign(Δy) (see the module docstring).
    output_sign : {+1, -1, 0}, optional
        Value of sign(ȳ); required when the model has sign(y) terms.

    Returns
    -------
    ndarray
        Coefficients, highest power first (``numpy.polyval`` / ``numpy.roots`` order),
        with leading zeros removed.
    """
    _check_model(model)
    input = _check_input(model, input)
    cm = _compile(model)
    regimes = _regime_map(model, regime, input)
    x = _x_vector(model, x_bar, input, held)
    dy = _direction_value(output_direction, regimes.get(input, 0))
    if cm.has_sign_y:
        if isinstance(output_sign, bool) or output_sign not in (-1, 0, 1):
            raise InputError(
                "output_sign", f"the model has sign(y) terms: give +1, -1 or 0, got {output_sign!r}"
            )
    P, _ = _polys(cm, _values(cm, x, regimes, dy), 1.0 if output_sign is None else output_sign)
    c = _trim(P)
    return c[::-1].copy() if c.size else np.zeros(1)


def equilibria(
    model: PolynomialNARX,
    x_bar: float | Sequence[float],
    *,
    regime: int | Mapping[int, int] = 1,
    input: int = 1,
    held: Mapping[int, float] | None = None,
    output_direction: str | float = "follow",
) -> list[Equilibrium]:
    """Every real equilibrium ȳ at steady input x̄ in a regime, with its local stability.

    The steady-state equation (eq. 5, 14) is a polynomial in ȳ; all its real roots are
    returned (sorted), each with the linearisation described in the module docstring.
    For models with sign(y) terms the polynomial is solved for sign(ȳ) = +1, −1 and 0 and
    only the roots of the matching sign are kept.

    Parameters
    ----------
    model, x_bar, regime, input, held, output_direction
        As in :func:`equilibrium_polynomial`.

    Returns
    -------
    list of Equilibrium
        Empty when there is no real equilibrium, or when P(ȳ) vanishes identically (a
        continuum of equilibria, e.g. ``y_k = y_{k−1}``: no isolated equilibrium exists).

    Examples
    --------
    >>> from hystnarx.narx.model import textbook_model
    >>> [round(e.y, 6) for e in equilibria(textbook_model(), 1.0, regime=+1)]
    [3.0]
    """
    _check_model(model)
    input = _check_input(model, input)
    cm = _compile(model)
    regimes = _regime_map(model, regime, input)
    x = _x_vector(model, x_bar, input, held)
    dy = _direction_value(output_direction, regimes.get(input, 0))
    found, _ = _solve(cm, _values(cm, x, regimes, dy))
    xt = tuple(float(v) for v in x)
    return [
        Equilibrium(y, xt, dict(regimes), dy, a, tuple(complex(e) for e in eig), rho, rho < 1.0)
        for y, a, eig, rho in found
    ]


# ===================================================================== stability interval


@dataclass(frozen=True)
class StabilityInterval:
    """Values of a free variable for which the equilibria are locally stable (eq. 15).

    Attributes
    ----------
    regime : int
        +1 loading, −1 unloading.
    free : Signal
        The free variable (the paper's x̄3 = sign(Δy) by default).
    intervals : tuple of (float, float)
        Open intervals (lo, hi) whose union is the stable set; ±inf for unbounded ends;
        empty when no value is stable.
    method : str
        ``"exact"`` (|a(f)| < 1 with a polynomial in f: the ±1 crossings solved exactly) or
        ``"numerical"`` (scan plus ``scipy.optimize.brentq``; an end still stable at the edge
        of the search range is reported as ±inf).
    """

    regime: int
    free: Signal
    intervals: tuple[tuple[float, float], ...]
    method: str

    @property
    def is_empty(self) -> bool:
        """True when no value of the free variable gives a stable equilibrium."""
        return not self.intervals

    @property
    def lower(self) -> float:
        """Lowest stable value (bound of the first interval); NaN-free: raises when empty."""
        if self.is_empty:
            raise ValueError("the stability interval is empty")
        return self.intervals[0][0]

    @property
    def upper(self) -> float:
        """Highest stable value (bound of the last interval); raises when empty."""
        if self.is_empty:
            raise ValueError("the stability interval is empty")
        return self.intervals[-1][1]

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in the stable set."""
        return any(lo < value < hi for lo, hi in self.intervals)

    def __str__(self) -> str:
        name = _REGIME_NAME.get(self.regime, str(self.regime))
        if self.is_empty:
            body = "no stable value"
        else:
            name_f = self.free.name
            body = " or ".join(f"{lo:.4f} < {name_f} < {hi:.4f}" for lo, hi in self.intervals)
        return f"{name}: {body} ({self.method})"


def _abs_lt_one_intervals(a: np.ndarray) -> tuple[tuple[float, float], ...]:
    """Open intervals of f on which |a(f)| < 1 (a ascending in f), exactly."""
    c = _trim(a.copy())
    if c.size <= 1:
        return ((-math.inf, math.inf),) if (abs(c[0]) if c.size else 0.0) < 1.0 else ()
    pts: list[float] = []
    for shift in (1.0, -1.0):
        cc = c.copy()
        cc[0] -= shift
        r = _real_roots(cc)
        if r is not None:
            pts += list(r)
    pts = sorted(set(pts))
    edges = [-math.inf, *pts, math.inf]
    out: list[tuple[float, float]] = []
    for lo, hi in itertools.pairwise(edges):
        if math.isinf(lo) and math.isinf(hi):
            mid = 0.0
        elif math.isinf(lo):
            mid = hi - 1.0 - abs(hi)
        elif math.isinf(hi):
            mid = lo + 1.0 + abs(lo)
        else:
            mid = 0.5 * (lo + hi)
        if abs(np.polynomial.polynomial.polyval(mid, c)) < 1.0:
            out.append((float(lo), float(hi)))
    return tuple(out)


def stability_interval(
    model: PolynomialNARX,
    *,
    free: Signal | str = SIGN_DOUTPUT,
    regime: int | Sequence[int] = (1, -1),
    input: int = 1,
    x_bar: float | Sequence[float] | None = None,
    held: Mapping[int, float] | None = None,
    output_direction: str | float = "follow",
    search: tuple[float, float] = (-100.0, 100.0),
    n_scan: int = 4001,
) -> dict[int, StabilityInterval]:
    """The range of a free variable over which the equilibria are locally stable (eq. 15).

    The free variable f replaces one signal in the steady state (by default sign(Δy), the
    paper's x̄3); every other signal follows the substitution of the module docstring.

    *Exact* case — one output lag, every output term linear in y and free of sign(y): the
    derivative a = ∂F/∂y_{k−1} does not depend on ȳ and is a polynomial in f, so the set
    ``|a(f)| < 1`` is found exactly from the real roots of a(f) = ±1. If a depends on x̄ (terms
    such as ``y*x1``), ``x_bar`` is needed. For eq. 13 this reproduces the paper:
    loading −1.8687 < x̄3 < 4.1498, unloading −6.3402 < x̄3 < 2.8551.

    *Numerical* case — otherwise: f is scanned over ``search`` (``n_scan`` points), the real
    equilibria are computed at ``x_bar`` for each f, and the boundaries where the smallest
    spectral radius among them crosses 1 are refined by ``scipy.optimize.brentq``. f is
    counted stable when at least one real equilibrium is stable.

    Parameters
    ----------
    model : PolynomialNARX
    free : Signal or str
        The free variable, e.g. ``SIGN_DOUTPUT`` or ``"sign(dy)"``, ``"sign(x1)"``, ``"x1"``;
        must appear in the model and may not be ``y`` or ``e``.
    regime : int or sequence of int
        Regime(s) to analyse, each +1 (loading) or −1 (unloading) for input ``input``.
    input : int
        The input whose regime is analysed (other inputs held, φ = 0).
    x_bar, held
        Steady inputs (as in :func:`equilibria`); needed only when the linearisation
        depends on them.
    output_direction
        sign(Δy) when it is not the free variable.
    search : (float, float)
        Range scanned in the numerical case.
    n_scan : int
        Scan points in the numerical case.

    Returns
    -------
    dict of int to StabilityInterval
        One entry per regime, keyed +1 / −1.
    """
    _check_model(model)
    input = _check_input(model, input)
    cm = _compile(model)
    sig = _parse_free(free, cm)
    regs = [regime] if np.ndim(regime) == 0 else list(regime)
    if not regs:
        raise InputError("regime", "give at least one regime (+1 or -1)")
    for r in regs:
        _regime_map(model, r, input)
    lo_s, hi_s = _check_range(search, "search")
    n_scan = int(check_scalar(n_scan, "n_scan", integer=True, low=3))
    check_limit(n_scan, "MAX_ANALYSIS_POINTS", "n_scan", "the number of scan points")
    exact = cm.n_y <= 1 and all(
        t.y_degree <= 1 and not (t.y_degree and t.sign_y_power) for t in cm.terms
    )
    if sig.kind == Kind.INPUT:  # sign(x_i) must follow the free x_i: not polynomial in f
        tied = Signal(Kind.SIGN_INPUT, sig.index)
        exact = exact and not any(t.y_degree and tied in dict(t.others) for t in cm.terms)
    x = None
    out: dict[int, StabilityInterval] = {}
    for r in regs:
        regimes = {input: int(r)}
        dy = _direction_value(output_direction, int(r))
        if exact:
            needs_x = any(
                t.y_degree
                and any(s.kind in (Kind.INPUT, Kind.SIGN_INPUT) and s != sig for s, _ in t.others)
                for t in cm.terms
            )
            if needs_x and x_bar is None:
                raise InputError(
                    "x_bar",
                    "the linearisation depends on the inputs (a term like y*x1): give x_bar",
                )
            x = _x_vector(model, 0.0 if x_bar is None else x_bar, input, held)
            vals = _values(cm, x, regimes, dy)
            deg_f = max([0, *(dict(t.others).get(sig, 0) for t in cm.terms)])
            a = np.zeros(deg_f + 1)
            for t in cm.terms:
                if not t.y_degree:
                    continue
                w = t.coef
                pf = 0
                for s, p in t.others:
                    if s == sig:
                        pf = p
                    else:
                        w *= vals[s] ** p
                a[pf] += w
            out[int(r)] = StabilityInterval(int(r), sig, _abs_lt_one_intervals(a), "exact")
            continue
        if x_bar is None:
            raise InputError("x_bar", "the linearisation depends on ȳ (numerical case): give x_bar")
        x = _x_vector(model, x_bar, input, held)
        base = _values(cm, x, regimes, dy)

        def margin(f: float, base: dict[Signal, float] = base) -> float:
            vals = dict(base)
            vals[sig] = f
            if sig.kind == Kind.INPUT:
                vals[Signal(Kind.SIGN_INPUT, sig.index)] = float(np.sign(f))
            found, _ = _solve(cm, vals)
            return 1.0 - min((rho for *_, rho in found), default=2.0)

        grid = np.linspace(lo_s, hi_s, n_scan)
        m = np.array([margin(float(f)) for f in grid])
        stable = m > 0
        ivs: list[tuple[float, float]] = []
        start = -math.inf if stable[0] else None
        for k in range(1, n_scan):
            if stable[k] != stable[k - 1]:
                edge = _refine(margin, grid[k - 1], grid[k])
                if stable[k]:
                    start = edge
                else:
                    ivs.append((start, edge))  # type: ignore[arg-type]
                    start = None
        if start is not None:
            ivs.append((start, math.inf))
        out[int(r)] = StabilityInterval(int(r), sig, tuple(ivs), "numerical")
    return out


def _refine(fun: Any, a: float, b: float) -> float:
    fa, fb = fun(a), fun(b)
    if fa == 0.0:
        return float(a)
    if fb == 0.0:
        return float(b)
    return float(brentq(fun, a, b, xtol=1e-10, rtol=1e-12))


def _parse_free(free: Any, cm: _Compiled) -> Signal:
    if isinstance(free, str):
        from .narx.terms import parse_cluster

        cl = parse_cluster(free)
        if len(cl.powers) != 1 or cl.powers[0][1] != 1:
            raise InputError("free", f"must name a single signal, got {free!r}")
        free = cl.powers[0][0]
    if not isinstance(free, Signal):
        raise InputError("free", f"must be a Signal or its name, got {type(free).__name__}")
    if free.kind in (Kind.OUTPUT, Kind.NOISE):
        raise InputError(
            "free", f"{free.name} cannot be the free variable (use a sign or input signal)"
        )
    if free not in cm.signals:
        raise InputError("free", f"the model has no term containing {free.name}")
    return free


def _check_range(rng: Any, name: str) -> tuple[float, float]:
    try:
        lo, hi = rng
    except (TypeError, ValueError):
        raise InputError(name, f"must be a pair (low, high), got {rng!r}") from None
    lo = check_scalar(lo, f"{name}[0]")
    hi = check_scalar(hi, f"{name}[1]")
    if not lo < hi:
        raise InputError(name, f"must satisfy low < high, got ({lo:g}, {hi:g})")
    if max(abs(lo), abs(hi)) > MAX_RANGE_MAGNITUDE:
        raise InputError(name, f"({lo:g}, {hi:g}) reaches beyond ±{MAX_RANGE_MAGNITUDE:g}, "
                               "where the model's polynomial overflows "
                               "(hystnarx.limits.MAX_RANGE_MAGNITUDE)")
    return lo, hi


# ==================================================================== bounding structure


@dataclass
class BoundingStructure:
    """The bounding structure H (Def. 6): stable equilibria under loading and unloading.

    Attributes
    ----------
    x : ndarray, shape (n,)
        Steady values x̄ of the analysed input.
    loading, unloading : ndarray, shape (n, m)
        Stable real equilibria ȳ(x̄) for φ = +1 and φ = −1, sorted ascending in each row;
        NaN where a row has fewer than m stable equilibria (none at all: an all-NaN row).
        ``m`` is the largest number of stable equilibria found at any x̄ (at least 1).
    input : int
        The analysed input.
    output_direction : str or float
        How sign(Δy) was set.
    held : dict
        Values of the other inputs.
    """

    x: np.ndarray
    loading: np.ndarray
    unloading: np.ndarray
    input: int = 1
    output_direction: str | float = "follow"
    held: dict[int, float] = field(default_factory=dict)

    def branch(self, regime: int) -> np.ndarray:
        """The ``(n, m)`` array of the given regime (+1 loading, −1 unloading)."""
        if regime == 1:
            return self.loading
        if regime == -1:
            return self.unloading
        raise InputError("regime", f"must be +1 or -1, got {regime!r}")

    def plot(
        self,
        ax: Any = None,
        loops: Sequence[tuple[ArrayLike, ArrayLike]] | None = None,
        *,
        loop_labels: Sequence[str] | None = None,
        units: str = "normalised",
    ) -> Any:
        """Plot H in the x–y plane, optionally over measured or simulated loops.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Axes to draw on; default a new ``matplotlib.figure.Figure`` (no pyplot state,
            safe without a display). The figure is ``ax.figure``.
        loops : sequence of (x, y), optional
            Loops to draw underneath H (light colours).
        loop_labels : sequence of str, optional
            Legend labels of the loops.
        units : str
            Unit label of both axes.

        Returns
        -------
        matplotlib.axes.Axes
        """
        from . import plotting  # matplotlib is imported only to draw

        if ax is None:
            ax = plotting.new_figure(figsize=(6.4, 4.8))[1][0, 0]
        labels = list(loop_labels or [])
        named: dict[str, tuple[ArrayLike, ArrayLike]] = {}
        for j, (lx, ly) in enumerate(loops or []):
            label = labels[j] if j < len(labels) else f"loop {j + 1}"
            while label in named:  # two loops with one label: keep both
                label += " "
            named[label] = (lx, ly)
        plotting.draw_bounding_structure(ax, self.x, self.loading, self.unloading, named,
                                         label_prefix="H: ")
        ax.set_xlabel(f"input x{self.input} ({units})")
        ax.set_ylabel(f"output y ({units})")
        ax.set_title("Bounding structure H (stable equilibria, Def. 6)")
        ax.legend(loc="best", fontsize="small")
        return ax

    def __str__(self) -> str:
        n_load = int(np.sum(np.any(np.isfinite(self.loading), axis=1)))
        n_un = int(np.sum(np.any(np.isfinite(self.unloading), axis=1)))
        return (
            f"BoundingStructure over x{self.input} in [{self.x[0]:g}, {self.x[-1]:g}] "
            f"({self.x.size} points): stable loading equilibria at {n_load}, unloading at {n_un}"
        )


def _stable_set(
    cm: _Compiled, x: np.ndarray, regimes: Mapping[int, int], dy: float
) -> tuple[list[float], int, bool]:
    found, continuum = _solve(cm, _values(cm, x, regimes, dy))
    return [y for y, _, _, rho in found if rho < 1.0], len(found), continuum


def _sweep(
    model: PolynomialNARX,
    x_range: Any,
    n: Any,
    input: Any,
    held: Mapping[int, float] | None,
    output_direction: str | float,
) -> tuple[BoundingStructure, dict[int, list[int]], dict[int, bool]]:
    _check_model(model)
    input = _check_input(model, input)
    lo, hi = _check_range(x_range, "x_range")
    n = int(check_scalar(n, "n", integer=True, low=2))
    check_limit(n, "MAX_ANALYSIS_POINTS", "n", "the number of grid points")
    cm = _compile(model)
    xs = np.linspace(lo, hi, n)
    base = _x_vector(model, lo, input, held)
    branches: dict[int, list[list[float]]] = {1: [], -1: []}
    counts: dict[int, list[int]] = {1: [], -1: []}
    continuum: dict[int, bool] = {1: False, -1: False}
    for r in (1, -1):
        dy = _direction_value(output_direction, r)
        for xv in xs:
            x = base.copy()
            x[input - 1] = xv
            st, _, cont = _stable_set(cm, x, {input: r}, dy)
            branches[r].append(st)
            counts[r].append(len(st))
            continuum[r] |= cont
    arrays = {}
    for r in (1, -1):
        m = max(1, *(len(b) for b in branches[r]))
        arr = np.full((n, m), np.nan)
        for k, b in enumerate(branches[r]):
            arr[k, : len(b)] = b
        arrays[r] = arr
    held_d = {j + 1: float(base[j]) for j in range(model.n_inputs) if j + 1 != input}
    bs = BoundingStructure(xs, arrays[1], arrays[-1], input, output_direction, held_d)
    return bs, counts, continuum


def bounding_structure(
    model: PolynomialNARX,
    x_range: tuple[float, float],
    n: int = 201,
    *,
    input: int = 1,
    held: Mapping[int, float] | None = None,
    output_direction: str | float = "follow",
) -> BoundingStructure:
    """The bounding structure H (Def. 6) over a range of the steady input.

    For each x̄ of ``numpy.linspace(*x_range, n)`` the stable real equilibria of the loading
    (φ = +1) and unloading (φ = −1) steady states are computed (:func:`equilibria`). H is the
    quasi-static (ω → 0) limit of the hysteresis loop, so a slow loading–unloading loop of the
    model lies on it.

    Parameters
    ----------
    model : PolynomialNARX
    x_range : (float, float)
        Range of the analysed input (low < high, finite), in the model's input units.
    n : int
        Number of grid points (≥ 2).
    input : int
        The analysed input; the other inputs are held at ``held`` (default 0), φ = 0.
    held : dict, optional
        ``{input number: value}`` for the other inputs.
    output_direction : {"follow", "opposite"} or float
        sign(Δy) in steady state (default: follows the regime).

    Returns
    -------
    BoundingStructure
    """
    bs, _, _ = _sweep(model, x_range, n, input, held, output_direction)
    return bs


# ======================================================================== Lemma 7 check


@dataclass
class HysteresisVerdict:
    """Result of :func:`hysteresis_check` (Lemma 7).

    Attributes
    ----------
    verdict : bool
        True when the sufficient condition of Lemma 7 holds on the range: in each regime
        exactly one real stable equilibrium at every grid x̄, whose location depends on the
        input and on the regime.
    reasons : list of str
        Human-readable findings behind the verdict.
    loop_area : float or None
        Area of the simulated loop (shoelace formula over one slow loading–unloading
        triangle cycle after a warm-up cycle), in output-units × input-units; ``None`` if the
        simulation diverged.
    loop_area_signed : float or None
        The same with orientation (negative: clockwise, loading branch above).
    bounding_area : float or None
        ∫ |ȳ_loading − ȳ_unloading| dx̄ over the range (trapezoid), when both regimes have a
        single stable branch everywhere; the slow loop should approach it.
    structure : BoundingStructure
        The bounding structure the verdict was computed from.
    x_sim, y_sim : ndarray
        The simulated measurement cycle (input of the analysed input, output).
    """

    verdict: bool
    reasons: list[str]
    loop_area: float | None
    loop_area_signed: float | None
    bounding_area: float | None
    structure: BoundingStructure
    x_sim: np.ndarray
    y_sim: np.ndarray

    def __str__(self) -> str:
        head = "Lemma 7 sufficient condition for rate-independent hysteresis: " + (
            "HOLDS" if self.verdict else "NOT SATISFIED"
        )
        lines = [head, *(f"  - {r}" for r in self.reasons)]
        return "\n".join(lines)


def _regime_reason(name: str, counts: list[int], xs: np.ndarray, lo: float, hi: float) -> str:
    c = np.asarray(counts)
    if np.all(c == 1):
        return f"{name}: one real stable equilibrium for every x̄ in [{lo:g}, {hi:g}]"
    parts = []
    if np.any(c == 0):
        k = np.nonzero(c == 0)[0]
        parts.append(
            f"no real stable equilibrium at {k.size} of {c.size} grid points "
            f"(x̄ from {xs[k[0]]:.4g} to {xs[k[-1]]:.4g})"
        )
    if np.any(c > 1):
        k = np.nonzero(c > 1)[0]
        parts.append(
            f"{int(c.max())} stable equilibria (multistable) at {k.size} grid points "
            f"(x̄ from {xs[k[0]]:.4g} to {xs[k[-1]]:.4g})"
        )
    return f"{name}: " + "; ".join(parts)


def _triangle(lo: float, hi: float, period: int, cycles: int) -> np.ndarray:
    t = np.arange(period * cycles)
    phase = (t % period) / period
    return lo + (hi - lo) * (1.0 - np.abs(2.0 * phase - 1.0))


def _shoelace(x: np.ndarray, y: np.ndarray) -> float:
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def hysteresis_check(
    model: PolynomialNARX,
    x_range: tuple[float, float],
    *,
    n: int = 201,
    input: int = 1,
    held: Mapping[int, float] | None = None,
    output_direction: str | float = "follow",
    period: int = 4000,
    cycles: int = 2,
    gap_tol: float = 1e-6,
) -> HysteresisVerdict:
    """Check the sufficient condition of Lemma 7 and confirm it by simulation.

    Lemma 7: a polynomial NARX driven by a quasi-static loading–unloading input shows
    rate-independent hysteresis if it has one real, stable equilibrium whose location depends
    on the input and on the loading/unloading regime. Checked on an ``n``-point grid of
    ``x_range``:

    1. some term contains sign(Δx_i) of the analysed input (or the regime enters through
       sign(Δy) with ``output_direction``); otherwise the steady state cannot depend on the
       regime;
    2. in each regime, exactly one real stable equilibrium at every grid point;
    3. the loading and unloading equilibria differ (max gap > ``gap_tol``);
    4. the equilibrium depends on the input (its range over the grid exceeds ``gap_tol``).

    Numerical confirmation: the model is simulated in free run (:meth:`free_run`) with a slow
    triangle between the ends of ``x_range`` (``period`` samples per cycle, ``cycles``
    cycles, starting at the low end from the unloading equilibrium); the loop area of the
    last cycle is measured with the shoelace formula.

    Parameters
    ----------
    model : PolynomialNARX
    x_range : (float, float)
        Range of the analysed input (finite, low < high).
    n : int
        Grid points of the steady-state analysis.
    input, held, output_direction
        As in :func:`bounding_structure`.
    period : int
        Samples per triangle cycle (≥ 20); larger is slower, i.e. closer to quasi-static.
    cycles : int
        Cycles simulated (≥ 2: the first ones are warm-up, the last is measured).
    gap_tol : float
        Gap (output units) below which two equilibria count as equal.

    Returns
    -------
    HysteresisVerdict
    """
    period = int(check_scalar(period, "period", integer=True, low=20))
    cycles = int(check_scalar(cycles, "cycles", integer=True, low=2))
    check_limit(period * cycles, "MAX_PERIOD_SAMPLES", "period",
                f"the simulated triangle ({cycles} cycles of {period} samples; samples)")
    bs, counts, continuum = _sweep(model, x_range, n, input, held, output_direction)
    input = bs.input
    gap_tol = check_scalar(gap_tol, "gap_tol", positive=True)
    lo, hi = float(bs.x[0]), float(bs.x[-1])
    cm = _compile(model)
    reasons: list[str] = []
    ok = True

    phi_sig = Signal(Kind.SIGN_DINPUT, input)
    has_phi = phi_sig in cm.signals
    has_dy = SIGN_DOUTPUT in cm.signals
    if not has_phi and not has_dy:
        ok = False
        reasons.append(
            f"no term contains sign(Δx{input}) (nor sign(Δy)): the steady state cannot depend "
            "on the regime, so the model cannot show rate-independent hysteresis"
        )
    elif not has_phi:
        reasons.append(
            f"no term contains sign(Δx{input}); the regime enters only through sign(Δy) "
            f"(output_direction={output_direction!r})"
        )
    for r in (1, -1):
        name = _REGIME_NAME[r]
        if continuum[r]:
            ok = False
            reasons.append(
                f"{name}: the steady-state polynomial vanishes identically somewhere "
                "(a continuum of equilibria)"
            )
        reason = _regime_reason(name, counts[r], bs.x, lo, hi)
        reasons.append(reason)
        if not np.all(np.asarray(counts[r]) == 1):
            ok = False

    single = all(np.all(np.asarray(counts[r]) == 1) for r in (1, -1))
    bounding_area = None
    if single:
        yl, yu = bs.loading[:, 0], bs.unloading[:, 0]
        gap = np.abs(yl - yu)
        k = int(np.argmax(gap))
        if gap[k] > gap_tol:
            reasons.append(
                f"the equilibrium location depends on the regime (max gap {gap[k]:.4g} at "
                f"x̄ = {bs.x[k]:.4g})"
            )
        else:
            ok = False
            reasons.append(
                f"the equilibrium location does not depend on the regime (max gap {gap[k]:.2g})"
            )
        spread = max(np.ptp(yl), np.ptp(yu))
        if spread > gap_tol:
            reasons.append(f"the equilibrium location depends on the input (range {spread:.4g})")
        else:
            ok = False
            reasons.append("the equilibrium location does not depend on the input")
        bounding_area = float(np.trapezoid(gap, bs.x))
    else:
        reasons.append("the regime dependence was not assessed (no single stable branch)")

    # --- numerical confirmation: slow loading–unloading triangle
    xt = _triangle(lo, hi, period, cycles)
    X = np.tile(np.array([bs.held.get(j, 0.0) for j in range(1, model.n_inputs + 1)]), (xt.size, 1))
    X[:, input - 1] = xt
    y0 = bs.unloading[0, 0] if np.isfinite(bs.unloading[0, 0]) else 0.0
    y = model.free_run(X, np.full(model.start, y0), on_divergence="flag")
    seg = slice((cycles - 1) * period, cycles * period)
    x_sim, y_sim = xt[seg].copy(), y[seg].copy()
    if np.all(np.isfinite(y)):
        signed = _shoelace(x_sim, y_sim)
        area: float | None = abs(signed)
        signed_out: float | None = signed
        msg = f"simulated slow triangle ({period} samples per cycle): loop area {area:.4g}" + (
            "" if bounding_area is None else f" (bounding structure: {bounding_area:.4g})"
        )
        reasons.append(msg)
    else:
        area = signed_out = None
        reasons.append(
            f"the slow-triangle simulation diverged at sample {model.last_divergence_}: "
            "no loop area"
        )
    return HysteresisVerdict(ok, reasons, area, signed_out, bounding_area, bs, x_sim, y_sim)
