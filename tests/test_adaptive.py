"""Adaptive inverse compensation (hystnarx.inverse.adaptive) and the adaptive loop."""

import numpy as np
import pytest

import hystnarx as hx
from hystnarx.adaptive_scenarios import adaptive_closed_loop, loop_pid
from hystnarx.closedloop import closed_loop
from hystnarx.errors import InputError
from hystnarx.inverse import InverseCompensator
from hystnarx.inverse.adaptive import AdaptiveFlag, AdaptiveInverseCompensator, input_polynomial
from hystnarx.signals import sine

# a lag with two input lags (input polynomial of degree 1) and a play-like sign term, and one
# with three (degree 2), written for these tests
TWO = hx.PolynomialNARX(["y[k-1]", "x1[k-1]", "x1[k-2]", "sign(dx1[k-1])"],
                        [0.7, 0.2, 0.06, -0.05])
THREE = hx.PolynomialNARX(["y[k-1]", "x1[k-1]", "x1[k-2]", "x1[k-3]"], [0.6, 0.3, 0.05, 0.02])
FOUR = hx.PolynomialNARX(["y[k-1]", "x1[k-1]", "x1[k-2]", "x1[k-3]", "x1[k-4]"],
                         [0.6, 0.3, 0.05, 0.02, 0.01])


def _max_zero(model):
    g, tail = input_polynomial(model)
    c = [model.coefficients[g]] + [model.coefficients[i] if i >= 0 else 0.0 for i in tail]
    return float(np.max(np.abs(np.roots(c))))


def test_input_polynomial_indices():
    assert input_polynomial(TWO) == (1, [2])
    m = hx.PolynomialNARX(["y[k-1]", "x1[k-1]", "x1[k-3]"], [0.5, 0.3, 0.1])
    assert input_polynomial(m) == (1, [-1, 2])


def test_exact_model_adapts_nothing_and_equals_the_fixed_compensator():
    """Plant = the model: the prediction errors are rounding, θ stays, u equals the fixed law."""
    plant = TWO.as_plant(fs=100.0)
    r = 0.4 * sine(fs=100.0, duration=20.0, frequency=0.5)
    kw = {"output_source": "reference", "u_min": -5.0, "u_max": 5.0}
    fixed = adaptive_closed_loop(plant, r, pid=loop_pid(100.0),
                                 compensator=InverseCompensator(TWO, **kw), lookahead=1)
    ad = adaptive_closed_loop(plant, r, pid=loop_pid(100.0),
                              compensator=AdaptiveInverseCompensator(TWO, **kw), lookahead=1)
    assert np.max(np.abs(ad.parameters - TWO.coefficients)) < 1e-12
    assert np.max(np.abs(ad.u - fixed.u)) < 1e-9
    assert np.max(np.abs(ad.y - r)[5:]) < 1e-9  # exact tracking by the inverse


def test_runs_inside_closed_loop_and_matches_the_recording_loop():
    plant = hx.textbook_model().as_plant(fs=100.0)
    model = hx.PolynomialNARX(hx.textbook_model().terms, [0.75, 0.35, 0.25])  # mismatched
    r = 1.0 + sine(fs=100.0, duration=10.0, frequency=0.3)
    pid = loop_pid(100.0)
    a = closed_loop(plant, r, pid=pid, compensator=AdaptiveInverseCompensator(model, u_min=-8.0,
                    u_max=8.0), u_min=-8.0, u_max=8.0, noise_rms=1e-3, seed=4)
    b = adaptive_closed_loop(plant, r, pid=pid, compensator=AdaptiveInverseCompensator(
        model, u_min=-8.0, u_max=8.0), u_min=-8.0, u_max=8.0, noise_rms=1e-3, seed=4)
    assert np.array_equal(a.y, b.y) and np.array_equal(a.u, b.u)
    assert np.all(np.isfinite(b.parameters))
    # it learned the plant (textbook model: 0.8 y + 0.4 sign(dx) + 0.2 x)
    assert np.max(np.abs(b.parameters[-1] - hx.textbook_model().coefficients)) < 0.02


def test_python_step_equals_compiled_step():
    comp = AdaptiveInverseCompensator(TWO, u_min=-5.0, u_max=5.0)
    c = comp.compiled()
    rng = np.random.default_rng(0)
    for _ in range(300):
        r, y = rng.uniform(-1, 1, 2)
        assert comp.step(r, y=y) == c.step(c.params, c.state, r, y)
    assert np.array_equal(comp.compiled().state, c.state)
    assert isinstance(comp.last_flag_, AdaptiveFlag)


def _force(comp, theta):
    """Put the estimator at ``theta`` and take one step whose data leave it there."""
    comp.reset_estimator(theta)
    return comp.step(0.0, y=0.0)


def test_gain_projection_keeps_sign_and_bound():
    comp = AdaptiveInverseCompensator(TWO, gain_min=0.1, freeze_gain=0.04)
    theta = TWO.coefficients.copy()
    theta[1] = 0.06  # below gain_min, above freeze_gain
    _force(comp, theta)
    assert comp.coefficients_[1] == pytest.approx(0.1)
    assert comp.estimate_[1] == pytest.approx(0.06)
    assert comp.last_flag_ & AdaptiveFlag.PROJECTED
    assert comp.counters_["projected"] == 1


@pytest.mark.parametrize("model", [TWO, THREE, FOUR], ids=["one-zero", "two-zeros", "three"])
def test_root_projection_over_random_cases(model):
    """Any estimate with input-polynomial zeros outside root_max is pulled back to root_max;
    one inside is left alone (seeded random cases; closed forms and numpy.roots)."""
    rng = np.random.default_rng(1)
    g, tail = input_polynomial(model)
    for _ in range(40):
        comp = AdaptiveInverseCompensator(model, root_max=0.9, gain_min=1e-3)
        theta = model.coefficients.copy()
        theta[g] = rng.uniform(0.1, 1.0)
        for i in tail:
            theta[i] = rng.normal(0.0, 0.6)
        inside = _max_zero(hx.PolynomialNARX(model.terms, theta)) <= 0.9
        _force(comp, theta)
        got = comp.model()
        if inside:
            assert np.array_equal(comp.coefficients_, theta)
            assert not comp.last_flag_ & AdaptiveFlag.PROJECTED
        else:
            assert _max_zero(got) == pytest.approx(0.9, rel=1e-9)
            assert comp.last_flag_ & AdaptiveFlag.PROJECTED
            assert comp.coefficients_[g] == theta[g]


def test_freeze_then_reset_path():
    comp = AdaptiveInverseCompensator(TWO, gain_min=0.1, freeze_gain=0.05, reset_after=5)
    accepted = comp.coefficients_.copy()
    bad = accepted.copy()
    bad[1] = -0.3  # wrong sign
    comp.reset_estimator(bad)
    comp._state[comp.coefficient_slice] = accepted  # the law still holds the good θ
    flags = [AdaptiveFlag(0)]
    for _ in range(5):
        comp.step(0.0, y=0.0)
        flags.append(comp.last_flag_)
        assert np.array_equal(comp.coefficients_, accepted)  # frozen
    assert all(f & AdaptiveFlag.FROZEN for f in flags[1:])
    assert flags[-1] & AdaptiveFlag.RESET and not flags[-2] & AdaptiveFlag.RESET
    assert np.array_equal(comp.estimate_, accepted)
    assert comp.counters_["resets"] == 1
    comp.step(0.0, y=0.0)
    assert not comp.last_flag_ & AdaptiveFlag.FROZEN


def test_reset_restores_the_initial_model():
    comp = AdaptiveInverseCompensator(TWO)
    rng = np.random.default_rng(2)
    for _ in range(50):
        comp.step(rng.uniform(), y=rng.uniform())
    comp.reset(0.3)
    assert np.array_equal(comp.coefficients_, TWO.coefficients)
    assert np.array_equal(comp.estimate_, TWO.coefficients)


@pytest.mark.parametrize(
    ("model", "kwargs", "arg"),
    [
        (hx.PolynomialNARX(["y[k-1]", "x1[k-1]", "x2[k-1]"], [0.5, 0.2, 0.1]), {}, "model"),
        (hx.PolynomialNARX(["y[k-1]", "x1[k-1]*y[k-1]"], [0.5, 0.2]), {}, "model"),
        (hx.PolynomialNARX(["y[k-1]", "x1[k]"], [0.5, 0.2]), {}, "model"),
        (TWO, {"root_max": 1.0}, "root_max"),
        (TWO, {"gain_min": 0.1, "freeze_gain": 0.2}, "freeze_gain"),
        (TWO, {"gain_min": 0.5}, "gain_min"),
        (TWO, {"adapt": ["y[k-1]"]}, "adapt"),
        (TWO, {"forgetting": 2.0}, "forgetting"),
        (TWO, {"reset_after": 0}, "reset_after"),
        (TWO, {"u_min": 1.0, "u_max": 0.0}, "u_max"),
    ],
)
def test_bad_arguments(model, kwargs, arg):
    with pytest.raises(InputError) as exc:
        AdaptiveInverseCompensator(model, **kwargs)
    assert exc.value.argument == arg


def test_bad_step_and_loop_arguments():
    comp = AdaptiveInverseCompensator(TWO)
    with pytest.raises(InputError, match="r_next"):
        comp.step(float("inf"), y=0.0)
    with pytest.raises(InputError, match="coefficients"):
        comp.reset_estimator([1.0, 2.0])
    plant = TWO.as_plant(fs=100.0)
    with pytest.raises(InputError, match="compensator"):
        adaptive_closed_loop(plant, np.zeros(10), pid=loop_pid(100.0), compensator=None)
    with pytest.raises(InputError, match="record_every"):
        adaptive_closed_loop(plant, np.zeros(10), pid=loop_pid(100.0), compensator=comp,
                             record_every=0)


def test_online_loop_controller_runs_the_adaptive_compensator():
    """LoopController (the rig-side controller) accepts it and agrees with the batch loop."""
    from hystnarx.closedloop import LoopController

    plant = hx.textbook_model().as_plant(fs=100.0)
    model = hx.PolynomialNARX(hx.textbook_model().terms, [0.75, 0.35, 0.25])
    r = 1.0 + sine(fs=100.0, duration=3.0, frequency=0.3)
    kw = {"u_min": -8.0, "u_max": 8.0}
    batch = closed_loop(plant, r, pid=loop_pid(100.0),
                        compensator=AdaptiveInverseCompensator(model, **kw), **kw)
    ctrl = LoopController(loop_pid(100.0), AdaptiveInverseCompensator(model, **kw), **kw)
    y = plant.reset()
    ctrl.reset(y, r0=r[0])
    u = np.empty(r.size)
    for k in range(r.size):
        u[k] = ctrl.step(r[k], y)
        y = plant.step(u[k])
    assert np.array_equal(u, batch.u)


def test_excitation_test_holds_the_estimate_at_a_constant_target():
    """Conditional updating: with a constant target the estimator stops after
    ``excitation_window`` samples (flag UNEXCITED, θ̂ kept), although the prediction
    errors of a mismatched model are large; with ``excitation=0`` it keeps updating."""
    true = hx.PolynomialNARX(TWO.terms, [0.7, 0.26, 0.06, -0.08])
    plant = true.as_plant(fs=100.0)
    r = np.concatenate([0.4 * sine(fs=100.0, duration=4.0, frequency=0.5), np.full(600, 0.3)])
    kw = {"output_source": "reference", "u_min": -5.0, "u_max": 5.0, "forgetting": 0.99}
    runs = {}
    for exc in (0.0, 1e-3):
        comp = AdaptiveInverseCompensator(TWO, excitation=exc, excitation_window=3, **kw)
        runs[exc] = adaptive_closed_loop(plant, r, pid=loop_pid(100.0), compensator=comp,
                                         lookahead=1, noise_rms=1e-4, seed=2)
    on = runs[1e-3]
    hold = slice(400 + 200, None)  # the target has settled 2 s after the stop
    quiet = np.ptp(on.v[hold]) < 1e-3
    assert quiet
    assert np.all(on.flags[hold] & AdaptiveFlag.UNEXCITED)
    assert np.ptp(on.parameters[hold], axis=0).max() == 0.0
    # moving: updates, except for a few samples at the crests of the sine
    assert np.mean(on.flags[10:380] & AdaptiveFlag.UNEXCITED > 0) < 0.1
    assert not np.any(runs[0.0].flags & AdaptiveFlag.UNEXCITED)
    comp = AdaptiveInverseCompensator(TWO, excitation=1e-3, excitation_window=3, **kw)
    comp.reset(0.0)
    for _ in range(10):
        comp.step(0.3, y=0.0)
    assert comp.counters_["unexcited"] == 10 - 3 and comp.last_flag_ & AdaptiveFlag.UNEXCITED
    with pytest.raises(InputError, match="excitation"):
        AdaptiveInverseCompensator(TWO, excitation=-1.0)
    with pytest.raises(InputError, match="excitation_window"):
        AdaptiveInverseCompensator(TWO, excitation=0.1, excitation_window=0)
