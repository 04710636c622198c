"""Hysteresis-operator signals ``bw(y[k-j]; g, h)``: the operator, the kernels that carry its
state, refinement through it, the search's operator set, and the clear refusals elsewhere."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hystnarx.analysis import bounding_structure, hysteresis_check
from hystnarx.errors import InputError, TermSyntaxError
from hystnarx.inverse import InverseCompensator
from hystnarx.inverse.law import derive_inverse
from hystnarx.narx.identification import identify
from hystnarx.narx.lowered import bouc_wen_step, signal_matrix
from hystnarx.narx.model import NARXPlant, PolynomialNARX
from hystnarx.narx.online import OnlineNARX
from hystnarx.narx.refine import refine_free_run
from hystnarx.narx.search import bouc_wen_operator_set, structure_search
from hystnarx.narx.terms import bouc_wen_output, parse_term

TERMS = ["y[k-1]", "y[k-2]", "x1[k-1]", "bw(y[k-1];0.5,-0.8)", "bw(y[k-1];2.0,0.5)"]
THETA = np.array([1.2, -0.4, 0.15, 0.05, -0.08])


def _reference_step(w: float, dy: float, g: float, h: float, n: int = 20000) -> float:
    """``dw/dy = 1 − (g sign(dy) + h sign(w)) w`` by RK4 on ``n`` substeps (the definition)."""
    s = math.copysign(1.0, dy)
    f = lambda v: 1.0 - (g * s + h * (1.0 if v >= 0 else -1.0)) * v  # noqa: E731
    step = dy / n
    for _ in range(n):
        k1 = f(w)
        k2 = f(w + 0.5 * step * k1)
        k3 = f(w + 0.5 * step * k2)
        k4 = f(w + step * k3)
        w += step * (k1 + 2 * k2 + 2 * k3 + k4) / 6
    return w


def test_operator_step_is_the_exact_solution_of_its_law():
    rng = np.random.default_rng(3)
    for _ in range(200):
        g, h = rng.uniform(0.1, 3.0), rng.uniform(-3.0, 3.0)
        w, dy = rng.uniform(-0.6, 0.6), rng.uniform(-1.0, 1.0)
        want = _reference_step(w, dy, g, h)
        assert bouc_wen_step(w, dy, g, h) == pytest.approx(want, abs=1e-6), (w, dy, g, h)
    assert bouc_wen_step(0.3, 0.0, 1.0, 1.0) == 0.3
    # from w = 0 downwards the step follows the w < 0 branch
    assert bouc_wen_step(0.0, -0.5, 1.0, 2.0) == pytest.approx(_reference_step(0.0, -0.5, 1.0, 2.0))


def test_operator_is_rate_independent_and_saturates():
    y = np.concatenate([np.linspace(0, 3, 31), np.linspace(3, -3, 61)])
    fine = np.interp(np.linspace(0, 91, 9101), np.arange(92), y)
    coarse_w = fine_w = 0.0
    for k in range(1, len(y)):
        coarse_w = bouc_wen_step(coarse_w, y[k] - y[k - 1], 1.0, 0.5)
    for k in range(1, len(fine)):
        fine_w = bouc_wen_step(fine_w, fine[k] - fine[k - 1], 1.0, 0.5)
    assert coarse_w == pytest.approx(fine_w, rel=1e-9)  # the same path, any sampling
    assert coarse_w == pytest.approx(-1 / 1.5, rel=1e-3)  # the loading branch's 1/(g + h)


def test_text_json_and_printout_round_trip(tmp_path):
    t = parse_term("x1[k-2]*bw(y[k-1];300.0,-1000.0)")
    assert str(t) == "x1[k-2]*bw(y[k-1];300.0,-1000.0)" and parse_term(str(t)) == t
    assert "operatorname{bw}" in t.latex()
    assert str(t.cluster) == "x1*bw(y;300.0,-1000.0)"
    m = PolynomialNARX(TERMS, THETA)
    assert m.has_operators and "bw(y[k-1];0.5,-0.8)" in str(m)
    m.save(tmp_path / "m.json")
    back = PolynomialNARX.load(tmp_path / "m.json")
    x = np.sin(np.linspace(0, 30, 600))
    assert np.array_equal(back.free_run(x), m.free_run(x))


@pytest.mark.parametrize(
    "bad, fragment",
    [("bw(y[k-1];a,1)", "two finite numbers"), ("bw(y[k-1];1,inf)", "two finite numbers"),
     ("bw(y[k];1,1)", "implicit"), ("bw(x1[k-1];1,1)", "cannot read")],
)
def test_bad_operator_terms_raise(bad, fragment):
    with pytest.raises(TermSyntaxError, match=fragment):
        parse_term(bad)


def test_operator_signal_checks_its_shape():
    with pytest.raises(InputError, match="shape"):
        bouc_wen_output("a", 1)
    with pytest.raises(InputError, match="shape"):
        bouc_wen_output(1.0, math.nan)


def _random_model(rng):
    g = rng.uniform(0.2, 2.0, 2).tolist()
    h = rng.uniform(-1.5, 1.5, 2).tolist()
    terms = ["y[k-1]", "y[k-2]", "x1[k-1]", f"bw(y[k-1];{g[0]!r},{h[0]!r})",
             f"bw(y[k-2];{g[1]!r},{h[1]!r})*x1[k-1]"]
    theta = [rng.uniform(0.3, 0.9), rng.uniform(-0.3, 0.0), rng.uniform(0.1, 0.5),
             rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1)]
    return PolynomialNARX(terms, theta)


def test_free_run_one_step_and_n_step_agree_over_random_models():
    """The operator rows written by the simulation equal those filled from a measured
    output: predicting a free-run output one step ahead reproduces it, and so does an
    n-step prediction of any horizon."""
    rng = np.random.default_rng(11)
    ran = 0
    for _ in range(40):
        m = _random_model(rng)
        x = rng.uniform(-1, 1, 400)
        y = m.free_run(x, on_divergence="flag")
        if m.last_divergence_ is not None:
            continue
        ran += 1
        assert np.all(np.isfinite(y))
        np.testing.assert_allclose(m.predict(x, y), y, rtol=0, atol=1e-12)
        for horizon in (1, 7, 1000):
            np.testing.assert_allclose(m.predict_n_steps(x, y, horizon), y, rtol=0, atol=1e-12)
    assert ran >= 30


def test_frols_selects_the_true_operator_among_candidates():
    """Identification fills the operator rows from the measured output: FROLS picks the
    true terms out of a bank of operators and least squares recovers θ."""
    rng = np.random.default_rng(2)
    true = PolynomialNARX(TERMS, THETA)
    x = rng.uniform(-1, 1, 4000)
    y = true.free_run(x)
    decoys = [f"bw(y[k-1];{g!r},{h!r})" for g in (0.5, 2.0) for h in (-2.0, 2.0)]
    model = identify(x, y, terms=TERMS + decoys + ["x1[k-2]", "y[k-3]"])
    assert sorted(map(str, model.terms)) == sorted(TERMS)
    np.testing.assert_allclose(
        [model.coefficient(t) for t in TERMS], THETA, rtol=1e-8, atol=1e-10)


def test_divergence_is_detected_with_operators():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]", "bw(y[k-1];0.3,-5.0)"], [1.0, 1.0, 1.0])
    y = m.free_run(np.ones(2000), on_divergence="flag")
    assert m.last_divergence_ is not None and np.isnan(y[-1])


def test_refinement_through_operator_states_recovers_the_model():
    rng = np.random.default_rng(5)
    true = PolynomialNARX(TERMS, THETA)
    x = rng.uniform(-1, 1, 3000)
    y = true.free_run(x)
    start = PolynomialNARX(TERMS, THETA * (1 + 0.05 * rng.standard_normal(THETA.size)))
    refined, info = refine_free_run(start, x, y, max_nfev=50)
    assert info.rms_final < 1e-3 * info.rms_initial
    np.testing.assert_allclose(refined.coefficients, THETA, rtol=1e-4)


def test_operator_set_is_scaled_and_checked():
    terms = bouc_wen_operator_set(0.01, delay=2, y_lags=2, x_lags=1, g=(1.0,), h=(-2.0, 0.5))
    assert terms == ["y[k-1]", "y[k-2]", "x1[k-2]", "bw(y[k-1];100.0,-200.0)",
                     "bw(y[k-1];100.0,50.0)"]
    assert len(bouc_wen_operator_set(1.0)) == 6 + 18
    with pytest.raises(InputError, match="y_scale"):
        bouc_wen_operator_set(0.0)
    with pytest.raises(InputError, match="h"):
        bouc_wen_operator_set(1.0, h=())


def test_search_selects_the_operator_set_on_a_plant_with_an_operator_state():
    """Data from a mass–spring–Bouc–Wen-like recursion (an operator of the output fed back):
    the operator set wins on the held-out part over polynomial sign-signal grids."""
    rng = np.random.default_rng(8)
    plant = PolynomialNARX(["y[k-1]", "y[k-2]", "x1[k-1]", "bw(y[k-1];1.7,-1.1)"],
                           [1.6, -0.7, 0.1, -0.12])
    x = [rng.uniform(-1, 1, 3000) for _ in range(2)]
    y = [plant.free_run(xi) for xi in x]
    scale = float(np.std(np.concatenate(y)))
    res = structure_search(
        x, y, degrees=(1, 2), y_lags=(2,), x_lags=(2,), sign_sets=(("dy",),),
        term_sets={"operators": bouc_wen_operator_set(scale, y_lags=2, x_lags=2)},
        term_set_criteria=("all",), refine=True, refine_options={"max_nfev": 30},
        validation_fraction=0.25, n_workers=1, progress=False,
    )
    assert res.best_["name"].startswith("operators")
    assert res.best_["nrmse"] < 0.1 * min(r["nrmse"] for r in res.rows
                                          if not r["name"].startswith("operators"))


# a bounded operator model (g + h > 0 on both operators: the loading branches saturate)
BOUNDED = ["y[k-1]", "y[k-2]", "x1[k-1]", "bw(y[k-1];0.5,0.3)", "bw(y[k-2];2.0,0.5)"]
BOUNDED_THETA = np.array([1.2, -0.4, 0.15, 0.05, -0.08])


def _reference(n=3000):
    t = np.arange(n)
    return 0.8 * np.sin(2 * np.pi * t / 400) + 0.3 * np.sin(2 * np.pi * t / 97)


def test_inverse_of_an_operator_model_tracks_the_model_exactly():
    """The law reads the operators of the reference path (eq. 16 with w from yref): the
    model driven by its own inverse follows the reference to rounding."""
    m = PolynomialNARX(BOUNDED, BOUNDED_THETA)
    law = derive_inverse(m)
    assert "bw(yref[k];0.5,0.3)" in law.equation() and "bw(yref[k-1];2.0,0.5)" in law.equation()
    r = _reference()
    comp = InverseCompensator(m, u_min=-50, u_max=50)
    assert comp.invertibility_.ok, str(comp.invertibility_)
    u = comp.compensate(r)
    y = m.free_run(u, r[: m.start])
    assert np.max(np.abs(y - r)) < 1e-12
    comp.reset(r[0])
    assert np.array_equal([comp.step(v) for v in r[1:]], u[:-1])


def test_inverse_in_measured_mode_reads_the_operators_of_the_measured_output():
    m = PolynomialNARX(BOUNDED, BOUNDED_THETA)
    rng = np.random.default_rng(4)
    r = _reference(1500)
    y = r + 0.05 * rng.standard_normal(r.size)
    comp = InverseCompensator(m, u_min=-1e3, u_max=1e3, output_source="measured",
                              on_not_invertible="ignore")
    u = comp.compensate(r, y=y)
    shapes = np.array([[0.5, 0.3], [2.0, 0.5]])
    w = signal_matrix(y, np.zeros((y.size, 1)), shapes)[:, -2:]  # operators of the measured y
    k = np.arange(2, r.size - 1)
    a1, a2, b, c1, c2 = BOUNDED_THETA
    want = (r[k + 1] - a1 * y[k] - a2 * y[k - 1] - c1 * w[k, 0] - c2 * w[k - 1, 1]) / b
    np.testing.assert_allclose(u[k], want, rtol=1e-10, atol=1e-9)


def test_a_model_with_operators_runs_as_a_plant_bit_for_bit():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]", "bw(y[k-1];0.5,0.3)", "x1[k-1]*bw(y[k-1];2.0,0.5)"],
                       [0.8, 0.15, 0.05, -0.08])
    u = np.random.default_rng(0).uniform(-1, 1, 500)
    for y0 in (0.0, 0.4):
        plant = NARXPlant(m, [y0])
        np.testing.assert_array_equal(plant.simulate(u), m.free_run(u, [y0]))
        online = [plant.reset()] + [plant.step(v) for v in u[:-1]]
        np.testing.assert_array_equal(online, m.free_run(u, [y0]))


def test_the_rest_of_the_library_refuses_operator_models_clearly():
    m = PolynomialNARX(TERMS, THETA)
    for call in (lambda: bounding_structure(m, (-1, 1)), lambda: hysteresis_check(m, (-1, 1)),
                 lambda: OnlineNARX(m)):
        with pytest.raises(InputError, match="hysteresis-operator signals"):
            call()


def test_cli_analyze_refuses_an_operator_model_in_one_line(tmp_path, capsys):
    from hystnarx.cli import main

    PolynomialNARX(TERMS, THETA).save(tmp_path / "m.json")
    assert main(["analyze", str(tmp_path / "m.json"), "--x-range", "-1", "1"]) == 2
    out = capsys.readouterr()
    assert out.out == ""
    assert out.err.count("\n") == 1 and "hysteresis-operator signals" in out.err


def test_cli_identify_takes_operator_terms_and_invert_prints_their_law(tmp_path, capsys):
    """The CLI's ';'-separated --terms list does not split inside bw(...;g,h) (it did)."""
    from hystnarx.cli import main

    m = PolynomialNARX(BOUNDED, BOUNDED_THETA)
    u = np.random.default_rng(0).uniform(-1, 1, 3000)
    data = tmp_path / "d.csv"
    np.savetxt(data, np.column_stack([u, m.free_run(u)]), delimiter=",", header="u,y",
               comments="")
    out = tmp_path / "m.json"
    assert main(["identify", str(data), "--input", "u", "--output", "y", "--selection",
                 "none", "--terms", ";".join(BOUNDED), "-o", str(out)]) == 0
    got = PolynomialNARX.load(out)
    assert [str(t) for t in got.terms] == BOUNDED
    np.testing.assert_allclose(got.coefficients, BOUNDED_THETA, rtol=1e-9)
    capsys.readouterr()
    assert main(["invert", str(out)]) == 0
    assert "bw(yref[k];0.5,0.3)" in capsys.readouterr().out
