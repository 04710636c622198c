"""The ``hystnarx`` commands identify and simulate: NARX models from data files (eq. 3–8, 13)."""

from __future__ import annotations

import argparse
import math
from typing import Any

from .. import __version__
from ..errors import InputError
from ._base import (
    _UI,
    PROG,
    CLIError,
    _add_rows,
    _add_sampling,
    _check_out,
    _check_plot,
    _command,
    _fmt,
    _load_columns,
    _load_model,
    _model_fs,
    _model_inputs,
    _parse_rows,
    _save_figure,
    _select_rows,
    _split_list,
    _stack,
)

# ------------------------------------------------------------------------------ identify


def _configure_identify(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help="measurement file (.csv/.txt/.tsv/.npz/.mat)")
    p.add_argument("--input", required=True, metavar="COL[,COL...]",
                   help="input column(s) x1, x2, … (names or 0-based indices)")
    p.add_argument("--output", required=True, metavar="COL", help="output column y")
    _add_sampling(p)
    structure = p.add_mutually_exclusive_group()
    structure.add_argument("--clusters", metavar="LIST",
                           help="term clusters (Def. 5), comma-separated, e.g. "
                                "'y,x1,sign(dx1),sign(dy),y*sign(dy),y*sign(dx1)*sign(dy)'")
    structure.add_argument("--terms", metavar="LIST",
                           help="explicit terms, ';'-separated, e.g. 'y[k-1];x1[k-1]'")
    p.add_argument("--degree", type=int, default=2, help="degree of the candidate grid (2)")
    p.add_argument("--y-lags", type=int, default=1, help="output lags 1..N (1)")
    p.add_argument("--x-lags", type=int, default=1, help="input lags 1..N (1)")
    p.add_argument("--signs", default="dx,dy",
                   help="sign signals in the grid: any of dx,dy,x,y (default dx,dy)")
    p.add_argument("--no-constant", action="store_true", help="no constant term in the grid")
    p.add_argument("--selection", choices=("frols", "none"),
                   help="structure selection (default: none with --clusters/--terms, "
                        "frols for the grid)")
    p.add_argument("--criterion", choices=("aic", "bic", "fpe", "none"), default="aic",
                   help="information criterion of FROLS (aic)")
    p.add_argument("--max-terms", type=int, help="largest model FROLS considers")
    p.add_argument("--no-prune", action="store_true",
                   help="plain FROLS, no backward elimination afterwards")
    p.add_argument("--noise-lags", type=int, default=0,
                   help="extended least squares with e[k-1..k-N] noise terms (0: off)")
    p.add_argument("--validate", metavar="DATA2",
                   help="validation file with the same columns: free-run nRMSE (eq. 8)")
    _add_rows(p, "file used for identification")
    p.add_argument("--validation-rows", metavar="START:STOP",
                   help="rows held out for validation (free-run nRMSE, eq. 8): of DATA2 with "
                        "--validate, else of the data file (e.g. --rows :7000 "
                        "--validation-rows 7000:)")
    p.add_argument("--refine", action="store_true",
                   help="re-fit the coefficients on the free-run error of the training rows "
                        "(refine_free_run)")
    p.add_argument("--prune", action="store_true",
                   help="then drop terms by free-run error (prune_free_run; unlike --no-prune, "
                        "which is about FROLS's one-step elimination)")
    p.add_argument("--prune-tol", type=float, metavar="FRAC",
                   help="--prune: allowed relative rise of the free-run RMS error (0.05)")
    p.add_argument("--prune-max-terms", type=int, metavar="N",
                   help="--prune: eliminate at least down to N terms")
    p.add_argument("--search", action="store_true",
                   help="automatic structure search (degrees 1..--degree, lags 1..2, sign "
                        "sets dx, dy, dx+dy, x, none; free-run scoring on the last 30 %%)")
    p.add_argument("--for-inverse", action="store_true",
                   help="with --search: only models whose inverse is stable and well "
                        "conditioned over the input range (identify_for_compensation)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="processes for --search (default: the available cores)")
    p.add_argument("-o", "--out", metavar="MODEL.json", help="write the model here")


def _search_model(x: Any, y: Any, args: argparse.Namespace, ui: _UI) -> tuple[Any, str]:
    """The model of ``--search`` (``--for-inverse``: identify_for_compensation); its table."""

    if args.clusters is not None or args.terms is not None:
        raise InputError("--search", "searches the structure; drop --clusters/--terms")
    if x.shape[1] != 1 and args.for_inverse:
        raise InputError("--for-inverse", "needs a single input")
    degrees = tuple(range(1, max(1, args.degree) + 1))
    if args.for_inverse:
        from ..inverse.identify import identify_for_compensation

        ui.status("searching structures with an invertible model (identify_for_compensation)")
        cm = identify_for_compensation(x[:, 0], y, degrees=degrees, n_workers=args.workers,
                                       progress=not ui.quiet)
        return cm.model, cm.search.table() + "\n\n" + str(cm.report)
    from ..narx.search import structure_search

    ui.status("searching structures (free-run nRMSE on the last 30 % of the record)")
    res = structure_search(x, y, degrees=degrees, validation_fraction=0.3,
                           n_workers=args.workers, progress=not ui.quiet)
    return res.best_model_, res.table()


def _score(model: Any, x: Any, y: Any, what: str, ui: _UI) -> float | None:
    from ..errors import DivergenceError
    from ..narx.metrics import score

    try:
        return score(model, x, y, mode="free-run")["nrmse"]
    except DivergenceError:
        return None  # reported by the caller (identify exits 2)


@_command(
    "identify",
    help="identify a polynomial NARX model from a measurement (eq. 3–7)",
    example="hystnarx identify train.csv --input u --output y --fs 800 \\\n"
            "      --clusters 'y,x1,sign(dx1),sign(dy),y*sign(dy),y*sign(dx1)*sign(dy)' \\\n"
            "      --validate valid.csv -o model.json",
    configure=_configure_identify,
)
def _run_identify(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    import numpy as np

    from ..narx.identification import NARXIdentifier

    out = _check_out(args.out, "-o")
    rows = _parse_rows(args.rows, "--rows")
    vrows = _parse_rows(args.validation_rows, "--validation-rows")
    _check_free_run_options(args)
    inputs = _split_list(args.input, "--input")
    full = _load_columns(args.data, args, inputs=inputs, output=args.output)
    in_names, out_name = full.names[:-1], full.names[-1]
    record, rows_used = _select_rows(full, rows, "--rows")
    x, y = _stack(record, in_names), record.columns[out_name]
    validation = _validation_data(args, full, vrows, rows_used, in_names, out_name, ui)
    options: dict[str, Any] = {
        "degree": args.degree, "y_lags": args.y_lags, "x_lags": args.x_lags,
        "sign_signals": _split_list(args.signs, "--signs"), "constant": not args.no_constant,
        "criterion": args.criterion, "max_terms": args.max_terms, "prune": not args.no_prune,
        "noise_lags": args.noise_lags,
    }
    explicit = args.clusters is not None or args.terms is not None
    if args.clusters is not None:
        options["clusters"] = _split_list(args.clusters, "--clusters")
    if args.terms is not None:
        options["terms"] = _split_list(args.terms, "--terms", sep=";")
    options["selection"] = args.selection or ("none" if explicit else "frols")
    table = None
    if args.for_inverse and not args.search:
        raise InputError("--for-inverse", "is an option of --search")
    if args.search:
        model, table = _search_model(x, y, args, ui)
    else:
        est = NARXIdentifier(**options)
        n_cand = len(est.candidate_terms(len(in_names)))
        ui.status(f"identifying from {record.n_samples} samples of {record.source} "
                  f"({n_cand} candidate terms, selection {options['selection']})")
        model = est.fit(x, y).model_
    ui.status("scoring the model in free run")
    stages = [_stage("identified", model, x, y, validation, ui)]
    model = _refine_and_prune(model, x, y, args, validation, stages, ui)
    model.metadata.update({
        "inputs": list(in_names), "output": out_name, "fs": record.fs,
        "source": record.source,
        "input_range": [[float(np.min(c)), float(np.max(c))] for c in x.T],
        "created_by": f"{PROG} identify ({__version__})",
    })
    if rows is not None:
        model.metadata["rows"] = rows_used
    train, valid = stages[-1]["train_nrmse"], stages[-1]["validation_nrmse"]
    own = "training" if validation is None else "validation"
    if (valid if validation is not None else train) is None:
        raise CLIError(
            f"the identified model diverges in free run on its {own} data; nothing written "
            f"({'' if validation is None else validation['label'] + '; '}try --search, "
            "--refine, other --signs or fewer lags)")
    if out is not None:
        model.save(out)
    if table is not None:
        ui.say(table)
        ui.say()
    ui.say(model.summary())
    ui.say()
    ui.say(model.equation())
    ui.say()
    where = "" if rows is None else f" (rows {rows_used[0]}:{rows_used[1]})"
    ui.say(f"free-run nRMSE (eq. 8), training:   {_fmt(train)}{where}")
    if validation is not None:
        ui.say(f"free-run nRMSE (eq. 8), validation: {_fmt(valid)}  ({validation['label']})")
    if len(stages) > 1:
        ui.say()
        ui.say(_stage_table(stages, validation))
    if out is not None:
        ui.say(f"model written to {out}")
    return {
        "command": "identify", "model": model.to_dict(), "equation": model.equation(),
        "n_samples": record.n_samples, "rows": rows_used, "fs": record.fs,
        "train_nrmse": train, "validation_nrmse": valid,
        "validation_source": None if validation is None else validation["source"],
        "validation_rows": None if validation is None else validation["rows"],
        "stages": stages, "model_file": None if out is None else str(out),
    }


#: Default ``--prune-tol``: the default ``tol`` of :func:`hystnarx.narx.refine.prune_free_run`.
PRUNE_TOL = 0.05


def _check_free_run_options(args: argparse.Namespace) -> None:
    if not args.prune:
        for name, value in (("--prune-tol", args.prune_tol),
                            ("--prune-max-terms", args.prune_max_terms)):
            if value is not None:
                raise InputError(name, "is an option of --prune")
    if args.prune_tol is None:
        args.prune_tol = PRUNE_TOL
    if not (math.isfinite(args.prune_tol) and args.prune_tol >= 0):
        raise InputError("--prune-tol", f"must be a finite number ≥ 0, got {args.prune_tol:g}")
    if args.prune_max_terms is not None and args.prune_max_terms < 1:
        raise InputError("--prune-max-terms", f"must be ≥ 1, got {args.prune_max_terms}")


def _validation_data(args: argparse.Namespace, full: Any, vrows: Any, rows_used: list[int],
                     in_names: list[str], out_name: str, ui: _UI) -> dict[str, Any] | None:
    """The validation signals: ``--validate`` (its ``--validation-rows``) or held-out rows."""
    if args.validate is not None:
        vrec = _load_columns(args.validate, args, inputs=in_names, output=out_name)
        vrec, used = _select_rows(vrec, vrows, "--validation-rows")
        label = vrec.source if vrows is None else f"{vrec.source}, rows {used[0]}:{used[1]}"
    elif vrows is not None:
        vrec, used = _select_rows(full, vrows, "--validation-rows")
        label = f"rows {used[0]}:{used[1]}"
        if used[0] < rows_used[1] and rows_used[0] < used[1]:
            ui.warn(f"the validation rows {used[0]}:{used[1]} overlap the training rows "
                    f"{rows_used[0]}:{rows_used[1]}")
    else:
        return None
    return {"x": _stack(vrec, in_names), "y": vrec.columns[out_name], "source": vrec.source,
            "rows": used, "label": label}


def _stage(name: str, model: Any, x: Any, y: Any, validation: dict[str, Any] | None,
           ui: _UI) -> dict[str, Any]:
    """Free-run nRMSE of one model on the training and the validation data."""
    return {
        "stage": name, "n_terms": model.n_terms,
        "train_nrmse": _score(model, x, y, "training", ui),
        "validation_nrmse": None if validation is None else _score(
            model, validation["x"], validation["y"], "validation", ui),
    }


def _refine_and_prune(model: Any, x: Any, y: Any, args: argparse.Namespace,
                      validation: dict[str, Any] | None, stages: list[dict[str, Any]],
                      ui: _UI) -> Any:
    """``--refine`` / ``--prune``: free-run refinement and elimination on the training rows."""
    from ..errors import ConvergenceError
    from ..narx.refine import prune_free_run, refine_free_run

    if args.refine:
        ui.status("refining the coefficients on the free-run error (refine_free_run)")
        try:
            model, _ = refine_free_run(model, x, y)
        except ConvergenceError:
            raise CLIError("--refine: even the refined model diverges in free run on the "
                           "training data; nothing written (try --search, other --signs or "
                           "fewer lags)") from None
        stages.append(_stage("refined", model, x, y, validation, ui))
    if args.prune:
        ui.status("eliminating terms by free-run error (prune_free_run)")
        try:
            model, _ = prune_free_run(model, x, y, tol=args.prune_tol,
                                      max_terms=args.prune_max_terms)
        except InputError as exc:
            if exc.argument != "model":
                raise
            raise CLIError("--prune: the model diverges in free run on the training data; "
                           "add --refine; nothing written") from None
        except ConvergenceError:
            raise CLIError("--prune: the model reduced to --prune-max-terms terms diverges in "
                           "free run on the training data; allow more terms; nothing "
                           "written") from None
        stages.append(_stage("pruned", model, x, y, validation, ui))
    return model


def _stage_table(stages: list[dict[str, Any]], validation: dict[str, Any] | None) -> str:
    head = f"{'free-run nRMSE (eq. 8)':<24}{'terms':>6}{'training':>12}"
    if validation is not None:
        head += f"{'validation':>12}"
    lines = [head, "-" * len(head)]
    for s in stages:
        line = f"{s['stage']:<24}{s['n_terms']:>6}{_fmt(s['train_nrmse']):>12}"
        if validation is not None:
            line += f"{_fmt(s['validation_nrmse']):>12}"
        lines.append(line)
    return "\n".join(lines)


# ------------------------------------------------------------------------------ simulate


def _configure_simulate(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model file written by 'hystnarx identify'")
    p.add_argument("data", help="file with the input signal(s)")
    p.add_argument("--input", metavar="COL[,COL...]",
                   help="input column(s) (default: the columns named in the model file)")
    p.add_argument("--output", metavar="COL",
                   help="measured output: gives the initial conditions and the nRMSE")
    p.add_argument("--y0", type=float,
                   help="initial output value when no --output is given (default 0)")
    _add_sampling(p)
    _add_rows(p, "file")
    p.add_argument("-o", "--out", metavar="SIM.csv", help="write input(s) and y_sim as CSV")
    p.add_argument("--plot", metavar="FIG.png", help="plot the simulated (and measured) output")


@_command(
    "simulate",
    help="free-run simulation of a model on an input signal, with nRMSE (eq. 8)",
    example="hystnarx simulate model.json valid.csv --input u --output y -o sim.csv "
            "--plot sim.png",
    configure=_configure_simulate,
)
def _run_simulate(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    import numpy as np

    from ..narx.metrics import nrmse, rmse

    out = _check_out(args.out, "-o")
    plot = _check_plot(args.plot)
    rows = _parse_rows(args.rows, "--rows")
    model = _load_model(args.model)
    inputs = _model_inputs(model, args.input)
    record = _load_columns(args.data, args, inputs=inputs, output=args.output)
    record, rows_used = _select_rows(record, rows, "--rows", min_rows=model.start + 1)
    fs = _model_fs(model, record, ui)
    in_names = record.names[: len(inputs)]
    out_name = record.names[-1] if args.output is not None else None
    x = _stack(record, in_names)
    y_meas = record.columns[out_name] if out_name else None
    if y_meas is not None:
        y_init = y_meas
    else:
        y_init = np.full(model.start, 0.0 if args.y0 is None else args.y0)
    ui.status(f"simulating {record.n_samples} samples in free run")
    y_sim = model.free_run(x, y_init)
    result: dict[str, Any] = {"command": "simulate", "n_samples": record.n_samples,
                              "rows": rows_used, "fs": fs, "nrmse": None, "rmse": None}
    if y_meas is not None:
        result["nrmse"] = nrmse(y_meas, y_sim, skip=model.start)
        result["rmse"] = rmse(y_meas, y_sim, skip=model.start)
    if out is not None:
        from ..data import save_columns

        cols: dict[str, Any] = {}
        if record.time is not None and "time" not in in_names:
            cols["time"] = record.time
        cols.update({n: record.columns[n] for n in in_names})
        if y_meas is not None and out_name != "y_sim":
            cols[out_name] = y_meas
        cols["y_sim"] = y_sim
        save_columns(out, cols, fs=fs)
    if plot is not None:
        _save_figure(_simulation_figure(record, fs, in_names, y_meas, y_sim, out_name), plot)
    ui.say(f"simulated {record.n_samples} samples of {record.source} in free run")
    ui.say(f"y_sim: min {np.min(y_sim):.6g}, max {np.max(y_sim):.6g}")
    if y_meas is not None:
        ui.say(f"free-run nRMSE (eq. 8): {_fmt(result['nrmse'])}, "
               f"RMSE: {_fmt(result['rmse'])} (first {model.start} sample(s) skipped)")
    for what, path in (("simulation", out), ("figure", plot)):
        if path is not None:
            ui.say(f"{what} written to {path}")
    result.update(output_file=None if out is None else str(out),
                  plot_file=None if plot is None else str(plot),
                  y_sim_min=float(np.min(y_sim)), y_sim_max=float(np.max(y_sim)))
    return result


def _simulation_figure(record: Any, fs: float | None, in_names: list[str], y_meas: Any,
                       y_sim: Any, out_name: str | None) -> Any:
    """y(t) and the x–y loop against every input (one panel per input)."""
    import numpy as np

    from ..plotting import simulation_figure

    n = record.n_samples
    if record.time is not None:
        t, unit = record.time, "s"
    elif fs:
        t, unit = np.arange(n) / fs, "s"
    else:
        t, unit = np.arange(n), "samples"
    return simulation_figure(t, _stack(record, in_names), y_sim, y_meas, time_unit=unit,
                             input_name=[f"x{i} ({name})" for i, name in
                                         enumerate(in_names, 1)],
                             output_name=out_name)
