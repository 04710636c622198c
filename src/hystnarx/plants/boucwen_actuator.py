"""A piezo-like actuator: a Bouc–Wen hysteresis driven by the input voltage, and a resonance.

The model of a piezoelectric actuator of Low & Guo (2009) and Rakotondrabe (2011): the
voltage ``u`` (V) produces a displacement ``x`` (µm) through

.. math::

    m \\ddot x + c \\dot x + k x = k\\,(d\\,u - h), \\qquad
    \\dot h = \\alpha d\\,\\dot u - \\beta\\,|\\dot u|\\,h - \\gamma\\,\\dot u\\,|h|,

with the piezoelectric coefficient ``d`` (µm/V) and the Bouc–Wen hysteretic displacement
``h`` (µm; exponent n = 1). Dividing by ``m``: ``ẍ + 2ζω_n ẋ + ω_n² x = ω_n² (d u − h)``
with ``ω_n = √(k/m)`` and ``ζ = c / (2√(km))``, the parameters used here.

Unlike the benchmark oscillator (:class:`~hystnarx.plants.boucwen.BoucWen`, where the
hysteresis follows the displacement), ``h`` is driven by the *input*: it is a
rate-independent (Duhem) operator of ``u``. Written along the input's travel
``σ = |u − u_0|`` in the direction ``s = sign(u̇)`` it is linear on each branch,

.. math::

    \\frac{dh}{d\\sigma} = s\\,\\alpha d - (\\beta + \\gamma\\, s\\, \\mathrm{sign}\\,h)\\, h,

and is solved exactly (exponential branches, split where ``h`` changes sign). With a held
input ``u`` jumps at the sample instants only, so each step applies the exact ``h`` update
for the jump ``u_{k-1} → u_k``, then the exact zero-order-hold step of the resonance with
``d u_k − h_k`` held: the plant is integrated without discretisation error. Bounded
(BIBO-stable) hysteresis needs ``β > 0`` and ``−β < γ ≤ β`` (Ikhouane & Rodellar 2007,
ch. 3); ``h`` then stays within ``± α d / (β + γ)``.

Drift (:class:`~hystnarx.plants.drift.Drift`): the width factor multiplies ``α`` (the
hysteresis amplitude), the gain factor multiplies the stiffness-normalised drive
``k (d u − h)``, i.e. the static gain.

References
----------
F. Ikhouane and J. Rodellar, *Systems with Hysteresis: Analysis, Identification and
Control using the Bouc–Wen Model*, Wiley, 2007.
T. S. Low and W. Guo, "Modeling of a three-layer piezoelectric bimorph beam with
hysteresis", J. Microelectromechanical Systems 4(4), 230–237, 1995.
M. Rakotondrabe, "Bouc–Wen modeling and inverse multiplicative structure to compensate
hysteresis nonlinearity in piezoelectric actuators", IEEE Trans. Automation Science and
Engineering 8(2), 428–431, 2011.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from .._validation import as_signal, check_scalar
from ..errors import InputError
from ._zoo import ZooPlant
from .base import CompiledPlant
from .drift import DRIFT_PARAMS, Drift, drift_scales
from .lag import second_order_update, second_order_zoh

__all__ = ["BoucWenActuator", "bouc_wen_jump"]

_P_D, _P_ALPHA, _P_BETA, _P_GAMMA = range(DRIFT_PARAMS, DRIFT_PARAMS + 4)
_P_LAG = DRIFT_PARAMS + 4
_S_K, _S_X, _S_V, _S_H, _S_U = range(5)


@njit(cache=True)
def bouc_wen_jump(h, du, ad, beta, gamma):  # pragma: no cover - compiled
    """Exact ``h`` after the input moves by ``du`` (V), ``ad = α d`` (µm/V); see module doc."""
    if du == 0.0:
        return h
    s = 1.0 if du > 0.0 else -1.0
    rem = abs(du)
    if s * h < 0.0:
        # h against the motion: λ = β − γ until h crosses zero
        lam = beta - gamma
        if lam > 0.0:
            hstar = s * ad / lam
            sc = math.log1p(-h / hstar) / lam
        else:
            hstar = 0.0
            sc = abs(h) / ad
        if sc >= rem:
            if lam > 0.0:
                return h + (hstar - h) * (-math.expm1(-lam * rem))
            return h + s * ad * rem
        h = 0.0
        rem -= sc
    lam = beta + gamma
    hstar = s * ad / lam
    return h + (hstar - h) * (-math.expm1(-lam * rem))


@njit(cache=True)
def bouc_wen_actuator_step(p, s, u):  # pragma: no cover - compiled
    """One sample: exact Bouc–Wen jump to ``u``, exact ZOH resonance step; returns x_{k+1}."""
    k = s[_S_K]
    ws, gs = drift_scales(p, 0, k)
    d = p[_P_D]
    h = bouc_wen_jump(s[_S_H], u - s[_S_U], ws * p[_P_ALPHA] * d, p[_P_BETA], p[_P_GAMMA])
    s[_S_H] = h
    s[_S_U] = u
    s[_S_K] = k + 1.0
    return second_order_update(p, _P_LAG, s, _S_X, gs * (d * u - h))


@njit(cache=True)
def _static(u, d, ad, beta, gamma):  # pragma: no cover - compiled
    out = np.empty(u.shape[0])
    h = 0.0
    up = 0.0
    for k in range(u.shape[0]):
        h = bouc_wen_jump(h, u[k] - up, ad, beta, gamma)
        up = u[k]
        out[k] = h
    return out


class BoucWenActuator(ZooPlant):
    """Piezo-like Bouc–Wen actuator (equations in the module docstring).

    Parameters
    ----------
    d : float
        Piezoelectric coefficient in µm/V (> 0; default 0.15: 15 µm over 100 V).
    alpha : float
        Bouc–Wen α, dimensionless (> 0; default 0.3).
    beta : float
        Bouc–Wen β in 1/V (> 0; default 0.02).
    gamma : float
        Bouc–Wen γ in 1/V (``−β < γ ≤ β``; default 0.005).
    omega_n : float
        Natural frequency of the resonance in rad/s (> 0, below π·fs; default 2π·120).
    zeta : float
        Damping ratio (> 0; default 0.15).
    u_min, u_max : float
        Suggested actuator range in V (default 0–100 V).
    fs : float
        Sample rate in Hz (default 1000).
    drift : Drift, optional
        Parameter schedule: the width factor scales α, the gain factor the static gain.

    Notes
    -----
    The rest state is ``x = h = 0`` at ``u = 0``. Output in µm.
    """

    output_unit = "µm"

    def __init__(
        self,
        *,
        d: float = 0.15,
        alpha: float = 0.3,
        beta: float = 0.02,
        gamma: float = 0.005,
        omega_n: float = 2 * np.pi * 120.0,
        zeta: float = 0.15,
        u_min: float = 0.0,
        u_max: float = 100.0,
        fs: float = 1000.0,
        drift: Drift | None = None,
    ) -> None:
        self._init_common(u_min, u_max, fs, drift)
        self.d = check_scalar(d, "d", positive=True)
        self.alpha = check_scalar(alpha, "alpha", positive=True)
        self.beta = check_scalar(beta, "beta", positive=True)
        self.gamma = check_scalar(gamma, "gamma")
        if not -self.beta < self.gamma <= self.beta:
            raise InputError("gamma", f"must satisfy −β < γ ≤ β (β = {self.beta:g}) for bounded "
                                      f"hysteresis, got {self.gamma:g}")
        self.omega_n = check_scalar(omega_n, "omega_n", positive=True)
        self.zeta = check_scalar(zeta, "zeta", positive=True)
        if self.omega_n >= np.pi * self.fs:
            raise InputError("omega_n", f"must be below the Nyquist frequency π·fs = "
                                        f"{np.pi * self.fs:g} rad/s, got {self.omega_n:g}")
        phi, gam = second_order_zoh(self.omega_n, self.zeta, self.fs)
        self._params = np.concatenate([
            self.drift.to_params(self.fs), [self.d, self.alpha, self.beta, self.gamma],
            phi.ravel(), gam])

    @property
    def h_bound(self) -> float:
        """Bound ``α d / (β + γ)`` of the hysteretic displacement in µm (no drift)."""
        return self.alpha * self.d / (self.beta + self.gamma)

    def compiled(self) -> CompiledPlant:
        """Compiled step :func:`bouc_wen_actuator_step`, its parameters and the rest state."""
        return CompiledPlant(bouc_wen_actuator_step, self._params.copy(), np.zeros(5), 0.0)

    def hysteresis_output(self, u: ArrayLike) -> np.ndarray:
        """The hysteretic displacement ``h`` (µm) from rest, for the input sequence ``u``."""
        u = as_signal(u, "u")
        return _static(u, self.d, self.alpha * self.d, self.beta, self.gamma)

    def static_output(self, u: ArrayLike) -> np.ndarray:
        """``d u − h``: the displacement each held input settles to (µm)."""
        u = as_signal(u, "u")
        return self.d * u - self.hysteresis_output(u)

    def __repr__(self) -> str:
        return (f"BoucWenActuator(d={self.d:g}, alpha={self.alpha:g}, beta={self.beta:g}, "
                f"gamma={self.gamma:g}, omega_n={self.omega_n:g}, zeta={self.zeta:g}, "
                f"fs={self.fs:g})")
