"""Self-contained HTML report, metrics JSON and terminal tables for ``hystnarx reproduce``.

:class:`Report` collects sections, paragraphs, notes, tables, figures, equations and key/value
lists, and writes **one** HTML file: figures are embedded as base64 PNG data URIs, the CSS is
inline, there is no JavaScript and no external resource (a Content-Security-Policy forbids
any), so the file opens from disk, by e-mail or on an air-gapped machine, and prints cleanly.
Output is deterministic: the same calls give the same bytes (no timestamp unless one is
passed as ``generated=``).

Example
-------
>>> rep = Report("Reproduction of Table 2", subtitle="hystnarx 0.1")
>>> rep.section("Closed loop").table(
...     [{"tuning": "software", "rise (paper) s": 0.030, "rise (ours) s": 0.031}],
...     caption="Rise times")                                       # doctest: +SKIP
>>> rep.write("report/index.html")                                  # doctest: +SKIP

:func:`write_metrics_json` stores the numbers behind the report (sorted keys, finite values
only); :func:`terminal_table` formats the summary printed at the end of a run.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ._fileio import atomic_write, atomic_write_text, check_output_path
from .errors import InputError
from .plotting import render_png

__all__ = ["Report", "format_value", "terminal_table", "write_metrics_json"]

NumberFormat = str | Callable[[float], str]
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_MISSING = "—"


# ---------------------------------------------------------------------------------------
# Cell formatting (shared by HTML and terminal tables)
# ---------------------------------------------------------------------------------------
def format_value(value: Any, number_format: NumberFormat = "{:.4g}") -> str:
    """Format one table cell.

    Floats go through ``number_format`` (a ``str.format`` pattern such as ``"{:.3f}"`` or a
    callable); integers are printed exactly; ``None`` becomes an em dash; non-finite floats
    are shown as ``NaN`` / ``inf`` (visible, never hidden); anything else through ``str``.
    """
    if value is None:
        return _MISSING
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isnan(v):
            return "NaN"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return number_format(v) if callable(number_format) else number_format.format(v)
    return str(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _normalise_table(
    rows: Sequence[Mapping[str, Any]] | Sequence[Sequence[Any]],
    columns: Sequence[str] | None,
    name: str = "rows",
) -> tuple[list[str], list[list[Any]]]:
    """Rows as lists aligned with ``columns`` (inferred from dict keys when not given)."""
    if isinstance(rows, (str, bytes)) or not isinstance(rows, Sequence):
        raise InputError(name, "must be a list of dicts or a list of sequences")
    rows = list(rows)
    if columns is not None:
        if isinstance(columns, str) or not all(isinstance(c, str) for c in columns):
            raise InputError("columns", "must be a list of column names (strings)")
        columns = list(columns)
        if not columns:
            raise InputError("columns", "must not be empty")
    if rows and all(isinstance(r, Mapping) for r in rows):
        if columns is None:
            columns = []
            for r in rows:
                for k in r:
                    if str(k) not in columns:
                        columns.append(str(k))
        table = [[r.get(c) for c in columns] for r in rows]
        return columns, table
    if any(isinstance(r, Mapping) for r in rows):
        raise InputError(name, "mixes dicts and sequences")
    if columns is None:
        raise InputError("columns", "is required when rows are sequences, not dicts")
    table = []
    for i, r in enumerate(rows):
        if isinstance(r, (str, bytes)) or not isinstance(r, Sequence):
            raise InputError(f"{name}[{i}]", "must be a dict or a sequence")
        if len(r) != len(columns):
            raise InputError(
                f"{name}[{i}]", f"has {len(r)} cells but there are {len(columns)} columns"
            )
        table.append(list(r))
    return columns, table


def _column_format(
    number_format: NumberFormat | Mapping[str, NumberFormat], column: str
) -> NumberFormat:
    if isinstance(number_format, Mapping):
        return number_format.get(column, number_format.get("*", "{:.4g}"))
    return number_format


def _check_format(number_format: Any) -> None:
    fmts = number_format.values() if isinstance(number_format, Mapping) else [number_format]
    for f in fmts:
        if callable(f):
            continue
        if not isinstance(f, str):
            raise InputError("number_format", f"must be a format string or callable, got {f!r}")
        try:
            f.format(1.5)
        except (ValueError, IndexError, KeyError) as exc:
            raise InputError("number_format", f"{f!r} is not a valid format ({exc})") from None


def terminal_table(
    rows: Sequence[Mapping[str, Any]] | Sequence[Sequence[Any]],
    columns: Sequence[str] | None = None,
    *,
    number_format: NumberFormat | Mapping[str, NumberFormat] = "{:.4g}",
    title: str | None = None,
) -> str:
    """A plain-text table for the terminal (numbers right aligned, text left aligned).

    Parameters
    ----------
    rows : list of dict, or list of sequences
        Dict rows are looked up by column name (missing cells print as ``—``); sequence rows
        must have one cell per column.
    columns : list of str, optional
        Column names and order; required for sequence rows, inferred from dict keys otherwise.
    number_format : str, callable or dict of str to either
        Format of float cells; a dict gives one per column (key ``"*"`` for the rest).
    title : str, optional
        Printed above the table.
    """
    _check_format(number_format)
    cols, table = _normalise_table(rows, columns)
    cells = [
        [format_value(v, _column_format(number_format, c)) for v, c in zip(r, cols)] for r in table
    ]
    numeric = [
        bool(table) and all(_is_number(r[j]) or r[j] is None for r in table)
        for j in range(len(cols))
    ]
    widths = [max([len(c)] + [len(r[j]) for r in cells]) for j, c in enumerate(cols)]

    def line(values: list[str]) -> str:
        parts = [v.rjust(w) if num else v.ljust(w) for v, w, num in zip(values, widths, numeric)]
        return "  ".join(parts).rstrip()

    out = []
    if title:
        out.append(title)
    out.append(line(list(cols)))
    out.append("  ".join("─" * w for w in widths))
    out.extend(line(r) for r in cells)
    return "\n".join(out)


# ---------------------------------------------------------------------------------------
# Metrics JSON
# ---------------------------------------------------------------------------------------
def _key_path(parts: list[str]) -> str:
    out = ""
    for p in parts:
        out += p if p.startswith("[") else (f".{p}" if out else p)
    return out or "(top level)"


def _to_json(obj: Any, path: list[str]) -> Any:
    if obj is None or isinstance(obj, (str, bool)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        if not math.isfinite(v):
            what = "NaN" if math.isnan(v) else "infinite"
            raise InputError(
                "metrics", f"value at {_key_path(path)} is {what}; metrics must be finite numbers"
            )
        return v
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in "biuf":
            raise InputError(
                "metrics",
                f"array at {_key_path(path)} has dtype {obj.dtype}; "
                "only numeric arrays can be stored",
            )
        if obj.dtype.kind == "f" and not np.isfinite(obj).all():
            idx = np.unravel_index(int(np.argmax(~np.isfinite(obj))), obj.shape)
            sub = [*path, "[" + "][".join(str(int(i)) for i in idx) + "]"]
            return _to_json(obj[idx], sub)  # raises with the element's path
        return obj.tolist()
    if isinstance(obj, Mapping):
        out = {}
        for k, v in obj.items():
            if isinstance(k, np.str_):
                k = str(k)
            if not isinstance(k, str):
                raise InputError(
                    "metrics",
                    f"key {k!r} at {_key_path(path)} is a {type(k).__name__}; keys must be strings",
                )
            out[k] = _to_json(v, [*path, k])
        return out
    if isinstance(obj, (list, tuple)):
        return [_to_json(v, [*path, f"[{i}]"]) for i, v in enumerate(obj)]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise InputError(
        "metrics",
        f"value at {_key_path(path)} is a {type(obj).__name__}, which cannot be stored as JSON",
    )


def write_metrics_json(path: str | os.PathLike, metrics: Mapping[str, Any]) -> Path:
    """Write ``metrics`` as pretty-printed JSON with sorted keys, atomically.

    NumPy scalars and numeric arrays are converted to Python numbers and lists; paths to
    strings. NaN and infinity are rejected (JSON has no such numbers, and a metric that
    is NaN is a bug to report, not a value to store), as are non-string keys and other
    objects; the error names the key path, e.g. ``metrics: value at table2.rise[3] is NaN``.
    Nothing is written when the conversion fails, and an existing file is left untouched.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    if not isinstance(metrics, Mapping):
        raise InputError("metrics", f"must be a dict, got {type(metrics).__name__}")
    target = check_output_path(path, "path")
    clean = _to_json(metrics, [])
    with atomic_write(target, "w", name="path") as fh:
        json.dump(clean, fh, sort_keys=True, indent=2, ensure_ascii=False, allow_nan=False)
        fh.write("\n")
    return target


# ---------------------------------------------------------------------------------------
# HTML report
# ---------------------------------------------------------------------------------------
_CSP = (
    "default-src 'none'; img-src data:; style-src 'unsafe-inline'; "
    "base-uri 'none'; form-action 'none'"
)

_CSS = """
:root { --ink: #1d2430; --muted: #5b6472; --rule: #d9dee5; --accent: #1f5f99;
        --note-bg: #fff7e0; --note-rule: #e0a800; --head-bg: #eef2f6; }
* { box-sizing: border-box; }
html { font-size: 16px; }
body { margin: 0; color: var(--ink); background: #fff;
       font-family: "Segoe UI", "Helvetica Neue", Helvetica, Arial, "DejaVu Sans", sans-serif;
       line-height: 1.5; }
main { max-width: 60rem; margin: 0 auto; padding: 2rem 1.5rem 4rem; }
header { border-bottom: 2px solid var(--accent); padding-bottom: 0.8rem; margin-bottom: 1.2rem; }
h1 { font-size: 1.75rem; margin: 0 0 0.2rem; line-height: 1.25; }
.subtitle { color: var(--muted); margin: 0; font-size: 1.05rem; }
.generated { color: var(--muted); margin: 0.3rem 0 0; font-size: 0.85rem; }
h2 { font-size: 1.3rem; margin: 2.2rem 0 0.6rem; padding-bottom: 0.2rem;
     border-bottom: 1px solid var(--rule); }
h2 .num { color: var(--accent); margin-right: 0.4rem; }
p { margin: 0.6rem 0; }
code, pre { font-family: "DejaVu Sans Mono", Menlo, Consolas, monospace; font-size: 0.88em; }
code { background: #f3f5f8; padding: 0.05em 0.3em; border-radius: 3px; }
nav.toc { background: #f7f9fb; border: 1px solid var(--rule); border-radius: 6px;
          padding: 0.6rem 1.2rem; margin: 1rem 0 1.5rem; font-size: 0.92rem; }
nav.toc strong { display: block; margin-bottom: 0.2rem; }
nav.toc ol { margin: 0; padding-left: 1.4rem; columns: 2; column-gap: 2rem; }
a { color: var(--accent); }
aside.note { background: var(--note-bg); border-left: 4px solid var(--note-rule);
             padding: 0.6rem 0.9rem; margin: 1rem 0; border-radius: 0 4px 4px 0; }
aside.note .label { font-weight: 600; margin-right: 0.3rem; }
figure { display: table; margin: 1.6rem auto; }
figure img { display: block; max-width: 100%; height: auto; border: 1px solid var(--rule);
             border-radius: 4px; }
figcaption, caption { color: var(--muted); font-size: 0.9rem; text-align: left; }
figcaption { display: table-caption; caption-side: bottom; margin-top: 0.45rem; }
figcaption .tag, caption .tag { color: var(--ink); font-weight: 600; margin-right: 0.3rem; }
figcaption .files { margin-left: 0.4rem; font-size: 0.85rem; }
.table-wrap { overflow-x: auto; margin: 1.2rem 0; }
table { border-collapse: collapse; font-size: 0.9rem; margin: 0 auto 0 0; }
caption { caption-side: top; padding-bottom: 0.4rem; }
th, td { padding: 0.3rem 0.7rem; border-bottom: 1px solid var(--rule); vertical-align: top; }
thead th { background: var(--head-bg); border-bottom: 2px solid #b9c2cd; text-align: left;
           font-weight: 600; }
thead tr.groups th { text-align: center; border-bottom: 1px solid #b9c2cd; }
thead tr.groups th:empty { background: transparent; }
td.num, th.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tbody tr:nth-child(even) td { background: #fafbfc; }
table.kv tbody tr td { background: transparent; }
table.kv th { text-align: left; font-weight: 600; background: transparent; white-space: nowrap;
              border-bottom: 1px solid var(--rule); }
pre.equation { background: #f7f9fb; border: 1px solid var(--rule); border-radius: 4px;
               padding: 0.7rem 1rem; overflow-x: auto; line-height: 1.45; margin: 1rem 0;
               display: flex; justify-content: space-between; gap: 1rem; }
pre.equation .eqno { color: var(--muted); }
footer { margin-top: 3rem; padding-top: 0.6rem; border-top: 1px solid var(--rule);
         color: var(--muted); font-size: 0.8rem; }
@media print {
  html { font-size: 11pt; }
  main { max-width: none; padding: 0; }
  nav.toc { display: none; }
  a { color: inherit; text-decoration: none; }
  figcaption .files { display: none; }
  h2 { break-after: avoid; }
  figure, .table-wrap, pre.equation, aside.note { break-inside: avoid; }
  tbody tr:nth-child(even) td { background: transparent; }
}
@page { margin: 18mm 16mm; }
"""


def _inline(text: str) -> str:
    """Escape ``text`` for HTML; `backticks` become ``<code>``."""
    if not isinstance(text, str):
        raise InputError("text", f"must be a string, got {type(text).__name__}")
    parts = re.split(r"`([^`]+)`", text)
    out = []
    for i, part in enumerate(parts):
        esc = html.escape(part, quote=False)
        out.append(f"<code>{esc}</code>" if i % 2 else esc)
    return "".join(out)


def _png_size(data: bytes) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk."""
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


class Report:
    """Builder of a self-contained HTML report.

    Every method appends one block and returns the report, so calls can be chained.
    Sections are numbered and listed in a table of contents; figures and tables are
    numbered in order ("Figure 3", "Table 2").

    Parameters
    ----------
    title : str
        Document title (``<h1>`` and ``<title>``).
    subtitle : str, optional
        Line under the title (e.g. the paper's reference).
    generated : str, optional
        Text shown as "Generated …" (e.g. a date). Omitted by default so that the output is
        byte-for-byte reproducible.
    footer : str, optional
        Small print at the bottom of the page.
    """

    def __init__(
        self,
        title: str,
        *,
        subtitle: str | None = None,
        generated: str | None = None,
        footer: str | None = None,
    ):
        if not isinstance(title, str) or not title.strip():
            raise InputError("title", "must be a non-empty string")
        for name, val in (("subtitle", subtitle), ("generated", generated), ("footer", footer)):
            if val is not None and not isinstance(val, str):
                raise InputError(name, f"must be a string, got {type(val).__name__}")
        self.title = title
        self.subtitle = subtitle
        self.generated = generated
        self.footer = footer
        self._blocks: list[str | Callable[[Path | None], str]] = []
        self._sections: list[tuple[str, str]] = []  # (anchor id, title)
        self._n_figures = 0
        self._n_tables = 0
        self._open_section = False

    # -- blocks -------------------------------------------------------------------------
    def section(self, title: str) -> Report:
        """Start a new numbered section ``<h2>`` (listed in the table of contents)."""
        if not isinstance(title, str) or not title.strip():
            raise InputError("title", "must be a non-empty string")
        n = len(self._sections) + 1
        anchor = f"sec-{n}"
        self._sections.append((anchor, title))
        close = "</section>\n" if self._open_section else ""
        self._blocks.append(
            f'{close}<section id="{anchor}">\n<h2><span class="num">{n}</span>'
            f"{html.escape(title)}</h2>"
        )
        self._open_section = True
        return self

    def paragraph(self, text: str) -> Report:
        """A paragraph of plain text (HTML is escaped; `backticks` mark code)."""
        self._blocks.append(f"<p>{_inline(text)}</p>")
        return self

    def note(self, text: str, *, label: str = "Note.") -> Report:
        """A highlighted remark, e.g. where the reconstruction cannot match the paper."""
        self._blocks.append(
            f'<aside class="note"><span class="label">{html.escape(label)}</span>'
            f"{_inline(text)}</aside>"
        )
        return self

    def equation(self, text: str, *, number: str | int | None = None) -> Report:
        """An equation shown as preformatted text (no MathJax, no network).

        Parameters
        ----------
        text : str
            The equation, as plain text or LaTeX source; shown verbatim, monospace.
        number : str or int, optional
            Equation number shown on the right, e.g. ``13`` → "(13)".
        """
        if not isinstance(text, str) or not text.strip():
            raise InputError("text", "must be a non-empty string")
        eqno = f'<span class="eqno">({html.escape(str(number))})</span>' if number else ""
        self._blocks.append(
            f'<pre class="equation"><span>{html.escape(text.strip(chr(10)))}</span>{eqno}</pre>'
        )
        return self

    def key_values(
        self,
        items: Mapping[str, Any],
        *,
        caption: str | None = None,
        number_format: NumberFormat = "{:.4g}",
    ) -> Report:
        """A two-column list of named values (settings, fitted parameters, metrics)."""
        if not isinstance(items, Mapping) or not items:
            raise InputError("items", "must be a non-empty dict")
        _check_format(number_format)
        rows = []
        for k, v in items.items():
            cls = ' class="num"' if _is_number(v) else ""
            rows.append(
                f'<tr><th scope="row">{html.escape(str(k))}</th>'
                f"<td{cls}>{html.escape(format_value(v, number_format))}</td></tr>"
            )
        cap = f"<caption>{_inline(caption)}</caption>" if caption else ""
        self._blocks.append(
            f'<div class="table-wrap"><table class="kv">{cap}<tbody>\n'
            + "\n".join(rows)
            + "\n</tbody></table></div>"
        )
        return self

    def table(
        self,
        rows: Sequence[Mapping[str, Any]] | Sequence[Sequence[Any]],
        *,
        columns: Sequence[str] | None = None,
        caption: str | None = None,
        number_format: NumberFormat | Mapping[str, NumberFormat] = "{:.4g}",
        groups: Sequence[tuple[str, int]] | None = None,
    ) -> Report:
        """A numbered table.

        Parameters
        ----------
        rows : list of dict, or list of sequences
            Dict rows are looked up by column name (missing cells show ``—``); sequence rows
            need ``columns`` and one cell per column.
        columns : list of str, optional
            Column names and order (inferred from the dict keys in first-seen order).
        caption : str, optional
            Shown above the table after "Table n.".
        number_format : str, callable or dict of str to either
            Format of float cells (``"{:.4g}"`` by default); a dict gives one per column
            name, with ``"*"`` for the others. Integers are always printed exactly.
        groups : list of (str, int), optional
            A header row above the column names, as ``(label, span)`` pairs whose spans add
            up to the number of columns — e.g. ``[("", 1), ("rise time (s)", 2)]`` to put
            "paper" and "ours" columns side by side under one heading (Table 2).
        """
        _check_format(number_format)
        cols, table = _normalise_table(rows, columns)
        if not table:
            raise InputError("rows", "must contain at least one row")
        numeric = [
            any(_is_number(r[j]) for r in table)
            and all(_is_number(r[j]) or r[j] is None for r in table)
            for j in range(len(cols))
        ]
        head = []
        if groups is not None:
            spans = [int(s) for _, s in groups]
            if any(s < 1 for s in spans) or sum(spans) != len(cols):
                raise InputError(
                    "groups", f"spans must be ≥ 1 and add up to {len(cols)} columns, got {spans}"
                )
            cells = "".join(
                f'<th colspan="{s}" scope="colgroup">{html.escape(str(g))}</th>'
                if g
                else f'<th colspan="{s}"></th>'
                for g, s in groups
            )
            head.append(f'<tr class="groups">{cells}</tr>')
        num_cls = ' class="num"'
        head.append(
            "<tr>"
            + "".join(
                f'<th scope="col"{num_cls if num else ""}>{html.escape(c)}</th>'
                for c, num in zip(cols, numeric)
            )
            + "</tr>"
        )
        body = []
        for r in table:
            tds = []
            for v, c, num in zip(r, cols, numeric):
                text = html.escape(format_value(v, _column_format(number_format, c)))
                tds.append(f'<td class="num">{text}</td>' if num else f"<td>{text}</td>")
            body.append("<tr>" + "".join(tds) + "</tr>")
        self._n_tables += 1
        cap = f'<span class="tag">Table {self._n_tables}.</span>'
        cap = f"<caption>{cap}{_inline(caption) if caption else ''}</caption>"
        self._blocks.append(
            f'<div class="table-wrap"><table>{cap}\n<thead>\n'
            + "\n".join(head)
            + "\n</thead>\n<tbody>\n"
            + "\n".join(body)
            + "\n</tbody></table></div>"
        )
        return self

    def figure(
        self,
        figure: str | os.PathLike | Figure,
        caption: str,
        *,
        alt: str | None = None,
        svg: str | os.PathLike | None = None,
    ) -> Report:
        """A numbered figure, embedded as a base64 PNG data URI.

        Parameters
        ----------
        figure : path to a PNG file, or matplotlib Figure
            A Figure is rendered with :func:`hystnarx.plotting.render_png`.
        caption : str
            Shown under the figure after "Figure n.".
        alt : str, optional
            Alternative text (defaults to the caption).
        svg : path, optional
            Vector version to link to. By default, for a PNG path, ``<same name>.svg`` is
            linked when it exists. The link is relative to the folder the report is written
            to, so keep the SVG next to the report.
        """
        if not isinstance(caption, str):
            raise InputError("caption", f"must be a string, got {type(caption).__name__}")
        svg_path: Path | None = None
        if isinstance(figure, Figure):
            data = render_png(figure)
        elif isinstance(figure, (str, os.PathLike)):
            png_path = Path(figure)
            try:
                data = png_path.read_bytes()
            except OSError as exc:
                raise InputError(
                    "figure", f"cannot read {str(png_path)!r} ({exc.strerror})"
                ) from None
            if not data.startswith(_PNG_SIGNATURE):
                raise InputError("figure", f"{str(png_path)!r} is not a PNG file")
            candidate = png_path.with_suffix(".svg")
            if svg is None and candidate.is_file():
                svg_path = candidate.resolve()
        else:
            raise InputError(
                "figure", f"must be a PNG path or a matplotlib Figure, got {type(figure).__name__}"
            )
        if svg is not None:
            svg_path = Path(svg).resolve()
            if not svg_path.is_file():
                raise InputError("svg", f"{str(svg)!r} does not exist")
        width, height = _png_size(data)
        uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
        self._n_figures += 1
        number = self._n_figures
        alt_text = html.escape(alt if alt is not None else caption)
        cap_html = _inline(caption)

        def render(out_dir: Path | None) -> str:
            link = ""
            if svg_path is not None:
                href = svg_path.as_posix()
                if out_dir is not None:
                    href = Path(os.path.relpath(svg_path, out_dir)).as_posix()
                link = f' <span class="files">(<a href="{html.escape(href)}">SVG</a>)</span>'
            return (
                f'<figure id="fig-{number}"><img src="{uri}" width="{width}" '
                f'height="{height}" alt="{alt_text}">\n<figcaption><span class="tag">Figure '
                f"{number}.</span>{cap_html}{link}</figcaption></figure>"
            )

        self._blocks.append(render)
        return self

    # -- output -------------------------------------------------------------------------
    def to_html(self, *, out_dir: str | os.PathLike | None = None) -> str:
        """The complete HTML document (``out_dir`` resolves relative links to SVG files)."""
        od = Path(out_dir).resolve() if out_dir is not None else None
        parts = [
            "<!DOCTYPE html>",
            '<html lang="en">',
            "<head>",
            '<meta charset="utf-8">',
            f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            f"<title>{html.escape(self.title)}</title>",
            f"<style>{_CSS}</style>",
            "</head>",
            "<body>",
            "<main>",
            "<header>",
            f"<h1>{html.escape(self.title)}</h1>",
        ]
        if self.subtitle:
            parts.append(f'<p class="subtitle">{_inline(self.subtitle)}</p>')
        if self.generated:
            parts.append(f'<p class="generated">Generated {html.escape(self.generated)}</p>')
        parts.append("</header>")
        if len(self._sections) > 1:
            items = "".join(
                f'<li><a href="#{a}">{html.escape(t)}</a></li>' for a, t in self._sections
            )
            parts.append(f'<nav class="toc"><strong>Contents</strong><ol>{items}</ol></nav>')
        for block in self._blocks:
            parts.append(block(od) if callable(block) else block)
        if self._open_section:
            parts.append("</section>")
        if self.footer:
            parts.append(f"<footer>{_inline(self.footer)}</footer>")
        parts += ["</main>", "</body>", "</html>", ""]
        return "\n".join(parts)

    def write(self, path: str | os.PathLike) -> Path:
        """Write the report to ``path`` atomically (UTF-8) and return the path."""
        target = check_output_path(path, "path")
        atomic_write_text(target, self.to_html(out_dir=target.parent), name="path")
        return target
