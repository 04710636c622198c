"""Closed-loop runs of the two loop structures, compiled or through a Python plant.

* **series** (the paper's Fig. 5): ``v_k = PID(r_k, y_k)``, ``u_k = inverse(v_k)``; the PID
  output is the output wanted ``lead`` samples ahead (:mod:`hystnarx.closedloop`).
* **feedforward** (feed-forward + feedback, as used for piezo stages): the reference
  ``lead`` samples ahead drives the inverse directly, the PID corrects what is left on the
  error. ``correction="input"`` (default): ``u_k = inverse(r_{k+lead}) + PID(r_k, y_k)``,
  the PID's limits narrowed to the part of the actuator range the feed-forward leaves,
  ``[u_min − u_ff, u_max − u_ff]``, each sample, so that its anti-windup acts when the sum
  saturates; ``correction="reference"``: ``u_k = inverse(r_{k+lead} + PID(r_k, y_k))``, the
  PID's limits bounding the inverse's reference (shifted by ``−r_{k+lead}`` each sample)
  (:func:`hystnarx.closedloop.closed_loop`).
* without an inverse: ``u_k = PID(r_k, y_k)``.

Compiled plants run in :func:`hystnarx.closedloop.closed_loop` (one numba kernel, cached on
disk); a :class:`~hystnarx.plants.callable.CallablePlant` runs one Python call of its
``step`` per sample here, the controller's blocks still compiled, with the same arithmetic.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._validation import check_choice, check_scalar
from ..closedloop import (
    _FF_REFERENCE,
    _SERIES,
    CORRECTIONS,
    STRUCTURES,
    LoopResult,
    closed_loop,
    loop_mode,
)
from ..control.pid import PID
from ..errors import DivergenceError, InputError
from ..inverse import InverseCompensator
from ..plants.base import Plant
from ..plants.callable import CallablePlant

__all__ = ["prefiltered", "rate_limited", "run_loop"]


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


@njit(cache=True)
def _accel_limited(r, max_step, max_accel):  # pragma: no cover - compiled
    out = np.empty_like(r)
    out[0] = r[0]
    v = 0.0
    for k in range(1, r.shape[0]):
        lag = r[k - 1] - out[k - 1]
        gap = abs(lag)
        # the fastest closing speed from which the prefilter still stops within the gap
        # when it slows by max_accel per sample (speeds n·a cover a·n(n+1)/2)
        w = min(gap, max_accel * (math.sqrt(0.25 + 2.0 * gap / max_accel) - 0.5))
        if lag < 0.0:
            w = -w
        want = min(max(r[k] - r[k - 1] + w, -max_step), max_step)
        v += min(max(want - v, -max_accel), max_accel)
        out[k] = out[k - 1] + v
    return out


def rate_limited(reference: np.ndarray, max_step: float,
                 max_accel: float = math.inf, *, start: float | None = None) -> np.ndarray:
    """The reference through the causal prefilter of a designed loop.

    Its change per sample is limited to ``max_step`` and, when ``max_accel`` is finite, the
    change of that change to ``max_accel`` per sample (an acceleration limit: a step becomes
    an S-shaped move that arrives without overshoot, while a reference whose slope and
    curvature are inside both limits passes unchanged once the prefilter has locked on; a
    rate limit alone passes a slope but stops a ramp at once, which an inverse of a lag turns
    into an input impulse). Output units per sample and per sample².

    ``start`` is the prefilter's output before the first sample, at rest: the plant's
    output when the loop starts (:func:`prefiltered`). Default the reference's first
    value, i.e. already locked on.
    """
    for name, limit in (("max_step", max_step), ("max_accel", max_accel)):
        if not limit > 0.0:
            raise InputError(name, f"must be positive (inf: no limit), got {limit!r}")
    r = np.ascontiguousarray(reference, dtype=np.float64)
    if start is not None:
        start = check_scalar(start, "start")
        limited = math.isfinite(max_step) or math.isfinite(max_accel)
        if r.shape[0] and start != r[0] and limited:
            return rate_limited(np.concatenate(([start], r)), max_step, max_accel)[1:]
    if not math.isfinite(max_accel):
        if not np.isfinite(max_step):
            return r.copy()
        return _rate_limited(r, float(max_step))
    return _accel_limited(r, float(max_step), float(max_accel))


def prefiltered(plant: Plant, reference: np.ndarray, max_step: float,
                max_accel: float = math.inf) -> np.ndarray:
    """The reference a loop on ``plant`` follows: :func:`rate_limited` from the plant's
    initial output, so a loop started at rest on a reference that begins elsewhere moves
    there within the limits instead of in one sample."""
    if not math.isfinite(max_step) and not math.isfinite(max_accel):
        return rate_limited(reference, max_step, max_accel)
    return rate_limited(reference, max_step, max_accel, start=float(plant.reset()))


def _python_loop(plant: CallablePlant, pid, inv, mode, r, r_ahead, u_min, u_max, limit):
    n = r.shape[0]
    y, u, v = np.empty(n), np.empty(n), np.empty(n)
    y[0] = plant.reset()
    c = pid.compiled()  # the same step as the compiled loop, limits set per sample
    v_min, v_max = c.params[5], c.params[6]
    for k in range(n):
        if inv is None:
            v[k] = c.step(c.params, c.state, r[k], y[k])
            uk = v[k]
        elif mode == _SERIES:
            v[k] = c.step(c.params, c.state, r[k], y[k])
            uk = inv.step(v[k], y=y[k])
        elif mode == _FF_REFERENCE:
            c.params[5], c.params[6] = v_min - r_ahead[k], v_max - r_ahead[k]
            v[k] = c.step(c.params, c.state, r[k], y[k])
            uk = inv.step(v[k] + r_ahead[k], y=y[k])
        else:  # _FF_INPUT
            uff = inv.step(r_ahead[k], y=y[k])
            c.params[5], c.params[6] = max(v_min, u_min - uff), min(v_max, u_max - uff)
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
    correction: str = "input",
    max_accel: float = np.inf,
) -> LoopResult:
    """Run the loop of ``structure`` (``"series"`` / ``"feedforward"``) on ``reference``.

    ``correction`` (feed-forward structure only): where the PID's correction enters,
    ``"reference"`` or ``"input"`` (:func:`~hystnarx.closedloop.closed_loop`).

    ``max_step`` limits the reference's change per sample before it reaches the controller
    and ``max_accel`` the change of that change (:func:`rate_limited`, a reference prefilter:
    PID setpoint and feed-forward both follow the limited reference, which starts from the
    plant's initial output, :func:`prefiltered`); the returned ``reference`` is the one
    given.

    The PID starts bumplessly: at the plant's initial output with a series inverse, at 0
    (no correction) in the feed-forward structure, at ``u_rest`` without an inverse. The
    compensator starts at the plant's initial output holding ``u_rest``.

    Raises
    ------
    DivergenceError
        ``|y_k| > limit`` or a non-finite output.
    """
    given = np.ascontiguousarray(reference, dtype=np.float64)
    r = prefiltered(plant, given, max_step, max_accel)
    n = r.shape[0]
    if not isinstance(plant, CallablePlant):
        res = closed_loop(plant, r, pid=pid, compensator=compensator, structure=structure,
                          u_min=u_min, u_max=u_max, u_rest=u_rest, limit=limit,
                          correction=correction)
        return LoopResult(res.t, given, res.y, res.y.copy(), res.u, res.v,
                          compensator is not None)
    # the Python plant: the same arithmetic as closed_loop, one plant.step call per sample
    check_choice(structure, "structure", STRUCTURES)
    check_choice(correction, "correction", CORRECTIONS)
    y0 = plant.reset()
    mode = loop_mode(structure, correction, compensator is not None)
    if compensator is None:
        first, lead = u_rest, 0
    else:
        first, lead = (y0 if mode == _SERIES else 0.0), compensator.lead
        compensator.reset(y0, u0=u_rest)
    r_ahead = np.concatenate([r[lead:], np.full(lead, r[-1])]) if lead else r
    pid.reset(first, r0=float(r[0]), y0=y0)
    y, u, v = _python_loop(plant, pid, compensator, mode, r, r_ahead, u_min, u_max, limit)
    t = np.arange(n) / plant.fs
    return LoopResult(t, given, y, y.copy(), u, v, compensator is not None)
