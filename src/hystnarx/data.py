"""Reading users' own measurements: CSV / text, NPZ and MATLAB (v5 and v7.3) files.

A measurement is read into a :class:`Record`: named 1-D float64 columns of equal length, an
optional sample rate ``fs`` (Hz) and time vector, and the path it came from. The records
feed identification (the input ``x1`` and output ``y`` of eq. 3–4 of the paper) and the
inverse compensator (the reference ``y_ref`` of eq. 16).

Formats, chosen by the file's extension:

``.csv``, ``.txt``, ``.tsv``
    Text tables. The delimiter is the first of tab, ``;``, ``,`` found on the first
    non-comment line, else any run of whitespace (or pass ``delimiter=``). When the
    delimiter is not ``,`` and the data has commas but no points, commas are read as
    decimal separators (``1,5;2,25``). The first row is a header when one of its cells is not
    a number; without a header the columns are named ``col0``, ``col1``, …. Lines starting
    with ``#`` are comments, except that a comment ``# fs = 800 Hz`` declares the sample
    rate (:func:`save_columns` writes one). Empty cells read as NaN.
``.npz``
    NumPy archives, one column per array (read with ``allow_pickle=False``).
``.mat``
    MATLAB v4/v5/v7 files through :func:`scipy.io.loadmat`, and v7.3 (HDF5) files through
    h5py (the optional extra ``hystnarx[mat73]``). Row and column vectors are flattened.

In NPZ and MAT files a scalar variable named ``fs`` (any case) declares the sample rate.
Every failure is a :class:`~hystnarx.errors.DataFileError` (the file is unreadable or lacks
what was asked) or an :class:`~hystnarx.errors.InputError` (a bad argument), with a one-line
message that starts with the file's path.
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ._fileio import atomic_write
from ._validation import as_signal, check_same_length, check_scalar
from .errors import DataFileError, InputError

__all__ = ["TIME_TOLERANCE", "Record", "load_record", "load_signals", "save_columns"]

#: Relative tolerance on the sample period: a time column is uniform when every step is within
#: this fraction of the median step, and two sample rates agree when they differ by less.
TIME_TOLERANCE = 0.01

TEXT_EXTENSIONS = (".csv", ".txt", ".tsv")
_EXTENSIONS = (*TEXT_EXTENSIONS, ".npz", ".mat")
_DELIMITERS = {",": ",", ";": ";", "\t": "\t", "tab": "\t", " ": " ", "whitespace": " "}
_DELIMITER_NAMES = {",": "comma", ";": "semicolon", "\t": "tab", " ": "whitespace"}
_FS_COMMENT = re.compile(r"#\s*fs\s*[=:]\s*([-+0-9.eE]+)\s*(?:hz)?\s*$", re.IGNORECASE)
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"

Key = str | int


def _fail(source: str | Path, problem: str) -> DataFileError:
    """A ``DataFileError`` whose message is ``"<source>: <problem>"`` on one line."""
    return DataFileError(f"{source}: {' '.join(str(problem).split())}")


def _listing(names: Sequence[str], limit: int = 20) -> str:
    if not names:
        return "none"
    more = f", … ({len(names)} in all)" if len(names) > limit else ""
    return ", ".join(repr(n) for n in names[:limit]) + more


def _resolve(names: Sequence[str], key: Any, source: str, what: str = "column") -> str:
    """Map a name, an integer index or a string of digits to one of ``names``."""
    if isinstance(key, str) and key in names:
        return key
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        index: int | None = int(key)
    elif isinstance(key, str):
        index = int(key) if key.strip().isdigit() else None
    else:
        raise InputError(what, f"must be a name or an integer index, got {key!r}")
    if index is not None and -len(names) <= index < len(names):
        return names[index]
    raise _fail(source, f"no {what} {key!r} (available: {_listing(names)})")


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=np.float64, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False, repr=False)
class Record:
    """A measurement: named 1-D float64 columns of equal length, with its sample rate.

    Parameters
    ----------
    columns : mapping of str to array_like
        The signals, in order (e.g. ``{"u": ..., "y": ...}``; volts, newtons, … as recorded).
        Stored as read-only float64 copies in a read-only mapping.
    fs : float or None
        Sample rate in Hz, ``1 / Ts``; None when unknown.
    time : array_like or None
        Sample instants in seconds, as read from the file's time column.
    source : str
        Where the data came from (the file path); used in error messages.
    line_numbers : array_like of int or None
        For text files, the 1-based line of the file holding each sample.

    Raises
    ------
    InputError
        Columns missing, not 1-D or of different lengths; ``fs`` not positive.
    """

    columns: Mapping[str, np.ndarray]
    fs: float | None = None
    time: np.ndarray | None = None
    source: str = "<memory>"
    line_numbers: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.columns, Mapping) or not self.columns:
            raise InputError("columns", "needs at least one named column")
        cols = {}
        for name, values in self.columns.items():
            if not isinstance(name, str) or not name:
                raise InputError("columns", f"names must be non-empty strings, got {name!r}")
            cols[name] = _readonly(as_signal(values, name, min_length=0, allow_nonfinite=True))
        n = check_same_length(**cols)
        object.__setattr__(self, "columns", MappingProxyType(cols))
        if self.fs is not None:
            object.__setattr__(self, "fs", check_scalar(self.fs, "fs", positive=True))
        if self.time is not None:
            time = _readonly(as_signal(self.time, "time", min_length=0, allow_nonfinite=True))
            if time.size != n:
                raise InputError("time", f"has {time.size} samples but the columns have {n}")
            object.__setattr__(self, "time", time)
        if self.line_numbers is not None:
            lines = np.array(self.line_numbers, dtype=np.int64)
            if lines.shape != (n,):
                raise InputError("line_numbers", f"must have shape ({n},), got {lines.shape}")
            lines.setflags(write=False)
            object.__setattr__(self, "line_numbers", lines)
        object.__setattr__(self, "source", str(self.source))

    @property
    def names(self) -> list[str]:
        """Column names, in order."""
        return list(self.columns)

    @property
    def n_samples(self) -> int:
        """Number of samples N (the common length of the columns)."""
        return len(next(iter(self.columns.values())))

    def column(self, key: Key) -> np.ndarray:
        """One column (read-only), by name, by integer index or by a string of digits (``"0"``).

        Raises
        ------
        DataFileError
            No such column; the message lists the available ones.
        """
        return self.columns[_resolve(self.names, key, self.source)]

    def select(self, *keys: Key) -> Record:
        """A record with only the given columns (names or indices), in the given order."""
        names = [_resolve(self.names, k, self.source) for k in keys]
        if len(set(names)) != len(names):
            raise InputError("columns", f"lists a column twice ({_listing(names)})")
        return Record(
            {n: self.columns[n] for n in names},
            fs=self.fs,
            time=self.time,
            source=self.source,
            line_numbers=self.line_numbers,
        )

    def check_finite(self, *keys: Key) -> None:
        """Raise ``DataFileError`` at the first NaN or infinite sample of the given columns.

        With no ``keys``, every column is checked. The message names the column and, for
        text files, the 1-based line of the file (else the 0-based sample index).
        """
        names = [_resolve(self.names, k, self.source) for k in keys] or self.names
        first_bad = {}
        for name in names:
            bad = ~np.isfinite(self.columns[name])
            if bad.any():
                first_bad[name] = int(np.argmax(bad))
        if first_bad:
            name = min(first_bad, key=first_bad.__getitem__)  # the earliest bad row
            k = first_bad[name]
            what = "an infinite value" if np.isinf(self.columns[name][k]) else "NaN"
            if self.line_numbers is not None:
                where = f"line {self.line_numbers[k]} (sample {k})"
                what = "an empty cell or NaN" if what == "NaN" else what
            else:
                where = f"sample {k}"
            raise _fail(self.source, f"column {name!r} has {what} at {where}")

    def to_csv(self, path: str | Path) -> Path:
        """Write the record as CSV (atomically), the time column first as ``time``.

        The sample rate is written as a ``# fs = … Hz`` comment that :func:`load_record`
        reads back. NaN are written as ``nan``.
        """
        columns: dict[str, np.ndarray] = {}
        if self.time is not None:
            if "time" in self.columns:
                raise InputError("time", "cannot be written: the record has a column 'time'")
            columns["time"] = self.time
        columns.update(self.columns)
        return save_columns(path, columns, fs=self.fs, allow_nonfinite=True)

    def __repr__(self) -> str:
        fs = "None" if self.fs is None else f"{self.fs:g}"
        return (
            f"Record(source={self.source!r}, names={self.names}, n_samples={self.n_samples}, "
            f"fs={fs}{', time=...' if self.time is not None else ''})"
        )


class _Table(NamedTuple):
    """What a format reader hands to :func:`_assemble`."""

    names: list[str]  # everything the file holds, in order
    default: list[str]  # what to load when no columns are asked for
    fetch: Callable[[str], np.ndarray]  # one column as 1-D float64; raises DataFileError
    what: str  # "column" or "variable", for messages
    declared_fs: float | None = None
    line_numbers: np.ndarray | None = None


# ----------------------------------------------------------------------------- text files


def _decode(path: Path, raw: bytes) -> str:
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        return raw.decode("utf-16")
    if b"\x00" in raw:
        raise _fail(path, "is a binary file, not a text table")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _sniff(line: str) -> str:
    for delim in ("\t", ";", ","):
        if delim in line:
            return delim
    return " "


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _parse_column(path: Path, cells: list[str], name: str, lines: np.ndarray) -> np.ndarray:
    values = [c if c else "nan" for c in cells]
    try:
        return np.array(values, dtype=np.float64)
    except ValueError:
        for k, c in enumerate(values):
            if not _is_number(c):
                raise _fail(
                    path, f"line {lines[k]}, column {name!r}: cannot read {c!r} as a number"
                ) from None
        raise  # pragma: no cover - numpy refused a value float() accepts


def _split(path: Path, texts: list[str], delim: str) -> list[list[str]]:
    """Split lines into stripped cells (``" "`` means any run of whitespace)."""
    if delim == " ":
        return [line.split() for line in texts]
    try:
        return [[c.strip() for c in row] for row in csv.reader(texts, delimiter=delim)]
    except csv.Error as exc:
        raise _fail(path, f"is not a valid delimited table ({exc})") from None


def _read_text(path: Path, raw: bytes, delimiter: str | None) -> _Table:
    declared = None
    kept: list[tuple[int, str]] = []
    for number, line in enumerate(_decode(path, raw).splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            match = _FS_COMMENT.match(stripped)
            if match and declared is None:
                declared = _declared_fs(path, match.group(1), "the '# fs' comment")
            continue
        kept.append((number, line))
    if not kept:
        raise _fail(path, "contains no data (only comments or blank lines)")
    delim = delimiter or _sniff(kept[0][1])
    texts = [line for _, line in kept]
    lines = np.array([number for number, _ in kept], dtype=np.int64)
    later = texts[1:]
    decimal_comma = (
        delim != "," and any("," in t for t in later) and not any("." in t for t in later)
    )
    first = _split(path, texts[:1], delim)[0]
    numeric = [c.replace(",", ".") for c in first] if decimal_comma else first
    header = any(cell and not _is_number(cell) for cell in numeric)
    if header:
        names = [cell or f"col{j}" for j, cell in enumerate(first)]
        texts, lines = later, lines[1:]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise _fail(path, f"the header names {_listing(duplicates)} more than once")
        if not texts:
            raise _fail(path, "has a header but no data rows")
    else:
        names = [f"col{j}" for j in range(len(first))]
    if decimal_comma:  # "1,5;2,25"
        texts = [t.replace(",", ".") for t in texts]
    try:  # fast path: a clean numeric table
        table = np.loadtxt(
            texts, delimiter=None if delim == " " else delim, comments=None, quotechar='"', ndmin=2
        )
    except ValueError:
        table = None
    if table is not None and table.shape == (len(texts), len(names)):

        def fetch(name: str) -> np.ndarray:
            return table[:, names.index(name)]

    else:  # slow path: find the exact cell at fault
        rows = _split(path, texts, delim)
        reference = "the header" if header else f"line {lines[0]}"
        for row, number in zip(rows, lines, strict=True):
            if len(row) != len(names):
                raise _fail(
                    path,
                    f"line {number} has {len(row)} fields but {reference} has {len(names)} "
                    f"({_DELIMITER_NAMES[delim]}-delimited; pass delimiter= if that is wrong)",
                )

        def fetch(name: str) -> np.ndarray:
            j = names.index(name)
            return _parse_column(path, [row[j] for row in rows], name, lines)

    return _Table(names, names, fetch, "column", declared, lines)


# ------------------------------------------------------------------------ NPZ / MAT files


def _declared_fs(path: Path, value: Any, what: str) -> float:
    try:
        fs = float(np.asarray(value, dtype=np.float64).reshape(-1)[0])
    except (TypeError, ValueError, IndexError):
        fs = float("nan")
    if not np.isfinite(fs) or fs <= 0:
        raise _fail(path, f"{what} declares an invalid sample rate {value!r}")
    return fs


_NON_NUMERIC = {
    "U": "text",
    "S": "text",
    "O": "a cell array or object",
    "V": "a struct",
    "c": "complex",
    "M": "dates",
    "m": "durations",
}


def _vector(path: Path, name: str, value: Any, *, strict: bool) -> np.ndarray | None:
    """``value`` as a 1-D float64 vector; None (or an error when ``strict``) if it is not one."""
    if isinstance(value, str):  # a description of something unreadable
        problem = value
    elif value.dtype.kind not in "biuf":
        problem = f"is not numeric ({_NON_NUMERIC.get(value.dtype.kind, str(value.dtype))})"
    elif sum(s > 1 for s in value.shape) > 1:
        problem = f"has shape {value.shape}; expected a vector"
    elif not strict and value.size < 2:  # scalars are parameters, not signals
        problem = "is a scalar"
    else:
        return np.ascontiguousarray(value, dtype=np.float64).reshape(-1)
    if strict:
        raise _fail(path, f"variable {name!r} {problem}")
    return None


def _vector_table(path: Path, raw: dict[str, Any]) -> _Table:
    declared = None
    for name, value in raw.items():
        if name.lower() == "fs" and not isinstance(value, str) and np.size(value) == 1:
            declared = _declared_fs(path, value, f"variable {name!r}")
    names = list(raw)
    default = [n for n in names if _vector(path, n, raw[n], strict=False) is not None]
    return _Table(
        names, default, lambda n: _vector(path, n, raw[n], strict=True), "variable", declared
    )


def _read_npz(path: Path) -> _Table:
    try:
        archive = np.load(path, allow_pickle=False)
    except Exception as exc:  # numpy raises many kinds on a corrupt archive
        # numpy's own text may advise loading pickles "unsafely": never passed on
        why = ("it holds pickled Python objects, which are never read" if "pickle" in str(exc)
               else "empty, truncated or not NumPy data")
        raise _fail(path, f"is not a readable NPZ archive ({why})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise _fail(path, "holds a single .npy array, not an .npz archive of named arrays")
    raw: dict[str, Any] = {}
    with archive:
        for key in archive.files:
            try:
                raw[key] = archive[key]
            except ValueError:
                raw[key] = "holds Python objects, which are never read"
            except Exception as exc:
                raise _fail(path, f"array {key!r} is unreadable ({exc})") from None
    if not raw:
        raise _fail(path, "contains no arrays")
    return _vector_table(path, raw)


def _read_mat(path: Path, raw_bytes: bytes) -> _Table:
    if _HDF5_SIGNATURE in (raw_bytes[:8], raw_bytes[512:520]):
        return _read_mat73(path)
    import scipy.io

    try:
        contents = scipy.io.loadmat(path)
    except Exception as exc:  # scipy raises ValueError, TypeError, MatReadError, zlib.error…
        raise _fail(path, f"is not a readable MATLAB file ({type(exc).__name__}: {exc})") from None
    raw = {k: v for k, v in contents.items() if not k.startswith("__")}
    if not raw:
        raise _fail(path, "contains no variables")
    return _vector_table(path, raw)


def _read_mat73(path: Path) -> _Table:
    try:
        import h5py
    except ImportError:
        raise _fail(
            path, "is a MATLAB v7.3 (HDF5) file; reading it needs h5py: pip install hystnarx[mat73]"
        ) from None
    raw: dict[str, Any] = {}
    try:
        with h5py.File(path, "r") as fh:
            for name, obj in fh.items():
                if name.startswith("#"):  # MATLAB's #refs# and #subsystem# groups
                    continue
                if not isinstance(obj, h5py.Dataset):
                    raw[name] = "is not numeric (a struct or group)"
                    continue
                matlab_class = obj.attrs.get("MATLAB_class", b"")
                if isinstance(matlab_class, bytes):
                    matlab_class = matlab_class.decode("ascii", "replace")
                if matlab_class in ("char", "cell", "struct"):
                    raw[name] = f"is not numeric ({matlab_class})"
                elif obj.attrs.get("MATLAB_empty", 0):
                    raw[name] = np.empty(0)
                else:
                    raw[name] = np.asarray(obj[()])
    except OSError as exc:
        raise _fail(path, f"is not a readable MATLAB v7.3 / HDF5 file ({exc})") from None
    if not raw:
        raise _fail(path, "contains no variables")
    return _vector_table(path, raw)


# ------------------------------------------------------------------------------ assembly


def _keys(value: Any, name: str) -> list[Key] | None:
    if value is None:
        return None
    keys = [value] if isinstance(value, (str, int, np.integer)) else list(value)
    if not keys:
        raise InputError(name, "must name at least one column")
    return keys


def _fs_from_time(source: str, time: np.ndarray, name: str, lines: np.ndarray | None) -> float:
    """Sample rate 1 / median(Δt) of a time column in seconds, after checking it is uniform."""

    def where(k: int) -> str:
        return f"line {lines[k]}" if lines is not None else f"sample {k}"

    if time.size < 2:
        raise _fail(source, f"time column {name!r} needs at least 2 samples to give a rate")
    if not np.isfinite(time).all():
        k = int(np.argmax(~np.isfinite(time)))
        raise _fail(source, f"time column {name!r} has a non-finite value at {where(k)}")
    dt = np.diff(time)
    if (dt <= 0).any():
        k = int(np.argmax(dt <= 0)) + 1
        raise _fail(source, f"time column {name!r} is not strictly increasing at {where(k)}")
    step = float(np.median(dt))
    deviation = np.abs(dt - step)
    if deviation.max() > TIME_TOLERANCE * step:
        k = int(np.argmax(deviation)) + 1
        raise _fail(
            source,
            f"time column {name!r} is not uniformly sampled: the step at {where(k)} is "
            f"{dt[k - 1]:.6g} s against a median of {step:.6g} s (more than "
            f"{TIME_TOLERANCE:.0%} apart); resample the data or give fs instead",
        )
    return 1.0 / step


def _sample_rate(
    source: str,
    fs: float | None,
    time: np.ndarray | None,
    time_name: str | None,
    declared: float | None,
    lines: np.ndarray | None,
) -> float | None:
    """Reconcile the sample rate given, implied by the time column and declared by the file."""
    candidates = []
    if fs is not None:
        candidates.append((fs, f"fs={fs:g} Hz was given"))
    if declared is not None:
        candidates.append((declared, f"the file declares fs = {declared:g} Hz"))
    if time is not None:
        implied = _fs_from_time(source, time, time_name, lines)
        candidates.append((implied, f"the time column {time_name!r} implies {implied:.6g} Hz"))
    for value, text in candidates[1:]:
        if abs(value - candidates[0][0]) > TIME_TOLERANCE * candidates[0][0]:
            raise _fail(source, f"inconsistent sample rates: {candidates[0][1]} but {text}")
    return candidates[0][0] if candidates else None


def _open(path: str | Path) -> tuple[Path, bytes]:
    """Check that ``path`` is a readable file of a known format; return it and its bytes."""
    try:
        p = Path(path)
    except TypeError:
        raise InputError("path", f"must be a file path, got {type(path).__name__}") from None
    if p.is_dir():
        raise _fail(p, "is a folder, not a file")
    if not p.exists():
        raise _fail(p, "no such file")
    if p.suffix.lower() not in _EXTENSIONS:
        kind = repr(p.suffix) if p.suffix else "(no extension)"
        raise _fail(p, f"unsupported file type {kind}; expected one of {', '.join(_EXTENSIONS)}")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise _fail(p, f"cannot be read ({exc.strerror or exc})") from None
    if not raw.strip():
        raise _fail(p, "is empty")
    return p, raw


def load_record(
    path: str | Path,
    *,
    fs: float | None = None,
    time_column: Key | None = None,
    columns: Key | Sequence[Key] | None = None,
    delimiter: str | None = None,
    variables: Key | Sequence[Key] | None = None,
) -> Record:
    """Read a measurement file into a :class:`Record`.

    Parameters
    ----------
    path : str or Path
        A ``.csv``, ``.txt``, ``.tsv``, ``.npz`` or ``.mat`` file (see the module docstring).
    fs : float, optional
        Sample rate in Hz. When the file also has a time column or declares a rate, they must
        agree within :data:`TIME_TOLERANCE`.
    time_column : str or int, optional
        Column (or variable) holding the sample instants in seconds. It must be strictly
        increasing and uniform within :data:`TIME_TOLERANCE`; it gives ``fs = 1 / median(Δt)``
        and is stored as ``Record.time``, not among the columns.
    columns : str, int or sequence of them, optional
        The columns to keep, by name or 0-based index (counted in the file, time column
        included), in this order. Default: every column except the time column (for NPZ /
        MAT: every numeric vector).
    delimiter : {",", ";", "\\t", "tab", " ", "whitespace"}, optional
        Text files only; detected when omitted.
    variables : str, int or sequence of them, optional
        NPZ / MAT files only: the variables to read; a synonym of ``columns``.

    Returns
    -------
    Record

    Raises
    ------
    DataFileError
        The file is missing, a folder, empty, of an unknown type or unreadable; a cell is not
        a number (line and column named); an asked column or variable is missing (the
        available ones listed); columns differ in length; the time column is not uniform or
        the sample rates disagree.
    InputError
        A bad argument (``fs`` not positive, an unknown delimiter, …).
    """
    p, raw = _open(path)
    source = str(p)
    if fs is not None:
        fs = check_scalar(fs, "fs", positive=True)
    if p.suffix.lower() in TEXT_EXTENSIONS:
        if variables is not None:
            raise InputError("variables", "applies to .npz and .mat files; use columns")
        if delimiter is not None and delimiter not in _DELIMITERS:
            raise InputError("delimiter", f"must be one of {', '.join(map(repr, _DELIMITERS))}")
        table = _read_text(p, raw, None if delimiter is None else _DELIMITERS[delimiter])
    else:
        if delimiter is not None:
            raise InputError("delimiter", "applies to text files only")
        if variables is not None:
            if columns is not None:
                raise InputError("variables", "give either columns or variables, not both")
            columns = variables
        table = _read_npz(p) if p.suffix.lower() == ".npz" else _read_mat(p, raw)
    return _assemble(source, table, fs, time_column, _keys(columns, "columns"))


def _assemble(
    source: str,
    table: _Table,
    fs: float | None,
    time_column: Key | None,
    columns: list[Key] | None,
) -> Record:
    time_name = None
    if time_column is not None:
        time_name = _resolve(table.names, time_column, source, table.what)
    if columns is None:
        chosen = [n for n in table.default if n != time_name]
    else:
        chosen = [_resolve(table.names, k, source, table.what) for k in columns]
        if len(set(chosen)) != len(chosen):
            raise InputError("columns", f"lists a {table.what} twice ({_listing(chosen)})")
    if not chosen and time_name is not None:
        raise _fail(source, f"has no {table.what} besides the time column {time_name!r}")
    if not chosen:
        raise _fail(source, f"contains no numeric vector (found: {_listing(table.names)})")
    arrays = {n: table.fetch(n) for n in chosen}
    time = None if time_name is None else table.fetch(time_name)
    lengths = {n: a.size for n, a in arrays.items()}
    if time is not None:
        lengths[time_name] = time.size
    if len(set(lengths.values())) > 1:
        listed = ", ".join(f"{n}: {k}" for n, k in lengths.items())
        hint = f"; choose {table.what}s with the same length" if columns is None else ""
        raise _fail(source, f"{table.what}s have different lengths ({listed}){hint}")
    if not next(iter(lengths.values())):
        raise _fail(source, f"has no samples ({table.what} {chosen[0]!r} is empty)")
    rate = _sample_rate(source, fs, time, time_name, table.declared_fs, table.line_numbers)
    return Record(arrays, fs=rate, time=time, source=source, line_numbers=table.line_numbers)


def load_signals(
    path: str | Path,
    names: Key | Sequence[Key],
    *,
    fs: float | None = None,
    time_column: Key | None = None,
    delimiter: str | None = None,
    min_length: int = 1,
) -> tuple[np.ndarray, ...]:
    """Read the named columns of a measurement file, checked ready for use.

    Parameters
    ----------
    path : str or Path
        As for :func:`load_record`.
    names : str, int or sequence of them
        The columns (or MAT / NPZ variables) wanted, e.g. ``["u", "y"]`` for the input
        ``x1`` and output ``y`` of eq. 3.
    fs, time_column, delimiter
        As for :func:`load_record` (they validate the file; use :func:`load_record` to get
        ``Record.fs``).
    min_length : int
        Least number of samples accepted.

    Returns
    -------
    tuple of ndarray
        One read-only 1-D float64 array per name, in order, all of the same length.

    Raises
    ------
    DataFileError
        As for :func:`load_record`; also a NaN, empty or infinite cell in a wanted column
        (its column and line named) or fewer than ``min_length`` samples.
    """
    min_length = check_scalar(min_length, "min_length", integer=True, low=1)
    record = load_record(path, fs=fs, time_column=time_column, columns=names, delimiter=delimiter)
    record.check_finite()
    if record.n_samples < min_length:
        n = record.n_samples
        raise _fail(record.source, f"has {n} samples; at least {min_length} are needed")
    return tuple(record.columns.values())


def _spreadsheet_safe(name: str) -> str:
    """A header cell a spreadsheet will not run as a formula: ``'`` before = + - @ tab CR."""
    return "'" + name if name[:1] in ("=", "+", "-", "@", "\t", "\r") else name


def save_columns(
    path: str | Path,
    columns: Mapping[str, ArrayLike],
    *,
    fs: float | None = None,
    allow_nonfinite: bool = False,
) -> Path:
    """Write columns to a CSV file with a header, atomically (temporary file + rename).

    Numbers are written in the shortest form that reads back to the same float64, so
    ``load_record`` returns exactly the saved values.

    Parameters
    ----------
    path : str or Path
        Output file; its folder must exist.
    columns : mapping of str to array_like
        Column name → 1-D signal, all of the same length (e.g. ``{"u": u}`` for the
        compensated input x1 of eq. 16). Names may not look like numbers, or the header
        would read back as data. A name starting with ``=``, ``+``, ``-``, ``@``, a tab or a
        carriage return is written with a leading ``'`` so that spreadsheets do not run it
        as a formula.
    fs : float, optional
        Sample rate in Hz, written as a ``# fs = … Hz`` first line.
    allow_nonfinite : bool
        Write NaN / inf as ``nan`` / ``inf`` instead of refusing them.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    InputError
        No columns, a bad name, columns of different lengths or with NaN, ``fs`` not
        positive, or an output folder that does not exist.
    """
    if not isinstance(columns, Mapping) or not columns:
        raise InputError("columns", "needs at least one named column")
    arrays = {}
    for name, values in columns.items():
        if not isinstance(name, str) or not name.strip() or any(c in name for c in "\r\n"):
            raise InputError("columns", f"invalid column name {name!r}")
        if _is_number(name) or name.lstrip().startswith("#"):
            raise InputError("columns", f"column name {name!r} would not read back as a header")
        arrays[name] = as_signal(values, name, allow_nonfinite=allow_nonfinite)
    check_same_length(**arrays)
    if fs is not None:
        fs = check_scalar(fs, "fs", positive=True)
    header = io.StringIO()
    csv.writer(header, lineterminator="\n").writerow(_spreadsheet_safe(n) for n in arrays)
    rows = np.column_stack(list(arrays.values())).tolist()
    with atomic_write(path) as fh:
        if fs is not None:
            fh.write(f"# fs = {fs!r} Hz\n")
        fh.write(header.getvalue())
        fh.write("\n".join(",".join(map(repr, row)) for row in rows))
        fh.write("\n")
    return Path(path)
