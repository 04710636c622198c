"""A model run as a plant reports divergence like free_run (regression, issue item 5)."""

import numpy as np
import pytest
from hystnarx.model import PolynomialNARX

from hystnarx.errors import DivergenceError


def unstable_model():
    return PolynomialNARX(["y[k-1]", "x1[k-1]"], [1.5, 1.0])


def test_as_plant_simulate_raises_like_free_run():
    m = unstable_model()
    x = np.ones(2000)
    with pytest.raises(DivergenceError) as fr:
        m.free_run(x)
    with pytest.raises(DivergenceError, match="diverged") as pl:
        m.as_plant().simulate(x)  # previously returned 1e181 … then inf/NaN silently
    assert pl.value.sample == fr.value.sample


def test_stable_model_as_plant_unchanged():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]"], [0.5, 1.0])
    x = np.sin(np.arange(300) / 10.0)
    assert np.allclose(m.as_plant().simulate(x), m.free_run(x), rtol=1e-12, atol=1e-12)
