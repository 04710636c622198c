"""A backlash (play) of half-width ``b`` followed by a first-order lag.

The backlash passes the input on only after a reversal has crossed the gap ``2b``:

.. math::

    z_k = \\max\\bigl(u_k - b,\\ \\min(u_k + b,\\ z_{k-1})\\bigr), \\qquad z_{-1} = 0,

(the play operator, Brokate & Sprekels 1996, §2.3; Tao & Kokotović 1996), and ``z`` (V)
drives the lag

.. math::

    \\tau \\dot y + y = K z,

held over each sample period and discretised exactly (zero-order hold). Within the gap the
output stays put: at a reversal the plant has no authority over ``y`` until ``u`` has
travelled ``2b``, the classic difficulty of gear trains and valves with dead zone. Unlike a
Prandtl–Ishlinskii operator with ``w_0 > 0`` the backlash has no single-valued inverse
(:meth:`Backlash.static_output` is flat inside the gap).

Drift (:class:`~hystnarx.plants.drift.Drift`): the width factor multiplies ``b``, the gain
factor multiplies ``K``.

References
----------
G. Tao and P. V. Kokotović, *Adaptive Control of Systems with Actuator and Sensor
Nonlinearities*, Wiley, 1996, ch. 5 (backlash models and inverses).
M. Brokate and J. Sprekels, *Hysteresis and Phase Transitions*, Springer, 1996.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from .._validation import as_signal, check_scalar
from ..errors import InputError
from ._zoo import ZooPlant
from .base import CompiledPlant
from .drift import DRIFT_PARAMS, Drift, drift_scales
from .lag import first_order_zoh

__all__ = ["Backlash"]

_P_B, _P_K, _P_PHI, _P_GAM = range(DRIFT_PARAMS, DRIFT_PARAMS + 4)
_S_K, _S_Y, _S_Z = range(3)


@njit(cache=True)
def backlash_step(p, s, u):  # pragma: no cover - compiled
    """One sample: backlash update with ``u`` held, exact ZOH lag step; returns ``y_{k+1}``."""
    k = s[_S_K]
    ws, gs = drift_scales(p, 0, k)
    b = ws * p[_P_B]
    z = s[_S_Z]
    if z < u - b:
        z = u - b
    elif z > u + b:
        z = u + b
    s[_S_Z] = z
    s[_S_K] = k + 1.0
    y = p[_P_PHI] * s[_S_Y] + p[_P_GAM] * gs * p[_P_K] * z
    s[_S_Y] = y
    return y


@njit(cache=True)
def _backlash_static(u, b, z):  # pragma: no cover - compiled
    out = np.empty(u.shape[0])
    for k in range(u.shape[0]):
        if z < u[k] - b:
            z = u[k] - b
        elif z > u[k] + b:
            z = u[k] + b
        out[k] = z
    return out


class Backlash(ZooPlant):
    """Backlash + first-order lag (equations in the module docstring).

    Parameters
    ----------
    half_width : float
        Half-width ``b`` of the gap in V (≥ 0; default 0.6 V, 12 % of the input range).
    gain : float
        DC gain ``K`` of the lag (> 0; V/V).
    tau : float
        Time constant τ of the lag in s (> 0; default 0.05 s).
    u_min, u_max : float
        Suggested actuator range in V (default ±5 V); the gap must fit in it
        (``2 b < u_max − u_min``).
    fs : float
        Sample rate in Hz (default 800).
    drift : Drift, optional
        Parameter schedule: the width factor scales ``b``, the gain factor ``K``.
    """

    def __init__(
        self,
        *,
        half_width: float = 0.6,
        gain: float = 1.0,
        tau: float = 0.05,
        u_min: float = -5.0,
        u_max: float = 5.0,
        fs: float = 800.0,
        drift: Drift | None = None,
    ) -> None:
        self._init_common(u_min, u_max, fs, drift)
        self.half_width = check_scalar(half_width, "half_width", nonnegative=True)
        if 2.0 * self.half_width >= self.u_max - self.u_min:
            raise InputError("half_width", f"the gap 2b = {2 * self.half_width:g} V must be "
                                           f"narrower than the input range")
        self.gain = check_scalar(gain, "gain", positive=True)
        self.tau = check_scalar(tau, "tau", positive=True)
        phi, gam = first_order_zoh(self.tau, self.fs)
        self._params = np.concatenate([
            self.drift.to_params(self.fs), [self.half_width, self.gain, phi, gam]])

    def compiled(self) -> CompiledPlant:
        """Compiled step :func:`backlash_step`, its parameters and the rest state."""
        return CompiledPlant(backlash_step, self._params.copy(), np.zeros(3), 0.0)

    def hysteresis_output(self, u: ArrayLike) -> np.ndarray:
        """The backlash output ``z`` (V) from rest, without lag or drift."""
        u = as_signal(u, "u")
        return _backlash_static(u, self.half_width, 0.0)

    def static_output(self, u: ArrayLike) -> np.ndarray:
        """``K z``: the output each held input settles to (V)."""
        return self.gain * self.hysteresis_output(u)

    def __repr__(self) -> str:
        return (f"Backlash(half_width={self.half_width:g}, gain={self.gain:g}, "
                f"tau={self.tau:g}, fs={self.fs:g})")
