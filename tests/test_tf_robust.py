"""identify_tf returns stable models or says why (issue: the control layer on any plant)."""

import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from hystnarx.control import (
    TransferFunction,
    UnstableFitWarning,
    excitation_for_tf,
    identify_tf,
    simc,
    validate_tf,
)
from hystnarx.errors import InputError

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from bench_tf import run_case


def prbs(n, hold, seed):
    rng = np.random.default_rng(seed)
    return np.repeat(rng.choice([-1.0, 1.0], n // hold + 1), hold)[:n]


def noisy(y, level, seed):
    return y + level * np.std(y) * np.random.default_rng(seed).standard_normal(y.size)


def unstable_data(n=3000):
    """A slowly diverging first-order system: no stable model fits it well."""
    G = TransferFunction([0.01], [1.0, -0.002], time_unit="samples")
    u = prbs(n, 20, 3)
    return u, noisy(G.simulate(u), 0.01, 4)


@pytest.mark.parametrize("order", [(1, 0), (2, 0), (2, 1), "fopdt"])
def test_regression_unstable_data_gives_a_stable_model_and_a_warning(order):
    """Orders (2,0), (1,0) and FOPDT came back with right-half-plane poles, no warning."""
    u, y = unstable_data()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no lfilter overflow either
        with pytest.warns(UnstableFitWarning, match="stability boundary"):
            res = identify_tf(u, y, fs=1.0, order=order, time_unit="samples")
    assert res.tf.is_stable
    assert any("boundary" in note for note in res.notes_)


def test_regression_validate_tf_on_unstable_tf_names_tf():
    """validate_tf raised InputError('initial: …') though the user passed no 'initial'."""
    G = TransferFunction([1.0], [1.0, -0.01], time_unit="samples")
    u = prbs(200, 5, 1)
    with pytest.raises(InputError, match=r"^tf: is unstable") as info:
        validate_tf(G, u, u)
    assert info.value.argument == "tf"
    assert math.isfinite(validate_tf(G, u, u, initial="zero"))


@pytest.mark.parametrize("delay", [0, 1, 2, 3, 4, 5, 2.5])
def test_fopdt_recovers_a_known_delay_on_noisy_data(delay):
    G = TransferFunction([1.5], [4.0, 1.0], delay=float(delay), time_unit="samples")
    u = prbs(3000, 6, 10 + int(2 * delay))
    y = noisy(G.simulate(u), 0.01, 20 + int(2 * delay))
    res = identify_tf(u, y, fs=800.0, order="fopdt", time_unit="samples", max_delay=30)
    assert abs(res.tf.delay - delay) <= 0.5
    assert res.tf.is_stable


def test_regression_compensated_three_sample_delay():
    """A compensated system with a true 3-sample delay gave L = 0.08, then SIMC Kp = 17.9."""
    rng = np.random.default_rng(8)
    lag = TransferFunction([0.64], [1.0, 1.2, 0.64], delay=3.0, time_unit="samples")
    v = excitation_for_tf(fs=800.0, loop_delay=3).signal(seed=rng)
    # a small hysteretic residual, as the inverse leaves it (backlash-like, 2 %)
    resid = 0.02 * np.sign(np.diff(v, prepend=v[0]))
    y = noisy(lag.simulate(v) + resid, 0.01, 9)
    res = identify_tf(v, y, fs=800.0, order="fopdt", time_unit="samples", max_delay=20)
    assert 3.0 <= res.tf.delay <= 4.5  # delay plus the lag's apparent dead time
    g = simc(res.tf, controller="PI")
    assert g.kp < 2.0
    for order in [(1, 0), (2, 0), (2, 1)]:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            r = identify_tf(v, y, fs=800.0, order=order, time_unit="samples", delay=None,
                            max_delay=20)
        assert r.tf.is_stable
        assert 2.0 <= r.tf.delay <= 4.5, order


def test_poorly_determined_parameters_are_flagged():
    # a single sine determines a gain and a phase, not the four terms of a (2, 1) model
    H = TransferFunction([0.01592, 0.05524], [1.0, 0.142, 0.05544], time_unit="samples")
    u = np.sin(0.05 * np.arange(3000))
    res = identify_tf(u, noisy(H.simulate(u), 0.02, 6), fs=800.0, order=(2, 1),
                      time_unit="samples")
    assert res.poorly_determined_
    assert set(res.rel_std_) == {"a1", "a0", "b1", "b0"}
    assert any("poorly determined" in note for note in res.notes_)
    # a well-excited second-order system: nothing flagged
    H = TransferFunction([0.01592, 0.05524], [1.0, 0.142, 0.05544], time_unit="samples")
    u = prbs(6000, 8, 1)
    good = identify_tf(u, noisy(H.simulate(u), 0.01, 2), fs=800.0, order=(2, 1),
                       time_unit="samples")
    assert good.poorly_determined_ == ()
    assert max(good.rel_std_.values()) < 0.05


@pytest.mark.parametrize("seed", [0, 1])
def test_random_second_order_systems_with_delay(seed):
    """The bench_tf cases: stable model, fresh-data nRMSE ≤ 0.02 (noise floor 0.01)."""
    r = run_case(seed)
    assert r["stable"]
    assert r["fresh_nrmse"] <= 0.02, r
    assert r["warnings"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(2, 20))
def test_random_second_order_systems_with_delay_all(seed):
    r = run_case(seed)
    assert r["stable"]
    assert r["fresh_nrmse"] <= 0.02, r


# ------------------------------------------------------------------ excitation helper
def test_excitation_band_follows_the_delay_and_the_dynamics():
    short = excitation_for_tf(fs=800.0, loop_delay=1)
    long = excitation_for_tf(fs=800.0, loop_delay=10)
    assert long.band == pytest.approx(3 * 0.5 / 10) and long.band < short.band
    assert long.cutoff == pytest.approx(long.band * 800.0 / (2 * math.pi))
    slow = TransferFunction([0.0004], [1.0, 0.04, 0.0004], time_unit="samples")
    ex = excitation_for_tf(slow, fs=800.0)
    assert ex.band < 0.2  # set by the dynamics, not by the ω_c h bound
    assert ex.n_samples >= 30 * 5 / 0.02  # 30 settling times of the 50-sample time constant
    # the same model in seconds gives the same design
    ex_s = excitation_for_tf(slow.to_seconds(800.0), fs=800.0)
    assert ex_s.band == pytest.approx(ex.band) and ex_s.n_samples == ex.n_samples
    fast = TransferFunction([4.0], [1.0, 2.0], time_unit="samples")
    assert excitation_for_tf(fast, fs=800.0).band == pytest.approx(0.8 * math.pi)
    with pytest.raises(InputError, match="loop_delay"):
        excitation_for_tf(fs=800.0, loop_delay=-1)
    with pytest.raises(InputError, match="model"):
        excitation_for_tf("eq17", fs=800.0)


def test_excitation_signal_has_the_band_and_identifies_the_system():
    true = TransferFunction([0.05], [1.0, 0.3, 0.05], delay=4.0, time_unit="samples")
    ex = excitation_for_tf(true, fs=800.0, rms=0.5, mean=1.0)
    u = ex.signal(seed=3)
    assert u.size == ex.n_samples
    assert u.mean() == pytest.approx(1.0) and (u - 1.0).std() == pytest.approx(0.5)
    f = np.fft.rfftfreq(u.size, 1 / 800.0)
    P = np.abs(np.fft.rfft(u - u.mean())) ** 2
    assert P[f > 1.5 * ex.cutoff].sum() < 1e-3 * P.sum()  # little energy above the band
    assert np.array_equal(u, ex.signal(seed=3))
    y = noisy(true.simulate(u), 0.01, 4)
    res = identify_tf(u, y, fs=800.0, order=(2, 1), time_unit="samples", delay=None)
    assert abs(res.tf.delay - 4.0) <= 0.5
    u2 = ex.signal(seed=5)
    assert validate_tf(res.tf, u2, true.simulate(u2), initial="zero") < 0.01
