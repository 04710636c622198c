"""Exact zero-order-hold discretisation of the linear lags used by the zoo plants.

A lag driven by a held input ``v`` (constant over each sample period) is integrated
exactly by its ZOH discretisation ``x_{k+1} = Φ x_k + Γ v_k`` with
``Φ = exp(A T)``, ``Γ = ∫_0^T exp(A s) ds B`` (computed with ``scipy.linalg.expm`` of the
augmented matrix ``[[A, B], [0, 0]]``).

* Second order, ``ÿ + 2ζω_n ẏ + ω_n² y = ω_n² K v``, in the scaled state
  ``x = (y, ẏ/ω_n)`` so both components have the unit of ``y``;
* first order, ``τ ẏ + y = K v``.

The gain ``K`` is applied to the input by the compiled steps (so a drifting gain enters
without re-discretising); Φ and Γ are for ``K = 1``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.linalg import expm

__all__ = ["first_order_zoh", "second_order_zoh"]


def second_order_zoh(omega_n: float, zeta: float, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Φ (2×2) and Γ (2,) of ``ÿ + 2ζω_n ẏ + ω_n² y = ω_n² v`` held over ``1/fs`` s."""
    a = np.array([[0.0, omega_n], [-omega_n, -2.0 * zeta * omega_n]])
    b = np.array([0.0, omega_n])
    aug = np.zeros((3, 3))
    aug[:2, :2] = a
    aug[:2, 2] = b
    e = expm(aug / fs)
    return np.ascontiguousarray(e[:2, :2]), np.ascontiguousarray(e[:2, 2])


def first_order_zoh(tau: float, fs: float) -> tuple[float, float]:
    """``(φ, γ)`` of ``τ ẏ + y = v`` held over ``1/fs`` s: ``φ = e^{−T/τ}``, ``γ = 1 − φ``."""
    phi = math.exp(-1.0 / (fs * tau))
    return phi, -math.expm1(-1.0 / (fs * tau))


@njit(cache=True)
def second_order_update(p, off, s, soff, v):  # pragma: no cover - compiled
    """``x ← Φ x + Γ v`` with Φ, Γ at ``p[off:off+6]`` (row-major Φ, then Γ), x at ``s[soff]``."""
    x0 = s[soff]
    x1 = s[soff + 1]
    s[soff] = p[off] * x0 + p[off + 1] * x1 + p[off + 4] * v
    s[soff + 1] = p[off + 2] * x0 + p[off + 3] * x1 + p[off + 5] * v
    return s[soff]
