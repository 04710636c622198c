"""The ``hystnarx`` command line: the paper's pipeline on users' own measurements.

Every step of the paper has a subcommand: identify a polynomial NARX model (eq. 3–7, 13),
simulate it in free run and score it (eq. 8), analyse its steady state and bounding
structure (Def. 5–6, Lemma 7, eq. 14–15), print and apply the inverse compensation law
(eq. 9, 16), identify a transfer function of the compensated system (eq. 17) and tune a PID
on it (Table 2). ``hystnarx COMMAND --help`` shows each command's options with an example;
``docs/cli.md`` has them all.

Conventions
-----------
* Data files are CSV / TXT / TSV, NPZ or MAT (v5 and v7.3), read by :mod:`hystnarx.data`;
  columns are named or given by 0-based index; the sample rate comes from ``--fs``, a
  ``--time-column`` (seconds) or the file itself.
* ``--json`` prints one JSON object on stdout instead of the human-readable report;
  ``-q/--quiet`` silences the progress lines on stderr.
* Output files are written atomically (temporary file + rename): a failure never leaves a
  partial file behind.
* Exit status: 0 success; 2 for any error the user can fix (bad input, unreadable or
  malformed file, a model that diverges, …) with one line ``hystnarx: error: <message>`` on
  stderr and no traceback; argparse usage errors also exit 2; 1 for an unexpected failure
  (a bug), with a hint to rerun with ``--debug``, which shows the traceback.

This is the only module of the package that prints or exits. Heavy modules (numpy, numba,
matplotlib, …) are imported inside the commands, so ``--help`` is fast.

Adding a command is one ``_configure_x(parser)`` function and one ``_run_x(args, ui)``
function decorated with :func:`_command`; ``_run_x`` returns the JSON-ready result dict and
prints its human report through ``ui.say``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from . import __version__
from .errors import HystnarxError, InputError, ModelFileError

__all__ = ["CLIError", "build_parser", "main"]

PROG = "hystnarx"


class CLIError(HystnarxError):
    """A failure the command line reports in one line (exit status 2)."""


# ============================================================================ plumbing


class _UI:
    """Where a command writes: its report (stdout, unless ``--json``) and progress (stderr)."""

    def __init__(self, *, json_mode: bool, quiet: bool, stdout: IO[str], stderr: IO[str]):
        self.json_mode = json_mode
        self.quiet = quiet
        self.stdout = stdout
        self.stderr = stderr

    def say(self, text: str = "") -> None:
        """Print part of the human-readable report (nothing in ``--json`` mode)."""
        if not self.json_mode:
            print(text, file=self.stdout)

    def status(self, text: str) -> None:
        """One progress line on stderr (silenced by ``--quiet``)."""
        if not self.quiet:
            print(f"{PROG}: {text}", file=self.stderr, flush=True)

    def warn(self, text: str) -> None:
        """A warning on stderr (shown even with ``--quiet``)."""
        print(f"{PROG}: warning: {_one_line(text)}", file=self.stderr, flush=True)


@dataclass(frozen=True)
class _Command:
    name: str
    help: str
    example: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace, _UI], dict[str, Any]]


_COMMANDS: dict[str, _Command] = {}


def _command(
    name: str,
    *,
    help: str,
    example: str,
    configure: Callable[[argparse.ArgumentParser], None],
) -> Callable[[Callable[[argparse.Namespace, _UI], dict[str, Any]]], Any]:
    """Register ``run`` as the subcommand ``name`` (``configure`` adds its arguments)."""

    def register(run: Callable[[argparse.Namespace, _UI], dict[str, Any]]) -> Any:
        _COMMANDS[name] = _Command(name, help, example, configure, run)
        return run

    return register


def _one_line(message: object) -> str:
    return " ".join(str(message).split())


def _describe(exc: BaseException) -> str:
    """One-line description of an expected failure."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    text = _one_line(exc)
    return text or type(exc).__name__


def _jsonable(obj: Any) -> Any:
    """Plain JSON types: NaN and ±inf become None, numpy scalars and arrays plain values."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, complex):
        return [_jsonable(obj.real), _jsonable(obj.imag)]
    tolist = getattr(obj, "tolist", None)  # numpy scalars and arrays
    if callable(tolist):
        return _jsonable(tolist())
    return str(obj)


def _check_out(path: str | None, option: str) -> Path | None:
    """Check an output path before any work is done (its folder must exist)."""
    if path is None:
        return None
    from ._fileio import check_output_path

    return check_output_path(path, option)


def _check_plot(path: str | None) -> Path | None:
    p = _check_out(path, "--plot")
    if p is None:
        return None
    from matplotlib.figure import Figure

    fmt = p.suffix.lstrip(".").lower()
    supported = Figure().canvas.get_supported_filetypes()
    if fmt not in supported:
        raise InputError(
            "--plot", f"unknown figure format {p.suffix or '(no extension)'!r}; use one of "
            f"{', '.join('.' + k for k in sorted(supported))}"
        )
    return p


def _save_figure(fig: Any, path: Path) -> None:
    import io

    from ._fileio import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".").lower(), dpi=150)
    atomic_write_bytes(path, buf.getvalue(), name="--plot")


def _write_json(path: Path, data: dict[str, Any], option: str = "-o") -> None:
    from ._fileio import atomic_write_text

    atomic_write_text(path, json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n",
                      name=option)


def _split_list(text: str, option: str, sep: str = ",") -> list[str]:
    items = [s.strip() for s in text.split(sep)]
    if not text.strip() or any(not s for s in items):
        raise InputError(option, f"must be a {sep!r}-separated list without empty items, "
                                 f"got {text!r}")
    return items


def _fmt(value: float | None, spec: str = ".4g") -> str:
    return "n/a" if value is None or not math.isfinite(value) else format(value, spec)


# ----------------------------------------------------------------------- data helpers


def _add_sampling(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fs", type=float, metavar="HZ",
                   help="sample rate in Hz (else from --time-column or the file)")
    p.add_argument("--time-column", metavar="COL",
                   help="column (name or 0-based index) with the sample instants in seconds")


def _load(path: str, keys: Sequence[str], args: argparse.Namespace) -> Any:
    """Read the named columns of a data file, checked for NaN / non-finite values."""
    from .data import load_record

    record = load_record(path, fs=args.fs, time_column=args.time_column, columns=list(keys))
    record.check_finite()
    return record


def _stack(record: Any, names: Sequence[str]) -> Any:
    import numpy as np

    return np.column_stack([record.columns[n] for n in names])


def _load_model(path: str) -> Any:
    from .narx.model import PolynomialNARX

    return PolynomialNARX.load(path)


def _model_inputs(model: Any, given: str | None) -> list[str]:
    """The input columns for a model: ``--input`` or those recorded at identification."""
    if given is not None:
        cols = _split_list(given, "--input")
    else:
        cols = model.metadata.get("inputs")
        if not (isinstance(cols, list) and cols and all(isinstance(c, str) for c in cols)):
            raise InputError("--input", "is required (the model file does not record its input "
                                        "columns)")
    if len(cols) != model.n_inputs:
        raise InputError("--input", f"names {len(cols)} column(s) but the model has "
                                    f"{model.n_inputs} input(s)")
    return cols


# ============================================================================ commands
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
    p.add_argument("-o", "--out", metavar="MODEL.json", help="write the model here")


def _score(model: Any, x: Any, y: Any, what: str, ui: _UI) -> float | None:
    from .errors import DivergenceError
    from .narx.metrics import score

    try:
        return score(model, x, y, mode="free-run")["nrmse"]
    except DivergenceError as exc:
        ui.warn(f"free run on the {what} data diverged ({exc})")
        return None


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

    from .narx.identification import NARXIdentifier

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
    if out is not None:
        model.save(out)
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

    from .narx.metrics import nrmse, rmse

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
        from .data import save_columns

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
    from matplotlib.figure import Figure

    n = record.n_samples
    if record.time is not None:
        t, unit = record.time, "s"
    elif record.fs:
        t, unit = np.arange(n) / record.fs, "s"
    else:
        t, unit = np.arange(n), "samples"
    fig = Figure(figsize=(9.0, 4.0), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2, width_ratios=(2, 1))
    if y_meas is not None:
        ax1.plot(t, y_meas, color="black", lw=1.0, label=f"measured ({out_name})")
        ax2.plot(record.columns[in_names[0]], y_meas, color="black", lw=0.8, label="measured")
    ax1.plot(t, y_sim, color="tab:red", lw=1.0, ls="--", label="free run")
    ax2.plot(record.columns[in_names[0]], y_sim, color="tab:red", lw=0.8, ls="--",
             label="free run")
    ax1.set_xlabel(f"time ({unit})")
    ax1.set_ylabel("output y")
    ax2.set_xlabel(f"input {in_names[0]}")
    ax2.set_ylabel("output y")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    return fig


# ------------------------------------------------------------------------------- analyze


def _configure_analyze(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model file")
    p.add_argument("--x-range", nargs=2, type=float, metavar=("LO", "HI"),
                   help="range of the steady input x̄ (default: the range seen at "
                        "identification, stored in the model file)")
    p.add_argument("--input", type=int, default=1, metavar="I",
                   help="analysed input x_I (default 1); others are held at 0")
    p.add_argument("--points", type=int, default=201, help="grid points over the range (201)")
    p.add_argument("--at", type=float, action="append", metavar="X",
                   help="list the equilibria at x̄ = X (repeatable; default: mid-range)")
    p.add_argument("--output-direction", default="follow",
                   help="sign(Δy) in steady state: follow, opposite or a number (follow)")
    p.add_argument("--period", type=int, default=4000,
                   help="samples per cycle of the slow loop that confirms Lemma 7 (4000)")
    p.add_argument("--plot", metavar="FIG.png", help="plot the bounding structure H (Def. 6)")


def _direction(text: str) -> str | float:
    if text in ("follow", "opposite"):
        return text
    try:
        return float(text)
    except ValueError:
        raise InputError("--output-direction",
                         f"must be 'follow', 'opposite' or a number, got {text!r}") from None


def _x_range(model: Any, given: Sequence[float] | None, input: int) -> tuple[float, float]:
    if given is not None:
        lo, hi = given
    else:
        ranges = model.metadata.get("input_range")
        try:
            lo, hi = (float(v) for v in ranges[input - 1])
        except (TypeError, ValueError, IndexError, KeyError):
            raise InputError("--x-range", "is required (the model file does not record the "
                                          f"range of input x{input})") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise InputError("--x-range", f"needs finite LO < HI, got {lo:g} {hi:g}")
    return lo, hi


@_command(
    "analyze",
    help="clusters, equilibria, stability intervals and bounding structure (Def. 5–6, "
         "Lemma 7)",
    example="hystnarx analyze model.json --x-range -20 20 --plot bounding.png",
    configure=_configure_analyze,
)
def _run_analyze(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    from . import analysis

    plot = _check_plot(args.plot)
    model = _load_model(args.model)
    if not 1 <= args.input <= model.n_inputs:
        raise InputError("--input", f"must be between 1 and {model.n_inputs}, got {args.input}")
    lo, hi = _x_range(model, args.x_range, args.input)
    direction = _direction(args.output_direction)
    at = args.at or [0.5 * (lo + hi)]
    ui.say(f"{model!r} from {args.model}")
    ui.say()
    ui.say("Cluster coefficients (Def. 5)")
    ui.say(analysis.cluster_table(model))
    clusters = {str(k): v for k, v in analysis.cluster_coefficients(model).items()}

    ui.say()
    ui.say("Equilibria (eq. 5, 14)")
    eq_rows = []
    for xv in at:
        for regime in (1, -1):
            eqs = analysis.equilibria(model, xv, regime=regime, input=args.input,
                                      output_direction=direction)
            name = "loading" if regime == 1 else "unloading"
            if not eqs:
                ui.say(f"  x̄{args.input} = {xv:g}, {name}: no real equilibrium")
            for e in eqs:
                ui.say(f"  x̄{args.input} = {xv:g}, {name}: {e}")
                eq_rows.append({"x_bar": xv, "regime": regime, "y": e.y, "stable": e.stable,
                                "spectral_radius": e.spectral_radius})

    ui.say()
    ui.say("Stability interval of sign(Δy) (eq. 15)")
    intervals: dict[str, Any] = {}
    try:
        found = analysis.stability_interval(model, input=args.input, x_bar=at[0],
                                            output_direction=direction)
    except HystnarxError as exc:
        ui.say(f"  not applicable: {_one_line(exc)}")
        intervals = {"error": _one_line(exc)}
    else:
        for regime, si in found.items():
            ui.say(f"  {si}")
            intervals["loading" if regime == 1 else "unloading"] = {
                "intervals": [list(iv) for iv in si.intervals], "method": si.method}

    ui.status(f"checking Lemma 7 on [{lo:g}, {hi:g}] ({args.points} points, slow loop of "
              f"{2 * args.period} samples)")
    verdict = analysis.hysteresis_check(model, (lo, hi), n=args.points, input=args.input,
                                        output_direction=direction, period=args.period)
    ui.say()
    ui.say(str(verdict))
    ui.say(f"  loop area of the slow free-run loop: {_fmt(verdict.loop_area)}; "
           f"area between the branches of H: {_fmt(verdict.bounding_area)}")
    ui.say()
    ui.say(str(verdict.structure))
    if plot is not None:
        ax = verdict.structure.plot(loops=[(verdict.x_sim, verdict.y_sim)],
                                    loop_labels=["slow loading–unloading (free run)"],
                                    units="model units")
        _save_figure(ax.figure, plot)
        ui.say(f"figure written to {plot}")
    return {
        "command": "analyze", "x_range": [lo, hi], "input": args.input,
        "clusters": clusters, "equilibria": eq_rows, "stability_interval": intervals,
        "lemma7": {"verdict": verdict.verdict, "reasons": verdict.reasons,
                   "loop_area": verdict.loop_area, "bounding_area": verdict.bounding_area},
        "plot_file": None if plot is None else str(plot),
    }


# -------------------------------------------------------------------- invert, compensate


def _add_inverse_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--input", default="1", metavar="I",
                   help="input to solve for: number, 'x1', or its data column name (1)")
    p.add_argument("--sign-mode", choices=("consistent", "previous"), default="consistent",
                   help="resolve s_k = sign(Δx_k): exact sign-consistent branch (default) or "
                        "the paper's s_k ≈ s_{k-1}")


def _input_key(model: Any, text: str) -> int | str:
    """``--input`` as the model's input number: a number, ``x1``, or a recorded column name."""
    names = model.metadata.get("inputs")
    if isinstance(names, list) and text in names:
        return names.index(text) + 1
    return int(text) if text.strip().isdigit() else text


def _configure_invert(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model file")
    _add_inverse_options(p)
    p.add_argument("--output-source", choices=("reference", "measured"), default="reference",
                   help="output values up to k from the reference (paper) or the measurement")
    p.add_argument("--latex", action="store_true", help="print the law as LaTeX")
    p.add_argument("--precision", type=int, default=4, help="digits of the coefficients (4)")


@_command(
    "invert",
    help="derive and print the analytical inverse compensation law (eq. 9, 16)",
    example="hystnarx invert model.json --input x1 --sign-mode previous --latex",
    configure=_configure_invert,
)
def _run_invert(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    from .inverse import derive_inverse

    model = _load_model(args.model)
    law = derive_inverse(model, _input_key(model, args.input), sign_mode=args.sign_mode,
                         output_source=args.output_source)
    text = law.equation("text", precision=args.precision)
    latex = law.equation("latex", precision=args.precision)
    ui.say(latex if args.latex else text)
    ui.say()
    ui.say(f"solved for x{law.input}; reference lead L = {law.lead} sample(s); degree "
           f"{law.degree} in x{law.input}[k]; sign mode {law.sign_mode}; outputs from the "
           f"{law.output_source}")
    return {"command": "invert", "input": law.input, "lead": law.lead, "degree": law.degree,
            "sign_mode": law.sign_mode, "output_source": law.output_source,
            "equation": text, "latex": latex}


def _configure_import_sysidentpy(p: argparse.ArgumentParser) -> None:
    p.add_argument("codes", help="NPZ or JSON file holding SysIdentPy's final_model codes and "
                                 "theta (e.g. np.savez(f, final_model=m.final_model, "
                                 "theta=m.theta))")
    p.add_argument("--input-signals", metavar="J=SIGNAL[,J=SIGNAL...]",
                   help="re-read SysIdentPy input J as a derived signal, e.g. '2=sign(dx1)'")
    p.add_argument("-o", "--out", metavar="MODEL.json", required=True, help="model file to write")


def _read_sysidentpy_codes(path: str) -> tuple[Any, Any]:
    import numpy as np

    from ._fileio import read_json

    if path.lower().endswith(".json"):
        data = read_json(path)
        if not isinstance(data, dict):
            raise ModelFileError(f"{path}: expected a JSON object with final_model and theta")
    else:
        try:
            with np.load(path) as npz:
                data = {k: npz[k] for k in npz.files}
        except FileNotFoundError:
            raise ModelFileError(f"{path}: no such file") from None
        except (OSError, ValueError) as exc:
            raise ModelFileError(f"{path}: not an NPZ file ({exc})") from None
    missing = [k for k in ("final_model", "theta") if k not in data]
    if missing:
        raise ModelFileError(f"{path}: missing {', '.join(missing)} (has {', '.join(data)})")
    return data["final_model"], data["theta"]


@_command(
    "import-sysidentpy",
    help="convert a fitted SysIdentPy model (code matrix + coefficients) to a model file",
    example="hystnarx import-sysidentpy sip.npz --input-signals 2=sign(dx1) -o model.json\n"
            "  # sip.npz from a fitted SysIdentPy model m: "
            "np.savez('sip.npz', final_model=m.final_model, theta=m.theta)",
    configure=_configure_import_sysidentpy,
)
def _run_import_sysidentpy(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    from .narx.interop import from_sysidentpy

    out = _check_out(args.out, "-o")
    codes, theta = _read_sysidentpy_codes(args.codes)
    mapping = {}
    for item in _split_list(args.input_signals, "--input-signals") if args.input_signals else []:
        key, sep, sig = item.partition("=")
        if not sep or not key.strip().isdigit():
            raise InputError("--input-signals", f"{item!r} is not J=SIGNAL")
        mapping[int(key)] = sig.strip()
    model = from_sysidentpy(codes, theta, input_signals=mapping)
    model.save(out)
    ui.say(model.summary())
    ui.say(f"model written to {out}")
    return {"command": "import-sysidentpy", "n_terms": model.n_terms,
            "terms": [str(t) for t in model.terms], "output_file": str(out)}


def _configure_compensate(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model file")
    p.add_argument("reference", help="file with the reference y_ref to track")
    p.add_argument("--column", required=True, metavar="COL", help="reference column")
    p.add_argument("--others", metavar="COL[,COL...]",
                   help="columns of the model's other inputs (multi-input models)")
    _add_inverse_options(p)
    p.add_argument("--u-min", type=float, default=-math.inf, help="actuator lower limit")
    p.add_argument("--u-max", type=float, default=math.inf, help="actuator upper limit")
    p.add_argument("--rate-limit", type=float, help="largest |u_k − u_{k−1}| per sample")
    p.add_argument("--u0", type=float, default=0.0, help="input held before sample 0 (0)")
    _add_sampling(p)
    p.add_argument("-o", "--out", metavar="INPUT.csv", required=True,
                   help="write the reference, the compensating input and its flags here")


@_command(
    "compensate",
    help="compute the compensating input for a reference (inverse model, eq. 16)",
    example="hystnarx compensate model.json reference.csv --column yref --u-min -10 "
            "--u-max 10 -o input.csv",
    configure=_configure_compensate,
)
def _run_compensate(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    import numpy as np

    from .data import save_columns
    from .inverse import InverseCompensator, InverseFlag
    from .narx.metrics import nrmse, rmse

    out = _check_out(args.out, "-o")
    model = _load_model(args.model)
    comp = InverseCompensator(model, input=_input_key(model, args.input),
                              sign_mode=args.sign_mode, u_min=args.u_min, u_max=args.u_max,
                              rate_limit=args.rate_limit, u0=args.u0)
    others = [] if args.others is None else _split_list(args.others, "--others")
    if len(others) != model.n_inputs - 1:
        raise InputError("--others", f"the model has {model.n_inputs} input(s), so name "
                                     f"{model.n_inputs - 1} other input column(s); got "
                                     f"{len(others)}")
    record = _load(args.reference, [args.column, *others], args)
    ref_name, other_names = record.names[0], record.names[1:]
    r = record.columns[ref_name]
    oth = _stack(record, other_names) if other_names else None
    ui.status(f"compensating {record.n_samples} reference samples (sign mode "
              f"{args.sign_mode})")
    u = comp.compensate(r, other_inputs=oth)
    flags = comp.flags_
    counts = {f.name.lower(): int(np.count_nonzero(flags & f.value)) for f in
              (InverseFlag.GUARDED, InverseFlag.CLIPPED, InverseFlag.INCONSISTENT)}
    counts["ok"] = int(np.count_nonzero(flags == 0))
    names = model.metadata.get("inputs")
    u_name = (names[comp.input - 1] if isinstance(names, list) and len(names) >= comp.input
              else f"x{comp.input}")
    if u_name in record.names or u_name == "flags":
        u_name = "u"
    # the model's own prediction of the compensated output (the plant replaced by the model)
    x = u[:, None] if oth is None else np.insert(oth, comp.input - 1, u, axis=1)
    y_model = model.free_run(x, r[: model.start], on_divergence="flag")
    track_nrmse = track_rmse = None
    if np.all(np.isfinite(y_model)) and np.ptp(r[model.start:]) > 0:
        track_nrmse = nrmse(r, y_model, skip=model.start)
        track_rmse = rmse(r, y_model, skip=model.start)
    cols: dict[str, Any] = {}
    if record.time is not None:
        cols["time"] = record.time
    cols[ref_name] = r
    cols.update({n: record.columns[n] for n in other_names})
    cols[u_name] = u
    cols["flags"] = flags.astype(np.float64)
    save_columns(out, cols, fs=record.fs)
    ui.say(f"compensating input {u_name} for {record.n_samples} samples of {record.source}: "
           f"min {np.min(u):.6g}, max {np.max(u):.6g}")
    ui.say("flags: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    ui.say(f"model-predicted tracking (model in place of the plant): nRMSE "
           f"{_fmt(track_nrmse)}, RMSE {_fmt(track_rmse)}")
    ui.say(f"input written to {out}")
    return {"command": "compensate", "n_samples": record.n_samples, "input": comp.input,
            "input_column": u_name, "u_min": float(np.min(u)), "u_max": float(np.max(u)),
            "flags": counts, "model_tracking_nrmse": track_nrmse,
            "model_tracking_rmse": track_rmse, "output_file": str(out)}


# ---------------------------------------------------------------- tf-identify and tune


def _add_tf_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--order", default="2,1",
                   help="'N,M' (denominator, numerator degree; eq. 17 is 2,1) or 'fopdt'")
    p.add_argument("--time-unit", choices=("s", "samples"), default="s",
                   help="time unit of the transfer function (s)")
    p.add_argument("--method", choices=("oe", "arx"), default="oe",
                   help="output error (default) or equation error only")
    p.add_argument("--delay", type=float,
                   help="fixed input delay in the time unit (fopdt: estimated when omitted)")
    p.add_argument("--initial", choices=("fit", "zero", "steady"), default="fit",
                   help="initial state: fitted (default), at rest, or in equilibrium with u[0]")


def _parse_order(text: str) -> Any:
    if text.strip().lower() == "fopdt":
        return "fopdt"
    try:
        n, m = (int(v) for v in text.split(","))
    except ValueError:
        raise InputError("--order", f"must be 'N,M' or 'fopdt', got {text!r}") from None
    return (n, m)


def _identify_tf(args: argparse.Namespace, ui: _UI, data: str) -> tuple[Any, Any, Any]:
    from .control.tf import identify_tf

    if args.input is None or args.output is None:
        raise InputError("--input/--output", "are required to identify a transfer function "
                                             f"from the data file {data}")
    record = _load(data, [args.input, args.output], args)
    if record.fs is None:
        raise InputError("--fs", f"the sample rate of {record.source} is unknown; give --fs "
                                 "or --time-column")
    order = _parse_order(args.order)
    delay = args.delay if args.delay is not None else (None if order == "fopdt" else 0.0)
    ui.status(f"identifying a transfer function of order {args.order} from "
              f"{record.n_samples} samples at {record.fs:g} Hz")
    u, y = (record.columns[n] for n in record.names)
    res = identify_tf(u, y, fs=record.fs, order=order, time_unit=args.time_unit,
                      method=args.method, delay=delay, initial=args.initial)
    return res, record, order


def _tf_report(tf: Any, ui: _UI) -> dict[str, Any]:
    ui.say("H(s) =")
    ui.say("\n".join("  " + line for line in str(tf).splitlines()))
    poles = [complex(p) for p in tf.poles]
    ui.say(f"DC gain {tf.dc_gain:.6g}; poles " + ", ".join(f"{p:.4g}" for p in poles))
    return {"transfer_function": tf.to_dict(), "dc_gain": tf.dc_gain, "poles": poles,
            "stable": tf.is_stable}


def _configure_tf_identify(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help="input/output record of the (compensated) system")
    p.add_argument("--input", required=True, metavar="COL", help="input column")
    p.add_argument("--output", required=True, metavar="COL", help="output column")
    _add_sampling(p)
    _add_tf_options(p)
    p.add_argument("-o", "--out", metavar="TF.json", help="write the transfer function here")


@_command(
    "tf-identify",
    help="identify a continuous transfer function from data (eq. 17)",
    example="hystnarx tf-identify compensated.csv --input r --output y --fs 800 "
            "--order 2,1 --time-unit samples -o tf.json",
    configure=_configure_tf_identify,
)
def _run_tf_identify(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    out = _check_out(args.out, "-o")
    res, record, _ = _identify_tf(args, ui, args.data)
    if out is not None:
        res.tf.save(out, extra={
            "nrmse": res.nrmse_, "source": record.source, "input": record.names[0],
            "output": record.names[1], "fs": record.fs,
        })
    result = {"command": "tf-identify", **_tf_report(res.tf, ui), "nrmse": res.nrmse_,
              "arx_nrmse": res.arx_nrmse_, "converged": res.success,
              "output_file": None if out is None else str(out)}
    ui.say(f"simulated-output nRMSE (eq. 8): {res.nrmse_:.4g} "
           f"(equation-error start: {_fmt(res.arx_nrmse_)})")
    if out is not None:
        ui.say(f"transfer function written to {out}")
    return result


def _load_tf(path: str) -> Any:
    from .control.tf import TransferFunction

    return TransferFunction.load(path)


def _configure_tune(p: argparse.ArgumentParser) -> None:
    p.add_argument("plant", metavar="TF_OR_DATA",
                   help="tf.json from 'tf-identify', or a data file (then --input/--output)")
    p.add_argument("--controller", choices=("P", "PI", "PD", "PID", "PIDF"), default="PID",
                   help="controller type (PID)")
    p.add_argument("--rule", choices=("pidtune", "simc", "amigo", "zn"), default="pidtune",
                   help="pidtune: loop shaping at a phase margin like MATLAB pidtune "
                        "(default); simc, amigo: FOPDT rules; zn: Ziegler–Nichols ultimate gain")
    p.add_argument("--pm", type=float, default=60.0, help="target phase margin, degrees (60)")
    p.add_argument("--wc", type=float,
                   help="fixed crossover, rad per plant time unit (default: automatic)")
    p.add_argument("--focus", choices=("balanced", "reference-tracking",
                                       "disturbance-rejection"), default="balanced",
                   help="design focus: T_i/T_d = 4, 8, 2.5 (balanced)")
    p.add_argument("--tau-c", type=float, help="SIMC closed-loop time constant")
    p.add_argument("--input", metavar="COL", help="input column (data file only)")
    p.add_argument("--output", metavar="COL", help="output column (data file only)")
    _add_sampling(p)
    _add_tf_options(p)
    p.add_argument("-o", "--out", metavar="GAINS.json", help="write the gains here")


@_command(
    "tune",
    help="tune a P/PI/PID controller on a transfer function (Table 2)",
    example="hystnarx tune tf.json --controller PID --pm 60\n"
            "  hystnarx tune compensated.csv --input r --output y --fs 800 --rule simc "
            "--controller PI",
    configure=_configure_tune,
)
def _run_tune(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    from .control import tuning

    out = _check_out(args.out, "-o")
    result: dict[str, Any] = {"command": "tune", "rule": args.rule,
                              "controller": args.controller}
    if Path(args.plant).suffix.lower() == ".json":
        plant = _load_tf(args.plant)
    else:
        res, _, _ = _identify_tf(args, ui, args.plant)
        plant = res.tf
        result["tf_nrmse"] = res.nrmse_
    result.update(_tf_report(plant, ui))
    ui.say()
    if args.rule == "pidtune":
        gains, info = tuning.tune_pid(plant, controller=args.controller, phase_margin=args.pm,
                                      crossover=args.wc, design_focus=args.focus)
        result["info"] = info.to_dict()
        achieved = (info.phase_margin, info.gain_margin, info.crossover)
    else:
        if args.rule == "simc":
            gains = tuning.simc(plant, tau_c=args.tau_c, controller=_pi_or_pid(args))
        elif args.rule == "amigo":
            gains = tuning.amigo(plant, controller=_pi_or_pid(args))
        else:
            if args.controller not in ("P", "PI", "PID"):
                raise InputError("--controller", "the Ziegler–Nichols rule gives P, PI or PID")
            gains = tuning.ziegler_nichols(plant, controller=args.controller)
        m = tuning.margins(gains, plant)
        achieved = (m.phase_margin, m.gain_margin, m.gain_crossover)
    result["gains"] = gains.to_dict()
    result["phase_margin"], result["gain_margin"], result["crossover"] = achieved
    unit = "1/sample" if gains.time_unit == "samples" else "1/s"
    ui.say(f"{args.controller} gains ({args.rule}, parallel form, time in {gains.time_unit}): "
           f"Kp = {gains.kp:.5g}, Ki = {gains.ki:.5g} {unit}, Kd = {gains.kd:.5g}"
           + (f", Tf = {gains.tf:.5g}" if gains.tf else ""))
    fs = args.fs or plant.fs
    if gains.time_unit == "samples" and fs:
        g_s = gains.to_seconds(fs)
        result["gains_seconds"] = g_s.to_dict()
        ui.say(f"in seconds at fs = {fs:g} Hz: Kp = {g_s.kp:.5g}, Ki = {g_s.ki:.5g} 1/s, "
               f"Kd = {g_s.kd:.5g} s")
    ui.say(f"phase margin {_fmt(achieved[0])}°, gain margin {_fmt(achieved[1])}, "
           f"crossover {_fmt(achieved[2])} rad/{'sample' if plant.time_unit == 'samples' else 's'}")
    if args.rule == "pidtune" and result["info"]["note"]:
        ui.say(f"note: {result['info']['note']}")
    if out is not None:
        gains.save(out, extra={k: result[k] for k in (
            "rule", "controller", "phase_margin", "gain_margin", "crossover",
            "transfer_function")})
        ui.say(f"gains written to {out}")
    result["output_file"] = None if out is None else str(out)
    return result


def _pi_or_pid(args: argparse.Namespace) -> str:
    if args.controller not in ("PI", "PID"):
        raise InputError("--controller", f"the {args.rule} rule gives PI or PID, "
                                         f"not {args.controller}")
    return args.controller


# ------------------------------------------------------------------------------- plants


def _configure_plants(p: argparse.ArgumentParser) -> None:
    del p  # no options beyond the common ones


@_command(
    "plants",
    help="list the built-in simulated plants, presets and reference models",
    example="hystnarx plants --json",
    configure=_configure_plants,
)
def _run_plants(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    from .narx.model import paper_model, textbook_model
    from .plants.circuit import PRESETS

    rows: list[dict[str, Any]] = [
        {"name": f"circuit:{name}", "class": "hystnarx.plants.circuit.HystereticCircuit",
         "description": f"hysteretic circuit (reconstruction), preset {name!r}: {text}"}
        for name, text in PRESETS.items()
    ]
    rows += [
        {"name": "boucwen", "class": "hystnarx.plants.boucwen.BoucWen",
         "description": "Bouc–Wen hysteretic benchmark oscillator (750 Hz, force in N, "
                        "displacement in m)"},
        {"name": "daq", "class": "hystnarx.plants.daq.DAQ",
         "description": "wrapper: any plant seen through a 16-bit DAQ (quantised, clipped, "
                        "measurement noise)"},
        {"name": "model:eq13", "class": "hystnarx.narx.model.paper_model",
         "description": f"the paper's identified model, eq. 13: {paper_model().equation()}"},
        {"name": "model:textbook", "class": "hystnarx.narx.model.textbook_model",
         "description": f"textbook NARX (docs/analysis.md): {textbook_model().equation()}"},
    ]
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        ui.say(f"{r['name']:<{width}}  {r['description']}")
    return {"command": "plants", "plants": rows}


# ------------------------------------------------------------- loop and reproduce (lazy)


#: Default sample rate of ``loop`` (the paper's 800 Hz).
FS_DEFAULT = 800.0
_LOOP_PLANTS = ("circuit:paper-dynamics", "circuit:table1", "model:eq13", "model:textbook")
#: Table 2's software-tuned gains (read in sample time; docs/circuit.md).
# Default PI in sample time: the margin-tuned design `hystnarx reproduce` reaches on the
# built-in circuit (Kp 0.31, Ki 0.69); the paper's Table 2 gains (3.27, 0.35, 7.69) belong to
# its own circuit and destabilise ours. `hystnarx tune -o gains.json` designs for a given TF.
_DEFAULT_GAINS = (0.3, 0.6, 0.0)


def _configure_loop(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", choices=_LOOP_PLANTS, default="circuit:paper-dynamics",
                   help="built-in plant (see 'hystnarx plants'; default circuit:paper-dynamics)")
    p.add_argument("--daq", action="store_true",
                   help="see the plant through a 16-bit ±10 V DAQ (quantised input and output)")
    p.add_argument("--model", help="model file of the inverse compensation (default eq. 13)")
    p.add_argument("--no-compensation", action="store_true",
                   help="PID alone, without the inverse compensator")
    p.add_argument("--sign-mode", choices=("consistent", "previous"), default="consistent",
                   help="sign resolution of the inverse (consistent)")
    p.add_argument("--gains", metavar="GAINS.json", help="gains file from 'hystnarx tune -o'")
    p.add_argument("--kp", type=float, help="proportional gain (default 0.3, sample time)")
    p.add_argument("--ki", type=float, help="integral gain (default 0.6 per sample)")
    p.add_argument("--kd", type=float, help="derivative gain (default 0)")
    p.add_argument("--tf", type=float, default=None,
                   help="derivative filter time constant (default: the gains file's, else 1)")
    p.add_argument("--gains-unit", choices=("samples", "s"), default="samples",
                   help="time unit of --kp/--ki/--kd/--tf (samples, as Table 2 is read)")
    p.add_argument("--reference", default="step:2", metavar="REF",
                   help="'step:V' (a step to V at t = 0), 'sine' or 'multi' (Fig. 10), or a "
                        "data file with --column (default step:2)")
    p.add_argument("--column", metavar="COL", help="reference column of a reference file")
    p.add_argument("--duration", type=float, default=1.0, help="seconds, built-in refs (1)")
    p.add_argument("--sample-rate", type=float, default=FS_DEFAULT, metavar="HZ",
                   help="sample rate of the plant and the loop in Hz (800)")
    p.add_argument("--noise-rms", type=float, default=0.0,
                   help="RMS of the measurement noise, output units (0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the measurement noise (0)")
    p.add_argument("--u-min", type=float, default=-10.0, help="actuator lower limit (-10)")
    p.add_argument("--u-max", type=float, default=10.0, help="actuator upper limit (10)")
    p.add_argument("-o", "--out", metavar="LOOP.csv", help="write the closed-loop signals")
    p.add_argument("--plot", metavar="FIG.png", help="plot reference, output and input")


def _loop_reference(args: argparse.Namespace, fs: float) -> tuple[Any, str]:
    import numpy as np

    from . import signals

    ref = args.reference
    if ref.startswith("step:"):
        try:
            level = float(ref[5:])
        except ValueError:
            raise InputError("--reference", f"'step:V' needs a number V, got {ref!r}") from None
        return signals.step(fs=fs, duration=args.duration, final=level), "step"
    if ref in ("sine", "multi"):
        return signals.paper_reference(ref, duration=args.duration, fs=fs), ref
    if args.column is None:
        raise InputError("--column", f"is required with the reference file {ref}")
    from .data import load_record

    record = load_record(ref, columns=[args.column])
    record.check_finite()
    if record.fs is not None and abs(record.fs - fs) > 1e-6 * fs:
        raise InputError("--reference", f"{record.source} is sampled at {record.fs:g} Hz but "
                                        f"the loop runs at {fs:g} Hz (--sample-rate)")
    return np.asarray(record.columns[record.names[0]]), "file"


def _loop_gains(args: argparse.Namespace, fs: float) -> tuple[float, float, float, float, str]:
    """(kp, ki, kd, tf, time unit) of the PID, from a gains file or the options."""
    unit, tf = args.gains_unit, args.tf
    if args.gains is not None:
        if any(v is not None for v in (args.kp, args.ki, args.kd)):
            raise InputError("--gains", "give either a gains file or --kp/--ki/--kd")
        from .control.pid import PIDGains

        g = PIDGains.load(args.gains)
        kp, ki, kd, unit = g.kp, g.ki, g.kd, g.time_unit
        tf = g.tf if tf is None else tf
    else:
        kp, ki, kd = (d if v is None else v for v, d in
                      zip((args.kp, args.ki, args.kd), _DEFAULT_GAINS))
    if unit not in ("samples", "s"):
        raise ModelFileError(f"{args.gains}: unknown time unit {unit!r}")
    if tf is None or (tf == 0.0 and kd > 0):
        tf = 1.0 if unit == "samples" else 1.0 / fs  # one sample: a realisable derivative
    return kp, ki, kd, tf, unit


def _loop_plant(name: str, fs: float, daq: bool) -> Any:
    if name.startswith("circuit:"):
        from .plants.circuit import HystereticCircuit

        plant = HystereticCircuit(preset=name.split(":", 1)[1], fs=fs)
    else:
        from .narx.model import paper_model, textbook_model

        model = paper_model() if name == "model:eq13" else textbook_model()
        plant = model.as_plant(fs=fs)
    if daq:
        from .plants.daq import DAQ

        plant = DAQ(plant)
    return plant


@_command(
    "loop",
    help="closed-loop run (inverse compensation + PID, Fig. 5) on a built-in plant",
    example="hystnarx loop --plant circuit:paper-dynamics --model model.json "
            "--reference sine --duration 2 -o loop.csv --plot loop.png",
    configure=_configure_loop,
)
def _run_loop(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    import numpy as np

    out = _check_out(args.out, "-o")
    plot = _check_plot(args.plot)
    from . import closedloop as loop
    from .control.pid import PID

    fs = args.sample_rate
    if not (math.isfinite(fs) and fs > 0):
        raise InputError("--sample-rate", f"must be a positive number of Hz, got {fs:g}")
    reference, kind = _loop_reference(args, fs)
    kp, ki, kd, tf, unit = _loop_gains(args, fs)
    pid = PID(kp, ki, kd, dt=1.0 if unit == "samples" else 1.0 / fs, tf=tf)
    compensator = None
    if args.no_compensation:
        if args.model is not None:
            raise InputError("--model", "makes no sense with --no-compensation")
    else:
        from .inverse import InverseCompensator
        from .narx.model import paper_model

        model = paper_model() if args.model is None else _load_model(args.model)
        compensator = InverseCompensator(model, sign_mode=args.sign_mode, u_min=args.u_min,
                                         u_max=args.u_max)
    plant = _loop_plant(args.plant, fs, args.daq)
    ui.status(f"closed loop on {args.plant}: {reference.size} samples at {fs:g} Hz, "
              f"{'with' if compensator else 'without'} inverse compensation")
    res = loop.closed_loop(plant, reference, pid=pid, compensator=compensator,
                           noise_rms=args.noise_rms, seed=args.seed, u_min=args.u_min,
                           u_max=args.u_max)
    track = res.tracking()
    result: dict[str, Any] = {
        "command": "loop", "plant": args.plant, "compensated": res.compensated,
        "gains": {"kp": kp, "ki": ki, "kd": kd, "tf": tf, "time_unit": unit},
        "n_samples": int(reference.size), "fs": fs, "tracking_rmse": track.rmse,
        "tracking_nrmse": track.nrmse, "max_abs_error": track.max_abs, "step_info": None,
    }
    ui.say(f"closed loop on {args.plant} ({'with' if res.compensated else 'without'} inverse "
           f"compensation), PID Kp = {kp:g}, Ki = {ki:g}, Kd = {kd:g}, Tf = {tf:g} "
           f"(time in {unit})")
    ui.say(f"tracking RMSE {_fmt(track.rmse)}, nRMSE {_fmt(track.nrmse)}, max |error| "
           f"{_fmt(track.max_abs)}")
    if kind == "step":
        info = res.step_info()
        result["step_info"] = info.to_dict()
        ui.say(f"step: rise time {_fmt(info.rise_time)} s, 2 % settling "
               f"{_fmt(info.settling_time)} s, overshoot {_fmt(info.overshoot)} %, "
               f"steady-state error {_fmt(info.steady_state_error)} %")
    if out is not None:
        from .data import save_columns

        save_columns(out, {"time": res.t, "reference": res.reference, "y": res.y,
                           "y_measured": res.y_measured, "u": res.u, "v": res.v}, fs=fs)
        ui.say(f"signals written to {out}")
    if plot is not None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(8.0, 5.0), layout="constrained")
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        ax1.plot(res.t, res.reference, color="black", lw=1.0, ls="--", label="reference")
        ax1.plot(res.t, res.y, color="tab:red", lw=1.0, label="output y")
        ax2.plot(res.t, res.u, color="tab:blue", lw=1.0, label="plant input u")
        ax2.set_xlabel("time (s)")
        for ax in (ax1, ax2):
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize="small")
        _save_figure(fig, plot)
        ui.say(f"figure written to {plot}")
    result["y_final"] = float(np.asarray(res.y)[-1])
    result["output_file"] = None if out is None else str(out)
    return result


def _configure_reproduce(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="report", metavar="DIR",
                   help="folder for report.html, metrics.json, figures and models (report)")
    p.add_argument("--preset", choices=("paper-dynamics", "table1"), default="paper-dynamics",
                   help="circuit preset (paper-dynamics)")
    p.add_argument("--seed", type=int, default=0, help="random seed (0)")
    p.add_argument("--quick", action="store_true",
                   help="short records (a few seconds per stage): a fast smoke run")


@_command(
    "reproduce",
    help="run the paper's whole pipeline on the simulated circuit and write a report",
    example="hystnarx reproduce --out results --preset paper-dynamics --seed 1",
    configure=_configure_reproduce,
)
def _run_reproduce(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    from . import experiments
    if args.seed < 0:
        raise InputError("--seed", f"must be a non-negative integer, got {args.seed}")
    make = experiments.ReproduceConfig.quick if args.quick else experiments.ReproduceConfig
    config = make(preset=args.preset, seed=args.seed)
    metrics = experiments.reproduce(args.out, config=config, progress=not args.quiet)
    ui.say(experiments.summary_table(metrics))
    ui.say(f"report, metrics.json, figures and models written to {args.out}")
    return {"command": "reproduce", "out": args.out, "metrics": metrics}


# ============================================================================ the parser


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``hystnarx`` command (one subparser per command)."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--json", action="store_true",
                        help="print one JSON object on stdout instead of the report")
    common.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")
    common.add_argument("--debug", action="store_true",
                        help="show the traceback of an unexpected error")
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Identification, bounding-structure analysis, inverse compensation and "
                    "PID tuning of hysteretic systems with polynomial NARX models.",
        epilog=f"Run '{PROG} COMMAND --help' for a command's options and an example.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for cmd in _COMMANDS.values():
        p = sub.add_parser(
            cmd.name, help=cmd.help, description=cmd.help[0].upper() + cmd.help[1:] + ".",
            epilog="example:\n  " + cmd.example, parents=[common],
            formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False,
        )
        cmd.configure(p)
        p.set_defaults(run=cmd.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (0 ok, 2 user error, 1 unexpected).

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors (status 2)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if args.command is None:
        parser.print_usage(sys.stderr)
        print(f"{PROG}: error: a command is required (see '{PROG} --help')", file=sys.stderr)
        return 2
    ui = _UI(json_mode=args.json, quiet=args.quiet, stdout=sys.stdout, stderr=sys.stderr)

    def show_warning(message, category, filename, lineno, file=None, line=None):
        ui.warn(f"{message}")

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show_warning
            result = args.run(args, ui)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except (HystnarxError, OSError) as exc:
        if debug:
            raise
        print(f"{PROG}: error: {_describe(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        if debug:
            raise
        print(f"{PROG}: error: unexpected {type(exc).__name__}: {_describe(exc)} "
              "(run with --debug for the traceback)", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(_jsonable(result), allow_nan=False), file=sys.stdout)
    sys.stdout.flush()
    return 0
