"""
Inverse sign modes compared
===========================

The inverse of eq. 13 (eq. 16) contains ``s_k = sign(x_k − x_{k−1})``, the sign of the
increment of the very input it solves for. The paper replaces it by the previous sign
(``sign_mode="previous"``); hystnarx can also pick the branch whose sign agrees with the
input it produces (``sign_mode="consistent"``). Running the model itself as the plant shows
what the approximation costs: with a perfect model, any tracking error is the inverse's own.
"""

import matplotlib.pyplot as plt
import numpy as np

import hystnarx as hx

eq13 = hx.paper_model()
print(hx.derive_inverse(eq13, "x1").equation())

fs = 800.0
t = np.arange(1600) / fs
reference = (2 + 2 * np.sin(4 * np.pi * t)) / 8  # Fig. 10a's reference, scaled to eq. 13

# %%
# Online, with the measured output
# --------------------------------
# In a loop the compensator sees the plant's measured output at every sample
# (``output_source="measured"``) and is stepped one sample at a time, as on a rig. Eq. 13
# has reversals at which no input is sign-consistent (its loading branch lies above its
# unloading one), so neither mode is exact, but the consistent one stays much closer.


def run_online(model, mode):
    compensator = hx.InverseCompensator(model, sign_mode=mode, output_source="measured")
    plant = model.as_plant(y_initial=[reference[0]])
    y_k = plant.reset()
    compensator.reset(reference[0])
    y = np.empty_like(reference)
    for k in range(len(reference)):
        y[k] = y_k
        target = reference[min(k + 1, len(reference) - 1)]  # the output wanted at k + 1
        y_k = plant.step(compensator.step(target, y=y_k))
    return y


# %%
# Open loop, on a counter-clockwise variant
# -----------------------------------------
# With the sign of eq. 13's ``sign(dx1)`` term flipped, the loop turns counter-clockwise
# and every reversal has a sign-consistent input: the consistent mode is then exact to
# rounding, open loop, with the reference in the law.
ccw = hx.PolynomialNARX(
    [str(term) for term in eq13.terms], eq13.coefficients * [1, 1, -1, 1, 1, 1]
)


def run_open_loop(model, mode):
    u = hx.InverseCompensator(model, sign_mode=mode).compensate(reference)
    return model.as_plant(y_initial=[reference[0]]).simulate(u)


fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5), layout="constrained")
cases = [("eq. 13, online, measured output", eq13, run_online),
         ("counter-clockwise eq. 13, open loop", ccw, run_open_loop)]
for ax, (title, model, run) in zip(axes, cases):
    for mode in ("previous", "consistent"):
        y = run(model, mode)
        print(f"{title:38s} {mode:10s}: RMS error {hx.rmse(reference, y):.2e}")
        ax.plot(t, y - reference, label=f"sign_mode={mode!r}")
    ax.set_title(title)
    ax.set_ylabel("tracking error")
    ax.legend(loc="upper right")
axes[-1].set_xlabel("time (s)")
plt.show()
