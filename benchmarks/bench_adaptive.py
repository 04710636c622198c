"""Adaptive inverse compensation (issue 19): per-sample cost and the drift table.

Figures:

* ``step_latency_us``: per-sample cost of one compiled :func:`hystnarx.closedloop.closed_loop`
  sample with the adaptive compensator (RLS update with data filter and excitation test +
  safeguards + inverse law) + PID + plant, for a 10-term model with every coefficient
  adapted (goal ≤ 5 µs), best of ``--repeat``
  after a warm-up. The plant step is included (an upper bound for RLS + inverse + PID); the
  same loop with the fixed compensator and the plant step alone are timed in the same run
  (``fixed_loop_us``, ``plant_us``), so the adaptive part is their difference.
* ``python_step_us``: median latency of one :meth:`AdaptiveInverseCompensator.step` call.
* the drift table: :func:`hystnarx.adaptive_scenarios.run_drift_scenario` on every plant of
  ``SCENARIO_PLANTS`` (issue's drift: width +20 %, lag gain −20 % over 60 s, then a 10 %
  step; 110 s; RMSE over the last 20 s), noise-free and with 5 mV measurement noise.
  ``ratio_vs_fixed`` = fixed RMSE / adaptive RMSE and ``ratio_vs_fresh`` = adaptive RMSE /
  fresh RMSE, worst over plants and noise levels (goals ≥ 2 and ≤ 1.3).

* ``--plot FILE``: the report figure (:mod:`hystnarx.plotting_adaptive`), one column per
  plant of the noisy scenarios: θ of the adaptive law over time beside the drift factors,
  and the tracking error of the fixed, adaptive and freshly identified loops; written as
  FILE.png and FILE.svg.

Usage::

    python benchmarks/bench_adaptive.py            # human-readable (~30 s)
    python benchmarks/bench_adaptive.py --json     # one JSON object
    python benchmarks/bench_adaptive.py --plot adaptive_drift.png
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from numba import njit

import hystnarx as hx
from hystnarx.adaptive_scenarios import (
    SCENARIO_PLANTS,
    identification_data,
    loop_pid,
    run_drift_scenario,
)
from hystnarx.closedloop import closed_loop
from hystnarx.inverse import InverseCompensator
from hystnarx.inverse.adaptive import AdaptiveInverseCompensator
from hystnarx.narx.online import one_step_rms
from hystnarx.plants import make_plant

STEP_GOAL_US = 5.0
TEN_TERMS = ["y[k-1]", "y[k-2]", "y[k-3]", "x1[k-1]", "x1[k-2]", "x1[k-3]",
             "sign(dx1[k-1])", "sign(dx1[k-2])", "y[k-1]*sign(dx1[k-1])",
             "x1[k-1]*sign(dx1[k-1])"]


@njit
def _drive_plant(step, params, state, u):  # pragma: no cover - compiled
    acc = 0.0
    for k in range(u.shape[0]):
        acc += step(params, state, u[k])
    return acc


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def step_cost(n: int, repeat: int) -> dict:
    """Per-sample cost of the compiled loop with a 10-term adaptive compensator."""
    plant = make_plant("backlash", fs=100.0)
    u_id, y_id = identification_data(plant, seed=1)
    model = hx.identify(u_id, y_id, terms=TEN_TERMS, selection="none")
    lim = {"u_min": plant.u_min, "u_max": plant.u_max}
    # with the robust rules on (data filter, excitation test), as in the drift scenarios
    adaptive = AdaptiveInverseCompensator(model, output_source="reference", root_max=0.99,
                                          gain_min=1e-6, prefilter=6.0 / plant.fs,
                                          excitation=one_step_rms(model, u_id, y_id), **lim)
    fixed = InverseCompensator(model, output_source="reference", **lim)
    t_ = np.arange(n) / plant.fs
    lo, hi = plant.output_range
    r = 0.5 * (hi + lo) + 0.3 * (hi - lo) * np.sin(2 * np.pi * 0.5 * t_) * np.sin(0.05 * t_)

    def run(comp, rr):
        return closed_loop(plant, rr, pid=loop_pid(plant.fs), compensator=comp,
                           noise_rms=0.002, seed=0, **lim)

    t = time.perf_counter()
    run(adaptive, r[:200])
    first_call = time.perf_counter() - t
    run(fixed, r[:200])
    res = run(adaptive, r)
    t_ad = _best(lambda: run(adaptive, r), repeat)
    t_fx = _best(lambda: run(fixed, r), repeat)
    cp = plant.compiled()
    _drive_plant(cp.step, cp.params, cp.state.copy(), res.u[:10])
    t_pl = _best(lambda: _drive_plant(cp.step, cp.params, cp.state.copy(), res.u), repeat)
    # Python step() latency
    adaptive.reset(0.0)
    lat = np.empty(5000)
    y = 0.0
    for k in range(lat.size):
        t0 = time.perf_counter_ns()
        adaptive.step(r[k], y=y)
        lat[k] = time.perf_counter_ns() - t0
        y = res.y[k]
    return {
        "n_terms": model.n_terms,
        "loop_samples": n,
        "step_latency_us": t_ad / n * 1e6,
        "fixed_loop_us": t_fx / n * 1e6,
        "plant_us": t_pl / n * 1e6,
        "python_step_us": float(np.median(lat) / 1e3),
        "first_call_s": first_call,
        "step_goal_us": STEP_GOAL_US,
        "loop_finite": bool(np.all(np.isfinite(res.y))),
    }


def drift_table(noise_levels: list[float], seed: int, keep: dict | None = None) -> list[dict]:
    """One row per plant and noise level; the last noise level's results go into ``keep``."""
    rows = []
    for plant in sorted(SCENARIO_PLANTS):
        for noise in noise_levels:
            t = time.perf_counter()
            res = run_drift_scenario(plant, noise_rms=noise, seed=seed)
            if keep is not None and noise == noise_levels[-1]:
                keep[plant] = res
            flags = res.loops["adaptive"].flags
            rows.append({
                "plant": plant, "noise_rms": noise, **{f"rmse_{k}": v
                                                       for k, v in res.rmse_last.items()},
                "ratio_vs_fixed": res.ratio_vs_fixed, "ratio_vs_fresh": res.ratio_vs_fresh,
                "frozen_samples": int(np.sum((flags & 8) > 0)),
                "projected_samples": int(np.sum((flags & 16) > 0)),
                "seconds": time.perf_counter() - t,
            })
    return rows


def report_figure(results: dict, path: str) -> tuple:
    """Parameters over time and tracking errors, one column per plant; returns the paths."""
    from hystnarx.plotting import new_figure, save_figure
    from hystnarx.plotting_adaptive import drift_scenario_figure

    fig, axes = new_figure(2, len(results), figsize=(6.0 * len(results), 6.0))
    for j, (plant, res) in enumerate(sorted(results.items())):
        drift_scenario_figure(res, axes=(axes[0, j], axes[1, j]),
                              title=f"{plant}: parameters of the adaptive law")
    return save_figure(fig, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--samples", type=int, default=500_000, help="loop length timed")
    ap.add_argument("--repeat", type=int, default=3, help="best of N")
    ap.add_argument("--seed", type=int, default=7, help="seed of the loops' noise")
    ap.add_argument("--plot", metavar="FILE", help="write the report figure (FILE.png, .svg)")
    args = ap.parse_args()
    out = step_cost(args.samples, args.repeat)
    kept: dict = {}
    rows = drift_table([0.0, 0.005], args.seed, kept)
    out["drift_table"] = rows
    if args.plot:
        out["figure"] = [str(p) for p in report_figure(kept, args.plot)]
    out["ratio_vs_fixed"] = min(r["ratio_vs_fixed"] for r in rows)
    out["ratio_vs_fresh"] = max(r["ratio_vs_fresh"] for r in rows)
    if args.json:
        print(json.dumps(out))
        return
    print(f"compiled loop, {out['n_terms']}-term adaptive compensator + PID + backlash plant, "
          f"{out['loop_samples']} samples (first call {out['first_call_s']:.2f} s):")
    print(f"  adaptive loop {out['step_latency_us']:.3f} µs/sample (goal ≤ {STEP_GOAL_US:g} µs, "
          f"ratio {out['step_latency_us'] / STEP_GOAL_US:.2f}); fixed-compensator loop "
          f"{out['fixed_loop_us']:.3f} µs; plant alone {out['plant_us']:.3f} µs")
    print(f"  Python AdaptiveInverseCompensator.step(): median {out['python_step_us']:.2f} µs")
    print("drift scenarios (RMSE over the last 20 s, V):")
    print(f"  {'plant':20s} {'noise':>6s} {'fixed':>8s} {'adaptive':>9s} {'fresh':>8s} "
          f"{'fix/ad':>7s} {'ad/fresh':>8s}")
    for r in rows:
        print(f"  {r['plant']:20s} {r['noise_rms']:6.3f} {r['rmse_fixed']:8.4f} "
              f"{r['rmse_adaptive']:9.4f} {r['rmse_fresh']:8.4f} {r['ratio_vs_fixed']:7.2f} "
              f"{r['ratio_vs_fresh']:8.2f}")
    print(f"worst: ratio_vs_fixed {out['ratio_vs_fixed']:.2f} (goal ≥ 2), ratio_vs_fresh "
          f"{out['ratio_vs_fresh']:.2f} (goal ≤ 1.3)")
    if args.plot:
        print(f"figure written to {', '.join(out['figure'])}")


if __name__ == "__main__":
    main()
