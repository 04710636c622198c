"""The ``hystnarx`` commands identify and simulate: NARX models from data files (eq. 3–8, 13)."""

from __future__ import annotations

import argparse
from typing import Any

from .. import __version__
from ..errors import InputError
from ._base import (
    _UI,
    PROG,
    CLIError,
    _add_sampling,
    _check_out,
    _check_plot,
    _command,
    _fmt,
    _load,
    _load_model,
    _model_inputs,
    _save_figure,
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
    inputs = _split_list(args.input, "--input")
    record = _load(args.data, [*inputs, args.output], args)
    in_names, out_name = record.names[:-1], record.names[-1]
    x, y = _stack(record, in_names), record.columns[out_name]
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
    model.metadata.update({
        "inputs": list(in_names), "output": out_name, "fs": record.fs,
        "source": record.source,
        "input_range": [[float(np.min(c)), float(np.max(c))] for c in x.T],
        "created_by": f"{PROG} identify ({__version__})",
    })
    ui.status("scoring the model in free run")
    train = _score(model, x, y, "training", ui)
    valid = None
    valid_source = None
    if args.validate is not None:
        vrec = _load(args.validate, [*in_names, out_name], args)
        valid_source = vrec.source
        valid = _score(model, _stack(vrec, in_names), vrec.columns[out_name], "validation", ui)
    own = "validation" if args.validate is not None else "training"
    if (valid if args.validate is not None else train) is None:
        raise CLIError(
            f"the identified model diverges in free run on its {own} data; nothing written "
            "(try --search, other --signs or fewer lags)")
    if out is not None:
        model.save(out)
    if table is not None:
        ui.say(table)
        ui.say()
    ui.say(model.summary())
    ui.say()
    ui.say(model.equation())
    ui.say()
    ui.say(f"free-run nRMSE (eq. 8), training:   {_fmt(train)}")
    if args.validate is not None:
        ui.say(f"free-run nRMSE (eq. 8), validation: {_fmt(valid)}  ({valid_source})")
    if out is not None:
        ui.say(f"model written to {out}")
    return {
        "command": "identify", "model": model.to_dict(), "equation": model.equation(),
        "n_samples": record.n_samples, "fs": record.fs, "train_nrmse": train,
        "validation_nrmse": valid, "validation_source": valid_source,
        "model_file": None if out is None else str(out),
    }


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
    model = _load_model(args.model)
    inputs = _model_inputs(model, args.input)
    keys = inputs + ([args.output] if args.output is not None else [])
    record = _load(args.data, keys, args)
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
                              "fs": record.fs, "nrmse": None, "rmse": None}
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
        save_columns(out, cols, fs=record.fs)
    if plot is not None:
        _save_figure(_simulation_figure(record, in_names, y_meas, y_sim, out_name), plot)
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


def _simulation_figure(record: Any, in_names: list[str], y_meas: Any, y_sim: Any,
                       out_name: str | None) -> Any:
    import numpy as np

    from ..plotting import simulation_figure

    n = record.n_samples
    if record.time is not None:
        t, unit = record.time, "s"
    elif record.fs:
        t, unit = np.arange(n) / record.fs, "s"
    else:
        t, unit = np.arange(n), "samples"
    return simulation_figure(t, record.columns[in_names[0]], y_sim, y_meas, time_unit=unit,
                             input_name=in_names[0], output_name=out_name)
