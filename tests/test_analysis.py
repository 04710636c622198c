"""Tests of hystnarx.analysis: clusters, equilibria, stability, bounding structure, Lemma 7."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from hystnarx.analysis import (
    bounding_structure,
    cluster_coefficients,
    cluster_table,
    equilibria,
    equilibrium_polynomial,
    hysteresis_check,
    stability_interval,
)
from hystnarx.errors import InputError
from hystnarx.narx.model import PolynomialNARX, paper_model, textbook_model
from hystnarx.narx.terms import SIGN_DOUTPUT, Cluster, sign_dinput

# ------------------------------------------------------------------ models used below


def quadratic_model() -> PolynomialNARX:
    """y_k = 0.5 y + 0.1 y² + 0.2 x + 0.3 sign(Δx): ȳ² − 5ȳ + 2x̄ + 3φ = 0."""
    return PolynomialNARX(["y[k-1]", "y[k-1]^2", "x1[k-1]", "sign(dx1[k-1])"], [0.5, 0.1, 0.2, 0.3])


def second_order(a1: float, a2: float) -> PolynomialNARX:
    return PolynomialNARX(["y[k-1]", "y[k-2]", "x1[k-1]", "sign(dx1[k-1])"], [a1, a2, 0.2, 0.1])


# ------------------------------------------------------------------------- clusters


def test_cluster_coefficients_sum_over_lags():
    m = PolynomialNARX(["y[k-1]", "y[k-2]", "x1[k-1]", "x1[k-2]", "1"], [0.5, 0.2, 0.3, -0.1, 2])
    cc = cluster_coefficients(m)
    assert cc[Cluster.parse("y")] == pytest.approx(0.7)
    assert cc[Cluster.parse("x1")] == pytest.approx(0.2)
    assert cc[Cluster()] == pytest.approx(2.0)
    assert len(cc) == 3


def test_cluster_table_eq13():
    table = cluster_table(paper_model())
    cc = cluster_coefficients(paper_model())
    assert cc[Cluster.parse("y*sign(dx1)*sign(dy)")] == pytest.approx(-0.2749)
    lines = table.splitlines()
    assert len(lines) == 2 + 6
    assert "Σ_{y sign(dx1) sign(dy)}" in table and "-0.2749" in table
    assert "\\Sigma_{y}" in cluster_table(paper_model(), latex=True)
    assert "y[k-1]*sign(dx1[k-1])*sign(dy[k-1])" in table


# ------------------------------------------------------------------ stability interval


def test_eq13_stability_intervals_reproduce_paper():
    si = stability_interval(paper_model())
    assert si[1].method == "exact" and si[-1].method == "exact"
    assert si[1].lower == pytest.approx(-1.8687, abs=1e-3)
    assert si[1].upper == pytest.approx(4.1498, abs=1e-3)
    assert si[-1].lower == pytest.approx(-6.3402, abs=1e-3)
    assert si[-1].upper == pytest.approx(2.8551, abs=1e-3)
    assert len(si[1].intervals) == 1
    # x̄3 = ±1 lies inside: the paper's "stable in the region of interest"
    assert si[1].contains(1.0) and si[1].contains(-1.0) and not si[1].contains(4.2)
    assert "loading" in str(si[1])


def test_stability_interval_unbounded_and_empty():
    m = textbook_model()
    full = stability_interval(m, free="sign(dx1)", regime=1)[1]
    assert full.intervals == ((-math.inf, math.inf),)
    unstable = PolynomialNARX(["y[k-1]", "sign(dx1[k-1])"], [1.5, 0.3])
    empty = stability_interval(unstable, free=sign_dinput(1), regime=-1)[-1]
    assert empty.is_empty
    with pytest.raises(ValueError):
        _ = empty.lower


def test_stability_interval_in_an_input_needs_x_bar_only_when_used():
    m = PolynomialNARX(
        ["y[k-1]", "y[k-1]*x1[k-1]", "x1[k-1]", "sign(dx1[k-1])"], [0.5, 0.4, 0.2, 0.1]
    )
    si = stability_interval(m, free="x1", regime=1)[1]
    # a(x̄) = 0.5 + 0.4 x̄: |a| < 1 ⇔ −3.75 < x̄ < 1.25
    assert si.intervals[0] == pytest.approx((-3.75, 1.25))
    with pytest.raises(InputError, match="x_bar"):
        stability_interval(m, free="sign(dx1)")
    si2 = stability_interval(m, free="sign(dx1)", x_bar=2.0)
    assert si2[1].is_empty  # a = 0.5 + 0.8 = 1.3 whatever sign(Δx) is


def test_stability_interval_numerical_quadratic():
    # ȳ² − 5ȳ + 2·0.5 + 3f = 0 → stable root ȳ = (5 − √(21 − 12f))/2,
    # a = 0.5 + 0.2ȳ = 1 − 0.1√(21 − 12f): stable for −31.583 < f < 1.75
    si = stability_interval(quadratic_model(), free="sign(dx1)", regime=1, x_bar=0.5)[1]
    assert si.method == "numerical"
    assert si.lower == pytest.approx((21 - 400) / 12, abs=1e-6)
    assert si.upper == pytest.approx(1.75, abs=1e-6)


# -------------------------------------------------------------------------- equilibria


@pytest.mark.parametrize("x_bar", [-1.5, 0.0, 0.7, 3.0])
def test_textbook_equilibria(x_bar):
    m = textbook_model()
    (up,) = equilibria(m, x_bar, regime=+1)
    (down,) = equilibria(m, x_bar, regime=-1)
    assert up.y == pytest.approx(x_bar + 2) and down.y == pytest.approx(x_bar - 2)
    assert up.stable and down.stable
    assert up.derivative == pytest.approx(0.8) and down.spectral_radius == pytest.approx(0.8)


def test_equilibrium_polynomial_textbook():
    # loading at x̄ = 1: P(ȳ) = 0.8ȳ + 0.4 + 0.2 − ȳ
    np.testing.assert_allclose(equilibrium_polynomial(textbook_model(), 1.0, 1), [-0.2, 0.6])


def test_quadratic_steady_state_both_roots():
    m = quadratic_model()
    # loading, x̄ = 0.5: ȳ² − 5ȳ + 4 = 0 → 1 (a = 0.7, stable) and 4 (a = 1.3, unstable)
    eq = equilibria(m, 0.5, regime=1)
    assert [e.y for e in eq] == pytest.approx([1.0, 4.0])
    assert [e.derivative for e in eq] == pytest.approx([0.7, 1.3])
    assert [e.stable for e in eq] == [True, False]
    np.testing.assert_allclose(equilibrium_polynomial(m, 0.5, 1), [0.1, -0.5, 0.4])
    # unloading: ȳ² − 5ȳ − 2 = 0 → (5 ± √33)/2
    eq = equilibria(m, 0.5, regime=-1)
    roots = [(5 - math.sqrt(33)) / 2, (5 + math.sqrt(33)) / 2]
    assert [e.y for e in eq] == pytest.approx(roots)
    assert [e.derivative for e in eq] == pytest.approx([0.5 + 0.2 * r for r in roots])
    assert [e.stable for e in eq] == [True, False]
    # no real root past the fold: 25 − 40(0.2 x̄ + 0.3) < 0 for x̄ = 3
    assert equilibria(m, 3.0, regime=1) == []


def test_second_order_uses_characteristic_polynomial():
    # z² − 1.2 z + 0.5: complex roots of modulus √0.5 → stable although a1 = 1.2 > 1
    (e,) = equilibria(second_order(1.2, -0.5), 1.0, regime=1)
    assert e.jacobian == pytest.approx((1.2, -0.5))
    assert e.spectral_radius == pytest.approx(math.sqrt(0.5))
    assert e.stable
    # z² − 0.6 z − 0.5: |a_i| < 1 each, but a root (0.6 + √2.36)/2 ≈ 1.068 is outside
    (e,) = equilibria(second_order(0.6, 0.5), 1.0, regime=1)
    assert e.spectral_radius == pytest.approx((0.6 + math.sqrt(2.36)) / 2)
    assert not e.stable
    # and the equilibrium value itself: ȳ (1 − a1 − a2) = 0.2 x̄ + 0.1 φ
    (e,) = equilibria(second_order(0.5, 0.3), 1.0, regime=-1)
    assert e.y == pytest.approx((0.2 - 0.1) / 0.2)


def test_second_order_equilibrium_matches_free_run():
    m = second_order(1.2, -0.5)
    # a slow ramp keeps φ = +1; y settles near the loading equilibrium of the end point
    x = np.linspace(0.0, 1.0, 20000)
    y = m.free_run(x)
    (e,) = equilibria(m, x[-1], regime=1)
    assert y[-1] == pytest.approx(e.y, abs=2e-3)


def test_sign_output_terms_checked_against_root_sign():
    # y = 0.5 y + 0.3 sign(y) + 0.1 sign(Δx): ȳ = 0.8 (sign +) and ȳ = −0.4 (sign −)
    m = PolynomialNARX(["y[k-1]", "sign(y[k-1])", "sign(dx1[k-1])"], [0.5, 0.3, 0.1])
    eq = equilibria(m, 0.0, regime=1)
    assert [e.y for e in eq] == pytest.approx([-0.4, 0.8])
    assert all(e.stable for e in eq)
    with pytest.raises(InputError, match="output_sign"):
        equilibrium_polynomial(m, 0.0, 1)
    np.testing.assert_allclose(equilibrium_polynomial(m, 0.0, 1, output_sign=-1), [-0.5, -0.2])
    # sign(ȳ) = 0: P(ȳ) = 0.5ȳ + 0.1 − ȳ, whose root −0.2 is not of sign 0 (not kept above)
    np.testing.assert_allclose(equilibrium_polynomial(m, 0.0, 1, output_sign=0), [-0.5, 0.1])


def test_output_direction_options():
    m = paper_model()
    follow = equilibria(m, 0.0, regime=1)[0].y
    fixed = equilibria(m, 0.0, regime=1, output_direction=1.0)[0].y
    opposite = equilibria(m, 0.0, regime=1, output_direction="opposite")[0].y
    assert follow == pytest.approx(fixed)
    # hand: F = 0.379y + 0.2166 + 0.4874 s − 0.0574 y s − 0.2749 y s with s = +1 and −1
    assert follow == pytest.approx((0.2166 + 0.4874) / (1 - 0.379 + 0.0574 + 0.2749))
    assert opposite == pytest.approx((0.2166 - 0.4874) / (1 - 0.379 - 0.0574 - 0.2749))


def test_multi_input_model_choose_input():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]", "x2[k-1]", "sign(dx2[k-1])"], [0.5, 0.2, 0.1, 0.3])
    (e,) = equilibria(m, 0.4, regime=-1, input=2, held={1: 1.0})
    assert e.y == pytest.approx((0.2 * 1.0 + 0.1 * 0.4 - 0.3) / 0.5)
    (e,) = equilibria(m, [1.0, 0.4], regime={2: 1})
    assert e.y == pytest.approx((0.2 + 0.04 + 0.3) / 0.5)
    bs = bounding_structure(m, (-1, 1), n=5, input=2, held={1: 1.0})
    np.testing.assert_allclose(bs.loading[:, 0], (0.2 + 0.1 * bs.x + 0.3) / 0.5)
    np.testing.assert_allclose(bs.unloading[:, 0], (0.2 + 0.1 * bs.x - 0.3) / 0.5)
    assert hysteresis_check(m, (-1, 1), input=2, held={1: 1.0}, period=200).verdict
    v1 = hysteresis_check(m, (-1, 1), input=1, period=200)
    assert not v1.verdict
    assert any("no term contains sign(Δx1)" in r for r in v1.reasons)


# ----------------------------------------------------------------- bounding structure


def test_bounding_structure_textbook_and_quadratic():
    bs = bounding_structure(textbook_model(), (-3.0, 3.0), n=31)
    np.testing.assert_allclose(bs.loading[:, 0], bs.x + 2)
    np.testing.assert_allclose(bs.unloading[:, 0], bs.x - 2)
    assert bs.loading.shape == (31, 1)
    q = bounding_structure(quadratic_model(), (0.0, 3.0), n=31)
    fold = (25 / 40 - 0.3) / 0.2  # loading has real roots only for x̄ ≤ 1.625
    assert np.all(np.isfinite(q.loading[q.x < fold - 1e-9, 0]))
    assert np.all(np.isnan(q.loading[q.x > fold + 1e-9, 0]))


def test_eq13_slow_loop_lies_on_bounding_structure():
    v = hysteresis_check(paper_model(), (-2.0, 2.0), period=4000)
    assert v.verdict
    bs = v.structure
    half = v.x_sim.size // 2
    # rising half, away from the reversal transient: y on the loading branch
    xr, yr = v.x_sim[:half], v.y_sim[:half]
    sel = (xr > -1.0) & (xr < 1.8)
    np.testing.assert_allclose(yr[sel], np.interp(xr[sel], bs.x, bs.loading[:, 0]), atol=0.01)
    xf, yf = v.x_sim[half:], v.y_sim[half:]
    sel = (xf < 1.0) & (xf > -1.8)
    np.testing.assert_allclose(yf[sel], np.interp(xf[sel], bs.x, bs.unloading[:, 0]), atol=0.01)
    # the loop area approaches the area between the branches
    assert v.loop_area == pytest.approx(v.bounding_area, rel=0.05)
    assert v.loop_area_signed < 0  # clockwise: loading branch above
    assert any("depends on the regime" in r for r in v.reasons)
    assert "HOLDS" in str(v)


def test_textbook_verdict():
    v = hysteresis_check(textbook_model(), (-2.0, 2.0), period=2000)
    assert v.verdict
    assert v.bounding_area == pytest.approx(16.0)
    assert v.loop_area == pytest.approx(16.0, rel=0.05)


def test_model_without_sign_terms_cannot_show_hysteresis():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]"], [0.5, 0.3])
    v = hysteresis_check(m, (-1.0, 1.0), period=4000)
    assert not v.verdict
    assert any(
        "no term contains sign(Δx1)" in r and "cannot show rate-independent hysteresis" in r
        for r in v.reasons
    )
    assert any("does not depend on the regime" in r for r in v.reasons)
    assert v.loop_area < 0.01  # only a tiny rate-dependent loop at this slow rate


def test_unstable_model_verdict_false():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]", "sign(dx1[k-1])"], [1.2, 0.3, 0.2])
    v = hysteresis_check(m, (-1.0, 1.0), n=11, period=100)
    assert not v.verdict
    assert any("no real stable equilibrium at 11 of 11" in r for r in v.reasons)
    assert v.loop_area is None
    assert any("diverged" in r for r in v.reasons)


def test_plot_returns_axes_without_pyplot():
    bs = bounding_structure(paper_model(), (-2.0, 2.0), n=21)
    loop = (np.array([-1.0, 1.0, -1.0]), np.array([0.0, 1.0, -1.0]))
    ax = bs.plot(loops=[loop], loop_labels=["simulated"])
    labels = [line.get_label() for line in ax.get_lines()]
    assert "simulated" in labels and "H: loading (φ = +1)" in labels
    assert "normalised" in ax.get_xlabel() and "normalised" in ax.get_ylabel()


def test_module_imports_without_matplotlib():
    code = "import sys, hystnarx.analysis; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("rng", [(2.0, -2.0), (1.0, 1.0), (float("nan"), 1.0), (0.0,), "ab"])
def test_bad_x_range(rng):
    with pytest.raises(InputError, match="x_range"):
        bounding_structure(paper_model(), rng)
    with pytest.raises(InputError, match="x_range"):
        hysteresis_check(paper_model(), rng)


@pytest.mark.parametrize("regime", [0, 2, 0.5, True, "loading", {1: 3}, {5: 1}])
def test_bad_regime(regime):
    with pytest.raises(InputError, match="regime"):
        equilibria(paper_model(), 0.0, regime=regime)


def test_bad_free_variable_and_others():
    with pytest.raises(InputError, match="no term containing sign\\(dy\\)"):
        stability_interval(textbook_model())  # default free sign(dy) is absent
    with pytest.raises(InputError, match="free"):
        stability_interval(paper_model(), free="y")
    with pytest.raises(InputError, match="regime"):
        stability_interval(paper_model(), regime=(1, 0))
    with pytest.raises(InputError, match="x_bar"):
        equilibria(paper_model(), float("nan"))
    with pytest.raises(InputError, match="x_bar"):
        equilibria(paper_model(), [0.0, 1.0])
    with pytest.raises(InputError, match="input"):
        equilibria(paper_model(), 0.0, input=2)
    with pytest.raises(InputError, match="output_direction"):
        equilibria(paper_model(), 0.0, output_direction="up")
    assert stability_interval(paper_model(), free=SIGN_DOUTPUT, regime=1)[1].contains(0.0)
