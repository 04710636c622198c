"""The stages of ``hystnarx reproduce`` in order (:func:`run`) and the written report
(:func:`reproduce`)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from .._fileio import atomic_directory
from .._progress import Progress
from ..design.stage import design_stage
from ..errors import InputError
from ..report import write_metrics_json
from .acquisition import acquire, make_plant
from .bounding import analyse_bounding
from .compensation import compensate, identify_compensated_system
from .config import ReproduceConfig
from .figures import write_figures
from .identification import identify_candidates
from .metrics import metrics_of
from .reporting import build_report
from .result import ReproduceResult
from .table2 import run_table2
from .tracking import run_tracking

__all__ = ["reproduce", "run"]

#: Progress steps of :func:`run` (one per stage) and of :func:`reproduce` (+ writing).
RUN_STEPS = 8


def run(cfg: ReproduceConfig, progress: Progress | None = None) -> ReproduceResult:
    """Run every stage on the circuit; return the typed record of each.

    Raises
    ------
    InputError
        A bad configuration field (named).
    ConvergenceError
        No transfer function of the compensated system could be tuned.
    """
    cfg = cfg.resolved()
    cfg.validate()
    p = progress or Progress(RUN_STEPS, enabled=False)
    with p.step("exciting the circuit (filtered noise, 800 Hz, 16-bit DAQ)"):
        data = acquire(cfg)
    with p.step("identifying NARX models (paper clusters and FROLS)"):
        ident = identify_candidates(data)
    model = ident.selected.model
    with p.step("bounding structure, stability intervals and Lemma 7"):
        bounding = analyse_bounding(data, ident)
    with p.step("deriving the inverse and compensating (both sign modes)"):
        comp = compensate(cfg, data, ident)
    with p.step("identifying the compensated system's transfer function"):
        ctf = identify_compensated_system(cfg, ident)
    with p.step("tuning PIDs and running the steps of Table 2"):
        table2 = run_table2(cfg, model, ctf)
    with p.step("tracking the references of Fig. 10"):
        tracking = run_tracking(cfg, model, table2.software)
    with p.step("designing the loop with design_loop (no-overshoot goal)"):
        design = design_stage(
            make_plant(cfg, 9), u_min=-cfg.u_limit, u_max=cfg.u_limit, fs=cfg.fs,
            seed=cfg.seed, output_gap=tracking.output_gap,
            identification_s=cfg.identification_s, wide_band=cfg.design_wide_band)
    return ReproduceResult(cfg, data, ident, bounding, comp, ctf, table2, tracking, design)


def _slug(name: str) -> str:
    slug = "".join(c if c.isascii() and c.isalnum() else "_" for c in name)
    return "_".join(filter(None, slug.split("_")))[:48]


def reproduce(
    out_dir: str | os.PathLike = "report",
    *,
    config: ReproduceConfig | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the paper's pipeline and write ``report.html``, ``metrics.json``, figures, models.

    The whole report is written into a temporary sibling folder and swapped in at the end:
    never a partial folder, never new figures mixed with an older report.

    Returns
    -------
    dict
        The metrics (:func:`metrics_of` of the run, also written to ``metrics.json``).

    Raises
    ------
    InputError
        ``out_dir`` is a file or its parent folder does not exist; a bad configuration.
    """
    cfg = config or ReproduceConfig()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("out_dir", f"{str(out)!r} exists and is not a folder")
    if not out.parent.is_dir():
        raise InputError("out_dir", f"folder {str(out.parent)!r} does not exist")
    with Progress(RUN_STEPS + 1, enabled=progress) as p:
        res = run(cfg, p)
        with p.step("writing the report, figures and models"), atomic_directory(
                out, name="out_dir", replace_if=("metrics.json", "report.html")) as out:
            metrics = metrics_of(res)
            figs = write_figures(res, out)
            for c in res.identification.candidates:
                c.model.save(out / f"model_{_slug(c.name)}.json")
            write_metrics_json(out / "metrics.json", metrics)
            build_report(res, figs).write(out / "report.html")
    return metrics
