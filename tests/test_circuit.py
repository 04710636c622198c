"""Tests of the reconstructed hysteretic circuit (hystnarx.plants.circuit)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import signal as sps

from hystnarx.errors import InputError
from hystnarx.plants.base import Plant
from hystnarx.plants.circuit import (
    PRESETS,
    CircuitParameters,
    HystereticCircuit,
    dc_characteristic,
    equilibria,
    simulate_radau,
)
from hystnarx.signals import filtered_noise, triangle

FS = 800.0


# ---------------------------------------------------------------------------- parameters
def test_presets_listed_and_built():
    assert set(PRESETS) == {"table1", "paper-dynamics", "diode-backlash"}
    t1 = CircuitParameters.preset("table1")
    assert t1.R1 == 3.5e3 and t1.C2 == 0.82e-6 and t1.output_stage is None
    pd = CircuitParameters.preset("paper-dynamics")
    b1, b0, a1, a0 = pd.output_coefficients
    # eq. 17 with s in rad/sample: s_sample = s / fs
    assert (b1, a1) == pytest.approx((0.01592 * FS, 0.142 * FS))
    assert (b0, a0) == pytest.approx((0.05524 * FS**2, 0.05544 * FS**2))
    assert pd.output_dc_gain == pytest.approx(0.05524 / 0.05544)
    assert (pd.R1, pd.R4, pd.E_sat) == (t1.R1, t1.R4, t1.E_sat)
    # table1: 1 / (L2 C2 s^2 + R8 C2 s + 1)
    b1, b0, a1, a0 = t1.output_coefficients
    assert b1 == 0 and b0 == a0 == pytest.approx(1 / (9.7e-3 * 0.82e-6))
    assert a1 == pytest.approx(220 / 9.7e-3)


def test_derived_nonlinearity():
    p = CircuitParameters()
    assert p.gain == pytest.approx(1 + 22 / 3.3)
    assert p.breakpoints == pytest.approx([-13.5 / p.gain, 13.5 / p.gain])
    assert p.slopes[1] == pytest.approx(-22e3 / (3.3e3 * 22e3))
    v = np.linspace(-5, 5, 101)
    expected = (v - np.clip(p.gain * v, -13.5, 13.5)) / 22e3
    np.testing.assert_allclose(p.nic_current(v), expected, rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("name", ["R1", "R4", "L1", "C1", "C2", "E_sat", "R6"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_component_raises_naming_it(name, value):
    with pytest.raises(InputError) as exc:
        CircuitParameters(**{name: value})
    assert exc.value.argument == name


def test_bad_nonlinearity_and_stage():
    with pytest.raises(InputError, match="pwl_slopes"):
        CircuitParameters(pwl_slopes=(1e-4, -1e-4, 1e-4), pwl_breakpoints=(1.0,))
    with pytest.raises(InputError, match="pwl_breakpoints"):
        CircuitParameters(pwl_slopes=(1e-4, -1e-4, 1e-4), pwl_breakpoints=(1.0, -1.0))
    with pytest.raises(InputError, match="pwl_slopes"):
        CircuitParameters(pwl_slopes=(1e-4, -1e-4))
    with pytest.raises(InputError, match="output_stage"):
        CircuitParameters(output_stage=(0.0, 1.0, -1.0, 1.0))
    with pytest.raises(InputError, match="output_stage"):
        CircuitParameters(output_stage=(0.0, 1.0, 1.0))
    with pytest.raises(InputError, match="preset"):
        CircuitParameters.preset("table2")
    with pytest.raises(dataclasses.FrozenInstanceError):
        CircuitParameters().R1 = 1.0  # type: ignore[misc]


def test_bad_plant_arguments():
    for fs in (0.0, -800.0, float("nan")):
        with pytest.raises(InputError, match="fs"):
            HystereticCircuit(fs=fs)
    with pytest.raises(InputError, match="initial"):
        HystereticCircuit(initial="middle")
    c = HystereticCircuit(preset="table1")
    u = np.zeros(10)
    u[4] = np.nan
    with pytest.raises(InputError, match="sample 4"):
        c.simulate(u)
    with pytest.raises(InputError, match="u"):
        c.step(float("nan"))


# ---------------------------------------------------------------------------- DC curve
def test_dc_characteristic_s_shaped_for_table1():
    dc = dc_characteristic(CircuitParameters.preset("table1"))
    assert dc.bistable
    lo, hi = dc.window
    assert lo == pytest.approx(-0.107, abs=1e-3) and hi == pytest.approx(0.107, abs=1e-3)
    du = np.diff(dc.u)
    assert (du < 0).any() and (du > 0).any()  # non-monotone: S-shaped
    # the outer branches v = (u ± 2.15) / 1.159 (docs/circuit.md)
    upper = dc.v > 2.0
    np.testing.assert_allclose(dc.v[upper], (dc.u[upper] + 2.15) / 1.159, atol=3e-3)
    exact = (dc.u[upper] + 3.5e3 * 13.5 / 22e3) / (1 + 3.5e3 / 22e3)
    np.testing.assert_allclose(dc.v[upper], exact, rtol=1e-12)
    # exactly three equilibria at u = 0, the middle one unstable
    eqs = equilibria(CircuitParameters(), 0.0)
    assert [e.stable for e in eqs] == [True, False, True]
    assert eqs[0].v == pytest.approx(-2.15 / 1.159, abs=3e-3)


@pytest.mark.parametrize("r1", [3.2e3, 3.0e3, 1.0e3])
def test_dc_characteristic_monotone_below_3k3(r1):
    dc = dc_characteristic(CircuitParameters(R1=r1))
    assert not dc.bistable and dc.window is None
    assert (np.diff(dc.u) > 0).all()
    assert len(equilibria(CircuitParameters(R1=r1), 0.0)) == 1


def test_dc_characteristic_validation():
    with pytest.raises(InputError, match="v_range"):
        dc_characteristic(v_range=(1.0, -1.0))
    with pytest.raises(InputError, match="v_range"):
        dc_characteristic(v_range=3.0)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="n_points"):
        dc_characteristic(n_points=1)


# ---------------------------------------------------------------------------- simulation
def test_is_plant_and_resets_to_lower_branch():
    c = HystereticCircuit(preset="table1")
    assert isinstance(c, Plant) and c.fs == FS
    assert c.reset() == pytest.approx(-1.8529411764705879, rel=1e-12)
    upper = HystereticCircuit(preset="table1", initial="upper")
    assert upper.reset() == pytest.approx(1.85294, 1e-5)
    assert HystereticCircuit(preset="table1", initial="origin").reset() == 0.0
    # at rest the lower equilibrium is kept
    y = c.simulate(np.zeros(100))
    np.testing.assert_allclose(y, y[0], atol=1e-12)


def test_compiled_returns_fresh_state():
    c = HystereticCircuit()
    a = c.compiled()
    a.step(a.params, a.state, 3.0)
    b = c.compiled()
    np.testing.assert_array_equal(b.state, c.initial_state)
    assert not np.array_equal(a.state, b.state)


@pytest.mark.parametrize("preset", ["table1", "paper-dynamics"])
def test_online_equals_batch_exactly(preset):
    c = HystereticCircuit(preset=preset)
    u = filtered_noise(600, fs=FS, rms=1.5, seed=11)
    y = c.simulate(u)
    online = [c.reset()] + [c.step(x) for x in u[:-1]]
    np.testing.assert_array_equal(y, np.array(online))
    # a second reset restarts from the same state
    assert c.reset() == y[0] and c.step(u[0]) == y[1]


def _jump_count(y):
    return int(np.sum(np.abs(np.diff(np.sign(y))) > 0))


@pytest.mark.parametrize("preset", ["table1", "paper-dynamics"])
def test_agrees_with_radau_short(preset):
    """Within 1 mV RMS of scipy Radau (rtol 1e-9) on 0.15 s of noise crossing the loop."""
    c = HystereticCircuit(preset=preset)
    u = filtered_noise(120, fs=FS, rms=1.0, seed=3)
    y = c.simulate(u)
    assert _jump_count(y) >= 2  # the record does cross the hysteresis
    yr = simulate_radau(u, c.params, fs=FS, rtol=1e-9, atol=1e-7)
    rms = math.sqrt(np.mean((y - yr) ** 2))
    assert rms < 1e-3
    assert rms < 1e-6  # measured ≈ 1e-9 V: the scheme is exact between switchings


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["table1", "paper-dynamics"])
def test_agrees_with_radau_long(preset):
    c = HystereticCircuit(preset=preset)
    u = filtered_noise(1600, fs=FS, rms=2.0, seed=7)
    y = c.simulate(u)
    assert _jump_count(y) >= 4
    yr = simulate_radau(u, c.params, fs=FS, rtol=1e-9, atol=1e-10)
    assert math.sqrt(np.mean((y - yr) ** 2)) < 1e-3
    assert np.max(np.abs(y - yr)) < 1e-3


def test_general_pwl_equals_default_and_multi_segment_runs():
    p = CircuitParameters.preset("table1")
    same = p.replace(pwl_slopes=tuple(p.slopes), pwl_breakpoints=tuple(p.breakpoints))
    u = filtered_noise(400, fs=FS, rms=1.0, seed=2)
    np.testing.assert_allclose(
        HystereticCircuit(same).simulate(u), HystereticCircuit(p).simulate(u), atol=1e-12
    )
    # a five-segment characteristic (an extra, steeper outer slope beyond ±3 V)
    g0, ga = 1 / 22e3, -1 / 3.3e3
    five = p.replace(
        pwl_slopes=(4 * g0, g0, ga, g0, 4 * g0),
        pwl_breakpoints=(-3.0, -1.7, 1.7, 3.0),
    )
    u5 = filtered_noise(40, fs=FS, rms=3.0, seed=4)
    y5 = HystereticCircuit(five).simulate(u5)
    yr = simulate_radau(u5, five, fs=FS, atol=1e-7)
    assert np.abs(y5).max() > 3.0  # reaches the outer segments
    assert math.sqrt(np.mean((y5 - yr) ** 2)) < 1e-6


def _branches(u, y):
    """Loading (du > 0) and unloading (du < 0) branches of the last full cycle."""
    du = np.diff(u)
    up = du > 0
    # y[k+1] responds to u[k]: pair them
    return (u[:-1][up], y[1:][up]), (u[:-1][~up], y[1:][~up])


def test_rate_independent_loops_with_area():
    """Triangles at 0.1, 0.5, 1 Hz give the same loop y(u) except at the jumps (table1)."""
    window = 0.10671936758893308
    grid = np.linspace(-0.9, 0.9, 721)
    loops, areas = [], []
    for f in (0.1, 0.5, 1.0):
        n = round(2 * FS / f)  # two cycles; the second one is compared
        u = triangle(n, fs=FS, frequency=f, amplitude=1.0)
        y = HystereticCircuit(preset="table1").simulate(u)
        half = n // 2
        uc, yc = u[half:], y[half:]
        (ul, yl), (uu, yu) = _branches(uc, yc)
        il, iu = np.argsort(ul), np.argsort(uu)
        loops.append((np.interp(grid, ul[il], yl[il]), np.interp(grid, uu[iu], yu[iu])))
        # shoelace area of the closed cycle y[k+1] against u[k]
        areas.append(abs(np.sum(yc[1:] * np.diff(uc))))
        # each jump lasts a few samples (≈ 2.5–5 ms) whatever the rate
        assert 2 <= np.sum(np.abs(np.diff(yc)) > 0.05) <= 8
    # exclude the jumps (loading jumps near +window, unloading near −window)
    keep_l = np.abs(grid - window) > 0.05
    keep_u = np.abs(grid + window) > 0.05
    for load, unload in loops[1:]:
        np.testing.assert_allclose(load[keep_l], loops[0][0][keep_l], atol=2e-3)
        np.testing.assert_allclose(unload[keep_u], loops[0][1][keep_u], atol=2e-3)
    # the jumps are large (≈ 3.4 V) and the loop is open between the folds
    inside = np.abs(grid) < window - 0.01
    assert np.all(loops[0][1][inside] - loops[0][0][inside] > 3.0)
    # area ≈ window width × jump height (≈ 0.21 V × 3.7 V); nearly equal at the three
    # rates: only the few jump samples, which take a fixed time, move with the rate
    assert areas[0] > 0.5
    np.testing.assert_allclose(areas, areas[0], rtol=0.1)


def test_paper_dynamics_small_signal_matches_eq17():
    """On an outer branch the circuit is linear: step response = eq. 17 × branch slope."""
    c = HystereticCircuit(preset="paper-dynamics")
    n = 200
    u = np.full(n, -0.5)  # from rest on the lower branch (u = 0) to u = -0.5 (no jump)
    y = c.simulate(u)
    b1, b0, a1, a0 = c.params.output_coefficients
    slope = 1.0 / (1.0 + c.params.R1 / c.params.R4)  # dv/du on an outer segment
    t = np.arange(n) / FS
    _, ys = sps.step(sps.lti([b1, b0], [1.0, a1, a0]), T=t)
    expected = y[0] - 0.5 * slope * ys
    # the fast stage (≈ 30 µs) adds a tiny lag only
    np.testing.assert_allclose(y, expected, atol=2e-3)
    assert y[-1] - y[0] == pytest.approx(-0.5 * slope * b0 / a0, rel=1e-3)
    # underdamped: eq. 17 has zeta ≈ 0.30, so the response overshoots
    assert np.min(y - y[0]) < 1.2 * (y[-1] - y[0])


def test_table1_stage_invisible_at_800hz():
    c = HystereticCircuit(preset="table1")
    y = c.simulate(np.full(20, -0.5))
    slope = 1.0 / (1.0 + c.params.R1 / c.params.R4)
    np.testing.assert_allclose(y[2:], y[0] - 0.5 * slope, atol=1e-6)


@pytest.mark.parametrize("preset", ["table1", "paper-dynamics"])
def test_refining_substeps_changes_nothing(preset):
    """No switching goes unnoticed: 1, 8 (default) and 64 substeps give the same record."""
    u = filtered_noise(8000, fs=FS, rms=2.0, seed=5)
    y = HystereticCircuit(preset=preset).simulate(u)
    assert _jump_count(y) > 20
    fine = HystereticCircuit(preset=preset, substeps=64, refine_levels=20).simulate(u)
    coarse = HystereticCircuit(preset=preset, substeps=1, refine_levels=20).simulate(u)
    np.testing.assert_allclose(y, fine, atol=1e-8)
    np.testing.assert_allclose(coarse, fine, atol=1e-8)


def test_default_preset_agrees_between_circuit_and_dc_characteristic():
    from hystnarx.plants.circuit import DEFAULT_PRESET, CircuitParameters, dc_characteristic

    default = CircuitParameters.preset(DEFAULT_PRESET)
    assert HystereticCircuit().params == default
    np.testing.assert_array_equal(
        dc_characteristic().u, dc_characteristic(HystereticCircuit().params).u
    )
