"""Plants whose output falls as their input rises (a negative gain): reverse-acting PIDs.

Regression for a held-out plant (a Duhem hysteresis with gain −1.5 behind a lag, written for
this purpose): ``design_loop`` raised "no stable transfer function with a positive gain
fits the data", and once that was lifted the SIMC rule, which took ``|K|``, tuned a
direct-acting PI on it: positive feedback, 157 % overshoot and a limit cycle.
"""

import dataclasses
import math

import numpy as np
import pytest
from duhem_plant import DuhemLag

from hystnarx.control.pid import PID, PIDGains
from hystnarx.control.tf import TransferFunction
from hystnarx.control.tuning import amigo, margins, simc, tune_pid, ultimate_gain, ziegler_nichols
from hystnarx.design import design_variant, prepare_design
from hystnarx.design.procedure import _pid_alone_note
from hystnarx.errors import InputError


def _run(pid, r, y):
    pid.reset()
    return np.array([pid.step(a, b) for a, b in zip(r, y)])


def test_reverse_acting_pid_mirrors_the_direct_one_over_random_cases():
    """PID(−g) on [lo, hi] gives −PID(g) on [−hi, −lo], sample for sample, for every gain
    set, anti-windup mode, setpoint weight and filter (300 seeded cases)."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        kp, ki, kd = rng.uniform(0, 5, 3) * (rng.random(3) < 0.8)
        if kp == 0 and ki == 0:
            kp = 1.0
        lo = -rng.uniform(0.1, 10)
        hi = rng.uniform(0.1, 10)
        kw = dict(dt=float(rng.choice([1.0, 0.01])),
                  tf=float(rng.uniform(0.0, 2.0)) if kd else None,
                  anti_windup=str(rng.choice(["back-calculation", "clamping", "none"])),
                  b=float(rng.uniform(0, 1)), c=float(rng.uniform(0, 1)),
                  error_dead_band=float(rng.choice([0.0, 0.05])))
        n = 60
        r = np.cumsum(rng.standard_normal(n))
        y = np.cumsum(rng.standard_normal(n))
        direct = _run(PID(kp, ki, kd, u_min=-hi, u_max=-lo, **kw), r, y)
        reverse = _run(PID(-kp, -ki, -kd, u_min=lo, u_max=hi, **kw), r, y)
        np.testing.assert_allclose(reverse, -direct, rtol=1e-12, atol=1e-12)
        assert np.all(np.isfinite(reverse)) and np.all((reverse >= lo) & (reverse <= hi))


def test_gains_of_mixed_signs_are_rejected_with_the_argument_named():
    with pytest.raises(InputError, match=r"ki.*share a sign"):
        PID(1.0, -0.1, dt=1.0)
    with pytest.raises(InputError, match=r"ki.*share a sign"):
        PIDGains(-1.0, 0.1)
    with pytest.raises(InputError, match=r"kd.*share a sign"):
        PID(0.0, -0.1, 0.3, dt=1.0, tf=1.0)
    g = PIDGains(-1.0, -0.1, 0.0, 0.0, "samples")
    assert g.reverse_acting and not PIDGains(1.0, 0.1).reverse_acting


def test_reverse_acting_gains_round_trip_through_json(tmp_path):
    g = PIDGains(-0.8, -0.05, -0.2, 1.5, "samples")
    g.save(tmp_path / "g.json")
    assert PIDGains.load(tmp_path / "g.json") == g


NEG = TransferFunction([-2.0], [5.0, 1.0], delay=2.0, time_unit="samples")
POS = TransferFunction([2.0], [5.0, 1.0], delay=2.0, time_unit="samples")


def test_tuning_rules_give_reverse_acting_gains_on_a_negative_plant():
    for rule in (lambda p: simc(p, tau_c=3.0), amigo,
                 lambda p: ziegler_nichols(p, controller="PI", method="step"),
                 lambda p: ziegler_nichols(p, controller="PI", method="ultimate")):
        gn, gp = rule(NEG), rule(POS)
        assert gn.kp == pytest.approx(-gp.kp) and gn.ki == pytest.approx(-gp.ki)
        assert gn.kp < 0 and gn.ki < 0
    ku, pu = ultimate_gain(NEG)
    assert ku == pytest.approx(-ultimate_gain(POS)[0]) and pu == pytest.approx(
        ultimate_gain(POS)[1])


def test_tune_pid_on_a_negative_plant_has_the_loop_of_the_positive_one():
    gn, info = tune_pid(NEG, controller="PIDF", phase_margin=55.0)
    gp, _ = tune_pid(POS, controller="PIDF", phase_margin=55.0)
    assert (gn.kp, gn.ki, gn.kd, gn.tf) == pytest.approx((-gp.kp, -gp.ki, -gp.kd, gp.tf))
    assert "reverse-acting" in info.note and info.closed_loop_stable
    loop = gn.transfer_function() * NEG
    assert margins(loop).phase_margin == pytest.approx(55.0, abs=0.6)


@pytest.fixture(scope="module")
def negative_plant_inputs():
    plant = DuhemLag(gain=-1.0)  # output falls from 0 to about −15 µm as u rises to 10 V
    return prepare_design(plant, identification_s=10.0, n_workers=1)


def test_design_of_a_negative_gain_plant_tunes_a_stable_reverse_acting_pid(
        negative_plant_inputs):
    inputs = negative_plant_inputs
    assert inputs.plant_tf.tf.dc_gain < 0
    pid_alone = design_variant(inputs, compensator=None)
    assert pid_alone.tuning.gains.reverse_acting
    assert pid_alone.verification.stable and pid_alone.summary()["goal_met"]
    assert math.isfinite(pid_alone.verification.sine_rmse)
    series = design_variant(inputs, structure="series")
    assert not series.tuning.gains.reverse_acting  # the inverse makes the gain +1
    assert series.verification.stable and series.summary()["goal_met"]


def test_design_says_when_the_pid_alone_tracks_better(negative_plant_inputs):
    """On this plant the series loop tracks the verification sine worse than the PID alone
    and the feed-forward loop far better: the design must say so for the first, and not
    for the second. The figures print with ``-s``."""
    inputs = negative_plant_inputs
    pid_alone = design_variant(inputs, compensator=None)
    series = dataclasses.replace(design_variant(inputs, structure="series"), baseline=pid_alone)
    ff = dataclasses.replace(design_variant(inputs, structure="feedforward"), baseline=pid_alone)
    print("sine RMSE (µm): PID alone", pid_alone.verification.sine_rmse, "series",
          series.verification.sine_rmse, "feed-forward", ff.verification.sine_rmse)
    assert series.verification.sine_rmse > pid_alone.verification.sine_rmse
    assert series.pid_alone_better and not series.summary()["compensation_pays"]
    (note,) = _pid_alone_note(series)
    assert "PID alone tracks the verification sine better" in note
    assert "structure='feedforward'" in note
    assert ff.verification.sine_rmse < pid_alone.verification.sine_rmse
    assert _pid_alone_note(ff) == () and ff.summary()["compensation_pays"]
    # a PID alone beyond the overshoot goal buys its tracking with overshoot: no note
    beyond = dataclasses.replace(pid_alone,
                                 max_overshoot_pct=pid_alone.verification.overshoot_pct / 2)
    assert _pid_alone_note(dataclasses.replace(series, baseline=beyond)) == ()
    assert not dataclasses.replace(series, baseline=None).pid_alone_better


def test_summary_goal_met_uses_the_design_overshoot_bound(negative_plant_inputs):
    """``summary()["goal_met"]`` compared against 5 % whatever ``max_overshoot_pct`` was."""
    d = design_variant(negative_plant_inputs, compensator=None, max_overshoot_pct=7.5)
    assert d.max_overshoot_pct == 7.5 and d.to_dict()["max_overshoot_pct"] == 7.5
    ov = d.verification.overshoot_pct
    assert ov > 0 and d.verification.stable and d.summary()["goal_met"]
    assert not dataclasses.replace(d, max_overshoot_pct=ov / 2).summary()["goal_met"]
    assert dataclasses.replace(d, max_overshoot_pct=ov * 1.01).summary()["goal_met"]
