"""Speed of the closed loop of Fig. 5 (hystnarx.closedloop).

Figures (best of ``--repeat`` runs after a warm-up, so numba compilation is excluded; the
first-call time is printed apart):

* batch throughput of :func:`~hystnarx.closedloop.closed_loop` with inverse compensator
  + PID + the eq. 13 model as plant (``paper_model().as_plant()``, compensator derived from
  the same model, PI ``kp=0.5, ki=0.2, dt=1``) on ≥ 1 M samples — target ≥ 1 M samples/s;
* the breakdown of that loop into its three compiled steps (plant ``narx_step``, inverse
  ``inverse_step``, ``pid_step``), each driven alone by a numba loop over the same signals;
* median latency of one online :meth:`~hystnarx.closedloop.LoopController.step`
  (compensator + PID) — target ≤ 10 µs;
* for information, the same batch throughput with the DAQ-wrapped hysteretic circuit as
  plant (compensator from eq. 13, PI as above);
* the loop kernel cached on disk (a generated module, ``hystnarx._kernelgen``) against the
  same template compiled in memory, timed alternately in the same run (ratio, and whether
  the signals are identical).

The machine is shared: best-of-N is reported, and the ratios to the targets matter.

Usage::

    python benchmarks/bench_loop.py                 # human-readable
    python benchmarks/bench_loop.py --json          # one JSON object
    python benchmarks/bench_loop.py --samples 2000000 --repeat 5
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from numba import njit

from hystnarx.closedloop import LoopController, closed_loop
from hystnarx.control.pid import PID
from hystnarx.inverse import InverseCompensator
from hystnarx.narx.model import paper_model
from hystnarx.plants.circuit import HystereticCircuit
from hystnarx.plants.daq import DAQ

LOOP_TARGET = 1e6  # samples/s
STEP_TARGET_US = 10.0
KP, KI = 0.5, 0.2


@njit
def _drive_plant(step, params, state, u):  # pragma: no cover - compiled
    acc = 0.0
    for k in range(u.shape[0]):
        acc += step(params, state, u[k])
    return acc


@njit
def _drive_law(step, params, state, a, b):  # pragma: no cover - compiled
    acc = 0.0
    for k in range(a.shape[0]):
        acc += step(params, state, a[k], b[k])
    return acc


def reference(n: int, fs: float = 800.0) -> np.ndarray:
    """Steps of 0.5 s between levels in ±2 plus a 1 Hz sine of 0.5 (output units)."""
    rng = np.random.default_rng(0)
    hold = int(0.5 * fs)
    levels = rng.uniform(-2.0, 2.0, size=n // hold + 1)
    r = np.repeat(levels, hold)[:n] + 0.5 * np.sin(2 * np.pi * np.arange(n) / fs)
    r[:hold] = 0.0
    return r


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def loop_speed(n: int, repeat: int) -> dict:
    model = paper_model()
    plant = model.as_plant(fs=800.0)
    comp = InverseCompensator(model, u_min=-10.0, u_max=10.0)
    pid = PID(KP, KI, dt=1.0)
    r = reference(n)

    def run(rr):
        return closed_loop(plant, rr, pid=pid, compensator=comp, u_min=-10.0, u_max=10.0)

    t = time.perf_counter()
    run(r[:100])
    first_call = time.perf_counter() - t
    res = run(r)  # raises DivergenceError if the gains do not keep the loop bounded
    best = _best(lambda: run(r), repeat)
    tracking = res.tracking(skip=400)

    # breakdown: each compiled step alone over the signals of the loop run
    cp = plant.compiled()
    _drive_plant(cp.step, cp.params, cp.state.copy(), res.u[:10])
    t_plant = _best(lambda: _drive_plant(cp.step, cp.params, cp.state.copy(), res.u), repeat)
    comp.reset(res.y[0])
    ci = comp.compiled()
    _drive_law(ci.step, ci.params, ci.state.copy(), res.v[:10], res.y_measured[:10])
    t_inv = _best(
        lambda: _drive_law(ci.step, ci.params, ci.state.copy(), res.v, res.y_measured), repeat
    )
    pid.reset(res.y[0], r0=r[0], y0=res.y[0])
    cpid = pid.compiled()
    _drive_law(cpid.step, cpid.params, cpid.state.copy(), r[:10], res.y_measured[:10])
    t_pid = _best(
        lambda: _drive_law(cpid.step, cpid.params, cpid.state.copy(), r, res.y_measured), repeat
    )
    return {
        "loop_samples_per_s": n / best,
        "loop_samples": n,
        "loop_first_call_s": first_call,
        "loop_ns_per_sample": best / n * 1e9,
        "plant_ns_per_sample": t_plant / n * 1e9,
        "inverse_ns_per_sample": t_inv / n * 1e9,
        "pid_ns_per_sample": t_pid / n * 1e9,
        "loop_tracking_rmse": float(tracking.rmse),
    }


def online_latency(n_step: int) -> dict:
    model = paper_model()
    plant = model.as_plant(fs=800.0)
    ctrl = LoopController(PID(KP, KI, dt=1.0), InverseCompensator(model, u_min=-10, u_max=10),
                          u_min=-10.0, u_max=10.0)
    r = reference(n_step)
    t = time.perf_counter()
    ctrl.reset(0.0, r0=r[0])
    ctrl.step(r[0], 0.0)
    first_call = time.perf_counter() - t
    y = plant.reset()
    ctrl.reset(y, r0=r[0])
    lat = np.empty(n_step)
    step = ctrl.step
    for k in range(n_step):
        rk = r[k]
        t0 = time.perf_counter_ns()
        u = step(rk, y)
        lat[k] = time.perf_counter_ns() - t0
        y = plant.step(u)
    return {"online_step_latency_us": float(np.median(lat) / 1e3),
            "online_step_p99_us": float(np.percentile(lat, 99) / 1e3),
            "online_first_call_s": first_call}


def circuit_speed(n: int, repeat: int) -> dict:
    plant = DAQ(HystereticCircuit(preset="paper-dynamics", fs=800.0))
    comp = InverseCompensator(paper_model(), u_min=-10.0, u_max=10.0)
    y0 = plant.compiled().y0
    r = reference(n) * 0.5 + 0.5
    r[:400] = y0

    def run(rr):
        return closed_loop(plant, rr, pid=PID(KP, KI, dt=1.0), compensator=comp,
                           u_min=-10.0, u_max=10.0)

    t = time.perf_counter()
    run(r[:100])
    first_call = time.perf_counter() - t
    best = _best(lambda: run(r), repeat)
    return {"circuit_loop_samples_per_s": n / best, "circuit_loop_samples": n,
            "circuit_first_call_s": first_call}


def cached_vs_memory(n: int, repeat: int) -> dict:
    """The loop with its on-disk kernel against the same template compiled in memory.

    The in-memory kernel is how the loop was built before its kernel was cached on disk
    (``hystnarx._kernelgen``); both are timed alternately, best of ``2 × repeat`` each.
    """
    import hystnarx.closedloop as cl
    from hystnarx._kernelgen import bound_kernel

    model = paper_model()
    plant = model.as_plant(fs=800.0)
    comp = InverseCompensator(model, u_min=-10.0, u_max=10.0)
    r = reference(n)
    disk = cl._loop_kernel_for

    def memory(plant_step, pid_step, inv_step):
        return bound_kernel(cl._loop_kernel, cache=False, _plant_step=plant_step,
                            _pid_step=pid_step, _inv_step=inv_step)

    def run(kernel_for, rr):
        cl._loop_kernel_for = kernel_for
        try:
            return closed_loop(plant, rr, pid=PID(KP, KI, dt=1.0), compensator=comp,
                               u_min=-10.0, u_max=10.0)
        finally:
            cl._loop_kernel_for = disk

    a, b = run(disk, r), run(memory, r)
    same = bool(np.array_equal(a.y, b.y) and np.array_equal(a.u, b.u))
    times: dict = {"disk": [], "memory": []}
    for i in range(2 * repeat):
        order = (("disk", disk), ("memory", memory)) if i % 2 == 0 else \
            (("memory", memory), ("disk", disk))
        for name, k in order:
            t = time.perf_counter()
            run(k, r)
            times[name].append(time.perf_counter() - t)
    best_disk, best_mem = min(times["disk"]), min(times["memory"])
    return {"disk_kernel_samples_per_s": n / best_disk,
            "memory_kernel_samples_per_s": n / best_mem,
            "disk_vs_memory_speed_ratio": best_mem / best_disk,
            "disk_vs_memory_same_signals": same}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--samples", type=int, default=1_000_000, help="loop length (≥ 1 M)")
    ap.add_argument("--circuit-samples", type=int, default=200_000,
                    help="loop length with the circuit plant")
    ap.add_argument("--steps", type=int, default=20_000, help="online steps timed")
    ap.add_argument("--repeat", type=int, default=3, help="best of N")
    args = ap.parse_args()
    res = {"plant": "eq. 13 (paper_model().as_plant())", "pid": f"kp={KP}, ki={KI}, dt=1"}
    res.update(loop_speed(max(args.samples, 1_000_000), args.repeat))
    res.update(online_latency(args.steps))
    res.update(circuit_speed(args.circuit_samples, args.repeat))
    res.update(cached_vs_memory(max(args.samples, 1_000_000), args.repeat))
    res["loop_target_samples_per_s"] = LOOP_TARGET
    res["online_step_target_us"] = STEP_TARGET_US
    if args.json:
        print(json.dumps(res))
        return
    print(f"plant: {res['plant']}; compensator from the same model; PI {res['pid']}")
    print(f"first call (compilation, or loading numba's cache): loop "
          f"{res['loop_first_call_s']:.2f} s, online {res['online_first_call_s']:.2f} s, "
          f"circuit {res['circuit_first_call_s']:.2f} s")
    print(f"closed loop (inverse + PID + eq. 13): {res['loop_samples_per_s']:.3g} samples/s "
          f"on {res['loop_samples']} samples (target ≥ {LOOP_TARGET:.0e}, "
          f"ratio {res['loop_samples_per_s'] / LOOP_TARGET:.2f})")
    print(f"  per sample: loop {res['loop_ns_per_sample']:.0f} ns = plant "
          f"{res['plant_ns_per_sample']:.0f} + inverse {res['inverse_ns_per_sample']:.0f} + "
          f"PID {res['pid_ns_per_sample']:.0f} ns (each driven alone); tracking RMSE "
          f"{res['loop_tracking_rmse']:.3g}")
    print(f"online LoopController.step: median {res['online_step_latency_us']:.2f} µs, "
          f"p99 {res['online_step_p99_us']:.2f} µs (target ≤ {STEP_TARGET_US:.0f} µs, ratio "
          f"{res['online_step_latency_us'] / STEP_TARGET_US:.2f})")
    print(f"closed loop with the DAQ-wrapped circuit: {res['circuit_loop_samples_per_s']:.3g} "
          f"samples/s on {res['circuit_loop_samples']} samples (information)")
    print(f"kernel cached on disk vs the same kernel compiled in memory: "
          f"{res['disk_kernel_samples_per_s']:.3g} vs {res['memory_kernel_samples_per_s']:.3g} "
          f"samples/s (ratio {res['disk_vs_memory_speed_ratio']:.3f}; same signals: "
          f"{res['disk_vs_memory_same_signals']})")


if __name__ == "__main__":
    main()
