"""
The Bouc–Wen hysteretic benchmark
=================================

The Bouc–Wen oscillator of Noël & Schoukens (2016), a public benchmark for nonlinear
system identification: a mass on a spring with a hysteretic restoring force, driven by a
force ``u`` (N), its displacement ``y`` (m) sampled at 750 Hz. :class:`hystnarx.plants.BoucWen`
simulates it with the benchmark's integration scheme. Here it is excited with a random-phase
multisine (5–150 Hz, like the benchmark's), and a linear ARX model is compared with a NARX
model that has the signs of the output increment and of the output, sign(Δy) and sign(y),
among its regressors — the hysteretic force switches branch when the velocity changes sign.
Both are fitted by least squares on the one-step error and then refined on the free-run
error (:func:`hystnarx.refine_free_run`), which is what simulation asks of them.
"""

import matplotlib.pyplot as plt
import numpy as np

import hystnarx as hx
from hystnarx.signals import multisine

plant = hx.BoucWen()
fs = plant.fs
lines = np.arange(5.0, 150.0 + 1e-9, fs / 1024)  # every line of a 1024-sample period in band


def excitation(seconds, seed):
    phases = np.random.default_rng(seed).uniform(0, 2 * np.pi, lines.size)
    x = multisine(duration=seconds, fs=fs, frequencies=lines, amplitudes=np.ones(lines.size),
                  phases=phases)
    return 50.0 * x / np.std(x)  # 50 N RMS


u_id, u_val = excitation(10.0, seed=1), excitation(4.0, seed=2)
y_id, y_val = plant.simulate(u_id), plant.simulate(u_val)

# %%
# Two models from the same data, scored in free run on the validation record:
candidates = {
    "linear ARX (degree 1, lags 4)": dict(degree=1, y_lags=4, x_lags=4, sign_signals=()),
    "hysteretic NARX (degree 2, lags 4, sign(Δy), sign(y))": dict(
        degree=2, y_lags=4, x_lags=4, sign_signals=("dy", "y")),
}
simulated = {}
for name, options in candidates.items():
    model = hx.identify(u_id, y_id, criterion="bic", **options)
    refined, _ = hx.refine_free_run(model, u_id, y_id, max_nfev=30)
    for stage, m in (("least squares", model), ("refined", refined)):
        error = hx.rmse(y_val, m.free_run(u_val, y_val), skip=m.start)
        print(f"{name}, {stage}: {m.n_terms} terms, free-run RMS error {error:.2e} m")
    simulated[name] = refined.free_run(u_val, y_val)

t = np.arange(y_val.size) / fs
window = (t > 1.0) & (t < 1.5)
fig, (ax_y, ax_e) = plt.subplots(2, 1, sharex=True, figsize=(8, 5), layout="constrained")
ax_y.plot(t[window], 1e3 * y_val[window], "k", lw=2, label="Bouc–Wen")
for name, y_sim in simulated.items():
    ax_y.plot(t[window], 1e3 * y_sim[window], "--", label=name)
    ax_e.plot(t[window], 1e3 * (y_sim - y_val)[window], label=name)
ax_y.set_ylabel("displacement (mm)")
ax_y.legend(loc="upper right", fontsize="small")
ax_e.set_ylabel("free-run error (mm)")
ax_e.set_xlabel("time (s)")
fig.suptitle("Bouc–Wen benchmark: free-run validation (both models refined)")
plt.show()
