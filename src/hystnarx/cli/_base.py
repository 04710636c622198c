"""Plumbing shared by the command modules: the command registry, output and file helpers."""

from __future__ import annotations

import argparse
import json
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from ..errors import HystnarxError, InputError

__all__ = ["PROG", "CLIError"]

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


#: Library argument names a command-line user never typed, and what they are.
_PLAIN_NAMES = {
    "y_hat": "the simulated output",
    "y_sim": "the simulated output",
    "y_true": "the measured output",
    "v": "the controller output (the compensator's reference)",
    "u": "the plant input",
    "y_initial": "the initial output values",
    "path": "the output file",
    "fs": "--fs",
    "crossover": "--wc",
    "phase_margin": "--pm",
}
# the temporary file beside an output file: ".NAME.xxxxxxxx.tmp" -> NAME
_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{6,12}\.tmp$")
# numpy's advice to load pickled arrays, never passed on
_PICKLE_ADVICE = re.compile(r"(?:If you trust|load it unsafely|allow_pickle|pickle\.load)",
                            re.IGNORECASE)


def _plain_filename(filename: object) -> str:
    p = Path(str(filename))
    m = _TEMPORARY.match(p.name)
    return str(p.with_name(m["name"])) if m else str(p)


def _describe(exc: BaseException, options: frozenset[str] = frozenset()) -> str:
    """One-line description of an expected failure, in the command line's words.

    Library argument names become the command's option when it has one (``order`` →
    ``--order``) or plain words (``y_hat``, ``v``), a temporary file's name becomes the
    output file it stood for, and advice about pickled data is left out.
    """
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{_plain_filename(exc.filename)}: {exc.strerror}"
    option = ("--" + exc.argument.replace("_", "-")) if isinstance(exc, InputError) else ""
    if option in options:
        text = f"{option}: {_one_line(exc.problem)}"
    elif isinstance(exc, InputError) and exc.argument in _PLAIN_NAMES:
        text = f"{_PLAIN_NAMES[exc.argument]}: {_one_line(exc.problem)}"
    else:
        text = _one_line(exc)
    if _PICKLE_ADVICE.search(text):
        text = _PICKLE_ADVICE.split(text, maxsplit=1)[0].rstrip(" (;,:.")
        text = (text + " " if text else "") + "(holds Python objects, which are never read)"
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
    from .._fileio import check_output_path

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

    from .._fileio import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".").lower(), dpi=150)
    atomic_write_bytes(path, buf.getvalue(), name="--plot")


def _write_json(path: Path, data: dict[str, Any], option: str = "-o") -> None:
    from .._fileio import atomic_write_text

    atomic_write_text(path, json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n",
                      name=option)


def _split_list(text: str, option: str, sep: str = ",") -> list[str]:
    """Items of a ``sep``-separated list; a ``sep`` inside parentheses does not split
    (``y[k-1];bw(y[k-1];0.5,0.3)`` is two terms)."""
    items, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += (ch == "(") - (ch == ")")
        if ch == sep and depth == 0:
            items.append(text[start:i].strip())
            start = i + 1
    items.append(text[start:].strip())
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
    from ..data import load_record

    record = load_record(path, fs=args.fs, time_column=args.time_column, columns=list(keys))
    record.check_finite()
    return record


def _load_columns(
    path: str,
    args: argparse.Namespace,
    *,
    inputs: Sequence[str],
    output: str | None,
    input_option: str = "--input",
    input_role: str = "an input",
    output_option: str = "--output",
    output_role: str = "output",
) -> Any:
    """The columns ``inputs`` then ``output`` of a data file (checked as :func:`_load`).

    A column named twice gets a message in the command's words: the output column also
    listed among the inputs, or an input listed twice (with names or 0-based indices that
    resolve to the same column).
    """
    keys = [*inputs, *([] if output is None else [output])]
    try:
        return _load(path, keys, args)
    except InputError as exc:
        if exc.argument != "columns" or "twice" not in exc.problem:
            raise
    from ..data import load_record  # a column is named twice: which, and where?

    names = [load_record(path, fs=args.fs, time_column=args.time_column,
                         columns=[k]).names[0] for k in keys]
    listed = f"({input_option} {','.join(inputs)})"
    if output is not None and names[-1] in names[:-1]:
        raise InputError(output_option, f"the {output_role} column {names[-1]!r} is also "
                                        f"listed as {input_role} {listed}")
    twice = next(n for i, n in enumerate(names) if n in names[:i])
    raise InputError(input_option, f"lists column {twice!r} twice {listed}")


_ROWS = re.compile(r"\s*([+-]?\d{1,18})?\s*:\s*([+-]?\d{1,18})?\s*")


def _parse_rows(text: str | None, option: str) -> tuple[int | None, int | None] | None:
    """``START:STOP`` as Python slice bounds (either may be empty; negative: from the end)."""
    if text is None:
        return None
    m = _ROWS.fullmatch(text)
    if m is None:
        raise InputError(option, f"must be START:STOP (0-based rows, STOP excluded; either "
                                 f"may be left out, negative counts from the end), got "
                                 f"{text!r}")
    start, stop = (None if g is None else int(g) for g in m.groups())
    return start, stop


def _select_rows(record: Any, bounds: tuple[int | None, int | None] | None, option: str,
                 *, min_rows: int = 2) -> tuple[Any, list[int]]:
    """The rows ``START:STOP`` of a record and their resolved ``[start, stop)``."""
    n = record.n_samples
    if bounds is None:
        return record, [0, n]
    lo, hi, _ = slice(*bounds).indices(n)
    spec = ":".join("" if b is None else str(b) for b in bounds)
    if hi <= lo:
        raise InputError(option, f"{spec} selects no rows of {record.source} ({n} rows)")
    if hi - lo < min_rows:
        raise InputError(option, f"{spec} selects {hi - lo} row(s) of {record.source}; at "
                                 f"least {min_rows} are needed")
    from ..data import Record

    def cut(a: Any) -> Any:
        return None if a is None else a[lo:hi]

    sub = Record({k: c[lo:hi] for k, c in record.columns.items()}, fs=record.fs,
                 time=cut(record.time), source=record.source,
                 line_numbers=cut(record.line_numbers))
    return sub, [lo, hi]


def _add_rows(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--rows", metavar="START:STOP",
                   help=f"use only rows START..STOP-1 of the data {what} (0-based; either "
                        "end may be left out; negative counts from the end: --rows=-1000:)")


def _model_fs(model: Any, record: Any, ui: _UI) -> float | None:
    """The sample rate of a run: the data's (``--fs``, time column, file), else the model's.

    A rate that differs from the one the model was identified at is used, with a warning
    (the model's dynamics are per sample, so only the time axis changes).
    """
    recorded = model.metadata.get("fs")
    if isinstance(recorded, bool) or not isinstance(recorded, (int, float)) or not (
            math.isfinite(recorded) and recorded > 0):
        recorded = None
    if record.fs is None:
        return None if recorded is None else float(recorded)
    if recorded is not None and not math.isclose(record.fs, recorded, rel_tol=1e-9):
        ui.warn(f"the data's sample rate is {record.fs:g} Hz but the model was identified "
                f"at {recorded:g} Hz; using {record.fs:g} Hz")
    return record.fs


def _stack(record: Any, names: Sequence[str]) -> Any:
    import numpy as np

    return np.column_stack([record.columns[n] for n in names])


def _load_model(path: str) -> Any:
    from ..narx.model import PolynomialNARX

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
