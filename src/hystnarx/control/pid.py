"""Discrete PID controller for the compensated plant (paper §III-C end, Fig. 5, Table 2).

Continuous-time law, parallel form, with setpoint weights ``b`` (proportional) and ``c``
(derivative) and a first-order derivative filter of time constant ``T_f``::

    u = K_p (b r − y) + K_i ∫ (r − y) dt + K_d · s/(T_f s + 1) · (c r − y)

Discretisation with sample period ``h = dt`` (both in the time unit of the gains: seconds,
or samples when the gains were tuned on a model in sample time):

* integral, backward Euler (the current error enters the current output)::

      I_k = I_{k−1} + K_i h e_k,            e_k = r_k − y_k

* derivative, backward difference of the filtered derivative (stable for every
  ``T_f ≥ 0``; ``T_f = 0`` is a plain difference)::

      D_k = T_f/(T_f + h) · D_{k−1} + K_d/(T_f + h) · (d_k − d_{k−1}),   d_k = c r_k − y_k

* output ``v_k = K_p (b r_k − y_k) + I_k + D_k``, ``u_k = sat(v_k)`` within
  ``[u_min, u_max]``, with anti-windup (Åström & Hägglund, *Advanced PID Control*, ISA 2006,
  §3.5 "Windup"):

  - ``"back-calculation"`` (tracking): ``I_k ← I_k + k_t h (u_k − v_k)`` after the output is
    formed. The default tracking time is Åström–Hägglund's ``T_t = √(T_i T_d)`` for a PID
    and ``T_t = T_i`` for a PI (``T_i = K_p/K_i``, ``T_d = K_d/K_p``), i.e. ``k_t = 1/T_t``,
    **bounded by** ``k_t h ≤ 1``. The bound is what makes the scheme stable for every gain
    set: while saturated with a constant error, the excess ``w_k = v_k − u_k`` obeys
    ``w_{k+1} = (1 − k_t h) w_k + K_i h e``, which converges (without changing sign) for
    ``0 < k_t h ≤ 1`` and oscillates or diverges for ``k_t h > 1`` (e.g. ``T_i`` = 0.01
    sample gave ``k_t h ≈ 92``: output 1, −1, 1, … then NaN). ``k_t h = 1`` resets the
    integrator at once so that the unsaturated output equals the limit. An explicit
    ``kt`` with ``kt·dt > 1`` is rejected.
  - ``"clamping"`` (conditional integration): the integrator moves freely when the output
    is inside the limits or when the increment drives the output back towards them; an
    increment that pushes further into a limit is cut so that the unsaturated output just
    reaches the limit (``I_k = max(I_{k−1}, u_max − P_k − D_k)`` at the upper limit, and
    symmetrically), never beyond it, and the output is then the limit exactly. So the
    integrator still integrates towards the set point when ``K_i h e`` exceeds the room
    left below the limit (dropping the whole increment stalled the output at ``K_p e``).
  - ``"none"``: the output is clipped, the integrator is left alone.

  The clamp never lets a NaN through: finite inputs give a finite output inside the
  limits; a non-finite internal value (only possible through floating-point overflow of
  inputs near 1e308, or with infinite limits) makes the kernel return NaN, which
  :meth:`PID.step` turns into :class:`~hystnarx.errors.DivergenceError`.

The arithmetic lives in one compiled kernel (:func:`pid_step`), used both by
:meth:`PID.step` and by compiled closed loops through :meth:`PID.compiled`, so online and
compiled runs agree bit for bit.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
from numba import njit

from .._fileio import read_json, versioned_payload, write_versioned_json
from .._validation import check_choice, check_scalar
from ..compiled import CompiledStep
from ..errors import DivergenceError, InputError, ModelFileError
from .tf import TransferFunction

_AW = ("back-calculation", "clamping", "none")

#: File format of :meth:`PIDGains.save` (versioned JSON).
GAINS_FORMAT = "hystnarx.PIDGains"
GAINS_SCHEMA_VERSION = 1

# parameter vector layout
_P_KP, _P_KI, _P_KD, _P_DT, _P_TF, _P_UMIN, _P_UMAX, _P_AW, _P_KT, _P_B, _P_C, _P_EDB = range(12)
# state vector layout: integrator, filtered derivative, previous d = c r − y, initialised
_S_I, _S_D, _S_DPREV, _S_INIT = range(4)


@dataclass(frozen=True)
class PIDGains:
    """Parallel-form gains ``C(s) = kp + ki/s + kd s/(tf s + 1)``.

    Attributes
    ----------
    kp : float
        Proportional gain.
    ki : float
        Integral gain (1/time).
    kd : float
        Derivative gain (time).
    tf : float
        Derivative filter time constant (time); 0 for no filter.
    time_unit : {"s", "samples"}
        Unit of time of ``ki``, ``kd`` and ``tf``.
    """

    kp: float
    ki: float
    kd: float = 0.0
    tf: float = 0.0
    time_unit: str = "s"

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            object.__setattr__(self, name, check_scalar(getattr(self, name), name))
        check_gain_signs(self.kp, self.ki, self.kd)
        object.__setattr__(self, "tf", check_scalar(self.tf, "tf", nonnegative=True))
        check_choice(self.time_unit, "time_unit", ("s", "samples"))

    @property
    def reverse_acting(self) -> bool:
        """True for gains ≤ 0 (a plant whose output falls as its input rises)."""
        return min(self.kp, self.ki, self.kd) < 0.0

    def to_seconds(self, fs: float) -> PIDGains:
        """Gains tuned in sample time expressed in seconds (``ki·fs``, ``kd/fs``, ``tf/fs``)."""
        if self.time_unit == "s":
            return self
        fs = check_scalar(fs, "fs", positive=True)
        return PIDGains(self.kp, self.ki * fs, self.kd / fs, self.tf / fs, "s")

    def transfer_function(self, fs: float | None = None) -> TransferFunction:
        """The continuous controller ``C(s)`` as a :class:`TransferFunction`."""
        return controller_tf(self.kp, self.ki, self.kd, self.tf, time_unit=self.time_unit,
                             fs=fs)

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (JSON-ready)."""
        return asdict(self)

    def save(self, path: str | os.PathLike, *, extra: Mapping[str, Any] | None = None) -> None:
        """Write the gains as versioned JSON (atomically); ``extra``: further JSON fields
        stored beside them (the rule, the margins reached, …)."""
        write_versioned_json(
            path,
            file_format=GAINS_FORMAT,
            schema_version=GAINS_SCHEMA_VERSION,
            key="gains",
            payload=self.to_dict(),
            extra=extra,
        )

    @classmethod
    def load(cls, path: str | os.PathLike) -> PIDGains:
        """Read gains written by :meth:`save`, validating every field.

        Raises
        ------
        ModelFileError
            Missing or malformed file, another format, an unsupported schema version or
            invalid gains.
        """
        p = os.fspath(path)
        g = versioned_payload(
            read_json(p),
            p,
            file_format=GAINS_FORMAT,
            schema_version=GAINS_SCHEMA_VERSION,
            key="gains",
            what="gains",
        )
        if not isinstance(g, dict) or not {"kp", "ki", "time_unit"} <= set(g):
            raise ModelFileError(f"{p}: 'gains' needs at least kp, ki and time_unit")
        unknown = set(g) - {"kp", "ki", "kd", "tf", "time_unit"}
        if unknown:
            raise ModelFileError(f"{p}: unknown gain field(s) {', '.join(sorted(unknown))}")
        try:
            return cls(**g)
        except InputError as exc:
            raise ModelFileError(f"{p}: {exc}") from None


def controller_tf(
    kp: float, ki: float, kd: float = 0.0, tf: float = 0.0, *, time_unit: str = "s",
    fs: float | None = None,
) -> TransferFunction:
    """``C(s) = kp + ki/s + kd s/(tf s + 1)`` as a (proper when ``tf > 0``) transfer function.

    A derivative term without filter (``kd > 0``, ``tf = 0``) is improper and rejected.
    """
    if kd != 0.0 and tf <= 0.0:
        raise InputError("tf", "a derivative term needs a filter time constant > 0 to be proper")
    # common denominator s (tf s + 1)
    if kd == 0.0:
        return TransferFunction([kp, ki] if ki else [kp], [1.0, 0.0] if ki else [1.0],
                                time_unit=time_unit, fs=fs)
    num = np.array([kp * tf + kd, kp + ki * tf, ki])
    den = np.array([tf, 1.0, 0.0])
    return TransferFunction(num, den, time_unit=time_unit, fs=fs)


@njit(cache=True)
def pid_step(params, state, r, y):  # pragma: no cover - compiled
    """Advance the PID by one sample; mutate ``state``; return the (saturated) output."""
    kp = params[0]
    ki = params[1]
    kd = params[2]
    h = params[3]
    tf = params[4]
    umin = params[5]
    umax = params[6]
    aw = params[7]
    kt = params[8]
    b = params[9]
    c = params[10]
    e = r - y
    # integral error dead band: no integration within ± params[11] (quantised sensors)
    ei = e if abs(e) > params[11] else 0.0
    d = c * r - y
    if state[3] == 0.0:
        state[2] = d
        state[3] = 1.0
    dterm = (tf * state[1] + kd * (d - state[2])) / (tf + h)
    state[1] = dterm
    state[2] = d
    p = kp * (b * r - y)
    inc = ki * h * ei
    integ = state[0] + inc
    v = p + integ + dterm
    at_limit = False
    if aw == 1.0:  # clamping: conditional integration (module docstring)
        if v > umax and inc > 0.0:
            room = umax - p - dterm
            integ = room if room > state[0] else state[0]
            if integ > state[0] + inc:
                integ = state[0] + inc
            v = p + integ + dterm
            at_limit = True
            u = umax
        elif v < umin and inc < 0.0:
            room = umin - p - dterm
            integ = room if room < state[0] else state[0]
            if integ < state[0] + inc:
                integ = state[0] + inc
            v = p + integ + dterm
            at_limit = True
            u = umin
    if not at_limit:
        if v > umax:
            u = umax
        elif v < umin:
            u = umin
        elif v == v:
            u = v
        else:  # NaN (overflow): never clipped into a valid-looking output
            u = np.nan
    if aw == 0.0:  # back-calculation, k_t h ≤ 1 (module docstring)
        integ += kt * h * (u - v)
    if not (abs(integ) < np.inf and abs(dterm) < np.inf and abs(u) < np.inf):
        u = np.nan  # overflow: PID.step raises DivergenceError
    state[0] = integ
    return u


def check_gain_signs(kp: float, ki: float, kd: float) -> None:
    """Raise :class:`InputError` unless the gains share a sign: all ≥ 0 (direct acting)
    or all ≤ 0 (reverse acting, for a plant with a negative gain)."""
    gains = {"kp": kp, "ki": ki, "kd": kd}
    signs = [(name, math.copysign(1.0, g)) for name, g in gains.items() if g != 0.0]
    for name, sign in signs[1:]:
        if sign != signs[0][1]:
            raise InputError(name, f"the gains must share a sign, all ≥ 0 (direct acting) or "
                                   f"all ≤ 0 (reverse acting), got kp={kp:g}, ki={ki:g}, "
                                   f"kd={kd:g}")


def default_tracking_gain(kp: float, ki: float, kd: float, dt: float) -> float:
    """Back-calculation tracking gain ``k_t = min(1/T_t, 1/dt)`` (1/time).

    Åström & Hägglund (2006, §3.5): ``T_t = √(T_i T_d)`` for a PID, ``T_t = T_i`` for a PI
    (``T_i = kp/ki``, ``T_d = kd/kp``), bounded so that ``k_t·dt ≤ 1`` (module docstring);
    ``1/dt`` (reset to the limit in one sample) without integral or proportional action.
    Reverse-acting gains (all ≤ 0) give the gain of their magnitudes.
    """
    kp, ki, kd = abs(kp), abs(ki), abs(kd)
    if ki > 0 and kp > 0:
        ti = kp / ki
        td = kd / kp
        tt = math.sqrt(ti * td) if td > 0 else ti
        # extreme gains: T_t underflows to 0 (or is 0·inf = NaN) -> the bound k_t h = 1
        if not tt > 0:
            return 1.0 / dt
        return min(1.0 / tt, 1.0 / dt)
    return 1.0 / dt



CompiledPID = CompiledStep  # step(params, state, r, y) -> u (hystnarx.compiled)


class PID:
    """Discrete parallel PID with derivative filter, limits, anti-windup, setpoint weights.

    Parameters
    ----------
    kp, ki, kd : float
        Parallel gains: ``u = kp·e + ki·∫e dt + kd·de/dt`` (``ki`` in 1/time, ``kd`` in
        time, time in the unit of ``dt``). All ≥ 0 (direct acting), or all ≤ 0 (reverse
        acting, for a plant whose output falls as its input rises: the output is the
        negative of the direct-acting PID's with the limits mirrored).
    dt : float
        Sample period (> 0), in seconds, or 1 for gains tuned in sample time.
    tf : float, optional
        Derivative filter time constant ``T_f`` (≥ 0). Give either ``tf`` or ``n``.
    n : float, optional
        Filter as ``T_f = T_d / N = kd / (kp N)``.
    u_min, u_max : float
        Output limits (``u_min < u_max``; infinite by default).
    anti_windup : {"back-calculation", "clamping", "none"}
        See the module docstring.
    kt : float, optional
        Back-calculation tracking gain (1/time), ``0 ≤ kt ≤ 1/dt``. Default
        :func:`default_tracking_gain`: ``min(1/T_t, 1/dt)`` (module docstring).
    b, c : float
        Setpoint weights on the proportional and derivative paths (``c = 0`` by default:
        no derivative kick on a reference step).
    form : {"parallel"}
        Only the parallel form is implemented (convert ideal-form gains with
        ``ki = kp/Ti``, ``kd = kp·Td``).
    error_dead_band : float
        The integrator stops while ``|r − y| ≤ error_dead_band`` (output units; default 0,
        none). With a quantised measurement, about one ADC step stops the integral limit
        cycle between neighbouring codes: the integrator otherwise keeps winding through
        the quantisation error it can never remove.

    Examples
    --------
    >>> pid = PID(3.27, 0.35, 7.69, dt=1.0, tf=1.0)    # Table 2, gains in sample time
    >>> u0 = pid.reset(u0=0.0, r0=0.0, y0=0.0)
    >>> round(pid.step(2.0, 0.0), 3)
    7.24
    """

    def __init__(
        self,
        kp: float,
        ki: float = 0.0,
        kd: float = 0.0,
        *,
        dt: float,
        tf: float | None = None,
        n: float | None = None,
        u_min: float = -math.inf,
        u_max: float = math.inf,
        anti_windup: Literal["back-calculation", "clamping", "none"] = "back-calculation",
        kt: float | None = None,
        b: float = 1.0,
        c: float = 0.0,
        form: Literal["parallel"] = "parallel",
        error_dead_band: float = 0.0,
    ) -> None:
        self.kp = check_scalar(kp, "kp")
        self.ki = check_scalar(ki, "ki")
        self.kd = check_scalar(kd, "kd")
        check_gain_signs(self.kp, self.ki, self.kd)
        self.dt = check_scalar(dt, "dt", positive=True)
        check_choice(form, "form", ("parallel",))
        self.form = form
        if tf is not None and n is not None:
            raise InputError("n", "give either tf or n, not both")
        if n is not None:
            n = check_scalar(n, "n", positive=True)
            if self.kp == 0.0:
                raise InputError("n", "needs kp ≠ 0 (T_f = kd / (kp N))")
            tf = abs(self.kd / (self.kp * n))
        self.tf = 0.0 if tf is None else check_scalar(tf, "tf", nonnegative=True)
        if isinstance(u_min, bool) or isinstance(u_max, bool):
            raise InputError("u_min", "must be a number")
        try:
            self.u_min = float(u_min)
            self.u_max = float(u_max)
        except (TypeError, ValueError):
            raise InputError("u_min", "limits must be numbers") from None
        if math.isnan(self.u_min) or math.isnan(self.u_max) or not self.u_min < self.u_max:
            raise InputError("u_max", f"must exceed u_min ({self.u_min:g}), got {self.u_max:g}")
        self.anti_windup = check_choice(anti_windup, "anti_windup", _AW)
        if kt is None:
            kt = default_tracking_gain(self.kp, self.ki, self.kd, self.dt)
        self.kt = check_scalar(kt, "kt", nonnegative=True)
        if self.kt * self.dt > 1.0:
            raise InputError("kt", f"kt·dt = {self.kt * self.dt:g} > 1 makes back-calculation "
                                   "unstable (the integrator overshoots the limit); use "
                                   f"kt ≤ 1/dt = {1.0 / self.dt:g}")
        self._k = 0
        self.b = check_scalar(b, "b")
        self.c = check_scalar(c, "c")
        self.error_dead_band = check_scalar(error_dead_band, "error_dead_band",
                                            nonnegative=True)
        self._params = np.array(
            [self.kp, self.ki, self.kd, self.dt, self.tf, self.u_min, self.u_max,
             float(_AW.index(self.anti_windup)), self.kt, self.b, self.c,
             self.error_dead_band]
        )
        self._state = np.zeros(4)

    @classmethod
    def from_gains(cls, gains: PIDGains, *, dt: float, **kwargs: Any) -> PID:
        """Build from :class:`PIDGains` (e.g. from :func:`~hystnarx.control.tuning.tune_pid`).

        ``dt`` must be in the time unit of ``gains`` (use ``gains.to_seconds(fs)`` first for
        a controller running in seconds).
        """
        if not isinstance(gains, PIDGains):
            raise InputError("gains", f"must be PIDGains, got {type(gains).__name__}")
        return cls(gains.kp, gains.ki, gains.kd, dt=dt, tf=gains.tf, **kwargs)

    @property
    def gains(self) -> PIDGains:
        """The parallel gains."""
        return PIDGains(self.kp, self.ki, self.kd, self.tf)

    def reset(self, u0: float = 0.0, *, r0: float | None = None, y0: float | None = None
              ) -> float:
        """Clear the state; with ``r0`` and ``y0``, preload the integrator (bumpless start).

        When both are given, the first call ``step(r0, y0)`` returns exactly ``u0``
        (integrator set to ``u0 − kp(b r0 − y0) − ki h (r0 − y0)``, derivative memory set to
        ``c r0 − y0``). Without them the integrator starts at ``u0`` and the derivative
        memory is taken from the first sample (no derivative kick). Returns ``u0``.
        """
        u0 = check_scalar(u0, "u0")
        self._state[:] = 0.0
        self._k = 0
        if (r0 is None) != (y0 is None):
            raise InputError("y0" if y0 is None else "r0", "give both r0 and y0, or neither")
        if r0 is None:
            self._state[_S_I] = u0
        else:
            r0 = check_scalar(r0, "r0")
            y0 = check_scalar(y0, "y0")
            self._state[_S_I] = (u0 - self.kp * (self.b * r0 - y0)
                                 - self.ki * self.dt * (r0 - y0))
            self._state[_S_DPREV] = self.c * r0 - y0
            self._state[_S_INIT] = 1.0
        return u0

    def step(self, r: float, y: float) -> float:
        """One sample: reference ``r`` and measurement ``y`` in, saturated output out."""
        r = float(r)
        y = float(y)
        if not (math.isfinite(r) and math.isfinite(y)):
            raise InputError("r" if not math.isfinite(r) else "y", "must be finite")
        u = pid_step(self._params, self._state, r, y)
        k = self._k
        self._k += 1
        if u != u:
            raise DivergenceError(f"PID: output became non-finite at step {k} (floating-point "
                                  f"overflow; r = {r:g}, y = {y:g})", sample=k)
        return u

    @property
    def state(self) -> np.ndarray:
        """Copy of the internal state ``[integrator, derivative, previous d, initialised]``."""
        return self._state.copy()

    def compiled(self) -> CompiledPID:
        """Compiled step function, parameter vector and a copy of the current state."""
        return CompiledPID(pid_step, self._params.copy(), self._state.copy())

    def transfer_function(self, time_unit: str = "s") -> TransferFunction:
        """The continuous controller ``C(s)`` (needs ``tf > 0`` when ``kd > 0``)."""
        return controller_tf(self.kp, self.ki, self.kd, self.tf, time_unit=time_unit)

    def __repr__(self) -> str:
        return (f"PID(kp={self.kp:g}, ki={self.ki:g}, kd={self.kd:g}, dt={self.dt:g}, "
                f"tf={self.tf:g}, u_min={self.u_min:g}, u_max={self.u_max:g}, "
                f"anti_windup={self.anti_windup!r}"
                + (f", error_dead_band={self.error_dead_band:g}" if self.error_dead_band else "")
                + ")")
