"""Where a compensated loop loses to the PID alone: the reference prefilter's trade-off.

For one plant of ``benchmarks/control_zoo.py`` this designs the loops exactly as the zoo
does (``prepare_design`` with a 20 s identification record, ``design_variant``) and runs
the zoo's own references (its steps, and sines at 1/8, 1/4 and 1/2 of the PID alone's
closed-loop bandwidth) on the NARX-inverse loop (consistent sign mode) with the prefilter
the design chose, with none, and with a grid of rate and acceleration limits. Each row
gives the worst step overshoot, the RMSE on each sine, and the ratio RMSE(PID alone) /
RMSE(loop) at half the bandwidth, the figure of the zoo's ``ratio_vs_pid_min``.

This is a diagnosis, not a design: the grid rows are not selected on anything, and the
zoo's figures come from the designed prefilter only. It shows what the design's
overshoot goal costs on the sines, and so whether a prefilter of these kinds can meet
both of the zoo's targets (≥ 3× at half the bandwidth, ≤ 5 % overshoot).

Run:  python benchmarks/prefilter_tradeoff.py [--plant NAME] [--structure S] [--json]
(about 1 min for the Bouc–Wen actuator).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from control_zoo import (
    CIRCUIT_RANGE,
    PLANTS,
    SEED,
    SINE_FRACTIONS,
    closed_loop_bandwidth,
    sine_reference,
    step_reference,
)

from hystnarx.control.loopquality import step_quality
from hystnarx.control.tuning import fopdt_approximation
from hystnarx.design import design_variant, prepare_design
from hystnarx.design.procedure import TUNE_LEVELS, VERIFY_LEVELS, selection_steps_overshoot
from hystnarx.errors import DivergenceError
from hystnarx.plants import make_plant

#: (rate, acceleration) limits tried besides the designed one and none, as multiples of
#: the design's first rate limit (the plant's slew fraction) and absolute accelerations
#: relative to the curvature of the half-bandwidth sine (1 passes it just whole)
RATE_FACTORS = (1.0, 1 / 16, 1 / 64)
ACCEL_FACTORS = (4.0, 2.0, 1.5, 1.25, 1.0, 0.5)


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e * e)))


def _design_steps(runner, gains, hold: int) -> dict:
    """Worst overshoot (%) on the design's own steps: its tuning steps (20-80 % of the
    range, what its goal is judged on) and its selection steps (6-12 %, from rest)."""
    try:
        _, q = runner.steps(gains, TUNE_LEVELS, hold)
        tuning = max(s.overshoot_pct for s in q) if q else math.inf
        small = selection_steps_overshoot(runner, gains, hold)
    except DivergenceError:
        return {"tuning_steps_overshoot_pct": math.inf, "small_steps_overshoot_pct": math.inf}
    return {"tuning_steps_overshoot_pct": float(tuning),
            "small_steps_overshoot_pct": float(small)}


def _evaluate(runner, gains, steps, sines, fs: float) -> dict:
    levels, r_steps, hold, start = steps
    try:
        res = runner.run(r_steps, gains)
        prev = [start, *levels[:-1]]
        ov, worst = max((step_quality(res.y[(i + 1) * hold:(i + 2) * hold],
                                      res.u[(i + 1) * hold:(i + 2) * hold], level=float(lv),
                                      fs=fs, y_initial=float(p0)).overshoot_pct,
                         (float(p0), float(lv)))
                        for i, (lv, p0) in enumerate(zip(levels, prev, strict=True)))
        rmse = {}
        for key, (r, skip) in sines.items():
            rmse[key] = _rms(runner.run(r, gains).y[skip:] - r[skip:])
    except DivergenceError:
        return {"overshoot_pct": math.inf, "worst_step": None,
                "rmse": {k: math.inf for k in sines}}
    return {"overshoot_pct": float(ov), "worst_step": worst, "rmse": rmse}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--plant", default="bouc-wen-actuator", choices=PLANTS)
    p.add_argument("--structure", default="feedforward", choices=("feedforward", "series"))
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    kw = {"u_min": CIRCUIT_RANGE[0], "u_max": CIRCUIT_RANGE[1]} if a.plant.startswith(
        "circuit") else {}
    inputs = prepare_design(make_plant(a.plant), seed=0, identification_s=20.0, **kw)
    fs = inputs.fs
    pid = design_variant(inputs, compensator=None)
    bw = closed_loop_bandwidth(pid.gains, pid.tf, fs)
    steps = step_reference(inputs.output_range, fs, SEED + PLANTS.index(a.plant))
    sines = {f"sine_{f:g}bw": sine_reference(inputs.output_range, fs, f * bw)
             for f in SINE_FRACTIONS}
    half = f"sine_{SINE_FRACTIONS[-1]:g}bw"
    baseline = _evaluate(pid.runner, pid.gains, steps, sines, fs)
    design = design_variant(inputs, compensator="narx", structure=a.structure,
                            sign_mode="consistent")
    run = design.runner
    designed = (run.max_step, run.max_accel)
    lo, hi = inputs.output_range
    omega = 2 * np.pi * SINE_FRACTIONS[-1] * bw / fs  # rad/sample
    curvature = 0.35 * (hi - lo) * omega**2  # the zoo's sine amplitude is 35 % of the range
    first_rate = _first_rate(design, designed[0])
    grid = [("designed", *designed), ("none", math.inf, math.inf)]
    grid += [(f"rate {f:g}× first", f * first_rate, math.inf) for f in RATE_FACTORS]
    grid += [(f"accel {f:g}× sine curvature", first_rate, f * curvature)
             for f in ACCEL_FACTORS]
    rows = []
    hold = design.verification.step_run.y.shape[0] // (len(VERIFY_LEVELS) + 1)
    for label, rate, accel in grid:
        run.max_step, run.max_accel = rate, accel
        row = _evaluate(run, design.gains, steps, sines, fs)
        row.update(_design_steps(run, design.gains, hold))
        row.update(prefilter=label, rate=rate, accel=accel,
                   ratio_vs_pid=baseline["rmse"][half] / row["rmse"][half])
        rows.append(row)
    run.max_step, run.max_accel = designed
    tau = fopdt_approximation(inputs.plant_tf.tf).time_constant
    out = {"plant": a.plant, "structure": a.structure, "pid_bandwidth_hz": bw,
           "fopdt_time_constant_samples": tau,
           "half_bandwidth_sine_curvature": curvature, "pid_alone": baseline, "rows": rows}
    if a.json:
        print(json.dumps(out, indent=1, default=lambda v: None))
        return 0
    print(f"{a.plant}, {a.structure} NARX-inverse loop; PID alone: overshoot "
          f"{baseline['overshoot_pct']:.1f} %, sines " + ", ".join(
              f"{k} {v:.4g}" for k, v in baseline["rmse"].items()))
    print(f"plant TF's FOPDT time constant {tau:.3g} samples (the design's first "
          "acceleration trials need more than 1 sample; its rounding trials run on any lag); "
          "half-bandwidth sine curvature "
          f"{curvature:.3g} per sample²")
    print("overshoot %: on the zoo's steps (worst step), on the design's tuning steps and on "
          "its small selection steps from rest")
    print(f"{'prefilter':<28} {'rate':>9} {'accel':>9} {'overshoot %':>11} {'worst step':>13} "
          f"{'tuning %':>9} {'small %':>8} "
          + " ".join(f"{k:>12}" for k in sines) + f" {'ratio 0.5bw':>11}")
    for r in rows:
        ws = "-" if r["worst_step"] is None else "{:.2f}→{:.2f}".format(*r["worst_step"])
        print(f"{r['prefilter']:<28} {r['rate']:>9.3g} {r['accel']:>9.3g} "
              f"{r['overshoot_pct']:>11.2f} {ws:>13} "
              f"{r['tuning_steps_overshoot_pct']:>9.2f} {r['small_steps_overshoot_pct']:>8.2f} "
              + " ".join(f"{r['rmse'][k]:>12.4g}" for k in sines)
              + f" {r['ratio_vs_pid']:>11.3g}")
    return 0


def _first_rate(design, designed_rate: float) -> float:
    """The design's first rate limit (its first tuning trial's), else the designed one."""
    trials = getattr(design.tuning, "trials", ())
    return float(trials[0][1]) if trials and math.isfinite(trials[0][1]) else designed_rate


if __name__ == "__main__":
    sys.exit(main())
