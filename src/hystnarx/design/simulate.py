"""Closed-loop runs of the two loop structures, compiled or through a Python plant.

* **series** (the paper's Fig. 5): ``v_k = PID(r_k, y_k)``, ``u_k = inverse(v_k)``; the PID
  output is the output wanted ``lead`` samples ahead (:mod:`hystnarx.closedloop`).
* **feedforward** (feed-forward + feedback, as used for piezo stages):
  ``u_k = inverse(r_{k+lead}) + PID(r_k, y_k)``; the inverse linearises the plant along the
  reference, the PID corrects what is left on the error. The PID's output limits are the
  part of the actuator range the feed-forward leaves, ``[u_min − u_ff, u_max − u_ff]``,
  set each sample, so that its anti-windup acts when the sum saturates (otherwise the
  integrator winds up on a saturated feed-forward and the output overshoots after it).
* without an inverse: ``u_k = PID(r_k, y_k)``.

Compiled plants run in one numba kernel with the three blocks bound at compile time (as
:func:`hystnarx.closedloop.closed_loop`); a :class:`~hystnarx.plants.callable.CallablePlant`
runs one Python call of its ``step`` per sample, the controller's blocks still compiled.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from ..closedloop import LoopResult
from ..control.pid import PID
from ..errors import DivergenceError
from ..inverse import InverseCompensator
from ..plants.base import Plant
from ..plants.callable import CallablePlant

__all__ = ["rate_limited", "run_loop"]


@njit(cache=True)
def _no_inverse(params, state, v, y):  # pragma: no cover - compiled
    return 0.0


_KERNELS: dict[tuple[Any, Any, Any, bool], Any] = {}


def _kernel_for(plant_step: Any, pid_step: Any, inv_step: Any, series: bool) -> Any:
    key = (plant_step, pid_step, inv_step, series)
    if key in _KERNELS:
        return _KERNELS[key]

    @njit
    def kernel(pp, pst, y0, cp, cs, ip, ist, r, r_ahead, u_min, u_max, limit,
               y, u, v):  # pragma: no cover - compiled
        n = r.shape[0]
        y[0] = y0
        for k in range(n):
            if series:
                v[k] = pid_step(cp, cs, r[k], y[k])
                uk = inv_step(ip, ist, v[k], y[k])
            else:
                # the PID's limits leave the feed-forward its share of the actuator range,
                # so that its anti-windup acts when the sum saturates
                uff = inv_step(ip, ist, r_ahead[k], y[k])
                cp[5] = u_min - uff
                cp[6] = u_max - uff
                v[k] = pid_step(cp, cs, r[k], y[k])
                uk = uff + v[k]
            if uk > u_max:
                uk = u_max
            elif uk < u_min:
                uk = u_min
            u[k] = uk
            yn = plant_step(pp, pst, uk)
            if k + 1 < n:
                y[k + 1] = yn
                if not (abs(yn) <= limit):
                    return k + 1
        return -1

    _KERNELS[key] = kernel
    return kernel


@njit(cache=True)
def _rate_limited(r, max_step):  # pragma: no cover - compiled
    out = np.empty_like(r)
    out[0] = r[0]
    for k in range(1, r.shape[0]):
        d = r[k] - out[k - 1]
        if d > max_step:
            d = max_step
        elif d < -max_step:
            d = -max_step
        out[k] = out[k - 1] + d
    return out


def rate_limited(reference: np.ndarray, max_step: float) -> np.ndarray:
    """The reference with its change per sample limited to ``max_step`` (causal prefilter)."""
    r = np.ascontiguousarray(reference, dtype=np.float64)
    if not np.isfinite(max_step):
        return r.copy()
    return _rate_limited(r, float(max_step))


def _python_loop(plant: CallablePlant, pid, inv, series, r, r_ahead, u_min, u_max, limit):
    n = r.shape[0]
    y, u, v = np.empty(n), np.empty(n), np.empty(n)
    y[0] = plant.reset()
    c = pid.compiled()  # the same step as the compiled loop, limits set per sample
    for k in range(n):
        if inv is None:
            v[k] = c.step(c.params, c.state, r[k], y[k])
            uk = v[k]
        elif series:
            v[k] = c.step(c.params, c.state, r[k], y[k])
            uk = inv.step(v[k], y=y[k])
        else:
            uff = inv.step(r_ahead[k], y=y[k])
            c.params[5], c.params[6] = u_min - uff, u_max - uff
            v[k] = c.step(c.params, c.state, r[k], y[k])
            uk = uff + v[k]
        uk = min(max(uk, u_min), u_max)
        u[k] = uk
        yn = plant.step(uk)
        if k + 1 < n:
            if not abs(yn) <= limit:
                raise DivergenceError(f"closed loop diverged at sample {k + 1}", sample=k + 1)
            y[k + 1] = yn
    return y, u, v


def run_loop(
    plant: Plant,
    reference: np.ndarray,
    *,
    pid: PID,
    compensator: InverseCompensator | None,
    structure: str,
    u_min: float,
    u_max: float,
    u_rest: float = 0.0,
    limit: float = 1e9,
    max_step: float = np.inf,
) -> LoopResult:
    """Run the loop of ``structure`` (``"series"`` / ``"feedforward"``) on ``reference``.

    ``max_step`` limits the reference's change per sample before it reaches the controller
    (a reference prefilter: PID setpoint and feed-forward both follow the limited
    reference); the returned ``reference`` is the one given.

    The PID starts bumplessly: at the plant's initial output with a series inverse, at 0
    (no correction) in the feed-forward structure, at ``u_rest`` without an inverse. The
    compensator starts at the plant's initial output holding ``u_rest``.

    Raises
    ------
    DivergenceError
        ``|y_k| > limit`` or a non-finite output.
    """
    given = np.ascontiguousarray(reference, dtype=np.float64)
    r = rate_limited(given, max_step)
    n = r.shape[0]
    python = isinstance(plant, CallablePlant)
    y0 = plant.reset() if python else float(plant.compiled().y0)
    series = structure == "series"
    if compensator is None:
        first, lead = u_rest, 0
    else:
        first, lead = (y0 if series else 0.0), compensator.lead
        compensator.reset(y0, u0=min(max(u_rest, compensator.u_min), compensator.u_max))
    r_ahead = np.concatenate([r[lead:], np.full(lead, r[-1])]) if lead else r
    pid.reset(first, r0=float(r[0]), y0=y0)
    if python:
        y, u, v = _python_loop(plant, pid, compensator, series or compensator is None, r,
                               r_ahead, u_min, u_max, limit)
    else:
        cp = plant.compiled()
        cpid = pid.compiled()
        if compensator is None:
            inv_step, ip, ist, series_k = _no_inverse, np.zeros(1), np.zeros(1), False
        else:
            ci = compensator.compiled()
            inv_step, ip, ist, series_k = ci.step, ci.params, ci.state, series
        y, u, v = np.empty(n), np.empty(n), np.empty(n)
        kernel = _kernel_for(cp.step, cpid.step, inv_step, series_k)
        bad = kernel(cp.params, cp.state, float(cp.y0), cpid.params, cpid.state, ip, ist, r,
                     r_ahead, float(u_min), float(u_max), float(limit), y, u, v)
        if bad >= 0:
            raise DivergenceError(f"closed loop diverged at sample {bad}", sample=int(bad))
    t = np.arange(n) / plant.fs
    return LoopResult(t, given, y, y.copy(), u, v, compensator is not None)
