"""Closed-loop reliability (issue: NaN leaving the loop; errors that name the stage).

A NaN or inf in the loop — PID, inverse compensator or plant — raises ``DivergenceError``
naming the stage and the sample, in the compiled batch loop and in the online controller;
nothing returned is ever NaN and the actuator limits always hold.
"""

from __future__ import annotations

import numpy as np
import pytest

from hystnarx.closedloop import LoopController, closed_loop
from hystnarx.control.pid import PID
from hystnarx.errors import DivergenceError, InputError
from hystnarx.inverse import InverseCompensator
from hystnarx.narx.model import paper_model
from hystnarx.plants import Backlash
from hystnarx.plants.circuit import HystereticCircuit

STAGES = {"PID", "inverse compensator", "plant"}


@pytest.fixture(scope="module")
def compensator():
    return InverseCompensator(paper_model())


def test_huge_kp_with_compensator_names_the_pid(compensator):
    # issue: v = NaN on every sample, u frozen, no error
    r = np.full(400, 2.0)
    with pytest.raises(DivergenceError) as exc:
        closed_loop(HystereticCircuit(), r, pid=PID(1e308, 0.6, dt=1, tf=1),
                    compensator=compensator, u_min=-10, u_max=10)
    assert exc.value.stage == "PID"
    assert exc.value.sample == 0
    assert "PID" in str(exc.value) and "sample 0" in str(exc.value)


def test_online_clamp_never_lets_nan_through():
    # issue: LoopController(...).step(1e300, -1e300) returned NaN
    ctl = LoopController(PID(1e300, 0, dt=1), u_min=-10, u_max=10)
    with pytest.raises(DivergenceError) as exc:
        ctl.step(1e300, -1e300)
    assert exc.value.stage == "PID" and exc.value.sample == 0


def test_online_sample_index_counts_steps():
    # the integrator grows by 1e306 per step: it overflows after about 180 steps
    ctl = LoopController(PID(1.0, 1e6, dt=1), u_min=-10, u_max=10)
    out = [ctl.step(1e300, 0.0) for _ in range(2)]
    assert out == [10.0, 10.0]
    with pytest.raises(DivergenceError) as exc:
        for _ in range(1000):
            ctl.step(1e300, 0.0)
    assert exc.value.stage == "PID" and 100 < exc.value.sample < 300


def test_nan_reference_is_an_input_error(compensator):
    r = np.full(100, 1.0)
    r[7] = np.nan
    with pytest.raises(InputError) as exc:
        closed_loop(Backlash(), r, pid=PID(0.5, 0.2, dt=1), compensator=compensator)
    assert exc.value.argument == "reference" and "sample 7" in str(exc.value)
    with pytest.raises(InputError):
        LoopController(PID(0.5, 0.2, dt=1)).step(float("nan"), 0.0)


def test_huge_reference_is_bounded_or_names_the_stage(compensator):
    for pid in (PID(0.5, 0.2, dt=1), PID(3.0, 0.0, dt=1)):
        try:
            res = closed_loop(Backlash(), np.full(300, 1e308), pid=pid,
                              compensator=compensator, u_min=-5, u_max=5)
        except DivergenceError as exc:
            assert exc.stage in STAGES
        else:
            assert np.all(np.isfinite(res.u)) and np.all(np.abs(res.u) <= 5)


def test_plant_leaving_range_names_the_plant():
    # unstable loop without limits: y grows until |y| > limit
    with pytest.raises(DivergenceError) as exc:
        closed_loop(Backlash(half_width=0.0), np.r_[0.0, np.ones(3000)],
                    pid=PID(500.0, 0.0, dt=1), limit=1e6)
    assert exc.value.stage == "plant" and exc.value.sample > 0


def _log_uniform(rng, lo=-300, hi=308):
    return float(10.0 ** rng.uniform(lo, hi))


def _extreme_reference(rng, n):
    kind = rng.integers(5)
    amp = _log_uniform(rng)
    if kind == 0:
        return np.full(n, amp * rng.choice([-1, 1]))
    if kind == 1:
        return amp * np.sin(np.arange(n) / rng.uniform(2, 50))
    if kind == 2:
        r = np.full(n, amp)
        r[rng.integers(n)] = np.nan
        return r
    if kind == 3:
        return np.where(np.arange(n) < n // 2, 0.0, amp)
    return rng.standard_normal(n) * amp


def _random_pid(rng):
    gains = [_log_uniform(rng) if rng.random() < 0.8 else 0.0 for _ in range(3)]
    aw = ("back-calculation", "clamping", "none")[rng.integers(3)]
    dt = float(rng.choice([1.0, 1.0 / 800]))
    return PID(*gains, dt=dt, tf=float(rng.choice([0.0, dt])), anti_windup=aw)


def _random_limits(rng):
    if rng.random() < 0.15:
        return -np.inf, np.inf
    return -_log_uniform(rng, -3, 308), _log_uniform(rng, -3, 308)


def test_property_closed_loop_extreme_gains_and_references(compensator):
    """300 seeded loops: finite outputs within limits, or an error naming the stage."""
    rng = np.random.default_rng(20261215)
    plants = [Backlash(), HystereticCircuit()]
    outcomes = {"ok": 0, "diverged": 0, "input": 0}
    for case in range(300):
        n = 60
        r = _extreme_reference(rng, n)
        pid = _random_pid(rng)
        u_min, u_max = _random_limits(rng)
        comp = compensator if rng.random() < 0.5 else None
        plant = plants[case % 2]
        try:
            res = closed_loop(plant, r, pid=pid, compensator=comp, u_min=u_min, u_max=u_max)
        except DivergenceError as exc:
            assert exc.stage in STAGES, exc
            assert 0 <= exc.sample <= n, exc
            assert exc.stage in str(exc) and str(exc.sample) in str(exc)
            outcomes["diverged"] += 1
            continue
        except InputError as exc:
            assert exc.argument == "reference" and np.isnan(r).any(), exc
            outcomes["input"] += 1
            continue
        for sig in (res.y, res.u, res.v, res.y_measured):
            assert np.all(np.isfinite(sig)), case
        assert np.all(res.u >= u_min) and np.all(res.u <= u_max), case
        outcomes["ok"] += 1
    assert min(outcomes.values()) > 10, outcomes  # every branch exercised


def test_property_online_controller_extreme_inputs(compensator):
    """300 seeded controllers × 20 steps: finite input within limits, or a named error."""
    rng = np.random.default_rng(7)
    seen = set()
    for _case in range(300):
        u_min, u_max = _random_limits(rng)
        comp = compensator if rng.random() < 0.3 else None
        ctl = LoopController(_random_pid(rng), comp, u_min=u_min, u_max=u_max)
        try:
            for _ in range(20):
                r = _log_uniform(rng) * rng.choice([-1, 1])
                y = _log_uniform(rng) * rng.choice([-1, 1])
                u = ctl.step(r, y)
                assert np.isfinite(u) and u_min <= u <= u_max
            seen.add("ok")
        except DivergenceError as exc:
            assert exc.stage in {"PID", "inverse compensator"}, exc
            seen.add(exc.stage)
    assert "ok" in seen and "PID" in seen


def test_default_tracking_gain_with_extreme_gains():
    # found by the property test: T_i underflowing to 0 raised ZeroDivisionError
    pid = PID(2.9e-291, 8.5e172, 9.3e3, dt=1 / 800)
    assert pid.kt == 800.0


@pytest.mark.parametrize("call", ["identify", "free_run", "compensate", "identify_tf",
                                  "closed_loop"])
def test_complex_arrays_are_rejected(call, compensator):
    # issue: complex arrays were silently truncated to their real part
    from hystnarx.control import identify_tf
    from hystnarx.narx.identification import identify

    z = np.linspace(0, 1, 200) * (1 + 1j)
    real = np.linspace(0, 1, 200)
    with pytest.raises(InputError, match="complex"):
        if call == "identify":
            identify(z, real, clusters=["y", "x1"])
        elif call == "free_run":
            paper_model().free_run(z, [0.0])
        elif call == "compensate":
            compensator.compensate(z)
        elif call == "identify_tf":
            identify_tf(real, z, fs=800.0)
        else:
            closed_loop(Backlash(), z, pid=PID(0.5, 0.2, dt=1))


def test_on_divergence_result_returns_the_finite_part(compensator):
    r = np.r_[0.0, np.ones(400)]
    res = closed_loop(Backlash(half_width=0.0), r, pid=PID(500.0, dt=1), limit=1e6,
                      on_divergence="result")
    assert res.verdict == "diverged" and res.divergence.stage == "plant"
    assert res.y.size == res.divergence.sample > 0
    for sig in (res.y, res.u, res.v, res.reference, res.t):
        assert sig.size == res.y.size and np.all(np.isfinite(sig))
    res = closed_loop(HystereticCircuit(), np.full(50, 2.0), pid=PID(1e308, 0.6, dt=1, tf=1),
                      compensator=compensator, on_divergence="result")
    assert res.verdict == "diverged" and res.y.size == 0
    assert res.assess().reason.startswith("closed loop diverged in the PID")
