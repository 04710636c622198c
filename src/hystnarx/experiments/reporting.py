"""The HTML report and the console summary of ``hystnarx reproduce``.

:func:`build_report` writes from the typed :class:`ReproduceResult`; :func:`summary_table`
from the ``metrics.json`` dictionary (what the command line holds after the run). Both put
the paper's numbers beside ours, among them eq. 13's coefficients beside those of the
paper's structure fitted to the chosen circuit preset.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..paper_structure import PAPER_VALIDATION_NRMSE
from ..report import Report, terminal_table
from .config import PAPER
from .figures import CAPTIONS
from .result import ReproduceResult

__all__ = ["build_report", "summary_table"]


def _fmt3(v: float | None) -> str:
    return "—" if v is None else f"{v:.3g}"


def _identification(rep: Report, res: ReproduceResult, figs: dict[str, Path]) -> None:
    ident = res.identification
    rep.section("Identification and validation (Fig. 6)")
    rep.table(
        [{"model": c.name, "terms": c.model.n_terms, "validation nRMSE (ours)": c.nrmse,
          "paper": PAPER["narx_validation_nrmse"]} for c in ident.candidates],
        caption="Free-run normalised RMSE (eq. 8) on the validation record",
    )
    paper_nr = ident.paper_least_squares.nrmse
    if not np.isfinite(paper_nr) or paper_nr > 2 * PAPER["narx_validation_nrmse"]:
        rep.note(
            "Fitted one step ahead by least squares (the paper's eq. 7), the paper's structure "
            "(first order, unit lags) free-runs poorly on the reconstructed circuit; fitted on "
            "the free-run error instead (hystnarx.refine_free_run) it does much better. Either "
            "way, first order with unit lags cannot follow the reconstructed "
            "circuit: its jumps between branches and the output stage's ringing need lag-2 "
            "terms and sign(x) regressors, which automatic selection finds."
        )
    fit = ident.paper_fit
    rows = [[r["term"], r["paper"], r["least_squares"], r["refined"]]
            for r in fit.coefficients()]
    rows.append(["validation nRMSE (eq. 8)", PAPER_VALIDATION_NRMSE, fit.nrmse_least_squares,
                 fit.nrmse_refined])
    rep.table(
        rows,
        columns=["term", "eq. 13 (paper)", "ours, least squares", "ours, refined"],
        number_format="{:.4g}",
        caption=f"The paper's structure (eq. 13's clusters, unit lags) fitted to preset "
        f"{res.config.preset}: its coefficients beside eq. 13's",
    )
    rep.paragraph(
        f"On preset {res.config.preset} the paper's structure reaches a free-run validation "
        f"nRMSE of {fit.best_nrmse:.3g} (eq. 13 on the paper's circuit: "
        f"{PAPER_VALIDATION_NRMSE}); docs/circuit.md explains on which kind of hysteresis "
        "that structure works.")
    rep.equation(ident.selected.model.equation())
    for key in ("fig6a_validation", "fig6b_loops"):
        rep.figure(figs[key], caption=CAPTIONS[key])


def _bounding(rep: Report, res: ReproduceResult, figs: dict[str, Path]) -> None:
    rep.section("Bounding structure and Lemma 7 (eq. 14–15)")
    iv = res.bounding.intervals
    if iv:
        rep.table(
            [{"regime": k, "stable interval of sign(Δy) (ours)": str([list(i) for i in v]),
              "paper": str(PAPER["stability_interval"][k])} for k, v in iv.items()],
            caption="Stability intervals, paper clusters model",
        )
    lemma = res.bounding.lemma7
    if lemma is not None:
        rep.paragraph(f"Lemma 7 verdict for the selected model: {lemma.verdict}.")
        for reason in lemma.reasons:
            rep.paragraph("– " + reason)
    elif res.bounding.lemma7_error:
        rep.paragraph(f"Lemma 7 could not be checked: {res.bounding.lemma7_error}.")
    rep.figure(figs["bounding_structure"], caption=CAPTIONS["bounding_structure"])


def _compensation(rep: Report, res: ReproduceResult, figs: dict[str, Path]) -> None:
    comp, ctf = res.compensation, res.compensated_tf
    rep.section("Inverse compensation (eq. 16, Fig. 7)")
    rep.equation(comp.law.equation())
    rep.table(
        [{"sign mode": r.mode, "selected model (V)": r.rmse,
          f"{comp.paper_structure_name} (V)": comp.paper_structure_rmse[r.mode]}
         for r in comp.runs],
        caption="Open-loop tracking RMSE of inverse + circuit, 3 ± 1 V sine. The sign modes "
        "differ only where sign(Δx1) enters at the solved lag (the paper's structure); the "
        "selected model has it only at a longer lag",
    )
    for key in ("fig7a_hysteresis", "fig7b_compensated"):
        rep.figure(figs[key], caption=CAPTIONS[key])
    rep.section("Transfer function of the compensated system (eq. 17)")
    rep.equation(f"ours:  {ctf.tf}")
    rep.equation(
        "paper: H(s) = (0.01592 s + 0.05524) / (s² + 0.142 s + 0.05544)  (s in rad/sample)"
    )
    rep.table([{"": "validation nRMSE", "ours": ctf.validation_nrmse,
                "paper": PAPER["tf_validation_nrmse"]}])
    rep.paragraph(f"Form used: {ctf.fit.form}; identified with the loop's delay of "
                  f"{ctf.lead} sample(s) (the compensator's lead) inside.")
    rep.note(
        "Our inverse comes from a model that captures the output stage's dynamics (lags up "
        "to 3), so it cancels them and the compensated system is close to a one-sample "
        "delay; eq. 17's 30 Hz resonance, left over by the paper's first-order model, is "
        "absent, and a second-order fit of a near-delay is poorly determined (larger nRMSE)."
    )


TABLE2_KEYS = ("rise_2v", "rise_mean", "settling_2v", "settling_mean", "sse_2v", "sse_mean")
TABLE2_HEADS = ("rise 2 V (s)", "rise mean (s)", "settling 2 V (s)", "settling mean (s)",
                "SSE 2 V (%)", "SSE mean (%)")


def _table2(rep: Report, res: ReproduceResult, figs: dict[str, Path]) -> None:
    rep.section("PID control and Table 2 (Fig. 8–9)")
    rows, gains = [], []
    for r in res.table2.rows:
        g, pm, m = r.gains, PAPER["table2"][r.label], r.metrics.to_dict()
        gains.append([r.label, g.kp, g.ki, g.kd, pm["kp"], pm["ki"], pm["kd"]])
        rows.append([r.label, *(v for key in TABLE2_KEYS for v in (m[key], pm[key]))])
    rep.table(
        gains,
        columns=["tuning", "Kp", "Ki", "Kd", "Kp", "Ki", "Kd"],
        groups=[("", 1), ("ours (sample time)", 3), ("paper", 3)],
        number_format="{:.3g}",
        caption="PID gains; ours in sample-time units (Ki per sample, Kd in samples)",
    )
    rep.table(
        rows,
        columns=["tuning", *(["ours", "paper"] * len(TABLE2_KEYS))],
        groups=[("", 1), *((h, 2) for h in TABLE2_HEADS)],
        number_format="{:.3g}",
        caption="Table 2 beside the paper: rise and settling time (s), steady-state error (%)",
    )
    rep.table(
        [[r.label, r.metrics.overshoot_max, r.metrics.overshoot_mean, r.metrics.ripple_max,
          r.metrics.effort_mean] for r in res.table2.rows],
        columns=["tuning", "overshoot max (%)", "overshoot mean (%)", "ripple max (V)",
                 "effort mean (V/s)"],
        number_format="{:.3g}",
        caption="Table 2, loop quality: overshoot in % of each step, output ripple "
        "(peak-to-peak over the last 20 % of the hold) and control effort (total variation "
        "of u per second), over the same steps",
    )
    rep.note(
        "Without compensation the PI limit-cycles on the circuit's branch jumps: its "
        "'rise time' is short only because the output oscillates through the levels; the "
        "settling time (the whole hold when it never settles) and the steady-state error "
        "are the meaningful figures for that row. Steps that end inside the band with no "
        "stable equilibrium (±1 V, 0.5 V) are included on purpose: the paper's reference "
        "also 'operates in a transition band of the hysteresis loop'."
    )
    for key in ("fig8a_heuristic_compensated", "fig8b_heuristic_uncompensated",
                "fig9_software_compensated"):
        rep.figure(figs[key], caption=CAPTIONS[key])


def _tracking(rep: Report, res: ReproduceResult, figs: dict[str, Path]) -> None:
    rep.section("Tracking (Fig. 10)")
    rep.table([{"reference": r.reference, "RMSE ours (V)": r.rmse,
                "RMSE ours, reachable part (V)": r.rmse_reachable,
                "paper": PAPER["tracking_rmse"][r.reference]} for r in res.tracking.runs])
    if res.tracking.output_gap:
        a, b = res.tracking.output_gap
        rep.note(
            f"The reconstructed circuit has no stable equilibrium with an output between "
            f"{a:.2f} V and {b:.2f} V (its S-shaped DC curve jumps across the band). The "
            "compensated loop still holds such outputs by switching the circuit between its "
            "branches every few samples, which the output stage filters; the second RMSE "
            "column leaves those samples out."
        )
    for key in ("fig10a_tracking_sine", "fig10c_tracking_multi"):
        rep.figure(figs[key], caption=CAPTIONS[key])


def _design(rep: Report, res: ReproduceResult, figs: dict[str, Path]) -> None:
    stage = res.design
    d = stage.design
    rep.section("The loop by design_loop (no-overshoot goal)")
    if d is None:
        rep.paragraph(f"Seed {res.config.seed}: {stage.statement()}.")
        return
    summ = d.summary()
    rep.paragraph(
        f"hystnarx.design_loop on the circuit behind the DAQ, seed {res.config.seed}, no other "
        f"setting: structure {d.structure}, lead {d.lead} sample(s), {d.tuning.rule}. "
        f"Tracking RMSE on mid + 0.35·span·sin(4πt): "
        f"{_fmt3(summ['tracking_rmse_compensated'])} V with the inverse, "
        f"{_fmt3(summ['tracking_rmse_uncompensated'])} V without.")
    rep.paragraph(f"Model for compensation: {d.model_source}.")
    if d.warnings:
        rep.paragraph("The design's warnings: " + "; ".join(d.warnings) + ".")
    rep.paragraph(f"Seed {res.config.seed}: {stage.statement()}.")
    rep.table(
        [[s.level, "yes" if s.in_gap else "no", s.overshoot_pct, s.ripple_pct, s.sse_pct,
          "met" if s.overshoot_met else "missed",
          "met" if s.limit_cycle_free else ("in the band" if s.in_gap else "missed")]
         for s in stage.steps],
        columns=["level (V)", "in band", "overshoot (%)", "ripple (%)", "SSE (%)",
                 "overshoot ≤ 5 %", "no limit cycle"],
        number_format="{:.3g}",
        caption="Verification steps of design_loop (ripple and SSE in % of the step)",
    )
    for key in ("design_steps", "design_sine"):
        if key in figs:
            rep.figure(figs[key], caption=f"The loop designed by design_loop ({key[7:]}).")


def build_report(res: ReproduceResult, figs: dict[str, Path]) -> Report:
    """The HTML report of a run, section by section (figures from :func:`write_figures`)."""
    cfg = res.config
    rep = Report(
        "hystnarx reproduce — Pereira et al. (2019) on the simulated circuit",
        subtitle=f"preset {cfg.preset}, seed {cfg.seed}, fs {cfg.fs:g} Hz",
    )
    rep.section("What was run")
    rep.paragraph(
        "Every step of the paper on the built-in reconstruction of its circuit (the schematic is "
        "not published; see docs/circuit.md). The paper's numbers come from its hardware; ours "
        "from the simulation. Absolute values are expected to differ; the claims to check are the "
        "relations: the model shows hysteresis, the inverse linearises the plant, compensation "
        "beats no compensation."
    )
    for section in (_identification, _bounding, _compensation, _table2, _tracking, _design):
        section(rep, res, figs)
    return rep


def _paper_structure_lines(metrics: dict[str, Any]) -> list[str]:
    ps = metrics.get("paper_structure")
    if not ps:
        return []
    rows = [{"term": r["term"], "eq. 13": r["paper"], "ours, LS": r["least_squares"],
             "ours, refined": r["refined"]} for r in ps["coefficients"]]
    nr = ps["validation_nrmse"]
    rows.append({"term": "validation nRMSE", "eq. 13": nr["paper"],
                 "ours, LS": nr["least_squares"], "ours, refined": nr["refined"]})
    preset = metrics.get("config", {}).get("preset", "?")
    return [terminal_table(rows, title=f"The paper's structure on preset {preset} "
                                       "(eq. 13's coefficients beside ours)")]


def summary_table(metrics: dict[str, Any]) -> str:
    """Table 2, eq. 13's coefficients beside the paper structure's, and the headline numbers,
    as terminal text (from the ``metrics.json`` dictionary)."""
    rows = []
    for label, v in metrics["table2"].items():
        pm = PAPER["table2"][label]
        rows.append(
            {
                "tuning": label,
                "rise 2V (s)": v["rise_2v"],
                "paper": pm["rise_2v"],
                "settle 2V (s)": v["settling_2v"],
                "paper ": pm["settling_2v"],
                "SSE 2V (%)": v["sse_2v"],
                "paper  ": pm["sse_2v"],
                "overshoot (%)": v["overshoot_max"],
                "ripple (V)": v["ripple_max"],
                "effort (V/s)": v["effort_mean"],
            }
        )
    head = terminal_table(rows, title="Table 2 (ours beside the paper)")
    sel = metrics["selected_model"]
    lines = [
        head,
        *_paper_structure_lines(metrics),
        f"NARX validation nRMSE ({sel}): {metrics['narx_validation_nrmse'][sel]} "
        f"(paper {PAPER['narx_validation_nrmse']})",
        f"TF validation nRMSE: {metrics['tf_validation_nrmse']:.4g} (paper "
        f"{PAPER['tf_validation_nrmse']})",
        "tracking RMSE (V): "
        + ", ".join(
            f"{k} {v:.3g} (paper {PAPER['tracking_rmse'][k]})"
            for k, v in metrics["tracking_rmse"].items()
        ),
    ]
    design = metrics.get("design")
    if design:
        lines.append(f"design_loop, seed {metrics['config']['seed']}: {design['statement']}")
    return "\n".join(lines)
