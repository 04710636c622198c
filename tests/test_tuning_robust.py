"""tune_pid always answers on proper plants (issue: the control layer on any plant).

Every design returned must give a stable closed loop, checked here independently by the
closed-loop poles (delay by an order-8 Padé approximant, plus the neutral-system condition
|L(∞)| < 1 of a biproper loop with a delay); where the target margin is not reached,
``target_met`` is False and the note reports the achieved margin.
"""

import warnings

import numpy as np
import pytest

from hystnarx.control.tf import TransferFunction, UnstablePlantWarning, _pade
from hystnarx.control.tuning import tune_pid, ziegler_nichols
from hystnarx.errors import InputError


def closed_loop_poles_stable(gains, plant):
    kp, ki, kd, tf = gains.kp, gains.ki, gains.kd, gains.tf
    if kd > 0 and tf > 0:
        cn, cd = [kp * tf + kd, kp + ki * tf, ki], [tf, 1.0, 0.0]
    elif ki > 0:
        cn, cd = [kd, kp, ki], [1.0, 0.0]
    else:
        cn, cd = [kd, kp], [1.0]
    num = np.trim_zeros(np.polymul(cn, plant.num), "f")
    den = np.trim_zeros(np.polymul(cd, plant.den), "f")
    if plant.delay > 0:
        if num.size > den.size:
            return False
        if num.size == den.size and abs(num[0] / den[0]) >= 1.0:
            return False
        pn, pd = _pade(plant.delay, 8)
        num, den = np.polymul(num, pn), np.polymul(den, pd)
    char = np.trim_zeros(np.polyadd(den, num), "f")
    return bool(np.all(np.roots(char).real < 0))


def S(num, den, delay=0.0):
    return TransferFunction(num, den, delay=delay, time_unit="samples")


PLANTS = {
    "z^-1": S([1.0], [1.0], 1.0),
    "z^-3": S([1.0], [1.0], 3.0),
    "e^-s/(s+1)": TransferFunction([1.0], [1.0, 1.0], delay=1.0),
    "e^-s/(s+1) samples": S([1.0], [1.0, 1.0], 1.0),
    "1/(s(s+1))": TransferFunction([1.0], [1.0, 1.0, 0.0]),
    "1/(s(s+1)) samples": S([0.01], [1.0, 0.1, 0.0]),
    "1/(s+1)^3": TransferFunction([1.0], np.poly([-1.0, -1.0, -1.0])),
    "1/(s+1)^3 samples": S([0.001], np.poly([-0.1, -0.1, -0.1])),
    "reldeg0 (s+2)/(s+1)": TransferFunction([1.0, 2.0], [1.0, 1.0]),
    "reldeg0 with delay": S([0.5, 0.1], [1.0, 0.2], 2.0),
    "reldeg1 1/(s+1)": TransferFunction([1.0], [1.0, 1.0]),
    "near integrator": S([1.0], [1.0, 1e-6]),
    "near integrator + delay": S([1.0], [1.0, 1e-5], 2.0),
}


@pytest.mark.parametrize("controller", ["P", "PI", "PD", "PID", "PIDF"])
@pytest.mark.parametrize("name", list(PLANTS))
def test_tune_pid_always_answers_with_a_stable_loop(name, controller):
    plant = PLANTS[name]
    g, info = tune_pid(plant, controller=controller)
    assert info.closed_loop_stable
    assert closed_loop_poles_stable(g, plant), (name, controller, g)
    assert info.phase_margin > 0  # (a gain margin < 1 is a conditionally stable loop)
    if info.target_met:
        assert info.phase_margin == pytest.approx(60.0, abs=0.5)
    else:
        assert f"{info.phase_margin:.1f}°" in info.note  # achieved margin reported
        assert "not reachable" in info.note


@pytest.mark.parametrize("controller", ["P", "PI", "PD", "PID", "PIDF"])
def test_regression_pure_one_sample_delay(controller):
    """tune_pid(z⁻¹) raised ConvergenceError('no crossover gives a phase margin of 60°…')."""
    plant = PLANTS["z^-1"]
    g, info = tune_pid(plant, controller=controller)
    assert not info.target_met and info.note
    assert closed_loop_poles_stable(g, plant)
    if controller in ("PI", "PID", "PIDF"):
        # ≈ an integral controller K_i ≈ 0.5 /sample (ω_c h ≤ 0.5), margin just above 60°
        assert g.ki == pytest.approx(0.5, rel=0.01)
        assert info.phase_margin > 60.0


def test_pidtune_parity_kept_on_third_order_lag():
    g, info = tune_pid(PLANTS["1/(s+1)^3"], controller="PI")
    assert (g.kp, g.ki, info.crossover) == pytest.approx((1.14, 0.454, 0.52), rel=0.03)
    assert info.target_met and info.note == ""


def test_unreachable_fixed_crossover_still_stable():
    plant = PLANTS["e^-s/(s+1)"]
    g, info = tune_pid(plant, controller="PI", crossover=5.0)
    assert closed_loop_poles_stable(g, plant)
    assert not info.target_met and "reduced" in info.note


def test_invalid_input_still_raises():
    with pytest.raises(InputError, match="plant"):
        tune_pid(TransferFunction([0.0], [1.0, 1.0]))
    with pytest.raises(InputError, match="right-half-plane"):
        tune_pid(TransferFunction([1.0], [1.0, -1.0]))


def test_ziegler_nichols_on_unstable_plant_warns():
    plant = TransferFunction([10.0], np.poly([0.5, -2.0, -3.0]))
    with pytest.warns(UnstablePlantWarning, match="right-half-plane"):
        ziegler_nichols(plant, controller="PID")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ziegler_nichols(TransferFunction([1.0], np.poly([-1.0, -1.0, -1.0])))


def test_ziegler_nichols_on_rhp_plant_without_phase_crossover_says_why():
    # 1/(s-1): the phase stays above −180°, so no ultimate gain; the message says the plant
    # is unstable instead of only "never reaches −180°"
    with pytest.raises(InputError, match="right-half-plane"):
        ziegler_nichols(TransferFunction([1.0], [1.0, -1.0]))
