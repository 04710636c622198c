"""Atomic file output: write to a temporary file beside the target, then rename.

No command leaves a half-written file behind, whatever fails in between.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO

from .errors import InputError, ModelFileError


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
    if p.is_dir():
        raise InputError(name, f"{str(p)!r} is a folder, not a file")
    return p


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike, mode: str = "w", *, name: str = "output", encoding: str | None = None
) -> Iterator[IO]:
    """Open a temporary file for writing; on success rename it onto ``path``.

    On any exception the temporary file is removed and ``path`` is left untouched.
    """
    target = check_output_path(path, name)
    if "b" not in mode and encoding is None:
        encoding = "utf-8"
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent or ".")
    try:
        with os.fdopen(fd, mode, encoding=encoding) as fh:
            yield fh
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *, name: str = "output") -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_write(path, "wb", name=name) as fh:
        fh.write(data)


def atomic_write_text(path: str | os.PathLike, text: str, *, name: str = "output") -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_write(path, "w", name=name) as fh:
        fh.write(text)


def read_json(path: str | os.PathLike) -> object:
    """Parse a JSON file; a missing, unreadable or truncated file raises ``ModelFileError``."""
    import json

    p = os.fspath(path)
    try:
        with open(p, encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise ModelFileError(f"{p}: no such file") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{p}: cannot read ({type(exc).__name__})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelFileError(
            f"{p}: not valid JSON (truncated or corrupt?) at line {exc.lineno}"
        ) from None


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
        if data.get("schema_version") != schema_version:
            raise ModelFileError(
                f"{source}: schema version {data.get('schema_version')!r} is not supported "
                f"(this hystnarx reads version {schema_version})"
            )
        return data.get(key)
    if bare_ok:
        return data
    raise ModelFileError(f"{source}: not a {what} file (format {file_format!r})")
