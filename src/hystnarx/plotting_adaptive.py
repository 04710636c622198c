"""The report figure of adaptive compensation: parameters over time, tracking error compared.

:func:`adaptive_figure` draws, from plain arrays, the two panels of the adaptive report:

* top: the parameters θ_i(t) the adaptive inverse law used (eq. 16 with θ re-estimated by
  recursive least squares, :mod:`hystnarx.inverse.adaptive`), each relative to its value at
  the start, ``θ_i(t) / θ_i(0)``, beside the plant's drift factors when they are known
  (:class:`~hystnarx.plants.Drift`: hysteresis width and lag gain);
* bottom: the tracking error ``y − r`` of each loop (fixed, adaptive, freshly identified)
  over time, with the RMSE of each over the scored window in the legend; the vertical
  scale is that of the errors after the first 5 % of the run (the start-up transient is
  clipped).

:func:`drift_scenario_figure` feeds it a
:func:`~hystnarx.adaptive_scenarios.run_drift_scenario` result. Figures are built on an Agg
canvas through :func:`hystnarx.plotting.new_figure` (no pyplot); save them with
:func:`hystnarx.plotting.save_figure`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from ._validation import as_signal
from .errors import InputError
from .plotting import new_figure

if TYPE_CHECKING:  # pragma: no cover
    from .adaptive_scenarios import DriftScenarioResult

__all__ = ["adaptive_figure", "drift_scenario_figure"]

#: Line colours of the loops (Okabe & Ito): fixed, adaptive, fresh, others.
_LOOP_COLORS = {"fixed": "#D55E00", "adaptive": "#0072B2", "fresh": "#009E73"}
_DRIFT_STYLE = {"color": "0.3", "linewidth": 1.2}


def _relative(parameters: np.ndarray) -> np.ndarray:
    """``θ(t) / θ(0)`` per column; columns that start at 0 are shown as ``1 + θ(t)``."""
    first = parameters[0]
    scale = np.where(first != 0.0, first, 1.0)
    offset = np.where(first != 0.0, 0.0, 1.0)
    return parameters / scale + offset


def adaptive_figure(
    t_parameters: ArrayLike,
    parameters: ArrayLike,
    terms: Sequence[str],
    t: ArrayLike,
    errors: Mapping[str, ArrayLike],
    *,
    scales: Mapping[str, ArrayLike] | None = None,
    scored_from: float | None = None,
    output_unit: str = "V",
    title: str | None = None,
    axes: Sequence[Axes] | None = None,
) -> Figure:
    """Parameters of the adaptive law over time (top) and tracking errors (bottom).

    Parameters
    ----------
    t_parameters : array, shape (M,)
        Times (s) of the rows of ``parameters``.
    parameters : array, shape (M, n_terms)
        θ the adaptive law used (``AdaptiveLoopResult.parameters``).
    terms : sequence of str
        The model's terms, one per column.
    t : array, shape (N,)
        Time (s) of the errors.
    errors : mapping of str to array, shape (N,)
        ``y − r`` of each loop, e.g. ``{"fixed": …, "adaptive": …, "fresh": …}``.
    scales : mapping of str to array, shape (N,), optional
        Drift factors of the plant over ``t`` (e.g. ``{"width": …, "gain": …}``), drawn as
        dashed lines in the top panel.
    scored_from : float, optional
        Start (s) of the scored window: shaded, and the RMSE in the legend is taken over it
        (default: the whole run).
    output_unit : str
        Unit of the output (axis label).
    title : str, optional
    axes : pair of matplotlib Axes, optional
        Draw into these (top, bottom), e.g. from ``pyplot.subplots(2, 1, sharex=True)``;
        default: a new figure on an Agg canvas (:func:`hystnarx.plotting.new_figure`).

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into.
    """
    tp = as_signal(t_parameters, "t_parameters")
    theta = np.asarray(parameters, dtype=np.float64)
    if theta.ndim != 2 or theta.shape[0] != tp.size:
        raise InputError("parameters", f"must have shape ({tp.size}, n_terms), got "
                                       f"{theta.shape}")
    if not np.all(np.isfinite(theta)):
        raise InputError("parameters", "must be finite")
    terms = [str(s) for s in terms]
    if len(terms) != theta.shape[1]:
        raise InputError("terms", f"has {len(terms)} names for {theta.shape[1]} columns")
    tt = as_signal(t, "t")
    if not isinstance(errors, Mapping) or not errors:
        raise InputError("errors", "must be a non-empty dict {loop: y − r}")
    errs = {}
    for name, e in errors.items():
        arr = as_signal(e, f"errors[{name!r}]")
        if arr.size != tt.size:
            raise InputError(f"errors[{name!r}]", f"has {arr.size} samples but t has {tt.size}")
        errs[str(name)] = arr
    window = np.ones(tt.size, dtype=bool) if scored_from is None else tt >= float(scored_from)
    if not window.any():
        raise InputError("scored_from", f"is after the end of the run ({tt[-1]:g} s)")
    if axes is None:
        fig, grid = new_figure(2, 1, figsize=(7.5, 5.6), sharex=True)
        ax1, ax2 = grid[:, 0]
    else:
        if len(axes) != 2 or not all(isinstance(a, Axes) for a in axes):
            raise InputError("axes", "must be two matplotlib Axes (top, bottom)")
        ax1, ax2 = axes
        fig = ax1.figure
    rel = _relative(theta)
    for j, name in enumerate(terms):
        ax1.plot(tp, rel[:, j], lw=1.3, label=f"θ[{name}]")
    for (name, s), ls in zip((scales or {}).items(), ("--", ":", "-.")):
        arr = as_signal(s, f"scales[{name!r}]")
        if arr.size != tt.size:
            raise InputError(f"scales[{name!r}]", f"has {arr.size} samples but t has "
                                                  f"{tt.size}")
        ax1.plot(tt, arr, ls=ls, label=f"plant {name} factor", **_DRIFT_STYLE)
    ax1.set_ylabel("relative to t = 0")
    ax1.set_title(title or "Adaptive inverse: parameters over time", loc="left")
    ax1.legend(loc="best", fontsize="small", ncol=2)
    for name, e in errs.items():
        rmse = float(np.sqrt(np.mean(e[window] ** 2)))
        ax2.plot(tt, e, lw=1.0, color=_LOOP_COLORS.get(name),
                 zorder=3 if name == "adaptive" else 2,  # the adaptive loop on top
                 label=f"{name} (RMSE {rmse:.3g} {output_unit})")
    # the start-up transient (the loop catching the reference) would flatten the rest
    settled = tt >= tt[0] + 0.05 * (tt[-1] - tt[0])
    peak = max(float(np.max(np.abs(e[settled]))) for e in errs.values())
    if peak > 0:
        ax2.set_ylim(-1.25 * peak, 1.25 * peak)
    if scored_from is not None:
        ax2.axvspan(float(scored_from), tt[-1], color="0.92", zorder=0, label="scored window")
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel(f"tracking error y − r ({output_unit})")
    ax2.set_title("Tracking error: fixed vs adaptive compensation", loc="left")
    ax2.legend(loc="best", fontsize="small")
    return fig


def drift_scenario_figure(result: DriftScenarioResult, *, title: str | None = None,
                          axes: Sequence[Axes] | None = None) -> Figure:
    """:func:`adaptive_figure` of a :func:`~hystnarx.adaptive_scenarios.run_drift_scenario`
    result: θ of the adaptive loop with the drift factors, and the three loops' errors with
    their RMSE over the scored last ``score_s`` seconds."""
    from .adaptive_scenarios import DriftScenarioResult

    if not isinstance(result, DriftScenarioResult):
        raise InputError("result", f"must be a DriftScenarioResult, got "
                                   f"{type(result).__name__}")
    loop = result.loops["adaptive"]
    return adaptive_figure(
        loop.t_parameters, loop.parameters, loop.terms, result.t, result.tracking_error,
        scales={"width": result.width_scale, "gain": result.gain_scale},
        scored_from=float(result.t[-1] + result.t[1] - result.score_s),
        title=title or f"{result.plant}: drifting plant, adaptive vs fixed inverse",
        axes=axes)
