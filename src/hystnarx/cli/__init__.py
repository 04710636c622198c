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
  (a bug), with a hint to rerun with ``--debug``, which shows the traceback; 130 after
  SIGINT (Ctrl-C) and 143 after SIGTERM, with one line ``hystnarx: interrupted (SIGINT)``.
* Signals: SIGINT and SIGTERM are handled at the next Python instruction (a compiled kernel
  or a compilation finishes its current call first): the temporary files and folders being
  written are removed and the process ends at once (``os._exit``), so no exception unwinds
  through compiled code or compiler callbacks and no partial output is left.

This is the only module of the package that prints or exits. Heavy modules (numpy, numba,
matplotlib, …) are imported inside the commands, so ``--help`` is fast.

One module per command group (``models``, ``analyze``, ``inverse``, ``control``, ``loop``);
``_base`` holds the registry and helpers they share. Adding a command is one
``_configure_x(parser)`` function and one ``_run_x(args, ui)`` function decorated with
``_base._command`` in its group's module; ``_run_x`` returns the JSON-ready result dict and
prints its human report through ``ui.say``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import re
import signal
import sys
import threading
import warnings
from collections.abc import Iterator, Sequence

from .. import __version__
from ..errors import HystnarxError
from ._base import (
    _COMMANDS,
    _UI,
    PROG,
    CLIError,
    _describe,
    _jsonable,
)

__all__ = ["CLIError", "build_parser", "main"]

#: The command modules, imported in this order: it is the order of ``hystnarx --help``.
COMMAND_GROUPS = ("models", "analyze", "inverse", "control", "loop", "design", "sweep")
for _group in COMMAND_GROUPS:
    importlib.import_module(f".{_group}", __name__)


# ============================================================================ the parser


# Option values argparse must not take for options: negative numbers in any float spelling
# (-1e3, -.5, -inf, -nan), comma lists of them (--order -1,0) and row ranges (--rows -100:).
_NUMBER = r"(?:(?:\d+\.?\d*|\.\d+)(?:e[+-]?\d+)?|inf(?:inity)?|nan)"
_NEGATIVE_VALUE = re.compile(rf"^(?:-{_NUMBER}(?:\s*,\s*[+-]?{_NUMBER})*|-\d+:[+-]?\d*)$",
                             re.IGNORECASE)


def _accept_negative_values(parser: argparse.ArgumentParser) -> None:
    # argparse's own pattern knows only -12 and -1.5; no option of ours looks like a number
    parser._negative_number_matcher = _NEGATIVE_VALUE  # type: ignore[attr-defined]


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
        p.set_defaults(run=cmd.run, option_names=frozenset(
            s for action in p._actions for s in action.option_strings))
        _accept_negative_values(p)
    _accept_negative_values(parser)
    return parser


_HANDLED_SIGNALS = ("SIGINT", "SIGTERM")


def _exit_on_signal(owner_pid: int):
    def handler(signum: int, frame: object) -> None:
        del frame
        if os.getpid() != owner_pid:  # a forked worker: the parent reports
            os._exit(128 + signum)
        from .._fileio import remove_temporaries

        with contextlib.suppress(BaseException):
            remove_temporaries()
        with contextlib.suppress(BaseException):
            name = signal.Signals(signum).name
            os.write(2, f"{PROG}: interrupted ({name})\n".encode())
        os._exit(128 + signum)

    return handler


@contextlib.contextmanager
def _signals_end_the_run() -> Iterator[None]:
    """SIGINT / SIGTERM: remove temporaries, one line on stderr, exit 128 + signal number.

    Only in the main thread (elsewhere Python cannot install handlers); the previous handlers
    are restored afterwards, so in-process callers (tests) get theirs back. Run as the
    ``hystnarx`` process (``__main__.run``), a signal after the command's work is done is
    ignored: the results are complete and the process is only shutting down.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    handler = _exit_on_signal(os.getpid())
    previous = {}
    for name in _HANDLED_SIGNALS:
        sig = getattr(signal, name, None)
        # a signal the parent set to be ignored (a background job, nohup) stays ignored
        if sig is not None and signal.getsignal(sig) is not signal.SIG_IGN:
            previous[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, signal.SIG_IGN if getattr(old, "ends_the_process", False) else old)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (0 ok, 2 user error, 1 unexpected).

    SIGINT and SIGTERM end the process with status 130 / 143 (see the module docstring).

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).
    """
    with _signals_end_the_run():
        return _main(argv)


def _main(argv: Sequence[str] | None = None) -> int:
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

    # numpy's floating-point RuntimeWarnings ("overflow encountered in multiply") speak of
    # internals: held back, shown once each after a success, dropped when an error follows
    # (whose one line says what went wrong)
    held: dict[str, None] = {}

    def show_warning(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, RuntimeWarning) and "encountered in" in str(message):
            held[str(message)] = None
        else:
            ui.warn(f"{message}")

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show_warning
            result = args.run(args, ui)
        for message in held:
            ui.warn(f"numerical: {message}")
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except (HystnarxError, OSError) as exc:
        if debug:
            raise
        print(f"{PROG}: error: {_describe(exc, args.option_names)}", file=sys.stderr)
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
