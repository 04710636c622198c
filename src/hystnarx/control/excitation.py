"""The excitation for identifying a compensated system's transfer function (eq. 17).

After inverse compensation the PID sees a nearly linear system: the residual dynamics of
the plant and the delay of the loop (the compensator's look-ahead ``lead``, the DAQ's
one-sample hold). :func:`identify_tf` needs an input that excites that system where the
controller will work — around the closed loop's crossover — and far enough beyond it to see
the delay, but not much further (energy above the band only feeds noise into the fit). A
fixed guess (a 5 Hz or a 40 Hz low-pass noise at 800 Hz) can miss the band entirely: the
delay then comes out as zero or the fit is poorly determined.

:func:`excitation_for_tf` proposes the excitation from what is known beforehand, a rough
model of the dynamics (e.g. the plant's linear part, or a previous identification) and the
loop's delay, by three rules (all frequencies in rad/sample, ``h`` = 1 sample):

1. expected crossover ``ω_c = min(0.5, 0.5/L, 2 ω_b)``: the ``ω_c h ≤ 0.5`` bound of a
   controller at the plant's sample rate (Åström & Wittenmark, *Computer-Controlled
   Systems*, 1997, §8), the delay bound (a PI on ``e^{−Ls}`` reaches 60° of phase margin
   near ``ω_c ≈ 0.52/L``) and twice the dynamics' −3 dB bandwidth ``ω_b``;
2. excitation band ``ω_e = max(3 ω_c, 1.5 ω_b)``, at most ``0.8 π`` (80 % of Nyquist):
   three times the crossover, so that the phase near and above it — where the delay and
   the margins are decided — is measured;
3. length: at least 30 settling times ``5 τ_slow + L`` of the slowest pole, 100 periods of
   the band edge and 2 000 samples.

The result is a :class:`ExcitationDesign` whose :meth:`~ExcitationDesign.signal` draws the
paper's kind of input (:func:`~hystnarx.signals.filtered_noise`) with that band.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .._validation import check_scalar
from ..errors import InputError
from ..signals import filtered_noise
from .tf import TransferFunction

#: ω_c h bound of the expected crossover (rad/sample); see the module docstring.
_WC_H_MAX = 0.5
#: Highest excitation band as a fraction of the Nyquist frequency.
_BAND_MAX = 0.8


@dataclass(frozen=True)
class ExcitationDesign:
    """A proposed identification input (see :func:`excitation_for_tf`).

    Attributes
    ----------
    fs : float
        Sample rate (Hz).
    cutoff : float
        Cut-off of the low-pass noise (Hz); ``band * fs / (2π)``.
    band : float
        Excitation band edge ``ω_e`` (rad/sample).
    expected_crossover : float
        The crossover ``ω_c`` the band is built around (rad/sample).
    dynamics_bandwidth : float
        −3 dB bandwidth of the model (rad/sample; nan without a model).
    delay : float
        Total delay assumed, model plus loop (samples).
    n_samples : int
        Proposed record length.
    rms, mean : float
        Amplitude of the noise and its mean (the operating point), as given.
    reasons : tuple of str
        Which rule set the band and the length.
    """

    fs: float
    cutoff: float
    band: float
    expected_crossover: float
    dynamics_bandwidth: float
    delay: float
    n_samples: int
    rms: float
    mean: float
    reasons: tuple[str, ...] = field(default=())

    def signal(self, seed: int | np.random.Generator | None = None,
               n: int | None = None) -> np.ndarray:
        """Low-pass filtered noise with this band (:func:`~hystnarx.signals.filtered_noise`)."""
        k = self.n_samples if n is None else int(check_scalar(n, "n", integer=True, low=1))
        return filtered_noise(k, fs=self.fs, cutoff=self.cutoff, rms=self.rms,
                              mean=self.mean, seed=seed)

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (JSON-ready)."""
        return asdict(self)


def _bandwidth(model: TransferFunction) -> float:
    """−3 dB bandwidth in rad/sample (fastest pole magnitude for a model without DC gain)."""
    poles = model.poles
    dc = model.dc_gain
    if not math.isfinite(dc) or dc == 0.0:
        mags = np.abs(poles[np.abs(poles) > 0])
        return float(np.max(mags)) if mags.size else math.nan
    w = np.logspace(-6, math.log10(math.pi), 4000)
    mag = np.abs(np.polyval(model.num, 1j * w) / np.polyval(model.den, 1j * w))
    below = np.flatnonzero(mag < abs(dc) / math.sqrt(2.0))
    return float(w[below[0]]) if below.size else math.pi


def excitation_for_tf(
    model: TransferFunction | None = None,
    *,
    fs: float,
    loop_delay: float = 0.0,
    rms: float = 1.0,
    mean: float = 0.0,
) -> ExcitationDesign:
    """Propose the excitation for identifying a compensated system (module docstring).

    Parameters
    ----------
    model : TransferFunction, optional
        What is known of the dynamics (its delay counts too); in seconds (with ``fs``) or in
        samples. Without it only the delay and the ``ω_c h`` bound set the band.
    fs : float
        Sample rate (Hz).
    loop_delay : float
        Delay the loop adds (samples): e.g. the compensator's look-ahead ``lead``.
    rms, mean : float
        Amplitude and operating point of the input (unit of the signal).

    Returns
    -------
    ExcitationDesign
        ``.cutoff`` (Hz), ``.n_samples``, ``.signal(seed)`` and the reasons.

    Examples
    --------
    >>> ex = excitation_for_tf(fs=800.0, loop_delay=3)
    >>> round(ex.band, 3), round(ex.cutoff, 1)     # 3 × 0.5/3 rad/sample
    (0.5, 63.7)
    """
    fs = check_scalar(fs, "fs", positive=True)
    loop_delay = check_scalar(loop_delay, "loop_delay", nonnegative=True)
    rms = check_scalar(rms, "rms", positive=True)
    mean = check_scalar(mean, "mean")
    reasons = []
    wb = math.nan
    t_slow = 0.0
    delay = loop_delay
    if model is not None:
        if not isinstance(model, TransferFunction):
            raise InputError("model", f"must be a TransferFunction, got {type(model).__name__}")
        m = model.to_samples(fs) if model.time_unit == "s" else model
        delay += m.delay
        wb = _bandwidth(m)
        stable = m.poles[m.poles.real < 0]
        if stable.size:
            t_slow = float(1.0 / np.min(-stable.real))
    bounds = {"ω_c h ≤ 0.5": _WC_H_MAX}
    if delay > 0:
        bounds[f"delay {delay:g} samples (0.5/L)"] = 0.5 / delay
    if math.isfinite(wb):
        bounds[f"dynamics bandwidth {wb:.3g} rad/sample (2 ω_b)"] = 2.0 * wb
    rule = min(bounds, key=bounds.get)
    wc = bounds[rule]
    reasons.append(f"expected crossover {wc:.3g} rad/sample, set by the {rule}")
    band = 3.0 * wc
    if math.isfinite(wb) and 1.5 * wb > band:
        band = 1.5 * wb
        reasons.append("band widened to 1.5 × the dynamics bandwidth")
    if band > _BAND_MAX * math.pi:
        band = _BAND_MAX * math.pi
        reasons.append("band capped at 80 % of the Nyquist frequency")
    settle = 5.0 * t_slow + delay
    n = max(2000, math.ceil(30 * settle), math.ceil(100 * 2 * math.pi / band))
    reasons.append(f"{n} samples: ≥ 30 settling times ({settle:.3g} samples), ≥ 100 periods "
                   "of the band edge, ≥ 2000")
    return ExcitationDesign(fs=fs, cutoff=band * fs / (2 * math.pi), band=band,
                            expected_crossover=wc, dynamics_bandwidth=wb, delay=delay,
                            n_samples=int(n), rms=rms, mean=mean, reasons=tuple(reasons))
