"""
Your own plant in the loop
==========================

Any plant can be identified, compensated and controlled: subclass
:class:`hystnarx.plants.Plant` and implement :meth:`~hystnarx.plants.Plant.compiled`,
which returns a numba-compiled ``step(params, state, u) -> y_next`` with its parameters
and initial state (:class:`hystnarx.plants.CompiledPlant`). ``reset``, ``step`` and
``simulate`` follow from it, and the compiled closed loop drives it directly.

The plant here is a play operator (backlash of half-width ``r``, the building block of
Prandtl–Ishlinskii models) followed by a first-order lag — not the paper's circuit:

.. math::

    p_k = \\min\\bigl(\\max(p_{k-1},\\, u_k - r),\\, u_k + r\\bigr), \\qquad
    y_{k+1} = a\\, y_k + (1 - a)\\, g\\, p_k .
"""

import matplotlib.pyplot as plt
import numpy as np
from numba import njit

import hystnarx as hx
from hystnarx.closedloop import LoopController, closed_loop
from hystnarx.control import PID
from hystnarx.plants import CompiledPlant, Plant
from hystnarx.signals import filtered_noise, staircase


@njit(cache=True)
def _backlash_lag_step(params, state, u):
    r, a, g = params[0], params[1], params[2]
    state[0] = min(max(state[0], u - r), u + r)  # the play operator's output p
    state[1] = a * state[1] + (1.0 - a) * g * state[0]  # the lag's output y
    return state[1]


class BacklashLag(Plant):
    """Play operator (half-width ``r``) followed by a first-order lag (pole ``a``, gain ``g``)."""

    def __init__(self, *, r=0.5, a=0.9, g=1.5, fs=500.0):
        super().__init__()
        self.r, self.a, self.g, self.fs = r, a, g, fs

    def compiled(self):
        params = np.array([self.r, self.a, self.g])
        return CompiledPlant(_backlash_lag_step, params, np.zeros(2), 0.0)


plant = BacklashLag()
fs = plant.fs

# %%
# While the input moves, the play operator's output is ``u − r·sign(Δu)``, so a first-order
# NARX model with the sign of the input increment, the paper's φ(Δx), describes the plant;
# identify it and build its inverse compensator:
u = filtered_noise(duration=20.0, fs=fs, cutoff=5.0, rms=1.5, seed=7)
y = plant.simulate(u)
model = hx.identify(u, y, degree=1, y_lags=1, x_lags=1, sign_signals=("dx",),
                    criterion="bic")
print(model.summary())
compensator = hx.InverseCompensator(model, u_min=-5, u_max=5)

# %%
# Closed loop on steps, with and without the inverse (same PI, gains per sample):
reference = staircase([0.0, 1.0, -0.5, 1.5, 0.5, -1.0], hold=1.0, fs=fs)
runs = {}
for label, comp in (("PI + inverse", compensator), ("PI alone", None)):
    pid = PID(0.3, 0.15, dt=1.0, u_min=-5, u_max=5)
    runs[label] = closed_loop(plant, reference, pid=pid, compensator=comp, u_min=-5, u_max=5)
    print(f"{label:13s} tracking RMSE {runs[label].tracking().rmse:.3f}")

# %%
# The same controller online, one sample at a time, as it would run on a rig:
# :class:`hystnarx.closedloop.LoopController` turns ``(r_k, y_k)`` into ``u_k``. It gives
# the compiled loop's output sample for sample.
controller = LoopController(PID(0.3, 0.15, dt=1.0, u_min=-5, u_max=5), compensator,
                            u_min=-5, u_max=5)
y_k = plant.reset()
controller.reset(y_k)
y_online = np.empty_like(reference)
for k, r_k in enumerate(reference):
    y_online[k] = y_k
    y_k = plant.step(controller.step(r_k, y_k))
print("online = batch:", np.allclose(y_online, runs["PI + inverse"].y))

t = np.arange(reference.size) / fs
fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
ax.plot(t, reference, "k", lw=2, label="reference")
for label, run in runs.items():
    ax.plot(t, run.y, label=label)
ax.set(xlabel="time (s)", ylabel="output y", title="Backlash + lag: closed-loop steps")
ax.legend(loc="upper right")
plt.show()
