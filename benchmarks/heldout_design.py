"""``design_loop`` on hysteretic plants it was not developed on, against the PID alone.

Four plants written for this check, as plain Python objects with ``reset()``/``step(u)``
(the slow path a user's own simulator takes, :class:`hystnarx.plants.callable.CallablePlant`),
each chosen to break an assumption the built-in plants share:

``backlash-delay``
    Backlash of half-width 0.4 V, a 3-sample input delay, a 30 ms first-order lag, gain 2;
    ±5 V, 200 Hz. (A delay longer than the lag.)
``negative-duhem``
    Duhem hysteresis ``dv = 0.6 |du| (0.8 u − v) + 0.3 du`` (20 sub-steps per sample), output
    ``1 − 1.5 v`` through a 50 ms lag; 0–10 V, 100 Hz. (A negative gain and an offset.)
``saturating-pi``
    Three play operators (radii 0.3, 0.8, 1.5 V; weights 0.5, 0.3, 0.2) plus 0.4 u, through
    ``2 tanh(x/2)``, then a 40 Hz, ζ = 0.5 second-order lag (semi-implicit Euler, 10
    sub-steps); ±3 V, 1 kHz. (A level-dependent gain.)
``boucwen-nu2``
    Rate-independent Bouc–Wen element ``dz = du (1 − (0.5 sign(du z) + 0.5) z²)`` (ν = 2,
    20 sub-steps), output ``0.5 u + z`` through a 10 Hz first-order lag; ±2 V, 500 Hz.

For each plant and structure: ``design_loop(plant, structure=S, seed=0)`` (the PID alone is
its ``baseline``), the verification's overshoot and 2 Hz sine RMSE with and without the
inverse, the reference prefilter the tuning kept (rate per sample, acceleration per
sample², "–": none) and the design's warnings. Nothing here was tuned on these plants: they were
written after the design's defaults were set.

Run:  python benchmarks/heldout_design.py [--json] [--plants NAME ...]   (~2 min)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from hystnarx.design import design_loop


class BacklashDelay:
    fs = 200.0
    input_range = (-5.0, 5.0)

    def reset(self):
        self.b, self.queue, self.y = 0.0, [0.0, 0.0, 0.0], 0.0
        self.a = math.exp(-1.0 / (0.03 * self.fs))
        return 0.0

    def step(self, u):
        self.queue.append(float(u))
        ud = self.queue.pop(0)
        self.b = min(max(self.b, ud - 0.4), ud + 0.4)
        self.y = self.a * self.y + (1.0 - self.a) * 2.0 * self.b
        return self.y


class NegativeDuhem:
    fs = 100.0
    input_range = (0.0, 10.0)

    def reset(self):
        self.v, self.up, self.y = 0.0, 0.0, 1.0
        self.a = math.exp(-1.0 / (0.05 * self.fs))
        return 1.0

    def step(self, u):
        du = (float(u) - self.up) / 20
        for i in range(20):
            uu = self.up + (i + 0.5) * du
            self.v += 0.6 * abs(du) * (0.8 * uu - self.v) + 0.3 * du
        self.up = float(u)
        self.y = self.a * self.y + (1.0 - self.a) * (1.0 - 1.5 * self.v)
        return self.y


class SaturatingPI:
    fs = 1000.0
    input_range = (-3.0, 3.0)
    radii = np.array([0.3, 0.8, 1.5])
    weights = np.array([0.5, 0.3, 0.2])

    def reset(self):
        self.p, self.x = np.zeros(3), np.zeros(2)
        return 0.0

    def step(self, u):
        self.p = np.minimum(np.maximum(self.p, u - self.radii), u + self.radii)
        v = 2.0 * math.tanh(0.5 * (0.4 * u + float(self.weights @ self.p)))
        wn, zeta, h = 2 * math.pi * 40.0, 0.5, 1.0 / (10 * self.fs)
        for _ in range(10):
            self.x[1] += h * (wn * wn * (v - self.x[0]) - 2 * zeta * wn * self.x[1])
            self.x[0] += h * self.x[1]
        return float(self.x[0])


class BoucWenNu2:
    fs = 500.0
    input_range = (-2.0, 2.0)

    def reset(self):
        self.z, self.up, self.y = 0.0, 0.0, 0.0
        self.a = math.exp(-2 * math.pi * 10.0 / self.fs)
        return 0.0

    def step(self, u):
        du = (float(u) - self.up) / 20
        for _ in range(20):
            self.z += du * (1.0 - (0.5 * math.copysign(1.0, du * self.z) + 0.5) * self.z**2)
        self.up = float(u)
        self.y = self.a * self.y + (1.0 - self.a) * (0.5 * self.up + self.z)
        return self.y


PLANTS = {"backlash-delay": BacklashDelay, "negative-duhem": NegativeDuhem,
          "saturating-pi": SaturatingPI, "boucwen-nu2": BoucWenNu2}


def run(name: str, structure: str) -> dict:
    t0 = time.perf_counter()
    try:
        d = design_loop(PLANTS[name](), structure=structure, seed=0)
    except Exception as exc:  # a failure is a result here: report it
        return {"plant": name, "structure": structure, "error": f"{type(exc).__name__}: {exc}"}
    s = d.summary()
    return {"plant": name, "structure": structure, "wall_s": time.perf_counter() - t0,
            "overshoot_pct": s["overshoot_pct"], "sine_rmse": s["tracking_rmse_compensated"],
            "pid_overshoot_pct": s["uncompensated"]["overshoot_pct"],
            "pid_sine_rmse": s["tracking_rmse_uncompensated"], "goal_met": s["goal_met"],
            "compensation_pays": s["compensation_pays"],
            "reference_rate": _finite(d.tuning.reference_rate),
            "reference_accel": _finite(d.tuning.reference_accel),
            "reverse_acting_pid": bool(d.baseline.tuning.gains.reverse_acting),
            "warnings": list(d.warnings)}


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _f(x) -> str:
    return "–" if x is None else f"{x:.3g}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plants", nargs="+", choices=sorted(PLANTS), default=list(PLANTS))
    a = p.parse_args(argv)
    rows = []
    for name in a.plants:
        for structure in ("series", "feedforward"):
            rows.append(run(name, structure))
            print(f"heldout_design: {name} {structure} done", file=sys.stderr, flush=True)
    if a.json:
        print(json.dumps({"rows": rows}, indent=1))
        return 0
    print("| plant | structure | overshoot % (PID alone) | sine RMSE (PID alone) | goal | "
          "inverse pays | prefilter rate / accel | design s |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r:
            print(f"| {r['plant']} | {r['structure']} | {r['error']} | | | | | |")
            continue
        print(f"| {r['plant']} | {r['structure']} | {_f(r['overshoot_pct'])} "
              f"({_f(r['pid_overshoot_pct'])}) | {_f(r['sine_rmse'])} ({_f(r['pid_sine_rmse'])})"
              f" | {'met' if r['goal_met'] else 'MISSED'} | "
              f"{'yes' if r['compensation_pays'] else 'NO (warned)'} | "
              f"{_f(r['reference_rate'])} / {_f(r['reference_accel'])} | {r['wall_s']:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
