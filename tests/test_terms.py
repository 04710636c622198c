import pytest

from hystnarx.errors import TermSyntaxError
from hystnarx.narx.terms import (
    Cluster,
    Term,
    base_signals,
    candidate_terms,
    parse_cluster,
    parse_term,
    terms_from_clusters,
)

EQ13 = [
    "y[k-1]",
    "x1[k-1]",
    "sign(dx1[k-1])",
    "sign(dy[k-1])",
    "y[k-1]*sign(dy[k-1])",
    "y[k-1]*sign(dx1[k-1])*sign(dy[k-1])",
]


@pytest.mark.parametrize(
    "text",
    [*EQ13, "1", "x1[k-2]^2", "x2[k]*sign(x2[k-1])", "sign(y[k-3])*e[k-1]", "y[k-1]^3"],
)
def test_text_round_trip(text):
    assert str(parse_term(text)) == text
    assert parse_term(str(parse_term(text))) == parse_term(text)


def test_canonical_form_merges_and_sorts():
    assert parse_term("x1[k-1]*y[k-1]*y[k-1]") == parse_term("y[k-1]^2*x1[k-1]")
    assert str(parse_term("x1[k-1] ** 2 * y[k-1]")) == "y[k-1]*x1[k-1]^2"


def test_latex_form():
    t = parse_term("y[k-1]*sign(dx1[k-1])")
    assert t.latex() == r"y_{k-1}\,\operatorname{sign}(\Delta x_{1,k-1})"


@pytest.mark.parametrize(
    "bad, fragment",
    [
        ("z[k-1]", "unknown variable 'z'"),
        ("y[k+1]", "lag"),
        ("y[k]", "implicit"),
        ("y[k-1]**", "cannot read"),
        ("y[k-1]**x1[k-1]", "cannot read"),
        ("", "empty"),
        ("y", "missing lag"),
        ("sign(dz[k-1])", "unknown variable"),
        ("y[k-1]*", "stray"),
    ],
)
def test_bad_terms_raise(bad, fragment):
    with pytest.raises(TermSyntaxError, match=None) as info:
        parse_term(bad)
    assert fragment in str(info.value)


def test_cluster_of_term_and_parse():
    t = parse_term("y[k-1]*x1[k-2]*sign(dx1[k-1])")
    assert t.cluster == parse_cluster("y*x1*sign(dx1)")
    assert str(t.cluster) == "y*x1*sign(dx1)"
    assert Cluster() == parse_cluster("1")


def test_clusters_with_unit_lags_give_eq13():
    clusters = ["y", "x1", "sign(dx1)", "sign(dy)", "y*sign(dy)", "y*sign(dx1)*sign(dy)"]
    assert set(terms_from_clusters(clusters)) == {parse_term(t) for t in EQ13}


def test_candidate_grid_counts():
    # plain polynomial: degree 2, lags 2, 1 input: 4 atoms -> 1 + 4 + 10
    assert len(candidate_terms(1, degree=2, y_lags=2, x_lags=2)) == 15
    # with two sign atoms at lag 1: their squares are excluded
    sig = base_signals(1, sign_dinput=True, sign_doutput=True)
    cands = candidate_terms(1, degree=2, signals=sig)
    assert len(cands) == 1 + 4 + 10 - 2
    assert all(Term.degree.fget(t) <= 2 for t in cands)
