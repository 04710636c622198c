"""Stage 6 of ``hystnarx reproduce``: PIDs by the margin-based tuner and by a heuristic rule,
steps through the configured levels and Table 2 (Fig. 8–9).

Three loops, as in the paper's Table 2: the margin-tuned PID with the inverse ("software,
compensated"), the heuristic PI with the inverse and the same PI without it. Per loop the
paper's columns — rise time (10–90 %) and settling time (2 %) in s, steady-state error in %
of the reference (:meth:`~hystnarx.closedloop.LoopResult.step_info`, MATLAB ``stepinfo``'s
definitions) — at the 2 V step and averaged over all steps, and the loop-quality columns of
:func:`~hystnarx.control.loopquality.step_quality`: overshoot (% of the step), ripple after
settling (V) and control effort (V/s).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..closedloop import LoopResult, closed_loop
from ..control import PID, PIDGains, simc
from ..control.loopquality import step_quality
from ..control.tf import TransferFunction
from ..control.tuning import TuningInfo
from ..errors import InputError
from ..narx.model import PolynomialNARX
from ..signals import staircase
from .acquisition import make_plant
from .compensation import CompensatedTF, compensator
from .config import ReproduceConfig

__all__ = ["HEURISTIC_TAU_C", "StepMetrics", "Table2Row", "Table2Steps", "heuristic_gains",
           "loop_pid", "run_table2"]

#: Desired closed-loop time constant of the heuristic (SIMC) design, in samples.
HEURISTIC_TAU_C = 10.0

#: The rows of Table 2: label, which gains, with the inverse.
ROWS = (
    ("software, compensated", "software", True),
    ("heuristic, compensated", "heuristic", True),
    ("heuristic, no compensation", "heuristic", False),
)


def heuristic_gains(tf: TransferFunction) -> PIDGains:
    """Skogestad's SIMC PI rule on the FOPDT approximation of the compensated system."""
    return simc(tf, controller="PI", tau_c=HEURISTIC_TAU_C)


def loop_pid(gains: PIDGains, cfg: ReproduceConfig) -> PID:
    """The PID of the loop: ``gains`` in sample time, output limited to ``±u_limit``."""
    return PID.from_gains(gains, dt=1.0, u_min=-cfg.u_limit, u_max=cfg.u_limit)


@dataclass(frozen=True)
class StepMetrics:
    """One row of Table 2 (the keys of ``metrics.json["table2"][label]``).

    ``rise_*``, ``settling_*`` in s (an unreached level counts as the whole hold),
    ``sse_*`` in % of the reference, at the 2 V (first) step and averaged over all steps;
    ``overshoot_max`` / ``overshoot_mean`` in % of the step size, ``ripple_max`` in V
    (peak-to-peak over the last 20 % of the hold), ``effort_mean`` in V/s.
    """

    rise_2v: float
    rise_mean: float
    settling_2v: float
    settling_mean: float
    sse_2v: float
    sse_mean: float
    overshoot_max: float
    overshoot_mean: float
    ripple_max: float
    effort_mean: float

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def step_metrics(res: LoopResult, starts: list[int], hold: int, fs: float) -> StepMetrics:
    """Table 2's figures of the steps of ``res`` starting at ``starts``, ``hold`` samples each."""
    rise, settle, sse = [], [], []
    for s in starts:
        try:
            info = res.step_info(start=s, stop=s + hold)
        except InputError:  # the output did not move at all: no step to characterise
            ref = float(res.reference[s + hold - 1])
            rise.append(np.nan)
            settle.append(np.nan)
            sse.append(100.0 * abs(ref - float(res.y[s + hold - 1])) / abs(ref))
            continue
        rise.append(info.rise_time)
        settle.append(info.settling_time)
        sse.append(info.steady_state_error)
    quality = []
    for s in starts:
        level, before = float(res.reference[s]), float(res.reference[max(s - 1, 0)])
        if level != before:
            quality.append(step_quality(res.y[s:s + hold], res.u[s:s + hold], level=level,
                                        fs=fs, y_initial=before))
    # an unreached level counts as the whole hold time (and is visible in the figures)
    cap = hold / fs
    rise = [cap if not np.isfinite(v) else v for v in rise]
    settle = [cap if not np.isfinite(v) else v for v in settle]
    return StepMetrics(
        rise_2v=float(rise[0]),
        rise_mean=float(np.mean(rise)),
        settling_2v=float(settle[0]),
        settling_mean=float(np.mean(settle)),
        sse_2v=float(sse[0]),
        sse_mean=float(np.mean(sse)),
        overshoot_max=float(max(q.overshoot_pct for q in quality)),
        overshoot_mean=float(np.mean([q.overshoot_pct for q in quality])),
        ripple_max=float(max(q.ripple for q in quality)),
        effort_mean=float(np.mean([q.effort for q in quality])),
    )


@dataclass(frozen=True, eq=False)
class Table2Row:
    """One loop of Table 2: its label, gains, whether it has the inverse, run and figures."""

    label: str
    gains: PIDGains
    compensated: bool
    loop: LoopResult
    metrics: StepMetrics


@dataclass(frozen=True, eq=False)
class Table2Steps:
    """The two designs and the three loops of Table 2.

    Attributes
    ----------
    software, heuristic : PIDGains
        The margin-based design (60°, from :class:`CompensatedTF`) and SIMC PI
        (τc = :data:`HEURISTIC_TAU_C` samples), sample time.
    tuning : TuningInfo
        Crossover and margins of the margin-based design.
    tf_form : str
        The TF form both were tuned on.
    rows : tuple of Table2Row
        In the order of :data:`ROWS`.
    """

    software: PIDGains
    heuristic: PIDGains
    tuning: TuningInfo
    tf_form: str
    rows: tuple[Table2Row, ...]

    def row(self, label: str) -> Table2Row:
        return next(r for r in self.rows if r.label == label)


def step_reference(cfg: ReproduceConfig, y_rest: float) -> tuple[np.ndarray, list[int]]:
    """A 0.25 s hold at ``y_rest``, then the levels of ``cfg.step_levels``; the step starts."""
    pre = cfg.samples(0.25)
    hold = cfg.samples(cfg.step_hold_s)
    r = np.concatenate(
        [np.full(pre, y_rest), staircase(cfg.step_levels, cfg.step_hold_s, fs=cfg.fs)]
    )
    return r, [pre + i * hold for i in range(len(cfg.step_levels))]


def run_table2(cfg: ReproduceConfig, model: PolynomialNARX, ctf: CompensatedTF) -> Table2Steps:
    """Tune both designs on the compensated system's TF and run the three loops."""
    gains = {"software": ctf.fit.gains, "heuristic": heuristic_gains(ctf.tf)}
    r, starts = step_reference(cfg, float(make_plant(cfg, 7).reset()))
    hold = cfg.samples(cfg.step_hold_s)
    rows = []
    for label, which, compensated in ROWS:
        run = closed_loop(
            make_plant(cfg, 7),
            r,
            pid=loop_pid(gains[which], cfg),
            compensator=compensator(model, cfg) if compensated else None,
            u_min=-cfg.u_limit,
            u_max=cfg.u_limit,
        )
        rows.append(Table2Row(label, gains[which], compensated, run,
                              step_metrics(run, starts, hold, cfg.fs)))
    return Table2Steps(gains["software"], gains["heuristic"], ctf.fit.tuning, ctf.fit.form,
                       tuple(rows))
