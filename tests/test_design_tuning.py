"""The no-overshoot tuning's judgement of limit cycles and the band of outputs no constant
input holds (``design/procedure.py``: ``_no_hold_band``, ``_trial``, ``_verify``)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hystnarx.design import procedure
from hystnarx.plants.callable import CallablePlant


class BistablePython:
    """A plant written for this test: ``τ dy/dt = u + y − y³/3`` (Euler, ``τ`` = 20 ms).

    Its DC curve ``u = y³/3 − y`` is S-shaped: for ``|u| < 2/3`` three equilibria, the middle
    one (``|y| < 1``) unstable; a slow sweep jumps between the branches at the folds
    ``y = ±1``, so no constant input holds an output in (−1, 1).
    """

    fs = 500.0

    def __init__(self, y0: float = -2.0):
        self.h = 1.0 / (0.02 * self.fs)
        self.y0 = y0
        self.y = y0

    def reset(self):
        self.y = self.y0
        return self.y

    def step(self, u):
        self.y += self.h * (u + self.y - self.y ** 3 / 3.0)
        return self.y


class PlayPython:
    """A plant written for this test: a play operator (half-width 0.5) behind a 20 ms lag,
    hysteretic but with an equilibrium at every output of its range."""

    fs = 500.0

    def __init__(self):
        self.a = float(np.exp(-1.0 / (0.02 * self.fs)))
        self.p = self.y = 0.0

    def reset(self):
        self.p = self.y = 0.0
        return self.y

    def step(self, u):
        self.p = min(max(self.p, u - 0.5), u + 0.5)
        self.y = self.a * self.y + (1.0 - self.a) * self.p
        return self.y


def test_no_hold_band_is_found_between_the_folds_of_an_s_shaped_dc_curve():
    plant = CallablePlant(BistablePython(), u_min=-2.0, u_max=2.0)
    band = procedure._no_hold_band(plant, -2.0, 2.0, plant.fs)
    assert band is not None
    # the unstable middle branch |y| < 1, to one histogram bin of the ≈ 4.8 wide range
    bin_width = 2 * 2.38 / procedure.BAND_BINS
    assert -1.0 - 2 * bin_width <= band[0] <= -0.7
    assert 0.7 <= band[1] <= 1.0 + 2 * bin_width


@pytest.mark.parametrize("plant", [PlayPython(), BistablePython(y0=0.0)],
                         ids=["play", "bistable-narrow-input"])
def test_no_band_where_every_output_is_held(plant):
    # the play operator holds every output; the bistable plant driven within |u| ≤ 0.5
    # stays on one branch (no fold reached)
    lo, hi = (-2.0, 2.0) if isinstance(plant, PlayPython) else (-0.5, 0.5)
    wrapped = CallablePlant(plant, u_min=lo, u_max=hi)
    assert procedure._no_hold_band(wrapped, lo, hi, wrapped.fs) is None


def _q(level, overshoot, ripple, settling=0.1):
    return SimpleNamespace(level=level, overshoot_pct=overshoot, ripple_pct=ripple,
                           settling_time=settling, sse_pct=0.0,
                           to_dict=lambda: {"level": level})


class _FakeLoop:
    """What ``_trial`` / ``_verify`` ask of a loop, returning the given step figures."""

    def __init__(self, qualities):
        self.q = tuple(qualities)
        self.y_lo, self.y_hi, self.fs = -1.0, 1.0, 100.0

    def ramp_samples(self):
        return 0.0

    def steps(self, gains, levels, hold):
        return (None if not self.q else SimpleNamespace()), self.q

    def run(self, reference, gains):
        return SimpleNamespace(y=np.asarray(reference, dtype=float))


def test_trial_judges_limit_cycles_only_outside_the_band():
    rng = np.random.default_rng(14)
    for _ in range(50):
        band = tuple(sorted(rng.uniform(-1, 1, 2)))
        levels = rng.uniform(-1, 1, 7)
        ripples = rng.choice([0.0, 5.0], size=7)
        overshoots = rng.uniform(0, 10, 7)
        loop = _FakeLoop(_q(*x) for x in zip(levels, overshoots, ripples))
        worst, cycles = procedure._trial(loop, None, levels, 10, band)
        outside = (levels < band[0]) | (levels > band[1])
        assert cycles == bool(np.any(ripples[outside] > procedure.RIPPLE_LIMIT_PCT))
        assert worst == pytest.approx(float(np.max(overshoots)))  # overshoot: every level
        # without a band every limit cycle counts
        assert procedure._trial(loop, None, levels, 10, None)[1] == bool(np.any(ripples > 1))


def test_trial_of_a_diverged_loop_is_a_limit_cycle():
    assert procedure._trial(_FakeLoop(()), None, (0.5,), 10, None) == (math.inf, True)


def test_verification_is_stable_with_a_limit_cycle_only_inside_the_band():
    loop = _FakeLoop([_q(0.0, 1.0, 30.0, math.inf), _q(0.6, 1.0, 0.1), _q(-0.6, 1.0, 0.2)])
    v = procedure._verify(loop, None, 5.0, band=(-0.2, 0.2))
    assert v.stable and v.no_hold_band == (-0.2, 0.2)
    assert v.to_dict()["no_hold_band"] == [-0.2, 0.2]
    assert not procedure._verify(loop, None, 5.0, band=None).stable
    assert not procedure._verify(loop, None, 5.0, band=(0.5, 0.7)).stable


class _ScriptedLoop(_FakeLoop):
    """A loop whose step figures depend on the trial's τ_c (the PI's proportional gain)."""

    def __init__(self, figures):
        super().__init__(())
        self.figures, self.max_step, self.max_accel = figures, 0.5, math.inf

    def steps(self, gains, levels, hold):
        return SimpleNamespace(), tuple(_q(0.5, *self.figures(gains)) for _ in levels)


def test_margin_trial_keeps_one_more_step_only_when_it_meets_the_goal():
    from hystnarx.control import TransferFunction, simc

    tf = TransferFunction([1.0], [10.0, 1.0], delay=2.0, time_unit="samples")
    met = (simc(tf, controller="PI", tau_c=4.0), 4.0, 2.0, 0.5, False, math.inf)
    slow_kp = simc(tf, controller="PI", tau_c=8.0).kp
    for overshoot, ripple, kept in ((1.0, 0.0, True), (4.5, 0.0, False), (1.0, 3.0, False)):
        # the slower PI (τ_c doubled) shows `overshoot` and `ripple`
        loop = _ScriptedLoop(lambda g, o=overshoot, r=ripple:
                             (o, r) if g.kp == pytest.approx(slow_kp) else (2.0, 0.0))
        trials = []
        out = procedure._margin_trial(loop, tf, 2.0, met, "tc", None, 5.0, trials)
        assert len(trials) == 1 and trials[0][0] == 8.0
        assert (out[1] == 8.0) == kept and (out is met) == (not kept)
    # after a halving of the rate (or with none yet and a prefilter): the rate halved again
    loop = _ScriptedLoop(lambda g: (1.0, 0.0))
    trials = []
    out = procedure._margin_trial(loop, tf, 2.0, met, None, None, 5.0, trials)
    assert out[1] == 4.0 and out[3] == 0.25 and trials == [(4.0, 0.25, 1.0, math.inf)]
    # met with an acceleration limit: that limit halved, the rate kept
    trials = []
    out = procedure._margin_trial(loop, tf, 2.0, (*met[:5], 0.01), None, None, 5.0, trials)
    assert out[3] == 0.5 and out[5] == 0.005 and trials == [(4.0, 0.5, 1.0, 0.005)]


class _PrefilterLoop(_FakeLoop):
    """A loop whose worst overshoot is a function of its prefilter (rate, acceleration)."""

    def __init__(self, overshoot):
        super().__init__(())
        self.overshoot, self.max_step, self.max_accel = overshoot, 0.5, math.inf

    def steps(self, gains, levels, hold):
        o = self.overshoot(self.max_step, self.max_accel)
        return SimpleNamespace(), tuple(_q(0.5, o, 0.0) for _ in levels)


@pytest.mark.parametrize("case", ["rate alone", "acceleration", "rate halved"])
def test_tuner_takes_the_least_restrictive_prefilter_that_meets_the_goal(case):
    from hystnarx.control import TransferFunction

    tf = TransferFunction([1.0], [10.0, 1.0], delay=2.0, time_unit="samples")
    accel0 = 0.05
    overshoot = {
        "rate alone": lambda rate, acc: 1.0,
        # only an acceleration limit of at most accel0 / 4 removes the overshoot
        "acceleration": lambda rate, acc: 1.0 if acc <= accel0 / 4 else 10.0 * (1 + acc),
        # the acceleration never helps; a rate of 0.125 does
        "rate halved": lambda rate, acc: 1.0 if rate <= 0.125 else 10.0,
    }[case]
    loop = _PrefilterLoop(overshoot)
    rec, _ = procedure._tune(loop, tf, "no-overshoot", 60.0, None, 5.0, None, accel0)
    assert rec.target_met
    expected = {"rate alone": (0.5, math.inf), "acceleration": (0.5, accel0 / 4),
                "rate halved": (0.125, math.inf)}[case]
    assert (rec.reference_rate, rec.reference_accel) == expected
    assert (loop.max_step, loop.max_accel) == expected  # the loop runs what was chosen
    assert all(len(t) == 4 for t in rec.trials)
    assert (expected[0], 1.0, expected[1]) in [t[1:] for t in rec.trials]


@pytest.mark.parametrize("lag, expected", [(1.0, (0.5, 0.0625)), (2.0, (0.5, 0.0625)),
                                           (math.inf, (0.125, math.inf))])
def test_after_the_rate_trials_acceleration_limits_round_the_ramp(monkeypatch, lag,
                                                                    expected):
    """A plant faster than a sample (no first acceleration trials): the rate trials meet the
    goal at 0.125; acceleration limits from that rate reached in ``lag`` samples then meet
    it at or below 0.0625, and of those the one that tracks the selection sines best is
    kept (here the largest: the sines' RMSE falls as the limit rises)."""
    from hystnarx.control import TransferFunction

    tf = TransferFunction([1.0], [0.5, 1.0], delay=1.0, time_unit="samples")
    loop = _PrefilterLoop(lambda rate, acc: 1.0 if rate <= 0.125 or acc <= 0.0625 else 10.0)
    monkeypatch.setattr(procedure, "_selection_sines_rmse", lambda lp, gains: (
        10.0 if not math.isfinite(lp.max_accel) else 1.0 - lp.max_accel))
    rec, _ = procedure._tune(loop, tf, "no-overshoot", 60.0, None, 5.0, None, math.inf, lag)
    assert rec.target_met
    assert rec.reference_rate == expected[0]
    assert rec.reference_accel == pytest.approx(expected[1], rel=1e-12) \
        if math.isfinite(expected[1]) else rec.reference_accel == math.inf
    accels = sorted({t[3] for t in rec.trials if math.isfinite(t[3])}, reverse=True)
    if math.isfinite(lag):
        # the rounding trials: from 0.125 / lag down by 1/√2, seven of them
        assert accels[0] == pytest.approx(0.125 / lag)
        assert len(accels) == procedure.ROUNDING_TRIALS
        assert np.allclose(np.diff(np.log(accels)), np.log(procedure.ROUNDING_FACTOR))
    else:
        assert accels == []  # no lag known: no rounding trials



@pytest.mark.parametrize("tau, expected", [(20.0, 0.5 / 20.0), (0.5, math.inf),
                                            (1.0, math.inf)])
def test_first_acceleration_limit_is_the_rate_reached_in_one_time_constant(tau, expected):
    from hystnarx.control import TransferFunction

    tf = TransferFunction([2.0], [tau, 1.0], delay=1.0, time_unit="samples")
    got = procedure._reference_accel_limit(procedure._plant_fopdt(tf), 0.5)
    assert procedure._reference_accel_limit(None, 0.5) == math.inf  # no FOPDT: no trials
    # no acceleration trials where the lag is at most one sample: the limit cannot bind
    assert got == pytest.approx(expected, rel=1e-6) if math.isfinite(expected) else \
        got == math.inf
