"""Tests of the SPICE export (hystnarx.plants.spice).

The ngspice comparison runs only when ``ngspice`` is installed. Tolerance: 1 mV RMS and
10 mV at any sample over a 0.5 s noise record crossing the loop; measured (ngspice 39,
``reltol=1e-6``, gear): ≈ 0.08 mV RMS, ≈ 1.6 mV max (at the jump samples).
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from hystnarx.errors import InputError
from hystnarx.plants.circuit import CircuitParameters, HystereticCircuit
from hystnarx.plants.spice import (
    NgspiceNotFoundError,
    run_ngspice,
    simulate_spice,
    to_spice_netlist,
)
from hystnarx.signals import filtered_noise

FS = 800.0
needs_ngspice = pytest.mark.skipif(shutil.which("ngspice") is None, reason="ngspice absent")


def test_netlist_contents():
    u = np.array([0.0, 0.5, -0.25])
    net = to_spice_netlist(CircuitParameters.preset("table1"), u, FS)
    assert "VIN in 0 PWL(" in net and ".tran" in net and "uic" in net
    assert "BNIC v 0 I=" in net and "EBUF vb 0 v 0 1" in net
    assert "R8 vb n2 220" in net and "L2 n2 y 0.0097" in net
    # ZOH: u[1] starts at t = 1/fs
    assert "0.00125 0 0.001250001 0.5" in net
    net2 = to_spice_netlist(CircuitParameters.preset("paper-dynamics"), u, FS)
    assert "BY y 0 V=" in net2 and "R8 " not in net2
    with pytest.raises(InputError, match="params"):
        to_spice_netlist("table1", u, FS)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="fs"):
        to_spice_netlist(CircuitParameters(), u, 0.0)
    with pytest.raises(InputError, match="u"):
        to_spice_netlist(CircuitParameters(), [0.0, np.nan], FS)


def test_missing_ngspice_raises_clear_error():
    with pytest.raises(NgspiceNotFoundError, match="not found"):
        run_ngspice("* x\n.end\n", executable="ngspice-that-does-not-exist")


@needs_ngspice
@pytest.mark.spice
@pytest.mark.parametrize("preset", ["table1", "paper-dynamics"])
def test_ngspice_agrees_with_simulator(preset):
    c = HystereticCircuit(preset=preset)
    u = filtered_noise(400, fs=FS, rms=1.0, seed=3)
    y = c.simulate(u)
    assert np.sum(np.abs(np.diff(np.sign(y))) > 0) >= 2  # crosses the hysteresis
    ys = simulate_spice(u, c.params, fs=FS)
    d = y - ys
    assert math.sqrt(np.mean(d**2)) < 1e-3
    assert np.max(np.abs(d)) < 1e-2
