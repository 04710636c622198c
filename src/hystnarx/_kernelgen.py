"""Compiled kernels around given step functions, cached on disk across processes.

A loop kernel calls the compiled steps of its blocks (plant, PID, compensator: a
:class:`~hystnarx.compiled.CompiledStep` each). Binding them at compile time lets numba
inline them, but a kernel made at run time around given steps (a closure) cannot be cached
on disk: every process — each worker of a sweep — compiled it again (seconds).

:func:`bound_kernel` makes the same kernel from a **template**: a plain module-level Python
function whose body calls the steps through placeholder globals. When every step is a
module-level dispatcher (importable by name, as the plants', the PID's and the inverse's
steps are), it writes a small module that imports each step under its placeholder's name
and defines the template's source under ``@njit(cache=True)``; numba caches that module's
kernel like any other, so a fresh process pays a cache load, not a compilation. Otherwise
(a step made at run time, a template whose source is not available, a cache directory that
cannot be written) the template's code is compiled with the steps bound as globals, in
memory, as before: the same code, compiled once per process.

The module's file name is a hash of its source, of the numba, numpy and Python versions and
of the size and modification time of every source file of the packages it imports steps
from (and of the template's; hystnarx's are stamped when it is imported), so editing a
step's package makes a new module, compiled afresh, instead of loading a stale kernel.
Generated modules live in ``HYSTNARX_KERNEL_DIR`` if set, else
``$NUMBA_CACHE_DIR/hystnarx-kernels``, else ``$XDG_CACHE_HOME/hystnarx/kernels``
(``~/.cache/hystnarx/kernels``); deleting the directory is always safe.
"""

from __future__ import annotations

import builtins
import dis
import functools
import hashlib
import importlib.util
import inspect
import os
import sys
import textwrap
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numba import njit

__all__ = ["bound_kernel", "kernel_dir"]

_GENERATED_PREFIX = "_hystnarx_kernel_"
_MEMO: dict[tuple, Any] = {}


def kernel_dir() -> Path:
    """The directory of the generated kernel modules (see the module docstring)."""
    explicit = os.environ.get("HYSTNARX_KERNEL_DIR")
    if explicit:
        return Path(explicit)
    numba_dir = os.environ.get("NUMBA_CACHE_DIR")
    if numba_dir:
        return Path(numba_dir) / "hystnarx-kernels"
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "hystnarx" / "kernels"


def _import_path(dispatcher: Any) -> tuple[str, str] | None:
    """``(module, name)`` under which a numba dispatcher can be imported, or None."""
    py = getattr(dispatcher, "py_func", None)
    if py is None or "<locals>" in getattr(py, "__qualname__", "<locals>"):
        return None
    module = sys.modules.get(getattr(py, "__module__", None) or "")
    if module is None or module.__name__ == "__main__" \
            or module.__name__.startswith(_GENERATED_PREFIX):
        return None
    if getattr(module, py.__name__, None) is not dispatcher:
        return None
    return module.__name__, py.__name__


@functools.cache
def _tree_stamp(root: str) -> str:
    """Path, size and modification time of every ``.py`` file under ``root`` (hashed)."""
    h = hashlib.sha256()
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if d != "__pycache__")
        for name in sorted(filenames):
            if name.endswith(".py"):
                p = os.path.join(dirpath, name)
                try:
                    st = os.stat(p)
                except OSError:
                    continue
                h.update(f"{p}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


# Stamped when the package is imported (a forked worker inherits it): the generated
# modules match the code this process runs, even if the files change on disk meanwhile.
_tree_stamp(os.path.dirname(os.path.abspath(__file__)))


def _source_stamp(module_name: str) -> str:
    """A stamp of the sources of ``module_name``'s top-level package (or of its file)."""
    top = sys.modules.get(module_name.split(".")[0])
    path = getattr(top, "__file__", None)
    if path is None:
        return module_name
    if os.path.basename(path) == "__init__.py":
        return _tree_stamp(os.path.dirname(os.path.abspath(path)))
    st = os.stat(path)
    return f"{os.path.abspath(path)}\0{st.st_size}\0{st.st_mtime_ns}"


def _global_names(code: types.CodeType) -> set[str]:
    """The global names ``code`` reads (not attribute names)."""
    names = {i.argval for i in dis.get_instructions(code)
             if i.opname in ("LOAD_GLOBAL", "LOAD_NAME")}
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _global_names(const)
    return names


def _module_source(template: types.FunctionType,
                   bindings: Mapping[str, tuple[str, str]]) -> tuple[str, list[str]] | None:
    """The generated module's source and the modules it imports steps from, or None."""
    try:
        body = textwrap.dedent(inspect.getsource(template))
    except (OSError, TypeError):
        return None
    if body.lstrip().startswith("@"):  # a decorated template: not ours to rewrite
        return None
    lines = ["# Generated by hystnarx._kernelgen: a cached kernel over named steps.",
             "import numba", f"# template: {template.__module__}."
             f"{template.__qualname__}"]
    modules = [template.__module__]
    for placeholder, (mod, name) in sorted(bindings.items()):
        lines.append(f"from {mod} import {name} as {placeholder}")
        modules.append(mod)
    g = template.__globals__
    for name in sorted(_global_names(template.__code__) - set(bindings)):
        if name not in g:
            if hasattr(builtins, name):
                continue
            return None
        value = g[name]
        if isinstance(value, types.ModuleType):
            lines.append(f"import {value.__name__} as {name}")
        elif isinstance(value, (bool, int, float)) and not isinstance(value, np.generic):
            lines.append(f"{name} = {value!r}")
        else:
            ref = _import_path(value)
            if ref is None:
                return None
            lines.append(f"from {ref[0]} import {ref[1]} as {name}")
            modules.append(ref[0])
    lines += ["", "", "@numba.njit(cache=True)", body]
    return "\n".join(lines) + "\n", modules


def _write_once(path: Path, text: str) -> None:
    """Create ``path`` with ``text`` unless it exists, atomically (concurrent processes).

    The file is never rewritten: numba's cache index is keyed by its modification time.
    """
    if path.exists():
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    try:
        os.link(tmp, path)
    except FileExistsError:
        pass
    except OSError:  # no hard links on this file system
        if not path.exists():
            os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _generated(template: types.FunctionType, refs: Mapping[str, tuple[str, str]]) -> Any:
    """The template compiled in a generated, disk-cached module, or None if impossible."""
    made = _module_source(template, refs)
    if made is None:
        return None
    source, modules = made
    h = hashlib.sha256(source.encode())
    h.update(f"{numba.__version__} {np.__version__} {sys.version}".encode())
    try:
        for mod in sorted(set(modules)):
            h.update(_source_stamp(mod).encode())
    except OSError:
        return None
    name = f"{_GENERATED_PREFIX}{template.__name__.strip('_')}_{h.hexdigest()[:20]}"
    if name in sys.modules:
        return getattr(sys.modules[name], template.__name__)
    path = kernel_dir() / f"{name}.py"
    try:
        _write_once(path, source)
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except (OSError, ImportError, SyntaxError):
        return None
    sys.modules[name] = module
    return getattr(module, template.__name__)


def bound_kernel(template: types.FunctionType, *, cache: bool = True, **steps: Any) -> Any:
    """``template`` compiled by numba with its placeholder globals bound to ``steps``.

    Parameters
    ----------
    template : function
        A module-level, undecorated Python function; its body calls each step through a
        global of its module named like the keyword (a placeholder, e.g. ``None``).
    cache : bool
        ``False``: always compile in memory (the reference of ``benchmarks/bench_loop.py``).
    **steps : numba dispatcher
        The compiled functions to bind, by placeholder name.

    Returns
    -------
    numba dispatcher
        Cached on disk when every step is importable by name (module docstring), else
        compiled in memory on first call. One per (template, steps) and process.
    """
    key = (template, bool(cache), *sorted((k, id(v)) for k, v in steps.items()))
    hit = _MEMO.get(key)
    if hit is not None:
        return hit[0]
    refs = {k: _import_path(v) for k, v in steps.items()}
    kernel = None
    if cache and all(r is not None for r in refs.values()):
        kernel = _generated(template, refs)
    if kernel is None:
        glb = {**template.__globals__, **steps}
        fn = types.FunctionType(template.__code__, glb, template.__name__,
                                template.__defaults__, template.__closure__)
        kernel = njit(fn)
    # the steps are kept with the kernel so that their ids stay theirs
    _MEMO[key] = (kernel, tuple(steps.values()))
    return kernel
