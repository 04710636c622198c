"""Tests of hystnarx.control.pid: discretisation, limits, anti-windup, compiled form."""

import math

import numpy as np
import pytest
from numba import njit

from hystnarx.control.pid import PID, PIDGains, controller_tf
from hystnarx.errors import InputError


def run(pid, r, y):
    return np.array([pid.step(ri, yi) for ri, yi in zip(r, y, strict=True)])


def test_proportional_integral_backward_euler():
    pid = PID(2.0, 0.5, 0.0, dt=0.1)
    pid.reset()
    u = run(pid, np.ones(5), np.zeros(5))
    # u_k = kp e + ki h Σ_{j≤k} e_j (current error included)
    assert u == pytest.approx(2.0 + 0.5 * 0.1 * np.arange(1, 6))


def test_derivative_filter_backward_difference():
    kd, tf, h = 3.0, 0.5, 0.1
    pid = PID(0.0, 0.0, kd, dt=h, tf=tf)
    pid.reset()
    y = np.r_[0.0, 0.1 * np.arange(1, 200)]  # ramp of slope 1 per sample → dy/dt = 1/h
    u = run(pid, np.zeros(200), y)
    # first sample: no kick (memory initialised from it); then D_k recursion
    assert u[0] == 0.0
    expected = np.zeros(200)
    for k in range(1, 200):
        expected[k] = (tf * expected[k - 1] + kd * (-(y[k] - y[k - 1]))) / (tf + h)
    assert u == pytest.approx(expected, rel=1e-13)
    assert u[-1] == pytest.approx(-kd * 1.0, rel=1e-6)  # −Kd·dy/dt in steady ramp


def test_setpoint_weights():
    pid = PID(2.0, 0.0, 1.0, dt=0.1, tf=0.05, b=0.0, c=0.0)
    pid.reset(r0=0.0, y0=0.0)
    assert pid.step(1.0, 0.0) == 0.0  # b = 0, c = 0: a reference step moves nothing at once
    pid2 = PID(2.0, 0.0, 1.0, dt=0.1, tf=0.05, b=1.0, c=1.0)
    pid2.reset(r0=0.0, y0=0.0)
    assert pid2.step(1.0, 0.0) == pytest.approx(2.0 + 1.0 / (0.05 + 0.1))


def test_bumpless_reset():
    pid = PID(3.27, 0.35, 7.69, dt=1.0, tf=1.0)
    assert pid.reset(u0=1.5, r0=2.0, y0=1.2) == 1.5
    assert pid.step(2.0, 1.2) == pytest.approx(1.5, abs=1e-14)
    # without r0/y0 the integrator starts at u0
    pid.reset(u0=0.7)
    assert pid.step(0.0, 0.0) == pytest.approx(0.7)
    with pytest.raises(InputError, match="y0"):
        pid.reset(r0=1.0)


def _saturated_run(mode):
    pid = PID(1.0, 1.0, 0.0, dt=0.1, u_max=1.0, u_min=-1.0, anti_windup=mode)
    pid.reset()
    r = np.r_[np.full(100, 5.0), np.full(100, -1.0)]
    u = run(pid, r, np.zeros(200))
    return u, pid.state[0]


def test_output_limits_and_anti_windup():
    u_none, _ = _saturated_run("none")
    u_bc, _ = _saturated_run("back-calculation")
    u_cl, _ = _saturated_run("clamping")
    for u in (u_none, u_bc, u_cl):
        assert u.max() <= 1.0 and u.min() >= -1.0
    # after the reference drops to −1, the wound-up integrator (Ki h Σe = 50) holds the
    # output saturated for hundreds of samples; anti-windup releases it at once or nearly so
    def first_below(u):
        idx = np.flatnonzero(u[100:] < 1.0)
        return int(idx[0]) if idx.size else 100

    assert first_below(u_none) == 100
    assert first_below(u_bc) < 5
    assert first_below(u_cl) < 5


def test_compiled_matches_step_bit_for_bit_and_runs_in_njit():
    rng = np.random.default_rng(0)
    r = rng.standard_normal(500)
    y = rng.standard_normal(500)
    pid = PID(1.3, 0.4, 0.8, dt=0.01, tf=0.02, u_min=-2, u_max=2, b=0.7, c=0.3)
    pid.reset(u0=0.1, r0=r[0], y0=y[0])
    comp = pid.compiled()
    u_online = run(pid, r, y)

    @njit
    def loop(step, params, state, r, y):
        out = np.empty(r.size)
        for k in range(r.size):
            out[k] = step(params, state, r[k], y[k])
        return out

    u_comp = loop(comp.step, comp.params, comp.state, r, y)
    assert np.array_equal(u_online, u_comp)
    assert np.array_equal(pid.state, comp.state)


def test_invalid_arguments():
    with pytest.raises(InputError, match="kd"):
        PID(-1.0, 0.0, 0.5, dt=0.1)
    with pytest.raises(InputError, match="ki"):
        PID(1.0, -0.1, 0.0, dt=0.1)
    with pytest.raises(InputError, match="dt"):
        PID(1.0, dt=0.0)
    with pytest.raises(InputError, match="u_max"):
        PID(1.0, dt=0.1, u_min=1.0, u_max=0.0)
    with pytest.raises(InputError, match="anti_windup"):
        PID(1.0, dt=0.1, anti_windup="magic")
    with pytest.raises(InputError, match="form"):
        PID(1.0, dt=0.1, form="series")
    with pytest.raises(InputError, match="y"):
        PID(1.0, dt=0.1).step(0.0, math.nan)


def test_filter_from_n_and_gains_round_trip():
    pid = PID(2.0, 1.0, 0.5, dt=0.01, n=10.0)
    assert pid.tf == pytest.approx(0.5 / (2.0 * 10.0))
    g = PIDGains(3.27, 0.35, 7.69, 1.0, "samples")
    gs = g.to_seconds(800.0)
    assert (gs.ki, gs.kd, gs.tf) == pytest.approx((0.35 * 800, 7.69 / 800, 1.0 / 800))
    p = PID.from_gains(gs, dt=1 / 800)
    assert p.kd == gs.kd
    with pytest.raises(InputError, match="ki"):
        PIDGains(-1.0, 0.5)


def test_controller_tf():
    C = controller_tf(2.0, 1.0, 0.5, 0.05)
    s = 1j * 3.0
    assert C(s) == pytest.approx(2.0 + 1.0 / s + 0.5 * s / (0.05 * s + 1))
    with pytest.raises(InputError, match="tf"):
        controller_tf(1.0, 1.0, 1.0, 0.0)


def test_gains_file_round_trip_and_validation(tmp_path):
    import json

    from hystnarx.errors import ModelFileError

    g = PIDGains(1.5, 0.25, 2.0, 0.5, "samples")
    f = tmp_path / "g.json"
    g.save(f, extra={"rule": "simc"})
    assert PIDGains.load(f) == g
    assert json.loads(f.read_text())["rule"] == "simc"
    data = json.loads(f.read_text())
    for broken, match in [
        ({**data, "schema_version": 99}, "schema version 99"),
        ({**data, "format": "other"}, "not a gains file"),
        ({**data, "gains": {"kp": 1.0}}, "at least kp, ki and time_unit"),
        ({**data, "gains": {**data["gains"], "kp": -1.0}}, "kp"),
        ({**data, "gains": {**data["gains"], "gain": 1.0}}, "unknown gain field"),
    ]:
        f.write_text(json.dumps(broken))
        with pytest.raises(ModelFileError, match=match):
            PIDGains.load(f)


def test_error_dead_band_stops_the_integrator_only_inside_the_band():
    rng = np.random.default_rng(11)
    for _ in range(50):
        band = rng.uniform(1e-4, 0.1)
        kp, ki = rng.uniform(0.0, 2.0), rng.uniform(0.1, 50.0)
        plain = PID(kp, ki, dt=1e-3)
        banded = PID(kp, ki, dt=1e-3, error_dead_band=band)
        r = rng.uniform(-1.0, 1.0, 200)
        # errors inside the band: the banded integrator holds, the output is kp·e
        inside = r - rng.uniform(-0.99, 0.99, 200) * band
        u_in = np.array([banded.step(a, b) for a, b in zip(r, inside, strict=True)])
        np.testing.assert_allclose(u_in, kp * (r - inside), atol=1e-12)
        assert banded.state[0] == 0.0
        # errors outside the band integrate as without it
        banded.reset()
        outside = r - np.sign(rng.uniform(-1, 1, 200)) * band * rng.uniform(1.01, 5.0, 200)
        u_a = [plain.step(a, b) for a, b in zip(r, outside, strict=True)]
        u_b = [banded.step(a, b) for a, b in zip(r, outside, strict=True)]
        np.testing.assert_allclose(u_b, u_a, rtol=1e-12, atol=1e-12)


def test_error_dead_band_bad_value():
    with pytest.raises(InputError, match="error_dead_band"):
        PID(1.0, 1.0, dt=1.0, error_dead_band=-1e-3)
    assert "error_dead_band=0.01" in repr(PID(1.0, 1.0, dt=1.0, error_dead_band=0.01))
