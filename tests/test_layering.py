"""Data flows one way: a module never imports one from a higher layer (CONTRIBUTING.md)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "src" / "hystnarx"

LAYER = {
    "errors": 0, "_validation": 0, "_fileio": 0, "_progress": 0, "execution": 0,
    "signals": 1, "control.tf": 1, "control.pid": 1, "control.tuning": 1,
    "control.stepinfo": 1,
    "plants": 2, "plants.base": 2, "plants.circuit": 2, "plants.daq": 2, "plants.boucwen": 2,
    "plants.spice": 2,
    "data": 3, "datasets": 3,
    "terms": 4, "_kernels": 4, "model": 4, "identification": 4, "metrics": 4, "interop": 4,
    "refine": 4, "search": 4,
    "analysis": 5, "inverse": 5,
    "control": 6, "control.loop": 6,
    "plotting": 7, "report": 7, "experiments": 7,
    "cli": 8, "__main__": 8,
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    package = parts[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package[: len(package) - node.level + 1]
            names = [node.module] if node.module else [a.name for a in node.names]
            for name in names:
                if name == "__version__":  # the package's version string, not a module
                    continue
                found.add(".".join([*base, *name.split(".")]))
    return found


MODULES = sorted(p for p in ROOT.rglob("*.py") if _module_name(p))


@pytest.mark.parametrize("path", MODULES, ids=[_module_name(p) for p in MODULES])
def test_no_upward_imports(path):
    mod = _module_name(path)
    assert mod in LAYER, f"{mod} has no layer in this test (add it)"
    for target in _imports(path):
        key = target if target in LAYER else target.rsplit(".", 1)[0]
        assert key in LAYER, f"{mod} imports unknown module {target}"
        assert LAYER[key] <= LAYER[mod], f"{mod} (layer {LAYER[mod]}) imports {target}"
