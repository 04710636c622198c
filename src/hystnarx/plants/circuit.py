"""The paper's electronic circuit with rate-independent hysteresis, as a simulated plant.

The schematic of the paper (Fig. 3) is not available; this module implements the
reconstruction of the paper's circuit from its Table 1 and eq. 17 (``docs/circuit.md`` has
the full discussion):

.. math::

    L_1 \\dot i_1 &= u - R_1 i_1 - v, \\\\
    C_1 \\dot v   &= i_1 - g(v), \\\\
    y &= H(s)\\,v, \\qquad H(s) = \\frac{b_1 s + b_0}{s^2 + a_1 s + a_0},

with the op-amp negative-impedance converter (NIC)

.. math::

    g(v) = \\frac{v - \\operatorname{sat}(K v)}{R_4}, \\qquad K = 1 + R_2/R_3,

where ``sat`` clips at ``±E_sat``. ``g`` is piecewise linear: inner slope
``G_a = (1 − K)/R_4 = −R_2/(R_3 R_4)``, outer slopes ``G_b = 1/R_4``, breakpoints
``±E_sat/K``. A general continuous piecewise-linear characteristic (slopes and breakpoints,
``g(0) = 0``) may be given instead.

Known from the paper: Table 1's component values, that the circuit is "roughly an RLC
circuit and an operational amplifier" with a negative-resistance topology (after Kennedy &
Chua), that ``R_1`` changes the loop shape, that a second-order RLC stage is cascaded, the
800 Hz sample rate and the 16-bit DAQ. Reconstructed (assumptions): the topology above; the
op-amp as an ideal NIC with output clipped at ``±E_sat`` (13.5 V on ±15 V rails); node ``v``
buffered by a unity-gain follower before the output stage (unbuffered, ``C_2`` would load
node ``v`` and make the loop rate dependent); the output ``y`` read without load. The roles
of ``R_5``, ``R_6``, ``R_7`` are unknown (perhaps a second NIC stage); they are kept as
fields but do not enter the equations.

Output stage. The ``"table1"`` preset uses Table 1's series ``R_8``–``L_2``–``C_2``:
``H(s) = 1/(L_2 C_2 s^2 + R_8 C_2 s + 1)`` (1.78 kHz, ζ ≈ 1.01, invisible at 800 Hz). The
``"paper-dynamics"`` preset keeps the hysteresis stage and replaces the output stage by the
paper's eq. 17 read with ``s`` in rad/sample and rescaled to seconds at ``fs = 800`` Hz:
``H(s) = (0.01592 f_s s + 0.05524 f_s^2)/(s^2 + 0.142 f_s s + 0.05544 f_s^2)`` (≈ 30 Hz,
ζ ≈ 0.30, DC gain 0.996). The coefficients are in seconds, so they do not change with the
sample rate of the plant.

Integration. The system is piecewise linear in ``x = (i_1, v, q, \\dot q/ω)`` (one affine
system per segment of ``g``; ``q`` is the output-stage state normalised to unit DC gain,
``ω = √a_0``) and stiff (``L_1/R_1 ≈ 1.4 µs``, ``R_1 C_1 ≈ 35 µs``) with an unstable
inner segment. For each segment the exact zero-order-hold discretisation
``x⁺ = Φ x + Γ (B u + c)`` (augmented matrix exponential) is precomputed for the substep
``h = T_s/n_sub`` and its dyadic fractions ``h/2^j``, ``j = 0..J``. A substep is taken with
the segment of its start; if the end lies in another segment the step is rejected and
retried with halves, bisecting down to ``h/2^J`` (≈ 2.4 ns by default), so the switching time
is located to within that resolution and the remaining part of the substep is completed in
the new segment with the same dyadic pieces. Away from switchings the scheme is exact up to
rounding; the error of a switching is of order ``|ΔG| |\\dot v| δ²/C_1`` (nanovolts). A
crossing of a breakpoint and back within one substep (``h = 156 µs`` by default) would go
unnoticed; the fast transients are overdamped, so this is not observed in practice.

The plant's reset state is a stable equilibrium at ``u = 0``: the lower branch by default
(``initial="lower"``), or the upper branch, or the (possibly unstable) origin.

Backlash topology (a variant, ``CircuitParameters(deadband=V_d)``, preset
``"diode-backlash"``): ``C_1`` charged from ``u`` through ``R_1`` in series with an
anti-parallel diode pair of forward voltage ``V_d``, ``C_1 dv/dt = dz(u − v)/R_1``, so ``v``
is a play (backlash) operator of half-width ``V_d``, switching at input reversals rather
than at the folds of a DC curve; the same kernel integrates it with the segment chosen on
``σ = v − u``. Its rest states at ``u = 0`` are ``v = ∓V_d`` ("lower"/"upper") or 0. It is
the nearest circuit whose hysteresis is of the kind eq. 13's structure models; it is not the
circuit the paper describes (see ``docs/circuit.md``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike
from scipy.linalg import expm

from .._validation import as_signal, check_choice, check_scalar
from ..errors import ConvergenceError, InputError
from .base import CompiledPlant, Plant
from .presets import DEFAULT_PRESET, PRESETS

__all__ = [
    "PRESETS",
    "CircuitParameters",
    "DCCharacteristic",
    "HystereticCircuit",
    "dc_characteristic",
    "equilibria",
    "simulate_radau",
]

#: Sample rate (Hz) at which the paper's eq. 17 is read in sample time.
PAPER_FS = 800.0

#: Dead band (V) of the ``"diode-backlash"`` preset: forward voltage of a Schottky pair.
BACKLASH_DEADBAND = 0.3

_COMPONENTS = ("R1", "R2", "R3", "R4", "R5", "R6", "R7", "R8", "L1", "L2", "C1", "C2", "E_sat")
_UNITS = {"R": "Ω", "L": "H", "C": "F", "E": "V"}


def _check_positive(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(name, f"must be a number, got {type(value).__name__}")
    v = float(value)
    if math.isnan(v):
        raise InputError(name, "is NaN")
    if not math.isfinite(v):
        raise InputError(name, f"must be finite, got {v}")
    if v <= 0:
        raise InputError(name, f"must be > 0 {_UNITS[name[0]]}, got {v:g}")
    return v


def _float_tuple(value: object, name: str) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(name, f"must be a sequence of numbers ({exc})") from None
    if not np.all(np.isfinite(arr)):
        raise InputError(name, "must contain only finite values")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class CircuitParameters:
    """Component values of the hysteretic circuit (SI units), validated.

    Parameters
    ----------
    R1, R2, R3, R4, R5, R6, R7, R8 : float
        Resistances in Ω (Table 1). ``R1`` is the input resistance (sets the loop width),
        ``R2``/``R3`` the NIC gain ``K = 1 + R2/R3``, ``R4`` the NIC feedback resistor,
        ``R8`` the output-stage series resistor. ``R5``–``R7`` are unknown in role and do
        not enter the model.
    L1, L2 : float
        Inductances in H.
    C1, C2 : float
        Capacitances in F.
    E_sat : float
        Op-amp output saturation in V (±E_sat).
    nic_gain : float or None
        Override of the NIC gain ``K`` (dimensionless, > 1 for a negative inner slope);
        ``None`` means ``1 + R2/R3``.
    pwl_slopes, pwl_breakpoints : sequence of float or None
        A general continuous piecewise-linear ``g(v)`` with ``g(0) = 0``: slopes in S
        (``len(pwl_breakpoints) + 1`` of them) and strictly increasing breakpoints in V.
        Both or neither; when given they replace ``(R4, K, E_sat)`` in ``g``.
    output_stage : (b1, b0, a1, a0) or None
        Output stage ``H(s) = (b1 s + b0)/(s² + a1 s + a0)`` with ``s`` in rad/s
        (``a1, a0 > 0``). ``None`` means the series R8–L2–C2:
        ``1/(L2 C2 s² + R8 C2 s + 1)``.
    deadband : float or None
        ``None`` (default): the NIC topology above. A value ``V_d > 0`` (V) selects the
        *backlash topology* (a variant, not the paper's described mechanism; see
        ``docs/circuit.md``): ``C1`` is charged from ``u`` through ``R1`` in series with an
        anti-parallel diode pair of forward voltage ``V_d`` (ideal piecewise-linear diodes,
        no leakage), ``C1 dv/dt = dz(u − v)/R1`` with ``dz(e) = e − V_d sign(e)`` for
        ``|e| > V_d`` and 0 inside; the NIC (``R2``–``R4``, ``E_sat``, ``nic_gain``,
        ``pwl_*``) and ``L1`` do not enter. With ``R1 C1`` ≪ the sample period, ``v`` is the
        play (backlash) operator of half-width ``V_d`` applied to ``u``.

    Raises
    ------
    InputError
        A component is zero, negative, NaN or infinite (the message names it), or the
        piecewise-linear characteristic or output stage is inconsistent.
    """

    R1: float = 3.5e3
    R2: float = 22e3
    R3: float = 3.3e3
    R4: float = 22e3
    R5: float = 330.0
    R6: float = 22e3
    R7: float = 330.0
    R8: float = 220.0
    L1: float = 5e-3
    L2: float = 9.7e-3
    C1: float = 10e-9
    C2: float = 0.82e-6
    E_sat: float = 13.5
    nic_gain: float | None = None
    pwl_slopes: tuple[float, ...] | None = field(default=None)
    pwl_breakpoints: tuple[float, ...] | None = field(default=None)
    output_stage: tuple[float, float, float, float] | None = None
    deadband: float | None = None

    def __post_init__(self) -> None:
        for name in _COMPONENTS:
            object.__setattr__(self, name, _check_positive(getattr(self, name), name))
        if self.nic_gain is not None:
            object.__setattr__(
                self, "nic_gain", check_scalar(self.nic_gain, "nic_gain", positive=True)
            )
        if (self.pwl_slopes is None) != (self.pwl_breakpoints is None):
            raise InputError("pwl_slopes", "pwl_slopes and pwl_breakpoints go together")
        if self.pwl_slopes is not None:
            slopes = _float_tuple(self.pwl_slopes, "pwl_slopes")
            bps = _float_tuple(self.pwl_breakpoints, "pwl_breakpoints")
            if len(bps) < 1:
                raise InputError("pwl_breakpoints", "needs at least one breakpoint")
            if len(slopes) != len(bps) + 1:
                raise InputError(
                    "pwl_slopes",
                    f"needs len(pwl_breakpoints) + 1 = {len(bps) + 1} values, got {len(slopes)}",
                )
            if np.any(np.diff(bps) <= 0):
                raise InputError("pwl_breakpoints", "must be strictly increasing")
            object.__setattr__(self, "pwl_slopes", slopes)
            object.__setattr__(self, "pwl_breakpoints", bps)
        if self.output_stage is not None:
            st = _float_tuple(self.output_stage, "output_stage")
            if len(st) != 4:
                raise InputError("output_stage", f"needs (b1, b0, a1, a0), got {len(st)} values")
            b1, b0, a1, a0 = st
            if a1 <= 0 or a0 <= 0:
                raise InputError("output_stage", "needs a1 > 0 and a0 > 0 (a stable stage)")
            if b1 == 0 and b0 == 0:
                raise InputError("output_stage", "numerator is zero")
            object.__setattr__(self, "output_stage", st)
        if self.deadband is not None:
            object.__setattr__(
                self, "deadband", check_scalar(self.deadband, "deadband", positive=True)
            )

    # ------------------------------------------------------------------ construction
    @classmethod
    def preset(cls, name: str) -> CircuitParameters:
        """Return the parameters of a named preset (see :data:`PRESETS`).

        ``"table1"``: Table 1's values. ``"paper-dynamics"``: Table 1's hysteresis stage
        with the output stage of eq. 17 read in sample time at 800 Hz. ``"diode-backlash"``:
        the backlash topology (``deadband`` = :data:`BACKLASH_DEADBAND`, Table 1's ``R1`` and
        ``C1``) with the output stage of ``"paper-dynamics"``.
        """
        check_choice(name, "preset", tuple(PRESETS))
        if name == "table1":
            return cls()
        fs = PAPER_FS
        eq17 = (0.01592 * fs, 0.05524 * fs**2, 0.142 * fs, 0.05544 * fs**2)
        if name == "diode-backlash":
            return cls(output_stage=eq17, deadband=BACKLASH_DEADBAND)
        return cls(output_stage=eq17)

    def replace(self, **changes: object) -> CircuitParameters:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ derived values
    @property
    def topology(self) -> str:
        """``"nic"`` (the reconstruction) or ``"backlash"`` (``deadband`` given)."""
        return "nic" if self.deadband is None else "backlash"

    @property
    def gain(self) -> float:
        """NIC gain ``K`` (dimensionless)."""
        return 1.0 + self.R2 / self.R3 if self.nic_gain is None else float(self.nic_gain)

    @property
    def breakpoints(self) -> np.ndarray:
        """Breakpoints of ``g`` in V (``±E_sat/K`` unless a general PWL is given)."""
        if self.pwl_breakpoints is not None:
            return np.array(self.pwl_breakpoints)
        bp = self.E_sat / self.gain
        return np.array([-bp, bp])

    @property
    def slopes(self) -> np.ndarray:
        """Slopes of ``g`` in S, one per segment (``1/R4, (1 − K)/R4, 1/R4`` by default)."""
        if self.pwl_slopes is not None:
            return np.array(self.pwl_slopes)
        return np.array([1.0, 1.0 - self.gain, 1.0]) / self.R4

    @property
    def offsets(self) -> np.ndarray:
        """Offsets ``c_s`` in A with ``g(v) = G_s v + c_s`` on segment ``s`` (``g(0) = 0``)."""
        bps, slopes = self.breakpoints, self.slopes
        c = np.zeros(slopes.size)
        s0 = int(np.searchsorted(bps, 0.0, side="right"))
        for s in range(s0 + 1, slopes.size):
            c[s] = c[s - 1] + (slopes[s - 1] - slopes[s]) * bps[s - 1]
        for s in range(s0 - 1, -1, -1):
            c[s] = c[s + 1] + (slopes[s + 1] - slopes[s]) * bps[s]
        return c

    @property
    def output_coefficients(self) -> tuple[float, float, float, float]:
        """``(b1, b0, a1, a0)`` of the output stage, ``s`` in rad/s."""
        if self.output_stage is not None:
            return self.output_stage  # type: ignore[return-value]
        lc = self.L2 * self.C2
        return (0.0, 1.0 / lc, self.R8 / self.L2, 1.0 / lc)

    @property
    def output_dc_gain(self) -> float:
        """DC gain ``H(0) = b0/a0`` of the output stage."""
        _, b0, _, a0 = self.output_coefficients
        return b0 / a0

    def nic_current(self, v: ArrayLike) -> np.ndarray:
        """``g(v)`` in A for node voltages ``v`` in V (vectorised)."""
        v = np.asarray(v, dtype=np.float64)
        seg = np.searchsorted(self.breakpoints, v, side="right")
        return self.slopes[seg] * v + self.offsets[seg]


# ---------------------------------------------------------------------- linear systems
def _segment_system(p: CircuitParameters) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Per-segment ``A_s`` (n_seg, 4, 4), ``B_s`` (n_seg, 4), ``c_s`` (n_seg, 4), omega.

    State ``x = (i1, v, q, q'/ω)``; ``q'' + a1 q' + a0 q = a0 v``; ``y = C x``.
    NIC topology: segments of ``g(v)``. Backlash topology: segments of ``σ = v − u``
    (``σ < −V_d``: charging, dead band, ``σ > V_d``: discharging); ``i1`` is not a state
    there (its row is zero and it stays 0).
    """
    _, _, a1, a0 = p.output_coefficients
    w = math.sqrt(a0)
    if p.topology == "backlash":
        rc = p.R1 * p.C1
        G = np.array([1.0, 0.0, 1.0]) / rc
        off = np.array([-p.deadband, 0.0, p.deadband]) / rc
    else:
        G = p.slopes / p.C1
        off = -p.offsets / p.C1
    n = G.size
    A = np.zeros((n, 4, 4))
    B = np.zeros((n, 4))
    c = np.zeros((n, 4))
    for s in range(n):
        if p.topology == "backlash":
            B[s, 1] = G[s]
        else:
            A[s, 0, 0] = -p.R1 / p.L1
            A[s, 0, 1] = -1.0 / p.L1
            A[s, 1, 0] = 1.0 / p.C1
            B[s, 0] = 1.0 / p.L1
        A[s, 1, 1] = -G[s]
        A[s, 2, 3] = w
        A[s, 3, 1] = w
        A[s, 3, 2] = -w
        A[s, 3, 3] = -a1
        c[s, 1] = off[s]
    return A, B, c, w


def _switching(p: CircuitParameters) -> tuple[np.ndarray, float]:
    """Breakpoints of the switching variable ``σ = v − a u`` and the coefficient ``a``."""
    if p.topology == "backlash":
        return np.array([-p.deadband, p.deadband]), 1.0
    return p.breakpoints, 0.0


def _output_vector(p: CircuitParameters) -> np.ndarray:
    b1, b0, _, a0 = p.output_coefficients
    w = math.sqrt(a0)
    return np.array([0.0, 0.0, b0 / a0, b1 * w / a0])


class Equilibrium(NamedTuple):
    """A DC equilibrium: node voltage ``v`` (V), full state, output ``y`` (V), stability."""

    v: float
    state: np.ndarray
    y: float
    stable: bool


def equilibria(params: CircuitParameters, u: float = 0.0) -> list[Equilibrium]:
    """All DC equilibria of the circuit for a constant input ``u`` (V), sorted by ``v``.

    On segment ``s`` the equilibrium solves ``u = v + R1 (G_s v + c_s)``; stability from
    the eigenvalues of the segment's state matrix. For the backlash topology every
    ``v`` with ``|u − v| ≤ deadband`` is a (neutrally stable) equilibrium; the two ends of
    that band, ``v = u ∓ deadband``, are returned, marked stable.
    """
    u = check_scalar(u, "u")
    if params.topology == "backlash":
        return [_rest(params, u + d) for d in (-params.deadband, params.deadband)]
    A, B, c, _ = _segment_system(params)
    bps = params.breakpoints
    edges = np.concatenate([[-np.inf], bps, [np.inf]])
    Cy = _output_vector(params)
    out = []
    for s, (G, cs) in enumerate(zip(params.slopes, params.offsets, strict=True)):
        den = 1.0 + params.R1 * G
        if den == 0.0:
            continue
        v = (u - params.R1 * cs) / den
        if not (edges[s] <= v <= edges[s + 1]):
            continue
        if any(abs(v - e.v) < 1e-12 for e in out):
            continue
        x = np.linalg.solve(A[s], -(B[s] * u + c[s]))
        stable = bool(np.all(np.linalg.eigvals(A[s]).real < 0))
        out.append(Equilibrium(float(v), x, float(Cy @ x), stable))
    return sorted(out, key=lambda e: e.v)


def _rest(p: CircuitParameters, v: float) -> Equilibrium:
    """The backlash topology at rest with node voltage ``v`` (output stage settled)."""
    x = np.array([0.0, v, v, 0.0])
    return Equilibrium(float(v), x, float(_output_vector(p) @ x), True)


class DCCharacteristic(NamedTuple):
    """DC driving-point characteristic of the hysteresis stage.

    Attributes
    ----------
    v : ndarray
        Node voltages (V) at which the curve is evaluated.
    u : ndarray
        Input voltage ``u = v + R1 g(v)`` (V) that holds ``v`` in equilibrium.
    y : ndarray
        DC output ``H(0) v`` (V).
    fold_v, fold_u : ndarray
        Fold points (where ``du/dv`` changes sign): node voltage and input (V).
    window : tuple of float or None
        ``(u_low, u_high)`` spanned by the fold points, the bistable window (V); ``None``
        when ``u(v)`` is monotone (no hysteresis).
    segment_slopes : ndarray
        ``du/dv = 1 + R1 G_s`` per segment (dimensionless).
    band : float
        Half-width (V) of the band ``|u − v| ≤ band`` of equilibria around the curve: 0 for
        the NIC topology, ``deadband`` for the backlash topology (whose curve is the band's
        centre line ``u = v``, without folds: its hysteresis is the band, not a fold).
    """

    v: np.ndarray
    u: np.ndarray
    y: np.ndarray
    fold_v: np.ndarray
    fold_u: np.ndarray
    window: tuple[float, float] | None
    segment_slopes: np.ndarray
    band: float = 0.0

    @property
    def bistable(self) -> bool:
        """Whether the curve is S-shaped (multi-valued in ``u``)."""
        return self.window is not None


def dc_characteristic(
    params: CircuitParameters | None = None,
    *,
    v_range: tuple[float, float] | None = None,
    n_points: int = 2001,
) -> DCCharacteristic:
    """DC curve ``u(v) = v + R1 g(v)`` of the hysteresis stage, its folds and bistable window.

    Parameters
    ----------
    params : CircuitParameters, optional
        Defaults to the :data:`DEFAULT_PRESET` (the hysteresis stage is the same in every
        preset).
    v_range : (float, float), optional
        Node-voltage range in V; default twice the outermost breakpoint.
    n_points : int
        Number of evaluation points.

    Returns
    -------
    DCCharacteristic
        For Table 1 (``R1 = 3.5 kΩ``) the curve is S-shaped with window ≈ ±0.107 V; for
        ``R1 < R3 R4/R2 = 3.3 kΩ`` it is monotone.
    """
    p = CircuitParameters.preset(DEFAULT_PRESET) if params is None else params
    n_points = check_scalar(n_points, "n_points", integer=True, low=2)
    bps = p.breakpoints if p.topology == "nic" else np.array([5.0 * p.deadband])
    if v_range is None:
        span = 2.0 * float(np.max(np.abs(bps)))
        v_range = (-span, span)
    try:
        lo, hi = v_range
    except (TypeError, ValueError):
        raise InputError("v_range", f"must be a pair (low, high), got {v_range!r}") from None
    lo = check_scalar(lo, "v_range")
    hi = check_scalar(hi, "v_range")
    if hi <= lo:
        raise InputError("v_range", f"must be increasing, got {v_range}")
    v = np.linspace(lo, hi, n_points)
    if p.topology == "backlash":
        empty = np.zeros(0)
        return DCCharacteristic(v, v.copy(), p.output_dc_gain * v, empty, empty, None,
                                np.ones(1), float(p.deadband))
    u = v + p.R1 * p.nic_current(v)
    slope = 1.0 + p.R1 * p.slopes
    fold = np.nonzero(np.sign(slope[:-1]) * np.sign(slope[1:]) < 0)[0]
    fold_v = bps[fold]
    fold_u = fold_v + p.R1 * p.nic_current(fold_v)
    window = (float(fold_u.min()), float(fold_u.max())) if fold.size else None
    return DCCharacteristic(v, u, p.output_dc_gain * v, fold_v, fold_u, window, slope)


# ---------------------------------------------------------------------- compiled kernel
# parameter vector layout
_P_NSEG, _P_LEVELS, _P_NSUB, _P_CY2, _P_CY3, _P_SIGMA_U = range(6)
_P_BPS = 6


def _build_tables(p: CircuitParameters, fs: float, n_sub: int, levels: int) -> np.ndarray:
    A, B, c, _ = _segment_system(p)
    n_seg = A.shape[0]
    h = 1.0 / (fs * n_sub)
    phi = np.empty((n_seg, levels + 1, 4, 4))
    du = np.empty((n_seg, levels + 1, 4))
    dc = np.empty((n_seg, levels + 1, 4))
    aug = np.zeros((6, 6))
    for s in range(n_seg):
        aug[:4, :4] = A[s]
        aug[:4, 4] = B[s]
        aug[:4, 5] = c[s]
        for j in range(levels + 1):
            e = expm(aug * (h / 2.0**j))
            phi[s, j] = e[:4, :4]
            du[s, j] = e[:4, 4]
            dc[s, j] = e[:4, 5]
    cy = _output_vector(p)
    bps, a_u = _switching(p)
    head = np.array([n_seg, levels, n_sub, cy[2], cy[3], a_u], dtype=np.float64)
    return np.concatenate([head, bps, phi.ravel(), du.ravel(), dc.ravel()])


@njit(cache=True)
def _segment(params, n_bp, v):  # pragma: no cover - compiled
    s = 0
    for i in range(n_bp):
        if v >= params[_P_BPS + i]:
            s += 1
    return s


@njit(cache=True)
def circuit_step(params, state, u):  # pragma: no cover - compiled
    """Advance ``state = (i1, v, q, q'/ω)`` by one sample with ``u`` held; return ``y``.

    The segment is that of ``σ = v − a u`` (``a = params[_P_SIGMA_U]``: 0 for the NIC
    topology, 1 for the backlash topology), constant ``u`` over the sample.
    """
    n_seg = int(params[_P_NSEG])
    levels = int(params[_P_LEVELS])
    n_sub = int(params[_P_NSUB])
    n_bp = n_seg - 1
    per = levels + 1
    off_phi = _P_BPS + n_bp
    off_du = off_phi + n_seg * per * 16
    off_dc = off_du + n_seg * per * 4
    full = 1 << levels
    su = params[_P_SIGMA_U] * u
    x0 = state[0]
    x1 = state[1]
    x2 = state[2]
    x3 = state[3]
    for _ in range(n_sub):
        pos = 0
        jmin = 0
        while pos < full:
            # level of the largest dyadic piece aligned at pos
            if pos == 0:
                j = 0
            else:
                low = pos & (-pos)
                j = levels
                while low > 1:
                    low >>= 1
                    j -= 1
            if j < jmin:
                j = jmin
            s = _segment(params, n_bp, x1 - su)
            k = s * per + j
            o = off_phi + k * 16
            d = off_du + k * 4
            e = off_dc + k * 4
            y0 = (params[o] * x0 + params[o + 1] * x1 + params[o + 2] * x2
                  + params[o + 3] * x3 + params[d] * u + params[e])
            y1 = (params[o + 4] * x0 + params[o + 5] * x1 + params[o + 6] * x2
                  + params[o + 7] * x3 + params[d + 1] * u + params[e + 1])
            if j < levels and _segment(params, n_bp, y1 - su) != s:
                jmin = j + 1  # a switching inside this piece: bisect
                continue
            y2 = (params[o + 8] * x0 + params[o + 9] * x1 + params[o + 10] * x2
                  + params[o + 11] * x3 + params[d + 2] * u + params[e + 2])
            y3 = (params[o + 12] * x0 + params[o + 13] * x1 + params[o + 14] * x2
                  + params[o + 15] * x3 + params[d + 3] * u + params[e + 3])
            x0 = y0
            x1 = y1
            x2 = y2
            x3 = y3
            pos += 1 << (levels - j)
            jmin = 0
    state[0] = x0
    state[1] = x1
    state[2] = x2
    state[3] = x3
    return params[_P_CY2] * x2 + params[_P_CY3] * x3


class HystereticCircuit(Plant):
    """The hysteretic circuit of the paper (reconstruction, see module docstring) as a Plant.

    Parameters
    ----------
    params : CircuitParameters, optional
        Component values; when given it takes precedence over ``preset``.
    preset : str
        Name of a preset in :data:`PRESETS` (default :data:`DEFAULT_PRESET`).
    fs : float
        Sample rate in Hz (input held by a zero-order hold over each period).
    initial : {"lower", "upper", "origin"}
        Reset state: the stable equilibrium at ``u = 0`` with the lowest / highest node
        voltage, or the origin (an unstable equilibrium when the curve is S-shaped).
    substeps : int
        Substeps per sample period (exact per-segment discretisation on each).
    refine_levels : int
        Bisection depth for locating a segment switching: resolution
        ``1/(fs · substeps · 2**refine_levels)`` s.

    Attributes
    ----------
    params : CircuitParameters
    fs : float
        Sample rate in Hz.
    """

    def __init__(
        self,
        params: CircuitParameters | None = None,
        *,
        preset: str = DEFAULT_PRESET,
        fs: float = 800.0,
        initial: str = "lower",
        substeps: int = 8,
        refine_levels: int = 16,
    ) -> None:
        super().__init__()
        if params is None:
            params = CircuitParameters.preset(preset)
        elif not isinstance(params, CircuitParameters):
            raise InputError("params", f"must be CircuitParameters, got {type(params).__name__}")
        self.params = params
        self.fs = check_scalar(fs, "fs", positive=True)
        self.initial = check_choice(initial, "initial", ("lower", "upper", "origin"))
        self.substeps = check_scalar(substeps, "substeps", integer=True, low=1, high=1024)
        self.refine_levels = check_scalar(
            refine_levels, "refine_levels", integer=True, low=0, high=40
        )
        self._table = _build_tables(params, self.fs, self.substeps, self.refine_levels)
        self._x0, self._y0 = _initial_state(params, self.initial)

    def compiled(self) -> CompiledPlant:
        """Compiled step :func:`circuit_step`, its tables and a fresh reset state."""
        return CompiledPlant(circuit_step, self._table, self._x0.copy(), self._y0)

    @property
    def initial_state(self) -> np.ndarray:
        """Reset state ``(i1 [A], v [V], q [V], q'/ω [V])`` (a copy)."""
        return self._x0.copy()

    def physical_state(self, state: ArrayLike) -> dict[str, float]:
        """Map a kernel state to ``i1`` (A), ``v`` (V), ``q`` (V), ``dq/dt`` (V/s), ``y`` (V)."""
        x = as_signal(state, "state")
        if x.size != 4:
            raise InputError("state", f"needs 4 values, got {x.size}")
        w = math.sqrt(self.params.output_coefficients[3])
        y = float(_output_vector(self.params) @ x)
        return {"i1": x[0], "v": x[1], "q": x[2], "dq": x[3] * w, "y": y}

    def __repr__(self) -> str:
        return f"HystereticCircuit(fs={self.fs:g}, initial={self.initial!r}, params={self.params})"


def _initial_state(p: CircuitParameters, initial: str) -> tuple[np.ndarray, float]:
    if initial == "origin":
        return np.zeros(4), 0.0
    eqs = [e for e in equilibria(p, 0.0) if e.stable]
    if not eqs:
        return np.zeros(4), 0.0
    e = eqs[0] if initial == "lower" else eqs[-1]
    return e.state.astype(np.float64), float(_output_vector(p) @ e.state)


# ---------------------------------------------------------------------- reference solver
def simulate_radau(
    u: ArrayLike,
    params: CircuitParameters | None = None,
    *,
    fs: float = 800.0,
    initial: str = "lower",
    rtol: float = 1e-9,
    atol: float = 1e-12,
) -> np.ndarray:
    """Reference simulation with ``scipy.integrate.solve_ivp(method="Radau")``.

    Integrates the circuit equations in physical form (``i1, v``, and for the R8–L2–C2
    stage ``i2, y``; otherwise the controllable canonical form of ``H(s)``), one sample
    interval at a time with ``u`` held, and returns ``y`` at the sample instants with the
    convention of :class:`~hystnarx.plants.base.Plant` (``y[0]`` = reset output). Slow
    (Python right-hand side); meant for tests and benchmarks.

    Parameters
    ----------
    u : array_like
        Input in V.
    params : CircuitParameters, optional
        Defaults to the ``"table1"`` preset.
    fs : float
        Sample rate in Hz.
    initial : {"lower", "upper", "origin"}
        Initial equilibrium (as in :class:`HystereticCircuit`).
    rtol, atol : float
        Tolerances of the solver; ``atol`` is in V for voltages and scaled by ``1/R1`` for
        currents.
    """
    from scipy.integrate import solve_ivp

    p = CircuitParameters() if params is None else params
    u = as_signal(u, "u")
    fs = check_scalar(fs, "fs", positive=True)
    rtol = check_scalar(rtol, "rtol", positive=True)
    atol = check_scalar(atol, "atol", positive=True)
    x0, _ = _initial_state(p, check_choice(initial, "initial", ("lower", "upper", "origin")))
    b1, b0, a1, a0 = p.output_coefficients
    w = math.sqrt(a0)
    physical = p.output_stage is None
    backlash = p.topology == "backlash"
    bps, slopes, offs = p.breakpoints, p.slopes, p.offsets
    if backlash:
        bps, _ = _switching(p)
        slopes = np.array([1.0, 0.0, 1.0]) / p.R1
        offs = np.array([-p.deadband, 0.0, p.deadband]) / p.R1
    if physical:
        # (i1, v, i2, y); kernel q = y, q'/ω = i2/(C2 ω)
        z = np.array([x0[0], x0[1], x0[3] * p.C2 * w, x0[2]])
        scale = np.array([atol / p.R1, atol, atol / p.R8, atol])
    else:
        # (i1, v, z1, z2): z1' = z2, z2' = v − a1 z2 − a0 z1, y = b0 z1 + b1 z2
        z = np.array([x0[0], x0[1], x0[2] / a0, x0[3] * w / a0])
        scale = np.array([atol / p.R1, atol, atol / a0, atol * w / a0])

    def rhs(t, x, uk):
        if backlash:  # C1 dv/dt = dz(u − v)/R1; i1 is not a state
            s = int(np.searchsorted(bps, x[1] - uk, side="right"))
            di1 = 0.0
            dv = (slopes[s] * (uk - x[1]) + offs[s]) / p.C1
        else:
            s = int(np.searchsorted(bps, x[1], side="right"))
            g = slopes[s] * x[1] + offs[s]
            di1 = (uk - p.R1 * x[0] - x[1]) / p.L1
            dv = (x[0] - g) / p.C1
        if physical:
            return np.array([di1, dv, (x[1] - p.R8 * x[2] - x[3]) / p.L2, x[2] / p.C2])
        return np.array([di1, dv, x[3], x[1] - a1 * x[3] - a0 * x[2]])

    def jac(t, x, uk):
        J = np.zeros((4, 4))
        if backlash:
            s = int(np.searchsorted(bps, x[1] - uk, side="right"))
        else:
            s = int(np.searchsorted(bps, x[1], side="right"))
            J[0, 0] = -p.R1 / p.L1
            J[0, 1] = -1.0 / p.L1
            J[1, 0] = 1.0 / p.C1
        J[1, 1] = -slopes[s] / p.C1
        if physical:
            J[2, 1] = 1.0 / p.L2
            J[2, 2] = -p.R8 / p.L2
            J[2, 3] = -1.0 / p.L2
            J[3, 2] = 1.0 / p.C2
        else:
            J[2, 3] = 1.0
            J[3, 1] = 1.0
            J[3, 2] = -a0
            J[3, 3] = -a1
        return J

    def out(x):
        return x[3] if physical else b0 * x[2] + b1 * x[3]

    ts = 1.0 / fs
    y = np.empty(u.size)
    y[0] = out(z)
    for k in range(u.size - 1):
        sol = solve_ivp(rhs, (k * ts, (k + 1) * ts), z, method="Radau", rtol=rtol,
                        atol=scale, jac=jac, args=(float(u[k]),))
        if not sol.success:  # pragma: no cover - solver failure
            raise ConvergenceError(f"Radau failed at sample {k}: {sol.message}")
        z = sol.y[:, -1]
        y[k + 1] = out(z)
    return y
