"""The Bouc–Wen hysteretic benchmark plant (Noël & Schoukens, 2016).

A single-degree-of-freedom oscillator with a Bouc–Wen hysteretic restoring force,

.. math::

    m \\ddot y + c \\dot y + k y + z = u, \\qquad
    \\dot z = \\alpha \\dot y - \\beta\\,(\\gamma |\\dot y|\\,|z|^{\\nu-1} z
              + \\delta \\dot y\\,|z|^{\\nu}),

with the force ``u`` in N, the displacement ``y`` in m and the hysteretic force ``z`` in N.
The benchmark integrates it with Newmark's method (``a = 0.5``, ``b = 0.25``; trapezoidal
rule for ``z``; zero-acceleration predictor and Newton–Raphson correction) at 15 kHz, 20
times the 750 Hz output rate, and decimates the displacement with FIR anti-aliasing filters
in stages 2·2·5 (MATLAB ``decimate(y, q, 'fir')``, i.e. ``fir1(30, 1/q)``).

Two ways of running it are provided:

* :class:`BoucWen`, a :class:`~hystnarx.plants.base.Plant` (online ``step`` equals batch
  ``simulate`` bit for bit). The input is held (zero-order hold) over the 20 integration
  sub-steps of each sample, as a DAQ would, and the anti-aliasing filters are the same
  ``fir1(30, 1/q)`` cascade run *causally*; this delays the output by 105 integration steps
  = 7 ms = 5.25 output samples (``antialias=False`` reads the displacement at the sample
  instant instead, without delay).
* :func:`simulate_benchmark`, which reproduces the official data files: the 750 Hz input is
  band-limited (FFT) interpolated to 15 kHz (the official generator designed its inputs at
  15 kHz and downsampled them), and the decimation is MATLAB's delay-compensated, hence
  non-causal, FIR ``decimate``. It is a batch operation and cannot run online. It matches
  the multisine test output to 2e-16 m RMS; the sine-sweep test output was decimated in a
  single stage (``decimate(y, 20, 'fir')``), and is matched to 3e-11 m RMS with
  ``stages=(20,)`` (to 8e-16 m from the sweep's analytic 15 kHz samples).

References
----------
J.P. Noël and M. Schoukens, "Hysteretic benchmark with a dynamic nonlinearity", Workshop on
Nonlinear System Identification Benchmarks, Brussels, 2016.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy
from numba import njit
from numpy.typing import ArrayLike

from .._validation import as_signal, check_choice, check_scalar
from ..errors import ConvergenceError, DivergenceError, InputError
from .base import CompiledPlant, Plant, _simulate_compiled

__all__ = ["BoucWen", "decimate_fir", "simulate_benchmark", "upsample_input"]

_N_TAPS = 31  # fir1(30, 1/q): order 30, 31 taps
_NEWTON_TOL = 1e-13  # relative tolerance on the Newton update
_NEWTON_MAXITER = 50

# parameter vector layout (shared by every kernel)
_P_M, _P_C, _P_K, _P_ALPHA, _P_BETA, _P_GAMMA, _P_DELTA, _P_NU, _P_H, _P_UPS, _P_AA = range(11)
_P_FIR = 11  # start of the stage filters: n_stages blocks of _N_TAPS coefficients
# state vector layout: integrator state, flags, then one shift register per filter stage
_S_Y, _S_V, _S_A, _S_Z, _S_ZD, _S_FAIL, _S_CNT = range(7)
_S_BUF = 7


def _stage_factors(upsample: int) -> list[int]:
    """Prime factors of ``upsample`` in increasing order (MATLAB ``factor``)."""
    out, n, p = [], upsample, 2
    while n > 1:
        while n % p == 0:
            out.append(p)
            n //= p
        p += 1
    return out


def fir1(q: int) -> np.ndarray:
    """MATLAB ``fir1(30, 1/q)``: 31-tap Hamming-window low-pass, unit DC gain."""
    return scipy.signal.firwin(_N_TAPS, 1.0 / q, window="hamming")


@njit(cache=True)
def _zdot(v, z, alpha, beta, gamma, delta, nu):  # pragma: no cover - compiled
    az = abs(z)
    if nu == 1.0:
        return alpha * v - beta * (gamma * abs(v) * z + delta * v * az)
    azn1 = az ** (nu - 1.0) if az > 0.0 else (1.0 if nu == 1.0 else 0.0)
    return alpha * v - beta * (gamma * abs(v) * azn1 * z + delta * v * az**nu)


@njit(cache=True)
def _newmark_substep(p, s, u1):  # pragma: no cover - compiled
    """Advance the integrator state ``s`` by one step ``h`` with end-point force ``u1``.

    Newmark (a = 1/2, b = 1/4) for y, trapezoidal rule (c = 1/2) for z; unknowns the new
    acceleration and hysteretic force, zero-acceleration predictor, Newton–Raphson
    correction. Returns False if Newton does not converge.
    """
    m = p[_P_M]
    c = p[_P_C]
    k = p[_P_K]
    alpha = p[_P_ALPHA]
    beta = p[_P_BETA]
    gamma = p[_P_GAMMA]
    delta = p[_P_DELTA]
    nu = p[_P_NU]
    h = p[_P_H]
    y0 = s[_S_Y]
    v0 = s[_S_V]
    a0 = s[_S_A]
    z0 = s[_S_Z]
    zd0 = s[_S_ZD]
    # predictor: zero acceleration, hysteretic force extrapolated
    a1 = 0.0
    z1 = z0 + h * zd0
    yp = y0 + h * v0 + 0.25 * h * h * a0
    vp = v0 + 0.5 * h * a0
    j11 = m + 0.5 * h * c + 0.25 * h * h * k
    ok = False
    for _ in range(_NEWTON_MAXITER):
        y1 = yp + 0.25 * h * h * a1
        v1 = vp + 0.5 * h * a1
        f = _zdot(v1, z1, alpha, beta, gamma, delta, nu)
        r1 = m * a1 + c * v1 + k * y1 + z1 - u1
        r2 = z1 - z0 - 0.5 * h * (zd0 + f)
        az = abs(z1)
        sv = 1.0 if v1 > 0.0 else (-1.0 if v1 < 0.0 else 0.0)
        sz = 1.0 if z1 > 0.0 else (-1.0 if z1 < 0.0 else 0.0)
        if nu == 1.0:
            dfdv = alpha - beta * (gamma * sv * z1 + delta * az)
            dfdz = -beta * (gamma * abs(v1) + delta * v1 * sz)
        else:
            azn1 = az ** (nu - 1.0) if az > 0.0 else 0.0
            dfdv = alpha - beta * (gamma * sv * azn1 * z1 + delta * az**nu)
            dfdz = -beta * nu * azn1 * (gamma * abs(v1) + delta * v1 * sz)
        j21 = -0.25 * h * h * dfdv
        j22 = 1.0 - 0.5 * h * dfdz
        det = j11 * j22 - j21
        da = (r1 * j22 - r2) / det
        dz = (j11 * r2 - j21 * r1) / det
        a1 -= da
        z1 -= dz
        if abs(da) <= _NEWTON_TOL * (1.0 + abs(a1)) and abs(dz) <= _NEWTON_TOL * (1.0 + abs(z1)):
            ok = True
            break
    s[_S_Y] = yp + 0.25 * h * h * a1
    s[_S_V] = vp + 0.5 * h * a1
    s[_S_A] = a1
    s[_S_Z] = z1
    s[_S_ZD] = _zdot(s[_S_V], z1, alpha, beta, gamma, delta, nu)
    return ok


@njit(cache=True)
def _push(s, off, x):  # pragma: no cover - compiled
    """Shift ``x`` into the register ``s[off:off + _N_TAPS]`` (newest first)."""
    for i in range(_N_TAPS - 1, 0, -1):
        s[off + i] = s[off + i - 1]
    s[off] = x


@njit(cache=True)
def _fir_out(p, s, stage):  # pragma: no cover - compiled
    acc = 0.0
    boff = _P_FIR + stage * _N_TAPS
    soff = _S_BUF + stage * _N_TAPS
    for i in range(_N_TAPS):
        acc += p[boff + i] * s[soff + i]
    return acc


@njit(cache=True)
def _boucwen_step(p, s, u):  # pragma: no cover - compiled
    """One 750 Hz sample: ``upsample`` Newmark sub-steps with ``u`` held; returns y_{k+1}.

    With anti-aliasing, every stage filters causally and keeps every q-th output; the
    stage factors are stored in ``p`` after the coefficients.
    """
    ups = int(p[_P_UPS])
    n_st = int(p[_P_AA])
    fac_off = _P_FIR + n_st * _N_TAPS
    # the held force may jump at t_k: the acceleration jumps with it (equilibrium at t_k+)
    s[_S_A] = (u - p[_P_C] * s[_S_V] - p[_P_K] * s[_S_Y] - s[_S_Z]) / p[_P_M]
    for _ in range(ups):
        if not _newmark_substep(p, s, u):
            s[_S_FAIL] += 1.0
        if n_st > 0:
            # cascade: stage j receives a sample; emits one every q_j
            x = s[_S_Y]
            cnt = int(s[_S_CNT]) + 1
            s[_S_CNT] = cnt % ups
            div = 1
            for st in range(n_st):
                _push(s, _S_BUF + st * _N_TAPS, x)
                div *= int(p[fac_off + st])
                if cnt % div != 0:
                    break
                x = _fir_out(p, s, st)
                if st == n_st - 1:
                    s[_S_BUF + n_st * _N_TAPS] = x
    if n_st > 0:
        return s[_S_BUF + n_st * _N_TAPS]
    return s[_S_Y]


@njit(cache=True)
def _integrate_fine(p, s, uf):  # pragma: no cover - compiled
    """Integrate on the fine grid: ``uf[n]`` is the force at ``n h``; returns y at ``n h``."""
    n = uf.shape[0]
    y = np.empty(n)
    y[0] = s[_S_Y]
    for i in range(1, n):
        if not _newmark_substep(p, s, uf[i]):
            s[_S_FAIL] += 1.0
        y[i] = s[_S_Y]
    return y


@njit(cache=True)
def _integrate_held(p, s, u):  # pragma: no cover - compiled
    """Hold each ``u[k]`` over ``upsample`` steps; returns y at every integration instant."""
    ups = int(p[_P_UPS])
    n = u.shape[0]
    y = np.empty(n * ups + 1)
    y[0] = s[_S_Y]
    for k in range(n):
        s[_S_A] = (u[k] - p[_P_C] * s[_S_V] - p[_P_K] * s[_S_Y] - s[_S_Z]) / p[_P_M]
        for j in range(ups):
            if not _newmark_substep(p, s, u[k]):
                s[_S_FAIL] += 1.0
            y[k * ups + j + 1] = s[_S_Y]
    return y


class BoucWen(Plant):
    """The Bouc–Wen hysteretic benchmark system as an online plant.

    Parameters
    ----------
    m : float
        Mass in kg (> 0).
    c : float
        Viscous damping in N·s/m (≥ 0).
    k : float
        Linear stiffness in N/m (> 0).
    alpha : float
        Bouc–Wen stiffness α in N/m (≥ 0).
    beta : float
        Bouc–Wen scale β in 1/m (≥ 0; ``beta=0`` with ``alpha=0`` gives the linear
        oscillator, ``beta=0`` alone a linear oscillator of stiffness ``k + alpha``).
    gamma, delta : float
        Shape parameters γ, δ (dimensionless).
    nu : float
        Exponent ν (≥ 1). With ν > 1 and ``gamma + delta < 0`` (the benchmark's shape) the
        hysteretic force grows super-linearly on loading and blows up in finite time; the
        simulation then raises :class:`~hystnarx.errors.ConvergenceError`.
    fs : float
        Output sample rate in Hz (> 0).
    upsample : int
        Integration steps per output sample (≥ 1); the integration rate is ``fs * upsample``.
    antialias : bool
        If True (default), pass the displacement through the benchmark's FIR anti-aliasing
        cascade (``fir1(30, 1/q)`` for each prime factor q of ``upsample``), run causally:
        the output is delayed by ``15 (1 + q1 + q1 q2 + ...)`` integration steps (7 ms,
        5.25 samples, with the defaults). If False, the output is the displacement at the
        sample instant.

    Notes
    -----
    Timing follows :mod:`hystnarx.plants.base`: ``step(u_k)`` holds the force ``u_k`` over
    the ``upsample`` integration steps of ``[t_k, t_{k+1})`` and returns ``y_{k+1}`` in m.
    The official test outputs are reproduced by :func:`simulate_benchmark`, not by this
    causal plant: its input hold (half a sample) and causal filter (5.25 samples) delay the
    output by 5.75 samples; shifted by 6 samples it is 4.8e-5 m RMS from the multisine test
    output (7 % of its RMS). Within each sample the held force enters with the acceleration
    re-balanced at ``t_k`` (``ÿ`` jumps with the force), so the hold is exact.
    """

    def __init__(
        self,
        *,
        m: float = 2.0,
        c: float = 10.0,
        k: float = 5e4,
        alpha: float = 5e4,
        beta: float = 1e3,
        gamma: float = 0.8,
        delta: float = -1.1,
        nu: float = 1.0,
        fs: float = 750.0,
        upsample: int = 20,
        antialias: bool = True,
    ) -> None:
        super().__init__()
        self.m = check_scalar(m, "m", positive=True)
        self.c = check_scalar(c, "c", nonnegative=True)
        self.k = check_scalar(k, "k", positive=True)
        self.alpha = check_scalar(alpha, "alpha", nonnegative=True)
        self.beta = check_scalar(beta, "beta", nonnegative=True)
        self.gamma = check_scalar(gamma, "gamma")
        self.delta = check_scalar(delta, "delta")
        self.nu = check_scalar(nu, "nu", low=1.0)
        self.fs = check_scalar(fs, "fs", positive=True)
        self.upsample = check_scalar(upsample, "upsample", integer=True, low=1, high=10_000)
        if not isinstance(antialias, (bool, np.bool_)):
            raise InputError("antialias", f"must be True or False, got {antialias!r}")
        self.antialias = bool(antialias)

    # ------------------------------------------------------------------ properties
    @property
    def integration_step(self) -> float:
        """Integration time step ``h = 1 / (fs · upsample)`` in s."""
        return 1.0 / (self.fs * self.upsample)

    @property
    def stages(self) -> list[int]:
        """Decimation factors of the anti-aliasing cascade (prime factors of ``upsample``)."""
        return _stage_factors(self.upsample)

    @property
    def filter_delay(self) -> float:
        """Delay of the causal anti-aliasing cascade in output samples (0 without it)."""
        if not self.antialias:
            return 0.0
        d, r = 0.0, 1
        for q in self.stages:
            d += (_N_TAPS - 1) / 2 * r
            r *= q
        return d / self.upsample

    def linear_resonance(self) -> tuple[float, float]:
        """Resonance of the linear part ``m ÿ + c ẏ + (k + α) y`` (the small-``z`` limit).

        Returns
        -------
        f_n : float
            Undamped natural frequency ``sqrt((k + α) / m) / 2π`` in Hz.
        zeta : float
            Damping ratio ``c / (2 sqrt((k + α) m))``.
        """
        kt = self.k + self.alpha
        return math.sqrt(kt / self.m) / (2 * math.pi), self.c / (2 * math.sqrt(kt * self.m))

    def _params(self, antialias: bool) -> np.ndarray:
        st = self.stages if antialias else []
        head = [
            self.m,
            self.c,
            self.k,
            self.alpha,
            self.beta,
            self.gamma,
            self.delta,
            self.nu,
            self.integration_step,
            float(self.upsample),
            float(len(st)),
        ]
        coefs = [fir1(q) for q in st]
        return np.concatenate([np.asarray(head), *coefs, np.asarray(st, dtype=float)])

    def compiled(self) -> CompiledPlant:
        """Compiled step, parameters and reset state (see :mod:`hystnarx.plants.base`)."""
        params = self._params(self.antialias)
        n_st = int(params[_P_AA])
        state = np.zeros(_S_BUF + n_st * _N_TAPS + 1)
        # at rest: y = v = z = 0; each step sets the acceleration consistent with its force
        return CompiledPlant(_boucwen_step, params, state, 0.0)

    # -------------------------------------------------------------- checked wrappers
    @staticmethod
    def _check_state(state: np.ndarray, y: np.ndarray | float) -> None:
        if state[_S_FAIL] > 0:
            raise ConvergenceError(
                f"Newton–Raphson did not converge in {int(state[_S_FAIL])} integration steps"
            )
        arr = np.atleast_1d(y)
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.argmax(bad))
            raise DivergenceError(f"the Bouc–Wen simulation diverged at sample {i}", i)

    def step(self, u: float) -> float:
        """Hold ``u`` (N) for one sample period; return the displacement (m) at the next."""
        y = super().step(u)
        self._check_state(self._online.state, y)
        return y

    def simulate(self, u: ArrayLike) -> np.ndarray:
        """Simulate from rest; ``y[0] = 0`` and ``y[k+1]`` follows ``u[k]`` (see module doc).

        Parameters
        ----------
        u : array_like, shape (N,)
            Force in N at ``fs``.

        Returns
        -------
        ndarray, shape (N,)
            Displacement in m; identical to ``reset()`` followed by ``step`` calls.
        """
        u = as_signal(u, "u")
        c = self.compiled()
        y = _simulate_compiled(c.step, c.params, c.state, float(c.y0), u)
        self._check_state(c.state, y)
        return y

    def simulate_fine(self, u: ArrayLike) -> np.ndarray:
        """Displacement at every integration instant, without the anti-aliasing filter.

        Parameters
        ----------
        u : array_like, shape (N,)
            Force in N at ``fs``, each sample held for one sample period (as in
            :meth:`step`).

        Returns
        -------
        ndarray, shape (N · upsample + 1,)
            Displacement in m at ``n h``, ``n = 0 … N · upsample``; every ``upsample``-th
            sample equals ``BoucWen(antialias=False).simulate(u)``.
        """
        u = as_signal(u, "u")
        p = self._params(False)
        s = np.zeros(_S_BUF + 1)
        y = _integrate_held(p, s, u)
        self._check_state(s, y)
        return y

    def integrate(self, u_fine: ArrayLike) -> np.ndarray:
        """Integrate on the fine grid from rest, given the force at every step (no filter).

        The force is taken as varying continuously (linearly within each step, by the
        trapezoidal rule), as in the benchmark's generator; the initial acceleration is
        ``u_fine[0] / m``.

        Parameters
        ----------
        u_fine : array_like, shape (M,)
            Force in N at the integration instants ``n h``, ``h = 1 / (fs · upsample)``.

        Returns
        -------
        ndarray, shape (M,)
            Displacement in m at the same instants (``y[0] = 0``).
        """
        uf = as_signal(u_fine, "u_fine")
        p = self._params(False)
        s = np.zeros(_S_BUF + 1)
        s[_S_A] = uf[0] / self.m
        y = _integrate_fine(p, s, uf)
        self._check_state(s, y)
        return y


# ---------------------------------------------------------------------------------------
# reproduction of the official data files


def upsample_input(
    u: ArrayLike, factor: int = 20, *, method: str = "fft", periodic: bool = False
) -> np.ndarray:
    """Interpolate a force record to the integration grid.

    Parameters
    ----------
    u : array_like, shape (N,)
        Samples ``u[k] = u(k T)``.
    factor : int
        Upsampling factor (20 in the benchmark).
    method : {"fft", "zoh", "linear"}
        ``"fft"``: band-limited (trigonometric) interpolation; exact for a periodic
        multisine below the Nyquist frequency when ``periodic`` is True. A transient record
        is extended at both ends by odd reflection about its end values (tapered to zero
        far from the record) before the FFT, which interpolates a smooth record that
        starts from rest (the sine sweep) without Gibbs ringing; only the samples from
        ``t = 0`` on are returned. ``"zoh"``: each
        sample held for ``factor`` steps. ``"linear"``: straight lines between samples.
    periodic : bool
        Treat ``u`` as one period of a periodic signal.

    Returns
    -------
    ndarray, shape (N · factor,)
        ``uf[n]`` is the force at ``n T / factor``, with ``uf[k · factor] = u[k]``.
    """
    u = as_signal(u, "u", min_length=2)
    factor = check_scalar(factor, "factor", integer=True, low=1)
    check_choice(method, "method", ("fft", "zoh", "linear"))
    n = u.size
    if method == "zoh":
        return np.repeat(u, factor)
    if method == "linear":
        nxt = np.roll(u, -1) if periodic else np.append(u[1:], u[-1])
        w = np.arange(factor) / factor
        return (u[:, None] * (1 - w) + nxt[:, None] * w).reshape(-1)
    if periodic:
        return _fft_interp(u, factor)
    # transient: extend both ends by odd reflection (smooth continuation, no kink at the
    # ends), taper the extensions to zero so that the FFT's wrap-around is smooth too
    pad = min(n - 1, 2048)
    head = 2 * u[0] - u[pad:0:-1]
    tail = 2 * u[-1] - u[-2 : -pad - 2 : -1]
    taper = np.sin(0.5 * np.pi * np.arange(pad) / pad) ** 2  # 0 → 1
    ext = np.concatenate([head * taper, u, tail * taper[::-1]])
    uf = _fft_interp(ext, factor)
    return uf[pad * factor : (pad + n) * factor]


def _fft_interp(x: np.ndarray, factor: int) -> np.ndarray:
    n = x.size
    spec = np.fft.rfft(x)
    m = n * factor
    full = np.zeros(m // 2 + 1, dtype=complex)
    if n % 2 == 0:
        full[: n // 2] = spec[: n // 2]
        full[n // 2] = 0.5 * spec[n // 2]  # split the Nyquist bin between ±fs/2
    else:
        full[: n // 2 + 1] = spec
    return np.fft.irfft(full, m) * factor


def decimate_fir(y: ArrayLike, q: int, *, periodic: bool = False) -> np.ndarray:
    """MATLAB ``decimate(y, q, 'fir')``: ``fir1(30, 1/q)`` single pass, delay removed.

    The filter is applied once (not forward-backward), centred on each kept sample, so the
    output ``out[j]`` is the filtered value at input sample ``q j``. A transient record is
    extended at both ends by odd reflection about its end values (as MATLAB does); a
    periodic record is filtered circularly.

    Parameters
    ----------
    y : array_like, shape (M,)
        Record at the high rate.
    q : int
        Decimation factor (≥ 2).
    periodic : bool
        Filter circularly.

    Returns
    -------
    ndarray, shape (ceil(M / q),)
    """
    y = as_signal(y, "y", min_length=2 * _N_TAPS + 1)
    q = check_scalar(q, "q", integer=True, low=2)
    b = fir1(q)
    half = (_N_TAPS - 1) // 2
    nfilt = _N_TAPS
    if periodic:
        ext = np.concatenate([y[-half:], y, y[:half]])
    else:
        head = 2 * y[0] - y[nfilt - 1 : 0 : -1]  # 2 y(1) - y(nfilt:-1:2) in MATLAB
        tail = 2 * y[-1] - y[-2 : -2 * nfilt - 2 : -1]
        ext = np.concatenate([head[-half:], y, tail[:half]])
    full = np.convolve(ext, b, mode="valid")  # full[i] centred on y[i]
    return full[::q]


def simulate_benchmark(
    u: ArrayLike,
    *,
    periodic: bool = False,
    n_periods: int = 3,
    interpolation: str = "fft",
    stages: Sequence[int] | None = None,
    plant: BoucWen | None = None,
) -> np.ndarray:
    """Reproduce the benchmark's noise-free output for a 750 Hz input record.

    The steps of the official generator: interpolate ``u`` to the integration rate
    (:func:`upsample_input`), integrate from rest with Newmark–Newton
    (:meth:`BoucWen.integrate`), then decimate by each prime factor of ``upsample`` with
    :func:`decimate_fir`. This is a batch, non-causal computation (the decimation filters
    are centred); :class:`BoucWen` is the causal, online counterpart.

    Parameters
    ----------
    u : array_like, shape (N,)
        Force in N at ``fs`` (750 Hz).
    periodic : bool
        ``u`` is one period of a periodic input (the multisine test set): the period is
        repeated ``n_periods`` times from rest, the last period is kept, and filtering is
        circular (steady state). Otherwise ``u`` starts from rest (the sine-sweep test set).
    n_periods : int
        Periods simulated when ``periodic`` (≥ 2; the transient of the benchmark system
        decays within one 10.9 s period).
    interpolation : {"fft", "zoh", "linear"}
        How the input is brought to the integration grid; ``"fft"`` matches the official
        data best (see :func:`upsample_input`).
    stages : sequence of int, optional
        Decimation factors applied in turn, whose product must be ``plant.upsample``.
        Default: the prime factors of ``upsample`` (2·2·5), which reproduces the multisine
        files. The sine-sweep file was decimated in one stage: use ``stages=(20,)``
        (see Notes).
    plant : BoucWen, optional
        System parameters; defaults to the benchmark's.

    Returns
    -------
    ndarray, shape (N,)
        Displacement in m at ``fs``.

    Notes
    -----
    Agreement with the official noise-free test outputs (RMS of the difference):

    * multisine test (``periodic=True``, defaults): 2.2e-16 m (3e-13 of the output RMS);
    * sine-sweep test (``stages=(20,)``): 2.7e-11 m (4e-8 of the output RMS) from the
      750 Hz record, 1.3e-14 m away from its last 200 samples, whose interpolation needs
      the unknown input after the record's end; 7.8e-16 m when the integration is fed the
      sweep's analytic 15 kHz samples ``40 sin(2π(18 t + t²/12))`` instead. With the
      default 2·2·5 stages the sweep is matched only to 2.3e-6 m: the single 31-tap
      ``fir1(30, 1/20)`` at 15 kHz attenuates the 18–52 Hz band by 2.5e-6·f² (f in Hz)
      instead of 2.3e-7·f² for the cascade.

    ZOH input (``interpolation="zoh"``) misses the multisine test by 1.0e-4 m (a
    half-sample delay), linear interpolation by 7.4e-6 m.
    """
    plant = BoucWen() if plant is None else plant
    if not isinstance(plant, BoucWen):
        raise InputError("plant", f"must be a BoucWen, got {type(plant).__name__}")
    u = as_signal(u, "u", min_length=2 * _N_TAPS + 1)
    n_periods = check_scalar(n_periods, "n_periods", integer=True, low=2)
    r = plant.upsample
    if stages is None:
        stages = plant.stages
    stages = [check_scalar(q, "stages", integer=True, low=2) for q in stages]
    if math.prod(stages) != r:
        raise InputError("stages", f"product {math.prod(stages)} differs from upsample = {r}")
    uf = upsample_input(u, r, method=interpolation, periodic=periodic)
    if periodic:
        n_f = uf.size
        yf = plant.integrate(np.tile(uf, n_periods))[-n_f:]
    else:
        yf = plant.integrate(uf)
    for q in stages:
        yf = decimate_fir(yf, q, periodic=periodic)
    return yf[: u.size]
