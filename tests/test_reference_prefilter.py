"""The designed loop's reference prefilter: rate and acceleration limits (design.simulate)."""

from __future__ import annotations

import numpy as np
import pytest

from hystnarx.design.simulate import rate_limited
from hystnarx.errors import InputError


def _steps(rng, n_levels=40, hold=3000):
    return np.repeat(rng.uniform(-2.0, 2.0, n_levels), hold), hold


@pytest.mark.parametrize("seed", range(20))
def test_limits_hold_and_steps_arrive_without_overshoot(seed):
    rng = np.random.default_rng(seed)
    r, hold = _steps(rng)
    rate, accel = rng.uniform(0.005, 0.05), rng.uniform(1e-5, 1e-3)
    z = rate_limited(r, rate, accel)
    assert np.all(np.isfinite(z))
    assert np.max(np.abs(np.diff(z))) <= rate * (1 + 1e-12)
    assert np.max(np.abs(np.diff(z, 2))) <= accel * (1 + 1e-9)
    checked = 0
    for i in range(1, r.size // hold):
        seg, a, b = z[i * hold:(i + 1) * hold], r[i * hold - 1], r[i * hold]
        if abs(z[i * hold - 1] - a) > 1e-12:
            continue  # the previous move was not finished
        checked += 1
        # monotone approach: at most a fraction of one acceleration step past the level
        assert np.max((seg - b) * np.sign(b - a)) <= accel
        assert seg[-1] == pytest.approx(b, abs=1e-12)  # arrived within the hold
    assert checked == r.size // hold - 1  # every move finished within its hold


def test_infinite_acceleration_is_the_rate_limiter_bit_for_bit():
    rng = np.random.default_rng(1)
    r = np.cumsum(rng.standard_normal(5000))
    expected = np.empty_like(r)
    expected[0] = r[0]
    for k in range(1, r.size):
        expected[k] = expected[k - 1] + np.clip(r[k] - expected[k - 1], -0.3, 0.3)
    np.testing.assert_array_equal(rate_limited(r, 0.3), expected)
    np.testing.assert_array_equal(rate_limited(r, 0.3, np.inf), expected)
    np.testing.assert_array_equal(rate_limited(r, np.inf), r)


@pytest.mark.parametrize("seed", range(10))
def test_a_reference_inside_both_limits_passes_whole_after_lock_on(seed):
    rng = np.random.default_rng(seed)
    amp, w = rng.uniform(0.5, 3.0), rng.uniform(0.002, 0.02)  # rad/sample
    t = np.arange(40000)
    r = amp * np.sin(w * t + rng.uniform(0, 2 * np.pi))
    z = rate_limited(r, 2.0 * amp * w, 2.0 * amp * w * w)
    lock = int(6 * np.pi / w)  # three periods
    np.testing.assert_allclose(z[lock:], r[lock:], atol=1e-9 * amp)
    # a rate limit that passes the sine's slope leaves a ramp's corners sharp: with the
    # acceleration limit the second difference of a step response stays bounded
    step = np.r_[np.zeros(100), np.ones(2000)]
    assert np.max(np.abs(np.diff(rate_limited(step, 0.01), 2))) == pytest.approx(0.01)
    assert np.max(np.abs(np.diff(rate_limited(step, 0.01, 1e-4), 2))) <= 1e-4 * (1 + 1e-9)


def test_limits_must_be_positive():
    from hystnarx.errors import InputError

    r = np.zeros(10)
    for kw in ({"max_step": 0.0}, {"max_step": -1.0}, {"max_step": float("nan")},
               {"max_step": 1.0, "max_accel": 0.0}, {"max_step": 1.0, "max_accel": -1e-3}):
        name = "max_accel" if "max_accel" in kw else "max_step"
        with pytest.raises(InputError, match=name):
            rate_limited(r, **kw)


@pytest.mark.parametrize("accel", [np.inf, 2e-4])
def test_the_prefilter_starts_at_the_plants_output_not_at_the_reference(accel):
    """Regression: a loop started at rest on a reference that begins elsewhere jumped to it
    in one sample (the prefilter began at ``r[0]``), saturating the input at the start."""
    from hystnarx.control import PID
    from hystnarx.design import run_loop
    from hystnarx.plants import make_plant

    plant = make_plant("backlash")
    y0 = float(plant.reset())
    lo, hi = plant.output_range
    level = y0 + 0.5 * (hi - lo)
    r = np.full(3000, level)
    rate = 0.002 * (hi - lo)
    start = rate_limited(np.r_[y0, r], rate, accel)[1:]
    assert rate_limited(r, rate, accel, start=y0) == pytest.approx(start, abs=0.0)
    tol = accel if np.isfinite(accel) else 0.0  # the S-curve may end a fraction of a step past
    assert np.all(np.diff(start) >= -tol) and 0.0 < start[0] - y0 <= rate
    assert start[-1] == pytest.approx(level)
    res = run_loop(plant, r, pid=PID(0.5, 5.0, dt=1.0 / plant.fs, u_min=-5.0, u_max=5.0),
                   compensator=None, structure="series", u_min=-5.0, u_max=5.0,
                   max_step=rate, max_accel=accel)
    np.testing.assert_array_equal(res.reference, r)  # judged against the reference given
    # the PID acts on the ramp's small lead, not on the whole distance at once (its
    # integral alone would have moved the input by 50·ki·dt·(level − y0) ≈ 1.4 in 50 samples)
    assert np.max(np.abs(res.u[:50] - res.u[0])) <= 0.8  # 0.57 from the ramp
    with pytest.raises(InputError, match="start"):
        rate_limited(r, rate, accel, start=np.nan)
