"""
The paper in ten lines
======================

The method of Pereira et al. (2019) end to end on the built-in simulation of their circuit
(:class:`hystnarx.HystereticCircuit` behind a 16-bit DAQ with measurement noise): identify a
NARX model with hysteresis regressors from filtered noise (eq. 13's kind), check Lemma 7,
derive the inverse (eq. 16), identify the transfer function of the compensated system
(eq. 17, with the loop's delay), tune a PI for a 60° phase margin and close the loop
(Fig. 5) on steps. ``hystnarx reproduce`` runs the full version with the paper's figures.
"""

import matplotlib.pyplot as plt
import numpy as np

import hystnarx as hx
from hystnarx.closedloop import closed_loop
from hystnarx.control import PID, identify_tf, tune_pid
from hystnarx.signals import filtered_noise, staircase

fs = 800.0
plant = hx.DAQ(hx.HystereticCircuit(preset="paper-dynamics", fs=fs), noise_rms=1e-3, seed=1)
u = np.clip(filtered_noise(duration=30.0, fs=fs, cutoff=6.0, rms=2.0, seed=1), -10, 10)
model = hx.identify(u, plant.simulate(u), degree=1, y_lags=3, x_lags=3,
                    sign_signals=("dx", "dy", "x"), criterion="bic")
print(hx.hysteresis_check(model, (-3.0, 3.0)))
inverse = hx.InverseCompensator(model, u_min=-10, u_max=10)
r = 3.0 + filtered_noise(duration=4.0, fs=fs, cutoff=40.0, rms=0.5, seed=2)
v = np.append(r[inverse.lead:], np.full(inverse.lead, r[-1]))  # what the PID output stands for
tf = identify_tf(v, plant.simulate(inverse.compensate(r)), fs=fs, order=(2, 1),
                 time_unit="samples", delay=inverse.lead).tf
gains, info = tune_pid(tf, controller="PI", phase_margin=60.0)
steps = staircase([0.0, 2.0, -2.0, 1.0, 3.0, -1.0, 0.5], hold=1.0, fs=fs)
loops = {label: closed_loop(plant, steps, pid=PID.from_gains(gains, dt=1.0, u_min=-10, u_max=10),
                            compensator=comp, u_min=-10, u_max=10)
         for label, comp in (("PI + inverse", inverse), ("PI alone", None))}

# %%
# What was identified and designed, and how the two loops track the steps:
print(model.summary())
print(tf)
print(gains, info, sep="\n")
for label, run in loops.items():
    print(f"{label:13s} tracking RMSE {run.tracking(skip=int(fs)).rmse:.3f} V")

t = np.arange(steps.size) / fs
fig, axes = plt.subplots(2, 1, sharex=True, sharey=True, figsize=(8, 5.5), layout="constrained")
for ax, (label, run) in zip(axes, loops.items()):
    ax.plot(t, run.y, color="tab:blue", label="output y")
    ax.plot(t, steps, "k", lw=1.5, label="reference")
    ax.set(ylabel="V", title=f"{label} (the same PI gains)")
    ax.legend(loc="upper right")
axes[-1].set_xlabel("time (s)")
fig.suptitle("Closed loop on the circuit (the steps of Table 2)")
plt.show()
