import numpy as np
import pytest
from conftest import filtered_noise_input

from hystnarx.errors import InputError, RankDeficiencyError
from hystnarx.narx.identification import NARXIdentifier, frols, identify, least_squares
from hystnarx.narx.metrics import nrmse, relative_rmse, rmse, score
from hystnarx.narx.model import paper_model, textbook_model
from hystnarx.narx.terms import parse_term

EQ13_CLUSTERS = ["y", "x1", "sign(dx1)", "sign(dy)", "y*sign(dy)", "y*sign(dx1)*sign(dy)"]


def _assert_recovers(model, truth, atol):
    assert set(model.terms) == set(truth.terms)
    for t in truth.terms:
        assert abs(model.coefficient(t) - truth.coefficient(t)) < atol, t


def test_frols_recovers_eq13_noise_free(eq13_data):
    x, y = eq13_data
    est = NARXIdentifier(degree=3, y_lags=1, x_lags=1, sign_signals=("dx", "dy")).fit(x, y)
    assert len(est.candidates_) >= 16
    _assert_recovers(est.model_, paper_model(), 1e-8)


def test_eq13_under_output_noise():
    """Measurement noise corrupts sign(Δy) where increments are small (errors in variables).

    At noise 1e-4 × std(y) the six true terms stay among those FROLS (BIC) selects and the
    least-squares coefficients of eq. 13's structure are within 1e-2 of the truth.
    """
    x = filtered_noise_input(20000, seed=3)
    y_true = paper_model().free_run(x, [0.0])
    rng = np.random.default_rng(4)
    y = y_true + 1e-4 * np.std(y_true) * rng.standard_normal(len(y_true))
    selected = identify(x, y, degree=3, sign_signals=("dx", "dy"), criterion="bic")
    assert set(paper_model().terms) <= set(selected.terms)
    fixed = identify(x, y, clusters=EQ13_CLUSTERS, selection="none")
    err = np.abs(fixed.coefficients - [paper_model().coefficient(t) for t in fixed.terms])
    assert err.max() < 1e-2


def test_explicit_clusters_least_squares(eq13_data):
    x, y = eq13_data
    model = identify(x, y, clusters=EQ13_CLUSTERS, selection="none")
    _assert_recovers(model, paper_model(), 1e-10)


def test_textbook_model_recovered():
    x = filtered_noise_input(5000, seed=7, scale=5.0)
    truth = textbook_model()
    y = truth.free_run(x, [0.0])
    model = identify(x, y, degree=2, y_lags=2, x_lags=2, sign_signals=("dx", "dy"))
    _assert_recovers(model, truth, 1e-8)


def test_one_frols_pass_gives_nested_criteria(eq13_data):
    x, y = eq13_data
    est = NARXIdentifier(degree=3, criterion="bic", prune=False).fit(x, y)
    res = est.frols_
    assert res.criterion.shape == res.err.shape == res.order.shape
    # the recorded residual variance is that of the least-squares fit of each nested model
    psi = est.model_.regressor_matrix(x, y)  # noqa: F841  (model terms subset)
    cands = est.candidates_
    from hystnarx.narx.model import PolynomialNARX

    for size in (1, 3, 5):
        sub = PolynomialNARX([cands[i] for i in res.order[:size]], np.zeros(size))
        A = sub.regressor_matrix(x, y)
        theta, *_ = np.linalg.lstsq(A, y[1:], rcond=None)
        r = y[1:] - A @ theta
        assert np.isclose(np.var(r, ddof=1), res.residual_variance[size - 1], rtol=1e-8)


def test_rank_deficiency_names_the_collinear_terms():
    rng = np.random.default_rng(0)
    a = rng.standard_normal(100)
    b = rng.standard_normal(100)
    psi = np.column_stack([a, b, a - 2 * b, np.ones(100)])
    with pytest.raises(RankDeficiencyError) as info:
        least_squares(psi, a, ["x1[k-1]", "y[k-1]", "x1[k-2]", "1"])
    msg = str(info.value)
    assert "rank 3 of 4" in msg
    group = set(info.value.collinear[0])
    assert group == {"x1[k-1]", "y[k-1]", "x1[k-2]"}


def test_cube_of_sign_is_collinear_with_sign(eq13_data):
    x, y = eq13_data
    with pytest.raises(RankDeficiencyError) as info:
        identify(x, y, terms=["y[k-1]", "sign(dx1[k-1])^3", "sign(dx1[k-1])"], selection="none")
    assert set(info.value.collinear[0]) == {"sign(dx1[k-1])^3", "sign(dx1[k-1])"}


def test_least_squares_matches_lstsq():
    rng = np.random.default_rng(5)
    A = rng.standard_normal((500, 6)) * np.array([1, 1e3, 1e-3, 1, 10, 0.1])
    b = rng.standard_normal(500)
    np.testing.assert_allclose(least_squares(A, b), np.linalg.lstsq(A, b, rcond=None)[0], rtol=1e-9)


def test_frols_first_term_is_best_single_regressor():
    rng = np.random.default_rng(2)
    A = rng.standard_normal((300, 5))
    b = 3 * A[:, 2] + 0.1 * A[:, 0] + 0.01 * rng.standard_normal(300)
    res = frols(A, b, criterion="aic")
    assert res.order[0] == 2 and res.order[1] == 0
    assert res.n_selected == 2 or res.n_selected == 3
    assert 0.99 < res.err[:2].sum() <= 1.0


def test_els_reduces_bias_under_coloured_noise():
    x = filtered_noise_input(20000, seed=11, scale=5.0)
    truth = textbook_model()
    y0 = truth.free_run(x, [0.0])
    rng = np.random.default_rng(12)
    e = rng.standard_normal(len(x)) * 0.05
    v = e + 0.9 * np.concatenate([[0.0], e[:-1]])
    y = y0 + v
    terms = ["y[k-1]", "sign(dx1[k-1])", "x1[k-1]"]
    ls = identify(x, y, terms=terms, selection="none")
    els = identify(x, y, terms=terms, selection="none", noise_lags=2, els_iterations=15)
    assert els.has_noise_terms
    bias_ls = abs(ls.coefficient("y[k-1]") - 0.8)
    bias_els = abs(els.coefficient("y[k-1]") - 0.8)
    assert bias_els < 0.5 * bias_ls
    # free-run ignores noise terms
    np.testing.assert_allclose(els.free_run(x, y), els.process_model().free_run(x, y))


@pytest.mark.parametrize(
    "x, y, fragment",
    [
        (np.ones(100), np.arange(100.0), "constant"),
        (np.arange(100.0), np.ones(100), "output is constant"),
        (np.arange(10.0), np.arange(11.0), "samples but y"),
        (np.r_[np.arange(9.0), np.nan], np.arange(10.0), "NaN at sample 9"),
        (np.arange(10.0), np.r_[np.inf, np.arange(9.0)], "infinite value at sample 0"),
        (np.arange(2.0), np.arange(2.0), "at least 3"),
    ],
)
def test_identification_bad_input(x, y, fragment):
    with pytest.raises(InputError, match=fragment):
        identify(x, y, degree=2)


def test_too_few_samples_for_terms():
    with pytest.raises(InputError, match="too few"):
        identify(np.arange(6.0), np.sin(np.arange(6.0)), degree=3, selection="none")


def test_unknown_term_in_candidates():
    with pytest.raises(InputError, match="x2"):
        identify(np.arange(50.0), np.sin(np.arange(50.0)), terms=["x2[k-1]"], selection="none")


def test_metrics_values():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    yh = np.array([1.0, 2.0, 3.0, 5.0])
    assert rmse(y, yh) == pytest.approx(0.5)
    assert nrmse(y, yh) == pytest.approx(1 / np.sqrt(5))
    assert relative_rmse(y, yh) == pytest.approx(1 / np.sqrt(30))
    with pytest.raises(InputError):
        nrmse(np.ones(4), yh)


def test_score_free_run_and_one_step(eq13_data):
    x, y = eq13_data
    s = score(paper_model(), x, y)
    assert s["nrmse"] < 1e-12
    assert score(paper_model(), x, y, mode="one-step")["rmse"] < 1e-12
    assert parse_term("y[k-1]") in paper_model().terms
