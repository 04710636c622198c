"""Parameter drift of the zoo plants: a ramp and a step of the hysteresis width and the gain.

Real hysteretic devices drift (piezo stacks with temperature, MR dampers as the fluid
heats). A :class:`Drift` describes a schedule of two multiplicative factors applied inside
the compiled step of the plants that accept one
(:class:`~hystnarx.plants.prandtl_ishlinskii.PrandtlIshlinskii`,
:class:`~hystnarx.plants.boucwen_actuator.BoucWenActuator`,
:class:`~hystnarx.plants.backlash.Backlash`):

* ``width`` scales the hysteresis width (the play thresholds, the Bouc–Wen amplitude, the
  backlash width; each plant's docstring says which parameter);
* ``gain`` scales the gain of the plant's linear lag.

At sample ``k`` (time ``t_k = k / fs`` in s, counted from the last reset) the factors are

.. math::

    \\rho(t) = \\min\\!\\left(1, \\max\\!\\left(0, \\frac{t - t_r}{T_r}\\right)\\right), \\qquad
    s_w(t_k) = \\bigl(1 + \\rho(t_k)(w_\\mathrm{end} - 1)\\bigr)\\,
               \\sigma_w^{[t_k \\ge t_s]}, \\qquad
    s_g(t_k) = \\bigl(1 + \\rho(t_k)(g_\\mathrm{end} - 1)\\bigr)\\,
               \\sigma_g^{[t_k \\ge t_s]},

with ramp start ``t_r``, ramp duration ``T_r``, end scales ``w_end`` and ``g_end``, step time
``t_s`` and step factors ``σ_w``, ``σ_g``. The factors are held over the sample period like
the input (they are read at ``t_k`` for the interval ``[t_k, t_{k+1})``). The plants keep
the sample counter ``k`` in their compiled state, so online ``step`` and batch ``simulate``
agree bit for bit with drift too.

Example: a +20 % ramp of the width and −20 % of the gain over 60 s from t = 10 s, then a
10 % step of the width at t = 90 s::

    Drift(ramp_start_s=10, ramp_duration_s=60, width_scale_end=1.2, gain_scale_end=0.8,
          step_time_s=90, step_width_scale=1.1)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .._validation import check_scalar
from ..errors import InputError

__all__ = ["DRIFT_PARAMS", "Drift", "drift_scales"]

DRIFT_PARAMS = 8  # length of the block a Drift occupies in a parameter vector
# block layout: ramp start, ramp duration, width end, gain end, step time, step width,
# step gain, sample period
_D_T0, _D_TR, _D_WEND, _D_GEND, _D_TS, _D_SW, _D_SG, _D_TSAMP = range(DRIFT_PARAMS)


@dataclass(frozen=True)
class Drift:
    """A schedule of the hysteresis-width and lag-gain factors (see module docstring).

    Parameters
    ----------
    ramp_start_s : float
        Start of the ramp in s (≥ 0).
    ramp_duration_s : float
        Duration of the ramp in s (> 0); default 60 s.
    width_scale_end : float
        Width factor at the end of the ramp (> 0; 1.2 is +20 %).
    gain_scale_end : float
        Gain factor at the end of the ramp (> 0).
    step_time_s : float
        Time of the step change in s (≥ 0); ``math.inf`` (default) for none.
    step_width_scale, step_gain_scale : float
        Factors the step multiplies the width and the gain by (> 0).
    """

    ramp_start_s: float = 0.0
    ramp_duration_s: float = 60.0
    width_scale_end: float = 1.0
    gain_scale_end: float = 1.0
    step_time_s: float = math.inf
    step_width_scale: float = 1.0
    step_gain_scale: float = 1.0

    def __post_init__(self) -> None:
        check_scalar(self.ramp_start_s, "ramp_start_s", nonnegative=True)
        check_scalar(self.ramp_duration_s, "ramp_duration_s", positive=True)
        for name in ("width_scale_end", "gain_scale_end", "step_width_scale",
                     "step_gain_scale"):
            check_scalar(getattr(self, name), name, positive=True)
        t = self.step_time_s
        if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)):
            raise InputError("step_time_s", f"must be a number, got {type(t).__name__}")
        if not (t >= 0.0):  # also rejects NaN; +inf means no step
            raise InputError("step_time_s", f"must be ≥ 0 (or inf for none), got {t}")

    @classmethod
    def none(cls) -> Drift:
        """No drift: both factors stay 1."""
        return cls()

    @property
    def is_constant(self) -> bool:
        """True when the schedule never changes a parameter."""
        return (self.width_scale_end == 1.0 and self.gain_scale_end == 1.0
                and (math.isinf(self.step_time_s)
                     or (self.step_width_scale == 1.0 and self.step_gain_scale == 1.0)))

    def to_params(self, fs: float) -> np.ndarray:
        """The block read by :func:`drift_scales` (length :data:`DRIFT_PARAMS`)."""
        ts = 1e300 if math.isinf(self.step_time_s) else float(self.step_time_s)
        return np.array([self.ramp_start_s, self.ramp_duration_s, self.width_scale_end,
                         self.gain_scale_end, ts, self.step_width_scale, self.step_gain_scale,
                         1.0 / fs], dtype=np.float64)

    def scales(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Width and gain factors at times ``t`` (s), vectorised (for plots and tests)."""
        t = np.asarray(t, dtype=np.float64)
        rho = np.clip((t - self.ramp_start_s) / self.ramp_duration_s, 0.0, 1.0)
        after = t >= self.step_time_s
        w = (1.0 + rho * (self.width_scale_end - 1.0)) * np.where(after, self.step_width_scale, 1)
        g = (1.0 + rho * (self.gain_scale_end - 1.0)) * np.where(after, self.step_gain_scale, 1)
        return w, g


def check_drift(drift: Drift | None) -> Drift:
    """Validate a plant's ``drift`` argument (None means no drift)."""
    if drift is None:
        return Drift()
    if not isinstance(drift, Drift):
        raise InputError("drift", f"must be a Drift or None, got {type(drift).__name__}")
    return drift


@njit(cache=True)
def drift_scales(p, off, k):  # pragma: no cover - compiled
    """Width and gain factors at sample ``k`` from the block ``p[off:off + DRIFT_PARAMS]``."""
    t = k * p[off + _D_TSAMP]
    rho = (t - p[off + _D_T0]) / p[off + _D_TR]
    if rho < 0.0:
        rho = 0.0
    elif rho > 1.0:
        rho = 1.0
    w = 1.0 + rho * (p[off + _D_WEND] - 1.0)
    g = 1.0 + rho * (p[off + _D_GEND] - 1.0)
    if t >= p[off + _D_TS]:
        w *= p[off + _D_SW]
        g *= p[off + _D_SG]
    return w, g
