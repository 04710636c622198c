"""Old module paths that keep working after the package was restructured.

``import hystnarx.model`` (and the other paths in :data:`MOVED`) gives the module at its new
path — the same module object, so attributes, ``isinstance`` checks and monkeypatching agree
whichever path is used. Resolved lazily by a meta-path finder: nothing is imported before it
is asked for.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
from types import ModuleType

MOVED = {
    "hystnarx.terms": "hystnarx.narx.terms",
    "hystnarx.model": "hystnarx.narx.model",
    "hystnarx._kernels": "hystnarx.narx.lowered",
    "hystnarx.identification": "hystnarx.narx.identification",
    "hystnarx.refine": "hystnarx.narx.refine",
    "hystnarx.metrics": "hystnarx.narx.metrics",
    "hystnarx.interop": "hystnarx.narx.interop",
    "hystnarx.control.loop": "hystnarx.closedloop",
}


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec) -> ModuleType:
        module = importlib.import_module(MOVED[spec.name])
        self._real_spec = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        # the import system stamped the alias spec on the real module: give it its own back
        module.__spec__ = self._real_spec


def install() -> None:
    """Register the finder (once)."""
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.append(_Alias())
