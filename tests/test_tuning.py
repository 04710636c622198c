"""Tests of hystnarx.control.tuning against MATLAB pidtune's documented example."""

import math

import numpy as np
import pytest

from hystnarx.control.pid import PIDGains
from hystnarx.control.tf import TransferFunction
from hystnarx.control.tuning import (
    FOPDT,
    amigo,
    fopdt_approximation,
    margins,
    simc,
    tune_pid,
    ultimate_gain,
    ziegler_nichols,
)
from hystnarx.errors import InputError

P3 = TransferFunction([1.0], np.poly([-1.0, -1.0, -1.0]))  # 1/(s+1)^3
EQ17 = TransferFunction([0.01592, 0.05524], [1.0, 0.142, 0.05544], time_unit="samples",
                        fs=800.0)


def test_pidtune_default_pi():
    """pidtune(1/(s+1)^3, 'PI') → Kp 1.14, Ki 0.454, ωc 0.5205 rad/s, PM 60° (MathWorks docs)."""
    g, info = tune_pid(P3, controller="PI")
    assert g.kp == pytest.approx(1.14, rel=0.03)
    assert g.ki == pytest.approx(0.454, rel=0.03)
    assert info.crossover == pytest.approx(0.5205, rel=0.03)
    assert info.phase_margin == pytest.approx(60.0, abs=0.5)
    assert info.closed_loop_stable and info.target_met and info.note == ""
    assert g.kd == 0.0


def test_pidtune_pi_fixed_crossover_unreachable_margin():
    """pidtune(1/(s+1)^3, 'PI', 1.0) → Kp 2.83, Ki 0.0495, PM 44° (60° unreachable)."""
    g, info = tune_pid(P3, controller="PI", crossover=1.0)
    assert g.kp == pytest.approx(2.83, rel=0.01)
    assert g.ki == pytest.approx(0.0495, rel=0.01)
    assert info.phase_margin == pytest.approx(44.0, abs=0.5)
    assert info.crossover == 1.0
    assert not info.target_met
    assert "not reachable" in info.note


def test_fixed_crossover_reachable_is_exact():
    g, info = tune_pid(P3, controller="PI", crossover=0.3, phase_margin=65.0)
    L = g.transfer_function() * P3
    assert abs(L.freqresp([0.3])[0]) == pytest.approx(1.0, rel=1e-9)
    assert info.phase_margin == pytest.approx(65.0, abs=1e-6)
    assert info.target_met


@pytest.mark.parametrize("controller", ["P", "PD", "PID", "PIDF"])
def test_other_controllers_meet_the_margin(controller):
    g, info = tune_pid(P3, controller=controller)
    assert info.phase_margin == pytest.approx(60.0, abs=0.5)
    assert info.closed_loop_stable
    m = margins(g, P3)
    assert m.phase_margin == pytest.approx(info.phase_margin, abs=1e-6)
    if controller == "PIDF":
        assert g.tf == pytest.approx(g.kd / g.kp / 10.0)
        assert g.kp / g.ki / (g.kd / g.kp) == pytest.approx(4.0)


def test_design_focus_changes_ti_td_ratio():
    gb, _ = tune_pid(P3, controller="PID", design_focus="balanced")
    gr, _ = tune_pid(P3, controller="PID", design_focus="reference-tracking")
    gd, _ = tune_pid(P3, controller="PID", design_focus="disturbance-rejection")
    ratio = [g.kp / g.ki / (g.kd / g.kp) for g in (gb, gr, gd)]
    assert ratio == pytest.approx([4.0, 8.0, 2.5])
    assert gd.ki > gb.ki > gr.ki


def test_eq17_in_samples_pid_lands_near_the_papers_gains():
    """Table 2's PID Tuner gains (3.27, 0.35, 7.69) have ωc ≈ 0.57 rad/sample, Ti/Td ≈ 4."""
    paper = margins(PIDGains(3.27, 0.35, 7.69, 0.0, "samples"), EQ17)
    assert paper.gain_crossover == pytest.approx(0.567, abs=0.005)
    g, info = tune_pid(EQ17, controller="PID")
    assert info.crossover == pytest.approx(0.5, rel=1e-3)  # ω_c h ≤ 0.5 bound
    assert "w_max" in info.note
    assert info.phase_margin == pytest.approx(60.0, abs=0.5)
    assert g.kp == pytest.approx(3.27, rel=0.1)
    # the same design in seconds gives the same controller
    gs, infos = tune_pid(EQ17.to_seconds(), controller="PID")
    assert gs.ki == pytest.approx(g.to_seconds(800.0).ki, rel=1e-6)
    assert infos.crossover == pytest.approx(info.crossover * 800.0, rel=1e-6)


def test_tuner_rejects_bad_plants():
    with pytest.raises(InputError, match="right-half-plane"):
        tune_pid(TransferFunction([1.0], [1.0, -1.0]))
    with pytest.raises(InputError, match="improper"):
        tune_pid(([1.0, 0.0, 0.0], [1.0, 1.0]))
    with pytest.raises(InputError, match="controller"):
        tune_pid(P3, controller="PIDD")
    with pytest.raises(InputError, match="phase_margin"):
        tune_pid(P3, phase_margin=-5.0)


def test_margins_of_known_loop():
    # L = 1/(s+1)^3 alone: phase −180° at ω = √3, |L| = 1/8 there → GM 8; |L| < 1 always
    m = margins(P3)
    assert m.gain_margin == pytest.approx(8.0, rel=1e-9)
    assert m.phase_crossover == pytest.approx(math.sqrt(3.0), rel=1e-9)
    assert math.isinf(m.phase_margin)
    # K = 4: |L(jω)| = 1 at ω = √(4^{2/3} − 1), PM = 180° − 3 atan(ω)
    m4 = margins(TransferFunction([4.0], P3.den))
    w = math.sqrt(4 ** (2 / 3) - 1)
    assert m4.gain_crossover == pytest.approx(w, rel=1e-9)
    assert m4.phase_margin == pytest.approx(180 - 3 * math.degrees(math.atan(w)), abs=1e-6)
    assert m4.gain_margin == pytest.approx(2.0, rel=1e-9)
    # with a delay: 1/(s) e^{-s}: crossover 1, PM = 90° − 57.3°
    md = margins(TransferFunction([1.0], [1.0, 0.0], delay=1.0))
    assert md.phase_margin == pytest.approx(90 - math.degrees(1.0), abs=1e-6)


def test_ultimate_gain_and_ziegler_nichols():
    ku, pu = ultimate_gain(P3)
    assert ku == pytest.approx(8.0)
    assert pu == pytest.approx(2 * math.pi / math.sqrt(3))
    g = ziegler_nichols(P3, controller="PID")
    assert g.kp == pytest.approx(0.6 * 8.0)
    assert g.ki == pytest.approx(0.6 * 8.0 / (pu / 2))
    assert g.kd == pytest.approx(0.6 * 8.0 * pu / 8)
    gs = ziegler_nichols((1.0, 2.0, 0.5), controller="PI", method="step")
    assert gs.kp == pytest.approx(0.9 * 2.0 / 0.5)
    assert gs.ki == pytest.approx(gs.kp / (0.5 / 0.3))


def test_fopdt_approximation_recovers_an_fopdt_and_rules():
    F = TransferFunction([2.0], [3.0, 1.0], delay=0.7)
    f = fopdt_approximation(F)
    assert (f.gain, f.time_constant, f.delay) == pytest.approx((2.0, 3.0, 0.7), rel=1e-3)
    s = simc(FOPDT(2.0, 3.0, 0.7))
    # SIMC with τc = θ: Kc = τ/(K 2θ), τI = min(τ, 8θ)
    assert s.kp == pytest.approx(3.0 / (2.0 * 1.4))
    assert s.ki == pytest.approx(s.kp / 3.0)
    a = amigo(FOPDT(2.0, 3.0, 0.7), controller="PID")
    assert a.kp == pytest.approx((0.2 + 0.45 * 3.0 / 0.7) / 2.0)
    with pytest.raises(InputError, match="tau_c"):
        simc(FOPDT(1.0, 1.0, 0.0))
    with pytest.raises(InputError, match="dead time"):
        amigo(FOPDT(1.0, 1.0, 0.0))
