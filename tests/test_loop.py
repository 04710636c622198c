"""Tests of the closed loop of Fig. 5 (hystnarx.closedloop).

The compiled batch loop is checked against a plain Python loop of the online pieces
(``PID.step``, ``InverseCompensator.step``, ``Plant.step``), the online
:class:`LoopController` against the batch loop, and the loop's behaviour against control
theory (integral action, the offset of a P controller) and against the hysteretic circuit
(inverse compensation removes the limit cycle of the relay-like hysteresis).
"""

from __future__ import annotations

import numpy as np
import pytest

from hystnarx.closedloop import LoopController, LoopResult, closed_loop
from hystnarx.control.pid import PID
from hystnarx.errors import DivergenceError, InputError
from hystnarx.inverse import InverseCompensator
from hystnarx.narx.identification import identify
from hystnarx.narx.model import PolynomialNARX, paper_model, textbook_model
from hystnarx.plants.circuit import HystereticCircuit
from hystnarx.plants.daq import DAQ
from hystnarx.signals import filtered_noise

FS = 800.0


def python_loop(plant, reference, pid, compensator=None, *, noise=None, u_min=-np.inf,
                u_max=np.inf, u_rest=0.0):
    """The loop of Fig. 5 written out with the online steps (the reference implementation)."""
    r = np.asarray(reference, dtype=float)
    n = r.size
    noise = np.zeros(n) if noise is None else noise
    y0 = plant.reset()
    pid.reset(y0 if compensator is not None else u_rest, r0=r[0], y0=y0 + noise[0])
    if compensator is not None:
        compensator.reset(y0, u0=u_rest)
    y, ym, u, v = (np.empty(n) for _ in range(4))
    y[0] = y0
    for k in range(n):
        ym[k] = y[k] + noise[k]
        v[k] = pid.step(r[k], ym[k])
        uk = compensator.step(v[k], y=ym[k]) if compensator is not None else v[k]
        u[k] = min(max(uk, u_min), u_max)
        y_next = plant.step(u[k])
        if k + 1 < n:
            y[k + 1] = y_next
    return y, ym, u, v


def steps_reference(n: int, levels, y0: float = 0.0) -> np.ndarray:
    """Piecewise-constant reference starting at ``y0`` for 10 samples, then ``levels``."""
    r = np.full(n, float(y0))
    edges = np.linspace(10, n, len(levels) + 1).astype(int)
    for lo, hi, level in zip(edges[:-1], edges[1:], levels):
        r[lo:hi] = level
    return r


@pytest.fixture(scope="module")
def daq_circuit():
    return DAQ(HystereticCircuit(preset="paper-dynamics", fs=FS))


@pytest.fixture(scope="module")
def circuit_model(daq_circuit):
    """Model identified on 8 s of filtered noise (rms 2 V) through the DAQ-wrapped circuit."""
    x = filtered_noise(int(8 * FS), fs=FS, rms=2.0, seed=3)
    y = daq_circuit.simulate(x)
    return identify(x, y, degree=1, y_lags=3, x_lags=3, sign_signals=("dx", "dy", "x"),
                    criterion="bic")


# --------------------------------------------------------------------------- equivalence


@pytest.mark.parametrize("compensated", [None, "reference", "measured"])
@pytest.mark.parametrize("make_model", [paper_model, textbook_model])
def test_batch_equals_python_loop_on_narx_plant(make_model, compensated):
    """Compensated with either output source: "measured" reads the noisy y the PID saw."""
    model = make_model()
    plant = model.as_plant()
    r = steps_reference(400, [2.0, -1.0, 0.5, 3.0])
    kw = {"u_min": -10.0, "u_max": 10.0}
    if compensated:
        kw_c = {**kw, "output_source": compensated}
        comp, comp2 = InverseCompensator(model, **kw_c), InverseCompensator(model, **kw_c)
    else:
        comp = comp2 = None
    res = closed_loop(plant, r, pid=PID(0.5, 0.2, dt=1.0), compensator=comp,
                      noise_rms=0.01, seed=5, **kw)
    noise = res.y_measured - res.y
    y, ym, u, v = python_loop(plant, r, PID(0.5, 0.2, dt=1.0), comp2, noise=noise, **kw)
    np.testing.assert_allclose(res.y, y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.y_measured, ym, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.u, u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.v, v, rtol=0, atol=1e-12)
    assert res.compensated is (compensated is not None)
    np.testing.assert_array_equal(res.reference, r)
    np.testing.assert_allclose(res.t, np.arange(r.size) / plant.fs)
    # the loop did something: the output moved with the reference
    assert np.ptp(res.y) > 1.0


@pytest.mark.parametrize("compensated", [False, True])
def test_batch_equals_python_loop_on_daq_circuit(daq_circuit, circuit_model, compensated):
    y0 = daq_circuit.compiled().y0
    r = np.full(800, 1.0)
    r[:40] = y0
    kw = {"u_min": -10.0, "u_max": 10.0}
    pid_args = (0.3, 0.06)
    comp = InverseCompensator(circuit_model, **kw) if compensated else None
    res = closed_loop(daq_circuit, r, pid=PID(*pid_args, dt=1.0), compensator=comp, **kw)
    comp2 = InverseCompensator(circuit_model, **kw) if compensated else None
    y, _ym, u, v = python_loop(daq_circuit, r, PID(*pid_args, dt=1.0), comp2, **kw)
    np.testing.assert_allclose(res.y, y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.u, u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.v, v, rtol=0, atol=1e-12)
    # outputs are ADC readings: multiples of the LSB from the bottom of the range
    lsb = daq_circuit.output_lsb
    codes = (res.y + 10.0) / lsb
    np.testing.assert_allclose(codes, np.rint(codes), atol=1e-6)


@pytest.mark.parametrize("compensated", [False, True])
def test_loop_controller_equals_batch_u(compensated):
    model = paper_model()
    plant = model.as_plant()
    r = steps_reference(300, [1.5, -0.5, 2.5])
    kw = {"u_min": -5.0, "u_max": 5.0}
    comp = InverseCompensator(model, **kw) if compensated else None
    res = closed_loop(plant, r, pid=PID(0.5, 0.2, dt=1.0), compensator=comp, **kw)
    ctrl = LoopController(PID(0.5, 0.2, dt=1.0),
                          InverseCompensator(model, **kw) if compensated else None, **kw)
    ctrl.reset(res.y[0], r0=r[0])
    u = np.array([ctrl.step(r[k], res.y_measured[k]) for k in range(r.size)])
    np.testing.assert_allclose(u, res.u, rtol=0, atol=1e-12)
    # after a reset the controller replays the same inputs
    ctrl.reset(res.y[0], r0=r[0])
    assert ctrl.step(r[0], res.y[0]) == pytest.approx(res.u[0], abs=1e-12)


def test_loop_controller_drives_plant_like_batch():
    """Controller + online plant in a Python loop gives the batch loop's output."""
    model = textbook_model()
    plant = model.as_plant()
    r = steps_reference(200, [3.0, -3.0])
    kw = {"u_min": -10.0, "u_max": 10.0}
    res = closed_loop(plant, r, pid=PID(0.5, 0.2, dt=1.0),
                      compensator=InverseCompensator(model, **kw), **kw)
    ctrl = LoopController(PID(0.5, 0.2, dt=1.0), InverseCompensator(model, **kw), **kw)
    y = plant.reset()
    ctrl.reset(y, r0=r[0])
    ys = [y]
    for k in range(r.size - 1):
        y = plant.step(ctrl.step(r[k], y))
        ys.append(y)
    np.testing.assert_allclose(ys, res.y, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- noise


def _noisy_run(seed, noise_rms=0.05):
    model = textbook_model()
    r = steps_reference(500, [2.0, -2.0])
    return closed_loop(model.as_plant(), r, pid=PID(0.5, 0.2, dt=1.0),
                       compensator=InverseCompensator(model), noise_rms=noise_rms, seed=seed)


def test_noise_is_seeded():
    a, b, c = _noisy_run(1), _noisy_run(1), _noisy_run(2)
    for name in ("y", "y_measured", "u", "v"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.y_measured - a.y, c.y_measured - c.y)
    assert not np.array_equal(a.u, c.u)
    e = a.y_measured - a.y
    assert np.std(e) == pytest.approx(0.05, rel=0.15)
    assert abs(np.mean(e)) < 0.02


def test_zero_noise_means_measured_equals_output():
    res = _noisy_run(1, noise_rms=0.0)
    np.testing.assert_array_equal(res.y_measured, res.y)
    # and the seed does not matter then
    np.testing.assert_array_equal(_noisy_run(7, noise_rms=0.0).u, res.u)


# --------------------------------------------------------------------------- limits / errors


def test_actuator_limits_are_respected():
    model = textbook_model()
    r = steps_reference(300, [5.0, -5.0, 1.0])
    for comp in (None, InverseCompensator(model)):
        res = closed_loop(model.as_plant(), r, pid=PID(5.0, 1.0, dt=1.0), compensator=comp,
                          u_min=-0.5, u_max=0.75)
        assert res.u.min() == -0.5 and res.u.max() == 0.75  # reached, never passed
        assert np.all((res.u >= -0.5) & (res.u <= 0.75))


def test_divergence_raises_with_sample_index():
    integrator = PolynomialNARX(["y[k-1]", "x1[k-1]"], [1.0, 1.0]).as_plant()
    r = np.ones(50)
    limit = 1e6
    with pytest.raises(DivergenceError) as info:
        closed_loop(integrator, r, pid=PID(1e3, 10.0, dt=1.0), limit=limit)
    # the first sample whose output exceeds the limit, from the Python loop
    y, *_ = python_loop(integrator, r, PID(1e3, 10.0, dt=1.0))
    first = int(np.flatnonzero(np.abs(y) > limit)[0])
    assert info.value.sample == first
    assert 1 < first < 10
    assert str(first) in str(info.value)
    # the same loop with a moderate gain stays bounded and tracks
    r[:5] = 0.0
    res = closed_loop(integrator, r, pid=PID(0.5, 0.0, dt=1.0), limit=limit)
    assert abs(res.y[-1] - 1.0) < 1e-6


@pytest.mark.parametrize(
    ("kwargs", "argument"),
    [
        ({"u_min": 1.0, "u_max": 1.0}, "u_min"),
        ({"u_min": 2.0, "u_max": -2.0}, "u_min"),
        ({"noise_rms": -0.1}, "noise_rms"),
        ({"reference": [1.0, np.nan, 1.0]}, "reference"),
        ({"reference": [1.0]}, "reference"),
        ({"reference": [1.0, np.inf]}, "reference"),
        ({"limit": 0.0}, "limit"),
        ({"limit": np.nan}, "limit"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_input_raises_input_error(kwargs, argument):
    kwargs = dict(kwargs)
    r = kwargs.pop("reference", np.ones(10))
    with pytest.raises(InputError) as info:
        closed_loop(textbook_model().as_plant(), r, pid=PID(0.5, 0.2, dt=1.0), **kwargs)
    assert info.value.argument == argument


def test_loop_controller_bad_input():
    with pytest.raises(InputError):
        LoopController(PID(0.5, 0.2, dt=1.0), u_min=1.0, u_max=0.0)
    ctrl = LoopController(PID(0.5, 0.2, dt=1.0), InverseCompensator(textbook_model()))
    with pytest.raises(InputError) as info:
        ctrl.step(np.nan, 0.0)
    assert info.value.argument == "r"
    with pytest.raises(InputError) as info:
        ctrl.step(0.0, np.inf)
    assert info.value.argument == "y"


# --------------------------------------------------------------------------- behaviour


def test_pi_removes_steady_state_error_on_first_order_plant():
    """y_{k+1} = 0.9 y_k + 0.1 u_k (unit DC gain): PI → no offset, P → 100/(1 + kp) %."""
    plant = PolynomialNARX(["y[k-1]", "x1[k-1]"], [0.9, 0.1]).as_plant(fs=100.0)
    r = np.zeros(600)
    r[20:] = 1.0
    res = closed_loop(plant, r, pid=PID(0.5, 0.1, dt=1.0))
    assert isinstance(res, LoopResult)
    info = res.step_info(start=20)
    assert info.steady_state_error < 1e-6          # percent
    assert info.y_final == pytest.approx(1.0, abs=1e-8)
    assert 0.0 < info.rise_time < 1.0               # seconds (fs = 100 Hz)
    assert np.isfinite(info.settling_time)
    kp = 0.5
    p_only = closed_loop(plant, r, pid=PID(kp, 0.0, dt=1.0)).step_info(start=20)
    assert p_only.steady_state_error == pytest.approx(100.0 / (1.0 + kp), rel=1e-6)
    assert p_only.y_final == pytest.approx(kp / (1.0 + kp), rel=1e-6)


def test_compensation_removes_hysteresis_limit_cycle(daq_circuit, circuit_model):
    """A step from rest to 1 V across the transition band of the circuit (2 s at 800 Hz).

    Without compensation the PI limit-cycles on the relay-like hysteresis; with the inverse
    of the identified model in the loop the output holds the reference closely.
    """
    y0 = daq_circuit.compiled().y0
    assert y0 < -1.0                                  # rest on the lower branch
    r = np.full(int(2 * FS), 1.0)
    r[:80] = y0
    kw = {"u_min": -10.0, "u_max": 10.0}
    plain = closed_loop(daq_circuit, r, pid=PID(0.3, 0.06, dt=1.0), **kw)
    comp = closed_loop(daq_circuit, r, pid=PID(0.3, 0.06, dt=1.0),
                       compensator=InverseCompensator(circuit_model, **kw), **kw)
    last = slice(-int(0.5 * FS), None)                # the last 0.5 s
    rms_plain = float(np.sqrt(np.mean((plain.y[last] - 1.0) ** 2)))
    rms_comp = float(np.sqrt(np.mean((comp.y[last] - 1.0) ** 2)))
    # uncompensated: a sustained oscillation around the reference, not a settled output
    assert rms_plain > 0.5
    assert np.ptp(plain.y[last]) > 1.0
    assert np.ptp(plain.u[last]) < 19.0               # not a saturation bang-bang
    # compensated: an order of magnitude better, centred on the reference
    assert rms_comp < 0.15
    assert rms_comp < rms_plain / 5
    assert abs(np.mean(comp.y[last]) - 1.0) < 0.02
