"""How often the default loop design (hystnarx.loop_design) gives a settled loop.

For each plant (the built-in circuit presets and the textbook NARX model as plant) and seed,
:func:`~hystnarx.loop_design.design_loop_for` identifies a model and tunes a PID; the loop
(compensator from that model, ±10 V actuator) then follows steps from 0 to 2 V and to 4 V
for 1 s, and :attr:`~hystnarx.closedloop.LoopResult.verdict` judges the end.

Usage::

    python benchmarks/loop_design.py [--seeds 4] [--json]     (~1 min)
"""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np

from hystnarx.closedloop import closed_loop
from hystnarx.control.pid import PID
from hystnarx.errors import HystnarxError
from hystnarx.inverse import InverseCompensator
from hystnarx.loop_design import design_loop_for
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
                d = design_loop_for(plant, seed=seed)
            except HystnarxError as exc:
                rows.append({"plant": name, "seed": seed, "step": None,
                             "verdict": f"no design ({exc})"})
                continue
            g = d.gains
            for level in (2.0, 4.0):
                r = np.r_[np.zeros(10), np.full(790, level)]
                res = closed_loop(plant, r, pid=PID(g.kp, g.ki, g.kd, dt=1, tf=g.tf),
                                  compensator=InverseCompensator(d.model, u_min=-10, u_max=10),
                                  u_min=-10, u_max=10, on_divergence="result")
                rows.append({"plant": name, "seed": seed, "step": level,
                             "model": d.model_name, "kp": g.kp, "ki": g.ki, "kd": g.kd,
                             "verdict": res.verdict})
    settled = sum(r["verdict"] == "settled" for r in rows)
    out = {"rows": rows, "settled": settled, "runs": len(rows)}
    if args.json:
        print(json.dumps(out))
        return
    for r in rows:
        print(f"{r['plant']:<24} seed {r['seed']}  step {r['step']}  {r['verdict']}")
    print(f"settled: {settled} of {len(rows)}")


if __name__ == "__main__":
    main()
