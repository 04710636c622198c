"""Tests of hystnarx.narx.refine: output-error (free-run) refinement."""

from __future__ import annotations

import numpy as np
import pytest

from hystnarx.errors import ConvergenceError, InputError
from hystnarx.narx.identification import identify
from hystnarx.narx.model import PolynomialNARX, textbook_model
from hystnarx.narx.refine import (
    _Problem,
    _records,
    _removal_costs,
    free_run_rms,
    prune_free_run,
    refine_free_run,
)
from hystnarx.narx.terms import parse_term

ARX_TERMS = ["y[k-1]", "y[k-2]", "x1[k-1]"]
ARX_TRUE = np.array([1.5, -0.7, 0.5])


def _arx_data(n: int, seed: int, noise: float):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n)
    true = PolynomialNARX(ARX_TERMS, ARX_TRUE)
    y = true.free_run(x)
    return x, y, y + noise * rng.standard_normal(n), true


def test_sensitivity_jacobian_matches_finite_differences():
    rng = np.random.default_rng(3)
    x = rng.standard_normal(2000)
    m = PolynomialNARX(
        [
            "y[k-1]",
            "y[k-2]",
            "x1[k-1]",
            "y[k-1]^2*sign(dy[k-1])",
            "y[k-1]*y[k-2]*x1[k-2]",
            "sign(y[k-1])*y[k-2]",
            "1",
        ],
        [1.5, -0.7, 0.5, -0.05, 0.02, 0.01, 0.001],
    )
    y = m.free_run(x)
    prob = _Problem(m, _records(m, x, y, 0, None), "measured", 1e6)
    th = m.coefficients * 1.01
    _, J = prob.evaluate(th, True)
    Jfd = np.empty_like(J)
    for j in range(th.size):
        h = 1e-7 * max(1.0, abs(th[j]))
        tp, tm = th.copy(), th.copy()
        tp[j] += h
        tm[j] -= h
        Jfd[:, j] = (prob.fun(tp) - prob.fun(tm)) / (2 * h)
    assert np.max(np.abs(J - Jfd)) < 1e-6 * np.max(np.abs(J))


def test_output_noise_arx_refined_closer_to_truth_than_least_squares():
    # White output noise = coloured equation error: one-step LS is biased, OE is not.
    x, _, yn, _ = _arx_data(4000, seed=1, noise=0.3)
    m_ls = identify(x, yn, terms=ARX_TERMS, selection="none")
    m_oe, info = refine_free_run(m_ls, x, yn)
    err_ls = np.linalg.norm(m_ls.coefficients - ARX_TRUE)
    err_oe = np.linalg.norm(m_oe.coefficients - ARX_TRUE)
    assert err_oe < 0.3 * err_ls
    assert info.rms_final < info.rms_initial
    assert m_oe.terms == m_ls.terms
    # free-run error on fresh noise-free data
    xv, yv, _, _ = _arx_data(3000, seed=2, noise=0.0)
    assert free_run_rms(m_oe, xv, yv) < 0.5 * free_run_rms(m_ls, xv, yv)
    assert m_oe.metadata["refinement"]["rms_final"] == pytest.approx(info.rms_final)


def test_textbook_hysteretic_model_with_output_noise():
    rng = np.random.default_rng(5)
    n = 3000
    x = np.cumsum(rng.standard_normal(n)) * 0.3
    x -= np.linspace(x[0], x[-1], n)
    true = textbook_model()
    y = true.free_run(x)
    yn = y + 0.3 * rng.standard_normal(n)
    m_ls = identify(x, yn, terms=[str(t) for t in true.terms], selection="none")
    m_oe, _ = refine_free_run(m_ls, x, yn)
    assert np.linalg.norm(m_oe.coefficients - true.coefficients) < 0.5 * np.linalg.norm(
        m_ls.coefficients - true.coefficients
    )
    # free-run error against the noise-free output
    assert free_run_rms(m_oe, x, y) < free_run_rms(m_ls, x, y)


def test_several_records_and_segments_agree_with_single_record_when_split():
    x, _, yn, _ = _arx_data(4000, seed=7, noise=0.2)
    m0 = identify(x, yn, terms=ARX_TERMS, selection="none")
    a, ia = refine_free_run(m0, [x[:2000], x[2000:]], [yn[:2000], yn[2000:]])
    b, ib = refine_free_run(m0, x, yn, segments=[(0, 2000), (2000, 4000)])
    np.testing.assert_allclose(a.coefficients, b.coefficients, rtol=1e-10)
    assert ia.n_residuals == ib.n_residuals == 2 * (2000 - 2)
    # skip removes the first samples of each record from the criterion
    _, ic = refine_free_run(m0, x, yn, segments=[(0, 2000), (2000, 4000)], skip=100)
    assert ic.n_residuals == 2 * 1900


def test_divergence_guard_gives_finite_penalised_residuals():
    x, y, _, _ = _arx_data(500, seed=0, noise=0.0)
    m = PolynomialNARX(ARX_TERMS, ARX_TRUE)
    prob = _Problem(m, _records(m, x, y, 0, None), "measured", 50.0)
    r, J = prob.evaluate(np.array([1.2, 0.3, 0.5]), True)  # unstable: pole > 1
    assert np.all(np.isfinite(r)) and np.all(np.isfinite(J))
    assert prob.last_diverged and r[-1] == 50.0


def test_refinement_recovers_from_an_unstable_start():
    rng = np.random.default_rng(11)
    x = rng.standard_normal(1500)
    true = PolynomialNARX(["y[k-1]", "x1[k-1]"], [0.8, 0.5])
    y = true.free_run(x) + 0.05 * rng.standard_normal(1500)
    start = PolynomialNARX(["y[k-1]", "x1[k-1]"], [1.02, 0.5])
    refined, info = refine_free_run(start, x, y)
    assert info.initial_diverged
    assert info.diverged_trials >= 1
    assert refined.coefficients[0] == pytest.approx(0.8, abs=0.02)


def test_unstable_start_without_budget_raises_convergence_error():
    rng = np.random.default_rng(11)
    x = rng.standard_normal(1500)
    y = PolynomialNARX(["y[k-1]", "x1[k-1]"], [0.8, 0.5]).free_run(x)
    start = PolynomialNARX(["y[k-1]", "x1[k-1]"], [1.5, 0.5])
    with pytest.raises(ConvergenceError):
        refine_free_run(start, x, y, max_nfev=1)


def test_bad_input():
    x, y, _, _ = _arx_data(300, seed=0, noise=0.0)
    m = PolynomialNARX(ARX_TERMS, ARX_TRUE)
    with pytest.raises(InputError, match="model"):
        refine_free_run("y[k-1]", x, y)
    with pytest.raises(InputError, match="skip"):
        refine_free_run(m, x, y, skip=-1)
    with pytest.raises(InputError, match="skip"):
        refine_free_run(m, x, y, skip=300)
    with pytest.raises(InputError, match="method"):
        refine_free_run(m, x, y, method="newton")
    with pytest.raises(InputError, match="initial"):
        refine_free_run(m, x, y, initial="rest")
    with pytest.raises(InputError, match="segments"):
        refine_free_run(m, x, y, segments=[(0, 400)])
    with pytest.raises(InputError, match="segments"):
        refine_free_run(m, x, y, segments=[])
    with pytest.raises(InputError, match="samples"):
        refine_free_run(m, x, y[:-1])
    with pytest.raises(InputError, match="y"):
        refine_free_run(m, [x, x], [y])
    with pytest.raises(InputError, match="y"):
        refine_free_run(m, x, np.where(np.arange(300) == 7, np.nan, y))
    with pytest.raises(InputError, match="x"):
        refine_free_run(m, np.c_[x, x], y)
    with pytest.raises(InputError, match="max_nfev"):
        refine_free_run(m, x, y, max_nfev=0)
    with pytest.raises(InputError, match="cannot determine"):
        refine_free_run(m, x[:4], y[:4])


# ----------------------------------------------------------------- prune_free_run

HYST_TERMS = ["y[k-1]", "y[k-2]", "x1[k-1]", "y[k-1]*sign(dy[k-1])"]
HYST_TRUE = np.array([1.2, -0.5, 0.5, 0.1])
SPURIOUS = ["y[k-3]", "x1[k-2]", "x1[k]", "y[k-1]^2", "x1[k-1]*y[k-2]", "sign(y[k-1])", "1"]


def _hyst_data(seed: int = 4, n: int = 3000):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n)
    y = PolynomialNARX(HYST_TERMS, HYST_TRUE).free_run(x)
    return x, y, y + 0.05 * np.std(y) * rng.standard_normal(n)


def test_removal_costs_are_exact_for_a_linear_least_squares_problem():
    # For r(θ) = Aθ − b the linearised cost is the exact SSE increase of deleting column j
    # and re-fitting the others, and the step lands on that re-fit.
    rng = np.random.default_rng(0)
    A = rng.standard_normal((200, 5)) * np.array([1.0, 10.0, 0.1, 1.0, 3.0])
    b = A @ np.array([1.0, 0.0, 2.0, -0.5, 0.01]) + 0.1 * rng.standard_normal(200)
    theta = np.linalg.lstsq(A, b, rcond=None)[0] + 0.05  # off the optimum on purpose
    cost, steps = _removal_costs(A, A @ theta - b, theta)
    full = np.linalg.lstsq(A, b, rcond=None)[0]
    sse_full = float(np.sum((A @ full - b) ** 2))
    for j in range(5):
        others = [i for i in range(5) if i != j]
        sub = np.linalg.lstsq(A[:, others], b, rcond=None)[0]
        sse_j = float(np.sum((A[:, others] @ sub - b) ** 2))
        assert cost[j] == pytest.approx(sse_j - sse_full, rel=1e-6, abs=1e-9)
        moved = theta + steps[:, j]
        assert moved[j] == pytest.approx(0.0, abs=1e-9)
        np.testing.assert_allclose(moved[others], sub, rtol=1e-6, atol=1e-9)


def test_prune_free_run_removes_the_spurious_candidates():
    x, _, yn = _hyst_data()
    m_ls = identify(x, yn, terms=HYST_TERMS + SPURIOUS, selection="none")
    m_oe, _ = refine_free_run(m_ls, x, yn)
    pruned, info = prune_free_run(m_oe, x, yn, tol=0.02)
    assert set(pruned.terms) == {parse_term(t) for t in HYST_TERMS}
    order = [HYST_TERMS.index(str(t)) for t in pruned.terms]
    np.testing.assert_allclose(pruned.coefficients, HYST_TRUE[order], atol=0.02)
    assert info.stopped == "tolerance"
    assert [s.n_terms for s in info.path] == list(range(11, 3, -1))
    assert {s.removed for s in info.path[1:]} == {parse_term(t) for t in SPURIOUS}
    assert info.rms_final <= 1.02 * info.rms_initial
    assert info.path[-1].model().n_terms == 4
    assert pruned.metadata["pruning"]["path"][-1]["n_terms"] == 4
    # the path is scored with the starting model's 3 initial conditions, the pruned model
    # (max lag 2) simulates from 2: the same error up to the first samples
    assert free_run_rms(pruned, x, yn, skip=3) == pytest.approx(info.rms_final, rel=1e-2)


def test_prune_free_run_max_terms_forces_removal_and_keep_protects():
    x, _, yn = _hyst_data()
    m_oe, _ = refine_free_run(identify(x, yn, terms=HYST_TERMS, selection="none"), x, yn)
    # every true term matters: with tol 0 nothing goes unless max_terms forces it
    same, info0 = prune_free_run(m_oe, x, yn, tol=0.0)
    assert same.n_terms == 4 and info0.stopped == "tolerance" and len(info0.path) == 1
    keep = ["y[k-1]*sign(dy[k-1])"]
    forced, info = prune_free_run(m_oe, x, yn, max_terms=2, tol=0.0, keep=keep)
    assert forced.n_terms == 2
    assert "y[k-1]*sign(dy[k-1])" in [str(t) for t in forced.terms]
    assert info.rms_final > 1.5 * info.rms_initial  # a true term was lost, and it shows
    only_kept, info_k = prune_free_run(m_oe, x, yn, max_terms=1, keep=keep)
    assert [str(t) for t in only_kept.terms] == keep and info_k.stopped in ("keep", "one term")


def test_prune_free_run_bad_input():
    x, y, _, _ = _arx_data(300, seed=0, noise=0.0)
    m = PolynomialNARX(ARX_TERMS, ARX_TRUE)
    with pytest.raises(InputError, match="model"):
        prune_free_run("y[k-1]", x, y)
    with pytest.raises(InputError, match="max_terms"):
        prune_free_run(m, x, y, max_terms=0)
    with pytest.raises(InputError, match="max_terms"):
        prune_free_run(m, x, y, max_terms=1, keep=["y[k-1]", "y[k-2]"])
    with pytest.raises(InputError, match="tol"):
        prune_free_run(m, x, y, tol=-0.1)
    with pytest.raises(InputError, match="keep"):
        prune_free_run(m, x, y, keep=["y[k-5]"])
    with pytest.raises(InputError, match="n_trials"):
        prune_free_run(m, x, y, n_trials=0)
    with pytest.raises(InputError, match="refine_nfev"):
        prune_free_run(m, x, y, refine_nfev=-1)
    with pytest.raises(InputError, match="samples"):
        prune_free_run(m, x, y[:-1])
    unstable = PolynomialNARX(ARX_TERMS, [1.2, 0.3, 0.5])
    with pytest.raises(InputError, match="diverges"):
        prune_free_run(unstable, x, y)
