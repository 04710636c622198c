"""A test plant the compensation method was not developed on: a Preisach hysteresis
(a weighted grid of relay hysterons, Mayergoyz 1991) with a linear part, followed by a
first-order lag.

Relay ``R_{αβ}`` (switching thresholds ``α > β``) is +1 after the input has reached ``α``
and −1 after it has reached ``β``; the hysteresis output is

    v_k = c u_k + Σ_{α>β} μ(α, β) R_{αβ}[u]_k,   μ ∝ exp(−(α − β) / w),

so narrow loops (α near β) weigh most (a smooth, play-unlike major loop with nested minor
loops and the wiping-out property). ``v`` drives ``y_{k+1} = φ y_k + (1 − φ) K v_k``
(the exact zero-order-hold step of a first-order lag with time constant τ).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hystnarx.compiled import CompiledStep
from hystnarx.plants.base import Plant

__all__ = ["PreisachLag"]


@njit(cache=True)
def _relays(alpha, beta, state, u):  # pragma: no cover - compiled
    for i in range(alpha.shape[0]):
        if u >= alpha[i]:
            state[i] = 1.0
        elif u <= beta[i]:
            state[i] = -1.0


@njit(cache=True)
def preisach_lag_step(p, s, u):  # pragma: no cover - compiled
    """p = [phi, gain, linear, n, alpha (n), beta (n), weight (n)]; s = [y, relays (n)]."""
    n = int(p[3])
    alpha = p[4:4 + n]
    beta = p[4 + n:4 + 2 * n]
    w = p[4 + 2 * n:4 + 3 * n]
    relays = s[1:1 + n]
    _relays(alpha, beta, relays, u)
    v = p[2] * u
    for i in range(n):
        v += w[i] * relays[i]
    y = p[0] * s[0] + (1.0 - p[0]) * p[1] * v
    s[0] = y
    return y


class PreisachLag(Plant):
    """Preisach hysteresis + first-order lag (see the module docstring).

    Parameters
    ----------
    levels : int
        Threshold levels over the input range (relays on the grid ``α > β``).
    width : float
        Decay length ``w`` of the weight density in V.
    linear : float
        Linear part ``c`` (V/V).
    tau : float
        Time constant of the lag in s.
    gain : float
        DC gain ``K`` of the lag.
    u_min, u_max : float
        Input range in V.
    fs : float
        Sample rate in Hz.
    """

    input_unit = "V"
    output_unit = "V"

    def __init__(self, *, levels=30, width=2.0, linear=0.3, tau=0.03, gain=1.0,
                 u_min=-5.0, u_max=5.0, fs=800.0):
        super().__init__()
        self.u_min, self.u_max, self.fs = float(u_min), float(u_max), float(fs)
        grid = np.linspace(u_min, u_max, levels + 2)[1:-1]
        a, b = np.meshgrid(grid, grid, indexing="ij")
        keep = a > b
        self._alpha, self._beta = a[keep], b[keep]
        w = np.exp(-(self._alpha - self._beta) / width)
        # relays all up span (1 − c) of the input range's half-width at saturation
        w *= (1.0 - linear) * 0.5 * (u_max - u_min) / w.sum()
        self._w = w
        self._linear = float(linear)
        phi = np.exp(-1.0 / (fs * tau))
        n = self._alpha.size
        self._params = np.concatenate([[phi, gain, linear, n], self._alpha, self._beta, w])
        # rest state: the relays of the demagnetised state (α + β < 0 up)
        self._rest = np.concatenate([[0.0], np.where(self._alpha + self._beta < 0, 1.0, -1.0)])
        self._rest[0] = gain * self._static_from(self._rest[1:].copy(), np.array([0.0]))[0]

    @property
    def input_range(self):
        return (self.u_min, self.u_max)

    @property
    def output_range(self):
        y = self.static_output(np.array([self.u_max, self.u_min, self.u_max]))
        return (float(y[1]), float(y[2]))

    def _static_from(self, relays, u):
        out = np.empty(u.size)
        for k, uk in enumerate(u):
            _relays(self._alpha, self._beta, relays, float(uk))
            out[k] = self._linear * uk + float(self._w @ relays)
        return out

    def static_output(self, u):
        """Steady-state output for each held input of ``u``, from the rest state."""
        gain = self._params[1]
        return gain * self._static_from(self._rest[1:].copy(), np.asarray(u, float))

    def compiled(self):
        return CompiledStep(preisach_lag_step, self._params.copy(), self._rest.copy(),
                            float(self._rest[0]))
