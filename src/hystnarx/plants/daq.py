"""A data-acquisition layer around any plant: DAC and ADC quantisation, clipping, noise.

The paper drives its circuit through an NI DAQPad-6259 (16-bit DAC and ADC, §III-A).
:class:`DAQ` reproduces what such a card does to the signals:

* the commanded input is clipped to ``input_range`` and quantised to the DAC's ``2**bits``
  levels (``LSB = (hi − lo)/(2**bits − 1)``, both range ends representable), then held by
  the plant's zero-order hold;
* the plant's output is disturbed by optional white Gaussian measurement noise of RMS
  ``noise_rms`` (V), then clipped to ``output_range`` and quantised by the ADC.

The noise is a seeded sequence consumed in order, one value per reading: ``y_0`` at
:meth:`~hystnarx.plants.base.Plant.reset` uses the first value and every :meth:`step` the
next, and :meth:`simulate` draws the same sequence afresh, so online and batch runs give the
same numbers bit for bit. ``seed=None`` draws a seed once, at construction.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from .._validation import as_signal, check_scalar, make_rng
from ..errors import InputError
from .base import CompiledPlant, Plant

__all__ = ["DAQ", "quantise"]

_P_IN_LO, _P_IN_HI, _P_IN_LSB, _P_OUT_LO, _P_OUT_HI, _P_OUT_LSB = range(6)
_N_HEAD = 6


def quantise(x: ArrayLike, lo: float, hi: float, bits: int) -> np.ndarray:
    """Clip ``x`` to ``[lo, hi]`` and round it to the nearest of ``2**bits`` uniform levels.

    Parameters
    ----------
    x : array_like
        Values in the unit of the range (V).
    lo, hi : float
        Range ends (``lo < hi``), both representable.
    bits : int
        Resolution in bits (1–32).
    """
    lsb = (hi - lo) / (2.0**bits - 1.0)
    return _quantise(np.asarray(x, dtype=np.float64), lo, hi, lsb)


def _quantise(x: np.ndarray, lo: float, hi: float, lsb: float) -> np.ndarray:
    c = np.minimum(np.maximum(x, lo), hi)
    return np.minimum(lo + np.rint((c - lo) / lsb) * lsb, hi)


@njit(cache=True)
def _quantise_scalar(x, lo, hi, lsb):  # pragma: no cover - compiled
    c = min(max(x, lo), hi)
    return min(lo + np.rint((c - lo) / lsb) * lsb, hi)


@cache
def _wrap_step(inner_step: Any) -> Any:
    """Compiled DAQ step around ``inner_step`` (one compilation per inner plant type).

    A closure over another dispatcher cannot be cached on disk by numba, so this wrapper
    is compiled once per process (``cache=False``).
    """

    @njit(cache=False)
    def daq_step(params, state, u):  # pragma: no cover - compiled
        uq = _quantise_scalar(u, params[_P_IN_LO], params[_P_IN_HI], params[_P_IN_LSB])
        y = inner_step(params[_N_HEAD:], state, uq)
        return _quantise_scalar(y, params[_P_OUT_LO], params[_P_OUT_HI], params[_P_OUT_LSB])

    return daq_step


def _check_range(value: Any, name: str) -> tuple[float, float]:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise InputError(name, f"must be a pair (low, high), got {value!r}") from None
    lo = check_scalar(lo, name)
    hi = check_scalar(hi, name)
    if not hi > lo:
        raise InputError(name, f"needs low < high, got ({lo:g}, {hi:g})")
    return lo, hi


class DAQ(Plant):
    """A plant seen through a DAQ card: quantised, clipped input and output, measurement noise.

    Parameters
    ----------
    plant : Plant
        The plant to wrap (its ``fs`` is the DAQ's sample rate).
    bits : int
        DAC and ADC resolution in bits (16 for the NI DAQPad-6259).
    input_range, output_range : (float, float)
        DAC and ADC ranges in V (±10 V by default).
    noise_rms : float
        RMS of the Gaussian measurement noise added before the ADC, in V (≥ 0).
    seed : int or None
        Seed of the noise sequence.

    Notes
    -----
    :meth:`compiled` exposes the **noise-free** quantised plant (compiled closed loops add
    their own measurement noise); :meth:`reset`, :meth:`step`, :meth:`simulate` and
    :meth:`acquire` include the noise.
    """

    def __init__(
        self,
        plant: Plant,
        *,
        bits: int = 16,
        input_range: tuple[float, float] = (-10.0, 10.0),
        output_range: tuple[float, float] = (-10.0, 10.0),
        noise_rms: float = 0.0,
        seed: int | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(plant, Plant):
            raise InputError("plant", f"must be a Plant, got {type(plant).__name__}")
        self.plant = plant
        self.bits = check_scalar(bits, "bits", integer=True, low=1, high=32)
        self.input_range = _check_range(input_range, "input_range")
        self.output_range = _check_range(output_range, "output_range")
        self.noise_rms = check_scalar(noise_rms, "noise_rms", nonnegative=True)
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        make_rng(seed)  # validates
        self.seed = int(seed)
        self._rng: np.random.Generator | None = None

    @property
    def fs(self) -> float:  # type: ignore[override]
        """Sample rate in Hz (that of the wrapped plant)."""
        return float(self.plant.fs)

    @property
    def input_lsb(self) -> float:
        """DAC step in V."""
        lo, hi = self.input_range
        return (hi - lo) / (2.0**self.bits - 1.0)

    @property
    def output_lsb(self) -> float:
        """ADC step in V."""
        lo, hi = self.output_range
        return (hi - lo) / (2.0**self.bits - 1.0)

    def quantise_input(self, u: ArrayLike) -> np.ndarray:
        """What the DAC writes for the commanded ``u`` (V): clipped and quantised."""
        lo, hi = self.input_range
        return _quantise(np.asarray(u, dtype=np.float64), lo, hi, self.input_lsb)

    def quantise_output(self, y: ArrayLike) -> np.ndarray:
        """What the ADC reads for an analog ``y`` (V): clipped and quantised (no noise)."""
        lo, hi = self.output_range
        return _quantise(np.asarray(y, dtype=np.float64), lo, hi, self.output_lsb)

    # ------------------------------------------------------------------ Plant protocol
    def compiled(self) -> CompiledPlant:
        """The noise-free quantised plant in compiled form (see class Notes)."""
        inner = self.plant.compiled()
        head = np.array([*self.input_range, self.input_lsb, *self.output_range, self.output_lsb])
        params = np.concatenate([head, np.asarray(inner.params, dtype=np.float64)])
        y0 = float(self.quantise_output(inner.y0))
        return CompiledPlant(_wrap_step(inner.step), params, inner.state, y0)

    def _read(self, y: float) -> float:
        noise = self._rng.standard_normal() * self.noise_rms if self.noise_rms > 0 else 0.0
        return float(self.quantise_output(y + noise))

    def reset(self) -> float:
        """Reset the plant and the noise sequence; return the first reading ``y_0`` (V)."""
        self._rng = make_rng(self.seed)
        return self._read(self.plant.reset())

    def step(self, u: float) -> float:
        """Write ``u`` (V) through the DAC, hold it one period, return the ADC reading."""
        if self._rng is None:
            self.reset()
        u = float(u)
        if not np.isfinite(u):
            raise InputError("u", f"must be finite, got {u}")
        return self._read(self.plant.step(float(self.quantise_input(u))))

    def simulate(self, u: ArrayLike) -> np.ndarray:
        """Readings ``y`` (V) for commands ``u`` (V) from the reset state (see module doc)."""
        u = as_signal(u, "u")
        y = self.plant.simulate(self.quantise_input(u))
        if self.noise_rms > 0:
            y = y + make_rng(self.seed).standard_normal(y.size) * self.noise_rms
        return self.quantise_output(y)

    def acquire(self, u: ArrayLike) -> np.ndarray:
        """Run an acquisition: write ``u`` (V) sample by sample, return the readings (V)."""
        return self.simulate(u)

    def __repr__(self) -> str:
        return (
            f"DAQ({self.plant!r}, bits={self.bits}, input_range={self.input_range}, "
            f"output_range={self.output_range}, noise_rms={self.noise_rms:g}, seed={self.seed})"
        )
