"""Tests of hystnarx.control.stepinfo against hand-computed analytic values."""

import math

import numpy as np
import pytest

from hystnarx.control.stepinfo import step_info, tracking_error
from hystnarx.errors import InputError

T = np.linspace(0.0, 20.0, 200_001)


def test_first_order_rise_and_settling():
    y = 1.0 - np.exp(-T)
    info = step_info(T, y, y_final=1.0)
    assert info.rise_time == pytest.approx(math.log(9.0), abs=1e-4)
    assert info.settling_time == pytest.approx(math.log(50.0), abs=1e-4)
    # monotone response: the peak error is the initial error, both definitions agree
    assert info.settling_time_peak_error == pytest.approx(math.log(50.0), abs=1e-4)
    assert info.overshoot == 0.0
    assert info.undershoot == 0.0


def test_step_away_from_zero_matches_zero_based_step():
    """1 V → 3 V has the rise/settle of 0 → 2 V (python-control 0.10 gets this wrong)."""
    y02 = 2.0 * (1.0 - np.exp(-T))
    y13 = 1.0 + y02
    a = step_info(T, y02, y_final=2.0)
    b = step_info(T, y13, y_final=3.0)
    assert b.rise_time == pytest.approx(math.log(9.0), abs=1e-4)
    assert b.settling_time == pytest.approx(math.log(50.0), abs=1e-4)
    assert b.rise_time == pytest.approx(a.rise_time, abs=1e-9)
    assert b.y_initial == 1.0
    # scaling by y_final alone (band 2 % of 3 V) would settle at ln(100/3) ≈ 3.51 s instead
    assert abs(b.settling_time - math.log(100 / 3)) > 0.3


def test_downward_step():
    y = 3.0 - 2.0 * (1.0 - np.exp(-T))
    info = step_info(T, y, y_final=1.0)
    assert info.rise_time == pytest.approx(math.log(9.0), abs=1e-4)
    assert info.settling_time == pytest.approx(math.log(50.0), abs=1e-4)
    assert info.overshoot == 0.0


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_second_order_overshoot_formula(zeta):
    wn = 2.0
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    y = 1 - np.exp(-zeta * wn * T) / math.sqrt(1 - zeta**2) * np.sin(wd * T + phi)
    info = step_info(T, y, y_final=1.0)
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert info.overshoot == pytest.approx(expected, rel=1e-4)
    assert info.peak_time == pytest.approx(math.pi / wd, abs=1e-3)
    assert info.peak == pytest.approx(1 + expected / 100, rel=1e-6)


def test_peak_error_definition_differs_with_undershoot():
    # non-minimum-phase-like response dipping to -0.5 first: peak error 1.5 > |Δ| = 1
    y = 1 - np.exp(-T) - 1.5 * T * np.exp(-2 * T) * 2
    info = step_info(T, y, y_final=1.0)
    assert info.undershoot > 0
    assert info.settling_time_peak_error < info.settling_time


def test_steady_state_error_and_nan_when_not_reached():
    y = 1.9 * (1 - np.exp(-T))
    info = step_info(T, y, y_final=1.9, reference=2.0)
    assert info.steady_state_error == pytest.approx(5.0)
    short = step_info(T[:1000], y[:1000], y_final=1.9)  # only 0.1 s: 90 % never reached
    assert math.isnan(short.rise_time)


def test_bad_input():
    with pytest.raises(InputError, match="y_final"):
        step_info(T, np.ones_like(T))
    with pytest.raises(InputError, match="t"):
        step_info(T[::-1], 1 - np.exp(-T))
    with pytest.raises(InputError, match="lengths differ"):
        step_info(T, T[:-1])


def test_tracking_error():
    r = np.sin(np.linspace(0, 10, 1001))
    y = r + 0.01
    e = tracking_error(r, y)
    assert e.rmse == pytest.approx(0.01)
    assert e.nrmse == pytest.approx(0.01 / np.std(r), rel=1e-9)
    assert e.max_abs == pytest.approx(0.01)
    assert tracking_error(r, y, skip=10).rmse == pytest.approx(0.01)
