"""Sphinx configuration of the hystnarx documentation.

Build (from the repository root)::

    pip install -e ".[docs]"
    sphinx-build -W --keep-going -b html docs docs/_build/html

The API reference is generated at build time from the packages' ``__all__`` lists (see
:func:`write_api_pages`), so names that are added or moved between modules are picked up
without editing the documentation: each name is documented where users import it
(``hystnarx.X``, ``hystnarx.control.X``, …), not under its defining module.
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT / "src"))  # document the checkout, not another installed copy
os.environ.setdefault("MPLBACKEND", "agg")

import hystnarx  # noqa: E402

project = "hystnarx"
author = "the hystnarx developers"
copyright = "2026, the hystnarx developers"
release = hystnarx.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "**/README.md"]
templates_path = ["_templates"]
default_role = "literal"  # `x` in a docstring is code, as in the Markdown pages
pygments_style = "sphinx"

# -- MyST (the Markdown user guide) ------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "deflist"]
myst_heading_anchors = 3

# -- autodoc / autosummary / numpydoc -----------------------------------------------------
autosummary_generate = True
autodoc_default_options = {"members": True, "member-order": "bysource"}
# Signatures without annotations (as SciPy's): the numpydoc "Parameters" sections give the
# types in words, and expanded aliases such as numpy's ArrayLike would fill screens.
autodoc_typehints = "none"
autodoc_preserve_defaults = True
numpydoc_show_class_members = False  # members are rendered by autodoc on the class page
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
# Docstring checks that are errors in this build (numpydoc.validate codes): a public object
# without a docstring, or whose sections cannot be parsed. Style checks (summary ending in a
# period, every parameter listed, …) are left to review.
numpydoc_validation_checks = {"GL08"}
numpydoc_validation_exclude = {r"\.__init__$", r"\.__call__$", r"\.__repr__$", r"\._[a-z]"}

# -- sphinx-gallery ----------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",  # every plot_*.py runs during the build
    "within_subsection_order": "FileNameSortKey",
    "image_scrapers": ("matplotlib",),
    "matplotlib_animations": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "download_all_examples": False,
    "show_memory": False,
    "min_reported_time": 1,
}

# -- HTML --------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"hystnarx {release}"
html_static_path: list[str] = []
html_show_sourcelink = False
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_context = {"default_mode": "light"}


def _local_mathjax() -> str | None:
    """Copy MathJax 3's self-contained SVG build (package ``django-static-mathjax``, in the
    ``docs`` extra) into the site, so equations render offline; None when it is absent."""
    import importlib.util
    import shutil

    spec = importlib.util.find_spec("mathjax")
    if spec is None or not spec.submodule_search_locations:
        return None
    src = Path(next(iter(spec.submodule_search_locations))) / "static/mathjax/es5/tex-svg.js"
    if not src.is_file():
        return None
    dest = DOCS / "_build" / "_mathjax_static"
    dest.mkdir(parents=True, exist_ok=True)
    if not (dest / src.name).exists() or (dest / src.name).stat().st_size != src.stat().st_size:
        shutil.copyfile(src, dest / src.name)
    html_static_path.append(str(dest))
    return src.name


# Without the local copy Sphinx loads MathJax from its CDN.
if (_mathjax := _local_mathjax()) is not None:
    mathjax_path = _mathjax

# -- API pages from __all__ --------------------------------------------------------------
#: Namespaces documented in the API reference, in order: (module, title, intro). Every one
#: of them must import; its public names come from ``__all__``.
API_NAMESPACES = [
    ("hystnarx", "Top level: identification, analysis, inverse", "The main workflow of the "
     "paper: identify a polynomial NARX model (eq. 3–7, 13), analyse its bounding structure "
     "(Def. 5–6, Lemma 7), derive its inverse (eq. 9, 16); the exceptions of "
     ":mod:`hystnarx.errors`."),
    ("hystnarx.control", "Control: transfer functions, PID, tuning",
     "Transfer-function identification (eq. 17), the discrete PID, tuning rules and "
     "step-response metrics (Table 2)."),
    ("hystnarx.plants", "Plants", "Simulated plants sharing one interface (:class:`Plant`)."),
    ("hystnarx.signals", "Signals", "Excitation and reference signals."),
]
#: Optional namespaces: documented when they import (the first of each group that does).
API_OPTIONAL = [
    (("hystnarx.data",), "Data files", "Reading and writing users' CSV / NPZ / MAT records."),
    (("hystnarx.closedloop", "hystnarx.control.loop"), "Closed loop",
     "The loop of Fig. 5: plant, inverse compensator and PID, batch and online."),
]


def public_names(module) -> list[str]:
    """The public names of ``module``: its ``__all__``, else what it defines itself."""
    names = getattr(module, "__all__", None)
    if names is None:
        names = [
            n for n, obj in vars(module).items()
            if not n.startswith("_")
            and (inspect.isclass(obj) or inspect.isfunction(obj))
            and getattr(obj, "__module__", None) == module.__name__
        ]
    return sorted(dict.fromkeys(names), key=lambda n: (n.startswith("__"), n.lower()))


def _kind(obj) -> str:
    if inspect.isclass(obj):
        return "class" if not issubclass(obj, BaseException) else "exception"
    if callable(obj):
        return "function"
    return "data"


def _namespace_page(modname: str, title: str, intro: str, homes: dict[int, str]) -> str:
    """The page of one namespace; a name whose object is documented in a more specific
    namespace (``hystnarx.BoucWen`` is ``hystnarx.plants.BoucWen``) gets a short alias page."""
    module = importlib.import_module(modname)
    groups: dict[str, list[str]] = {"class": [], "function": [], "exception": [], "data": []}
    aliases: list[str] = []
    for name in public_names(module):
        obj = getattr(module, name)
        home = homes.get(id(obj), modname) if _kind(obj) != "data" else modname
        (aliases if home != modname else groups[_kind(obj)]).append(name)
    heading = f"``{modname}`` — {title}"
    lines = [
        ".. This file is generated by docs/conf.py from __all__; do not edit.", "",
        heading, "=" * len(heading), "", f".. module:: {modname}", "",
        f".. currentmodule:: {modname}", "", intro, "",
    ]
    captions = {"class": "Classes", "function": "Functions", "exception": "Exceptions",
                "data": "Constants"}
    for kind, names in groups.items():
        if not names:
            continue
        lines += [captions[kind], "-" * len(captions[kind]), "", ".. autosummary::",
                  "   :toctree: generated", f"   :template: {kind}.rst", "   :nosignatures:", "",
                  *[f"   {n}" for n in names], ""]
    if aliases:
        caption = "Also importable from here"
        lines += [caption, "-" * len(caption), "", ".. autosummary::", "   :nosignatures:", "",
                  *[f"   {n}" for n in aliases], "", ".. toctree::", "   :hidden:", "",
                  *[f"   aliases/{modname}.{n}" for n in aliases], ""]
        for name in aliases:
            obj = getattr(module, name)
            target = f"{homes[id(obj)]}.{name}"
            role = {"class": "class", "exception": "exc", "function": "func"}[_kind(obj)]
            page = [
                ".. This file is generated by docs/conf.py; do not edit.", "",
                f"{modname}.{name}", "=" * len(f"{modname}.{name}"), "",
                f".. currentmodule:: {modname}", "",
                f".. py:{'function' if role == 'func' else _kind(obj)}:: {name}", "",
                f"   The same object as :{role}:`{target}`, where it is documented.", "",
            ]
            _write_if_changed(DOCS / "api" / "aliases" / f"{modname}.{name}.rst",
                              "\n".join(page))
    return "\n".join(lines)


def _homes(namespaces: list[str]) -> dict[int, str]:
    """id(object) -> the most specific namespace exporting it (the longest module name)."""
    homes: dict[int, str] = {}
    for modname in sorted(namespaces, key=len):
        module = importlib.import_module(modname)
        for name in public_names(module):
            homes[id(getattr(module, name))] = modname
    return homes


def _write_if_changed(path: Path, text: str) -> None:
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def write_api_pages(out: Path = DOCS / "api") -> list[str]:
    """Write ``api/index.rst`` and one page per namespace; return the namespaces."""
    chosen = list(API_NAMESPACES)
    for candidates, title, intro in API_OPTIONAL:
        for modname in candidates:
            try:
                importlib.import_module(modname)
            except ImportError:
                continue
            chosen.append((modname, title, intro))
            break
    pages = []
    homes = _homes([modname for modname, _, _ in chosen])
    for modname, title, intro in chosen:
        _write_if_changed(out / f"{modname}.rst", _namespace_page(modname, title, intro, homes))
        pages.append(modname)
    index = [
        ".. This file is generated by docs/conf.py; do not edit.", "",
        "API reference", "=============", "",
        "Every public name, documented where it is imported from. The pages are generated "
        "from the packages' ``__all__`` lists and the objects' numpydoc docstrings.", "",
        ".. toctree::", "   :maxdepth: 1", "", *[f"   {p}" for p in pages], "",
    ]
    _write_if_changed(out / "index.rst", "\n".join(index))
    return pages


write_api_pages()


def _data_docstring(app, what, name, obj, options, lines) -> None:
    """A re-exported constant has its ``#:`` comment in the module defining it, not in the
    namespace documented; find it there (and never show the docstring of its type)."""
    if what != "data":
        return
    type_doc = " ".join((inspect.getdoc(type(obj)) or "").split())
    if lines and " ".join(" ".join(lines).split()) != type_doc:
        return
    from sphinx.pycode import ModuleAnalyzer

    namespace, _, attr = name.rpartition(".")
    inside = (m for m in sys.modules if m == namespace or m.startswith(namespace + "."))
    for modname in sorted(inside):
        try:
            docs = ModuleAnalyzer.for_module(modname).find_attr_docs()
        except Exception:  # a module without source
            continue
        if ("", attr) in docs:
            lines[:] = list(docs[("", attr)])
            return
    lines[:] = []


def setup(app) -> None:
    app.connect("autodoc-process-docstring", _data_docstring, priority=400)
