"""Loop quality figures of one step of a closed-loop run, beside rise and settling time.

:func:`step_quality` measures, on the samples ``[start, stop)`` of a run that holds the
reference at one level (issue: "overshoot, control effort and output ripple beside rise,
settling and steady-state error"):

* **overshoot** (%): the largest excursion beyond the new level, in % of the step size
  ``|Δ| = |level − y_initial|`` (MATLAB ``stepinfo``'s definition, :mod:`.stepinfo`);
* **steady-state error** (%): ``|level − mean(y_tail)|`` in % of ``|Δ|``, with ``y_tail``
  the last ``tail`` fraction of the hold (the reference is the level, not the output's
  value at the end, so a loop that never settles shows its error);
* **ripple** (output unit): peak-to-peak of ``y`` over that tail, a limit cycle's amplitude;
* **control effort** (input unit per second): the total variation ``Σ |u_k − u_{k−1}|`` of
  the plant input over the hold divided by its duration, a measure of actuator wear that a
  chattering loop makes large;
* rise time (10–90 %) and settling time (2 % band) from :func:`~.stepinfo.step_info`;
  ``nan`` when the output never reaches the level.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import as_signal, check_scalar
from ..errors import InputError
from .stepinfo import step_info

__all__ = ["StepQuality", "step_quality", "total_variation_rate"]


@dataclass(frozen=True)
class StepQuality:
    """Quality figures of one step (see the module docstring).

    Attributes
    ----------
    level, y_initial : float
        Reference level of the step and the output when it starts (output unit).
    rise_time, settling_time : float
        Seconds from the step (``nan`` if never reached).
    overshoot_pct, sse_pct : float
        Overshoot and steady-state error in % of the step size.
    ripple : float
        Peak-to-peak output over the tail of the hold (output unit).
    ripple_pct : float
        The same in % of the step size.
    effort : float
        Total variation of the plant input per second (input unit / s).
    """

    level: float
    y_initial: float
    rise_time: float
    settling_time: float
    overshoot_pct: float
    sse_pct: float
    ripple: float
    ripple_pct: float
    effort: float

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary (JSON-ready; ``nan`` becomes ``None``)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in asdict(self).items()}


def total_variation_rate(u: ArrayLike, *, fs: float) -> float:
    """``Σ |u_k − u_{k−1}| / duration`` (input unit per second) of a record sampled at ``fs``."""
    u = as_signal(u, "u", min_length=2)
    fs = check_scalar(fs, "fs", positive=True)
    return float(np.sum(np.abs(np.diff(u))) * fs / (u.shape[0] - 1))


def step_quality(
    y: ArrayLike,
    u: ArrayLike,
    *,
    level: float,
    fs: float,
    y_initial: float | None = None,
    tail: float = 0.2,
    settling_threshold: float = 0.02,
) -> StepQuality:
    """Quality figures of one held step of a closed-loop run.

    Parameters
    ----------
    y, u : array_like, shape (N,)
        Output and plant input over the hold (the step applied at sample 0).
    level : float
        The reference level held (output unit).
    fs : float
        Sample rate (Hz); times are in seconds.
    y_initial : float, optional
        The output before the step (default ``y[0]``).
    tail : float
        Fraction of the hold at its end over which the steady-state error and the ripple
        are measured (0 < tail ≤ 0.5).
    settling_threshold : float
        Band of the settling time, a fraction of the step size.

    Returns
    -------
    StepQuality

    Raises
    ------
    InputError
        Records of different lengths or shorter than 10 samples, a step of size 0, bad
        ``tail`` or ``fs``.
    """
    y = as_signal(y, "y", min_length=10)
    u = as_signal(u, "u", min_length=10)
    if u.shape[0] != y.shape[0]:
        raise InputError("u", f"has {u.shape[0]} samples, y has {y.shape[0]}")
    fs = check_scalar(fs, "fs", positive=True)
    level = check_scalar(level, "level")
    tail = check_scalar(tail, "tail", positive=True, high=0.5)
    y0 = float(y[0]) if y_initial is None else check_scalar(y_initial, "y_initial")
    size = abs(level - y0)
    if size == 0.0:
        raise InputError("level", "equals the initial output: no step to characterise")
    n = y.shape[0]
    k_tail = max(2, round(tail * n))
    y_tail = y[n - k_tail:]
    t = np.arange(n) / fs
    rise = settle = math.nan
    overshoot = max(0.0, 100.0 * float(np.max((y - level) * np.sign(level - y0))) / size)
    try:
        info = step_info(t, y, y_initial=y0, y_final=level,
                         settling_threshold=settling_threshold)
        rise, settle = info.rise_time, info.settling_time
    except InputError:
        pass
    ripple = float(np.ptp(y_tail))
    return StepQuality(
        level=float(level),
        y_initial=y0,
        rise_time=float(rise),
        settling_time=float(settle),
        overshoot_pct=overshoot,
        sse_pct=100.0 * abs(level - float(np.mean(y_tail))) / size,
        ripple=ripple,
        ripple_pct=100.0 * ripple / size,
        effort=total_variation_rate(u, fs=fs),
    )
