"""identify_for_compensation on the zoo plants: open-loop tracking against the best static
linear inverse, and a steady inverse at constant references (open and closed loop).

Same settings for every plant (no plant-specific tuning). The fast versions use a reduced
grid (identical for all plants); the slow ones the defaults of identify_for_compensation.
Besides the three zoo plants, a Preisach + first-order-lag plant written for these tests
(``tests/preisach_plant.py``). The rate-independent ``state_lags`` candidates were added
while examining its misses (and Prandtl–Ishlinskii's), so it is no longer a plant the
method was not developed on. A Coleman–Hodgdon (Duhem) + second-order-lag piezo-stage plant
(``tests/duhem_plant.py``) was added afterwards, its parameters fixed before its first run,
and each case run once, with nothing changed after (the figures in the comments).

Open-loop protocol (the same for both inverses): the plant starts at rest, so each reference
is preceded by a lead-in, a 1 s ramp from the plant's rest output (its output before any
input) to ``r[0]``, which is not scored; the scoring also skips the first 20 % of the
reference. The compensator starts from ``u0 = (y_rest − c)/g`` (the least-squares line
through the identification data): the input that holds the lead-in's first sample, in
input units. Without the lead-in the reference starts away from the plant's output, and an
open-loop inverse of a rate-independent model keeps that start-up offset (a hysteretic plant
at a held input holds its output; only excursions wipe the offset out) for seconds.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize
from duhem_plant import DuhemLag
from preisach_plant import PreisachLag

from hystnarx.closedloop import closed_loop
from hystnarx.control.pid import PID
from hystnarx.inverse import InverseCompensator, InverseFlag, identify_for_compensation
from hystnarx.plants import DAQ, make_plant
from hystnarx.signals import filtered_noise, multisine, sine

PLANTS = ("prandtl-ishlinskii", "bouc-wen-actuator", "backlash", "preisach-lag")
FAST = {"degrees": (1,), "lags": (1, 2), "sign_sets": (("dx", "dy"), ("dy",), ("dx",))}


def _plant(name):
    if name == "duhem-lag":
        return DuhemLag()
    return PreisachLag() if name == "preisach-lag" else make_plant(name)


def _data(plant, duration, seed=1):
    lo, hi = plant.input_range
    u = filtered_noise(fs=plant.fs, duration=duration, rms=(hi - lo) / 6,
                       mean=(hi + lo) / 2, seed=seed)
    u = np.clip(u, lo, hi)
    return u, plant.simulate(u)[: u.size]


def _references(plant, duration=10.0):
    """Sine and multi-sine inside 70 % of the reachable output range (not identification)."""
    ylo, yhi = plant.output_range
    mid, half = 0.5 * (ylo + yhi), 0.5 * (yhi - ylo)
    return {
        "sine": sine(fs=plant.fs, duration=duration, frequency=0.5, amplitude=0.7 * half,
                     offset=mid),
        "multisine": multisine(fs=plant.fs, duration=duration, frequencies=[0.3, 0.7, 1.3],
                               amplitudes=[0.35 * half, 0.2 * half, 0.12 * half], offset=mid),
    }


LEAD_IN_S = 1.0


def _lead_in(plant, r):
    """``r`` preceded by the lead-in ramp from the plant's rest output; its length."""
    n = round(LEAD_IN_S * plant.fs)
    y_rest = float(plant.simulate(np.full(2, plant.input_range[0]))[0])
    return np.concatenate([np.linspace(y_rest, r[0], n, endpoint=False), r]), n


def _rmse(plant, u, r):
    """Tracking RMSE of the input ``u`` (lead-in included) on the reference ``r``."""
    n = u.size - r.size
    y = plant.simulate(u)[n: n + r.size]
    skip = r.size // 5
    return float(np.sqrt(np.mean((y[skip:] - r[skip:]) ** 2)))


def best_linear_rmse(plant, u_id, y_id, r):
    """Tracking RMSE of the best static linear inverse u = (r − c)/g for this reference.

    (g, c) start from the least-squares line through the identification data and are then
    optimised on the reference's own tracking RMSE (an oracle: the strongest such baseline).
    """
    lo, hi = plant.input_range
    g0, c0 = np.polyfit(u_id, y_id, 1)
    rr, _ = _lead_in(plant, r)

    def cost(p):
        g, c = p
        if abs(g) < 1e-9:
            return 1e9
        return _rmse(plant, np.clip((rr - c) / g, lo, hi), r)

    res = scipy.optimize.minimize(cost, [g0, c0], method="Nelder-Mead",
                                  options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 400})
    return min(float(res.fun), cost([g0, c0]))


def _u0(u_id, y_id, r, lo, hi):
    """The input that holds ``r[0]`` (the lead-in's start) on the least-squares line."""
    g, c = np.polyfit(u_id, y_id, 1)
    return float(np.clip((r[0] - c) / g, lo, hi))


def _compensated_rmse(cm, plant, r, u_id, y_id):
    lo, hi = plant.input_range
    rr, _ = _lead_in(plant, r)
    comp = InverseCompensator(cm.model, u_min=lo, u_max=hi, u0=_u0(u_id, y_id, rr, lo, hi))
    u = comp.compensate(rr)
    assert np.all(np.isfinite(u))
    # a stable inverse: it does not ride the actuator limits
    at_limit = np.mean((u <= lo) | (u >= hi))
    assert at_limit < 0.02
    assert np.mean((comp.flags_ & InverseFlag.CLIPPED) != 0) < 0.02
    return _rmse(plant, u, r)


def _check_plant(name, duration, options, expect_3x):
    plant = _plant(name)
    u, y = _data(plant, duration)
    cm = identify_for_compensation(u, y, input_range=plant.input_range, seed=0, n_workers=1,
                                   **options)
    assert cm.report.ok, str(cm.report)
    assert cm.delay >= 1
    assert "invertible" in cm.search.table()
    ratios = {}
    for rname, r in _references(plant).items():
        ratios[rname] = best_linear_rmse(plant, u, y, r) / _compensated_rmse(cm, plant, r, u, y)
    print(name, cm.search.best_["name"], {k: round(v, 2) for k, v in ratios.items()})
    if expect_3x:
        assert min(ratios.values()) >= 3.0, ratios
    return ratios


def _missed(figures):
    return pytest.mark.xfail(
        strict=True, reason=f"measured {figures}: the chosen invertible model's inverse does not "
        "reach 3x over the best static linear inverse on both references (docs/inverse.md, "
        "'Identification for compensation')")


# measured ratios (sine / multi-sine) in the comments; 8 s of data and the reduced grid
FAST_CASES = [
    pytest.param("prandtl-ishlinskii", marks=_missed("2.5x / 1.2x")),
    "bouc-wen-actuator",  # 11.7x / 13.4x
    "backlash",  # 16.9x / 9.7x
    "preisach-lag",  # 3.3x / 3.7x (noise seeds 2, 3: 2.7x / 1.4x, 3.4x / 2.1x; docs/inverse.md)
    # 3.42x / 7.61x; InverseCompensator warns (NotInvertibleWarning: no sign-consistent input
    # at 46.4 % of its own check, an excitation over 90 % of 0-10 V; identify_for_compensation's
    # check on the identification record's input passed)
    "duhem-lag",
]
# 20 s of data and the defaults of identify_for_compensation
CASES = [
    pytest.param("prandtl-ishlinskii", marks=_missed("2.0x / 1.0x")),
    "bouc-wen-actuator",  # 32.3x / 22.9x
    "backlash",  # 8.7x / 6.6x
    pytest.param("preisach-lag", marks=_missed("2.1x / 2.5x")),
    "duhem-lag",  # 25.13x / 18.8x
]


@pytest.mark.parametrize("name", FAST_CASES)
def test_fast_identify_for_compensation_beats_linear_inverse_3x(name):
    _check_plant(name, 8.0, FAST, expect_3x=True)


@pytest.mark.slow
@pytest.mark.parametrize("name", CASES)
def test_identify_for_compensation_defaults_beat_linear_inverse_3x(name):
    _check_plant(name, 20.0, {}, expect_3x=True)


# ----------------------------------------------------------------- steady inverse


def _held_reference(plant, n_ramp, n_hold):
    ylo, yhi = plant.output_range
    level = ylo + 0.6 * (yhi - ylo)
    start = 0.5 * (ylo + yhi)
    return np.concatenate([np.linspace(start, level, n_ramp), np.full(n_hold, level)])


@pytest.mark.parametrize("name", ["prandtl-ishlinskii", "bouc-wen-actuator"])
def test_steady_inverse_at_constant_reference(name):
    plant = make_plant(name)
    u, y = _data(plant, 8.0)
    cm = identify_for_compensation(u, y, input_range=plant.input_range, seed=0, n_workers=1,
                                   **FAST)
    lo, hi = plant.input_range
    lsb_u = (hi - lo) / 65536
    n = int(plant.fs)
    r = _held_reference(plant, n, 3 * n)
    comp = InverseCompensator(cm.model, u_min=lo, u_max=hi, u0=(lo + hi) / 2,
                              dead_band="auto")
    uc = comp.compensate(r)
    settled = uc[2 * n:]
    assert np.max(np.abs(np.diff(settled))) <= lsb_u
    assert np.ptp(settled) <= lsb_u
    exact = InverseCompensator(cm.model, u_min=lo, u_max=hi, u0=(lo + hi) / 2).compensate(r)
    print("exact mode, largest settled step:", np.max(np.abs(np.diff(exact[2 * n:]))))



@pytest.mark.parametrize("name", [
    # 1026 LSB with output_dead_band=0: a 4.5 V input jump when the PID output turns back by
    # 1e-6 V and reverses sign(dy) of the chosen model (regression: the output direction memory)
    "prandtl-ishlinskii",
    # was 2.00 LSB (a quantisation limit cycle of the integrator over three ADC levels)
    # before the PID's error dead band of one ADC step
    "bouc-wen-actuator",
])
def test_closed_loop_ripple_at_constant_reference_below_2_lsb(name):
    plant = make_plant(name)
    u, y = _data(plant, 8.0)
    cm = identify_for_compensation(u, y, input_range=plant.input_range, seed=0, n_workers=1,
                                   **FAST)
    lo, hi = plant.input_range
    n = int(plant.fs)
    r = _held_reference(plant, n, 3 * n)
    # closed loop through a 16-bit DAQ with a slow PI controller on the compensated plant
    ylo, yhi = plant.output_range
    pad = 0.2 * (yhi - ylo)
    daq = DAQ(make_plant(name), input_range=(lo, hi), output_range=(ylo - pad, yhi + pad),
              seed=3)
    lsb_y = (yhi - ylo + 2 * pad) / 65536
    comp = InverseCompensator(cm.model, u_min=lo, u_max=hi, dead_band="auto",
                              output_dead_band="auto")
    pid = PID(0.0, 0.5 * plant.fs / 50.0, dt=1.0 / plant.fs, error_dead_band=lsb_y)
    res = closed_loop(daq, r, pid=pid, compensator=comp, u_min=lo, u_max=hi)
    tail = res.y[3 * n:]
    print("closed-loop ripple / LSB:", np.ptp(tail) / lsb_y)
    assert np.ptp(tail) < 2 * lsb_y, (np.ptp(tail), lsb_y)
    assert abs(np.mean(tail) - r[-1]) <= 2 * lsb_y  # held at the level, not beside it
