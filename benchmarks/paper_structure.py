"""The paper's cluster structure (eq. 13): what hysteresis it describes, and where it fits.

Three parts, all in free-run validation nRMSE (eq. 8, = SysIdentPy's RRSE) of the fixed
structure of eq. 13 (clusters y, x1, sign(dx1), sign(dy), y*sign(dy), y*sign(dx1)*sign(dy),
unit lags), fitted by least squares (LS, eq. 7) and refined on the free-run error, on the
paper's excitation (filtered noise, 6 Hz Blackman–Harris, 800 Hz, 24 000-sample records,
validation on a fresh seed). "lag only" is the same fit with the clusters y, x1 alone (the
better of LS and refined): when it is as good, the sign terms are not doing the work.

1. eq. 13 itself (the paper's coefficients) on slow sines: the gap between the branches at
   x = 0, the orientation of the loop, and the jump caused by a 0.05 V reversal;
2. ideal operators: play (backlash) of half-width r, a relay switching at input thresholds
   ±w (the fold type of the negative-resistance circuit) plus 0.3 x, 0.3 x + 0.8 sign(Δx)
   (eq. 13's own kind), the same relay switched only after 0.05 V of travel past a reversal,
   and 0.3 x + the stop operator (x − play) of half-width 0.3 V (clockwise, like eq. 13);
3. the circuit presets against the input resistance R1, the excitation RMS and, for the
   ``diode-backlash`` preset, its dead band.

Usage::

    python benchmarks/paper_structure.py [--json]

``paper_structure_best_nrmse`` in the JSON is the best nRMSE (LS or refined) of any circuit
preset as defined (its own R1 and dead band, 2 V RMS excitation);
``paper_structure_best_nrmse_any_variant`` the best over every circuit row of part 3.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
from numba import njit

import hystnarx as hx
from hystnarx.paper_structure import (
    PAPER_VALIDATION_NRMSE,
    fit_paper_structure,
    paper_excitation,
)
from hystnarx.plants.circuit import PRESETS, CircuitParameters, HystereticCircuit
from hystnarx.plants.daq import DAQ

R1_VALUES = (2.5e3, 3.5e3, 5e3, 10e3)
RMS_VALUES = (1.0, 2.0, 4.0)
DEADBANDS = (0.15, 0.3, 0.6, 1.0)
N = 24000


@njit(cache=True)
def _play(u, r):  # pragma: no cover - compiled
    y = np.empty_like(u)
    p = u[0]
    for k in range(u.size):
        if u[k] - p > r:
            p = u[k] - r
        elif u[k] - p < -r:
            p = u[k] + r
        y[k] = p
    return y


@njit(cache=True)
def _relay(u, w):  # pragma: no cover - compiled
    y = np.empty_like(u)
    s = -1.0
    for k in range(u.size):
        if u[k] > w:
            s = 1.0
        elif u[k] < -w:
            s = -1.0
        y[k] = s
    return y


def _delayed(u: np.ndarray) -> np.ndarray:
    """The plant convention: y[k] responds to u[k − 1]."""
    return np.concatenate([[u[0]], u[:-1]])


def _lag_only(u, y, uv, yv) -> float:
    m = hx.identify(u, y, clusters=("y", "x1"), selection="none")
    scores = []
    for model in (m, hx.refine_free_run(m, u, y, max_nfev=50)[0]):
        ys = model.free_run(uv, yv, on_divergence="flag")
        scores.append(hx.nrmse(yv, ys, skip=1) if np.all(np.isfinite(ys)) else math.inf)
    return min(scores)


def _row(u, y, uv, yv, **info) -> dict:
    t = time.perf_counter()
    try:
        fit = fit_paper_structure(u, y, uv, yv)
        ls, rf = fit.nrmse_least_squares, fit.nrmse_refined
        coef = fit.coefficients()
    except hx.HystnarxError as exc:  # e.g. the LS model diverges and refinement cannot start
        ls, rf, coef = math.inf, math.inf, str(exc)
    return {**info, "ls": ls, "refined": rf, "lag_only": _lag_only(u, y, uv, yv),
            "coefficients": coef, "seconds": time.perf_counter() - t}


def eq13_itself() -> dict:
    """Branch gap, orientation and the small-reversal jump of the paper's eq. 13."""
    m = hx.paper_model()
    rows = []
    for amp in (1.0, 3.0):
        for f in (0.25, 1.0, 6.0):
            period = round(800 / f)
            x = amp * np.sin(2 * np.pi * np.arange(4 * period) / period)
            y = m.free_run(x)
            xs, ys = x[-period:], y[-period:]
            dx = np.sign(np.diff(xs))
            near = np.abs(xs[1:]) < 0.05 * amp
            up, down = ys[1:][near & (dx > 0)].mean(), ys[1:][near & (dx < 0)].mean()
            area = 0.5 * float(np.sum(xs[:-1] * ys[1:] - xs[1:] * ys[:-1]))
            rows.append({"amplitude": amp, "frequency": f, "gap_at_x0": float(up - down),
                         "orientation": "clockwise" if area < 0 else "counter-clockwise"})
    # a ramp 0 → 1 V, a reversal of 0.05 V, the ramp resumed: does the output jump?
    ramp = np.linspace(0.0, 1.0, 800)
    back = np.linspace(1.0, 0.95, 40)
    x = np.concatenate([ramp, back, np.linspace(0.95, 1.5, 400)])
    y = m.free_run(x)
    jump = float(y[800 + 39] - y[799])
    bs = hx.bounding_structure(m, (-3.0, 3.0), n=7)
    return {"sines": rows, "reversal_0.05V_jump": jump,
            "bounding_x": bs.x.tolist(), "bounding_loading": bs.loading[:, 0].tolist(),
            "bounding_unloading": bs.unloading[:, 0].tolist()}


def operators() -> list[dict]:
    u = paper_excitation(N, seed=1)
    uv = paper_excitation(N, seed=2)
    rng = np.random.default_rng(0)
    cases = [(f"play r = {r} V", lambda x, r=r: _play(x, r)) for r in (0.05, 0.2, 0.5, 1.0)]
    cases += [(f"relay ±{w} V + 0.3 x", lambda x, w=w: 0.3 * x + _relay(x, w))
              for w in (0.1, 1.0, 2.0)]
    cases += [("0.3 x + 0.8 sign(Δx)", lambda x: 0.3 * x + 0.8 * np.sign(np.diff(x, prepend=x[0])))]
    # the same relay, switched once the input has travelled 0.05 V after a reversal
    cases += [("0.3 x + 0.8 sign(stop 0.05 V)",
               lambda x: 0.3 * x + 0.8 * np.sign(x - _play(x, 0.05)))]
    # clockwise like eq. 13: the stop operator (voltage across a 0.3 V dead band) + 0.3 x
    cases += [("0.3 x + stop 0.3 V", lambda x: 0.3 * x + (x - _play(x, 0.3)))]
    rows = []
    for name, op in cases:
        y = _delayed(op(u)) + 1e-3 * rng.standard_normal(N)
        yv = _delayed(op(uv)) + 1e-3 * rng.standard_normal(N)
        rows.append(_row(u, y, uv, yv, plant=name))
    return rows


def _circuit_records(p: CircuitParameters, rms: float):
    out = []
    for offset in (1, 2):
        u = paper_excitation(N, rms=rms, seed=offset)
        out.append(u)
        out.append(DAQ(HystereticCircuit(p), noise_rms=1e-3, seed=offset).simulate(u))
    return out


def circuits() -> list[dict]:
    rows = []
    for preset in PRESETS:
        base = CircuitParameters.preset(preset)
        for R1 in R1_VALUES:
            rows.append(_row(*_circuit_records(base.replace(R1=R1), 2.0), plant=preset,
                             R1=R1, rms=2.0, deadband=base.deadband, sweep="R1"))
        for rms in RMS_VALUES:
            if rms != 2.0:
                rows.append(_row(*_circuit_records(base, rms), plant=preset, R1=base.R1,
                                 rms=rms, deadband=base.deadband, sweep="rms"))
        if base.topology == "backlash":
            for d in DEADBANDS:
                if d != base.deadband:
                    rows.append(_row(*_circuit_records(base.replace(deadband=d), 2.0),
                                     plant=preset, R1=base.R1, rms=2.0, deadband=d,
                                     sweep="deadband"))
    return rows


def _is_preset(row: dict) -> bool:
    """A row with the preset's own values and the default 2 V RMS excitation."""
    p = CircuitParameters.preset(row["plant"])
    return row["R1"] == p.R1 and row["rms"] == 2.0 and row["deadband"] == p.deadband


def _fmt(v: float) -> str:
    return "diverged" if not math.isfinite(v) else f"{v:.3f}"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    eq13 = eq13_itself()
    ops = operators()
    circ = circuits()
    keys = ("plant", "R1", "rms", "deadband", "ls", "refined", "lag_only")
    as_preset = [r for r in circ if _is_preset(r)]
    best = min(as_preset, key=lambda r: min(r["ls"], r["refined"]))
    best_any = min(circ, key=lambda r: min(r["ls"], r["refined"]))
    result = {
        "paper_nrmse": PAPER_VALIDATION_NRMSE,
        "eq13": eq13,
        "operators": ops,
        "circuits": circ,
        "paper_structure_best_nrmse": min(best["ls"], best["refined"]),
        "paper_structure_best": {k: best[k] for k in keys},
        "paper_structure_best_nrmse_any_variant": min(best_any["ls"], best_any["refined"]),
        "paper_structure_best_any_variant": {k: best_any[k] for k in keys},
        "per_preset": {r["plant"]: {"ls": r["ls"], "refined": r["refined"],
                                    "lag_only": r["lag_only"]} for r in as_preset},
        "seconds": time.perf_counter() - t0,
    }
    if args.json:
        print(json.dumps(result, default=lambda v: None if not math.isfinite(v) else v))
        return result
    print("eq. 13 (paper's coefficients) on sines: branch gap at x = 0 (V), orientation")
    for r in eq13["sines"]:
        print(f"  {r['amplitude']:.0f} V, {r['frequency']:g} Hz: gap {r['gap_at_x0']:.3f}, "
              f"{r['orientation']}")
    print(f"  jump of y after a 0.05 V reversal: {eq13['reversal_0.05V_jump']:.3f} V")
    print("\n| plant | LS | refined | lag only |\n|---|---|---|---|")
    for r in ops:
        print(f"| {r['plant']} | {_fmt(r['ls'])} | {_fmt(r['refined'])} | "
              f"{_fmt(r['lag_only'])} |")
    print("\n| preset | R1 (kΩ) | rms (V) | dead band (V) | LS | refined | lag only |")
    print("|---|---|---|---|---|---|---|")
    for r in circ:
        d = "–" if r["deadband"] is None else f"{r['deadband']:g}"
        print(f"| {r['plant']} | {r['R1'] / 1e3:g} | {r['rms']:g} | {d} | {_fmt(r['ls'])} | "
              f"{_fmt(r['refined'])} | {_fmt(r['lag_only'])} |")
    b, a = result["paper_structure_best"], result["paper_structure_best_any_variant"]
    print(f"\npaper_structure_best_nrmse = {result['paper_structure_best_nrmse']:.4f} "
          f"(preset {b['plant']} as defined, 2 V rms; paper 0.1263)")
    print(f"best over every row: {result['paper_structure_best_nrmse_any_variant']:.4f} "
          f"({a['plant']}, R1 {a['R1'] / 1e3:g} kΩ, rms {a['rms']:g} V, dead band "
          f"{a['deadband']} V)  [{result['seconds']:.0f} s]")
    return result


if __name__ == "__main__":
    main()
