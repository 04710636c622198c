"""Invertibility of an identified model over an operating range (§III-C, eq. 16).

The analytical inverse (:func:`~hystnarx.inverse.law.derive_inverse`) always exists
formally when the input enters the model, but it is *usable* only when

1. its **zero dynamics are stable**: the law ``x_k = (y_ref,k+L − …) / b_L`` is itself a
   recursion in the past inputs. When every term that reads the solved-for input ``x_i``
   is linear in it with a constant coefficient (``b_j x_i[k-j]``, eq. 13), the recursion is
   governed by the input polynomial ``B(z) = b_L z^n + b_{L+1} z^{n−1} + … + b_{L+n}``
   (the numerator of the model's linear part, ``B(q⁻¹) = Σ_j b_j q^{−j}`` in the lag
   operator, with its leading delay ``q^{−L}`` removed): the inverse is stable iff every
   zero lies inside the unit circle (a zero at −2.73 makes the inverse's input alternate
   and grow by 2.73× per sample). Otherwise (input multiplied by outputs, signs, or
   raised to powers) the same polynomial is formed from the local gains
   ``b_j(k) = ∂ŷ_k/∂x_i,k−j`` along a simulated trajectory over the range (a frozen-time
   linearisation) and the largest zero modulus over the trajectory is reported. A model
   written in input increments (a rate-independent structure,
   :func:`~hystnarx.narx.search.rate_independent_set`) has ``B(1) = 0``: its inverse sums
   increments, ``x_k = x_{k−1} + Δy_ref/g``, an integrator driven by the reference's
   increments, which are bounded; that one zero at ``z = 1`` is factored out (when
   ``B(1)`` vanishes to rounding at held inputs over the range) and the rest must lie
   inside the circle;
2. the **gain it divides by** does not vanish or change sign over the range:
   ``b_L(k) = ∂ŷ_{k+L}/∂x_i,k``, reported as ``min_gain = min_k |b_L(k)|``;
3. a **sign-consistent input exists**: in the exact mode (``sign_mode="consistent"``) the
   law finds, at almost every sample of a moving reference, an input whose own increment
   sign is the one it assumed;
4. a **simulated check** passes: the compensator (consistent mode, output taken from the
   reference, input bounded by ``x_range``) is applied to the model itself on a reachable
   reference (the model's free-run response to a smooth input spanning ``x_range``); its
   output must track the reference, and its input must stay inside the range without
   saturating;
5. the **steady inverse settles**: with the dead band of one 16-bit step of ``x_range``
   (docs/inverse.md, "A steady inverse") and the reference then held at its last value, the
   input stops moving (a past ``sign(Δx)`` term can make the law toggle by far more).

:func:`invertibility` returns an :class:`InvertibilityReport` with a verdict and its
reasons, like :func:`~hystnarx.analysis.hysteresis_check`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import as_signal, check_scalar
from ..errors import InputError, NotInvertibleError, NotInvertibleWarning
from ..narx.model import PolynomialNARX
from ..narx.terms import Factor, Kind, Signal, Term
from .law import derive_inverse

__all__ = ["NOT_INVERTIBLE_ACTIONS", "InvertibilityReport", "check_invertible", "invertibility"]

NOT_INVERTIBLE_ACTIONS = ("warn", "raise", "ignore")


@dataclass(frozen=True)
class InvertibilityReport:
    """Result of :func:`invertibility`.

    Attributes
    ----------
    ok : bool
        True when every check passed: the inverse is stable and well conditioned on the range.
    reasons : list of str
        Human-readable findings behind the verdict (failures first).
    zeros : ndarray of complex
        Zeros of the input polynomial ``B(z)`` (module docstring). Exact when the model is
        linear in the solved-for input (``linear_in_input``); otherwise the zeros of the
        local polynomial at the trajectory sample where their modulus is largest. Empty
        when the input enters at a single lag.
    max_zero_modulus : float
        Largest ``|z|`` (over the trajectory when linearised); < 1 for a stable inverse.
    linear_in_input : bool
        Whether every term reading the input is ``b_j · x_i[k-j]`` with a constant ``b_j``.
    min_gain : float
        ``min |∂ŷ_{k+L}/∂x_i,k|`` over the trajectory (output units per input unit): what the
        inverse divides by.
    gain_sign_changes : bool
        Whether ``∂ŷ_{k+L}/∂x_i,k`` takes both signs over the trajectory (a fold: no
        continuous inverse).
    sign_consistent : bool
        Whether a sign-consistent input was found at (almost) every sample of the simulated
        check (``inconsistent_fraction`` ≤ ``max_inconsistent``).
    inconsistent_fraction, clipped_fraction : float
        Fractions of the simulated check's samples flagged ``INCONSISTENT`` / ``CLIPPED``.
    tracking_nrmse : float
        RMS tracking error of the model driven by its own inverse, over the reference's
        standard deviation (``inf`` if the check diverged).
    lead : int
        ``L`` of the law (0 when the law could not be derived).
    x_range, y_range : (float, float)
        The input range analysed and the output range of the check's reference.
    steady : bool
        Whether the steady inverse (``dead_band`` = one 16-bit step of ``x_range``) settles
        when the check's reference is then held constant: its largest input step over the
        second half of the hold is at most the band.
    steady_step : float
        That largest input step (input units).
    failures : tuple of str
        The reasons that failed (the first entries of ``reasons``).
    """

    ok: bool
    reasons: list[str]
    zeros: np.ndarray = field(repr=False)
    max_zero_modulus: float
    linear_in_input: bool
    min_gain: float
    gain_sign_changes: bool
    sign_consistent: bool
    inconsistent_fraction: float
    clipped_fraction: float
    tracking_nrmse: float
    lead: int
    x_range: tuple[float, float]
    y_range: tuple[float, float]
    steady: bool = False
    steady_step: float = math.inf
    failures: tuple[str, ...] = ()

    @property
    def summary(self) -> str:
        """One short cell for tables: ``"yes"`` or ``"no: <first reason>"``."""
        if self.ok:
            return "yes"
        return "no: " + (self.reasons[0] if self.reasons else "negative verdict")

    @property
    def short(self) -> str:
        """A few words for table cells: ``"yes"`` or ``"no (<what failed>)"``."""
        if self.ok:
            return "yes"
        first = self.reasons[0] if self.reasons else ""
        for key, word in (("no inverse", "no law"), ("diverges", "diverges"),
                          ("unstable zero", f"zeros |z|={self.max_zero_modulus:.3g}"),
                          ("changes sign", "fold"), ("vanishes", "zero gain"),
                          ("sign-consistent", "inconsistent"), ("saturates", "saturates"),
                          ("does not settle", "toggles"),
                          ("misses", "tracking")):
            if key in first:
                return f"no ({word})"
        return "no"

    def __str__(self) -> str:
        head = "Inverse (eq. 16) over the range: " + (
            "STABLE AND WELL CONDITIONED" if self.ok else "NOT USABLE"
        )
        return "\n".join([head, *(f"  - {r}" for r in self.reasons)])


# ----------------------------------------------------------------- local gains


def _gain_models(model: PolynomialNARX, number: int) -> dict[int, PolynomialNARX]:
    """For every lag j of ``x_number``: a model whose output is ``∂ŷ_k/∂x_number,k−j``."""
    x_sig = Signal(Kind.INPUT, number)
    parts: dict[int, dict[Term, float]] = {}
    for term, theta in zip(model.terms, model.coefficients):
        for f in term.factors:
            if f.signal != x_sig:
                continue
            rest = [g for g in term.factors if g is not f]
            if f.power > 1:
                rest.append(Factor(x_sig, f.lag, f.power - 1))
            d = Term.of(rest)
            acc = parts.setdefault(f.lag, {})
            acc[d] = acc.get(d, 0.0) + float(theta) * f.power
    out = {}
    for lag, acc in parts.items():
        terms = list(acc)
        out[lag] = PolynomialNARX(terms, [acc[t] for t in terms], n_inputs=model.n_inputs)
    return out


def _is_linear_in_input(model: PolynomialNARX, number: int) -> bool:
    x_sig = Signal(Kind.INPUT, number)
    for term in model.terms:
        if term.contains(x_sig) and not (
            len(term.factors) == 1 and term.factors[0].power == 1
        ):
            return False
    return True


def _evaluate(gm: PolynomialNARX, x: np.ndarray, y: np.ndarray, start: int) -> np.ndarray:
    """``gm``'s output at samples ``start … N−1`` on the trajectory (x, y)."""
    psi = gm.regressor_matrix(x, y)  # rows gm.start … N−1
    vals = psi @ gm.coefficients
    return vals[start - gm.start:]


#: relative size of B(1) at a held input below which the model is in input increments
_UNIT_ZERO_TOL = 1e-9


def _sums_increments(gms, lag_range, x_range, y, start) -> bool:
    """Whether ``B(1) = Σ_j ∂ŷ/∂x[k-j]`` vanishes at held inputs (any output level).

    True for a model written in input increments: held at any input level, its output
    does not depend on that level (every output is an equilibrium).
    """
    n = start + 8
    if y.shape[0] < n:
        return False
    for level in np.linspace(x_range[0], x_range[1], 5):
        x = np.full((n, 1), level)
        b = np.column_stack([
            _evaluate(gms[j], x, y[:n], start) if j in gms else np.zeros(n - start)
            for j in lag_range
        ])
        if not np.all(np.abs(b.sum(axis=1)) <= _UNIT_ZERO_TOL * np.abs(b).sum(axis=1)):
            return False
    return True


def _deflate_unit_zero(b: np.ndarray) -> np.ndarray:
    """``B(z) / (z − 1)`` for each row (coefficients highest power first), remainder dropped."""
    c = np.empty((b.shape[0], b.shape[1] - 1))
    acc = np.zeros(b.shape[0])
    for i in range(b.shape[1] - 1):
        acc = acc + b[:, i]
        c[:, i] = acc
    return c


def _zeros_of(b: np.ndarray) -> np.ndarray:
    """Zeros of ``b[0] z^n + … + b[n]`` for each row of ``b`` (shape (K, n+1)), batched."""
    n = b.shape[1] - 1
    if n == 0:
        return np.zeros((b.shape[0], 0), dtype=complex)
    lead = b[:, :1]
    safe = np.where(np.abs(lead) > 0, lead, np.finfo(float).tiny)
    comp = np.zeros((b.shape[0], n, n))
    comp[:, 0, :] = -b[:, 1:] / safe
    if n > 1:
        comp[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    return np.linalg.eigvals(comp)


# ----------------------------------------------------------------- the check


def _check_input_excitation(x_range, n, seed, cutoff):
    from ..signals import filtered_noise

    lo, hi = x_range
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    v = filtered_noise(n, fs=1.0, cutoff=cutoff, rms=0.35 * half, seed=seed)
    # a slow sweep over the whole range plus the noise, kept 5 % inside the range
    t = np.linspace(0.0, 1.0, n)
    sweep = 0.55 * half * np.sin(2.0 * np.pi * 3.0 * t)
    w = sweep + v
    peak = float(np.max(np.abs(w)))
    return mid + w * (0.9 * half / peak if peak > 0 else 1.0)  # 90 % of the range, no clipping


def invertibility(
    model: PolynomialNARX,
    *,
    input: int | str = "x1",
    x_range: tuple[float, float] | None = None,
    y_range: tuple[float, float] | None = None,
    excitation: ArrayLike | None = None,
    n_samples: int = 4000,
    cutoff: float = 0.005,
    max_zero_modulus: float = 1.0,
    max_inconsistent: float = 0.05,
    max_clipped: float = 0.02,
    max_tracking_nrmse: float = 0.05,
    seed: int = 0,
) -> InvertibilityReport:
    """Analyse whether ``model``'s analytical inverse is usable over an operating range.

    See the module docstring for the four checks (zero dynamics, gain, sign consistency,
    simulated check).

    Parameters
    ----------
    model : PolynomialNARX
        The identified model.
    input : int or str
        The input to solve for (``1`` or ``"x1"``).
    x_range : (float, float), optional
        Admissible input range (input units, e.g. V): the actuator range. Default: the
        range of ``excitation``; one of the two is required.
    y_range : (float, float), optional
        Output range of interest. The check's reference is the model's free-run response to
        the excitation; when given, that reference is scaled into ``y_range`` only for the
        report (the model is never driven outside ``x_range``).
    excitation : array_like, optional
        The input of the simulated check (e.g. held-out measured input); default a smooth
        seeded random input spanning 90 % of ``x_range`` (filtered noise of cut-off
        ``cutoff`` × the sample rate plus three slow sweeps), ``n_samples`` long.
    max_zero_modulus : float
        The largest zero modulus accepted (1: the stability boundary).
    max_inconsistent, max_clipped : float
        Largest accepted fractions of ``INCONSISTENT`` / ``CLIPPED`` samples in the check.
    max_tracking_nrmse : float
        Largest accepted tracking error of the model driven by its own inverse, relative to
        the reference's standard deviation.
    seed : int
        Seed of the default excitation.

    Returns
    -------
    InvertibilityReport

    Raises
    ------
    InputError
        Bad arguments (neither ``x_range`` nor ``excitation``, an empty range, a
        multi-input model whose other inputs the check cannot supply).
    """
    if not isinstance(model, PolynomialNARX):
        raise InputError("model", f"must be a PolynomialNARX, got {type(model).__name__}")
    if model.n_inputs != 1:
        raise InputError("model", "the invertibility check supports single-input models")
    if excitation is not None:
        exc = as_signal(excitation, "excitation", min_length=max(model.start + 10, 50))
    else:
        exc = None
    if x_range is None:
        if exc is None:
            raise InputError("x_range", "give the input range (or an excitation)")
        x_range = (float(exc.min()), float(exc.max()))
    lo, hi = (check_scalar(v, "x_range") for v in x_range)
    if not lo < hi:
        raise InputError("x_range", f"must be (low, high) with low < high, got {x_range!r}")
    n_samples = int(check_scalar(n_samples, "n_samples", integer=True, low=100))
    empty = np.zeros(0, dtype=complex)
    try:
        law = derive_inverse(model, input, sign_mode="consistent", on_not_invertible="ignore")
    except NotInvertibleError as exc_:
        why = f"no inverse: {exc_}"
        return InvertibilityReport(False, [why], empty, math.inf, False,
                                   0.0, False, False, 1.0, 1.0, math.inf, 0, (lo, hi),
                                   tuple(y_range) if y_range else (math.nan, math.nan),
                                   failures=(why,))
    number, L = law.input, law.lead
    proc = law.model
    if exc is None:
        exc = _check_input_excitation((lo, hi), n_samples, seed, cutoff)
    exc = np.clip(exc, lo, hi)
    failures: list[str] = []
    notes: list[str] = []

    # the reachable reference: the model's own free-run response
    y0 = np.zeros(proc.start)
    r = proc.free_run(exc, y0, on_divergence="flag")
    if proc.last_divergence_ is not None or not np.all(np.isfinite(r)):
        why = "the model diverges in free run on an input inside x_range"
        return InvertibilityReport(
            False, [why], empty,
            math.inf, False, 0.0, False, False, 1.0, 1.0, math.inf, L, (lo, hi),
            tuple(y_range) if y_range else (math.nan, math.nan), failures=(why,))
    warm = max(proc.start + 1, exc.shape[0] // 10)
    yr = (float(r[warm:].min()), float(r[warm:].max())) if y_range is None else (
        float(y_range[0]), float(y_range[1]))

    # 1–2. zero dynamics and gain from the local gains along the trajectory
    linear = _is_linear_in_input(proc, number)
    gms = _gain_models(proc, number)
    lags = sorted(gms)
    start = max(proc.start, max(g.start for g in gms.values())) + 1
    x2 = exc[:, None]
    b = np.column_stack([
        _evaluate(gms[j], x2, r, start) if j in gms else np.zeros(r.shape[0] - start)
        for j in range(L, lags[-1] + 1)
    ])
    b = b[warm - start:] if warm > start else b
    gains = b[:, 0]
    min_gain = float(np.min(np.abs(gains)))
    sign_change = bool(np.any(gains > 0) and np.any(gains < 0))
    # a rate-independent model (increments of the input, rate_independent_set) has
    # B(1) = 0 along the trajectory: its inverse sums input increments, x_k = x_{k-1} + …;
    # that one integrator is factored out and the rest of B(z) must be stable
    integrator = b.shape[1] > 1 and _sums_increments(gms, range(L, lags[-1] + 1), (lo, hi),
                                                     r, start)
    if integrator:
        b = _deflate_unit_zero(b)
    if linear:
        zeros = _zeros_of(b[:1])[0]
        zmax = float(np.max(np.abs(zeros), initial=0.0))
    else:
        step = max(1, b.shape[0] // 2000)
        zs = _zeros_of(b[::step])
        mods = np.abs(zs).max(axis=1, initial=0.0) if zs.shape[1] else np.zeros(zs.shape[0])
        worst = int(np.argmax(mods)) if mods.size else 0
        zeros = zs[worst] if zs.shape[1] else empty
        zmax = float(mods[worst]) if mods.size else 0.0
    ztext = ", ".join(_fmt_zero(z) for z in zeros) if zeros.size else "none"
    how = "input polynomial" if linear else "input polynomial linearised along a trajectory"
    if integrator:
        how += " (one zero at z = 1 factored out: the inverse sums input increments)"
    if zmax >= max_zero_modulus:
        failures.append(
            f"unstable zero dynamics: {how} has zeros {ztext} (|z| = {zmax:.3g} ≥ "
            f"{max_zero_modulus:g}); the inverse's input would grow without bound")
    else:
        notes.append(f"zero dynamics stable: {how} zeros {ztext} (max |z| = {zmax:.3g})")
    if sign_change:
        failures.append(
            f"the gain ∂y[k+{L}]/∂x{number}[k] changes sign over the range (a fold): no "
            "continuous inverse")
    elif min_gain == 0.0:
        failures.append(f"the gain ∂y[k+{L}]/∂x{number}[k] vanishes over the range")
    else:
        notes.append(f"gain divided by: min |∂y[k+{L}]/∂x{number}[k]| = {min_gain:.4g}")

    # 3–4. the simulated check: the model driven by its own inverse
    from .compensator import InverseCompensator, InverseFlag

    comp = InverseCompensator(proc, input=number, sign_mode="consistent", u_min=lo, u_max=hi,
                              u0=float(exc[0]), on_not_invertible="ignore", dead_band=0.0)
    u = comp.compensate(r)
    flags = comp.flags_[warm:]
    y = proc.free_run(u, r[: proc.start], on_divergence="flag")
    frac_inc = float(np.mean((flags & InverseFlag.INCONSISTENT) != 0))
    at_limit = (u[warm:] <= lo + 1e-9 * (hi - lo)) | (u[warm:] >= hi - 1e-9 * (hi - lo))
    frac_clip = float(np.mean(((flags & InverseFlag.CLIPPED) != 0) | at_limit))
    if proc.last_divergence_ is not None or not np.all(np.isfinite(y)):
        track = math.inf
    else:
        e = y[warm:] - r[warm:]
        track = float(np.sqrt(np.mean(e * e)) / max(np.std(r[warm:]), np.finfo(float).tiny))
    consistent = frac_inc <= max_inconsistent
    if not consistent:
        failures.append(
            f"no sign-consistent input at {100 * frac_inc:.1f} % of the samples of a "
            "moving reference (the model's branches cannot be followed exactly)")
    if frac_clip > max_clipped:
        failures.append(
            f"the inverse saturates: its input is at the range limits or clipped at "
            f"{100 * frac_clip:.1f} % of the samples")
    if not track <= max_tracking_nrmse:
        failures.append(
            f"the model driven by its own inverse misses the reference (tracking error "
            f"{track:.3g} × the reference's std)")
    else:
        notes.append(
            f"simulated check: tracking error {track:.2e} × std, {100 * frac_inc:.1f} % "
            f"inconsistent, {100 * frac_clip:.1f} % clipped, over x in [{lo:g}, {hi:g}]")
    # 5. a constant reference after the moving one: the steady inverse must settle
    band = (hi - lo) / 65536.0
    hold = max(200, r.shape[0] // 5)
    r_hold = np.concatenate([r, np.full(hold, r[-1])])
    steady_comp = InverseCompensator(proc, input=number, sign_mode="consistent", u_min=lo,
                                     u_max=hi, u0=float(exc[0]), on_not_invertible="ignore",
                                     dead_band=band)
    u_hold = steady_comp.compensate(r_hold)[-(hold // 2):]
    steady_step = float(np.max(np.abs(np.diff(u_hold))))
    steady = steady_step <= band
    if not steady:
        failures.append(
            f"the steady inverse does not settle at a constant reference (input steps of "
            f"{steady_step:.3g} > one 16-bit step {band:.3g} after {hold // 2} samples)")
    else:
        notes.append(f"steady at a constant reference (input steps ≤ {steady_step:.2g})")
    ok = not failures
    return InvertibilityReport(ok, failures + notes, zeros, zmax, linear, min_gain,
                               sign_change, consistent, frac_inc, frac_clip, track, L,
                               (lo, hi), yr, steady, steady_step, tuple(failures))


def invertibility_accept(
    x_range: tuple[float, float], *, reject: bool = True, **options: Any
) -> Any:
    """An ``accept`` hook for :func:`~hystnarx.narx.search.structure_search`.

    It adds an ``invertible`` column (``"yes"`` / ``"no (<what failed>)"``, from
    :attr:`InvertibilityReport.short`) to the search table and, with ``reject=True``, makes
    the models with a negative verdict ineligible. ``options`` go to :func:`invertibility`
    (e.g. ``excitation=``).

    Examples
    --------
    >>> res = structure_search(u, y, accept=invertibility_accept((-5, 5)))  # doctest: +SKIP
    >>> print(res.table())                                                  # doctest: +SKIP
    """
    lo, hi = (float(v) for v in x_range)

    def accept(model: PolynomialNARX, row: Any) -> dict[str, Any]:
        rep = invertibility(model, x_range=(lo, hi), **options)
        return {"invertible": rep.short, "accept": rep.ok or not reject}

    return accept


def _fmt_zero(z: complex) -> str:
    if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
        return f"{z.real:.3g}"
    return f"{z.real:.3g}{z.imag:+.3g}j"


def check_invertible(
    model: PolynomialNARX,
    *,
    input: int | str,
    x_range: tuple[float, float] | None,
    action: str,
    stacklevel: int = 3,
) -> InvertibilityReport | None:
    """Warn (``action="warn"``), raise or ignore when the verdict is negative.

    Without a finite ``x_range`` only the range-free part is checked: the zeros of a model
    linear in the input (the structural instability of eq. 16's recursion). A law whose only
    failure is check 5 (it does not settle at a constant reference, e.g. eq. 13 without a
    dead band) is usable on moving references and is not warned about.
    """
    from .._validation import check_choice

    check_choice(action, "on_not_invertible", NOT_INVERTIBLE_ACTIONS)
    if action == "ignore" or model.n_inputs != 1:
        return None
    finite = x_range is not None and all(math.isfinite(v) for v in x_range)
    if finite:
        rep = invertibility(model, input=input, x_range=x_range)
        # a law that only fails to settle at constant references (check 5; eq. 13 itself)
        # is usable on moving references: reported, not warned about
        serious = [f for f in rep.failures if "does not settle" not in f]
        message = serious[0] if serious else None
    else:
        rep = None
        message = _structural_message(model, input)
    if message is None:
        return rep
    text = f"the inverse of this model is not usable: {message}"
    if action == "raise":
        raise NotInvertibleError(text)
    warnings.warn(text, NotInvertibleWarning, stacklevel=stacklevel)
    return rep


def _structural_message(model: PolynomialNARX, input: Any) -> str | None:
    try:
        law = derive_inverse(model, input, sign_mode="consistent", on_not_invertible="ignore")
    except NotInvertibleError:
        return None  # derive_inverse raises that itself
    proc, number, L = law.model, law.input, law.lead
    if not _is_linear_in_input(proc, number):
        return None
    gms = _gain_models(proc, number)
    top = max(gms)
    b = np.array([[gms[j].coefficients.sum() if j in gms else 0.0
                   for j in range(L, top + 1)]])
    zeros = _zeros_of(b)[0]
    if zeros.size and float(np.max(np.abs(zeros))) >= 1.0:
        return (f"unstable zero dynamics: the input polynomial has zeros "
                f"{', '.join(_fmt_zero(z) for z in zeros)} (|z| ≥ 1); the inverse's input "
                "would grow without bound")
    return None
