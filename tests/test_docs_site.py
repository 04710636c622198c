"""The built documentation site has a page for every public name and every gallery example.

Reads the site that ``sphinx-build -W --keep-going -b html docs docs/_build/html`` wrote
(CI builds it before the tests and sets ``HYSTNARX_DOCS_HTML``); skipped when no site is
built, unless that variable is set.
"""

from __future__ import annotations

import importlib
import inspect
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SITE = Path(os.environ.get("HYSTNARX_DOCS_HTML", REPO / "docs" / "_build" / "html"))
NAMESPACES = ("hystnarx", "hystnarx.control", "hystnarx.plants", "hystnarx.signals")


@pytest.fixture(scope="module")
def site() -> Path:
    if not (SITE / "index.html").is_file():
        if "HYSTNARX_DOCS_HTML" in os.environ:
            pytest.fail(f"HYSTNARX_DOCS_HTML={SITE} holds no built site")
        pytest.skip("the documentation is not built (sphinx-build … docs docs/_build/html)")
    return SITE


def _public(modname: str) -> list[str]:
    module = importlib.import_module(modname)
    names = getattr(module, "__all__", None)
    if names is None:  # public functions of a module without __all__
        names = [n for n, f in inspect.getmembers(module, inspect.isfunction)
                 if not n.startswith("_") and f.__module__ == modname]
    return list(names)


@pytest.mark.parametrize("modname", NAMESPACES)
def test_every_public_name_has_a_page(site, modname):
    missing = []
    for name in _public(modname):
        pages = [site / "api" / "generated" / f"{modname}.{name}.html",
                 site / "api" / "aliases" / f"{modname}.{name}.html"]
        found = [p for p in pages if p.is_file()]
        if not found:
            missing.append(name)
            continue
        text = found[0].read_text(encoding="utf-8")
        assert f'id="{modname}.{name}"' in text, f"{found[0]} does not document {name}"
    assert missing == [], f"{modname}: no page for {missing}"


def test_every_example_ran_and_drew(site):
    scripts = sorted((REPO / "examples").glob("plot_*.py"))
    assert len(scripts) >= 4
    for script in scripts:
        page = site / "auto_examples" / f"{script.stem}.html"
        assert page.is_file(), f"no gallery page for {script.name}"
        assert f"sphx_glr_{script.stem}_001.png" in page.read_text(encoding="utf-8"), (
            f"{script.name} drew no figure")
        assert (site / "_images" / f"sphx_glr_{script.stem}_001.png").is_file()
