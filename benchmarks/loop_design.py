"""How often the default loop design of ``hystnarx loop`` gives a settled loop.

For each plant (the built-in circuit presets and the textbook NARX model as plant) and seed,
:func:`~hystnarx.design.design_loop` (goal no-overshoot, as ``hystnarx loop`` without
``--model``) designs the loop; its blocks (:func:`~hystnarx.design.designed_loop`: PID with
its limits, compensator, reference prefilter; ±10 V actuator) then follow steps from 0 to
2 V and to 4 V for 1 s, and :attr:`~hystnarx.closedloop.LoopResult.verdict` judges the end.

Usage::

    python benchmarks/loop_design.py [--seeds 4] [--json]     (~1 min per design)
"""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np

from hystnarx.closedloop import closed_loop
from hystnarx.design import design_loop, designed_loop
from hystnarx.design.simulate import prefiltered
from hystnarx.errors import HystnarxError
from hystnarx.narx.model import textbook_model
from hystnarx.plants.circuit import HystereticCircuit


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    plants = {"circuit:paper-dynamics": HystereticCircuit(),
              "circuit:table1": HystereticCircuit(preset="table1"),
              "model:textbook": textbook_model().as_plant(fs=800.0)}
    rows = []
    for name, plant in plants.items():
        for seed in range(args.seeds):
            try:
                d = design_loop(plant, u_min=-10.0, u_max=10.0, seed=seed,
                                compare_uncompensated=False)
            except HystnarxError as exc:
                rows.append({"plant": name, "seed": seed, "step": None,
                             "verdict": f"no design ({exc})"})
                continue
            g = d.gains
            for level in (2.0, 4.0):
                b = designed_loop(d)
                r = np.r_[np.zeros(10), np.full(790, level)]
                res = closed_loop(plant, prefiltered(plant, r, b.reference_rate,
                                                     b.reference_accel), pid=b.pid,
                                  compensator=b.compensator, u_min=-10, u_max=10,
                                  u_rest=b.u_rest, on_divergence="result")
                info = res.step_info()
                rows.append({"plant": name, "seed": seed, "step": level,
                             "kp": g.kp, "ki": g.ki, "kd": g.kd,
                             "overshoot_pct": float(info.overshoot),
                             "verdict": res.verdict})
    settled = sum(r["verdict"] == "settled" for r in rows)
    out = {"rows": rows, "settled": settled, "runs": len(rows)}
    if args.json:
        print(json.dumps(out))
        return
    for r in rows:
        print(f"{r['plant']:<24} seed {r['seed']}  step {r['step']}  {r['verdict']}  "
              f"overshoot {r.get('overshoot_pct', float('nan')):.2f} %")
    print(f"settled: {settled} of {len(rows)}")


if __name__ == "__main__":
    main()
