"""Benchmark and accuracy figures of the analytical inverse compensation (hystnarx.inverse).

Speed (eq. 13 model, ``sign_mode="consistent"``):

* median latency of one Python ``InverseCompensator.step()`` (target ≤ 10 µs),
* median per-sample time of the compiled step called from a numba loop,
* batch throughput of ``compensate()`` on ≥ 100k samples,
* the first-call time (numba compilation or cache load), reported apart.

Accuracy (``--accuracy``): max and RMS tracking error of plant = model driven by the
compensator, both sign modes and both output sources, on the references of docs/inverse.md.

Usage::

    python benchmarks/bench_inverse.py            # human-readable speed figures
    python benchmarks/bench_inverse.py --json     # one JSON object
    python benchmarks/bench_inverse.py --accuracy # the accuracy table of docs/inverse.md
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from numba import njit

from hystnarx.inverse import InverseCompensator
from hystnarx.narx.model import PolynomialNARX, paper_model


@njit(cache=True)
def _drive(step, params, state, r_ahead):
    acc = 0.0
    for k in range(r_ahead.shape[0]):
        acc += step(params, state, r_ahead[k], 0.0)
    return acc


def speed(n_batch: int = 200_000, n_step: int = 20_000, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    r = np.cumsum(rng.normal(scale=0.02, size=n_batch))
    t0 = time.perf_counter()
    comp = InverseCompensator(paper_model(), u_min=-10, u_max=10)
    comp.compensate(r[:10])
    comp.step(0.1)
    c = comp.compiled()
    _drive(c.step, c.params, c.state.copy(), r[:10])
    first_call = time.perf_counter() - t0

    comp.reset(r[0])
    lat = np.empty(n_step)
    step = comp.step
    for k in range(n_step):
        rk = r[k + 1]
        t = time.perf_counter_ns()
        step(rk)
        lat[k] = time.perf_counter_ns() - t
    step_us = float(np.median(lat) / 1e3)

    reps = []
    for _ in range(5):
        state = c.state.copy()
        t = time.perf_counter()
        _drive(c.step, c.params, state, r[:n_step])
        reps.append((time.perf_counter() - t) / n_step)
    compiled_us = float(np.median(reps) * 1e6)

    times = []
    for _ in range(3):
        t = time.perf_counter()
        comp.compensate(r)
        times.append(time.perf_counter() - t)
    batch = float(n_batch / np.median(times))
    return {
        "model": "eq. 13 (paper_model), sign_mode=consistent",
        "step_latency_us": step_us,
        "compiled_step_us": compiled_us,
        "batch_samples_per_s": batch,
        "batch_samples": n_batch,
        "first_call_s": first_call,
        "step_target_us": 10.0,
    }


def _ccw() -> PolynomialNARX:
    m = paper_model()
    return PolynomialNARX([str(t) for t in m.terms], m.coefficients * [1, 1, -1, 1, 1, 1])


def _measured(model, r, **kw):
    comp = InverseCompensator(model, output_source="measured", **kw)
    plant = model.as_plant(y_initial=[r[0]])
    yk = plant.reset()
    comp.reset(r[0])
    y = np.empty(len(r))
    for k in range(len(r)):
        y[k] = yk
        yk = plant.step(comp.step(r[min(k + 1, len(r) - 1)], y=yk))
    return y - r


def accuracy() -> list[dict]:
    n = 1600
    k = np.arange(n)
    t = k / 800.0
    refs = {
        "entry ramp": np.concatenate([[0.0, 0.05, 0.8], 0.8 + 0.04 * np.arange(1, 60)]),
        "sine 0.5": 0.5 * np.sin(2 * np.pi * k / 400),
        "staircase": np.repeat([0.0, 0.4, 0.2, 0.6, 0.1, -0.3, 0.0, 0.5], n // 8),
        "fig10a/8": (2 + 2 * np.sin(4 * np.pi * t)) / 8,
        "fig10b/10": (
            4 * np.sin(np.pi * t)
            + 1.2 * np.sin(4 * np.pi * t)
            + 1.5 * np.sin(8 * np.pi * t)
            + 0.8 * np.sin(6 * np.pi * t)
        )
        / 10,
    }
    rows = []
    for mname, model in [("eq13", paper_model()), ("eq13-ccw", _ccw())]:
        for rname, r in refs.items():
            for mode in ("consistent", "previous"):
                comp = InverseCompensator(model, sign_mode=mode)
                u = comp.compensate(r)
                e_ref = model.as_plant(y_initial=[r[0]]).simulate(u) - r
                e_meas = _measured(model, r, sign_mode=mode)
                rows.append(
                    {
                        "model": mname,
                        "reference": rname,
                        "sign_mode": mode,
                        "max_ref": float(np.abs(e_ref).max()),
                        "rms_ref": float(np.sqrt(np.mean(e_ref**2))),
                        "max_meas": float(np.abs(e_meas).max()),
                        "rms_meas": float(np.sqrt(np.mean(e_meas**2))),
                        "flagged_ref": int(np.count_nonzero(comp.flags_)),
                    }
                )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--accuracy", action="store_true", help="print the accuracy table")
    ap.add_argument("--samples", type=int, default=200_000, help="batch length (≥ 100k)")
    args = ap.parse_args()
    if args.accuracy:
        rows = accuracy()
        if args.json:
            print(json.dumps(rows))
            return
        print(
            f"{'model':9s} {'reference':11s} {'mode':10s} {'max(ref)':>9s} {'rms(ref)':>9s} "
            f"{'max(meas)':>9s} {'rms(meas)':>9s} {'flagged':>7s}"
        )
        for r in rows:
            print(
                f"{r['model']:9s} {r['reference']:11s} {r['sign_mode']:10s} "
                f"{r['max_ref']:9.2e} {r['rms_ref']:9.2e} {r['max_meas']:9.2e} "
                f"{r['rms_meas']:9.2e} {r['flagged_ref']:7d}"
            )
        return
    res = speed(n_batch=max(args.samples, 100_000))
    if args.json:
        print(json.dumps(res))
        return
    print(f"model: {res['model']}")
    print(f"first call (compile / cache load): {res['first_call_s']:.2f} s")
    print(
        f"Python step() median latency: {res['step_latency_us']:.2f} µs "
        f"(target ≤ {res['step_target_us']:.0f} µs, ratio {res['step_latency_us'] / 10:.2f})"
    )
    print(f"compiled step from a numba loop: {res['compiled_step_us'] * 1e3:.0f} ns/sample")
    print(
        f"batch compensate(): {res['batch_samples_per_s']:.3g} samples/s "
        f"on {res['batch_samples']} samples"
    )


if __name__ == "__main__":
    main()
