"""A Prandtl–Ishlinskii hysteresis (weighted play operators) followed by a second-order lag.

The play (backlash) operator of threshold ``r ≥ 0`` maps an input ``u`` to

.. math::

    z_k = F_r[u]_k = \\max\\bigl(u_k - r,\\ \\min(u_k + r,\\ z_{k-1})\\bigr),
    \\qquad z_{-1} = 0,

and the Prandtl–Ishlinskii operator is their weighted sum (a play of threshold 0 is the
identity, so ``w_0`` is the linear part)

.. math::

    v_k = \\Gamma[u]_k = \\sum_{i=0}^{n-1} w_i\\, F_{r_i}[u]_k, \\qquad w_i \\ge 0 .

``v`` (V) drives the lag

.. math::

    \\ddot y + 2\\zeta\\omega_n \\dot y + \\omega_n^2 y = \\omega_n^2 K v,

held over each sample period and discretised exactly (zero-order hold, :mod:`.lag`). The
operator is rate independent, so between samples (input held) ``v`` is constant and the
whole plant is integrated without error. With positive weights Γ is monotone and has a
Prandtl–Ishlinskii inverse (:mod:`hystnarx.baselines`).

Drift (:class:`~hystnarx.plants.drift.Drift`): the width factor multiplies every threshold
``r_i``, the gain factor multiplies ``K``.

References
----------
M. Brokate and J. Sprekels, *Hysteresis and Phase Transitions*, Springer, 1996, ch. 2
(play operator, Prandtl–Ishlinskii model).
K. Kuhnen, "Modeling, identification and compensation of complex hysteretic nonlinearities:
a modified Prandtl–Ishlinskii approach", European Journal of Control 9(4), 407–418, 2003.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from .._validation import as_signal, check_scalar
from ..errors import InputError
from ._zoo import ZooPlant
from .base import CompiledPlant
from .drift import DRIFT_PARAMS, Drift, drift_scales
from .lag import second_order_update, second_order_zoh

__all__ = ["PrandtlIshlinskii", "default_pi_weights", "play_operator"]

# parameter layout: drift block, K, Φ (4) and Γ (2), n, thresholds (n), weights (n)
_P_K = DRIFT_PARAMS
_P_LAG = _P_K + 1
_P_N = _P_LAG + 6
_P_THR = _P_N + 1
# state layout: sample counter, lag (y, ẏ/ω_n), play outputs (n)
_S_K, _S_LAG, _S_PLAY = 0, 1, 3


def default_pi_weights(n_operators: int) -> np.ndarray:
    """Default weights: ``w_0 = 0.5`` and geometrically decaying ``w_i`` summing to 0.5."""
    w = np.empty(n_operators)
    w[0] = 0.5 if n_operators > 1 else 1.0
    if n_operators > 1:
        tail = 0.75 ** np.arange(n_operators - 1)
        w[1:] = 0.5 * tail / tail.sum()
    return w


@njit(cache=True)
def play(z, u, r):  # pragma: no cover - compiled
    """Play operator of threshold ``r``: the state ``z`` moved into ``[u − r, u + r]``."""
    lo = u - r
    hi = u + r
    if z < lo:
        return lo
    if z > hi:
        return hi
    return z


@njit(cache=True)
def pi_step(p, s, u):  # pragma: no cover - compiled
    """One sample: play updates with ``u`` held, exact ZOH lag step; returns ``y_{k+1}``."""
    k = s[_S_K]
    ws, gs = drift_scales(p, 0, k)
    n = int(p[_P_N])
    v = 0.0
    for i in range(n):
        z = play(s[_S_PLAY + i], u, ws * p[_P_THR + i])
        s[_S_PLAY + i] = z
        v += p[_P_THR + n + i] * z
    s[_S_K] = k + 1.0
    return second_order_update(p, _P_LAG, s, _S_LAG, gs * p[_P_K] * v)


@njit(cache=True)
def _pi_static(u, thr, w, z):  # pragma: no cover - compiled
    n = u.shape[0]
    out = np.empty(n)
    for k in range(n):
        acc = 0.0
        for i in range(thr.shape[0]):
            z[i] = play(z[i], u[k], thr[i])
            acc += w[i] * z[i]
        out[k] = acc
    return out


def play_operator(u: ArrayLike, threshold: float, *, initial: float = 0.0) -> np.ndarray:
    """The play operator ``F_r[u]`` of one threshold (V) from state ``initial``."""
    u = as_signal(u, "u")
    r = check_scalar(threshold, "threshold", nonnegative=True)
    z = np.array([check_scalar(initial, "initial")])
    return _pi_static(u, np.array([r]), np.ones(1), z)


def _check_vector(x: ArrayLike, name: str) -> np.ndarray:
    arr = as_signal(x, name)
    return arr.copy()


class PrandtlIshlinskii(ZooPlant):
    """Prandtl–Ishlinskii hysteresis + second-order lag (equations in the module docstring).

    Parameters
    ----------
    thresholds : sequence of float, optional
        Play thresholds ``r_i`` in V, non-negative and strictly increasing. Default
        ``n_operators`` values ``r_i = i (u_max − u_min) / (2 n)``, i = 0 … n−1 (``r_0 = 0``,
        the linear part).
    weights : sequence of float, optional
        Weights ``w_i ≥ 0`` (V/V), one per threshold, not all zero. Default
        :func:`default_pi_weights` (sum 1, half of it linear).
    n_operators : int
        Number of plays when ``thresholds`` is not given (default 10).
    gain : float
        DC gain ``K`` of the lag (> 0; V/V).
    omega_n : float
        Natural frequency ω_n of the lag in rad/s (> 0; default 2π·5).
    zeta : float
        Damping ratio ζ (> 0; default 0.7).
    u_min, u_max : float
        Suggested actuator range in V (default ±5 V).
    fs : float
        Sample rate in Hz (default 800).
    drift : Drift, optional
        Parameter schedule: the width factor scales the thresholds, the gain factor ``K``.

    Attributes
    ----------
    thresholds, weights : ndarray
        The play thresholds (V) and weights.
    """

    def __init__(
        self,
        *,
        thresholds: Sequence[float] | None = None,
        weights: Sequence[float] | None = None,
        n_operators: int = 10,
        gain: float = 1.0,
        omega_n: float = 2 * np.pi * 5.0,
        zeta: float = 0.7,
        u_min: float = -5.0,
        u_max: float = 5.0,
        fs: float = 800.0,
        drift: Drift | None = None,
    ) -> None:
        self._init_common(u_min, u_max, fs, drift)
        if thresholds is None:
            n = check_scalar(n_operators, "n_operators", integer=True, low=1, high=10_000)
            thr = np.arange(n) * (self.u_max - self.u_min) / (2.0 * n)
        else:
            thr = _check_vector(thresholds, "thresholds")
            if np.any(thr < 0) or np.any(np.diff(thr) <= 0):
                raise InputError("thresholds", "must be non-negative and strictly increasing")
        if weights is None:
            w = default_pi_weights(thr.size)
        else:
            w = _check_vector(weights, "weights")
            if w.size != thr.size:
                raise InputError("weights", f"needs {thr.size} values (one per threshold), "
                                            f"got {w.size}")
            if np.any(w < 0) or not np.sum(w) > 0:
                raise InputError("weights", "must be ≥ 0 and not all zero")
        self.thresholds = thr
        self.weights = w
        self.gain = check_scalar(gain, "gain", positive=True)
        self.omega_n = check_scalar(omega_n, "omega_n", positive=True)
        self.zeta = check_scalar(zeta, "zeta", positive=True)
        if self.omega_n >= np.pi * self.fs:
            raise InputError("omega_n", f"must be below the Nyquist frequency π·fs = "
                                        f"{np.pi * self.fs:g} rad/s, got {self.omega_n:g}")
        phi, gam = second_order_zoh(self.omega_n, self.zeta, self.fs)
        self._params = np.concatenate([
            self.drift.to_params(self.fs), [self.gain], phi.ravel(), gam,
            [float(thr.size)], thr, w,
        ])

    @property
    def n_operators(self) -> int:
        """Number of play operators."""
        return int(self.thresholds.size)

    def compiled(self) -> CompiledPlant:
        """Compiled step :func:`pi_step`, its parameters and the rest state."""
        state = np.zeros(_S_PLAY + self.n_operators)
        return CompiledPlant(pi_step, self._params.copy(), state, 0.0)

    def hysteresis_output(self, u: ArrayLike) -> np.ndarray:
        """The Prandtl–Ishlinskii operator ``Γ[u]`` from rest (V), without lag or drift."""
        u = as_signal(u, "u")
        return _pi_static(u, self.thresholds, self.weights, np.zeros(self.n_operators))

    def static_output(self, u: ArrayLike) -> np.ndarray:
        """``K Γ[u]``: the output each held input settles to (V)."""
        return self.gain * self.hysteresis_output(u)

    def __repr__(self) -> str:
        return (f"PrandtlIshlinskii(n_operators={self.n_operators}, gain={self.gain:g}, "
                f"omega_n={self.omega_n:g}, zeta={self.zeta:g}, fs={self.fs:g})")
