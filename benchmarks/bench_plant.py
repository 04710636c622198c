"""Benchmark of the hysteretic-circuit plant: real-time factor and accuracy against Radau.

Speed: 60 s of the paper's excitation (filtered noise, 6 Hz cut-off, 800 Hz = 48 000
samples) through :class:`~hystnarx.plants.circuit.HystereticCircuit`, timed after a warm-up
call (so numba compilation / cache loading is excluded; the first-call time is reported
separately). The real-time factor is signal duration / wall time (target ≥ 100).

Accuracy: RMS difference at the sample instants against scipy ``solve_ivp(method="Radau",
rtol=1e-9)`` on a shorter record (``--radau-seconds``, default 0.25 s = 200 samples; Radau's
Python right-hand side makes long records slow). Target ≤ 1 mV.

Usage::

    python benchmarks/bench_plant.py [--preset paper-dynamics] [--radau-seconds 0.5] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from hystnarx.plants.circuit import PRESETS, HystereticCircuit, simulate_radau
from hystnarx.signals import filtered_noise


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper-dynamics", choices=sorted(PRESETS))
    ap.add_argument("--seconds", type=float, default=60.0, help="signal for the speed test (s)")
    ap.add_argument("--radau-seconds", type=float, default=0.25, help="record for Radau (s)")
    ap.add_argument("--repeat", type=int, default=5, help="timed repetitions (best is kept)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)

    fs = 800.0
    t0 = time.perf_counter()
    plant = HystereticCircuit(preset=args.preset, fs=fs)
    u = filtered_noise(fs=fs, duration=args.seconds, rms=1.0, seed=0)
    plant.simulate(u[:10])
    first_call = time.perf_counter() - t0
    best = math.inf
    for _ in range(args.repeat):
        t = time.perf_counter()
        y = plant.simulate(u)
        best = min(best, time.perf_counter() - t)
    jumps = int(np.sum(np.abs(np.diff(np.sign(y))) > 0))

    ur = u[: round(args.radau_seconds * fs)]
    t = time.perf_counter()
    yr = simulate_radau(ur, plant.params, fs=fs, rtol=1e-9, atol=1e-10)
    radau_time = time.perf_counter() - t
    yo = plant.simulate(ur)
    d = yo - yr
    result = {
        "preset": args.preset,
        "samples": int(u.size),
        "signal_seconds": args.seconds,
        "wall_seconds": best,
        "us_per_sample": best / u.size * 1e6,
        "realtime_factor": args.seconds / best,
        "first_call_seconds": first_call,
        "sign_changes_of_y": jumps,
        "radau_samples": int(ur.size),
        "radau_wall_seconds": radau_time,
        "speedup_vs_radau": (radau_time / ur.size) / (best / u.size),
        "rms_vs_radau_v": float(np.sqrt(np.mean(d**2))),
        "max_vs_radau_v": float(np.max(np.abs(d))),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"preset {args.preset}: {u.size} samples ({args.seconds:g} s at {fs:g} Hz)")
        print(f"  first call (incl. compile/cache load): {first_call:.3f} s")
        print(f"  simulate: {best:.4f} s = {result['us_per_sample']:.3f} µs/sample, "
              f"real-time factor {result['realtime_factor']:.0f}× (target ≥ 100×)")
        print(f"  Radau rtol 1e-9 on {ur.size} samples: {radau_time:.1f} s; "
              f"RMS diff {result['rms_vs_radau_v']:.2e} V, max {result['max_vs_radau_v']:.2e} V "
              f"(target ≤ 1e-3 V RMS); speed-up {result['speedup_vs_radau']:.0f}×")
    return result


if __name__ == "__main__":
    main()
