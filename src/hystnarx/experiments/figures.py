"""The figures of the ``hystnarx reproduce`` report (Fig. 6–10 and the design stage)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .. import plotting
from .result import ReproduceResult

__all__ = ["CAPTIONS", "write_figures"]

CAPTIONS = {
    "fig6a_validation": "Free-run simulation of the selected model on the validation record "
    "(first 4 s) against the circuit; the better paper-clusters model is drawn when its nRMSE < 1.",
    "fig6b_loops": "Input–output loops of the circuit and of the model's free run.",
    "bounding_structure": "Stable loading and unloading equilibria of the selected model "
    "(bounding structure H, Def. 6) with the circuit's validation loops.",
    "fig7a_hysteresis": "The circuit driven directly by a 1 Hz triangle: the hysteresis to "
    "compensate.",
    "fig7b_compensated": "Inverse + circuit driven by a 3 ± 1 V, 1 Hz reference (after a 0.5 s "
    "pre-roll at 3 V), in both sign modes: output against reference (a line of slope 1 is "
    "perfect compensation).",
    "fig8a_heuristic_compensated": "Steps with the heuristic (SIMC) PI and the inverse.",
    "fig8b_heuristic_uncompensated": "The same PI without the inverse: the loop limit-cycles on "
    "the circuit's branch jumps.",
    "fig9_software_compensated": "Steps with the margin-tuned PID (60° phase margin) and the "
    "inverse.",
    "fig10a_tracking_sine": "Tracking 2 + 2 sin(4πt) with the margin-tuned PID and the inverse "
    "(after a 0.5 s pre-roll at the first value).",
    "fig10c_tracking_multi": "Tracking 4 sin(πt) + 1.2 sin(4πt) + 1.5 sin(8πt) + 0.8 sin(6πt).",
}

#: Table 2 row → figure file and title.
STEP_FIGURES = (
    ("heuristic, compensated", "fig8a_heuristic_compensated",
     "Heuristic PID, compensated (Fig. 8a)"),
    ("heuristic, no compensation", "fig8b_heuristic_uncompensated",
     "Heuristic PID, no compensation (Fig. 8b)"),
    ("software, compensated", "fig9_software_compensated",
     "Margin-tuned PID, compensated (Fig. 9)"),
)
TRACKING_FIGURES = (("sine", "fig10a_tracking_sine"), ("multi", "fig10c_tracking_multi"))


def write_figures(res: ReproduceResult, out: Path) -> dict[str, Path]:
    """Draw every figure into ``out`` (PNG and SVG); return name → PNG path."""
    figs: dict[str, Path] = {}

    def save(name: str, fig: Any) -> None:
        figs[name] = plotting.save_figure(fig, out / name)[0]

    fs = res.config.fs
    data = res.acquisition
    sel = res.identification.selected
    paper_m = res.identification.best_paper_structure
    n = min(len(data.y_val), round(4 * fs))
    t = np.arange(n) / fs
    series = {"circuit (measured)": data.y_val[:n], "selected model": sel.y_sim[:n]}
    if paper_m is not sel and np.isfinite(paper_m.nrmse) and paper_m.nrmse < 1.0:
        series["paper clusters"] = paper_m.y_sim[:n]
    save("fig6a_validation", plotting.time_series(
        t, series, xlabel="time (s)", ylabel="output y (V)",
        title="Free-run validation (Fig. 6a)"))
    save("fig6b_loops", plotting.xy_loops(
        {"circuit": (data.u_val[:n], data.y_val[:n]),
         "selected model": (data.u_val[:n], sel.y_sim[:n])},
        xlabel="input u (V)", ylabel="output y (V)", title="Hysteresis loops (Fig. 6b)"))
    bs = res.bounding.structure
    save("bounding_structure", plotting.bounding_structure_overlay(
        bs.x, bs.loading, bs.unloading, {"circuit": (data.u_val[:n], data.y_val[:n])},
        xlabel="input x̄ (V)", ylabel="equilibrium ȳ (V)",
        title="Bounding structure H of the selected model (Def. 6)"))
    comp = res.compensation
    save("fig7a_hysteresis", plotting.xy_loops(
        {"circuit, 1 Hz triangle": (comp.open_u, comp.open_y)},
        xlabel="input u (V)", ylabel="output y (V)",
        title="Hysteresis of the circuit (Fig. 7a)"))
    save("fig7b_compensated", plotting.xy_loops(
        {f"sign mode {r.mode}": (comp.reference, r.y) for r in comp.runs},
        xlabel="reference y_ref (V)", ylabel="output y (V)",
        title="Inverse compensation, open loop (Fig. 7b)"))
    for label, fname, title in STEP_FIGURES:
        lp = res.table2.row(label).loop
        save(fname, plotting.step_responses(lp.t, lp.reference, {"output": lp.y},
                                            xlabel="time (s)", ylabel="output y (V)",
                                            title=title))
    for which, fname in TRACKING_FIGURES:
        lp = res.tracking.run(which).loop
        save(fname, plotting.tracking(lp.t, lp.reference, lp.y, xlabel="time (s)",
                                      ylabel="output y (V)",
                                      title=f"Tracking the Fig. 10 reference '{which}'"))
    if res.design.design is None:  # design_loop failed: its error is in the report
        return figs
    v = res.design.design.verification
    for run_, fname, title in ((v.step_run, "design_steps", "design_loop: verification steps"),
                               (v.sine_run, "design_sine", "design_loop: sine tracking")):
        if run_ is not None:
            save(fname, plotting.step_responses(run_.t, run_.reference, {"output": run_.y},
                                                xlabel="time (s)", ylabel="output y (V)",
                                                title=title))
    return figs
