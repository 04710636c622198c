"""Tests of the zoo plants: Prandtl–Ishlinskii, Bouc–Wen actuator, backlash; and drift."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete, dlsim

from hystnarx.errors import InputError
from hystnarx.plants import (
    Backlash,
    BoucWenActuator,
    Drift,
    PrandtlIshlinskii,
    available_plants,
    make_plant,
)
from hystnarx.plants.boucwen_actuator import bouc_wen_jump
from hystnarx.plants.drift import drift_scales
from hystnarx.plants.prandtl_ishlinskii import play_operator
from hystnarx.signals import filtered_noise, sine

ZOO = {
    "prandtl-ishlinskii": PrandtlIshlinskii,
    "bouc-wen-actuator": BoucWenActuator,
    "backlash": Backlash,
}
NAMES = list(ZOO)


def scaled_plant(name: str, width: float, gain: float):
    """The plant whose constant parameters equal the nominal ones after a drift (w, g)."""
    if name == "prandtl-ishlinskii":
        p = PrandtlIshlinskii()
        return PrandtlIshlinskii(thresholds=p.thresholds * width, weights=p.weights,
                                 gain=p.gain * gain)
    if name == "bouc-wen-actuator":
        p = BoucWenActuator()
        # drive g (d u − h) with h of amplitude w α: the same as d' = g d, α' = w α
        return BoucWenActuator(d=p.d * gain, alpha=p.alpha * width)
    p = Backlash()
    return Backlash(half_width=p.half_width * width, gain=p.gain * gain)


def random_input(plant, rng: np.random.Generator, seconds: float = 4.0) -> np.ndarray:
    """Filtered noise over the input range, with a few held random levels."""
    lo, hi = plant.input_range
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    u = filtered_noise(fs=plant.fs, duration=seconds, rms=half / 2.5, mean=mid,
                       seed=int(rng.integers(2**31)))
    n = u.size
    for _ in range(3):
        i = int(rng.integers(n - 50))
        u[i:i + int(rng.integers(10, 200))] = rng.uniform(lo, hi)
    return np.clip(u, lo, hi)


def loop_area(u: np.ndarray, y: np.ndarray) -> float:
    """Signed area ∮ y du of a closed input–output curve (positive when counter-clockwise)."""
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(u)) * -1.0)


# --------------------------------------------------------------------------- registry
def test_registry_and_factory():
    names = available_plants()
    for name, cls in ZOO.items():
        assert name in names
        assert isinstance(make_plant(name), cls)
    assert isinstance(make_plant("circuit:table1"), type(make_plant("circuit:paper-dynamics")))
    p = make_plant("backlash", half_width=0.25, fs=1000.0)
    assert (p.half_width, p.fs) == (0.25, 1000.0)
    with pytest.raises(InputError) as exc:
        make_plant("preisach")
    assert exc.value.argument == "name"


# --------------------------------------------------------------- batch == online, finite
@pytest.mark.parametrize("name", NAMES)
def test_online_equals_batch_bit_for_bit_with_drift(name):
    drift = Drift(ramp_start_s=0.5, ramp_duration_s=1.0, width_scale_end=1.2,
                  gain_scale_end=0.8, step_time_s=2.0, step_width_scale=0.9,
                  step_gain_scale=1.1)
    plant = make_plant(name, drift=drift)
    u = random_input(plant, np.random.default_rng(1), seconds=3.0)
    y = plant.simulate(u)
    y_online = [plant.reset()] + [plant.step(x) for x in u[:-1]]
    np.testing.assert_array_equal(y, np.array(y_online))


@pytest.mark.parametrize("name", NAMES)
def test_finite_and_bounded_on_random_inputs(name):
    rng = np.random.default_rng(123)
    plant = make_plant(name)
    lo, hi = plant.output_range
    span = hi - lo
    for _ in range(25):
        u = random_input(plant, rng)
        y = plant.simulate(u)
        assert np.all(np.isfinite(y))
        # steady-state range plus the overshoot of the lag (ζ ≥ 0.15: < 65 %)
        assert y.min() >= min(lo, 0.0) - 0.65 * span and y.max() <= hi + 0.65 * span
        # and outside the suggested range, wild inputs stay finite too
        wild = rng.uniform(-10, 10, 500) * (plant.u_max - plant.u_min)
        assert np.all(np.isfinite(plant.simulate(wild)))


def test_non_finite_input_rejected():
    plant = PrandtlIshlinskii()
    with pytest.raises(InputError):
        plant.simulate([0.0, math.nan])
    plant.reset()
    with pytest.raises(InputError):
        plant.step(math.inf)


# ------------------------------------------------------------------------- hysteresis
@pytest.mark.parametrize("name", NAMES)
def test_hysteresis_loop_under_slow_sine(name):
    plant = make_plant(name)
    lo, hi = plant.input_range
    f = 0.02  # slow: the lag's phase adds < 5 % to the loop
    u = sine(fs=plant.fs, duration=2 / f, frequency=f, amplitude=(hi - lo) / 2,
             offset=(hi + lo) / 2, phase=-np.pi / 2)
    y = plant.simulate(u)
    per = round(plant.fs / f)
    last = slice(u.size - per - 1, u.size)
    area = loop_area(u[last], y[last])
    static = plant.static_output(u)
    area_static = loop_area(u[last], static[last])
    y_lo, y_hi = plant.output_range
    # a visible loop: ≥ 5 % of the input-output box, and the rate-independent one dominates
    assert area_static > 0.05 * (hi - lo) * (y_hi - y_lo)
    assert area == pytest.approx(area_static, rel=0.1)


@pytest.mark.parametrize("name", NAMES)
def test_hysteresis_visible_at_paper_excitation(name):
    """6 Hz filtered noise: a linear ARX(4, 4) leaves ≥ 5 % of the output unexplained."""
    plant = make_plant(name)
    u = random_input(plant, np.random.default_rng(5), seconds=20.0)
    y = plant.simulate(u)
    na = 4
    rows = [y[na - j - 1:-j - 1] for j in range(na)] + [u[na - j - 1:-j - 1] for j in range(na)]
    X = np.column_stack([*rows, np.ones(y.size - na)])
    theta, *_ = np.linalg.lstsq(X, y[na:], rcond=None)
    # free-run of the ARX
    yf = np.zeros_like(y)
    yf[:na] = y[:na]
    for k in range(na, y.size):
        yf[k] = (theta[:na] @ yf[k - na:k][::-1] + theta[na:2 * na] @ u[k - na:k][::-1]
                 + theta[-1])
    assert np.std(y - yf) > 0.05 * np.std(y)


# ------------------------------------------------------------------------ equilibrium
@pytest.mark.parametrize("name", NAMES)
def test_constant_input_gives_constant_output(name):
    rng = np.random.default_rng(7)
    plant = make_plant(name)
    n_hold = round(4.0 * plant.fs)
    for _ in range(10):
        u = random_input(plant, rng, seconds=1.0)
        level = rng.uniform(plant.u_min, plant.u_max)
        y = plant.simulate(np.concatenate([u, np.full(n_hold, level)]))
        tail = y[-round(plant.fs):]
        assert np.ptp(tail) < 1e-9


@pytest.mark.parametrize("name", NAMES)
def test_output_range_is_reached(name):
    plant = make_plant(name)
    n = round(2.0 * plant.fs)
    u = np.concatenate([np.full(n, plant.u_max), np.full(n, plant.u_min),
                        np.full(n, plant.u_max)])
    y = plant.simulate(u)
    lo, hi = plant.output_range
    assert lo < hi
    assert y[2 * n] == pytest.approx(lo, abs=1e-9 * (hi - lo))
    assert y[-1] == pytest.approx(hi, abs=1e-9 * (hi - lo))


# ------------------------------------------------------------------- exact integration
def test_pi_plant_is_static_operator_through_exact_zoh_lag():
    plant = PrandtlIshlinskii()
    u = random_input(plant, np.random.default_rng(3), seconds=2.0)
    wn, z = plant.omega_n, plant.zeta
    a = np.array([[0.0, 1.0], [-wn**2, -2 * z * wn]])
    sysd = cont2discrete((a, np.array([[0.0], [wn**2 * plant.gain]]), np.array([[1.0, 0.0]]),
                          np.zeros((1, 1))), 1 / plant.fs, method="zoh")
    _, yref, _ = dlsim(sysd, plant.hysteresis_output(u))
    np.testing.assert_allclose(plant.simulate(u), yref[:, 0], atol=1e-12)


def test_play_operator_definition():
    u = np.array([0.0, 1.0, 2.0, 1.5, 0.0, -1.0, -0.5])
    np.testing.assert_array_equal(play_operator(u, 0.5),
                                  [0.0, 0.5, 1.5, 1.5, 0.5, -0.5, -0.5])
    np.testing.assert_array_equal(play_operator(u, 0.0), u)


@pytest.mark.parametrize("h0, du", [(0.0, 30.0), (1.0, -80.0), (-1.2, 60.0), (0.5, 0.3),
                                    (-0.3, -5.0), (1.7, 100.0)])
@pytest.mark.parametrize("gamma", [0.005, -0.015, 0.02])
def test_bouc_wen_jump_matches_ode(h0, du, gamma):
    ad, beta = 0.3 * 0.15, 0.02
    s = np.sign(du)

    def rhs(_, h):
        return [s * ad - beta * h[0] - gamma * s * abs(h[0])]

    ref = solve_ivp(rhs, (0, abs(du)), [h0], rtol=1e-12, atol=1e-14).y[0, -1]
    assert bouc_wen_jump(h0, du, ad, beta, gamma) == pytest.approx(ref, abs=1e-10)


def test_bouc_wen_stays_within_bound():
    plant = BoucWenActuator()
    rng = np.random.default_rng(0)
    h = plant.hysteresis_output(rng.uniform(-500, 500, 5000))
    assert np.max(np.abs(h)) <= plant.h_bound * (1 + 1e-12)


# ----------------------------------------------------------------------------- drift
def test_drift_scales_compiled_match_vectorised():
    d = Drift(ramp_start_s=1.0, ramp_duration_s=2.0, width_scale_end=1.2,
              gain_scale_end=0.8, step_time_s=4.0, step_width_scale=0.5, step_gain_scale=2.0)
    fs = 10.0
    p = d.to_params(fs)
    k = np.arange(60)
    w, g = d.scales(k / fs)
    got = np.array([drift_scales(p, 0, float(i)) for i in k])
    np.testing.assert_allclose(got[:, 0], w, rtol=1e-15)
    np.testing.assert_allclose(got[:, 1], g, rtol=1e-15)
    assert w[5] == 1.0 and w[30] == pytest.approx(1.2) and w[40] == pytest.approx(0.6)
    assert g[20] == pytest.approx(0.9) and g[45] == pytest.approx(1.6)
    assert Drift().is_constant and not d.is_constant


@pytest.mark.parametrize("name", NAMES)
def test_unit_drift_is_no_drift(name):
    u = random_input(make_plant(name), np.random.default_rng(2))
    y0 = make_plant(name).simulate(u)
    y1 = make_plant(name, drift=Drift(ramp_duration_s=1.0, step_time_s=1.0)).simulate(u)
    np.testing.assert_array_equal(y0, y1)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("width, gain", [(1.2, 0.8), (0.8, 1.2)])
def test_ramp_drift_ends_at_scaled_plant(name, width, gain):
    """After a ±20 % ramp the plant behaves as the one built with the scaled parameters."""
    plant = make_plant(name)
    lo, hi = plant.input_range
    f = 1.0
    # beyond the range by 25 %: every play, widened by 20 %, is wiped out each period
    u = sine(fs=plant.fs, duration=8.0, frequency=f, amplitude=1.25 * (hi - lo) / 2,
             offset=(hi + lo) / 2)
    drift = Drift(ramp_start_s=1.0, ramp_duration_s=2.0, width_scale_end=width,
                  gain_scale_end=gain)
    y = make_plant(name, drift=drift).simulate(u)
    y_ref = scaled_plant(name, width, gain).simulate(u)
    y_nom = plant.simulate(u)
    last = slice(-round(plant.fs / f), None)
    span = np.ptp(y_ref)
    assert np.max(np.abs(y[last] - y_ref[last])) < 1e-6 * span
    assert np.max(np.abs(y[last] - y_nom[last])) > 0.05 * span
    # before the ramp it is the nominal plant
    first = slice(0, round(plant.fs))
    np.testing.assert_array_equal(y[first], y_nom[first])


@pytest.mark.parametrize("name", NAMES)
def test_step_drift(name):
    plant = make_plant(name)
    u = random_input(plant, np.random.default_rng(4), seconds=4.0)
    k_step = round(2.0 * plant.fs)
    y_nom = plant.simulate(u)
    y = make_plant(name, drift=Drift(step_time_s=2.0, step_gain_scale=1.2)).simulate(u)
    # the gain factor acts on the lag input from sample k_step: y[k_step] is still nominal
    np.testing.assert_array_equal(y[:k_step + 1], y_nom[:k_step + 1])
    # from then on the drive is 20 % larger
    assert np.max(np.abs(y[k_step + 1:] - y_nom[k_step + 1:])) > 0.01 * np.ptp(y_nom)


def test_gain_drift_scales_steady_state_exactly():
    plant = Backlash()
    u = np.concatenate([np.full(1600, 3.0), np.full(3200, 3.0)])
    y = Backlash(drift=Drift(step_time_s=2.0, step_gain_scale=1.2)).simulate(u)
    assert y[1599] == pytest.approx(plant.static_output([3.0])[0], rel=1e-9)
    assert y[-1] == pytest.approx(1.2 * plant.static_output([3.0])[0], rel=1e-12)


# ------------------------------------------------------------------------ validation
@pytest.mark.parametrize("name, kwargs, arg", [
    ("prandtl-ishlinskii", {"thresholds": [0.0, 1.0, 0.5]}, "thresholds"),
    ("prandtl-ishlinskii", {"thresholds": [-1.0, 1.0]}, "thresholds"),
    ("prandtl-ishlinskii", {"weights": [1.0, -0.1] + [0.1] * 8}, "weights"),
    ("prandtl-ishlinskii", {"weights": [1.0, 0.5]}, "weights"),
    ("prandtl-ishlinskii", {"weights": [0.0] * 10}, "weights"),
    ("prandtl-ishlinskii", {"n_operators": 0}, "n_operators"),
    ("prandtl-ishlinskii", {"zeta": 0.0}, "zeta"),
    ("prandtl-ishlinskii", {"omega_n": 1e5}, "omega_n"),
    ("prandtl-ishlinskii", {"gain": -1.0}, "gain"),
    ("prandtl-ishlinskii", {"thresholds": [0.0, math.nan]}, "thresholds"),
    ("bouc-wen-actuator", {"gamma": 0.03}, "gamma"),
    ("bouc-wen-actuator", {"gamma": -0.02}, "gamma"),
    ("bouc-wen-actuator", {"beta": 0.0}, "beta"),
    ("bouc-wen-actuator", {"alpha": -1.0}, "alpha"),
    ("bouc-wen-actuator", {"d": math.inf}, "d"),
    ("bouc-wen-actuator", {"omega_n": 2 * np.pi * 600}, "omega_n"),
    ("backlash", {"half_width": -0.1}, "half_width"),
    ("backlash", {"half_width": 5.0}, "half_width"),
    ("backlash", {"tau": 0.0}, "tau"),
    ("backlash", {"u_min": 1.0, "u_max": 1.0}, "u_max"),
    ("backlash", {"fs": -1.0}, "fs"),
    ("backlash", {"drift": "ramp"}, "drift"),
])
def test_bad_parameters_raise(name, kwargs, arg):
    with pytest.raises(InputError) as exc:
        make_plant(name, **kwargs)
    assert exc.value.argument == arg


@pytest.mark.parametrize("kwargs, arg", [
    ({"ramp_duration_s": 0.0}, "ramp_duration_s"),
    ({"ramp_start_s": -1.0}, "ramp_start_s"),
    ({"width_scale_end": 0.0}, "width_scale_end"),
    ({"gain_scale_end": math.nan}, "gain_scale_end"),
    ({"step_time_s": math.nan}, "step_time_s"),
    ({"step_time_s": -2.0}, "step_time_s"),
    ({"step_gain_scale": -1.0}, "step_gain_scale"),
])
def test_bad_drift_raises(kwargs, arg):
    with pytest.raises(InputError) as exc:
        Drift(**kwargs)
    assert exc.value.argument == arg


# ------------------------------------------------------------- with the rest of the library
@pytest.mark.parametrize("name, kp, ki", [("prandtl-ishlinskii", 0.5, 10.0),
                                          ("bouc-wen-actuator", 1.0, 300.0),
                                          ("backlash", 0.5, 10.0)])
def test_compiled_closed_loop_and_daq(name, kp, ki):
    from hystnarx.closedloop import closed_loop
    from hystnarx.control.pid import PID
    from hystnarx.plants import DAQ

    plant = make_plant(name, drift=Drift(ramp_duration_s=3.0, gain_scale_end=0.8))
    lo, hi = plant.output_range
    r = np.full(round(6 * plant.fs), lo + 0.6 * (hi - lo))
    r[:round(plant.fs)] = lo + 0.3 * (hi - lo)
    pid = PID(kp, ki, dt=1 / plant.fs, u_min=plant.u_min, u_max=plant.u_max)
    res = closed_loop(plant, r, pid=pid, u_min=plant.u_min, u_max=plant.u_max)
    assert res.u.min() >= plant.u_min and res.u.max() <= plant.u_max
    assert abs(res.y[-1] - r[-1]) < 1e-6 * (hi - lo)  # integral action despite the drift
    daq = DAQ(plant, input_range=plant.input_range, output_range=(lo - hi, 2 * hi - lo),
              seed=0)
    y = daq.simulate(r)
    assert np.all(np.isfinite(y)) and y.shape == r.shape
