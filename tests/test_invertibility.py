"""Invertibility analysis, the not-invertible warning and the steady (dead-band) inverse."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import hystnarx as hx
from hystnarx.errors import InputError, NotInvertibleError, NotInvertibleWarning
from hystnarx.inverse import InverseCompensator, derive_inverse, invertibility
from hystnarx.narx.model import PolynomialNARX, paper_model


def nonminimum_phase_model() -> PolynomialNARX:
    """Degree 1, input lags 1–3, input polynomial 0.1 (z + 2.73)(z − 0.2)."""
    b = 0.1 * np.poly([-2.73, 0.2])
    return PolynomialNARX(["y[k-1]", "x1[k-1]", "x1[k-2]", "x1[k-3]"], [0.8, *b])


def ccw_model() -> PolynomialNARX:
    m = paper_model()
    return PolynomialNARX(m.terms, m.coefficients * np.array([1, 1, -1, 1, 1, 1]))


def test_zero_at_minus_2_73_gives_negative_verdict_and_warning():
    m = nonminimum_phase_model()
    rep = invertibility(m, x_range=(-5.0, 5.0))
    assert not rep.ok
    assert rep.linear_in_input
    assert np.min(np.abs(rep.zeros - (-2.73))) < 1e-9
    assert rep.max_zero_modulus == pytest.approx(2.73)
    assert "unstable zero dynamics" in rep.reasons[0]
    assert "NOT USABLE" in str(rep) and "-2.73" in str(rep)
    assert rep.short.startswith("no (zeros")
    with pytest.warns(NotInvertibleWarning, match=r"-2\.73"):
        derive_inverse(m)
    with pytest.warns(NotInvertibleWarning, match="unstable zero dynamics"):
        InverseCompensator(m, u_min=-5.0, u_max=5.0)
    with pytest.raises(NotInvertibleError, match=r"-2\.73"):
        InverseCompensator(m, on_not_invertible="raise")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        InverseCompensator(m, on_not_invertible="ignore")
        derive_inverse(m, on_not_invertible="ignore")
    with pytest.raises(InputError, match="on_not_invertible"):
        InverseCompensator(m, on_not_invertible="loud")


def test_mirrored_zero_is_minimum_phase_and_accepted():
    b = 0.1 * np.poly([-1 / 2.73, 0.2])
    m = PolynomialNARX(["y[k-1]", "x1[k-1]", "x1[k-2]", "x1[k-3]"], [0.8, *b])
    rep = invertibility(m, x_range=(-5.0, 5.0))
    assert rep.ok, str(rep)
    assert rep.max_zero_modulus == pytest.approx(1 / 2.73)
    assert rep.tracking_nrmse < 1e-9
    with warnings.catch_warnings():
        warnings.simplefilter("error", NotInvertibleWarning)
        InverseCompensator(m, u_min=-5.0, u_max=5.0)


def test_zero_verdict_matches_roots_on_random_linear_models():
    rng = np.random.default_rng(13)
    for _ in range(25):
        b = rng.uniform(-1.0, 1.0, 3)
        b[0] = np.sign(b[0]) * max(abs(b[0]), 0.05)
        m = PolynomialNARX(["y[k-1]", "x1[k-1]", "x1[k-2]", "x1[k-3]"], [0.5, *b])
        rep = invertibility(m, x_range=(-1.0, 1.0), n_samples=600)
        expected = np.max(np.abs(np.roots(b)))
        assert rep.max_zero_modulus == pytest.approx(expected, rel=1e-9)
        if expected >= 1.0:
            assert not rep.ok
            assert any("unstable zero" in r for r in rep.reasons)


def test_nonlinear_input_is_linearised_along_the_trajectory():
    # input multiplied by the output: the local gain b1(k) = 0.3 + 0.2 y[k-1]
    m = PolynomialNARX(["y[k-1]", "x1[k-1]", "x1[k-1]*y[k-1]"], [0.5, 0.3, 0.05])
    rep = invertibility(m, x_range=(-1.0, 1.0))
    assert not rep.linear_in_input
    assert rep.ok, str(rep)
    assert 0.0 < rep.min_gain < 0.3
    # a gain that changes sign over the range: a fold, no continuous inverse
    fold = PolynomialNARX(["y[k-1]", "x1[k-1]", "x1[k-1]^2"], [0.5, 0.1, 0.5])
    rep = invertibility(fold, x_range=(-1.0, 1.0))
    assert rep.gain_sign_changes and not rep.ok


def test_paper_models_are_invertible_on_reachable_references():
    for m in (paper_model(), ccw_model()):
        rep = invertibility(m, x_range=(-5.0, 5.0))
        assert rep.ok, str(rep)
        assert rep.sign_consistent and rep.lead == 1


def test_bad_arguments():
    with pytest.raises(InputError, match="x_range"):
        invertibility(paper_model())
    with pytest.raises(InputError, match="x_range"):
        invertibility(paper_model(), x_range=(1.0, -1.0))
    rep = invertibility(PolynomialNARX(["y[k-1]", "sign(dx1[k-1])"], [0.5, 1.0]),
                        x_range=(-1.0, 1.0))
    assert not rep.ok and rep.reasons[0].startswith("no inverse")


def test_top_level_exports():
    assert hx.invertibility is invertibility
    assert hx.identify_for_compensation is hx.inverse.identify_for_compensation


# ----------------------------------------------------------------- steady inverse


def _sine(n=1600, amp=0.5):
    return amp * np.sin(2 * np.pi * np.arange(n) / 400)


def test_dead_band_keeps_exactness_when_increments_exceed_the_band():
    m = ccw_model()
    r = _sine()
    exact = InverseCompensator(m, u_min=-6.0, u_max=6.0)
    band = InverseCompensator(m, u_min=-6.0, u_max=6.0, dead_band="auto")
    assert band.dead_band == pytest.approx(12.0 / 65536)
    u0, u1 = exact.compensate(r), band.compensate(r)
    steps = np.abs(np.diff(u0))
    moving = steps > band.dead_band
    first_small = int(np.argmin(moving)) if not moving.all() else u0.size - 1
    # bit for bit identical up to the first increment inside the band
    assert first_small > 50
    np.testing.assert_array_equal(u0[: first_small + 1], u1[: first_small + 1])


def test_dead_band_settles_at_a_constant_reference_on_the_model():
    m = ccw_model()
    r = np.concatenate([np.linspace(0.0, 0.3, 200), np.full(600, 0.3)])
    steady = InverseCompensator(m, u_min=-6.0, u_max=6.0, dead_band="auto")
    u = steady.compensate(r)
    tail = u[400:]
    assert np.ptp(tail) <= steady.dead_band  # settled: within one 16-bit step
    exact = InverseCompensator(m, u_min=-6.0, u_max=6.0).compensate(r)
    assert np.ptp(exact[400:]) > np.ptp(tail)  # the exact mode creeps to hold the output


def test_dead_band_validation():
    with pytest.raises(InputError, match="dead_band"):
        InverseCompensator(paper_model(), dead_band=-1.0)
    with pytest.raises(InputError, match="dead_band"):
        InverseCompensator(paper_model(), dead_band="daq")
    assert InverseCompensator(paper_model(), dead_band="auto").dead_band == 0.0  # no limits


def test_dead_band_differs_from_exact_mode_only_by_an_in_band_move():
    """Over seeded random references (both models, both output sources): the steady mode
    equals the exact mode bit for bit until it applies an increment inside its band."""
    from hystnarx.signals import filtered_noise

    rng = np.random.default_rng(7)
    firsts = []
    for case in range(20):
        model = ccw_model() if case % 2 else paper_model()
        src = "measured" if case % 4 >= 2 else "reference"
        r = 0.4 * filtered_noise(600, fs=1.0, cutoff=0.02, seed=int(rng.integers(1 << 30)))
        y = r + 0.01 * rng.standard_normal(r.size) if src == "measured" else None
        kw = {"u_min": -6.0, "u_max": 6.0, "output_source": src}
        u0 = InverseCompensator(model, **kw).compensate(r, y=y)
        u1 = InverseCompensator(model, dead_band="auto", **kw).compensate(r, y=y)
        differ = np.flatnonzero(u0 != u1)
        if differ.size:  # the first difference: a move inside the band or onto its edge
            j = int(differ[0])  # (a projection is band + min_step beyond the last input)
            assert j > 0 and abs(u1[j] - u1[j - 1]) <= 12.0 / 65536 + 1e-9, (case, j)
        firsts.append(int(differ[0]) if differ.size else u0.size)
    assert np.median(firsts) > 20  # identical over the first reversal-free stretch


def test_a_law_that_only_fails_to_settle_is_reported_not_warned():
    # eq. 13 without a dead band toggles at constant references; with the band it settles
    rep = invertibility(paper_model(), x_range=(-10.0, 10.0))
    assert rep.failures == tuple(r for r in rep.reasons if r in rep.failures)
    if not rep.steady:
        assert all("does not settle" in f for f in rep.failures)
    with warnings.catch_warnings():
        warnings.simplefilter("error", NotInvertibleWarning)
        InverseCompensator(paper_model(), u_min=-10.0, u_max=10.0)
    assert nonminimum_phase_model() is not None
    bad = invertibility(nonminimum_phase_model(), x_range=(-5.0, 5.0))
    assert bad.failures and bad.failures[0] == bad.reasons[0]


def play_like_model() -> PolynomialNARX:
    """The model identify_for_compensation chose on the Prandtl–Ishlinskii plant: large
    sign(Δy) terms, whose reversal asks for a 4.5 V input jump."""
    return PolynomialNARX(
        ["1", "y[k-1]", "y[k-2]", "x1[k-1]", "sign(dy[k-1])", "sign(dy[k-2])"],
        [5.00487e-05, 1.95382, -0.955013, 0.00104588, 0.00234095, -0.00267512])


def test_output_dead_band_keeps_exactness_when_reversals_exceed_it():
    """Seeded random references, both output sources: the law with the output band is the
    exact law bit for bit until the output the law reads makes a move within the band."""
    from hystnarx.signals import filtered_noise

    rng = np.random.default_rng(11)
    for case in range(20):
        src = "measured" if case % 2 else "reference"
        r = 2.0 + 1.5 * filtered_noise(800, fs=1.0, cutoff=0.01, seed=int(rng.integers(1 << 30)))
        y = r + 0.002 * rng.standard_normal(r.size) if src == "measured" else None
        kw = {"u_min": 0.0, "u_max": 10.0, "output_source": src, "on_not_invertible": "ignore"}
        band = 1e-6
        u0 = InverseCompensator(play_like_model(), **kw).compensate(r, y=y)
        u1 = InverseCompensator(play_like_model(), output_dead_band=band, **kw).compensate(r, y=y)
        read = r if y is None else np.concatenate([y[:1], np.vstack([y[1:], r[1:]]).T.ravel()])
        small = np.flatnonzero(np.abs(np.diff(read)) <= band)
        first = small[0] // (1 if y is None else 2) if small.size else r.size
        assert first > 10, case
        np.testing.assert_array_equal(u0[:first], u1[:first], err_msg=str(case))
        assert np.all(np.isfinite(u1))


def test_output_dead_band_holds_the_direction_through_small_reversals():
    """A reference that rises, then wanders by less than the band around a level: without the
    band each turn of the wander flips sign(Δy) and the input jumps by 2·θ_s/θ_x ≈ 4.5 V;
    with it the input moves by no more than the linear part of the law asks."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        level = rng.uniform(1.0, 3.0)
        band = 1e-4
        wander = level + 0.4 * band * np.cumsum(rng.choice([-1.0, 0.0, 1.0], 400)) / 20
        wander = np.clip(wander, level - 0.45 * band, level + 0.45 * band)
        r = np.concatenate([np.linspace(level - 1.0, level, 400), wander])
        kw = {"u_min": -10.0, "u_max": 20.0, "on_not_invertible": "ignore"}
        exact = InverseCompensator(play_like_model(), **kw).compensate(r)
        held = InverseCompensator(play_like_model(), output_dead_band=band, **kw).compensate(r)
        assert np.max(np.abs(np.diff(exact[400:]))) > 2.0  # the bug: branch jumps
        assert np.max(np.abs(np.diff(held[400:]))) < 0.5
        assert np.all(np.isfinite(held))


def test_output_dead_band_validation_and_auto():
    with pytest.raises(InputError, match="output_dead_band"):
        InverseCompensator(paper_model(), output_dead_band=-1.0)
    with pytest.raises(InputError, match="output_dead_band"):
        InverseCompensator(paper_model(), output_dead_band="adc")
    assert InverseCompensator(paper_model(), output_dead_band="auto").output_dead_band == 0.0
    comp = InverseCompensator(play_like_model(), u_min=0.0, u_max=10.0,
                              output_dead_band="auto", on_not_invertible="warn")
    lo, hi = comp.invertibility_.y_range
    assert comp.output_dead_band == pytest.approx((hi - lo) / 65536)
