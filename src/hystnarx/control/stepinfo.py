"""Step-response characteristics (like MATLAB ``stepinfo``) and tracking errors.

The paper's Table 2 reports rise time, settling time and steady-state error of 2 V steps,
and Fig. 10 a tracking RMSE. The definitions follow MATLAB's ``stepinfo`` (MathWorks documentation),
measured *relative to the initial value*, so that a step from 1 V to 3 V has the same rise
and settling times as one from 0 V to 2 V (python-control 0.10 scales by ``y_final`` alone
and gets this wrong):

* rise time: from the first crossing of ``y_init + 0.1 Δ`` to the first crossing of
  ``y_init + 0.9 Δ``, ``Δ = y_final − y_init``;
* settling time (MATLAB's current definition): first time after which
  ``|y − y_final| ≤ 2 % · |Δ|`` for good;
* settling time (MATLAB's older, "peak error" definition, up to R2021a): first time after
  which ``|y − y_final| ≤ 2 % · max_t |y(t) − y_final|``;
* overshoot / undershoot in % of ``|Δ|``, beyond ``y_final`` / before ``y_init``.

Crossing instants are linearly interpolated between samples.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import as_signal, check_same_length, check_scalar
from ..errors import InputError


@dataclass(frozen=True)
class StepInfo:
    """Step-response characteristics returned by :func:`step_info`.

    Times are in the unit of ``t`` and measured from ``t_step``; a figure that is never
    reached in the record (e.g. the 90 % level) is ``nan``.

    Attributes
    ----------
    rise_time : float
        10 → 90 % rise time (``rise_limits``).
    settling_time : float
        MATLAB's current definition (band ``threshold · |y_final − y_init|``).
    settling_time_peak_error : float
        Older definition (band ``threshold · max |y − y_final|``).
    overshoot : float
        Percentage overshoot beyond ``y_final`` relative to ``|Δ|``.
    undershoot : float
        Percentage excursion on the wrong side of ``y_init`` relative to ``|Δ|``.
    peak : float
        Output value at the largest deviation from ``y_init``.
    peak_time : float
        When it occurs.
    settling_min, settling_max : float
        Extremes of ``y`` after the response has risen (from the 90 % crossing on).
    steady_state_error : float
        ``100 · |reference − y_final| / |reference|`` in %, ``nan`` without a reference.
    y_initial, y_final : float
        Values used for the normalisation.
    """

    rise_time: float
    settling_time: float
    settling_time_peak_error: float
    overshoot: float
    undershoot: float
    peak: float
    peak_time: float
    settling_min: float
    settling_max: float
    steady_state_error: float
    y_initial: float
    y_final: float

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (JSON-ready)."""
        return asdict(self)


def _first_crossing(t: np.ndarray, x: np.ndarray, level: float, start: int = 0) -> float:
    """First time ``x`` (normalised, rising) reaches ``level``, interpolated; nan if never."""
    idx = np.flatnonzero(x[start:] >= level)
    if idx.size == 0:
        return math.nan
    i = int(idx[0]) + start
    if i == 0 or x[i - 1] >= level:
        return float(t[i])
    frac = (level - x[i - 1]) / (x[i] - x[i - 1])
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def _settle(t: np.ndarray, err: np.ndarray, band: float) -> float:
    """First time after which ``err ≤ band`` for good (interpolated at the last exit)."""
    outside = np.flatnonzero(err > band)
    if outside.size == 0:
        return float(t[0])
    i = int(outside[-1])
    if i == err.size - 1:
        return math.nan
    frac = (err[i] - band) / (err[i] - err[i + 1])
    return float(t[i] + frac * (t[i + 1] - t[i]))


def step_info(
    t: ArrayLike,
    y: ArrayLike,
    *,
    y_initial: float | None = None,
    y_final: float | None = None,
    reference: float | None = None,
    t_step: float | None = None,
    settling_threshold: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
) -> StepInfo:
    """Characteristics of a recorded step response.

    Parameters
    ----------
    t : array_like
        Increasing sample times (any unit: s or samples).
    y : array_like
        Output samples, same length as ``t``; the step is applied at ``t_step``.
    y_initial : float, optional
        Output before the step. Default: ``y`` at ``t_step`` (first sample). Note that
        MATLAB's data syntax ``stepinfo(y, t)`` assumes 0 here; pass ``y_initial=0`` for that.
    y_final : float, optional
        Steady-state value. Default: the last sample (as MATLAB).
    reference : float, optional
        Set point, for the steady-state error in % (Table 2).
    t_step : float, optional
        Time of the step (default ``t[0]``); only samples from ``t_step`` on are analysed.
    settling_threshold : float
        Band of the settling time as a fraction (default 2 %).
    rise_limits : (float, float)
        Fractions of ``Δ`` between which the rise time is measured (default 10 → 90 %).

    Returns
    -------
    StepInfo

    Raises
    ------
    InputError
        Lengths differ, ``t`` not increasing, or ``y_final == y_initial`` (no step).
    """
    t = as_signal(t, "t", min_length=2)
    y = as_signal(y, "y", min_length=2)
    check_same_length(t=t, y=y)
    if np.any(np.diff(t) <= 0):
        raise InputError("t", "must be strictly increasing")
    thr = check_scalar(settling_threshold, "settling_threshold", positive=True, high=1.0)
    try:
        lo, hi = (float(v) for v in rise_limits)
    except (TypeError, ValueError):
        raise InputError("rise_limits", f"must be two fractions, got {rise_limits!r}") from None
    if not 0.0 <= lo < hi <= 1.0:
        raise InputError("rise_limits", f"needs 0 ≤ low < high ≤ 1, got {(lo, hi)}")
    ts = float(t[0]) if t_step is None else check_scalar(t_step, "t_step")
    keep = t >= ts
    if keep.sum() < 2:
        raise InputError("t_step", "leaves fewer than two samples to analyse")
    t, y = t[keep] - ts, y[keep]
    y0 = float(y[0]) if y_initial is None else check_scalar(y_initial, "y_initial")
    yf = float(y[-1]) if y_final is None else check_scalar(y_final, "y_final")
    delta = yf - y0
    if delta == 0.0:
        raise InputError("y_final", "equals y_initial; there is no step to characterise")
    x = (y - y0) / delta  # normalised: 0 → 1 whatever the sign of the step

    t_lo = _first_crossing(t, x, lo)
    i_lo = 0 if math.isnan(t_lo) else int(np.searchsorted(t, t_lo))
    t_hi = _first_crossing(t, x, hi, start=max(i_lo - 1, 0))
    rise = t_hi - t_lo

    err = np.abs(y - yf)
    settle = _settle(t, err, thr * abs(delta))
    peak_err = float(err.max())
    settle_peak = _settle(t, err, thr * peak_err) if peak_err > 0 else float(t[0])

    overshoot = 100.0 * max(0.0, float(x.max()) - 1.0)
    undershoot = 100.0 * max(0.0, -float(x.min()))
    i_pk = int(np.argmax(np.abs(y - y0)))
    if math.isnan(t_hi):
        s_min = s_max = math.nan
    else:
        after = y[t >= t_hi - 1e-12 * max(1.0, abs(t_hi))]
        s_min, s_max = float(after.min()), float(after.max())
    if reference is None:
        sse = math.nan
    else:
        ref = check_scalar(reference, "reference")
        if ref == 0.0:
            raise InputError("reference", "is 0; the relative steady-state error is undefined")
        sse = 100.0 * abs(ref - yf) / abs(ref)
    return StepInfo(
        rise_time=rise, settling_time=settle, settling_time_peak_error=settle_peak,
        overshoot=overshoot, undershoot=undershoot, peak=float(y[i_pk]),
        peak_time=float(t[i_pk]), settling_min=s_min, settling_max=s_max,
        steady_state_error=sse, y_initial=y0, y_final=yf,
    )


@dataclass(frozen=True)
class TrackingError:
    """Tracking figures returned by :func:`tracking_error`.

    Attributes
    ----------
    rmse : float
        ``sqrt(mean((r − y)²))`` in the unit of the signals (Fig. 10 reports 0.01 and 0.04).
    nrmse : float
        Paper's eq. 8 with the reference as the target:
        ``sqrt(Σ(r − y)²) / sqrt(Σ(r − r̄)²)``; ``nan`` for a constant reference.
    max_abs : float
        Largest absolute error.
    """

    rmse: float
    nrmse: float
    max_abs: float


def tracking_error(reference: ArrayLike, y: ArrayLike, *, skip: int = 0) -> TrackingError:
    """RMSE and normalized RMSE (eq. 8) between a reference and the controlled output.

    Parameters
    ----------
    reference, y : array_like
        Same length.
    skip : int
        Number of initial samples to ignore (start-up transient).
    """
    r = as_signal(reference, "reference")
    y = as_signal(y, "y")
    check_same_length(reference=r, y=y)
    skip = int(check_scalar(skip, "skip", integer=True, nonnegative=True))
    if skip >= r.size:
        raise InputError("skip", f"must be smaller than the record length {r.size}")
    r, y = r[skip:], y[skip:]
    e = r - y
    den = float(np.sqrt(np.sum((r - r.mean()) ** 2)))
    nr = float(np.sqrt(np.sum(e**2)) / den) if den > 0 else math.nan
    return TrackingError(rmse=float(np.sqrt(np.mean(e**2))), nrmse=nr,
                         max_abs=float(np.max(np.abs(e))))
