"""The loop-design stage of ``hystnarx reproduce``: :func:`design_loop` on the circuit, judged.

On the built-in circuit some outputs have no stable equilibrium (the band between the folds
of its S-shaped DC curve, ``output_gap``): a loop holding such a level must switch the
circuit between its branches, a limit cycle by construction. :class:`DesignStage` states,
per verification step, whether the goals hold: overshoot ≤ 5 % at every step and no limit
cycle (ripple after settling ≤ 1 % of the step) at the steps whose level lies outside the
band. When :func:`design_loop` itself fails (a :class:`~hystnarx.errors.HystnarxError`,
e.g. no transfer function of the compensated system fits), the stage records the error and
states that nothing was met, so that the rest of the report is still written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..errors import HystnarxError
from ..plants.base import Plant
from .procedure import RIPPLE_LIMIT_PCT, design_loop
from .result import LoopDesign

__all__ = ["DesignStage", "StepVerdict", "design_stage"]

MAX_OVERSHOOT_PCT = 5.0


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


@dataclass(frozen=True)
class StepVerdict:
    """One verification step: its level, whether it lies in the band, what was met."""

    level: float
    in_gap: bool
    overshoot_pct: float
    ripple_pct: float
    sse_pct: float
    overshoot_met: bool
    limit_cycle_free: bool


@dataclass(frozen=True)
class DesignStage:
    """``design_loop`` on the circuit with the verdict per step (module docstring).

    ``design`` is ``None`` and ``error`` says why when ``design_loop`` failed.
    """

    design: LoopDesign | None
    output_gap: tuple[float, float] | None
    steps: tuple[StepVerdict, ...]
    error: str | None = None

    @property
    def overshoot_met(self) -> bool:
        return bool(self.steps) and all(s.overshoot_met for s in self.steps)

    @property
    def limit_cycle_free_outside_gap(self) -> bool:
        return bool(self.steps) and all(s.limit_cycle_free for s in self.steps if not s.in_gap)

    def statement(self) -> str:
        """What was met, in one sentence."""
        if self.design is None:
            return (f"design_loop failed ({self.error}): overshoot ≤ {MAX_OVERSHOOT_PCT:g} % "
                    "and no limit cycle outside the band MISSED (nothing to verify)")
        outside = [s for s in self.steps if not s.in_gap]
        return (f"overshoot ≤ {MAX_OVERSHOOT_PCT:g} % {'met' if self.overshoot_met else 'MISSED'}"
                f" (worst {max(s.overshoot_pct for s in self.steps):.3g} %); no limit cycle "
                f"outside the band {'met' if self.limit_cycle_free_outside_gap else 'MISSED'} "
                f"({sum(s.limit_cycle_free for s in outside)}/{len(outside)} steps outside the "
                f"band settle)")

    def metrics(self) -> dict[str, Any]:
        """The JSON-ready verdicts (``metrics.json["design"]``)."""
        if self.design is None:
            return {"error": self.error, "overshoot_met": False,
                    "limit_cycle_free_outside_gap": False, "steps": [],
                    "statement": self.statement()}
        return {
            "summary": self.design.summary(),
            "overshoot_met": self.overshoot_met,
            "limit_cycle_free_outside_gap": self.limit_cycle_free_outside_gap,
            "steps": [{"level": s.level, "in_gap": s.in_gap,
                       "overshoot_pct": _num(s.overshoot_pct),
                       "ripple_pct": _num(s.ripple_pct), "sse_pct": _num(s.sse_pct),
                       "overshoot_met": s.overshoot_met,
                       "limit_cycle_free": s.limit_cycle_free} for s in self.steps],
            "gains": self.design.gains.to_dict(),
            "tuning_rule": self.design.tuning.rule,
            "tuning_target_met": self.design.tuning.target_met,
            "model_source": self.design.model_source,
            "warnings": list(self.design.warnings),
            # (τ_c in samples, reference rate per sample, worst overshoot %, acceleration
            # limit per sample²) per trial
            "tuning_trials": [[_num(v) for v in t] for t in self.design.tuning.trials],
            "tf_nrmse": _num(self.design.tf_nrmse),
            "lead": self.design.lead,
            "no_hold_band": (None if self.design.verification.no_hold_band is None
                             else list(self.design.verification.no_hold_band)),
            "statement": self.statement(),
        }


def design_stage(plant: Plant, *, u_min: float, u_max: float, fs: float, seed: int,
                 output_gap: tuple[float, float] | None,
                 identification_s: float = 20.0, wide_band: bool = True) -> DesignStage:
    """Run :func:`design_loop` (defaults: series structure, no-overshoot goal) and judge it."""
    gap = None if output_gap is None else (float(output_gap[0]), float(output_gap[1]))
    try:
        d = design_loop(plant, u_min=u_min, u_max=u_max, fs=fs, seed=seed,
                        identification_s=identification_s, wide_band=wide_band)
    except HystnarxError as exc:
        return DesignStage(None, gap, (), error=str(exc))
    verdicts = []
    for q in d.verification.steps:
        in_gap = output_gap is not None and output_gap[0] <= q.level <= output_gap[1]
        verdicts.append(StepVerdict(
            level=q.level, in_gap=bool(in_gap), overshoot_pct=q.overshoot_pct,
            ripple_pct=q.ripple_pct, sse_pct=q.sse_pct,
            overshoot_met=bool(q.overshoot_pct <= MAX_OVERSHOOT_PCT),
            limit_cycle_free=bool(q.ripple_pct <= RIPPLE_LIMIT_PCT)))
    return DesignStage(d, gap, tuple(verdicts))
