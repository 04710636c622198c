"""Size limits checked up front (hystnarx.limits) and identification in bounded memory."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hystnarx import limits
from hystnarx.errors import InputError
from hystnarx.narx import identification as ident
from hystnarx.narx.identification import NARXIdentifier
from hystnarx.narx.model import PolynomialNARX, load_model, paper_model
from hystnarx.narx.terms import as_terms, base_signals, candidate_count, candidate_terms
from hystnarx.signals import filtered_noise


@pytest.mark.parametrize(("call", "constant"), [
    (lambda: as_terms(["y[k-1000000000]"]), "MAX_LAG"),
    (lambda: as_terms(["x1[k-1]^1000000"]), "MAX_POWER"),
    (lambda: as_terms(["x1000000000[k-1]"]), "MAX_INPUTS"),
    (lambda: PolynomialNARX(["y[k-1]"], [0.5], n_inputs=10**9), "MAX_INPUTS"),
    (lambda: NARXIdentifier(degree=1_000_000).candidate_terms(1), "MAX_DEGREE"),
    (lambda: NARXIdentifier(degree=3, y_lags=30, x_lags=30).candidate_terms(1),
     "MAX_CANDIDATES"),
    (lambda: NARXIdentifier(y_lags=10**9).candidate_terms(1), "MAX_LAG"),
])
def test_sizes_beyond_the_limits_fail_at_once_saying_the_size(call, constant):
    with pytest.raises(InputError) as exc:
        call()
    assert f"hystnarx.limits.{constant}" in str(exc.value)
    assert "above the limit" in str(exc.value)


def test_candidate_count_is_exact():
    for d, lags, ss, const, cap in itertools.product(
            (1, 2, 3), (1, 2), (("dx", "dy"), ("dx", "dy", "x"), ()), (True, False), (None, 1)):
        sig = base_signals(2, sign_dinput="dx" in ss, sign_doutput="dy" in ss,
                           sign_input="x" in ss)
        terms = candidate_terms(2, degree=d, y_lags=lags, x_lags=lags, signals=sig,
                                constant=const, max_sign_factors=cap)
        n_sign = sum(s.is_sign for s in sig for _ in (range(lags)))
        n_all = len(sig) * lags
        assert candidate_count(n_all - n_sign, n_sign, d, constant=const,
                               max_sign_factors=cap) == len(terms)


def test_analysis_and_tf_limits():
    from hystnarx.analysis import bounding_structure, hysteresis_check
    from hystnarx.control import TransferFunction, identify_tf, tune_pid

    m = paper_model()
    for call in (lambda: hysteresis_check(m, (-1e308, 1e308)),
                 lambda: bounding_structure(m, (-1e308, 1e308)),
                 lambda: bounding_structure(m, (-1, 1), n=10**8),
                 lambda: hysteresis_check(m, (-1, 1), period=10**9)):
        with pytest.raises(InputError):
            call()
    k = np.arange(2000)
    u = np.sin(k / 30.0)
    y = np.convolve(u, [0.5, 0.3, 0.1])[:2000]
    with pytest.raises(InputError, match="MAX_TF_ORDER"):
        identify_tf(u, y, fs=800.0, order=(50, 1))  # was a raw LinAlgError
    with pytest.raises(InputError, match="MAX_TF_DELAY"):
        identify_tf(u, y, fs=800.0, delay=1e9, time_unit="samples")
    with pytest.raises(InputError, match="MAX_TF_DELAY"):
        tune_pid(TransferFunction([1.0], [1.0, 1.0], delay=1e300))  # was LinAlgError


def test_wrong_types_give_specific_errors():
    from hystnarx.analysis import cluster_table
    from hystnarx.inverse import derive_inverse

    for bad in ("abc", None, 3):
        with pytest.raises(InputError):
            cluster_table(bad)  # was AttributeError
        with pytest.raises(InputError):
            load_model(bad if bad != "abc" else 3.5)  # was TypeError
    law = derive_inverse(paper_model(), 1)
    for p in (-1, 10**8, 2.5):
        with pytest.raises(InputError):
            law.equation(precision=p)


@pytest.fixture(scope="module")
def eq13_record():
    n = 6000
    x = filtered_noise(n, fs=800.0, cutoff=6.0, rms=2.0, seed=1)
    y = paper_model().free_run(x, [0.0]) + 1e-3 * np.random.default_rng(0).standard_normal(n)
    return x, y


@pytest.mark.parametrize("opts", [
    dict(degree=2, y_lags=2, x_lags=2),
    dict(degree=2, y_lags=2, x_lags=2, criterion="bic", prune=False),
    dict(clusters=["y", "x1", "sign(dx1)", "sign(dy)", "y*sign(dy)", "y*sign(dx1)*sign(dy)"],
         selection="none"),
])
def test_streamed_identification_matches_the_in_memory_path(eq13_record, opts, monkeypatch):
    x, y = eq13_record
    full = NARXIdentifier(**opts).fit(x, y)
    monkeypatch.setattr(ident, "IDENTIFY_BLOCK_BYTES", 8 * 1000)  # many small row blocks
    streamed = NARXIdentifier(**opts).fit(x, y)
    a, b = full.model_, streamed.model_
    assert [str(t) for t in a.terms] == [str(t) for t in b.terms]
    np.testing.assert_allclose(b.coefficients, a.coefficients, rtol=1e-7, atol=1e-9)
    if full.frols_ is not None:
        np.testing.assert_array_equal(streamed.frols_.order, full.frols_.order)
        np.testing.assert_allclose(streamed.frols_.err, full.frols_.err, rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(streamed.frols_.residual_variance,
                                   full.frols_.residual_variance, rtol=1e-6)
        assert streamed.frols_.n_selected == full.frols_.n_selected


def test_els_beyond_the_memory_limit_says_what_it_needs(eq13_record, monkeypatch):
    x, y = eq13_record
    monkeypatch.setattr(ident, "IDENTIFY_BLOCK_BYTES", 1000)
    monkeypatch.setattr(limits, "IDENTIFY_MEMORY_BYTES", 1000)
    with pytest.raises(InputError, match="IDENTIFY_MEMORY_BYTES"):
        NARXIdentifier(degree=1, noise_lags=2).fit(x, y)
