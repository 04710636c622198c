"""``metrics.json`` of a ``hystnarx reproduce`` run, written from a :class:`ReproduceResult`."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from ..control import PIDGains
from ..paper_structure import PAPER_VALIDATION_NRMSE
from .result import ReproduceResult

__all__ = ["METRIC_KEYS", "metrics_of"]

#: Documented keys of ``metrics.json`` (each maps to a number, a list or a nested dict).
METRIC_KEYS = {
    "config": "the run's configuration (preset, seed, durations, amplitudes)",
    "narx_validation_nrmse": "free-run nRMSE (eq. 8) on the validation record, per model",
    "narx_models": "terms and coefficients of each identified model",
    "selected_model": "the model the inverse is derived from (best validation nRMSE)",
    "paper_structure": "eq. 13's structure fitted here: per term the paper's coefficient, "
    "ours by least squares and refined on the free-run error; validation nRMSE of each",
    "stability_interval": "eq. 15 intervals of the free variable sign(Δy), per regime",
    "lemma7": "verdict of the sufficient condition and the simulated loop area",
    "compensation_rmse": "open-loop tracking RMSE of inverse + plant, per sign mode (V)",
    "compensation_rmse_paper_structure": "the same with the better paper-clusters model",
    "tf": "numerator/denominator of the compensated system's transfer function (samples)",
    "tf_validation_nrmse": "nRMSE of that transfer function on a validation record",
    "gains": "PID gains per tuning (sample-time units: Ki per sample, Kd in samples)",
    "tuning_info": "crossover and achieved margins of the margin-based design",
    "table2": "per tuning × compensation: rise, settling (s) and steady-state error (%) "
    "at the 2 V step and averaged over all steps; overshoot (% of the step, max and mean), "
    "ripple after settling (V, max) and control effort (V/s, mean)",
    "tracking_rmse": "closed-loop RMSE (V) on the two Fig. 10 references",
    "tracking_rmse_reachable": "the same, leaving out reference values inside output_gap",
    "output_gap": "the band of outputs (V) with no stable equilibrium of the reconstruction",
    "design": "hystnarx.design_loop on the circuit (series, no-overshoot goal): summary, "
    "per-step overshoot / ripple / SSE, whether overshoot ≤ 5 % and no limit cycle outside "
    "output_gap were met (or its error, with nothing met, when design_loop failed)",
}


def _finite_or_none(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _gains(g: PIDGains) -> dict[str, float]:
    return {"kp": float(g.kp), "ki": float(g.ki), "kd": float(g.kd), "tf": float(g.tf)}


def _paper_structure(res: ReproduceResult) -> dict[str, Any]:
    fit = res.identification.paper_fit
    return {
        "coefficients": [{k: (v if k == "term" else _finite_or_none(v)) for k, v in row.items()}
                         for row in fit.coefficients()],
        "validation_nrmse": {"paper": PAPER_VALIDATION_NRMSE,
                             "least_squares": _finite_or_none(fit.nrmse_least_squares),
                             "refined": _finite_or_none(fit.nrmse_refined)},
    }


def metrics_of(res: ReproduceResult) -> dict[str, Any]:
    """The JSON-ready numbers of a :func:`~hystnarx.experiments.run` result
    (keys: :data:`METRIC_KEYS`; unbounded or undefined values are ``None``)."""
    ident, bnd, comp = res.identification, res.bounding, res.compensation
    ctf, t2, trk = res.compensated_tf, res.table2, res.tracking
    lemma = bnd.lemma7
    info = t2.tuning
    intervals = None if bnd.intervals is None else {
        k: [list(iv) for iv in v] for k, v in bnd.intervals.items()}
    return {
        "config": {k: (list(v) if isinstance(v, tuple) else v)
                   for k, v in dataclasses.asdict(res.config).items()},
        "narx_validation_nrmse": {c.name: _finite_or_none(c.nrmse) for c in ident.candidates},
        "narx_models": {
            c.name: {str(t): float(v) for t, v in zip(c.model.terms, c.model.coefficients)}
            for c in ident.candidates
        },
        "selected_model": ident.selected.name,
        "paper_structure": _paper_structure(res),
        "stability_interval": intervals,
        "lemma7": None if lemma is None else {
            "verdict": bool(lemma.verdict),
            "loop_area": _finite_or_none(lemma.loop_area),
            "reasons": list(lemma.reasons),
        },
        "compensation_rmse": {r.mode: r.rmse for r in comp.runs},
        "compensation_rmse_paper_structure": dict(comp.paper_structure_rmse),
        "tf": {
            "num": [float(v) for v in ctf.tf.num],
            "den": [float(v) for v in ctf.tf.den],
            "time_unit": "samples",
        },
        "tf_validation_nrmse": ctf.validation_nrmse,
        "gains": {"software": _gains(t2.software), "heuristic": _gains(t2.heuristic)},
        "tuning_info": {
            "crossover_rad_per_sample": float(info.crossover),
            "phase_margin_deg": float(info.phase_margin),
            "gain_margin": _finite_or_none(info.gain_margin),
            "closed_loop_stable": bool(info.closed_loop_stable),
            "controller": info.controller,
        },
        "table2": {r.label: r.metrics.to_dict() for r in t2.rows},
        "tracking_rmse": {r.reference: r.rmse for r in trk.runs},
        "tracking_rmse_reachable": {r.reference: _finite_or_none(r.rmse_reachable)
                                    for r in trk.runs},
        "output_gap": None if trk.output_gap is None else list(trk.output_gap),
        "design": res.design.metrics(),
    }
