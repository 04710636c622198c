"""Tests of the DAQ layer (hystnarx.plants.daq)."""

from __future__ import annotations

import numpy as np
import pytest

from hystnarx.errors import InputError
from hystnarx.plants.base import Plant, _simulate_compiled
from hystnarx.plants.circuit import HystereticCircuit
from hystnarx.plants.daq import DAQ, quantise
from hystnarx.signals import filtered_noise

FS = 800.0


@pytest.fixture(scope="module")
def u():
    return filtered_noise(1500, fs=FS, rms=2.0, seed=21)


def test_quantise_levels_and_clipping():
    x = np.linspace(-12, 12, 10001)
    q = quantise(x, -10.0, 10.0, 4)
    assert np.unique(q).size == 16
    assert q.min() == -10.0 and q.max() == 10.0
    lsb = 20.0 / 15.0
    codes = (q + 10.0) / lsb
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-9)
    assert np.max(np.abs(q - np.clip(x, -10, 10))) <= lsb / 2 + 1e-12


def test_daq_is_a_plant_with_fs_of_the_plant():
    c = HystereticCircuit(fs=400.0)
    d = DAQ(c)
    assert isinstance(d, Plant) and d.fs == 400.0 and d.sample_time == 1 / 400.0
    assert d.input_lsb == pytest.approx(20.0 / 65535)


def test_quantised_noise_free_equals_plant_on_quantised_input(u):
    c = HystereticCircuit()
    d = DAQ(c, bits=12, output_range=(-3.0, 3.0))
    y = d.acquire(u)
    expected = d.quantise_output(c.simulate(d.quantise_input(u)))
    np.testing.assert_array_equal(y, expected)
    assert np.abs(y).max() <= 3.0
    codes = (y + 3.0) / d.output_lsb
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-6)
    # the input is clipped: a command of 50 V acts as 10 V
    big = np.full(50, 50.0)
    np.testing.assert_array_equal(d.simulate(big), d.simulate(np.full(50, 10.0)))


def test_noise_seeded_and_online_equals_batch(u):
    d = DAQ(HystereticCircuit(), noise_rms=0.02, seed=9)
    y = d.simulate(u)
    np.testing.assert_array_equal(y, DAQ(HystereticCircuit(), noise_rms=0.02, seed=9).simulate(u))
    assert not np.array_equal(y, DAQ(HystereticCircuit(), noise_rms=0.02, seed=10).simulate(u))
    online = [d.reset()] + [d.step(x) for x in u[:-1]]
    np.testing.assert_array_equal(y, np.array(online))
    # also with seed=None: the seed is drawn once at construction
    d2 = DAQ(HystereticCircuit(), noise_rms=0.02)
    y2 = d2.simulate(u[:200])
    np.testing.assert_array_equal(y2, [d2.reset()] + [d2.step(x) for x in u[:199]])


def test_noise_level(u):
    clean = DAQ(HystereticCircuit(), bits=24).simulate(u)
    noisy = DAQ(HystereticCircuit(), bits=24, noise_rms=0.05, seed=1).simulate(u)
    assert np.std(noisy - clean) == pytest.approx(0.05, rel=0.1)


def test_compiled_is_noise_free_quantised_plant(u):
    d = DAQ(HystereticCircuit(), bits=10, noise_rms=0.5, seed=2)
    c = d.compiled()
    yc = _simulate_compiled(c.step, c.params, c.state, c.y0, u)
    np.testing.assert_array_equal(yc, DAQ(HystereticCircuit(), bits=10).simulate(u))


def test_daq_validation():
    c = HystereticCircuit()
    with pytest.raises(InputError, match="plant"):
        DAQ(object())  # type: ignore[arg-type]
    with pytest.raises(InputError, match="bits"):
        DAQ(c, bits=0)
    with pytest.raises(InputError, match="input_range"):
        DAQ(c, input_range=(1.0, -1.0))
    with pytest.raises(InputError, match="output_range"):
        DAQ(c, output_range=(0.0,))  # type: ignore[arg-type]
    with pytest.raises(InputError, match="noise_rms"):
        DAQ(c, noise_rms=-0.1)
    with pytest.raises(InputError, match="seed"):
        DAQ(c, seed=-1)
    d = DAQ(c)
    with pytest.raises(InputError, match="u"):
        d.step(float("nan"))
    with pytest.raises(InputError, match="sample 2"):
        d.simulate([0.0, 1.0, np.nan])
