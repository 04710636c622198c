"""
A loop designed for your plant in one call
==========================================

:func:`hystnarx.design_loop` takes a plant — here a plain Python class with ``reset()`` and
``step(u) -> y``, run through the slow path (:class:`hystnarx.plants.CallablePlant`, one
Python call per sample) — and does every step of the method on it: excitation,
identification of a model whose inverse is usable, the inverse, identification of the
compensated system with the loop's delay, PI tuning for the default goal (no overshoot),
and verification on steps across the range and a sine. The same procedure without the
inverse is run for comparison.

The plant: a play operator (backlash of half-width 0.5) followed by a 30 ms lag.
"""

import math

import matplotlib.pyplot as plt

import hystnarx as hx


class MyPlant:
    """Backlash (half-width 0.5) + first-order lag, sampled at 800 Hz."""

    fs = 800.0

    def __init__(self):
        self.reset()

    def reset(self):
        self.z = 0.0
        self.y = 0.0
        return self.y

    def step(self, u):
        self.z = min(max(self.z, u - 0.5), u + 0.5)
        a = math.exp(-1.0 / (0.03 * self.fs))
        self.y = a * self.y + (1.0 - a) * 0.5 * self.z
        return self.y


design = hx.design_loop(MyPlant(), u_min=-8.0, u_max=8.0, fs=800.0, seed=0)
s = design.summary()
print(f"overshoot {s['overshoot_pct']:.2f} %, SSE {s['sse_pct']:.3f} %, stable {s['stable']}")
print(f"sine tracking RMSE: {s['tracking_rmse_compensated']:.3f} with the inverse, "
      f"{s['tracking_rmse_uncompensated']:.3f} without")

run = design.verification.step_run
fig, ax = plt.subplots(figsize=(8, 3.5))
ax.plot(run.t, run.reference, "k--", lw=1, label="reference")
ax.plot(run.t, run.y, lw=1.2, label="output, designed loop")
ax.set_xlabel("time (s)")
ax.set_ylabel("output")
ax.legend(loc="best")
ax.set_title("design_loop: verification steps")
fig.tight_layout()
plt.show()
