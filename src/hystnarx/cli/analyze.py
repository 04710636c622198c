"""The ``hystnarx`` commands analyze: steady state and bounding structure (Def. 5–6, Lemma
7, eq. 14–15).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from typing import Any

from ..errors import HystnarxError, InputError
from ._base import (
    _UI,
    _check_plot,
    _command,
    _fmt,
    _load_model,
    _one_line,
    _save_figure,
)

# ------------------------------------------------------------------------------- analyze

#: Largest |x̄| ``analyze --x-range`` accepts: beyond, squares and products of the model's
#: terms leave the float range.
X_RANGE_LIMIT = 1e100


def _configure_analyze(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model file")
    p.add_argument("--x-range", nargs=2, type=float, metavar=("LO", "HI"),
                   help="range of the steady input x̄ (default: the range seen at "
                        "identification, stored in the model file)")
    p.add_argument("--input", type=int, default=1, metavar="I",
                   help="analysed input x_I (default 1); others are held at 0")
    p.add_argument("--points", type=int, default=201, help="grid points over the range (201)")
    p.add_argument("--at", type=float, action="append", metavar="X",
                   help="list the equilibria at x̄ = X (repeatable; default: mid-range)")
    p.add_argument("--output-direction", default="follow",
                   help="sign(Δy) in steady state: follow, opposite or a number (follow)")
    p.add_argument("--period", type=int, default=4000,
                   help="samples per cycle of the slow loop that confirms Lemma 7 (4000)")
    p.add_argument("--plot", metavar="FIG.png", help="plot the bounding structure H (Def. 6)")


def _direction(text: str) -> str | float:
    if text in ("follow", "opposite"):
        return text
    try:
        return float(text)
    except ValueError:
        raise InputError("--output-direction",
                         f"must be 'follow', 'opposite' or a number, got {text!r}") from None


def _x_range(model: Any, given: Sequence[float] | None, input: int) -> tuple[float, float]:
    if given is not None:
        lo, hi = given
    else:
        ranges = model.metadata.get("input_range")
        try:
            lo, hi = (float(v) for v in ranges[input - 1])
        except (TypeError, ValueError, IndexError, KeyError):
            raise InputError("--x-range", "is required (the model file does not record the "
                                          f"range of input x{input})") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise InputError("--x-range", f"needs finite LO < HI, got {lo:g} {hi:g}")
    if max(abs(lo), abs(hi)) > X_RANGE_LIMIT:
        raise InputError("--x-range", f"must lie within ±{X_RANGE_LIMIT:g} (polynomial terms "
                                      f"overflow beyond), got {lo:g} {hi:g}")
    return lo, hi


@_command(
    "analyze",
    help="clusters, equilibria, stability intervals and bounding structure (Def. 5–6, "
         "Lemma 7)",
    example="hystnarx analyze model.json --x-range -20 20 --plot bounding.png",
    configure=_configure_analyze,
)
def _run_analyze(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    from .. import analysis

    plot = _check_plot(args.plot)
    model = _load_model(args.model)
    analysis.check_analysable(model)  # before the first line of the report
    if not 1 <= args.input <= model.n_inputs:
        raise InputError("--input", f"must be between 1 and {model.n_inputs}, got {args.input}")
    lo, hi = _x_range(model, args.x_range, args.input)
    direction = _direction(args.output_direction)
    at = args.at or [0.5 * (lo + hi)]
    ui.say(f"{model!r} from {args.model}")
    drawn = _input_label(model, args.input)
    if model.n_inputs > 1:
        ui.say(f"analysed input: {drawn}; the other inputs are held at 0")
    ui.say()
    ui.say("Cluster coefficients (Def. 5)")
    ui.say(analysis.cluster_table(model))
    clusters = {str(k): v for k, v in analysis.cluster_coefficients(model).items()}

    ui.say()
    ui.say("Equilibria (eq. 5, 14)")
    eq_rows = []
    for xv in at:
        for regime in (1, -1):
            eqs = analysis.equilibria(model, xv, regime=regime, input=args.input,
                                      output_direction=direction)
            name = "loading" if regime == 1 else "unloading"
            if not eqs:
                ui.say(f"  x̄{args.input} = {xv:g}, {name}: no real equilibrium")
            for e in eqs:
                ui.say(f"  x̄{args.input} = {xv:g}, {name}: {e}")
                eq_rows.append({"x_bar": xv, "regime": regime, "y": e.y, "stable": e.stable,
                                "spectral_radius": e.spectral_radius})

    ui.say()
    ui.say("Stability interval of sign(Δy) (eq. 15)")
    intervals: dict[str, Any] = {}
    try:
        found = analysis.stability_interval(model, input=args.input, x_bar=at[0],
                                            output_direction=direction)
    except HystnarxError as exc:
        ui.say(f"  not applicable: {_one_line(exc)}")
        intervals = {"error": _one_line(exc)}
    else:
        for regime, si in found.items():
            ui.say(f"  {si}")
            intervals["loading" if regime == 1 else "unloading"] = {
                "intervals": [list(iv) for iv in si.intervals], "method": si.method}

    ui.status(f"checking Lemma 7 on [{lo:g}, {hi:g}] ({args.points} points, slow loop of "
              f"{2 * args.period} samples)")
    verdict = analysis.hysteresis_check(model, (lo, hi), n=args.points, input=args.input,
                                        output_direction=direction, period=args.period)
    ui.say()
    ui.say(str(verdict))
    ui.say(f"  loop area of the slow free-run loop: {_fmt(verdict.loop_area)}; "
           f"area between the branches of H: {_fmt(verdict.bounding_area)}")
    ui.say()
    ui.say(str(verdict.structure))
    inv = _invertibility(model, args.input, lo, hi, ui)
    if plot is not None:
        ax = verdict.structure.plot(loops=[(verdict.x_sim, verdict.y_sim)],
                                    loop_labels=["slow loading–unloading (free run)"],
                                    units="model units")
        held = "; other inputs held at 0" if model.n_inputs > 1 else ""
        ax.set_xlabel(f"input {drawn} (model units{held})")
        _save_figure(ax.figure, plot)
        ui.say(f"figure written to {plot} (H and the slow loop against input {drawn}{held})")
    return {
        "command": "analyze", "x_range": [lo, hi], "input": args.input,
        "clusters": clusters, "equilibria": eq_rows, "stability_interval": intervals,
        "lemma7": {"verdict": verdict.verdict, "reasons": verdict.reasons,
                   "loop_area": verdict.loop_area, "bounding_area": verdict.bounding_area},
        "invertibility": inv,
        "plot_file": None if plot is None else str(plot),
    }


def _input_label(model: Any, input: int) -> str:
    """``x2 (v)``: the model input and, when the model file records it, its data column."""
    names = model.metadata.get("inputs")
    if (isinstance(names, list) and len(names) == model.n_inputs
            and isinstance(names[input - 1], str) and names[input - 1].strip()):
        return f"x{input} ({_one_line(names[input - 1])})"
    return f"x{input}"


def _invertibility(model: Any, input: int, lo: float, hi: float, ui: _UI) -> dict[str, Any]:
    """Print the inverse's verdict over the range (issue 13); its JSON summary."""
    from ..inverse.invertibility import invertibility

    ui.say()
    if model.n_inputs != 1:
        ui.say("Invertibility: not analysed (multi-input model)")
        return {"ok": None, "reasons": ["multi-input model"]}
    rep = invertibility(model, input=input, x_range=(lo, hi))
    ui.say(str(rep))
    return {"ok": rep.ok, "reasons": rep.reasons, "min_gain": rep.min_gain,
            "max_zero_modulus": rep.max_zero_modulus,
            "zeros": [[float(z.real), float(z.imag)] for z in rep.zeros],
            "sign_consistent": rep.sign_consistent}
