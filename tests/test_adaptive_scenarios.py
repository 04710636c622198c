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


#: A plant without a drift scenario, for the hold tests only (no setting was chosen on it):
#: the Bouc–Wen actuator with a 10 Hz well-damped mount so that 100 Hz can sample it; a
#: second-order lag driven by a hysteresis, so the structure of the Prandtl–Ishlinskii
#: scenario.
_EXTRA_PLANTS = {"bouc-wen-actuator": (SCENARIO_PLANTS["prandtl-ishlinskii"],
                                       {"omega_n": 2 * np.pi * 10.0, "zeta": 0.7})}


def _abrupt_hold_gain_change(plant_name, seed, *, trace_max_bound=True, hold_s=60.0,
                             robust=True):
    """A 0.4 Hz sine for 5 s that stops at full slope, then a constant reference for
    ``hold_s`` with 5 mV measurement noise; returns the largest relative change of the
    adaptive law's input gain over the hold, and the run. Seeded: forgetting in
    [0.98, 0.998]."""
    from hystnarx.adaptive_scenarios import (
        adaptive_closed_loop,
        adaptive_settings,
        identification_data,
        identify_plant_model,
        loop_pid,
    )
    from hystnarx.inverse.adaptive import AdaptiveInverseCompensator

    spec, kwargs = _EXTRA_PLANTS.get(plant_name, (SCENARIO_PLANTS.get(plant_name), {}))
    plant = make_plant(plant_name, fs=spec.fs, **kwargs)
    model = identify_plant_model(plant, spec.terms, seed=1)
    u, y = identification_data(plant, seed=1)
    lam = np.random.default_rng(seed).uniform(0.98, 0.998)
    opts = adaptive_settings(model, u, y, fs=spec.fs, memory_s=1.0 / ((1.0 - lam) * spec.fs))
    if not robust:
        opts.update(excitation=0.0, prefilter=None)
    if not trace_max_bound:
        opts["trace_max"] = 1e300
    lo, hi = plant.output_range
    t = np.arange(round(5.0 * spec.fs)) / spec.fs
    move = 0.5 * (lo + hi) + 0.3 * (hi - lo) * np.sin(2 * np.pi * 0.4 * t)
    r = np.concatenate([move, np.full(round(hold_s * spec.fs), move[-1])])
    comp = AdaptiveInverseCompensator(
        model, output_source="reference", u_min=plant.u_min, u_max=plant.u_max, **opts)
    res = adaptive_closed_loop(plant, r, pid=loop_pid(spec.fs), compensator=comp,
                               noise_rms=0.005, seed=seed, u_min=plant.u_min,
                               u_max=plant.u_max, lookahead=comp.lead)
    th = res.parameters[move.size:, comp.gain_index_]
    return float(np.max(np.abs(th - th[0])) / abs(th[0])), res, plant


def test_no_parameter_windup_through_a_long_constant_reference_over_seeds():
    """Property (5 seeds, forgetting 0.98–0.998): through 60 s of constant reference with
    measurement noise after the reference stopped at full slope, the law's input gain on
    the backlash moves < 10 % with the covariance bound of run_drift_scenario
    (trace((1 − λ) R⁻¹)) alone, and without the bound it moves more on every seed
    (measured 39–184 %); with the robust rules too (data filter, excitation test) < 10 %;
    actuator within limits, no NaN, no freeze or reset."""
    for seed in range(5):
        bounded, res, plant = _abrupt_hold_gain_change("backlash", seed, robust=False)
        unbounded, _, _ = _abrupt_hold_gain_change("backlash", seed, trace_max_bound=False,
                                                   robust=False)
        robust, res_r, _ = _abrupt_hold_gain_change("backlash", seed)
        assert bounded < 0.10, (seed, bounded)
        assert unbounded > bounded, (seed, bounded, unbounded)
        assert robust < 0.10, (seed, robust)
        for r in (res, res_r):
            assert np.all(np.isfinite(r.y)) and np.all(np.isfinite(r.parameters))
            assert plant.u_min <= r.u.min() and r.u.max() <= plant.u_max
            assert not np.any(r.flags & (AdaptiveFlag.FROZEN | AdaptiveFlag.RESET))


@pytest.mark.parametrize("plant", ["prandtl-ishlinskii", "bouc-wen-actuator"])
def test_gain_holds_through_an_abrupt_hold_over_seeds(plant):
    """Property (5 seeds, forgetting 0.98–0.998), the regression test of the former
    known failure: after a reference that stops at full slope, through 10 s of constant
    reference with 5 mV noise, the law's input gain moves < 10 % with the robust rules of
    adaptive_settings (data filter at the identification band, excitation test at the
    one-step residual). On the Prandtl–Ishlinskii plant it fell 17–70 % without them
    (to the projection floor), measured 0.6–2.1 % with them; the Bouc–Wen actuator (a plant
    no setting was chosen on) moved < 3 % without and < 0.3 % with them over 60 s."""
    hold = 10.0 if plant == "prandtl-ishlinskii" else 60.0
    for seed in range(5):
        change, res, p = _abrupt_hold_gain_change(plant, seed, hold_s=hold)
        assert change < 0.10, (seed, change)
        assert np.all(np.isfinite(res.y)) and p.u_min <= res.u.min() <= res.u.max() <= p.u_max
        assert not np.any(res.flags & (AdaptiveFlag.FROZEN | AdaptiveFlag.RESET))
    if plant == "prandtl-ishlinskii":  # the rules are what holds it
        plain, _, _ = _abrupt_hold_gain_change(plant, 0, hold_s=hold, robust=False)
        assert plain > 0.2, plain


@pytest.mark.slow
def test_prandtl_ishlinskii_slow_slide_through_a_minute_long_hold():
    """Known remainder: over 60 s of hold the law still toggles between its sign branches
    and the loop does not come to rest, so the excitation test lets some updates through
    and the gain slides slowly (measured 3.5–14 % over 5 seeds); without the rules it fell
    72–73 % (to the projection floor). Asserted: under a third of the unprotected change
    on every seed."""
    for seed in range(5):
        robust, _, _ = _abrupt_hold_gain_change("prandtl-ishlinskii", seed)
        plain, _, _ = _abrupt_hold_gain_change("prandtl-ishlinskii", seed, robust=False)
        assert robust < plain / 3.0, (seed, robust, plain)
