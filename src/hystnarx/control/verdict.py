"""Verdict on a closed-loop run: settled, limit cycle or not settled (diverged: raised).

A loop that limit-cycles or never settles must not pass for a good one because it ran to
the end. :func:`loop_verdict` reads the signals of a finished run and classifies its end:

* the **judging window** is the last ``window`` fraction of the run (default the last
  quarter), started no earlier than one sample after the last change of the reference
  when that change lies before the window's start would leave fewer than ``min_samples``
  samples (then the window is the samples after the change);
* the **tolerance band** is ``tol = max(band · scale, 3 σ_n, 1e-9 · max(1, max|y|))`` around
  the reference, with ``scale = max(max r − min r, max|r|)`` over the run (the reference
  span, or its level for a constant reference), ``band = 0.02`` (the 2 % of settling time)
  and ``σ_n`` the RMS of the measurement noise;
* ``"settled"``: ``|y_k − r_k| ≤ tol`` over the whole window;
* ``"limit cycle"``: the error leaves the band alternately above and below the reference
  at least ``min_alternations`` (4) times in the window (a sustained oscillation around the
  reference), or the actuator switches between its two limits at least that often
  (bang-bang); for a reference that moves inside the window only the actuator criterion
  applies (a tracking error that follows a moving reference oscillates by nature);
* ``"not settled"``: anything else — a steady offset, a slow drift, a decaying oscillation
  still outside the band at the end;
* ``"diverged"`` is the verdict of a run stopped by
  :class:`~hystnarx.errors.DivergenceError` (the closed loop raises it; this module
  only names it in :data:`VERDICTS`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["VERDICTS", "LoopVerdict", "loop_verdict"]

#: Every verdict a closed-loop run can get.
VERDICTS = ("settled", "limit cycle", "not settled", "diverged")


class LoopVerdict(NamedTuple):
    """How a closed-loop run ended (module docstring for the rules).

    Attributes
    ----------
    verdict : str
        One of :data:`VERDICTS`.
    reason : str
        One sentence with the numbers behind it.
    window_start : int
        First sample of the judging window.
    tolerance : float
        Half-width of the tolerance band (output units).
    max_error : float
        Largest ``|y − r|`` in the window.
    alternations : int
        Sign alternations of the error outside the band in the window.
    limit_switches : int
        Switches of the actuator between its two limits in the window.
    """

    verdict: str
    reason: str
    window_start: int
    tolerance: float
    max_error: float
    alternations: int
    limit_switches: int


def _alternations(states: np.ndarray) -> int:
    """Changes of sign between consecutive non-zero entries of ``states`` (−1, 0, +1)."""
    nz = states[states != 0]
    return int(np.count_nonzero(nz[1:] != nz[:-1])) if nz.size > 1 else 0


def loop_verdict(
    reference: np.ndarray,
    y: np.ndarray,
    u: np.ndarray,
    *,
    u_min: float = -np.inf,
    u_max: float = np.inf,
    noise_rms: float = 0.0,
    window: float = 0.25,
    band: float = 0.02,
    min_samples: int = 8,
    min_alternations: int = 4,
) -> LoopVerdict:
    """Classify the end of a closed-loop run (module docstring).

    Parameters
    ----------
    reference, y, u : ndarray, shape (N,)
        Reference, noise-free plant output and plant input of the run.
    u_min, u_max : float
        Actuator limits of the run.
    noise_rms : float
        RMS of the measurement noise (output units) — widens the band by 3 σ.
    window : float
        Fraction of the run (from its end) judged, in (0, 1].
    band : float
        Relative half-width of the tolerance band.
    min_samples, min_alternations : int
        Smallest judged window; alternations that make a limit cycle.

    Returns
    -------
    LoopVerdict
    """
    r = np.asarray(reference, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    n = r.shape[0]
    start = min(int(n * (1.0 - window)), max(n - min_samples, 0))
    changes = np.flatnonzero(r[1:] != r[:-1]) + 1
    if changes.size and changes[-1] > start and n - changes[-1] >= min_samples:
        start = int(changes[-1])  # a final step inside the window: judge after it
    rw, yw, uw = r[start:], y[start:], u[start:]
    moving = bool(np.any(rw != rw[0]))
    scale = max(float(np.ptp(r)), float(np.abs(r).max()))
    tol = max(band * scale, 3.0 * float(noise_rms), 1e-9 * max(1.0, float(np.abs(y).max())))
    e = yw - rw
    max_err = float(np.abs(e).max())
    alt = 0 if moving else _alternations(np.where(e > tol, 1, np.where(e < -tol, -1, 0)))
    switches = 0
    if np.isfinite(u_min) and np.isfinite(u_max):
        span = u_max - u_min
        at = np.where(uw >= u_max - 1e-9 * span, 1, np.where(uw <= u_min + 1e-9 * span, -1, 0))
        switches = _alternations(at)
    head = f"over samples {start}…{n - 1}"
    if max_err <= tol:
        verdict, why = "settled", f"|y − r| ≤ {max_err:.3g} within the band ±{tol:.3g} {head}"
    elif switches >= min_alternations:
        verdict = "limit cycle"
        why = (f"the actuator switched {switches} times between its limits "
               f"{u_min:g} and {u_max:g} {head} (bang-bang); max |y − r| = {max_err:.3g}")
    elif alt >= min_alternations:
        verdict = "limit cycle"
        why = (f"y crossed the reference band ±{tol:.3g} alternately {alt} times {head} "
               f"(sustained oscillation, max |y − r| = {max_err:.3g})")
    else:
        verdict = "not settled"
        why = f"max |y − r| = {max_err:.3g} exceeds the band ±{tol:.3g} {head}"
    return LoopVerdict(verdict, why, start, tol, max_err, alt, switches)
