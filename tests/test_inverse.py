"""Tests of hystnarx.inverse: derivation, compensation accuracy, guards and validation."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from hystnarx.errors import InputError, NotInvertibleError
from hystnarx.inverse import InverseCompensator, InverseFlag, derive_inverse
from hystnarx.narx.model import PolynomialNARX, paper_model
from hystnarx.narx.terms import parse_term


def entry_ramp() -> np.ndarray:
    """A rising reference that eq. 13 can follow exactly (see docs/inverse.md).

    Eq. 13's loading branch (s = +1, sign(Δy) = +1) needs a jump of ≈ 0.7 to be entered
    from rest, and rising increments that do not shrink faster than 0.0467 per sample.
    """
    return np.concatenate([[0.0, 0.05, 0.8], 0.8 + 0.04 * np.arange(1, 60)])


def ccw_model() -> PolynomialNARX:
    """Eq. 13 with the sign(Δx) coefficient negated: a counter-clockwise (play-like) loop."""
    m = paper_model()
    coef = m.coefficients * np.array([1, 1, -1, 1, 1, 1])
    return PolynomialNARX([str(t) for t in m.terms], coef)


def example8(a=0.6, b=0.3, c=0.8, d=-0.2) -> PolynomialNARX:
    """Eq. 11: y_k = a y + b sign(x2) + c x2 x1 + d sign(x2) x2 y, all at k-1."""
    return PolynomialNARX(
        ["y[k-1]", "sign(x2[k-1])", "x2[k-1]*x1[k-1]", "sign(x2[k-1])*x2[k-1]*y[k-1]"],
        [a, b, c, d],
    )


def tracking_error(model, reference, **kw):
    comp = InverseCompensator(model, **kw)
    u = comp.compensate(reference)
    y = model.as_plant(y_initial=[reference[0]]).simulate(u)
    return y - reference, comp


def closed_measured(model, reference, **kw):
    """Online loop with the measured output fed back (output_source='measured')."""
    comp = InverseCompensator(model, output_source="measured", **kw)
    plant = model.as_plant(y_initial=[reference[0]])
    yk = plant.reset()
    comp.reset(reference[0])
    n = len(reference)
    y = np.empty(n)
    for k in range(n):
        y[k] = yk
        yk = plant.step(comp.step(reference[min(k + 1, n - 1)], y=yk))
    return y - reference


# ------------------------------------------------------------------------- derivation


def test_eq16_law_is_derived_from_eq13():
    law = derive_inverse(paper_model())
    assert law.lead == 1 and law.degree == 1 and law.has_increment_sign
    gain = law.coefficient_terms(1)
    assert gain == [(0.2721, parse_term("1"), 0, 0)]
    text = law.equation()
    assert text.startswith("x1[k] = (yref[k+1] - 0.3790*yref[k] - 0.2166*s[k]")
    assert text.split(",  where")[0].endswith(") / 0.2721")
    assert "+ 0.2749*yref[k]*sign(dyref[k])*s[k]" in text
    assert r"\frac{y_{\mathrm{ref},k+1}" in law.equation("latex")


def test_eq16_structure_strict():
    law = derive_inverse(paper_model())
    got = sorted((round(c, 6), str(t), ps) for c, t, ps, _ in law.coefficient_terms(0))
    want = sorted(
        [
            (0.379, "y[k]", 0),
            (0.2166, "1", 1),
            (0.4874, "sign(dy[k])", 0),
            (-0.0574, "y[k]*sign(dy[k])", 0),
            (-0.2749, "y[k]*sign(dy[k])", 1),
        ]
    )
    assert got == want


def test_example8_structure_equals_corrected_eq12():
    a, b, c, d = 0.6, 0.3, 0.8, -0.2
    law = derive_inverse(example8(a, b, c, d), "x1")
    sh = lambda s: parse_term(s).shifted(1)  # noqa: E731
    num = {(t, ps, pq): coef for coef, t, ps, pq in law.coefficient_terms(0)}
    assert num == {
        (sh("y[k-1]"), 0, 0): a,
        (sh("sign(x2[k-1])"), 0, 0): b,
        (sh("sign(x2[k-1])*x2[k-1]*y[k-1]"), 0, 0): d,  # eq. 12 as printed drops x2_k here
    }
    assert law.coefficient_terms(1) == [(c, sh("x2[k-1]"), 0, 0)]
    assert not law.has_increment_sign
    assert "/ (0.8000*x2[k])" in law.equation()


def test_example8_numeric_equals_corrected_eq12():
    a, b, c, d = 0.6, 0.3, 0.8, -0.2
    rng = np.random.default_rng(8)
    n = 200
    r = rng.normal(size=n)
    x2 = rng.uniform(0.2, 2.0, n) * rng.choice([-1.0, 1.0], n)
    comp = InverseCompensator(example8(a, b, c, d), input=1)
    u = comp.compensate(r, other_inputs=x2[:, None])
    r_next = np.concatenate([r[1:], [r[-1]]])
    sg = np.sign(x2)
    corrected = (r_next - a * r - b * sg - d * sg * x2 * r) / (c * x2)
    printed = (r_next - a * r - b * sg - d * sg * r) / (c * x2)
    np.testing.assert_allclose(u, corrected, rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(u - printed)) > 1e-2  # the typo of eq. 12 is not what we derive
    # the model driven by (u, x2) follows the reference
    y = example8(a, b, c, d).free_run(np.column_stack([u, x2]), y_initial=[r[0]])
    np.testing.assert_allclose(y[1:], r[1:], atol=1e-9)


def test_example8_guard_holds_previous_input():
    comp = InverseCompensator(example8(), input="x1", min_gain=1e-6, u0=0.25)
    comp.reset(0.0)
    u0 = comp.step(0.5, other_inputs=[1.0])
    assert comp.last_flag_ == InverseFlag.OK
    u1 = comp.step(0.4, other_inputs=[1e-9])  # velocity ≈ 0: c·x2 below min_gain
    assert comp.last_flag_ & InverseFlag.GUARDED
    assert u1 == u0
    assert np.isfinite(comp.step(0.3, other_inputs=[0.5]))


# ------------------------------------------------------------------- compensation accuracy


def test_eq13_consistent_tracks_exactly_previous_does_not():
    r = entry_ramp()
    e_cons, comp = tracking_error(paper_model(), r, sign_mode="consistent")
    assert np.max(np.abs(e_cons)) < 1e-9
    assert not comp.flags_.any()
    e_prev, comp_p = tracking_error(paper_model(), r, sign_mode="previous")
    assert np.max(np.abs(e_prev)) > 0.1  # the paper's s_k ≈ s_{k-1} is wrong at the entry
    assert (comp_p.flags_ & InverseFlag.INCONSISTENT).any()
    e_meas = closed_measured(paper_model(), r)
    assert np.max(np.abs(e_meas)) < 1e-9


def test_eq13_reversal_is_flagged_not_hidden():
    """Eq. 13's output jumps against a smooth reversal (s flips, +0.2166 → −0.2166)."""
    k = np.arange(800)
    r = 0.5 * np.sin(2 * np.pi * k / 400)
    _, comp = tracking_error(paper_model(), r)
    assert (comp.flags_ & InverseFlag.INCONSISTENT).any()


@pytest.mark.parametrize("name", ["sine", "staircase", "fig10a", "fig10b"])
def test_ccw_model_tracks_references_exactly(name):
    n = 1600
    k = np.arange(n)
    t = k / 800.0
    refs = {
        "sine": 0.5 * np.sin(2 * np.pi * k / 400),
        "staircase": np.repeat([0.0, 0.4, 0.2, 0.6, 0.1, -0.3, 0.0, 0.5], n // 8),
        "fig10a": (2 + 2 * np.sin(4 * np.pi * t)) / 8,
        "fig10b": (
            4 * np.sin(np.pi * t)
            + 1.2 * np.sin(4 * np.pi * t)
            + 1.5 * np.sin(8 * np.pi * t)
            + 0.8 * np.sin(6 * np.pi * t)
        )
        / 10,
    }
    r = refs[name]
    model = ccw_model()
    e_meas = closed_measured(model, r, u_min=-6.0, u_max=6.0)
    assert np.max(np.abs(e_meas)) < 1e-9
    if name != "staircase":  # reference mode: see test_reference_mode_fragile_on_flat
        e, comp = tracking_error(model, r, u_min=-6.0, u_max=6.0)
        assert np.max(np.abs(e)) < 1e-9
        assert not comp.flags_.any()
    e_prev, _ = tracking_error(model, r, sign_mode="previous", u_min=-6.0, u_max=6.0)
    assert np.max(np.abs(e_prev)) > 1e-3


def test_reference_mode_fragile_on_flat_reference():
    """On flat samples sign(Δy_ref) = 0 while the plant's sign(Δy) is ±1 from rounding."""
    r = np.repeat([0.0, 0.4, 0.2, 0.6], 200)
    e_ref, _ = tracking_error(ccw_model(), r)
    e_meas = closed_measured(ccw_model(), r)
    assert np.max(np.abs(e_meas)) < 1e-9
    assert np.max(np.abs(e_ref)) > 1e-3


def test_textbook_ccw_staircase_reference_mode():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]", "sign(dx1[k-1])"], [0.8, 0.2, -0.4])
    r = np.repeat([0.0, 0.5, 0.2, 0.9], 100)
    e, comp = tracking_error(m, r)
    assert np.max(np.abs(e)) < 1e-12
    assert not comp.flags_.any()


# ---------------------------------------------------------------------- powers and roots


def test_power2_picks_root_nearest_previous_input():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]^2", "x1[k-1]"], [0.5, 0.3, 0.1])
    k = np.arange(300)
    r = 0.5 + 0.3 * np.sin(2 * np.pi * k / 100)
    for u0, sign in [(2.0, 1.0), (-2.0, -1.0)]:
        comp = InverseCompensator(m, u0=u0)
        u = comp.compensate(r)
        assert np.all(np.sign(u) == sign)  # stays on the branch it started near
        y = m.as_plant(y_initial=[r[0]]).simulate(u)
        np.testing.assert_allclose(y, r, atol=1e-12)
        assert not comp.flags_.any()
    comp = InverseCompensator(m, u_min=0.0)  # only the positive root is admissible
    assert np.all(comp.compensate(r) >= 0.0)


def test_power2_without_real_root_is_flagged():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]^2", "x1[k-1]"], [0.5, 0.3, 0.1])
    comp = InverseCompensator(m)
    comp.reset(1.0)
    # 0.3 x² + 0.1 x = r_next − 0.5 ≥ −1/120 has no real root for r_next = 0.4
    u = comp.step(0.4)
    assert comp.last_flag_ & InverseFlag.CLIPPED
    assert u == pytest.approx(-1.0 / 6.0)  # vertex: least residual


def test_cubic_input_solved_through_polynomial_roots():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]^3", "x1[k-1]"], [0.5, 0.2, 0.1])
    r = np.sin(np.linspace(0, 6, 200))
    e, _ = tracking_error(m, r)
    assert np.max(np.abs(e)) < 1e-9
    assert derive_inverse(m).degree == 3
    assert "solved for x1[k]" in derive_inverse(m).equation()


# ------------------------------------------------------------- limits, batch and compiled


def test_saturation_and_rate_limit():
    r = entry_ramp()
    comp = InverseCompensator(paper_model(), u_min=-1.0, u_max=3.0, rate_limit=0.5, u0=0.0)
    u = comp.compensate(r)
    assert u.min() >= -1.0 and u.max() <= 3.0
    assert np.all(np.abs(np.diff(np.concatenate([[0.0], u]))) <= 0.5 + 1e-12)
    assert (comp.flags_ & InverseFlag.CLIPPED).any()


@pytest.mark.parametrize("mode", ["consistent", "previous"])
@pytest.mark.parametrize("source", ["reference", "measured"])
def test_batch_equals_step_bit_for_bit(mode, source):
    rng = np.random.default_rng(3)
    r = np.cumsum(rng.normal(scale=0.05, size=300))
    y = r + rng.normal(scale=0.01, size=300)
    comp = InverseCompensator(
        paper_model(), sign_mode=mode, output_source=source, u_min=-4, u_max=4, rate_limit=1.0
    )
    u_batch = comp.compensate(r, y=y if source == "measured" else None)
    flags = comp.flags_.copy()
    comp.reset(r[0])
    u_step, f_step = [], []
    for k in range(len(r)):
        u_step.append(comp.step(r[min(k + 1, len(r) - 1)], y=y[k]))
        f_step.append(int(comp.last_flag_))
    assert np.array_equal(u_batch, np.array(u_step))
    assert np.array_equal(flags, np.array(f_step, dtype=np.uint8))


@njit
def _drive(step, params, state, r_ahead, y):
    u = np.empty(r_ahead.shape[0])
    for k in range(r_ahead.shape[0]):
        u[k] = step(params, state, r_ahead[k], y[k])
    return u


def test_compiled_step_equals_python():
    rng = np.random.default_rng(5)
    r = np.cumsum(rng.normal(scale=0.05, size=200))
    comp = InverseCompensator(paper_model(), output_source="measured")
    y = r + 0.01
    u = comp.compensate(r, y=y)
    comp.reset(r[0])
    c = comp.compiled()
    u_c = _drive(c.step, c.params, c.state, np.concatenate([r[1:], [r[-1]]]), y)
    assert np.array_equal(u, u_c)
    assert c.state[c.flag_index] == comp.flags_[-1]


def test_compiled_needs_single_input():
    with pytest.raises(InputError, match="single-input"):
        InverseCompensator(example8()).compiled()


# ------------------------------------------------------------------------- validation


def test_input_absent_from_model():
    m = PolynomialNARX(["y[k-1]", "x2[k-1]"], [0.5, 0.2], n_inputs=2)
    with pytest.raises(NotInvertibleError, match="x1 does not appear"):
        derive_inverse(m, 1)


def test_input_only_through_sign_or_future_other_input():
    m = PolynomialNARX(["y[k-1]", "sign(dx1[k-1])", "x1[k-2]"], [0.5, 0.2, 0.1])
    with pytest.raises(NotInvertibleError, match="only through a sign"):
        derive_inverse(m)
    m2 = PolynomialNARX(["y[k-1]", "x1[k-2]", "x2[k-1]"], [0.5, 0.2, 0.1])
    with pytest.raises(NotInvertibleError, match="future values of x2"):
        derive_inverse(m2, 1)


@pytest.mark.parametrize("bad", ["x3", 0, "u", 2.5, True])
def test_input_not_in_model(bad):
    with pytest.raises(InputError, match="input"):
        derive_inverse(paper_model(), bad)


def test_bad_references_and_options():
    comp = InverseCompensator(paper_model())
    with pytest.raises(InputError, match="reference: contains NaN at sample 2"):
        comp.compensate([0.0, 0.1, np.nan, 0.3])
    with pytest.raises(InputError, match="reference: needs at least 2 samples"):
        comp.compensate([0.1])
    with pytest.raises(InputError, match="r_next"):
        comp.step(float("nan"))
    with pytest.raises(InputError, match="sign_mode"):
        InverseCompensator(paper_model(), sign_mode="exact")
    with pytest.raises(InputError, match="u0"):
        InverseCompensator(paper_model(), u_min=0.0, u_max=1.0, u0=2.0)
    meas = InverseCompensator(paper_model(), output_source="measured")
    with pytest.raises(InputError, match="y:"):
        meas.step(0.1)
    with pytest.raises(InputError, match="y: contains NaN"):
        meas.compensate([0.0, 0.1], y=[0.0, np.nan])
    with pytest.raises(InputError, match="other_inputs"):
        InverseCompensator(example8()).step(0.1)


def _measured_with_flags(model, r, **kw):
    comp = InverseCompensator(model, output_source="measured", **kw)
    plant = model.as_plant(y_initial=[r[0]] * model.start)
    yk = plant.reset()
    comp.reset(r[0])
    n = len(r)
    y, flags = np.empty(n), np.empty(n, dtype=int)
    for k in range(n):
        y[k] = yk
        yk = plant.step(comp.step(r[min(k + 1, n - 1)], y=yk))
        flags[k] = comp.last_flag_
    return y, flags


@pytest.mark.parametrize(
    "model",
    [
        paper_model(),
        PolynomialNARX(["y[k-1]", "x1[k-1]", "sign(x1[k-1])"], [0.5, 0.3, 0.2]),
        PolynomialNARX(
            ["y[k-1]", "x1[k-1]", "sign(x1[k-1])*sign(dx1[k-1])", "x1[k-2]"], [0.5, 0.3, -0.1, 0.05]
        ),
    ],
    ids=["eq13", "sign_x", "sign_x_times_sign_dx"],
)
def test_unflagged_samples_are_exact_flagged_ones_are_not_hidden(model):
    """Measured mode: an OK flag at k means y_{k+1} = y_ref,k+1; errors only where flagged."""
    k = np.arange(1200)
    r = 1.2 * np.sin(2 * np.pi * k / 300) + 0.3 * np.sin(2 * np.pi * k / 47)
    y, flags = _measured_with_flags(model, r, u_min=-20, u_max=20)
    ok = np.nonzero(flags[:-1] == 0)[0]
    assert ok.size > 100
    np.testing.assert_allclose(y[ok + 1], r[ok + 1], atol=1e-9)
    bad = np.nonzero(np.abs(y[1:] - r[1:]) > 1e-9)[0]
    assert np.all(flags[bad] != 0)


def test_sign_of_input_previous_mode_uses_last_sign():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]", "sign(x1[k-1])"], [0.5, 0.3, 0.2])
    law = derive_inverse(m, sign_mode="previous")
    assert law.has_input_sign and not law.has_increment_sign
    assert "q[k] = sign(x1[k]) ≈ previous" in law.equation()
    comp = InverseCompensator(m, sign_mode="previous", u0=1.0)
    comp.reset(0.0)
    u = comp.step(0.5)  # q ≈ sign(u0) = +1: u = (0.5 - 0.2) / 0.3
    assert u == pytest.approx(1.0)
    u = comp.step(-0.6)  # still q = +1 assumed: u = (-0.6 - 0.25 - 0.2) / 0.3 < 0
    assert u == pytest.approx(-3.5)
    assert comp.last_flag_ & InverseFlag.INCONSISTENT


def test_lead_two_alignment():
    """x1 enters at lag 2: u[k] aims at reference[k+2]; the law reads y_ref,k+1 too."""
    m = PolynomialNARX(["y[k-2]", "x1[k-2]", "x1[k-3]*y[k-1]"], [0.5, 0.3, 0.1])
    law = derive_inverse(m)
    assert law.lead == 2
    assert law.equation() == (
        "x1[k] = (yref[k+2] - 0.5000*yref[k] - 0.1000*yref[k+1]*x1[k-1]) / 0.3000"
    )
    k = np.arange(400)
    r = np.where(k < 2, 0.0, np.sin(2 * np.pi * k / 80))
    comp = InverseCompensator(m)
    u = comp.compensate(r)
    y = m.as_plant(y_initial=[0.0, 0.0, 0.0]).simulate(u)
    np.testing.assert_allclose(y, r, atol=1e-12)
    with pytest.raises(InputError, match="needs at least 3 samples"):
        comp.compensate([0.0, 0.1])


def test_lead_zero_direct_feedthrough():
    m = PolynomialNARX(["y[k-1]", "x1[k]", "sign(dx1[k])"], [0.5, 0.3, -0.1])
    law = derive_inverse(m)
    assert law.lead == 0
    assert law.equation().startswith("x1[k] = (yref[k] - 0.5000*yref[k-1] + 0.1000*s[k])")
    r = np.sin(np.linspace(0.0, 9.0, 300))
    comp = InverseCompensator(m)
    u = comp.compensate(r)
    y = m.free_run(u, y_initial=[r[0]])
    np.testing.assert_allclose(y[1:], r[1:], atol=1e-12)


def test_consistent_but_saturated_sample_is_clipped_not_inconsistent():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]", "sign(dx1[k-1])"], [0.8, 0.2, -0.4])
    comp = InverseCompensator(m, u_max=5.0)
    comp.reset(0.0)
    comp.step(0.0)
    u = comp.step(1.0)  # needs x = (1 + 0.4) / 0.2 = 7 on the loading branch
    assert u == 5.0  # clipped loading branch: y = 0.6 beats a tiny decrease (y = 0.4)
    assert comp.last_flag_ == InverseFlag.CLIPPED
    comp = InverseCompensator(m, u_max=3.0)
    comp.reset(0.0)
    comp.step(0.0)
    u = comp.step(1.0)  # at 3 the loading branch gives y = 0.2: the unloading side wins
    assert -1e-9 < u < 0.0
    assert comp.last_flag_ & InverseFlag.INCONSISTENT
