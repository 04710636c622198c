"""A :class:`~hystnarx.design.result.LoopDesign` as a report section (Markdown + figures)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from .result import LoopDesign

__all__ = ["DesignSection", "report_section"]


@dataclass(frozen=True)
class DesignSection:
    """``markdown`` text and the figure files it refers to (PNG paths, by name)."""

    markdown: str
    figures: dict[str, Path] = field(default_factory=dict)


def _f(v: float | None, spec: str = ".3g") -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else \
        format(v, spec)


def report_section(design: LoopDesign, out_dir: str | os.PathLike | None = None, *,
                   title: str = "Loop design") -> DesignSection:
    """Markdown of every stage of ``design``; with ``out_dir``, its step and sine figures.

    The figures (``design_steps``, ``design_sine``; PNG and SVG) are drawn by
    :mod:`hystnarx.plotting`.
    """
    d, s = design, design.summary()
    t = d.tuning
    lines = [
        f"## {title}",
        "",
        f"Structure **{d.structure}**, {'with' if d.compensated else 'without'} the inverse; "
        f"fs {d.fs:g} Hz, input range [{d.input_range[0]:g}, {d.input_range[1]:g}], "
        f"reachable output [{d.output_range[0]:.4g}, {d.output_range[1]:.4g}].",
        "",
        f"- model for compensation: {d.model_source}",
        "" if d.model is None else f"- model: `{d.model.equation()}`",
        f"- loop delay (compensator lead): {d.lead} sample(s)",
        f"- system the PID sees: `{d.tf!r}` (nRMSE {_f(d.tf_nrmse)})",
        f"- tuning ({t.goal}): {t.rule}; Kp {_f(t.gains.kp, '.4g')}, Ki "
        f"{_f(t.gains.ki, '.4g')} per sample; phase margin {_f(t.phase_margin)}°, "
        f"gain margin {_f(t.gain_margin)}",
        "",
        "| level | rise (s) | settling (s) | overshoot (%) | SSE (%) | ripple | effort (/s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for q in d.verification.steps:
        lines.append(f"| {q.level:.4g} | {_f(q.rise_time)} | {_f(q.settling_time)} | "
                     f"{_f(q.overshoot_pct)} | {_f(q.sse_pct)} | {_f(q.ripple)} | "
                     f"{_f(q.effort)} |")
    lines += [
        "",
        f"Worst overshoot {_f(s['overshoot_pct'])} %, worst SSE {_f(s['sse_pct'])} %, stable "
        f"{s['stable']}; sine tracking RMSE {_f(d.verification.sine_rmse)}"
        + ("" if d.baseline is None else
           f" (without the inverse: {_f(d.baseline.verification.sine_rmse)})") + ".",
    ]
    if d.warnings:
        lines += ["", "Warnings:", *[f"- {w}" for w in d.warnings]]
    figs: dict[str, Path] = {}
    if out_dir is not None:
        from .. import plotting  # matplotlib only when figures are drawn

        out = Path(out_dir)
        v = d.verification
        if v.step_run is not None:
            fig = plotting.step_responses(v.step_run.t, v.step_run.reference,
                                          {"output": v.step_run.y}, xlabel="time (s)",
                                          ylabel="output y", title=f"{title}: steps")
            figs["design_steps"] = plotting.save_figure(fig, out / "design_steps")[0]
        if v.sine_run is not None:
            fig = plotting.tracking(v.sine_run.t, v.sine_run.reference, v.sine_run.y,
                                    xlabel="time (s)", ylabel="output y",
                                    title=f"{title}: sine")
            figs["design_sine"] = plotting.save_figure(fig, out / "design_sine")[0]
        lines += ["", *[f"![{k}]({p.name})" for k, p in figs.items()]]
    return DesignSection("\n".join(x for x in lines if x is not None), figs)
