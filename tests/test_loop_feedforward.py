"""closed_loop(structure="feedforward"): u_k = inverse(r_{k+L}) + PID (the design API's loop)."""

import numpy as np
import pytest

import hystnarx as hx
from hystnarx.closedloop import closed_loop
from hystnarx.control import PID
from hystnarx.design.simulate import run_loop
from hystnarx.errors import InputError
from hystnarx.narx.model import paper_model
from hystnarx.plants import make_plant
from hystnarx.plants.callable import CallablePlant


def _reference(rng, n=1500, lo=-1.5, hi=1.5):
    r = np.repeat(rng.uniform(lo, hi, n // 150), 150)[:n]
    r[:150] = 0.0
    return r


class _PythonTwin:
    """A compiled plant stepped one Python call per sample (the CallablePlant path)."""

    def __init__(self, plant):
        self.plant, self.fs = plant, plant.fs

    def reset(self):
        self.c = self.plant.compiled()
        return float(self.c.y0)

    def step(self, u):
        return float(self.c.step(self.c.params, self.c.state, u))


@pytest.mark.parametrize("structure", ["feedforward", "series"])
@pytest.mark.parametrize("case", range(4))
def test_compiled_loop_equals_the_python_plant_loop(case, structure):
    # design.run_loop runs compiled plants through closed_loop and a Python plant in its own
    # per-sample loop: the two must be the same arithmetic, in both structures
    rng = np.random.default_rng(case)
    model = paper_model()
    plants = [model.as_plant(), hx.HystereticCircuit(preset="paper-dynamics"),
              make_plant("backlash"), make_plant("prandtl-ishlinskii")]
    plant = plants[case]
    r = _reference(rng)
    kp, ki = rng.uniform(0.05, 0.4), rng.uniform(0.01, 0.1)
    limits = (-4, 4) if structure == "feedforward" else (-10, 10)
    runs = []
    for p in (plant, CallablePlant(_PythonTwin(plant), u_min=-10, u_max=10)):
        runs.append(run_loop(p, r, pid=PID(kp, ki, dt=1.0, u_min=limits[0], u_max=limits[1]),
                             compensator=hx.InverseCompensator(model, u_min=-10, u_max=10),
                             structure=structure, u_min=-10, u_max=10, limit=1e6))
    a, b = runs
    np.testing.assert_array_equal(a.y, b.y)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.v, b.v)
    direct = closed_loop(plant, r, pid=PID(kp, ki, dt=1.0, u_min=limits[0], u_max=limits[1]),
                         compensator=hx.InverseCompensator(model, u_min=-10, u_max=10),
                         structure=structure, u_min=-10, u_max=10, limit=1e6)
    np.testing.assert_array_equal(direct.u, a.u)
    # the PID's own limits hold; in the feed-forward loop they are only narrowed
    assert np.all((a.v >= limits[0]) & (a.v <= limits[1]))


def test_feedforward_without_feedback_is_the_inverse_along_the_reference():
    # PID gains 0: the plant input is the inverse (eq. 16) of the reference L samples
    # ahead, the batch compensation of the reference when the model is the plant
    model = paper_model()
    r = 0.8 * np.sin(2 * np.pi * np.arange(600) / 200.0)
    res = closed_loop(model.as_plant(), r, pid=PID(0.0, 0.0, dt=1.0),
                      compensator=hx.InverseCompensator(model, u_min=-10, u_max=10),
                      structure="feedforward", u_min=-10, u_max=10)
    u = hx.InverseCompensator(model, u_min=-10, u_max=10).compensate(r)
    np.testing.assert_allclose(res.u, u, rtol=0, atol=1e-12)
    assert np.all(res.v == 0.0)


def test_structure_is_checked():
    with pytest.raises(InputError, match="structure"):
        closed_loop(make_plant("backlash"), np.zeros(10), pid=PID(0.1, 0.1, dt=1.0),
                    structure="parallel")


def test_without_compensator_the_structures_agree():
    plant = make_plant("backlash")
    r = _reference(np.random.default_rng(9), lo=-0.5, hi=0.5)
    a = closed_loop(plant, r, pid=PID(0.3, 0.05, dt=1.0), structure="feedforward")
    b = closed_loop(plant, r, pid=PID(0.3, 0.05, dt=1.0))
    np.testing.assert_array_equal(a.y, b.y)
