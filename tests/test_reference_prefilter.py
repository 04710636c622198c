"""The designed loop's reference prefilter: rate and acceleration limits (design.simulate)."""

from __future__ import annotations

import numpy as np
import pytest

from hystnarx.design.simulate import rate_limited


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
