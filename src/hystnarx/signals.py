"""Excitation and reference signals.

Every generator returns a 1-D float64 array sampled at ``fs`` (Hz), sample ``k`` at time
``t_k = k/fs`` (s). The length is given either as a number of samples ``n`` (first,
positional) or as ``duration=`` in seconds (``n = round(duration · fs)``), never both; all
other arguments are keyword-only. Amplitudes are in the unit of the signal (V for the
circuit). Random generators take ``seed`` (an int or a ``numpy.random.Generator``; same seed,
same numbers).

The identification input of the paper (§III-A) is :func:`filtered_noise`: white Gaussian
noise low-pass filtered by a Blackman–Harris FIR with a 6 Hz cut-off at 800 Hz. The two
tracking references of Fig. 10 are :func:`paper_reference`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy
from numpy.typing import ArrayLike

from ._validation import as_signal, check_choice, check_scalar, make_rng
from .errors import InputError

__all__ = [
    "filtered_noise",
    "fir_lowpass",
    "loading_unloading",
    "multisine",
    "n_samples",
    "paper_reference",
    "sine",
    "staircase",
    "step",
    "time_vector",
    "triangle",
]

_MAX_SAMPLES = 2**31


def n_samples(n: int | None, *, fs: float, duration: float | None = None) -> int:
    """Number of samples from ``n`` or from ``duration`` (s) at ``fs`` (Hz) (exactly one)."""
    fs = check_scalar(fs, "fs", positive=True)
    if (n is None) == (duration is None):
        raise InputError("n", "give exactly one of n (samples) and duration (s)")
    if n is not None:
        return check_scalar(n, "n", integer=True, low=1, high=_MAX_SAMPLES)
    d = check_scalar(duration, "duration", positive=True)
    k = round(d * fs)
    if k < 1:
        raise InputError("duration", f"gives no sample at fs = {fs:g} Hz ({d:g} s)")
    if k > _MAX_SAMPLES:
        raise InputError("duration", f"gives too many samples ({k})")
    return k


def time_vector(n: int | None = None, *, fs: float, duration: float | None = None) -> np.ndarray:
    """Sample instants ``t_k = k/fs`` in s, ``k = 0..n-1``."""
    k = n_samples(n, fs=fs, duration=duration)
    return np.arange(k, dtype=np.float64) / float(fs)


def fir_lowpass(*, fs: float, cutoff: float = 6.0, order: int | None = None) -> np.ndarray:
    """Blackman–Harris-windowed FIR low-pass (``scipy.signal.firwin``), ``order + 1`` taps.

    Parameters
    ----------
    fs : float
        Sample rate in Hz.
    cutoff : float
        Cut-off (−6 dB point) in Hz, ``0 < cutoff < fs/2``.
    order : int, optional
        Filter order (even; an odd value is raised by one). Default
        ``2 · ceil(4 · fs/cutoff)``, which makes the transition band about ``cutoff`` wide
        (the Blackman–Harris main lobe spans ≈ 8 bins).
    """
    fs = check_scalar(fs, "fs", positive=True)
    cutoff = check_scalar(cutoff, "cutoff", positive=True)
    if cutoff >= fs / 2:
        raise InputError("cutoff", f"must be below the Nyquist frequency {fs / 2:g} Hz")
    if order is None:
        order = 2 * math.ceil(4.0 * fs / cutoff)
    order = check_scalar(order, "order", integer=True, low=2, high=2**22)
    order += order % 2
    return scipy.signal.firwin(order + 1, cutoff, window="blackmanharris", fs=fs)


def filtered_noise(
    n: int | None = None,
    *,
    fs: float,
    duration: float | None = None,
    cutoff: float = 6.0,
    order: int | None = None,
    rms: float = 1.0,
    mean: float = 0.0,
    seed: int | np.random.Generator | None = None,
) -> np.ndarray:
    """White Gaussian noise low-pass filtered by a Blackman–Harris FIR (the paper's input).

    The filter (:func:`fir_lowpass`) is run over ``n + order`` white samples and only the
    ``n`` fully-formed outputs are kept (no start-up transient). The result is shifted to
    zero sample mean, scaled to sample RMS ``rms`` and offset by ``mean``; i.e.
    ``x.mean() == mean`` and ``(x − mean).std() == rms`` (up to rounding).

    Parameters
    ----------
    n : int, optional
        Number of samples (or give ``duration`` in s).
    fs : float
        Sample rate in Hz (800 in the paper).
    cutoff : float
        Cut-off in Hz (6 in the paper).
    order : int, optional
        FIR order; see :func:`fir_lowpass`.
    rms : float
        RMS of the zero-mean part, in the unit of the signal (≥ 0).
    mean : float
        Mean value.
    seed : int or Generator, optional
        Random seed.
    """
    k = n_samples(n, fs=fs, duration=duration)
    h = fir_lowpass(fs=fs, cutoff=cutoff, order=order)
    rms = check_scalar(rms, "rms", nonnegative=True)
    mean = check_scalar(mean, "mean")
    rng = make_rng(seed)
    white = rng.standard_normal(k + h.size - 1)
    x = scipy.signal.fftconvolve(white, h, mode="valid")
    x = x - x.mean()
    sd = float(np.sqrt(np.mean(x * x)))
    if sd > 0:
        x *= rms / sd
    else:  # n == 1: a single sample has no AC part
        x[:] = 0.0
    return np.ascontiguousarray(x + mean, dtype=np.float64)


def sine(
    n: int | None = None,
    *,
    fs: float,
    frequency: float,
    duration: float | None = None,
    amplitude: float = 1.0,
    offset: float = 0.0,
    phase: float = 0.0,
) -> np.ndarray:
    """``offset + amplitude · sin(2π f t + phase)``; ``frequency`` in Hz, ``phase`` in rad."""
    t = time_vector(n, fs=fs, duration=duration)
    f = check_scalar(frequency, "frequency", nonnegative=True)
    a = check_scalar(amplitude, "amplitude")
    o = check_scalar(offset, "offset")
    ph = check_scalar(phase, "phase")
    return o + a * np.sin(2.0 * np.pi * f * t + ph)


def multisine(
    n: int | None = None,
    *,
    fs: float,
    frequencies: Sequence[float],
    amplitudes: Sequence[float],
    duration: float | None = None,
    phases: Sequence[float] | None = None,
    offset: float = 0.0,
) -> np.ndarray:
    """``offset + Σ_i A_i sin(2π f_i t + φ_i)``; frequencies in Hz, phases in rad."""
    t = time_vector(n, fs=fs, duration=duration)
    f = as_signal(frequencies, "frequencies")
    a = as_signal(amplitudes, "amplitudes")
    if a.size != f.size:
        raise InputError("amplitudes", f"needs {f.size} values (one per frequency), got {a.size}")
    if np.any(f < 0):
        raise InputError("frequencies", "must be ≥ 0")
    ph = np.zeros(f.size) if phases is None else as_signal(phases, "phases")
    if ph.size != f.size:
        raise InputError("phases", f"needs {f.size} values (one per frequency), got {ph.size}")
    o = check_scalar(offset, "offset")
    x = np.full(t.size, o)
    for fi, ai, pi in zip(f, a, ph, strict=True):
        x += ai * np.sin(2.0 * np.pi * fi * t + pi)
    return x


def _triangle_wave(theta: np.ndarray) -> np.ndarray:
    """Unit triangle in phase with ``sin``: 0 at θ = 0 rising, +1 at π/2, −1 at 3π/2."""
    c = np.mod(theta / (2.0 * np.pi) + 0.25, 1.0)  # 0 at the minimum
    return 1.0 - 4.0 * np.abs(c - 0.5)


def triangle(
    n: int | None = None,
    *,
    fs: float,
    frequency: float,
    duration: float | None = None,
    amplitude: float = 1.0,
    offset: float = 0.0,
    phase: float = 0.0,
) -> np.ndarray:
    """Symmetric triangle wave in phase with :func:`sine` (same arguments and units).

    ``offset + amplitude · tri(2π f t + phase)`` where ``tri`` is 0 at phase 0 and rising,
    +1 at π/2 and −1 at 3π/2: constant rate ``4 · amplitude · frequency`` (unit/s).
    """
    t = time_vector(n, fs=fs, duration=duration)
    f = check_scalar(frequency, "frequency", positive=True)
    a = check_scalar(amplitude, "amplitude")
    o = check_scalar(offset, "offset")
    ph = check_scalar(phase, "phase")
    return o + a * _triangle_wave(2.0 * np.pi * f * t + ph)


def loading_unloading(
    amplitudes: ArrayLike,
    *,
    fs: float,
    frequency: float,
    offset: float = 0.0,
) -> np.ndarray:
    """Concatenated triangle cycles of the given amplitudes (nested loading–unloading loops).

    Each cycle lasts ``1/frequency`` s, starts and ends at ``offset`` and goes up to
    ``offset + A`` (loading), down to ``offset − A`` (unloading) and back. Increasing
    amplitudes trace minor loops growing into the major loop.

    Parameters
    ----------
    amplitudes : array_like
        Peak amplitudes of the cycles (≥ 0), in the unit of the signal.
    fs : float
        Sample rate in Hz.
    frequency : float
        Cycle frequency in Hz.
    offset : float
        Centre value.
    """
    amps = as_signal(amplitudes, "amplitudes")
    if np.any(amps < 0):
        raise InputError("amplitudes", "must be ≥ 0")
    f = check_scalar(frequency, "frequency", positive=True)
    per = n_samples(None, fs=fs, duration=1.0 / f)
    cycle = _triangle_wave(2.0 * np.pi * np.arange(per) / per)
    o = check_scalar(offset, "offset")
    return o + (amps[:, None] * cycle[None, :]).ravel()


def step(
    n: int | None = None,
    *,
    fs: float,
    duration: float | None = None,
    at: float = 0.0,
    initial: float = 0.0,
    final: float = 1.0,
) -> np.ndarray:
    """Step from ``initial`` to ``final`` at time ``at`` (s): ``x_k = final`` for ``t_k ≥ at``."""
    t = time_vector(n, fs=fs, duration=duration)
    at = check_scalar(at, "at", nonnegative=True)
    x0 = check_scalar(initial, "initial")
    x1 = check_scalar(final, "final")
    return np.where(t >= at - 1e-9 / fs, x1, x0).astype(np.float64)


def staircase(levels: ArrayLike, hold: float, *, fs: float) -> np.ndarray:
    """Piecewise-constant signal through ``levels``, each held for ``hold`` seconds.

    Parameters
    ----------
    levels : array_like
        The successive values.
    hold : float
        Holding time of each level in s (``round(hold · fs) ≥ 1`` samples).
    fs : float
        Sample rate in Hz.
    """
    lv = as_signal(levels, "levels")
    hold = check_scalar(hold, "hold", positive=True)
    per = n_samples(None, fs=fs, duration=hold)
    return np.repeat(lv, per)


def paper_reference(which: str, *, duration: float, fs: float = 800.0) -> np.ndarray:
    """The tracking references of the paper's Fig. 10 (in V, ``t`` in s).

    ``"sine"``: ``2 + 2 sin(4πt)``; ``"multi"``:
    ``4 sin(πt) + 1.2 sin(4πt) + 1.5 sin(8πt) + 0.8 sin(6πt)``.
    """
    check_choice(which, "which", ("sine", "multi"))
    if which == "sine":
        return sine(fs=fs, duration=duration, frequency=2.0, amplitude=2.0, offset=2.0)
    return multisine(
        fs=fs, duration=duration, frequencies=[0.5, 2.0, 4.0, 3.0],
        amplitudes=[4.0, 1.2, 1.5, 0.8],
    )
