"""Drift scenarios: fixed vs adaptive vs freshly identified inverse on drifting zoo plants."""

import numpy as np
import pytest

from hystnarx.adaptive_scenarios import (
    SCENARIO_PLANTS,
    DriftScenarioResult,
    default_drift,
    run_drift_scenario,
)
from hystnarx.errors import InputError
from hystnarx.inverse.adaptive import AdaptiveFlag
from hystnarx.plants import Drift, make_plant


def _hold_windows(reference, after=0):
    """(start, stop) sample ranges from ``after`` on where the reference is constant ≥ 1 s
    (at 100 Hz)."""
    flat = np.r_[False, np.diff(reference) == 0.0]
    edges = np.flatnonzero(np.diff(np.r_[0, flat.astype(int), 0]))
    return [(a, b) for a, b in zip(edges[::2], edges[1::2]) if b - a >= 100 and a >= after]


def _check_safe(res: DriftScenarioResult):
    plant = make_plant(res.plant)
    for key, loop in res.loops.items():
        assert np.all(np.isfinite(loop.y)), key
        assert np.all(np.isfinite(loop.u)), key
        assert plant.u_min <= loop.u.min() and loop.u.max() <= plant.u_max, key
    assert np.all(np.isfinite(res.parameters))
    flags = res.loops["adaptive"].flags
    assert not np.any(flags & (AdaptiveFlag.FROZEN | AdaptiveFlag.RESET))


def _gain_change_over_holds(res: DriftScenarioResult, after: int) -> float:
    """Largest relative change of the law's input gain across a constant-reference hold
    (from sample ``after`` on, when the plant no longer drifts)."""
    loop = res.loops["adaptive"]
    g = loop.terms.index(next(t for t in loop.terms if t.startswith("x1[")))
    every = round((loop.t_parameters[1] - loop.t_parameters[0]) * 100.0)
    worst = 0.0
    for a, b in _hold_windows(res.reference, after):
        ra, rb = a // every, min((b - 1) // every, len(loop.parameters) - 1)
        th = loop.parameters[:, g]
        worst = max(worst, abs(th[rb] - th[ra]) / abs(th[ra]))
    return worst


def test_short_drift_backlash_is_safe_and_adapts():
    """A short version (40 s, 10 s ramp)."""
    drift = Drift(ramp_start_s=2.0, ramp_duration_s=10.0, width_scale_end=1.2,
                  gain_scale_end=0.8, step_time_s=15.0, step_width_scale=1.1,
                  step_gain_scale=0.9)
    res = run_drift_scenario("backlash", drift=drift, duration=40.0, noise_rms=0.005, seed=1)
    _check_safe(res)
    assert res.ratio_vs_fixed > 2.0
    assert res.tracking_error["adaptive"].shape == res.t.shape
    assert res.parameters.shape[1] == len(SCENARIO_PLANTS["backlash"].terms)
    w, g = res.width_scale[-1], res.gain_scale[-1]
    assert (w, g) == pytest.approx((1.32, 0.72))


@pytest.mark.parametrize("plant", sorted(SCENARIO_PLANTS))
@pytest.mark.parametrize("noise_rms", [0.0, 0.005])
def test_drift_scenario_meets_the_issue(plant, noise_rms):
    """Issue 19: over the last 20 s, adaptive ≤ 1.3 × fresh and ≥ 2 × better than fixed;
    no NaN, actuator within limits, no freeze or reset."""
    res = run_drift_scenario(plant, noise_rms=noise_rms, seed=7)
    _check_safe(res)
    assert res.ratio_vs_fresh <= 1.3, res.rmse_last
    assert res.ratio_vs_fixed >= 2.0, res.rmse_last


@pytest.mark.parametrize("plant", sorted(SCENARIO_PLANTS))
def test_long_holds_without_windup(plant):
    """10 s of constant reference after every 4 s of motion, with measurement noise: once the
    drift is over (80 s), the input gain the law uses moves < 5 % across any hold (the drift
    itself moved it by 28 %), and the loop still meets the issue."""
    res = run_drift_scenario(plant, noise_rms=0.005, seed=3, duration=150.0,
                             reference_options={"hold_s": 10.0})
    _check_safe(res)
    after = int(80.0 * 100)
    assert len(_hold_windows(res.reference, after)) >= 4
    assert _gain_change_over_holds(res, after) < 0.05
    assert res.ratio_vs_fixed >= 2.0 and res.ratio_vs_fresh <= 1.3, res.rmse_last


def test_bad_scenario_arguments():
    with pytest.raises(InputError, match="plant"):
        run_drift_scenario("circuit:table1")
    with pytest.raises(InputError, match="duration"):
        run_drift_scenario("backlash", duration=80.0)  # drift ends at 80 s
    with pytest.raises(InputError, match="drift"):
        run_drift_scenario("backlash", drift="ramp")
    assert default_drift().scales(100.0) == pytest.approx((1.32, 0.72))
