"""
Adaptive compensation of a drifting plant
=========================================

A hysteretic device drifts: here a backlash (play operator) followed by a first-order lag,
whose hysteresis width grows by 20 % and whose lag gain falls by 20 % over 60 s, followed by
a further 10 % step at 80 s (:func:`hystnarx.adaptive_scenarios.default_drift`). The same PI
and the same reference — a sine that moves for 4 s and holds for 2 s (no excitation while it
holds) — drive three loops:

* **fixed**: the inverse (eq. 16) of the model identified before the drift;
* **adaptive**: :class:`~hystnarx.inverse.adaptive.AdaptiveInverseCompensator`, the same
  law with the model's input terms re-estimated at every sample by recursive least squares
  (forgetting, a covariance bound so that it does not wind up while the reference holds);
* **fresh**: the inverse of a model identified afresh on the plant with its final, drifted
  parameters — what re-identification would give.

:func:`~hystnarx.adaptive_scenarios.run_drift_scenario` runs all three;
:func:`~hystnarx.plotting_adaptive.drift_scenario_figure` draws the parameters the adaptive
law used over time (beside the plant's drift factors) and the tracking errors.
"""

import matplotlib.pyplot as plt

from hystnarx.adaptive_scenarios import run_drift_scenario
from hystnarx.plotting_adaptive import drift_scenario_figure

result = run_drift_scenario("backlash", noise_rms=0.005, seed=1)

print(f"tracking RMSE over the last {result.score_s:g} s (V):")
for loop, rmse in result.rmse_last.items():
    print(f"  {loop:9s} {rmse:.4f}")
print(f"fixed / adaptive: {result.ratio_vs_fixed:.1f}; adaptive / fresh: "
      f"{result.ratio_vs_fresh:.2f}")

# %%
# The input gain estimate follows the drift of the lag gain; the output dynamics are held
# at the identified ones (``adapt="input"``). Below, the fixed inverse's error grows with
# the drift, the adaptive one's stays at the level of the freshly identified inverse.
fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 6), layout="constrained")
drift_scenario_figure(result, axes=axes)
plt.show()
