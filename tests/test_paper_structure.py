"""The paper's structure (eq. 13) on the circuit presets, and the backlash topology."""

from __future__ import annotations

import numpy as np
import pytest
from hystnarx.model import paper_model

from hystnarx.errors import InputError
from hystnarx.paper_structure import (
    PAPER_CLUSTERS,
    fit_paper_structure,
    paper_excitation,
    paper_structure_on_circuit,
)
from hystnarx.plants.circuit import (
    BACKLASH_DEADBAND,
    CircuitParameters,
    HystereticCircuit,
    dc_characteristic,
    equilibria,
    simulate_radau,
)
from hystnarx.plants.spice import to_spice_netlist


def _play(u: np.ndarray, r: float, p0: float) -> np.ndarray:
    out, p = np.empty_like(u), p0
    for k, uk in enumerate(u):
        p = min(max(p, uk - r), uk + r)
        out[k] = p
    return out


# ----------------------------------------------------------------- backlash topology
def test_backlash_preset_parameters():
    p = CircuitParameters.preset("diode-backlash")
    pd = CircuitParameters.preset("paper-dynamics")
    assert p.topology == "backlash" and pd.topology == "nic"
    assert p.deadband == BACKLASH_DEADBAND
    assert p.output_coefficients == pd.output_coefficients
    assert (p.R1, p.C1) == (pd.R1, pd.C1)


@pytest.mark.parametrize("bad", [0.0, -0.3, float("nan"), float("inf")])
def test_backlash_deadband_validated(bad):
    with pytest.raises(InputError, match="deadband"):
        CircuitParameters(deadband=bad)


@pytest.mark.parametrize("seed", range(5))
def test_backlash_is_a_play_operator(seed):
    """With R1 C1 = 35 µs ≪ 1.25 ms and the invisible RLC stage, y is the play of u."""
    rng = np.random.default_rng(seed)
    d = float(rng.uniform(0.1, 1.0))
    p = CircuitParameters(deadband=d)
    u = paper_excitation(1600, rms=float(rng.uniform(0.5, 3.0)), seed=seed)
    y = HystereticCircuit(p).simulate(u)
    expected = np.concatenate([[-d], _play(u[:-1], d, -d)])  # y[k + 1] responds to u[k]
    assert np.max(np.abs(y - expected)) < 2e-3


def test_backlash_kernel_matches_radau():
    p = CircuitParameters.preset("diode-backlash")
    u = paper_excitation(2000, rms=2.0, seed=4)[1000:1040]  # a stretch with motion
    y = HystereticCircuit(p).simulate(u)
    assert np.sqrt(np.mean((y - simulate_radau(u, p)) ** 2)) < 1e-6


def test_backlash_rest_states_and_dc_band():
    p = CircuitParameters.preset("diode-backlash")
    lo, hi = equilibria(p, 0.5)
    assert (lo.v, hi.v) == pytest.approx((0.5 - p.deadband, 0.5 + p.deadband))
    assert HystereticCircuit(p, initial="upper").initial_state[1] == pytest.approx(p.deadband)
    dc = dc_characteristic(p)
    assert dc.band == p.deadband and dc.fold_v.size == 0 and not dc.bistable
    assert dc_characteristic(CircuitParameters()).band == 0.0


def test_backlash_not_exported_to_spice():
    with pytest.raises(InputError, match="NIC topology"):
        to_spice_netlist(CircuitParameters.preset("diode-backlash"), np.zeros(10), 800.0)


# ------------------------------------------------------------------ eq. 13 itself
def test_eq13_switches_at_input_reversals():
    """A 0.05 V reversal on a ramp throws eq. 13 onto the other branch (≈ 1.5 V down)."""
    x = np.concatenate([np.linspace(0, 1, 800), np.linspace(1, 0.95, 40)])
    y = paper_model().free_run(x)
    assert y[-1] - y[799] < -1.0
    # and the gap between the branches does not depend on amplitude or frequency
    gaps = []
    for amp, period in ((1.0, 3200), (3.0, 800)):
        xs = amp * np.sin(2 * np.pi * np.arange(3 * period) / period)
        ys = paper_model().free_run(xs)[-period:]
        xs = xs[-period:]
        near, dx = np.abs(xs[1:]) < 0.05 * amp, np.diff(xs)
        gaps.append(ys[1:][near & (dx > 0)].mean() - ys[1:][near & (dx < 0)].mean())
    assert gaps == pytest.approx([1.57, 1.57], abs=0.05)


# ------------------------------------------------------------- the fixed structure
def test_fit_recovers_eq13_from_its_own_output():
    x = paper_excitation(4000, seed=3)
    xv = paper_excitation(4000, seed=4)
    m = paper_model()
    fit = fit_paper_structure(x, m.free_run(x), xv, m.free_run(xv))
    assert fit.nrmse_least_squares < 1e-6
    rows = fit.coefficients()
    assert [r["term"] for r in rows] == [str(t) for t in m.terms]
    assert [r["least_squares"] for r in rows] == pytest.approx(list(m.coefficients), abs=1e-6)
    assert "0.1263" in fit.coefficient_table()
    assert len(PAPER_CLUSTERS) == 6


def test_fit_validates_lengths():
    with pytest.raises(InputError, match="y_val"):
        fit_paper_structure(np.ones(100), np.ones(100), np.ones(50), np.ones(40))


def test_paper_structure_backlash_against_nic_small():
    """Smaller scale (6000-sample records): fits the play-type preset, not the fold type."""
    backlash = paper_structure_on_circuit("diode-backlash", n=6000, seed=1)
    nic = paper_structure_on_circuit("paper-dynamics", n=6000, seed=1)
    assert backlash.best_nrmse <= 0.15
    assert nic.best_nrmse > 0.25


@pytest.mark.parametrize("seed", [0, 1])
def test_paper_structure_reaches_target_on_backlash_preset(seed):
    """The paper's records: 24 000 samples, validation on a fresh seed; nRMSE ≤ 0.15."""
    fit = paper_structure_on_circuit("diode-backlash", seed=seed)
    assert fit.nrmse_least_squares <= 0.15
    assert fit.nrmse_refined <= 0.15


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["table1", "paper-dynamics"])
@pytest.mark.parametrize("R1", [2.5e3, 3.5e3, 10e3])
def test_paper_structure_fails_on_fold_type_presets(preset, R1):
    assert paper_structure_on_circuit(preset, R1=R1).best_nrmse > 0.2
