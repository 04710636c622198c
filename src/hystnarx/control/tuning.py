"""PID tuning on an identified transfer function (paper §IV-B–D, Table 2).

:func:`tune_pid` is a frequency-domain loop-shaping tuner in the spirit of MATLAB's
``pidtune`` (MathWorks documentation). For a crossover frequency ``ω_c`` and a target phase margin
``φ_m`` the controller must satisfy ``C(jω_c) P(jω_c) = −exp(jφ_m)``, i.e.

    |C(jω_c)| = 1/|P(jω_c)|,   ∠C(jω_c) = ψ = φ_m − 180° − ∠P(jω_c).

* P: one unknown, so ``ω_c`` is where ``ψ = 0``.
* PI (``C = K_p + K_i/s``, phase in (−90°, 0°]): exact,
  ``K_p = cos ψ/|P|``, ``K_i = −ω_c sin ψ/|P|``.
* PD, PID, PIDF: one extra unknown, fixed by the ratio ``α = T_i/T_d`` set by
  ``design_focus`` (balanced 4, i.e. a double real zero; disturbance-rejection 2.5;
  reference-tracking 8) and, for PIDF, the filter ``T_f = T_d/N`` (``N = 10``).

With ``crossover=None`` the crossover is the one that maximises the integral gain ``K_i``
(``K_p`` for P/PD) among those that meet the phase margin with a stable closed loop — this
lands within about 1 % of pidtune's default on MathWorks' example (its documentation).

When no crossover reaches the target (pure delays, relative-degree-0 plants, …), the
automatic search returns the best reachable stable design with ``info.target_met = False``
and a note with the achieved margins, instead of raising (see :func:`tune_pid`, Notes).

When a *fixed* crossover cannot reach the target (a PI can only lag, so it cannot reach 60°
where the plant's own phase margin is below 60°), the tuner does what reproduces pidtune's
documented example (1/(s+1)³, ω_c = 1: K_p = 2.83, K_i = 0.0495, PM 44°): it keeps
integral action but places the PI zero so that it costs only **1° of phase** at ``ω_c``
(``K_i/(K_p ω_c) = tan 1°``); the margin is then the best achievable minus 1°, and
``info.target_met`` is False with an explanatory ``info.note``.

:func:`margins` computes gain and phase margins numerically (dense log grid, root
refinement). Classic rules — :func:`simc`, :func:`amigo`, :func:`ziegler_nichols` — work
from a first-order-plus-dead-time (FOPDT) approximation (:func:`fopdt_approximation`) or
from the ultimate gain and period (:func:`ultimate_gain`).

All frequencies and times are in the time unit of the plant (rad/s or rad/sample).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal

import numpy as np
import scipy

from .._validation import check_choice, check_scalar
from ..errors import ConvergenceError, InputError
from ..limits import check_limit
from .pid import PIDGains
from .tf import TransferFunction, UnstablePlantWarning, _pade

_CONTROLLERS = ("P", "PI", "PD", "PID", "PIDF")
_FOCUS = {"balanced": 4.0, "disturbance-rejection": 2.5, "reference-tracking": 8.0}
_DEG = math.pi / 180.0
# Highest crossover times sample period, ω_c·h ≤ 0.5 rad (upper end of Åström & Wittenmark's
# rule of thumb ω_c h ≈ 0.15–0.5 for a controller running at the plant's sample rate).
_WC_H_MAX = 0.5


# ---------------------------------------------------------------------- margins
@dataclass(frozen=True)
class Margins:
    """Stability margins of an open loop ``L = C P``.

    Attributes
    ----------
    gain_margin : float
        ``1/|L(jω_pc)|`` at the phase crossover with the smallest margin (``inf`` if the
        phase never crosses −180°).
    gain_margin_db : float
        The same in dB.
    phase_margin : float
        ``180° + ∠L(jω_gc)`` (degrees) at the gain crossover with the smallest margin
        (``inf`` if ``|L|`` never crosses 1).
    gain_crossover : float
        ``ω_gc`` where the phase margin is taken (nan if none).
    phase_crossover : float
        ``ω_pc`` where the gain margin is taken (nan if none).
    gain_crossovers, phase_crossovers : tuple of float
        All crossings found.
    """

    gain_margin: float
    gain_margin_db: float
    phase_margin: float
    gain_crossover: float
    phase_crossover: float
    gain_crossovers: tuple[float, ...] = field(default=())
    phase_crossovers: tuple[float, ...] = field(default=())


def _as_tf(x: Any, name: str) -> TransferFunction:
    if isinstance(x, TransferFunction):
        return x
    if isinstance(x, (tuple, list)) and len(x) == 2:
        num = np.trim_zeros(np.atleast_1d(np.asarray(x[0], float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(x[1], float)), "f")
        if num.size > den.size:
            raise InputError(name, "is improper (numerator degree exceeds denominator degree)")
        return TransferFunction(num, den)
    raise InputError(name, f"must be a TransferFunction or (num, den), got {type(x).__name__}")


def _freq_range(tfs: list[TransferFunction]) -> tuple[float, float]:
    mags = []
    for g in tfs:
        for r in np.concatenate([g.poles, g.zeros]):
            if abs(r) > 0:
                mags.append(abs(r))
        if g.delay > 0:
            mags.append(1.0 / g.delay)
    if not mags:
        return 1e-3, 1e3
    return 1e-3 * min(mags), 1e3 * max(mags)


class _Loop:
    """Open loop as polynomials (allows an improper ideal PID times a plant)."""

    def __init__(self, num: np.ndarray, den: np.ndarray, delay: float = 0.0):
        self.num = np.asarray(num, float)
        self.den = np.asarray(den, float)
        self.delay = float(delay)

    def __call__(self, w: np.ndarray) -> np.ndarray:
        s = 1j * np.asarray(w, float)
        return np.polyval(self.num, s) / np.polyval(self.den, s) * np.exp(-self.delay * s)

    def closed_loop_stable(self) -> bool:
        """All closed-loop poles in the open left half plane (delay by a Padé approximant).

        With a delay the loop is a neutral system when ``L`` is biproper: it is stable only
        if also ``|L(∞)| < 1`` (an improper loop with a delay, ``|L| → ∞``, never is).
        """
        num = np.trim_zeros(self.num, "f")
        den = np.trim_zeros(self.den, "f")
        if num.size == 0:
            return bool(np.all(np.roots(den).real < 0)) if den.size > 1 else True
        if self.delay > 0:
            if num.size > den.size:
                return False
            if num.size == den.size and abs(num[0] / den[0]) >= 1.0 - 1e-9:
                return False
            pn, pd = _pade(self.delay, 6)
            num, den = np.polymul(num, pn), np.polymul(den, pd)
        char = np.polyadd(den, num)
        char = np.trim_zeros(char, "f")
        if char.size <= 1:
            return bool(char.size == 1 and char[0] != 0)
        if abs(char[0]) < 1e-14 * np.max(np.abs(char)):
            return False  # algebraic loop with 1 + L(∞) = 0
        return bool(np.all(np.roots(char).real < 0))


def _margins_loop(loop: _Loop, w_lo: float, w_hi: float, n: int = 4000) -> Margins:
    w = np.logspace(math.log10(w_lo), math.log10(w_hi), n)
    L = loop(w)
    mag = np.abs(L)
    if np.any(mag == 0):
        mag = np.maximum(mag, 1e-300)
    ph = np.unwrap(np.angle(L))
    logm = np.log(mag)

    def refine(f, i):
        a, b = math.log(w[i]), math.log(w[i + 1])
        try:
            x = scipy.optimize.brentq(lambda lw: f(math.exp(lw)), a, b, xtol=1e-13)
        except ValueError:
            x = 0.5 * (a + b)
        return math.exp(x)

    def f_mag(x):
        return float(np.log(abs(loop(np.array([x]))[0])))

    wg = [refine(f_mag, i) for i in np.flatnonzero(np.sign(logm[:-1]) != np.sign(logm[1:]))]
    # phase crossings of −180° + k·360°
    shifted = (ph + math.pi) / (2 * math.pi)
    k = np.floor(shifted)
    wp = []
    for i in np.flatnonzero(k[:-1] != k[1:]):
        level = max(k[i], k[i + 1]) * 2 * math.pi - math.pi
        ph0 = ph[i]

        def f_ph(x, level=level, ph0=ph0, wi=w[i]):
            val = np.angle(loop(np.array([x]))[0] / loop(np.array([wi]))[0]) + ph0
            return float(val - level)

        wp.append(refine(f_ph, i))
    pms = []
    for x in wg:
        a = np.angle(loop(np.array([x]))[0]) / _DEG
        pms.append((a + 180.0 + 180.0) % 360.0 - 180.0)
    if pms:
        j = int(np.argmin(pms))
        pm, wgc = float(pms[j]), float(wg[j])
    else:
        pm, wgc = math.inf, math.nan
    if wp:
        gms = [1.0 / abs(loop(np.array([x]))[0]) for x in wp]
        j = int(np.argmin(np.abs(np.log(gms))))
        gm, wpc = float(gms[j]), float(wp[j])
    else:
        gm, wpc = math.inf, math.nan
    gm_db = 20 * math.log10(gm) if math.isfinite(gm) else math.inf
    return Margins(gm, gm_db, pm, wgc, wpc, tuple(wg), tuple(wp))


def margins(loop: Any, plant: Any = None, *, w_range: tuple[float, float] | None = None
            ) -> Margins:
    """Gain and phase margins of an open loop.

    Parameters
    ----------
    loop : TransferFunction or (num, den) or PIDGains
        The open loop ``L``; or, with ``plant`` given, the controller ``C`` (a
        :class:`~hystnarx.control.pid.PIDGains` is accepted; an unfiltered derivative is
        allowed here).
    plant : TransferFunction, optional
        The plant ``P``; the loop is then ``C P``.
    w_range : (float, float), optional
        Frequency grid limits (rad per time unit); default from the poles, zeros and delay.

    Returns
    -------
    Margins
    """
    if plant is not None:
        p = _as_tf(plant, "plant")
        cn, cd = _controller_poly(loop) if isinstance(loop, PIDGains) else (
            _as_tf(loop, "loop").num, _as_tf(loop, "loop").den)
        lp = _Loop(np.polymul(cn, p.num), np.polymul(cd, p.den), p.delay)
        tfs = [p]
    else:
        g = _as_tf(loop, "loop")
        lp = _Loop(g.num, g.den, g.delay)
        tfs = [g]
    lo, hi = _freq_range(tfs) if w_range is None else w_range
    lo = check_scalar(lo, "w_range", positive=True)
    hi = check_scalar(hi, "w_range", positive=True)
    if hi <= lo:
        raise InputError("w_range", "upper limit must exceed the lower one")
    return _margins_loop(lp, lo, hi)


def _controller_poly(g: PIDGains) -> tuple[np.ndarray, np.ndarray]:
    """``C(s)`` numerator and denominator (an unfiltered PID is kept improper)."""
    kp, ki, kd, tf = g.kp, g.ki, g.kd, g.tf
    if kd > 0 and tf > 0:
        return np.array([kp * tf + kd, kp + ki * tf, ki]), np.array([tf, 1.0, 0.0])
    if ki > 0:
        return np.array([kd, kp, ki]), np.array([1.0, 0.0])
    return np.array([kd, kp]), np.array([1.0])


# ---------------------------------------------------------------------- tune_pid
@dataclass(frozen=True)
class TuningInfo:
    """What :func:`tune_pid` achieved.

    Attributes
    ----------
    controller : str
        Controller type.
    crossover : float
        Gain crossover ``ω_c`` (rad per plant time unit: rad/s or rad/sample).
    phase_margin : float
        Achieved phase margin (degrees), from :func:`margins` of the final loop.
    gain_margin : float
        Achieved gain margin (absolute; ``inf`` if unbounded).
    closed_loop_stable : bool
        All closed-loop poles in the open left half plane (delay by a Padé approximant).
    target_phase_margin : float
        Requested phase margin (degrees).
    target_met : bool
        Whether the achieved margin is within 0.5° of the target (or above it where noted).
    note : str
        Explanation when the target could not be met, empty otherwise.
    design_focus : str
        Requested design focus.
    ti_td_ratio : float
        ``T_i/T_d`` used for PID/PIDF (nan otherwise).
    time_unit : str
        Time unit of the plant and of the gains.
    """

    controller: str
    crossover: float
    phase_margin: float
    gain_margin: float
    closed_loop_stable: bool
    target_phase_margin: float
    target_met: bool
    note: str
    design_focus: str
    ti_td_ratio: float
    time_unit: str

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (JSON-ready)."""
        return asdict(self)


def _pidf_shape(x: float, alpha: float, n: float) -> complex:
    """``C(jω)/K_p`` of a PIDF with ``x = ω T_d``, ``T_i = α T_d``, ``T_f = T_d/N``."""
    return 1.0 - 1j / (alpha * x) + 1j * x / (1.0 + 1j * x / n)


class _Designer:
    def __init__(self, plant: TransferFunction, controller: str, pm: float, alpha: float,
                 n_filter: float):
        self.p = plant
        self.ctrl = controller
        self.pm = pm * _DEG
        self.alpha = alpha
        self.n = n_filter
        # maximal lead of the PIDF shape (phase rises, then falls because of the filter)
        if controller == "PIDF":
            xs = np.logspace(-4, math.log10(50 * n_filter), 4000)
            phs = np.angle(_pidf_shape(xs, alpha, n_filter))  # type: ignore[arg-type]
            i = int(np.argmax(phs))
            self.x_max, self.psi_max = float(xs[i]), float(phs[i])

    def plant_phase(self, w: np.ndarray) -> np.ndarray:
        """Continuous plant phase (rad) for ω > 0, from its zeros, poles and delay.

        Each factor ``jω − r`` with ``Re r < 0`` has a phase in (−90°, 90°) (continuous);
        with ``Re r > 0`` (right-half-plane zero) it is taken in [0°, 360°); a pole at the
        origin contributes −90°.
        """
        w = np.asarray(w, float)
        s = 1j * w[:, None]
        ph = -self.p.delay * w

        def contrib(roots):
            if roots.size == 0:
                return np.zeros(w.size)
            a = np.angle(s - roots[None, :])
            rhp = roots.real > 0
            a[:, rhp] = np.mod(a[:, rhp], 2 * math.pi)
            return a.sum(axis=1)

        return ph + contrib(self.p.zeros) - contrib(self.p.poles)

    def psi_range(self) -> tuple[float, float]:
        c = self.ctrl
        eps = 1e-6
        if c == "P":
            return 0.0, 0.0
        if c == "PI":
            return -math.pi / 2 + eps, 0.0
        if c == "PD":
            return 0.0, math.pi / 2 - eps
        if c == "PID":
            return -math.pi / 2 + eps, math.pi / 2 - eps
        return -math.pi / 2 + eps, self.psi_max - eps

    def gains(self, w: float, psi: float, pmag: float) -> PIDGains:
        unit = self.p.time_unit
        c = self.ctrl
        if c == "P":
            return PIDGains(1.0 / pmag, 0.0, 0.0, 0.0, unit)
        if c == "PI":
            return PIDGains(math.cos(psi) / pmag, -w * math.sin(psi) / pmag, 0.0, 0.0, unit)
        if c == "PD":
            return PIDGains(math.cos(psi) / pmag, 0.0, math.sin(psi) / (pmag * w), 0.0, unit)
        a = self.alpha
        if c == "PID":
            t = math.tan(psi)
            x = (a * t + math.sqrt(a * a * t * t + 4 * a)) / (2 * a)
            kp = math.cos(psi) / pmag
            td = x / w
            return PIDGains(kp, kp / (a * td), kp * td, 0.0, unit)
        # PIDF: solve ∠shape(x) = ψ on the rising branch
        x = scipy.optimize.brentq(
            lambda x: float(np.angle(_pidf_shape(x, a, self.n))) - psi, 1e-9, self.x_max,
            xtol=1e-14,
        )
        kp = 1.0 / (pmag * abs(_pidf_shape(x, a, self.n)))
        td = x / w
        return PIDGains(kp, kp / (a * td), kp * td, td / self.n, unit)

    def objective(self, g: PIDGains) -> float:
        return g.ki if self.ctrl in ("PI", "PID", "PIDF") else g.kp

    def loop(self, g: PIDGains) -> _Loop:
        cn, cd = _controller_poly(g)
        return _Loop(np.polymul(cn, self.p.num), np.polymul(cd, self.p.den), self.p.delay)


def tune_pid(
    plant: TransferFunction,
    *,
    controller: Literal["P", "PI", "PD", "PID", "PIDF"] = "PI",
    phase_margin: float = 60.0,
    crossover: float | None = None,
    design_focus: Literal["balanced", "reference-tracking", "disturbance-rejection"] = "balanced",
    n_filter: float = 10.0,
    w_max: float | None = None,
) -> tuple[PIDGains, TuningInfo]:
    """Tune a P/PI/PD/PID/PIDF controller on a transfer function, like MATLAB ``pidtune``.

    Parameters
    ----------
    plant : TransferFunction
        Stable (or integrating) proper plant, possibly with a delay; e.g. eq. 17 in samples.
    controller : {"P", "PI", "PD", "PID", "PIDF"}
        ``"PID"`` has an unfiltered derivative (as pidtune's ``'PID'``); ``"PIDF"`` adds
        the filter ``T_f = T_d / n_filter``.
    phase_margin : float
        Target phase margin in degrees (default 60°, pidtune's default).
    crossover : float, optional
        Fixed gain crossover (rad per plant time unit). Default: the crossover maximising
        the integral gain (module docstring).
    design_focus : {"balanced", "reference-tracking", "disturbance-rejection"}
        Sets ``T_i/T_d`` = 4, 8, 2.5 for PID/PIDF. No effect on P, PI, PD (noted in info).
    n_filter : float
        Derivative filter ratio ``N`` for PIDF.
    w_max : float, optional
        Highest admissible crossover of the automatic search. Default ``ω_c h ≤ 0.5``, i.e.
        0.5 rad/sample for a plant in samples and ``0.5 fs`` rad/s for a plant in seconds
        with ``fs`` set (the controller runs at the plant's sample rate); else unbounded.
        A derivative lets the integral gain grow with the crossover on plants of relative
        degree one (such as eq. 17), so this bound is then what sets the design
        (``info.note`` says so).

    Returns
    -------
    gains : PIDGains
        Parallel gains in the plant's time unit.
    info : TuningInfo
        Achieved crossover, margins, stability, ``target_met`` and ``note``.

    Notes
    -----
    The tuner always answers for a proper stable or integrating plant, as ``pidtune`` does.
    When no crossover below ``w_max`` meets the margin exactly (a pure delay, a
    relative-degree-0 plant, a near-integrator, …) it returns the best design it can reach
    (:func:`_best_reachable`: controller phase at its limit minus 1°, the largest-gain design
    whose margin reaches the target, else the one with the largest margin; if no design is
    stable at full gain, the gain is reduced to a 6 dB gain margin; a derivative that cannot
    help, as on a biproper loop with a delay, is dropped), with ``info.target_met = False``
    and ``info.note`` giving the achieved margins. Every returned design has a stable
    closed loop (closed-loop poles, the delay by a Padé approximant, and ``|L(∞)| < 1`` for
    a biproper loop with a delay).

    Raises
    ------
    InputError
        Unstable plant (pole with positive real part), improper plant, bad options.
    ConvergenceError
        Only if no stable closed loop exists in the design family at any crossover and any
        gain down to 1e-9 (e.g. a PI on a double integrator).
    """
    p = _as_tf(plant, "plant")
    check_limit(p.delay, "MAX_TF_DELAY", "plant", f"the delay (in {p.time_unit})")
    controller = check_choice(controller, "controller", _CONTROLLERS)
    design_focus = check_choice(design_focus, "design_focus", tuple(_FOCUS))
    pm = check_scalar(phase_margin, "phase_margin", positive=True, high=90.0)
    n_filter = check_scalar(n_filter, "n_filter", positive=True)
    poles = p.poles
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    if np.any(poles.real > 1e-9 * scale):
        raise InputError("plant", "has right-half-plane poles (unstable); tune_pid needs a "
                                  "stable or integrating plant")
    if np.all(p.num == 0):
        raise InputError("plant", "is identically zero")
    k_lead = p.num[np.flatnonzero(p.num)[0]]
    k_sign = p.dc_gain if p.den[-1] != 0 else k_lead
    if k_sign < 0 or (k_sign == 0 and k_lead < 0):
        # reverse acting: the design of −G with every gain negated has the same loop C·G
        gains, info = tune_pid(p * -1.0, controller=controller, phase_margin=phase_margin,
                               crossover=crossover, design_focus=design_focus,
                               n_filter=n_filter, w_max=w_max)
        note = "negative plant gain: reverse-acting gains (all ≤ 0)"
        return (replace(gains, kp=-gains.kp, ki=-gains.ki, kd=-gains.kd),
                replace(info, note=f"{info.note}; {note}" if info.note else note))
    alpha = _FOCUS[design_focus]
    d = _Designer(p, controller, pm, alpha, n_filter)
    lo, hi = _freq_range([p])
    full_lo, full_hi = lo, hi
    if w_max is None:
        if p.time_unit == "samples":
            w_max = _WC_H_MAX
        elif p.fs is not None:
            w_max = _WC_H_MAX * p.fs
    if w_max is not None:
        w_max = check_scalar(w_max, "w_max", positive=True)
        hi = w_max  # the admissible crossovers, even beyond the plant's own frequency range
        lo = min(lo, 1e-3 * hi)
    psi_lo, psi_hi = d.psi_range()
    notes: list[str] = []
    if controller in ("P", "PI", "PD") and design_focus != "balanced":
        notes.append(f"design_focus has no effect on a {controller} controller")

    def psi_needed(w: np.ndarray) -> np.ndarray:
        return d.pm - math.pi - d.plant_phase(w)

    full_hi_fn = lambda wc: max(full_hi, 100.0 * wc)  # noqa: E731
    fallback: dict[str, Any] = {}
    if crossover is not None:
        wc = check_scalar(crossover, "crossover", positive=True)
        pmag = float(abs(p.freqresp(np.array([wc]))[0]))
        if pmag == 0:
            raise InputError("crossover", "the plant has a zero there")
        psi = float(psi_needed(np.array([wc]))[0])
        if controller == "P":
            g = d.gains(wc, 0.0, pmag)
        elif psi > psi_hi or psi < psi_lo:
            if controller == "PI" and psi > psi_hi:
                psi_use = -1.0 * _DEG  # pidtune's behaviour: PI zero costing 1° at ω_c
                rule = "PI zero placed to cost 1° of phase at the crossover"
            elif psi > psi_hi:
                psi_use = psi_hi - 1.0 * _DEG
                rule = "maximal controller lead minus 1°"
            else:
                psi_use = psi_lo + 1.0 * _DEG
                rule = "maximal controller lag minus 1°"
            g = d.gains(wc, psi_use, pmag)
            notes.append(
                f"a phase margin of {pm:g}° is not reachable by a {controller} controller at "
                f"crossover {wc:g}; best achievable used ({rule})"
            )
        else:
            g = d.gains(wc, psi, pmag)
        if not d.loop(g).closed_loop_stable():
            scaled = _scaled_stable(d, g, full_lo, full_hi_fn(wc))
            if scaled is not None:
                g, kappa = scaled
                notes.append(f"the design at crossover {wc:g} gives an unstable closed loop; "
                             f"its gain is reduced by a factor {kappa:.3g} (gain margin 6 dB), "
                             "which moves the crossover")
    else:
        w = np.logspace(math.log10(lo), math.log10(hi), 600)
        found = _exact_design(d, p, w, psi_needed, psi_lo, psi_hi, pm, full_lo, full_hi_fn)
        if found is not None:
            wc, g = found
        else:
            found = _best_reachable(d, p, w, psi_needed, psi_lo, psi_hi, pm, full_lo,
                                    full_hi_fn)
            if found is None and controller in ("PD", "PID", "PIDF"):
                # the derivative cannot help (e.g. a biproper loop with a delay): drop it
                simpler = "P" if controller == "PD" else "PI"
                d2 = _Designer(p, simpler, pm, alpha, n_filter)
                lo2, hi2 = d2.psi_range()
                exact = _exact_design(d2, p, w, psi_needed, lo2, hi2, pm, full_lo,
                                      full_hi_fn)
                found = (*exact, {"kind": "exact"}) if exact is not None else _best_reachable(
                    d2, p, w, psi_needed, lo2, hi2, pm, full_lo, full_hi_fn)
                if found is not None:
                    found[2]["dropped"] = simpler
                    d = d2
            if found is None:
                raise ConvergenceError(
                    f"no stable closed loop found for a {controller} controller on this plant "
                    "(crossovers {lo:.3g}…{hi:.3g}, gains reduced down to 1e-9)".format(
                        lo=lo, hi=hi))
            wc, g, fallback = found
    lp = d.loop(g)
    m = _margins_loop(lp, full_lo, full_hi_fn(wc))
    met = abs(m.phase_margin - pm) <= 0.5
    limit = (f"w_max = {hi:g}" if w_max is not None else
             f"the top of the frequency grid ({hi:.3g}, 1000 × the fastest pole, zero or "
             "1/delay; set w_max)")
    if fallback:
        wc = m.gain_crossover if math.isfinite(m.gain_crossover) else wc
        notes.append(_fallback_note(fallback, controller, pm, m, met, limit))
    elif crossover is None and controller != "P" and wc >= 0.99 * hi:
        notes.append(f"the crossover is limited by {limit} (the integral gain would "
                     "keep growing beyond it)")
    stable = lp.closed_loop_stable()
    if crossover is not None and controller == "P" and not met:
        notes.append(f"a P controller fixes the margin at a given crossover "
                     f"({m.phase_margin:.1f}°)")
    if not stable:
        notes.append("the closed loop is unstable")
    if m.phase_margin > pm + 0.5 and crossover is not None and controller != "P":
        notes.append("phase margin exceeds the target (controller phase limit)")
    info = TuningInfo(
        controller=controller, crossover=float(wc), phase_margin=float(m.phase_margin),
        gain_margin=float(m.gain_margin), closed_loop_stable=stable, target_phase_margin=pm,
        target_met=bool(met and stable), note="; ".join(notes), design_focus=design_focus,
        ti_td_ratio=alpha if controller in ("PID", "PIDF") else math.nan,
        time_unit=p.time_unit,
    )
    return g, info


def _exact_design(d, p, w, psi_needed, psi_lo, psi_hi, pm, full_lo, full_hi_fn):
    """The design meeting the phase margin exactly that maximises the objective, or None."""
    psi = psi_needed(w)
    if d.ctrl == "P":
        s = np.flatnonzero(np.sign(psi[:-1]) != np.sign(psi[1:]))
        for i in s:
            wc = math.exp(scipy.optimize.brentq(
                lambda lw: float(psi_needed(np.array([math.exp(lw)]))[0]),
                math.log(w[i]), math.log(w[i + 1])))
            g = d.gains(wc, 0.0, float(abs(p.freqresp(np.array([wc]))[0])))
            lp = d.loop(g)
            if lp.closed_loop_stable() and abs(
                    _margins_loop(lp, full_lo, full_hi_fn(wc)).phase_margin - pm) <= 0.5:
                return wc, g
        return None
    pmag_all = np.abs(p.freqresp(w))
    feas = (psi > psi_lo) & (psi < psi_hi) & (pmag_all > 0)
    cand = []
    for i in np.flatnonzero(feas):
        g_i = d.gains(float(w[i]), float(psi[i]), float(pmag_all[i]))
        if d.loop(g_i).closed_loop_stable():
            cand.append((d.objective(g_i), i))
    cand.sort(reverse=True)
    for _, i in cand[:20]:
        j_lo, j_hi = max(i - 1, 0), min(i + 1, w.size - 1)
        a, b = math.log(w[j_lo]), math.log(w[j_hi])

        def negobj(lw):
            ww = math.exp(lw)
            ps = float(psi_needed(np.array([ww]))[0])
            if not psi_lo < ps < psi_hi:
                return 0.0
            gg = d.gains(ww, ps, float(abs(p.freqresp(np.array([ww]))[0])))
            return -d.objective(gg)

        res = scipy.optimize.minimize_scalar(negobj, bounds=(a, b), method="bounded",
                                             options={"xatol": 1e-10})
        wt = math.exp(float(res.x))
        pst = float(psi_needed(np.array([wt]))[0])
        if not psi_lo < pst < psi_hi:
            wt, pst = float(w[i]), float(psi[i])
        gt = d.gains(wt, pst, float(abs(p.freqresp(np.array([wt]))[0])))
        mt = _margins_loop(d.loop(gt), full_lo, full_hi_fn(wt))
        if d.loop(gt).closed_loop_stable() and mt.phase_margin >= pm - 0.5:
            return wt, gt
    return None


def _scaled(g: PIDGains, k: float) -> PIDGains:
    return PIDGains(g.kp * k, g.ki * k, g.kd * k, g.tf, g.time_unit)


def _scaled_stable(d, g, full_lo, full_hi, gm_min=2.0):
    """Largest gain reduction ``κ ≤ 1`` of ``g`` giving a stable loop with GM ≥ ``gm_min``.

    Halves the gain until the closed loop is stable, then sets the gain margin to
    ``gm_min`` (6 dB) when it is smaller (the gain margin scales as 1/κ). None if no
    κ ≥ 1e-9 stabilises the loop.
    """
    kappa = 1.0
    while kappa >= 1e-9:
        gk = _scaled(g, kappa)
        if d.loop(gk).closed_loop_stable():
            m = _margins_loop(d.loop(gk), full_lo, full_hi)
            if m.gain_margin < gm_min:
                k2 = kappa * m.gain_margin / gm_min
                g2 = _scaled(g, k2)
                if d.loop(g2).closed_loop_stable():
                    return g2, k2
            return gk, kappa
        kappa *= 0.5
    return None


def _best_reachable(d, p, w, psi_needed, psi_lo, psi_hi, pm, full_lo, full_hi_fn):
    """The best design when no crossover meets the phase margin exactly (as pidtune does).

    1. At every crossover of the grid the controller phase is clipped to its range minus 1°
       (the fixed-crossover rule); among the stable loops, those whose margin reaches the
       target give the one with the largest objective (``K_i``, or ``K_p`` for P/PD),
       otherwise the loop with the largest phase margin is kept.
    2. If none is stable, the gain of each design is reduced (halving, then to a 6 dB gain
       margin) and the stable design with the largest objective is kept.

    Every design kept has a gain margin of at least 6 dB (gain reduced otherwise).
    Returns ``(ω_c, gains, description)`` or None.
    """
    psi = psi_needed(w)
    pmag_all = np.abs(p.freqresp(w))
    eps = 1.0 * _DEG
    lo_c = psi_lo if d.ctrl == "P" else psi_lo + eps
    hi_c = psi_hi if d.ctrl == "P" else psi_hi - eps
    psi_use = np.clip(psi, lo_c, hi_c) if d.ctrl != "P" else np.zeros_like(psi)
    pm_pred = pm + (psi_use - psi) / _DEG  # margin at this crossover if it is the only one
    designs: list[tuple[int, PIDGains, bool]] = []
    for i in np.flatnonzero(pmag_all > 0):
        g_i = d.gains(float(w[i]), float(psi_use[i]), float(pmag_all[i]))
        designs.append((i, g_i, d.loop(g_i).closed_loop_stable()))
    stable = [(i, g) for i, g, ok in designs if ok]
    if stable:
        over = [(d.objective(g), i, g) for i, g in stable if pm_pred[i] >= pm - 0.5]
        over.sort(key=lambda t: t[0], reverse=True)
        for _, i, g in over[:20]:
            m = _margins_loop(d.loop(g), full_lo, full_hi_fn(w[i]))
            if m.phase_margin >= pm - 0.5:
                return _robust(d, float(w[i]), g, "over", full_lo, full_hi_fn)
        ranked = sorted(stable, key=lambda t: (pm_pred[t[0]], d.objective(t[1])), reverse=True)
        best = None
        for i, g in ranked[:20]:
            m = _margins_loop(d.loop(g), full_lo, full_hi_fn(w[i]))
            if best is None or m.phase_margin > best[0]:
                best = (m.phase_margin, i, g)
        _, i, g = best
        return _robust(d, float(w[i]), g, "best", full_lo, full_hi_fn)
    best = None
    seen = set()
    for i, g, _ in designs[:: max(1, len(designs) // 12)]:
        key = tuple(np.round(np.log([g.kp + 1e-300, g.ki + 1e-300, g.kd + 1e-300]), 6))
        if key in seen:
            continue
        seen.add(key)
        sc = _scaled_stable(d, g, full_lo, full_hi_fn(w[i]))
        if sc is not None and (best is None or d.objective(sc[0]) > best[0]):
            best = (d.objective(sc[0]), i, sc[0], sc[1])
    if best is None:
        return None
    _, i, g, kappa = best
    return float(w[i]), g, {"kind": "scaled", "kappa": kappa}


def _robust(d, wc, g, kind, full_lo, full_hi_fn):
    """Keep a fallback design only with a 6 dB gain margin (reduce its gain otherwise)."""
    sc = _scaled_stable(d, g, full_lo, full_hi_fn(wc))
    if sc is None:
        return None
    return wc, sc[0], {"kind": kind, "kappa": sc[1]}


def _fallback_note(fb: dict[str, Any], controller: str, pm: float, m: Margins, met: bool,
                   limit: str) -> str:
    parts = []
    if fb.get("dropped"):
        parts.append(f"no stable {controller} design with a derivative term exists on this "
                     f"plant, so the derivative gain is 0 (a {fb['dropped']} design)")
    if not met:
        what = (f"a phase margin of {pm:g}° is not reachable by a "
                f"{fb.get('dropped') or controller} controller")
        if fb["kind"] == "over":
            parts.append(f"{what} at crossovers below {limit}; the largest-gain design "
                         f"there has a phase margin of {m.phase_margin:.1f}° (above the "
                         f"target) and a gain margin of {m.gain_margin:.3g}")
        else:
            parts.append(f"{what}; best reachable: phase margin {m.phase_margin:.1f}°, gain "
                         f"margin {m.gain_margin:.3g}")
    if fb.get("kappa", 1.0) < 1.0:
        parts.append(f"gain reduced by a factor {fb['kappa']:.3g} for a stable loop with a "
                     "6 dB gain margin")
    return "; ".join(parts)


# ---------------------------------------------------------------------- classic rules
@dataclass(frozen=True)
class FOPDT:
    """First order plus dead time ``K exp(−L s)/(τ s + 1)`` (time unit of the source)."""

    gain: float
    time_constant: float
    delay: float
    time_unit: str = "s"

    def tf(self) -> TransferFunction:
        """As a :class:`TransferFunction`."""
        return TransferFunction([self.gain], [self.time_constant, 1.0], delay=self.delay,
                                time_unit=self.time_unit)


def fopdt_approximation(plant: TransferFunction) -> FOPDT:
    """FOPDT fitted by least squares to the plant's unit-step response.

    The step response is evaluated on a grid covering about five times the slowest time
    constant (plus the delay); ``K`` is the DC gain.
    """
    p = _as_tf(plant, "plant")
    if not p.is_stable:
        raise InputError("plant", "must be stable (poles with negative real part)")
    K = p.dc_gain
    if K == 0 or not math.isfinite(K):
        raise InputError("plant", "has zero or infinite DC gain; no FOPDT approximation")
    slow = 1.0 / float(np.min(np.abs(p.poles.real))) if p.order else 1.0
    t = np.linspace(0.0, p.delay + 8.0 * slow, 2000)
    y = p.step_response(t)

    def model(par):
        tau, L = par
        # exp of the clipped time only: before the delay a tiny tau would overflow
        return K * (1.0 - np.exp(-np.maximum(t - L, 0.0) / max(tau, 1e-12)))

    # start: delay at the 5 % crossing, tau from the 63 % crossing
    x = y / K
    L0 = float(t[np.argmax(x >= 0.05)])
    t63 = float(t[np.argmax(x >= 0.632)])
    tau0 = max(t63 - L0, t[1])
    sol = scipy.optimize.least_squares(lambda q: model(q) - y, [tau0, L0],
                                       bounds=([1e-9, 0.0], [np.inf, t[-1]]))
    return FOPDT(float(K), float(sol.x[0]), float(sol.x[1]), p.time_unit)


def _fopdt_args(model: Any, name: str = "model") -> FOPDT:
    if isinstance(model, FOPDT):
        return model
    if isinstance(model, TransferFunction):
        return fopdt_approximation(model)
    if isinstance(model, (tuple, list)) and len(model) == 3:
        K, tau, L = model
        return FOPDT(check_scalar(K, "K"), check_scalar(tau, "tau", positive=True),
                     check_scalar(L, "L", nonnegative=True))
    raise InputError(name, "must be a TransferFunction, an FOPDT or (K, tau, L)")


def simc(model: Any, *, tau_c: float | None = None, controller: Literal["PI", "PID"] = "PI",
         tau2: float | None = None) -> PIDGains:
    """Skogestad's SIMC rule (J. Process Control 13, 2003).

    PI on ``K e^{−θs}/(τ₁ s + 1)``: ``K_c = τ₁ / (K (τ_c + θ))``,
    ``τ_I = min(τ₁, 4 (τ_c + θ))``; PID on a second-order plus dead time with second time
    constant ``tau2`` (series form ``τ_D = τ₂``, converted to parallel gains).

    Parameters
    ----------
    model : TransferFunction, FOPDT or (K, tau, L)
        The plant or its FOPDT approximation.
    tau_c : float, optional
        Desired closed-loop time constant; default ``θ`` (the "tight" setting), required
        when the delay is zero.
    controller : {"PI", "PID"}
    tau2 : float, optional
        Second time constant for the PID rule (required for ``"PID"``).
    """
    f = _fopdt_args(model)
    controller = check_choice(controller, "controller", ("PI", "PID"))
    if f.gain == 0:
        raise InputError("model", "has zero gain")
    if tau_c is None:
        if f.delay == 0:
            raise InputError("tau_c", "is required when the delay is zero")
        tau_c = f.delay
    tau_c = check_scalar(tau_c, "tau_c", positive=True)
    kc = f.time_constant / (f.gain * (tau_c + f.delay))  # K < 0: reverse acting
    ti = min(f.time_constant, 4.0 * (tau_c + f.delay))
    if controller == "PI":
        return PIDGains(kc, kc / ti, 0.0, 0.0, f.time_unit)
    if tau2 is None:
        raise InputError("tau2", "is required for the SIMC PID rule")
    td = check_scalar(tau2, "tau2", positive=True)
    kp = kc * (1 + td / ti)
    return PIDGains(kp, kc / ti, kc * td, 0.0, f.time_unit)


def amigo(model: Any, *, controller: Literal["PI", "PID"] = "PI") -> PIDGains:
    """Åström–Hägglund AMIGO rules from an FOPDT model (delay must be > 0).

    PI: ``K_p = 0.15/K + (0.35 − Lτ/(L+τ)²) τ/(K L)``,
    ``T_i = 0.35 L + 13 L τ² / (τ² + 12 L τ + 7 L²)``.
    PID: ``K_p = (0.2 + 0.45 τ/L)/K``, ``T_i = (0.4 L + 0.8 τ) L / (L + 0.1 τ)``,
    ``T_d = 0.5 L τ / (0.3 L + τ)``.
    """
    f = _fopdt_args(model)
    controller = check_choice(controller, "controller", ("PI", "PID"))
    K, tau, L = f.gain, f.time_constant, f.delay  # K < 0: reverse-acting gains
    if L <= 0:
        raise InputError("model", "AMIGO needs a positive dead time")
    if controller == "PI":
        kp = 0.15 / K + (0.35 - L * tau / (L + tau) ** 2) * tau / (K * L)
        ti = 0.35 * L + 13 * L * tau**2 / (tau**2 + 12 * L * tau + 7 * L**2)
        return PIDGains(kp, kp / ti, 0.0, 0.0, f.time_unit)
    kp = (0.2 + 0.45 * tau / L) / K
    ti = (0.4 * L + 0.8 * tau) * L / (L + 0.1 * tau)
    td = 0.5 * L * tau / (0.3 * L + tau)
    return PIDGains(kp, kp / ti, kp * td, 0.0, f.time_unit)


def ultimate_gain(plant: TransferFunction) -> tuple[float, float]:
    """Ultimate gain ``K_u`` and period ``P_u`` (phase crossover of the plant).

    Raises
    ------
    InputError
        If the phase never reaches −180° (no finite ultimate gain).
    """
    p = _as_tf(plant, "plant")
    if p.is_stable and p.dc_gain < 0:  # reverse acting: K_u < 0
        ku, pu = ultimate_gain(p * -1.0)
        return -ku, pu
    m = margins(p)
    if not math.isfinite(m.gain_margin):
        n_rhp = int(np.sum(p.poles.real > 0))
        why = (f"; the plant has {n_rhp} right-half-plane pole(s), and the rule assumes a "
               "stable plant: use tune_pid") if n_rhp else ""
        raise InputError("plant", f"its phase never reaches −180°; no ultimate gain{why}")
    return m.gain_margin, 2 * math.pi / m.phase_crossover


def ziegler_nichols(model: Any, *, controller: Literal["P", "PI", "PID"] = "PID",
                    method: Literal["ultimate", "step"] = "ultimate") -> PIDGains:
    """Classic Ziegler–Nichols rules.

    ``"ultimate"`` (frequency response, needs a TransferFunction): P ``0.5 K_u``; PI
    ``0.45 K_u``, ``T_i = P_u/1.2``; PID ``0.6 K_u``, ``T_i = P_u/2``, ``T_d = P_u/8``.
    ``"step"`` (reaction curve, from the FOPDT): P ``τ/(K L)``; PI ``0.9 τ/(K L)``,
    ``T_i = L/0.3``; PID ``1.2 τ/(K L)``, ``T_i = 2 L``, ``T_d = L/2``.

    Warns
    -----
    UnstablePlantWarning
        ``"ultimate"`` on a plant with right-half-plane poles (the rule assumes a stable
        plant); the warning says whether the resulting closed loop is stable.
    """
    controller = check_choice(controller, "controller", ("P", "PI", "PID"))
    method = check_choice(method, "method", ("ultimate", "step"))
    if method == "ultimate":
        p = _as_tf(model, "model")
        ku, pu = ultimate_gain(p)
        unit = p.time_unit
        kp, ti, td = {"P": (0.5 * ku, math.inf, 0.0), "PI": (0.45 * ku, pu / 1.2, 0.0),
                      "PID": (0.6 * ku, pu / 2, pu / 8)}[controller]
        n_rhp = int(np.sum(p.poles.real > 0))
        if n_rhp:
            g = PIDGains(kp, 0.0 if math.isinf(ti) else kp / ti, kp * td, 0.0, unit)
            cn, cd = _controller_poly(g)
            ok = _Loop(np.polymul(cn, p.num), np.polymul(cd, p.den), p.delay
                       ).closed_loop_stable()
            warnings.warn(UnstablePlantWarning(
                f"the plant has {n_rhp} right-half-plane pole(s); the Ziegler–Nichols rule "
                f"assumes a stable plant; the resulting closed loop is "
                f"{'stable' if ok else 'UNSTABLE'}; prefer tune_pid or a model-based design"),
                stacklevel=2)
    else:
        f = _fopdt_args(model)
        if f.delay <= 0:
            raise InputError("model", "the step (reaction-curve) rule needs a positive delay")
        a = f.time_constant / (f.gain * f.delay)  # K < 0: reverse-acting gains
        L = f.delay
        unit = f.time_unit
        kp, ti, td = {"P": (a, math.inf, 0.0), "PI": (0.9 * a, L / 0.3, 0.0),
                      "PID": (1.2 * a, 2 * L, 0.5 * L)}[controller]
    return PIDGains(kp, 0.0 if math.isinf(ti) else kp / ti, kp * td, 0.0, unit)
