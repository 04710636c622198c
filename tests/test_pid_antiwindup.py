"""Anti-windup of the PID holds for every gain set (issue: control layer on any plant).

Regression tests for the reported failures and seeded property tests over 2 000 random gain
sets run through the compiled step kernel (the one closed loops use).
"""

import math

import numpy as np
import pytest
from numba import njit

from hystnarx.control.pid import PID
from hystnarx.errors import InputError


def constant_error_run(pid, e, n):
    pid.reset()
    return np.array([pid.step(e, 0.0) for _ in range(n)])


@pytest.mark.parametrize("mode", ["back-calculation", "clamping"])
def test_regression_back_calculation_ki_much_larger_than_kp(mode):
    """PID(0.006, 0.55, 0, dt=1, ±1) with error 5 alternated 1, −1, … then gave NaN."""
    pid = PID(0.006, 0.55, 0.0, dt=1.0, u_min=-1.0, u_max=1.0, anti_windup=mode)
    u = constant_error_run(pid, 5.0, 400)
    assert np.all(np.isfinite(u))
    assert np.all(u == 1.0)  # saturated from the first sample (0.03 + 2.75 > 1) and stays
    assert np.isfinite(pid.state[0]) and abs(pid.state[0]) < 10.0


@pytest.mark.parametrize("mode", ["back-calculation", "clamping"])
def test_regression_unipolar_limits_saturated_output_stays(mode):
    """PID(0.008278, 0.1667, dt=1, [0, 10]) with error 9: …, 9.08, 10.0, 0.47, 1.97, …"""
    pid = PID(0.008278, 0.1667, dt=1.0, u_min=0.0, u_max=10.0, anti_windup=mode)
    u = constant_error_run(pid, 9.0, 300)
    k = int(np.argmax(u == 10.0))
    assert u[k] == 10.0 and k <= 7
    assert np.all(u[k:] == 10.0)
    assert np.all(np.diff(u[: k + 1]) > 0)  # rises monotonically to the limit
    # Ki/Kp = 500: previously jumped 0/10/0
    pid2 = PID(0.01, 5.0, dt=1.0, u_min=0.0, u_max=10.0, anti_windup=mode)
    u2 = constant_error_run(pid2, 9.0, 100)
    assert np.all(u2 == 10.0)


def test_regression_clamping_integrates_towards_the_limit():
    """Clamping dropped the increment when Ki·e exceeded the room left: u stayed at Kp·e."""
    pid = PID(0.1, 1.0, dt=1.0, u_min=-1.0, u_max=1.0, anti_windup="clamping")
    u = constant_error_run(pid, 5.0, 10)
    assert u[0] == 1.0 and np.all(u == 1.0)
    # a smaller increment: integrates until the limit, then holds exactly there
    pid = PID(0.1, 0.35, dt=1.0, u_min=-1.0, u_max=1.0, anti_windup="clamping")
    u = constant_error_run(pid, 1.0, 10)
    assert u[:3] == pytest.approx([0.45, 0.8, 1.0])
    assert np.all(u[2:] == 1.0)
    # and the integrator leaves the limit as soon as the error reverses
    assert pid.step(0.0, 1.0) < 1.0


def test_back_calculation_tracking_gain_bounded():
    pid = PID(0.006, 0.55, dt=1.0)
    assert pid.kt * pid.dt <= 1.0
    # the Åström–Hägglund rule below the bound: T_t = sqrt(Ti Td) for a PID
    p = PID(2.0, 0.1, 4.0, dt=0.1)
    assert p.kt == pytest.approx(1.0 / math.sqrt((2.0 / 0.1) * (4.0 / 2.0)))
    with pytest.raises(InputError, match="kt"):
        PID(1.0, 1.0, dt=0.5, kt=5.0)  # kt·dt = 2.5 > 1 is unstable tracking


def test_nonfinite_inputs_name_the_argument():
    pid = PID(1.0, 1.0, dt=1.0, u_min=-1, u_max=1)
    with pytest.raises(InputError, match=r"^r:"):
        pid.step(math.inf, 0.0)
    with pytest.raises(InputError, match=r"^y:"):
        pid.step(0.0, math.nan)


# ------------------------------------------------------------------ property tests
@njit(cache=True)
def _run_many(step, params, errors, n_steps, out_u, out_i):  # pragma: no cover - compiled
    """Drive every gain set (row of ``params``) with its error sequence (row of errors)."""
    for j in range(params.shape[0]):
        state = np.zeros(4)
        for k in range(n_steps):
            out_u[j, k] = step(params[j], state, errors[j, k], 0.0)
            out_i[j, k] = state[0]


def _random_pids(rng, n, mode):
    pids = []
    for _ in range(n):
        kp = 10 ** rng.uniform(-4, 1)
        ki = 10 ** rng.uniform(-4, math.log10(2.0))
        kd = rng.uniform(0, 10) if rng.random() < 0.5 else 0.0
        tf = rng.uniform(0, 5) if kd else 0.0
        lo = rng.uniform(-10, 5)
        hi = lo + 10 ** rng.uniform(-2, 1.3)
        pids.append(PID(kp, ki, kd, dt=1.0, tf=tf, u_min=lo, u_max=hi, anti_windup=mode))
    return pids


@pytest.mark.parametrize("mode", ["back-calculation", "clamping"])
def test_property_random_gains_random_errors_finite_and_within_limits(mode):
    rng = np.random.default_rng(1201 if mode == "clamping" else 1202)
    n_sets, n_steps = 1000, 400  # 1 000 per mode: 2 000 gain sets in all
    pids = _random_pids(rng, n_sets, mode)
    params = np.array([p.compiled().params for p in pids])
    scale = 10 ** rng.uniform(-2, 3, size=(n_sets, 1))
    # random errors: white, piecewise constant and occasional huge spikes
    e = scale * rng.standard_normal((n_sets, n_steps))
    e[:, 100:250] = np.repeat(scale * rng.standard_normal((n_sets, 15)), 10, axis=1)
    e[rng.random(e.shape) < 0.01] *= 1e6
    u = np.empty_like(e)
    integ = np.empty_like(e)
    _run_many(pids[0].compiled().step, params, e, n_steps, u, integ)
    lo, hi = params[:, 5:6], params[:, 6:7]
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(integ))
    assert np.all(u >= lo) and np.all(u <= hi)
    # integrator bounded: by the limits plus what the P, D paths and one increment cover
    kp, ki, kd, tf = (params[:, i : i + 1] for i in range(4))
    emax = np.max(np.abs(e), axis=1, keepdims=True)
    kt_h = params[:, 8:9]
    bound = (np.maximum(np.abs(lo), np.abs(hi)) + kp * emax + 2 * kd / (tf + 1.0) * emax
             + ki * emax * (1.0 + 1.0 / np.maximum(kt_h, 1e-300)))
    if mode == "clamping":
        bound = np.maximum(np.abs(lo), np.abs(hi)) + kp * emax + 2 * kd / (tf + 1.0) * emax \
            + ki * emax
    assert np.all(np.max(np.abs(integ), axis=1, keepdims=True) <= 1.000001 * bound)


@pytest.mark.parametrize("mode", ["back-calculation", "clamping"])
def test_property_constant_saturating_error_reaches_the_limit_and_stays(mode):
    rng = np.random.default_rng(77 if mode == "clamping" else 78)
    n_sets, n_steps = 1000, 600
    pids = _random_pids(rng, n_sets, mode)
    params = np.array([p.compiled().params for p in pids])
    kp, ki = params[:, 0], params[:, 1]
    lo, hi = params[:, 5], params[:, 6]
    sign = np.where(rng.random(n_sets) < 0.5, -1.0, 1.0)
    target = np.where(sign > 0, hi, lo)
    # an error large enough for the integrator to drive the output to the limit in ≤ 500
    # samples (from u = 0), random above that
    need = np.abs(target) / (kp + 500 * ki)
    mag = need * (1.0 + 10 ** rng.uniform(-1, 2, n_sets)) + 1e-3
    e = np.repeat((sign * mag)[:, None], n_steps, axis=1)
    u = np.empty_like(e)
    integ = np.empty_like(e)
    _run_many(pids[0].compiled().step, params, e, n_steps, u, integ)
    at = u == target[:, None]
    assert np.all(at[:, -1]), "every output ends at the limit"
    first = np.argmax(at, axis=1)
    for j in range(n_sets):
        assert np.all(at[j, first[j]:]), f"set {j}: left the limit (alternation)"
        # before reaching it, the output moves monotonically towards it
        d = np.diff(u[j, : first[j] + 1]) * sign[j]
        assert np.all(d >= 0), f"set {j}: not monotone before the limit"


@njit(cache=True)
def _run_ry(step, params, state, r, y):  # pragma: no cover - compiled
    out = np.empty(r.size)
    for k in range(r.size):
        out[k] = step(params, state, r[k], y[k])
    return out


@pytest.mark.parametrize("mode", ["back-calculation", "clamping", "none"])
def test_online_and_compiled_agree_bit_for_bit_under_saturation(mode):
    rng = np.random.default_rng(5)
    pid = PID(0.006, 0.55, 0.3, dt=1.0, tf=0.5, u_min=-1, u_max=1, anti_windup=mode,
              b=0.8, c=0.2)
    pid.reset()
    comp = pid.compiled()
    r = 5 * rng.standard_normal(300)
    y = rng.standard_normal(300)
    online = np.array([pid.step(a, b) for a, b in zip(r, y)])
    assert np.array_equal(online, _run_ry(comp.step, comp.params, comp.state, r, y))
    assert np.array_equal(pid.state, comp.state)
    assert np.all(np.abs(online) <= 1.0)


def test_overflow_raises_divergence_error_not_nan():
    from hystnarx.errors import DivergenceError

    pid = PID(10.0, 1.0, dt=1.0, u_min=-1.0, u_max=1.0)
    pid.reset()
    assert pid.step(1.0, 0.0) == 1.0
    with pytest.raises(DivergenceError, match="PID") as info:
        pid.step(1e308, -1e308)  # 10·(2e308) overflows
    assert info.value.sample == 1
