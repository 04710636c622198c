"""Benchmark of the zoo plants: real-time factor, and the open-loop Prandtl–Ishlinskii inverse.

Speed: 60 s of the paper's excitation (filtered noise, 6 Hz cut-off) at each plant's rate,
scaled to its input range (mean mid-range, RMS a sixth of the range, clipped to it),
through ``plant.simulate`` after a warm-up call (compilation / cache loading excluded, the
first call reported apart). Real-time factor = signal duration / best wall time of
``--repeat`` runs. The built-in circuit (``circuit:paper-dynamics``) is timed the same way
in the same run as the reference (``ratio_vs_circuit``).

Open loop: on each plant a :class:`~hystnarx.baselines.PrandtlIshlinskiiModel` (10 plays,
second-order lag) and a linear second-order model (the same with the threshold-0 play only)
are identified from 60 s of that excitation (seed 1), by each fitting method (output error,
the default, and equation error); the references (seed-free) are a 0.2 Hz
sine and a 0.1/0.3/0.7 Hz multisine over ±40 % of the plant's output range around its
middle, 20 s each. Kuhnen's inverse of the PI model (clipped to the actuator range) and the
static linear inverse ``u = (r − c)/g`` are applied open loop; the tracking RMSE of each and
their ratio are printed. Where the fitted linear share ``w_0/Σw`` is below 5 % (the
backlash has none) it is refitted with ``min_linear_fraction=0.05``. No feedback: the lag's phase
stays in both errors; the ``*_vs_lagged`` figures compare the output with the reference
passed through the identified lag instead (``G(q) r``), which leaves the hysteresis the
compensator failed to cancel.

Usage::

    python benchmarks/bench_plants_zoo.py [--seconds 60] [--repeat 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
from scipy.signal import lfilter

from hystnarx.baselines import PrandtlIshlinskiiModel
from hystnarx.plants import make_plant
from hystnarx.signals import filtered_noise, multisine, sine

ZOO = ("prandtl-ishlinskii", "bouc-wen-actuator", "backlash")
LINEAR_SHARE = 0.05
METHODS = ("output-error", "equation-error")


def excitation(plant, seconds: float, seed: int) -> np.ndarray:
    lo, hi = plant.u_min, plant.u_max
    u = filtered_noise(fs=plant.fs, duration=seconds, rms=(hi - lo) / 6, mean=(hi + lo) / 2,
                       seed=seed)
    return np.clip(u, lo, hi)


def time_plant(name: str, seconds: float, repeat: int) -> dict:
    t0 = time.perf_counter()
    plant = make_plant(name)
    if name.startswith("circuit"):
        u = filtered_noise(fs=plant.fs, duration=seconds, rms=1.0, seed=0)
    else:
        u = excitation(plant, seconds, seed=0)
    plant.simulate(u[:10])
    first = time.perf_counter() - t0
    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        plant.simulate(u)
        best = min(best, time.perf_counter() - t)
    return {"fs": plant.fs, "samples": int(u.size), "wall_seconds": best,
            "us_per_sample": best / u.size * 1e6, "realtime_factor": seconds / best,
            "first_call_seconds": first}


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def plant_settle(plant) -> int:
    """Samples skipped (0.5 s) before comparing with the lagged reference (start-up)."""
    return round(0.5 * plant.fs)


def fit_pi(u_id: np.ndarray, y_id: np.ndarray, method: str) -> tuple:
    """PI model by ``method``; refitted with a bounded linear share if ``w_0/Σw < 5 %``."""
    model = PrandtlIshlinskiiModel(n_operators=10, lag_order=2, method=method).fit(u_id, y_id)
    share = model.weights_[0] / model.weights_.sum()
    note = None
    if share < LINEAR_SHARE:  # fixed rule, not tuned: an inverse steeper than 20× the mean
        note = (f"linear share w_0/Σw = {share:.2g} < {LINEAR_SHARE}: refitted with "
                f"min_linear_fraction={LINEAR_SHARE}")
        model = PrandtlIshlinskiiModel(n_operators=10, lag_order=2, method=method,
                                       min_linear_fraction=LINEAR_SHARE).fit(u_id, y_id)
    return model, note


def open_loop(name: str, seconds: float) -> dict:
    plant = make_plant(name)
    u_id = excitation(plant, seconds, seed=1)
    y_id = plant.simulate(u_id)
    lo, hi = plant.output_range
    mid, amp = (lo + hi) / 2, 0.4 * (hi - lo)
    refs = {
        "sine_0.2Hz": sine(fs=plant.fs, duration=20, frequency=0.2, amplitude=amp, offset=mid),
        "multisine": multisine(fs=plant.fs, duration=20, frequencies=[0.1, 0.3, 0.7],
                               amplitudes=[amp / 2, amp / 4, amp / 8], offset=mid),
    }
    out: dict = {}
    skip = plant_settle(plant)
    for method in METHODS:
        t = time.perf_counter()
        model, note = fit_pi(u_id, y_id, method)
        fit_s = time.perf_counter() - t
        linear = PrandtlIshlinskiiModel(n_operators=1, lag_order=2, method=method)
        linear.fit(u_id, y_id)
        row_m: dict = {"fit_seconds": fit_s, "model_fit_rmse": model.rmse_,
                       "linear_fit_rmse": linear.rmse_, "references": {}}
        if note:
            row_m["note"] = note
        comp = model.inverse(u_min=plant.u_min, u_max=plant.u_max)
        for key, r in refs.items():
            u_lin = np.clip((r - linear.offset_) / linear.weights_[0], plant.u_min, plant.u_max)
            # the reference through the identified lag, from rest at the reference's start
            r_lag = lfilter(model.b_, model.a_, r - r[0]) + r[0]
            y_lin = plant.simulate(u_lin)
            y_pi = plant.simulate(comp.compensate(r))
            row_m["references"][key] = {
                "rmse_linear_inverse": rms(y_lin - r),
                "rmse_linear_inverse_vs_lagged": rms((y_lin - r_lag)[skip:]),
                "rmse_pi_inverse": rms(y_pi - r),
                "rmse_pi_inverse_vs_lagged": rms((y_pi - r_lag)[skip:]),
                "ratio_linear_over_pi": rms(y_lin - r) / rms(y_pi - r),
            }
        out[method] = row_m
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="signal length (s)")
    ap.add_argument("--repeat", type=int, default=5, help="timed repetitions (best is kept)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)

    ref = time_plant("circuit:paper-dynamics", args.seconds, args.repeat)
    plants = {}
    for name in ZOO:
        row = time_plant(name, args.seconds, args.repeat)
        row["ratio_vs_circuit"] = row["realtime_factor"] / ref["realtime_factor"]
        plants[name] = row
    loops = {name: open_loop(name, args.seconds) for name in ZOO}
    pi = loops["prandtl-ishlinskii"]["output-error"]["references"]
    result = {
        "seconds": args.seconds,
        "circuit_reference": ref,
        "plants": plants,
        "realtime_factor_min": min(p["realtime_factor"] for p in plants.values()),
        "open_loop": loops,
        "pi_inverse_on_pi_rmse": {k: v["rmse_pi_inverse"] for k, v in pi.items()},
        "linear_inverse_on_pi_rmse": {k: v["rmse_linear_inverse"] for k, v in pi.items()},
    }
    if args.json:
        print(json.dumps(result))
        return result
    print(f"reference circuit:paper-dynamics: real-time factor {ref['realtime_factor']:.0f}×")
    for name, p in plants.items():
        print(f"{name:20s} {p['us_per_sample']:7.3f} µs/sample  real-time factor "
              f"{p['realtime_factor']:8.0f}×  ({p['ratio_vs_circuit']:.1f}× the circuit; "
              f"first call {p['first_call_seconds']:.2f} s)")
    print("open loop, tracking RMSE (unit of y): linear inverse | PI inverse | ratio"
          "   [against the lagged reference: linear | PI]")
    for name, by_method in loops.items():
        for method, o in by_method.items():
            for key, row in o["references"].items():
                print(f"  {name:19s} {method:15s} {key:11s} {row['rmse_linear_inverse']:.4f}"
                      f" | {row['rmse_pi_inverse']:.4f} | {row['ratio_linear_over_pi']:4.1f}×"
                      f"   [{row['rmse_linear_inverse_vs_lagged']:.2e}"
                      f" | {row['rmse_pi_inverse_vs_lagged']:.2e}]")
            if "note" in o:
                print(f"  {name} ({method}): {o['note']}")
    return result


if __name__ == "__main__":
    main()
