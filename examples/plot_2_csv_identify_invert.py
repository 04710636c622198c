"""
Identify, analyse and invert from a CSV file
============================================

The workflow on a user's own measurement: a CSV file with a time column, the input and
the output. Here the file is written first from a simulated plant (the circuit's
``table1`` preset behind a 16-bit DAQ with measurement noise), so that the example runs
anywhere; with a real record, start at :func:`hystnarx.data.load_signals`.
"""

import shutil
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import hystnarx as hx
from hystnarx.data import load_signals, save_columns
from hystnarx.signals import filtered_noise, sine

fs = 800.0
plant = hx.DAQ(hx.HystereticCircuit(preset="table1", fs=fs), noise_rms=2e-3, seed=3)
u = filtered_noise(duration=20.0, fs=fs, cutoff=6.0, rms=2.0, seed=3)
folder = Path(tempfile.mkdtemp())
csv = save_columns(folder / "measurement.csv",
                   {"time": np.arange(u.size) / fs, "u": u, "y": plant.simulate(u)})
print(csv.read_text().splitlines()[:3])

# %%
# Read it back (the sample rate comes from the time column), hold out the last quarter for
# validation, and identify a NARX model with hysteresis regressors (FROLS, BIC):
u, y = load_signals(csv, ["u", "y"], time_column="time")
n_id = 3 * len(u) // 4
model = hx.identify(u[:n_id], y[:n_id], degree=1, y_lags=2, x_lags=2,
                    sign_signals=("dx", "dy", "x"), criterion="bic")
print(model.summary())
y_free = model.free_run(u[n_id:], y[n_id:])
print(f"free-run validation nRMSE (eq. 8): {hx.nrmse(y[n_id:], y_free, skip=model.start):.3f}")

# %%
# Analyse: does the model satisfy Lemma 7's conditions for hysteresis over the input range?
print(hx.hysteresis_check(model, (-3.0, 3.0)))

# %%
# Invert: the compensation law derived from the model's terms, and the input that should
# make the plant follow a reference, checked open loop on the plant itself. The reference
# stays above the band of outputs where the circuit has no stable equilibrium (its branch
# jump), which no input can hold; the first second is the way there from rest.
print(hx.derive_inverse(model, "x1").equation())
compensator = hx.InverseCompensator(model, u_min=-10, u_max=10)
t = np.arange(int(4 * fs)) / fs
reference = sine(duration=4.0, fs=fs, frequency=1.0, amplitude=1.5, offset=4.0)
u_ff = compensator.compensate(reference)
y_ff = plant.simulate(u_ff)
print(f"open-loop tracking RMSE with the inverse, after 1 s: "
      f"{hx.rmse(reference, y_ff, skip=int(fs)):.3f} V")

fig, (ax_v, ax_c) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
tv = np.arange(len(y) - n_id) / fs
ax_v.plot(tv, y[n_id:], label="measured (CSV)")
ax_v.plot(tv, y_free, "--", label="model, free run")
ax_v.set(xlabel="time (s)", ylabel="output y (V)", title="Validation")
ax_v.legend(loc="upper right")
ax_c.plot(t, reference, "k", lw=2, label="reference")
ax_c.plot(t, y_ff, label="plant output, compensated")
ax_c.plot(t, u_ff, ":", label="compensator output u")
ax_c.set(xlabel="time (s)", ylabel="V", title="Inverse compensation, open loop")
ax_c.legend(loc="upper right")
plt.show()
shutil.rmtree(folder)  # the temporary CSV
