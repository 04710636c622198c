"""
The bounding structure of eq. 13
================================

The paper's identified model (eq. 13, :func:`hystnarx.paper_model`) has a *bounding
structure* (Def. 6): the two curves of equilibria that its steady state follows when the
input increases (loading, ``sign(Δx) = +1``) and when it decreases (unloading,
``sign(Δx) = −1``). Lemma 7 gives sufficient conditions for the model to show
rate-independent hysteresis; :func:`hystnarx.hysteresis_check` checks them over an input
range and simulates a slow triangle, whose loop must lie inside the bounding structure.
"""

import matplotlib.pyplot as plt

import hystnarx as hx

model = hx.paper_model()
print(model.equation())
print(hx.cluster_table(model))

# %%
# The range of sign(Δy) over which each branch's equilibria are stable (eq. 15):
for regime, interval in hx.stability_interval(model).items():
    print(regime, interval)

# %%
# Lemma 7 over the normalised input range [−2, 2], with a slow simulated triangle
# (4000 samples per cycle) whose loop is compared with the bounding structure:
check = hx.hysteresis_check(model, (-2.0, 2.0), period=4000)
print(check)

h = hx.bounding_structure(model, (-2.0, 2.0), n=201)
fig, ax = plt.subplots(figsize=(7, 5), layout="constrained")
h.plot(
    ax,
    loops=[(check.x_sim, check.y_sim)],
    loop_labels=["eq. 13 free run, slow triangle"],
)
ax.set_title("Bounding structure of eq. 13 (Def. 6) and a quasi-static loop")
plt.show()
