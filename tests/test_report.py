"""Tests of the report layer: HTML report, figures, metrics JSON, terminal table, progress."""

from __future__ import annotations

import base64
import io
import json
import re
from pathlib import Path

import matplotlib
import numpy as np
import pytest

from hystnarx import _fileio, plotting
from hystnarx._progress import Progress, format_duration
from hystnarx.errors import InputError
from hystnarx.report import Report, format_value, terminal_table, write_metrics_json

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _signals(n: int = 400):
    t = np.arange(n) / 800.0
    u = 3.0 * np.sin(2 * np.pi * 2.0 * t)
    y = np.tanh(u + 0.8 * np.sign(np.gradient(u)))
    return t, u, y


def build_report(folder: Path) -> Path:
    """A small report with a saved figure (PNG + SVG), an in-memory figure, table and note."""
    t, u, y = _signals()
    png, _svg = plotting.save_figure(
        plotting.time_series(
            t, {"circuit": y, "model": 0.98 * y}, ylabel="output y (V)", title="Free run"
        ),
        folder / "fig6a",
    )
    rep = Report("Reproduction <test>", subtitle="hystnarx & friends")
    rep.section("Model").paragraph("Identified with `identify()`; see https://example.org.")
    rep.equation("y_k = 0.3790 y_{k-1} + 0.2721 x1_{k-1}", number=13)
    rep.key_values({"nRMSE": 0.12634, "samples": 20000})
    rep.figure(png, "Free-run simulation.")
    rep.section("Control").note("Our circuit cannot reproduce eq. 17 exactly.")
    rep.table(
        [
            {"tuning": "software", "rise (paper)": 0.030, "rise (ours)": 0.0312},
            {"tuning": "heuristic", "rise (paper)": 0.330, "rise (ours)": None},
        ],
        caption="Rise times (2 V step).",
        number_format="{:.3f}",
        groups=[("", 1), ("rise time (s)", 2)],
    )
    rep.figure(plotting.xy_loops({"circuit": (u, y)}), "Loop.")
    return rep.write(folder / "report.html")


# -- HTML report ------------------------------------------------------------------------------
def test_report_is_self_contained(tmp_path):
    path = build_report(tmp_path)
    text = path.read_text(encoding="utf-8")
    # No external reference in any attribute: only data URIs, in-page anchors, the local SVG.
    urls = re.findall(r'(?:src|href)="([^"]*)"', text)
    assert urls, "expected image sources and links"
    for url in urls:
        assert url.startswith(("data:image/png;base64,", "#")) or url == "fig6a.svg", url
    assert "<script" not in text.lower()
    assert "<link" not in text.lower()
    assert "@import" not in text and "url(" not in text
    # The only http(s) reference is the one in the paragraph text.
    assert re.findall(r"https?://", text) == ["https://"]
    # Two figures, each a PNG that decodes and has the size given in the tag.
    imgs = re.findall(
        r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)" width="(\d+)" height="(\d+)"', text
    )
    assert len(imgs) == 2
    for b64, width, height in imgs:
        data = base64.b64decode(b64, validate=True)
        assert data.startswith(PNG_SIGNATURE)
        img = matplotlib.image.imread(io.BytesIO(data), format="png")
        assert img.shape[1] == int(width) and img.shape[0] == int(height)
        assert img.shape[1] > 400  # rendered at report size, not a thumbnail
    assert (tmp_path / "fig6a.svg").read_bytes().startswith(b"<?xml")


def test_report_content_and_escaping(tmp_path):
    text = build_report(tmp_path).read_text(encoding="utf-8")
    assert "<title>Reproduction &lt;test&gt;</title>" in text
    assert "hystnarx &amp; friends" in text
    assert "<code>identify()</code>" in text
    assert '<aside class="note">' in text and "cannot reproduce eq. 17" in text
    assert "Table 1." in text and "Figure 1." in text and "Figure 2." in text
    assert '<th colspan="2" scope="colgroup">rise time (s)</th>' in text
    assert '<td class="num">0.031</td>' in text  # number_format applied
    assert '<td class="num">—</td>' in text  # missing value shown, not hidden
    assert '<td class="num">20000</td>' in text  # integers printed exactly
    assert '<span class="eqno">(13)</span>' in text
    assert '<a href="#sec-1">Model</a>' in text and '<a href="#sec-2">Control</a>' in text
    assert text.count("<section") == text.count("</section>") == 2


def test_report_svg_link_is_relative_to_output(tmp_path):
    t, _, y = _signals()
    figdir = tmp_path / "figures"
    figdir.mkdir()
    png, _ = plotting.save_figure(plotting.time_series(t, {"y": y}, ylabel="y (V)"), figdir / "a")
    rep = Report("r").figure(png, "A.")
    text = rep.write(tmp_path / "index.html").read_text(encoding="utf-8")
    assert 'href="figures/a.svg"' in text


def test_report_is_deterministic(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    ha, hb = build_report(a), build_report(b)
    assert ha.read_bytes() == hb.read_bytes()
    for name in ("fig6a.png", "fig6a.svg"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    svg = (a / "fig6a.svg").read_text()
    assert "<dc:date>" not in svg and "Matplotlib v" not in svg
    assert b"Software" not in (a / "fig6a.png").read_bytes()
    assert "Generated" not in ha.read_text()
    # A timestamp appears only when passed explicitly.
    assert "Generated 2026-01-01" in Report("x", generated="2026-01-01").to_html()


def test_report_write_is_atomic(tmp_path, monkeypatch):
    target = tmp_path / "report.html"
    target.write_text("old report")

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(_fileio.os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        Report("r").paragraph("new").write(target)
    assert target.read_text() == "old report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]


def test_report_bad_input(tmp_path):
    rep = Report("r")
    with pytest.raises(InputError, match="figure"):
        rep.figure(tmp_path / "missing.png", "x")
    (tmp_path / "fake.png").write_bytes(b"GIF89a")
    with pytest.raises(InputError, match="not a PNG"):
        rep.figure(tmp_path / "fake.png", "x")
    with pytest.raises(InputError, match="columns"):
        rep.table([[1, 2]])
    with pytest.raises(InputError, match=r"rows\[1\]"):
        rep.table([[1, 2], [3]], columns=["a", "b"])
    with pytest.raises(InputError, match="groups"):
        rep.table([{"a": 1, "b": 2}], groups=[("g", 3)])
    with pytest.raises(InputError, match="number_format"):
        rep.table([{"a": 1.0}], number_format="{:.3q}")
    with pytest.raises(InputError, match="title"):
        Report("")
    with pytest.raises(InputError, match="path: folder"):
        rep.write(tmp_path / "no" / "such" / "dir.html")


def test_format_value():
    assert format_value(0.123456) == "0.1235"
    assert format_value(np.float32(2.5), "{:.2f}") == "2.50"
    assert format_value(np.int64(12345678)) == "12345678"
    assert format_value(None) == "—"
    assert format_value(float("nan")) == "NaN"
    assert format_value(True) == "yes"
    assert format_value(0.5, lambda v: f"{100 * v:.0f} %") == "50 %"


# -- metrics JSON ----------------------------------------------------------------------------
def test_metrics_json_sorted_and_converted(tmp_path):
    path = tmp_path / "metrics.json"
    metrics = {
        "z": np.float64(1.5),
        "a": {"n": np.int32(3), "arr": np.array([[1.0, 2.0], [3.0, 4.0]]), "ok": np.bool_(True)},
        "path": Path("out/report.html"),
        "list": (1, 2.5, None, "x"),
    }
    write_metrics_json(path, metrics)
    text = path.read_text(encoding="utf-8")
    assert text.endswith("\n")
    data = json.loads(text)
    assert data == {
        "a": {"arr": [[1.0, 2.0], [3.0, 4.0]], "n": 3, "ok": True},
        "list": [1, 2.5, None, "x"],
        "path": "out/report.html",
        "z": 1.5,
    }
    assert list(data) == sorted(data) and text.index('"arr"') < text.index('"n"')
    # Same input → same bytes.
    path2 = tmp_path / "metrics2.json"
    write_metrics_json(path2, metrics)
    assert path.read_bytes() == path2.read_bytes()


@pytest.mark.parametrize(
    ("metrics", "where"),
    [
        ({"table2": {"rise": [0.1, 0.2, float("nan")]}}, r"table2\.rise\[2\] is NaN"),
        ({"a": {"b": np.array([[1.0, 2.0], [np.inf, 3.0]])}}, r"a.b\[1\]\[0\] is infinite"),
        ({"nrmse": np.float64("nan")}, "nrmse is NaN"),
    ],
)
def test_metrics_json_rejects_nonfinite_with_key_path(tmp_path, metrics, where):
    path = tmp_path / "metrics.json"
    with pytest.raises(InputError, match=where):
        write_metrics_json(path, metrics)
    assert not path.exists()


def test_metrics_json_failure_leaves_existing_file(tmp_path):
    path = tmp_path / "metrics.json"
    write_metrics_json(path, {"nrmse": 0.1263})
    before = path.read_bytes()
    with pytest.raises(InputError, match=r"model\.obj is a object"):
        write_metrics_json(path, {"nrmse": 0.2, "model": {"obj": object()}})
    with pytest.raises(InputError, match="keys must be strings"):
        write_metrics_json(path, {"runs": {1: 0.5}})
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]  # no temporary left


# -- terminal table -----------------------------------------------------------------------------
def test_terminal_table_alignment():
    out = terminal_table(
        [
            {"case": "compensated", "rise (s)": 0.0312, "n": 7},
            {"case": "no compensation", "rise (s)": 0.69, "n": 12},
        ],
        ["case", "rise (s)", "n"],
        number_format="{:.3f}",
        title="Table 2",
    )
    lines = out.splitlines()
    assert lines[0] == "Table 2"
    assert lines[1].split() == ["case", "rise", "(s)", "n"]
    assert lines[3] == "compensated         0.031   7"
    assert lines[4] == "no compensation     0.690  12"
    assert len({len(line) for line in lines[1:]}) == 1  # all rows equally wide
    seq = terminal_table([["a", 1.0]], ["name", "value"])
    assert seq.splitlines()[-1] == "a" + " " * 9 + "1"  # 4 + 2 gap + right-aligned in 5


# -- plotting -----------------------------------------------------------------------------------
def test_plot_helpers_do_not_touch_pyplot(tmp_path):
    import sys

    t, u, y = _signals()
    before = dict(matplotlib.rcParams)
    figs = [
        plotting.time_series(t, {"y": y}, ylabel="y (V)"),
        plotting.xy_loops({"circuit": (u, y), "model": (u, 0.9 * y)}),
        plotting.step_responses(t, np.ones_like(t), {"c": y, "u": 0.5 * y}),
        plotting.tracking(t, u, 0.95 * u, ylabel="output y (V)"),
        plotting.bounding_structure_overlay(
            np.linspace(-3, 3, 50),
            np.tanh(np.linspace(-2, 4, 50)),
            np.where(np.arange(50) < 5, np.nan, np.tanh(np.linspace(-4, 2, 50))),
            {"circuit": (u, y)},
            loading_stable=np.arange(50) < 40,
        ),
    ]
    assert dict(matplotlib.rcParams) == before
    if "matplotlib.pyplot" in sys.modules:
        import matplotlib.pyplot as plt

        assert plt.get_fignums() == []
    for fig in figs:
        for ax in fig.axes:
            assert ax.get_xlabel() or ax is not fig.axes[-1]
            assert ax.get_ylabel()
    tr = figs[3].axes
    assert tr[1].get_ylabel() == "error (V)"
    assert [line.get_label() for line in figs[2].axes[0].get_lines()] == ["reference", "c", "u"]
    labels = [t.get_text() for t in figs[4].axes[0].get_legend().get_texts()]
    assert labels == ["circuit", "loading (φ = +1)", "loading, unstable", "unloading (φ = −1)"]
    png, svg = plotting.save_figure(figs[1], tmp_path / "loops.png")  # suffix dropped
    assert png.name == "loops.png" and svg.name == "loops.svg"
    w = int.from_bytes(png.read_bytes()[16:20], "big")
    assert w == round(plotting.xy_loops({"a": (u, y)}).get_figwidth() * plotting.DPI)


def test_plot_helpers_validate():
    t, _u, y = _signals()
    with pytest.raises(InputError, match=r"series\['y'\]"):
        plotting.time_series(t, {"y": y[:-1]}, ylabel="y")
    with pytest.raises(InputError, match="series"):
        plotting.time_series(t, {}, ylabel="y")
    with pytest.raises(InputError, match=r"contains NaN at sample 3"):
        bad = y.copy()
        bad[3] = np.nan
        plotting.step_responses(t, np.ones_like(t), {"y": bad})
    with pytest.raises(InputError, match="loading_stable"):
        plotting.bounding_structure_overlay(t, y, y, loading_stable=np.ones(3, dtype=bool))
    with pytest.raises(InputError, match="unloading"):
        plotting.bounding_structure_overlay(t, y, np.full_like(y, np.inf))
    with pytest.raises(InputError, match="fig"):
        plotting.render_png("not a figure")


# -- progress -----------------------------------------------------------------------------------
class _Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


class _TTY(io.StringIO):
    def isatty(self):
        return True


def test_progress_lines_non_tty():
    clock, out = _Clock(), io.StringIO()
    with Progress(3, stream=out, clock=clock) as prog:
        prog.step("identifying NARX …")
        clock.now += 2.1
        with prog.step("bounding structure …"):
            clock.now += 0.25
        prog.step("closed loop …")
        clock.now += 75.0
    assert out.getvalue().splitlines() == [
        "[1/3] identifying NARX … (2.1 s)",
        "[2/3] bounding structure … (0.25 s)",
        "[3/3] closed loop … (1 min 15 s)",
    ]
    assert [round(s, 6) for _, s in prog.timings] == [2.1, 0.25, 75.0]
    summary = prog.summary().splitlines()
    assert summary[0].startswith("[1] identifying NARX") and summary[0].endswith("2.1 s")
    assert summary[-1].split()[0] == "total" and summary[-1].endswith("1 min 17 s")


def test_progress_tty_failure_and_limits():
    clock, out = _Clock(), _TTY()
    with pytest.raises(RuntimeError), Progress(2, stream=out, clock=clock) as prog:
        prog.step("fitting …")
        clock.now += 1.5
        raise RuntimeError("boom")
    text = out.getvalue()
    assert text == "[1/2] fitting … \r\x1b[K[1/2] fitting … failed after 1.5 s\n"
    assert "(failed)" in prog.summary()
    quiet = io.StringIO()
    with Progress(1, stream=quiet, enabled=False, clock=clock) as prog2:
        prog2.step("only step")
        with pytest.raises(InputError, match="total_steps"):
            prog2.step("one too many")
    assert quiet.getvalue() == "" and len(prog2.timings) == 1
    with pytest.raises(InputError, match="total_steps"):
        Progress(0)


def test_format_duration():
    assert format_duration(0.034) == "0.03 s"
    assert format_duration(2.14) == "2.1 s"
    assert format_duration(125.4) == "2 min 05 s"


def test_bounding_structure_with_several_branches_per_regime():
    """Regression: H with two stable equilibria at some x̄ (an (M, 2) array, as
    BoundingStructure holds it) is drawn, one line per branch, one legend entry."""
    x = np.linspace(-2, 2, 41)
    two = np.column_stack([np.tanh(x), np.where(np.abs(x) < 0.5, 2 + x, np.nan)])
    fig = plotting.bounding_structure_overlay(x, two, -two)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["loading (φ = +1)", "unloading (φ = −1)"]
    assert len(fig.axes[0].get_lines()) == 4
    with pytest.raises(InputError, match="loading_stable"):
        plotting.bounding_structure_overlay(x, two, -two, loading_stable=np.ones(41, bool))


def test_bounding_structure_is_drawn_once_with_one_palette():
    """BoundingStructure.plot and the report's figure draw H with the same colours."""
    from matplotlib.colors import to_hex

    from hystnarx.analysis import bounding_structure
    from hystnarx.narx.model import paper_model

    bs = bounding_structure(paper_model(), (-2.0, 2.0), n=21)
    ax = bs.plot()
    fig = plotting.bounding_structure_overlay(bs.x, bs.loading, bs.unloading)

    def colours(lines, prefix=""):
        return {ln.get_label()[len(prefix):]: to_hex(ln.get_color()) for ln in lines
                if not ln.get_label().startswith("_")}

    assert colours(ax.get_lines(), "H: ") == colours(fig.axes[0].get_lines())
