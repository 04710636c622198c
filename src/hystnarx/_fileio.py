"""Atomic file output: write to a temporary file beside the target, then rename.

No command leaves a half-written file behind, whatever fails in between: a file is written
to ``.NAME.xxxx.tmp`` beside its target and renamed onto it (:func:`atomic_write`); a folder
of files is written into ``.NAME.xxxx.tmp/`` and swapped in whole (:func:`atomic_directory`).
The temporaries being written are listed so that a signal handler can remove them before
the process exits (:func:`remove_temporaries`). Existing special files (devices, pipes) are
never replaced: character devices and pipes are written in place, others refused.

JSON files are read by :func:`read_json` with limits on size and nesting depth, and with
non-finite numbers (``NaN``, ``Infinity``, ``1e400``) and huge integers refused.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import stat
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO

from .errors import InputError, ModelFileError

#: Largest JSON file :func:`read_json` reads (bytes).
MAX_JSON_BYTES = 256 * 2**20
#: Deepest nesting of arrays and objects :func:`read_json` accepts.
MAX_JSON_DEPTH = 64
#: Most digits of a JSON integer :func:`read_json` accepts (beyond, no float holds it).
MAX_JSON_INT_DIGITS = 308

# Temporary files and folders being written right now (removed by remove_temporaries()).
_TEMPORARIES: dict[str, None] = {}
_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                 if hasattr(signal, n))


def remove_temporaries() -> None:
    """Remove every temporary file or folder an atomic write has not yet renamed.

    Safe to call from a signal handler just before ``os._exit``: what it removes was never
    visible under its final name.
    """
    for tmp in list(_TEMPORARIES):
        if os.path.isdir(tmp) and not os.path.islink(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        _TEMPORARIES.pop(tmp, None)


@contextlib.contextmanager
def _registered(tmp: str) -> Iterator[None]:
    _TEMPORARIES[tmp] = None
    try:
        yield
    finally:
        _TEMPORARIES.pop(tmp, None)


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold SIGINT / SIGTERM / SIGHUP until the block ends (renames that must not be split)."""
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None:  # pragma: no cover - not POSIX
        yield
        return
    old = mask(signal.SIG_BLOCK, _SIGNALS)
    try:
        yield
    finally:
        mask(signal.SIG_SETMASK, old)


def _existing_kind(p: Path, name: str) -> str | None:
    """``None`` (absent), ``"file"`` (regular) or ``"stream"`` (char device / pipe: write in
    place); any other existing non-regular file is refused."""
    try:
        st = os.stat(p)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise InputError(name, f"cannot use {str(p)!r} ({exc.strerror or exc})") from None
    if stat.S_ISREG(st.st_mode):
        return "file"
    if stat.S_ISDIR(st.st_mode):
        raise InputError(name, f"{str(p)!r} is a folder, not a file")
    if stat.S_ISCHR(st.st_mode) or stat.S_ISFIFO(st.st_mode):
        return "stream"
    raise InputError(name, f"{str(p)!r} is a special file (not a regular file); refusing to "
                           "replace it")


def _umask() -> int:
    # mkstemp creates files readable by the owner only; outputs get the usual permissions.
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_output_path(path: str | os.PathLike, name: str = "output") -> Path:
    """Return ``path`` as a ``Path`` after checking that its folder exists."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(name, f"folder {str(parent)!r} does not exist")
    _existing_kind(p, name)
    return p


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike, mode: str = "w", *, name: str = "output", encoding: str | None = None
) -> Iterator[IO]:
    """Open a temporary file for writing; on success rename it onto ``path``.

    On any exception the temporary file is removed and ``path`` is left untouched. A
    symbolic link is followed (the file it points to is replaced, the link kept). An existing
    character device or pipe (``/dev/null``, ``/dev/stdout``) is written in place, never
    replaced; another special file raises ``InputError``.
    """
    target = check_output_path(path, name)
    if target.is_symlink():
        target = Path(os.path.realpath(target))
    if "b" not in mode and encoding is None:
        encoding = "utf-8"
    if _existing_kind(target, name) == "stream":
        with _named_errors(target, None), open(target, mode, encoding=encoding) as fh:
            yield fh
        return
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent or ".")
    with _registered(tmp):
        try:
            with _named_errors(target, tmp):
                with os.fdopen(fd, mode, encoding=encoding) as fh:
                    yield fh
                os.chmod(tmp, 0o666 & ~_umask())
                with signals_deferred():
                    os.replace(tmp, target)
                    _TEMPORARIES.pop(tmp, None)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise


@contextlib.contextmanager
def _named_errors(target: Path, tmp: str | None) -> Iterator[None]:
    """An OS error while writing (disk full, …) names the output file, not a temporary."""
    try:
        yield
    except OSError as exc:
        if exc.filename is None or (tmp is not None and str(exc.filename) == tmp):
            raise OSError(exc.errno, exc.strerror or str(exc), str(target)) from None
        raise


def check_output_folder(
    path: str | os.PathLike, name: str = "output", *, replace_if: tuple[str, ...] = ()
) -> Path:
    """Check that :func:`atomic_directory` may create or replace the folder ``path``.

    Its parent must exist; an existing ``path`` must be a folder (not a link) that is empty
    or holds one of the names ``replace_if``. Raises ``InputError`` naming ``name``.
    """
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(name, f"folder {str(parent)!r} does not exist")
    if target.resolve() == Path.cwd().resolve() or target.name in ("", ".", ".."):
        raise InputError(name, f"{str(target)!r} is the current or a parent folder; give a "
                               "folder name")
    if target.exists() or target.is_symlink():
        if target.is_symlink() or not target.is_dir():
            raise InputError(name, f"{str(target)!r} exists and is not a folder")
        if any(target.iterdir()) and not any((target / n).exists() for n in replace_if):
            what = f" (it holds no {' or '.join(replace_if)})" if replace_if else ""
            raise InputError(name, f"{str(target)!r} is a folder that is not empty{what}; "
                                   "refusing to replace it")
    return target


@contextlib.contextmanager
def atomic_directory(
    path: str | os.PathLike, *, name: str = "output", replace_if: tuple[str, ...] = ()
) -> Iterator[Path]:
    """Yield a temporary sibling folder; on success swap it in as ``path``, whole.

    The folder's files are written into ``.NAME.xxxx.tmp/`` beside ``path``; when the block
    ends without an exception it is renamed onto ``path`` (an existing folder there is moved
    aside first and removed after the swap, so ``path`` never holds a mix of old and new
    files). On any exception, or a signal handled with :func:`remove_temporaries`, the
    temporary folder is removed and ``path`` is left as it was.

    Parameters
    ----------
    path : str or PathLike
        The folder to create or replace; its parent must exist.
    name : str
        Argument name used in error messages.
    replace_if : tuple of str
        An existing non-empty folder is replaced only if it holds one of these names (e.g. a
        previous report's ``metrics.json``); otherwise ``InputError``, so that a user's own
        folder is never swapped away. An empty folder is always replaced.
    """
    target = check_output_folder(path, name, replace_if=replace_if)
    parent = target.parent if str(target.parent) else Path(".")
    tmp = tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent)
    with _registered(tmp):
        try:
            os.chmod(tmp, 0o777 & ~_umask())
            yield Path(tmp)
            _swap_in(Path(tmp), target)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise


def _swap_in(tmp: Path, target: Path) -> None:
    old = None
    with signals_deferred():
        if target.exists():
            old = tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old",
                                   dir=target.parent if str(target.parent) else ".")
            _TEMPORARIES[old] = None
            os.replace(target, old)  # onto the empty placeholder folder
        os.replace(tmp, target)
        _TEMPORARIES.pop(str(tmp), None)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
        _TEMPORARIES.pop(old, None)


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *, name: str = "output") -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_write(path, "wb", name=name) as fh:
        fh.write(data)


def atomic_write_text(path: str | os.PathLike, text: str, *, name: str = "output") -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_write(path, "w", name=name) as fh:
        fh.write(text)


class _BadNumber(ValueError):
    pass


def _parse_constant(text: str) -> float:
    raise _BadNumber(f"{text} is not a finite number")


def _parse_float(text: str) -> float:
    import math

    value = float(text)
    if not math.isfinite(value):
        raise _BadNumber(f"{text[:20]}{'…' if len(text) > 20 else ''} is out of the range "
                         "of a float")
    return value


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_JSON_INT_DIGITS:
        raise _BadNumber(f"an integer of {len(text.lstrip('-'))} digits is too large "
                         f"(at most {MAX_JSON_INT_DIGITS})")
    return int(text)


def _depth_exceeds(data: object, limit: int) -> bool:
    stack = [(data, 1)]
    while stack:
        obj, depth = stack.pop()
        if isinstance(obj, (dict, list)):
            if depth > limit:
                return True
            stack.extend((v, depth + 1) for v in (obj.values() if isinstance(obj, dict)
                                                   else obj))
    return False


def read_json(path: str | os.PathLike) -> object:
    """Parse a JSON file; a missing, unreadable, truncated or hostile file raises
    ``ModelFileError``.

    Refused: files over :data:`MAX_JSON_BYTES`, nesting deeper than :data:`MAX_JSON_DEPTH`,
    ``NaN`` / ``Infinity`` and numbers beyond the float range (``1e400``), integers of more
    than :data:`MAX_JSON_INT_DIGITS` digits.
    """
    import json

    p = os.fspath(path)
    try:
        with open(p, encoding="utf-8") as fh:
            text = fh.read(MAX_JSON_BYTES + 1)
    except FileNotFoundError:
        raise ModelFileError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{p}: cannot read ({type(exc).__name__})") from None
    if len(text) > MAX_JSON_BYTES:
        raise ModelFileError(f"{p}: larger than {MAX_JSON_BYTES // 2**20} MiB; not read")
    try:
        data = json.loads(text, parse_constant=_parse_constant, parse_float=_parse_float,
                          parse_int=_parse_int)
    except json.JSONDecodeError as exc:
        raise ModelFileError(
            f"{p}: not valid JSON (truncated or corrupt?) at line {exc.lineno}"
        ) from None
    except _BadNumber as exc:
        raise ModelFileError(f"{p}: {exc}") from None
    except RecursionError:
        raise ModelFileError(f"{p}: nested deeper than {MAX_JSON_DEPTH} levels") from None
    if _depth_exceeds(data, MAX_JSON_DEPTH):
        raise ModelFileError(f"{p}: nested deeper than {MAX_JSON_DEPTH} levels")
    return data


def is_schema_version(value: object, expected: int) -> bool:
    """True when ``value`` is the integer ``expected`` (``true`` and ``1.0`` are not ``1``)."""
    return type(value) is int and value == expected


def write_versioned_json(
    path: str | os.PathLike,
    *,
    file_format: str,
    schema_version: int,
    key: str,
    payload: object,
    extra: Mapping[str, object] | None = None,
) -> None:
    """Write ``{format, schema_version, hystnarx_version, key: payload, **extra}`` atomically.

    ``extra`` holds further JSON fields stored beside the payload; it may not reuse the
    format's own keys (``InputError`` naming ``extra``).
    """
    import json

    from . import __version__

    data: dict[str, object] = {
        "format": file_format,
        "schema_version": schema_version,
        "hystnarx_version": __version__,
        key: payload,
    }
    clash = set(data) & set(extra or {})
    if clash:
        raise InputError("extra", f"must not set {', '.join(sorted(clash))}")
    data.update(extra or {})
    atomic_write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n", name="path")


def versioned_payload(
    data: object,
    source: str,
    *,
    file_format: str,
    schema_version: int,
    key: str,
    what: str,
    bare_ok: bool = False,
) -> object:
    """The payload of a file written by :func:`write_versioned_json`, its header checked.

    ``bare_ok``: a file without the header (the payload alone) is returned as it is.
    Raises ``ModelFileError`` for another format or an unsupported schema version.
    """
    if isinstance(data, dict) and data.get("format") == file_format:
        if not is_schema_version(data.get("schema_version"), schema_version):
            raise ModelFileError(
                f"{source}: schema version {data.get('schema_version')!r} is not supported "
                f"(this hystnarx reads version {schema_version})"
            )
        return data.get(key)
    if bare_ok:
        return data
    raise ModelFileError(f"{source}: not a {what} file (format {file_format!r})")
