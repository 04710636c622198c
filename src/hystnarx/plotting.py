"""Figures for the reproduction report (paper Figs. 6–10), without pyplot.

Every helper takes plain arrays and returns a :class:`matplotlib.figure.Figure` attached to an
Agg canvas; nothing touches ``matplotlib.pyplot`` or its global figure manager, so the helpers
are safe in libraries, tests and worker processes. The house style (sizes suited to an HTML
report about 900 px wide, grid, legends, labelled axes with units) is applied through a
temporary ``rc_context`` while each figure is built and saved.

Output is deterministic: :func:`save_figure`, :func:`render_png` and :func:`render_svg` strip
the date and software version from the metadata and fix ``svg.hashsalt``, so the same figure
gives the same bytes on every run.
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from ._fileio import atomic_write_bytes, check_output_path
from ._validation import as_signal
from .errors import InputError

__all__ = [
    "DPI",
    "FIGSIZE",
    "bounding_structure_overlay",
    "draw_bounding_structure",
    "loop_figure",
    "new_figure",
    "render_png",
    "render_svg",
    "save_figure",
    "simulation_figure",
    "step_responses",
    "sweep_histograms",
    "time_series",
    "tracking",
    "xy_loops",
]

#: Default figure size in inches (≈ 900 × 430 px at :data:`DPI`).
FIGSIZE: tuple[float, float] = (7.5, 3.6)
#: Default raster resolution (dots per inch) of the PNG files.
DPI: int = 120

# Colour-blind-safe qualitative palette (Okabe & Ito), then matplotlib's tab10 as a fallback.
_COLORS = [
    "#0072B2",
    "#D55E00",
    "#009E73",
    "#CC79A7",
    "#E69F00",
    "#56B4E9",
    "#000000",
    "#F0E442",
]
_REF_STYLE = {"color": "0.15", "linestyle": "--", "linewidth": 1.2}

_STYLE: dict[str, object] = {
    "figure.dpi": DPI,
    "savefig.dpi": DPI,
    "figure.facecolor": "white",
    "savefig.facecolor": "white",
    "font.size": 9.5,
    "font.family": "DejaVu Sans",
    "axes.titlesize": 10.5,
    "axes.titleweight": "bold",
    "axes.labelsize": 9.5,
    "axes.grid": True,
    "axes.axisbelow": True,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.prop_cycle": matplotlib.cycler(color=_COLORS),
    "grid.color": "0.88",
    "grid.linewidth": 0.7,
    "lines.linewidth": 1.4,
    "legend.fontsize": 8.5,
    "legend.frameon": True,
    "legend.framealpha": 0.9,
    "legend.edgecolor": "0.85",
    "xtick.labelsize": 8.5,
    "ytick.labelsize": 8.5,
    "svg.fonttype": "path",
    "svg.hashsalt": "hystnarx",
    "path.simplify": True,
}


@contextlib.contextmanager
def _style() -> Iterator[None]:
    with matplotlib.rc_context(_STYLE):
        yield


def new_figure(
    nrows: int = 1,
    ncols: int = 1,
    *,
    figsize: tuple[float, float] | None = None,
    sharex: bool = False,
    height_ratios: list[float] | None = None,
) -> tuple[Figure, np.ndarray]:
    """A styled ``Figure`` on an Agg canvas and its axes (always a 2-D object array).

    This is the building block of the helpers below; use it for figures they do not cover.
    """
    with _style():
        fig = Figure(figsize=figsize or FIGSIZE, layout="constrained")
        FigureCanvasAgg(fig)
        gridspec_kw = {"height_ratios": height_ratios} if height_ratios else None
        axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False, gridspec_kw=gridspec_kw)
    return fig, axes


def _finish_axes(ax: Axes, *, xlabel: str, ylabel: str, title: str | None, legend: bool) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, loc="left")
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best")


def _series(series: Mapping[str, ArrayLike], name: str, n: int | None = None) -> dict:
    if not isinstance(series, Mapping) or not series:
        raise InputError(name, "must be a non-empty dict {label: values}")
    out = {}
    for label, y in series.items():
        arr = as_signal(y, f"{name}[{label!r}]")
        if n is not None and arr.size != n:
            raise InputError(f"{name}[{label!r}]", f"has {arr.size} samples but t has {n}")
        out[str(label)] = arr
    return out


def _pairs(pairs: Mapping[str, tuple[ArrayLike, ArrayLike]], name: str,
           allow_nonfinite: bool = False) -> dict:
    if not isinstance(pairs, Mapping) or not pairs:
        raise InputError(name, "must be a non-empty dict {label: (x, y)}")
    out = {}
    for label, xy in pairs.items():
        if not isinstance(xy, (tuple, list)) or len(xy) != 2:
            raise InputError(f"{name}[{label!r}]", "must be a pair (x, y)")
        x = as_signal(xy[0], f"{name}[{label!r}] x", allow_nonfinite=allow_nonfinite)
        y = as_signal(xy[1], f"{name}[{label!r}] y", allow_nonfinite=allow_nonfinite)
        if x.size != y.size:
            raise InputError(f"{name}[{label!r}]", f"x has {x.size} samples but y has {y.size}")
        out[str(label)] = (x, y)
    return out


def time_series(
    t: ArrayLike,
    series: Mapping[str, ArrayLike],
    *,
    xlabel: str = "time (s)",
    ylabel: str,
    title: str | None = None,
    figsize: tuple[float, float] | None = None,
) -> Figure:
    """Signals against time, one line per entry of ``series`` (e.g. Fig. 6a, free-run).

    Parameters
    ----------
    t : array_like, shape (N,)
        Time axis (units given by ``xlabel``, seconds by default).
    series : dict of str to array_like, shape (N,)
        ``{legend label: values}``; drawn in insertion order.
    xlabel, ylabel : str
        Axis labels *with units*, e.g. ``"output y (V)"``.
    title : str, optional
        Axes title (left aligned).
    """
    tt = as_signal(t, "t")
    ys = _series(series, "series", tt.size)
    fig, axes = new_figure(figsize=figsize)
    ax = axes[0, 0]
    with _style():
        for label, y in ys.items():
            ax.plot(tt, y, label=label)
        ax.set_xlim(tt[0], tt[-1])
        _finish_axes(ax, xlabel=xlabel, ylabel=ylabel, title=title, legend=len(ys) > 1)
    return fig


def xy_loops(
    pairs: Mapping[str, tuple[ArrayLike, ArrayLike]],
    *,
    xlabel: str = "input x (V)",
    ylabel: str = "output y (V)",
    title: str | None = None,
    figsize: tuple[float, float] | None = (5.6, 4.2),
) -> Figure:
    """Input–output (hysteresis) loops, one curve per entry (Figs. 6b and 7).

    Parameters
    ----------
    pairs : dict of str to (x, y)
        ``{legend label: (x values, y values)}``, e.g. ``{"circuit": (u, y), "model": (u, ŷ)}``.
    xlabel, ylabel : str
        Axis labels with units.
    """
    ps = _pairs(pairs, "pairs")
    fig, axes = new_figure(figsize=figsize)
    ax = axes[0, 0]
    with _style():
        for label, (x, y) in ps.items():
            ax.plot(x, y, label=label, linewidth=1.1)
        _finish_axes(ax, xlabel=xlabel, ylabel=ylabel, title=title, legend=True)
    return fig


def step_responses(
    t: ArrayLike,
    ref: ArrayLike,
    responses: Mapping[str, ArrayLike],
    *,
    xlabel: str = "time (s)",
    ylabel: str = "output y (V)",
    title: str | None = None,
    ref_label: str = "reference",
    figsize: tuple[float, float] | None = None,
) -> Figure:
    """Closed-loop step responses against their reference (Figs. 8 and 9).

    The reference is drawn dashed in dark grey, the responses in the palette colours.

    Parameters
    ----------
    t : array_like, shape (N,)
        Time axis.
    ref : array_like, shape (N,)
        Reference signal y_ref.
    responses : dict of str to array_like, shape (N,)
        ``{label: output}``, e.g. ``{"compensated": y_c, "no compensation": y_u}``.
    """
    tt = as_signal(t, "t")
    r = as_signal(ref, "ref")
    if r.size != tt.size:
        raise InputError("ref", f"has {r.size} samples but t has {tt.size}")
    ys = _series(responses, "responses", tt.size)
    fig, axes = new_figure(figsize=figsize)
    ax = axes[0, 0]
    with _style():
        ax.plot(tt, r, label=ref_label, **_REF_STYLE)
        for label, y in ys.items():
            ax.plot(tt, y, label=label)
        ax.set_xlim(tt[0], tt[-1])
        _finish_axes(ax, xlabel=xlabel, ylabel=ylabel, title=title, legend=True)
    return fig


def tracking(
    t: ArrayLike,
    ref: ArrayLike,
    y: ArrayLike,
    *,
    xlabel: str = "time (s)",
    ylabel: str = "output y (V)",
    title: str | None = None,
    label: str = "output",
    ref_label: str = "reference",
    figsize: tuple[float, float] | None = (7.5, 4.6),
) -> Figure:
    """Reference tracking (Fig. 10): output against reference above, error ``ref − y`` below.

    Parameters
    ----------
    t, ref, y : array_like, shape (N,)
        Time axis, reference y_ref and measured output y (same units as ``ylabel``).
    """
    tt = as_signal(t, "t")
    r = as_signal(ref, "ref")
    yy = as_signal(y, "y")
    for name, arr in (("ref", r), ("y", yy)):
        if arr.size != tt.size:
            raise InputError(name, f"has {arr.size} samples but t has {tt.size}")
    fig, axes = new_figure(2, 1, figsize=figsize, sharex=True, height_ratios=[2.2, 1.0])
    top, bottom = axes[0, 0], axes[1, 0]
    unit = _unit_of(ylabel)
    with _style():
        top.plot(tt, r, label=ref_label, **_REF_STYLE)
        top.plot(tt, yy, label=label, color=_COLORS[0])
        top.set_xlim(tt[0], tt[-1])
        _finish_axes(top, xlabel="", ylabel=ylabel, title=title, legend=True)
        bottom.plot(tt, r - yy, color=_COLORS[1], linewidth=1.0)
        bottom.axhline(0.0, color="0.4", linewidth=0.8)
        _finish_axes(
            bottom,
            xlabel=xlabel,
            ylabel=f"error{f' ({unit})' if unit else ''}",
            title=None,
            legend=False,
        )
    return fig


def _branch_array(arr: ArrayLike, name: str, n: int) -> np.ndarray:
    """Equilibria of one regime as an ``(n, m)`` array (a 1-D array is one column)."""
    try:
        a = np.asarray(arr, dtype=float)
    except (TypeError, ValueError):
        raise InputError(name, "must be an array of numbers") from None
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[1] < 1:
        raise InputError(name, f"must have shape (M,) or (M, m), got {a.shape}")
    if a.shape[0] != n:
        raise InputError(name, f"has {a.shape[0]} samples but x has {n}")
    if np.isinf(a).any():
        raise InputError(name, "contains an infinite value (use NaN for 'no equilibrium')")
    return a


def draw_bounding_structure(
    ax: Axes,
    x: ArrayLike,
    loading: ArrayLike,
    unloading: ArrayLike,
    loops: Mapping[str, tuple[ArrayLike, ArrayLike]] | None = None,
    *,
    loading_stable: ArrayLike | None = None,
    unloading_stable: ArrayLike | None = None,
    label_prefix: str = "",
) -> Axes:
    """Draw the bounding structure H (Def. 6) on ``ax``, over loops; return ``ax``.

    The one drawing of H: :func:`bounding_structure_overlay` and
    :meth:`hystnarx.analysis.BoundingStructure.plot` both call it. Loops are drawn
    underneath in light colours; the loading (φ = +1) and unloading (φ = −1) equilibrium
    curves ȳ(x̄) of eq. 14 on top, one line per stable branch (the first labelled
    ``f"{label_prefix}loading (φ = +1)"``); where a stability mask is given (Lemma 7,
    eq. 15), locally unstable parts are drawn dotted.

    Parameters
    ----------
    ax : matplotlib Axes
    x : array_like, shape (M,)
        Grid of steady-state inputs x̄.
    loading, unloading : array_like, shape (M,) or (M, m)
        Equilibrium outputs on the grid, one column per branch (as
        :class:`~hystnarx.analysis.BoundingStructure` holds them). NaN leaves a gap.
    loops : dict of str to (x, y), optional
        Loops drawn underneath, e.g. ``{"circuit": (u, y)}``.
    loading_stable, unloading_stable : array_like of bool, optional
        Local stability of each equilibrium (the shape of the branch array); unstable
        points are drawn dotted.
    label_prefix : str
        Put before the legend labels of the branches (e.g. ``"H: "``).

    Raises
    ------
    InputError
        Lengths or shapes that do not match, infinite values.
    """
    xx = as_signal(x, "x")
    branches = {}
    for name, arr, mask in (
        ("loading", loading, loading_stable),
        ("unloading", unloading, unloading_stable),
    ):
        a = _branch_array(arr, name, xx.size)
        if mask is None:
            m = np.ones(a.shape, dtype=bool)
        else:
            m = np.asarray(mask)
            if m.ndim == 1:
                m = m[:, None]
            if m.dtype != bool or m.shape != a.shape:
                raise InputError(f"{name}_stable",
                                 f"must be a bool array of the shape of {name}, {a.shape}")
        branches[name] = (a, m)
    # a loop whose simulation diverged ends in NaN: drawn up to there
    ps = _pairs(loops, "loops", allow_nonfinite=True) if loops else {}
    loop_colors = ["0.62", "#9ecae1", "#fdae6b", "#a1d99b"]
    with _style():
        for i, (label, (lx, ly)) in enumerate(ps.items()):
            ax.plot(lx, ly, color=loop_colors[i % len(loop_colors)], linewidth=1.0, label=label)
        for (name, (a, m)), color, sym in zip(
            branches.items(), (_COLORS[1], _COLORS[0]), ("φ = +1", "φ = −1")
        ):
            for c in range(a.shape[1]):
                col, ok = a[:, c], m[:, c]
                ax.plot(xx, np.where(ok, col, np.nan), color=color, linewidth=2.0,
                        label=f"{label_prefix}{name} ({sym})" if c == 0 else None)
                if (~ok & np.isfinite(col)).any():
                    ax.plot(xx, np.where(~ok, col, np.nan), color=color, linewidth=1.6,
                            linestyle=":",
                            label=f"{label_prefix}{name}, unstable" if c == 0 else None)
    return ax


def bounding_structure_overlay(
    x: ArrayLike,
    loading: ArrayLike,
    unloading: ArrayLike,
    loops: Mapping[str, tuple[ArrayLike, ArrayLike]] | None = None,
    *,
    loading_stable: ArrayLike | None = None,
    unloading_stable: ArrayLike | None = None,
    xlabel: str = "input x (V)",
    ylabel: str = "output y (V)",
    title: str | None = None,
    figsize: tuple[float, float] | None = (5.6, 4.2),
) -> Figure:
    """The bounding structure H (Def. 6) over measured or simulated loops, as a figure.

    A new styled figure drawn by :func:`draw_bounding_structure` (see there for ``x``,
    ``loading``, ``unloading``, ``loops`` and the stability masks), with axis labels,
    title and legend.
    """
    fig, axes = new_figure(figsize=figsize)
    ax = axes[0, 0]
    draw_bounding_structure(ax, x, loading, unloading, loops, loading_stable=loading_stable,
                            unloading_stable=unloading_stable)
    with _style():
        _finish_axes(ax, xlabel=xlabel, ylabel=ylabel, title=title, legend=True)
    return fig


def _unit_of(label: str) -> str:
    """The text inside the last parentheses of an axis label (``"y (V)"`` → ``"V"``)."""
    if label.endswith(")") and "(" in label:
        return label[label.rindex("(") + 1 : -1]
    return ""


# ---------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------
def _check_figure(fig: Figure) -> None:
    if not isinstance(fig, Figure):
        raise InputError("fig", f"must be a matplotlib Figure, got {type(fig).__name__}")
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)


def render_png(fig: Figure, *, dpi: int = DPI) -> bytes:
    """The figure as PNG bytes, without a software tag (deterministic)."""
    _check_figure(fig)
    buf = io.BytesIO()
    with _style():
        fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def render_svg(fig: Figure) -> bytes:
    """The figure as SVG bytes, without date or creator and with stable element ids."""
    _check_figure(fig)
    buf = io.BytesIO()
    with _style():
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    return buf.getvalue()


def save_figure(
    fig: Figure, path_without_ext: str | os.PathLike, *, dpi: int = DPI
) -> tuple[Path, Path]:
    """Write ``fig`` as ``<path>.png`` (raster, ``dpi``) and ``<path>.svg``, atomically.

    A trailing ``.png`` or ``.svg`` on ``path_without_ext`` is dropped; any other suffix is
    kept as part of the name (``"fig.v2"`` → ``fig.v2.png``).

    Returns
    -------
    png_path, svg_path : pathlib.Path
    """
    base = Path(path_without_ext)
    if base.suffix.lower() in (".png", ".svg"):
        base = base.with_suffix("")
    png_path = base.with_name(base.name + ".png")
    svg_path = base.with_name(base.name + ".svg")
    check_output_path(png_path, "path_without_ext")
    png = render_png(fig, dpi=dpi)
    svg = render_svg(fig)
    atomic_write_bytes(png_path, png, name="path_without_ext")
    atomic_write_bytes(svg_path, svg, name="path_without_ext")
    return png_path, svg_path


def simulation_figure(
    t: ArrayLike,
    x: ArrayLike,
    y_sim: ArrayLike,
    y_meas: ArrayLike | None = None,
    *,
    time_unit: str = "s",
    input_name: str | Sequence[str] = "x1",
    output_name: str | None = None,
) -> Figure:
    """Free-run output against time and against each input (``hystnarx simulate --plot``).

    Parameters
    ----------
    t : array_like
        Time axis in ``time_unit`` (s or samples).
    x : array_like, shape (N,) or (N, m)
        The input(s); one x–y panel per input.
    y_sim, y_meas : array_like
        Simulated and (optionally) measured output.
    input_name : str or sequence of str
        Name of each input (axis labels).
    """
    xs = np.asarray(x, dtype=float)
    xs = xs[:, None] if xs.ndim == 1 else xs
    names = [input_name] if isinstance(input_name, str) else list(input_name)
    m = xs.shape[1]
    if len(names) != m:
        raise InputError("input_name", f"names {len(names)} input(s) for {m} input column(s)")
    if m == 1:
        fig = Figure(figsize=(9.0, 4.0), layout="constrained")
        ax1, ax2 = fig.subplots(1, 2, width_ratios=(2, 1))
        loops = [ax2]
    else:  # y(t) across the top, one loop panel per input below
        fig = Figure(figsize=(max(9.0, 3.2 * m), 7.0), layout="constrained")
        grid = fig.add_gridspec(2, m)
        ax1 = fig.add_subplot(grid[0, :])
        loops = [fig.add_subplot(grid[1, j]) for j in range(m)]
    if y_meas is not None:
        ax1.plot(t, y_meas, color="black", lw=1.0, label=f"measured ({output_name})")
    ax1.plot(t, y_sim, color="tab:red", lw=1.0, ls="--", label="free run")
    ax1.set_xlabel(f"time ({time_unit})")
    ax1.set_ylabel("output y")
    for j, ax in enumerate(loops):
        if y_meas is not None:
            ax.plot(xs[:, j], y_meas, color="black", lw=0.8, label="measured")
        ax.plot(xs[:, j], y_sim, color="tab:red", lw=0.8, ls="--", label="free run")
        ax.set_xlabel(f"input {names[j]}")
        ax.set_ylabel("output y")
    for ax in (ax1, *loops):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    return fig


def loop_figure(t: ArrayLike, reference: ArrayLike, y: ArrayLike, u: ArrayLike) -> Figure:
    """Reference and output above, plant input below (``hystnarx loop --plot``); ``t`` in s."""
    fig = Figure(figsize=(8.0, 5.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(t, reference, color="black", lw=1.0, ls="--", label="reference")
    ax1.plot(t, y, color="tab:red", lw=1.0, label="output y")
    ax2.plot(t, u, color="tab:blue", lw=1.0, label="plant input u")
    ax2.set_xlabel("time (s)")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    return fig


def sweep_histograms(
    data: Mapping[str, Mapping[str, ArrayLike]], *, title: str | None = None, bins: int = 30
) -> Figure:
    """Histograms of a robustness sweep's measures, one panel per measure.

    Parameters
    ----------
    data : mapping
        ``{measure: {loop label: values}}``, e.g. ``{"rmse": {"compensated": …,
        "uncompensated": …}}``; non-finite values (diverged or failed variants) are left
        out and counted in the legend.
    title : str, optional
    bins : int
        Bins per panel (shared by the loops of a panel).
    """
    if not isinstance(data, Mapping) or not data:
        raise InputError("data", "must be a non-empty dict {measure: {label: values}}")
    labels = {"rmse": "tracking RMSE (output units)", "overshoot_pct": "overshoot (% of step)",
              "sse_pct": "steady-state error (% of step)", "ripple_pct": "ripple (% of step)"}
    fig, axes = new_figure(1, len(data), figsize=(3.2 * len(data), 3.0))
    with _style():
        for ax, (measure, series) in zip(axes[0], data.items()):
            vals = {str(k): np.asarray(v, dtype=float).reshape(-1) for k, v in series.items()}
            finite = [v[np.isfinite(v)] for v in vals.values()]
            allv = np.concatenate(finite) if finite else np.zeros(0)
            edges = (np.histogram_bin_edges(allv, bins=bins) if allv.size
                     else np.linspace(0.0, 1.0, bins + 1))
            for i, (label, v) in enumerate(vals.items()):
                ok = v[np.isfinite(v)]
                missing = v.size - ok.size
                name = label + (f" ({missing} n/a)" if missing else "")
                ax.hist(ok, bins=edges, alpha=0.6, color=_COLORS[i % len(_COLORS)], label=name)
            _finish_axes(ax, xlabel=labels.get(measure, measure), ylabel="variants",
                         title=None, legend=True)
        if title:
            fig.suptitle(title)
    return fig
