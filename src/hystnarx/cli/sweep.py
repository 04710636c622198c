"""The ``hystnarx sweep`` command: Monte Carlo robustness of a designed loop."""

from __future__ import annotations

import argparse
import math
from typing import Any

from ..errors import InputError
from ._base import _UI, _check_out, _check_plot, _command, _fmt, _save_figure, _split_list


def _configure_sweep(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", default="circuit:paper-dynamics",
                   help="built-in plant (see 'hystnarx plants'; default circuit:paper-dynamics)")
    p.add_argument("--model", metavar="MODEL.json",
                   help="model of the inverse compensator; without it only the "
                        "uncompensated loop runs")
    p.add_argument("--gains", metavar="GAINS.json", required=True,
                   help="PID gains of the compensated loop ('hystnarx tune -o')")
    p.add_argument("--baseline-gains", metavar="GAINS.json",
                   help="PID gains of the uncompensated loop (default: --gains)")
    p.add_argument("--no-uncompensated", action="store_true",
                   help="run the compensated loop only")
    p.add_argument("--structure", choices=("series", "feedforward"), default="series",
                   help="series: PID -> inverse -> plant (Fig. 5, default); feedforward: "
                        "u = inverse(r) + PID(r - y)")
    p.add_argument("--reference-rate", type=float, metavar="PER_SAMPLE",
                   help="compensated loop: largest reference change per sample the "
                        "controller sees (a prefilter, as 'hystnarx design' tunes it; "
                        "default none)")
    p.add_argument("--reference-accel", type=float, metavar="PER_SAMPLE2",
                   help="compensated loop: largest change per sample of the reference's "
                        "change (the prefilter's acceleration limit, as 'hystnarx design' "
                        "tunes it; default none)")
    p.add_argument("--n", type=int, default=100, help="number of plant variants (100)")
    p.add_argument("--tolerance", type=float, metavar="FRACTION",
                   help="circuit: every R, L, C within ± this fraction (default 0.05 for the "
                        "circuit, none otherwise; 0 for none)")
    p.add_argument("--distribution", choices=("uniform", "normal"), default="uniform",
                   help="of the tolerance: uniform, or normal with ± tolerance as 3 sigma")
    p.add_argument("--param", action="append", default=[], metavar="NAME=KIND:A:B",
                   help="a plant parameter to vary, e.g. half_width=uniform:0.4:0.8 or "
                        "R1=normal:3500:50 (repeatable)")
    p.add_argument("--levels", metavar="V1,V2,...",
                   help="step levels of the reference set (default: the plant's)")
    p.add_argument("--noise-rms", type=float, default=0.0,
                   help="RMS of the measurement noise, output units (0)")
    p.add_argument("--u-min", type=float, help="actuator lower limit (default: the plant's, "
                                               "else -10)")
    p.add_argument("--u-max", type=float, help="actuator upper limit (default: the plant's, "
                                               "else 10)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask cluster: 'tcp://host:8786', or 'local' for a Dask "
                        "LocalCluster (default: local processes)")
    p.add_argument("--workers", type=int, help="local processes or LocalCluster workers "
                                               "(default: the usable cores)")
    p.add_argument("--seed", type=int, default=0, help="seed of the draws (0)")
    p.add_argument("-o", "--out", metavar="TABLE.csv", help="write the table (one row per "
                                                            "variant)")
    p.add_argument("--plot", metavar="HIST.png", help="histograms of RMSE, overshoot, SSE")


def _parse_param(text: str) -> tuple[str, tuple[str, float, float]]:
    name, sep, dist = text.partition("=")
    parts = dist.split(":")
    if not sep or not name.strip() or len(parts) != 3:
        raise InputError("--param", f"must be NAME=KIND:A:B, got {text!r}")
    try:
        a, b = float(parts[1]), float(parts[2])
    except ValueError:
        raise InputError("--param", f"A and B must be numbers, got {text!r}") from None
    return name.strip(), (parts[0].strip(), a, b)


def _limits(args: argparse.Namespace) -> tuple[float, float]:
    from ..plants import make_plant

    plant = make_plant(args.plant)
    lo, hi = getattr(plant, "input_range", (-10.0, 10.0))
    return (lo if args.u_min is None else args.u_min, hi if args.u_max is None else args.u_max)


@_command(
    "sweep",
    help="robustness sweep: a designed loop on N plant variants (tolerances, noise), "
         "compensated and uncompensated",
    example="hystnarx sweep --plant circuit:paper-dynamics --model model.json "
            "--gains gains.json --n 1000 --tolerance 0.05 --workers 2 -o table.csv "
            "--plot hist.png",
    configure=_configure_sweep,
)
def _run_sweep(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    out = _check_out(args.out, "-o")
    plot = _check_plot(args.plot)
    from ..control.pid import PIDGains
    from ..narx.model import PolynomialNARX
    from ..sweep import LoopSpec, default_references, robustness_sweep

    model = PolynomialNARX.load(args.model) if args.model else None
    gains = PIDGains.load(args.gains)
    baseline = PIDGains.load(args.baseline_gains) if args.baseline_gains else None
    u_min, u_max = _limits(args)
    spec = LoopSpec(args.plant, model, gains, baseline_gains=baseline, u_min=u_min,
                    u_max=u_max, noise_rms=args.noise_rms,
                    compare_uncompensated=not args.no_uncompensated,
                    structure=args.structure,
                    reference_rate=(math.inf if args.reference_rate is None
                                    else args.reference_rate),
                    reference_accel=(math.inf if args.reference_accel is None
                                     else args.reference_accel))
    tolerance = args.tolerance
    if tolerance is None and args.plant.startswith("circuit:"):
        tolerance = 0.05
    if tolerance == 0:
        tolerance = None
    params = dict(_parse_param(t) for t in args.param)
    levels = None
    if args.levels:
        try:
            levels = [float(v) for v in _split_list(args.levels, "--levels")]
        except ValueError:
            raise InputError("--levels", f"must be numbers, got {args.levels!r}") from None
    refs = default_references(spec, levels=levels)
    ui.status(f"sweeping {args.n} variants of {args.plant}"
              + (f" on {args.scheduler}" if args.scheduler else ""))
    res = robustness_sweep(spec, n_variants=args.n, tolerance=tolerance,
                           distribution=args.distribution, parameters=params or None,
                           references=refs, scheduler=args.scheduler, n_workers=args.workers,
                           seed=args.seed, progress=not args.quiet and not args.json)
    if out is not None:
        res.to_csv(out)
    if plot is not None:
        _save_figure(res.figure(), plot)
    summary = res.summary()
    ui.say(f"{len(res)} variants, {len(res.failures)} failed, {res.time_s:.1f} s")
    for key in ("compensated", "uncompensated"):
        block = summary.get(key)
        if block is None:
            continue
        ui.say(f"{key}: stable {_fmt(block['stable_fraction'], '.1%')}, diverged "
               f"{_fmt(block['diverged_fraction'], '.1%')}")
        for m in ("rmse", "sse_pct", "overshoot_pct", "ripple_pct"):
            q = block[m]
            text = "n/a" if q is None else " / ".join(_fmt(q[k]) for k in ("q05", "q50", "q95"))
            ui.say(f"  {m:<14} 5/50/95 %: {text}")
    for f in res.failures[:5]:
        ui.say(f"variant {f['index']} failed: {f['error']} (values {f['config']['values']})")
    return {"command": "sweep", "plant": args.plant, "structure": args.structure,
            "n_variants": len(res),
            "tolerance": tolerance, "parameters": params, "seed": args.seed,
            "summary": summary,
            "failures": [{"index": f["index"], "error": f["error"],
                          "values": f["config"]["values"]} for f in res.failures],
            "time_s": res.time_s, "table": str(out) if out else None,
            "plot": str(plot) if plot else None}
