"""Automatic structure search: free-run validation, input delay, divergence handling."""

import numpy as np
import pytest
from conftest import filtered_noise_input

from hystnarx.errors import ConvergenceError, InputError
from hystnarx.narx.search import estimate_input_delay, structure_search


def delayed_play_plant(x, *, delay=3, width=0.3, noise=0.0, seed=0):
    """Play operator (backlash, half-width ``width``) on x[k-delay], then a 2nd-order lag."""
    n = len(x)
    p = np.zeros(n)
    v = 0.0
    for k in range(n):
        xi = x[k - delay] if k >= delay else 0.0
        v = min(max(v, xi - width), xi + width)
        p[k] = v
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = 1.6 * y[k - 1] - 0.68 * y[k - 2] + 0.08 * p[k]
    return y + noise * np.random.default_rng(seed).standard_normal(n)


def staircase(n_levels, hold, seed, amplitude=2.0):
    rng = np.random.default_rng(seed)
    return np.repeat(rng.uniform(-amplitude, amplitude, n_levels), hold)


def input_lags(model):
    return {
        f.lag
        for t in model.terms
        for f in t.factors
        if f.signal.kind.name in ("INPUT", "SIGN_DINPUT", "SIGN_INPUT")
    }


def test_eq13_data_recovers_a_model_with_free_run_nrmse_near_zero(eq13_data):
    x, y = eq13_data
    res = structure_search(
        x, y, degrees=(3,), y_lags=(1,), x_lags=(1,), sign_sets=(("dx", "dy"), ("dx",)),
        input_delay=1, n_workers=1,
    )
    best = res.best_
    assert best["status"] == "ok" and best["rank"] == 1
    assert best["nrmse"] < 1e-6
    yhat = res.best_model_.free_run(x, y)
    assert np.sqrt(np.mean((yhat - y) ** 2)) < 1e-6 * np.std(y)
    text = res.table()
    assert "nRMSE val" in text and "input delay 1" in text


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_known_three_sample_delay_is_estimated(seed):
    x = staircase(300, 10, seed)
    y = delayed_play_plant(x, noise=0.01, seed=seed)
    assert estimate_input_delay(x, y) == 3
    y0 = delayed_play_plant(x, delay=0, noise=0.01, seed=seed)
    assert estimate_input_delay(x, y0) == 0
    y5 = delayed_play_plant(x, delay=5, noise=0.01, seed=seed)
    assert estimate_input_delay(x, y5) == 5


def test_search_on_a_delayed_plant_keeps_no_input_lag_before_the_delay():
    x = staircase(300, 10, 4)
    y = delayed_play_plant(x, noise=0.005, seed=4)
    res = structure_search(
        x, y, degrees=(1, 2), y_lags=(2,), x_lags=(2, 3), sign_sets=(("dx",), ()),
        n_workers=1,
    )
    assert res.input_delay_ == 3
    for row in res.rows:
        if row["model_terms"] is not None:
            assert "x1[k-1]" not in " ".join(row["model_terms"])
            assert "x1[k-2]" not in " ".join(row["model_terms"])
    assert min(input_lags(res.best_model_)) >= 3
    assert res.best_["nrmse"] < 0.2


def test_diverging_candidates_are_reported_and_never_returned():
    # y_k = 0.6 y + 0.5 tanh(y) + 0.2 x: a cubic model of tanh escapes at large |y|; the
    # validation part (last quarter) drives the output beyond the training range
    n = 4000
    x = filtered_noise_input(n, seed=3, scale=3.0)
    x[3 * n // 4 :] *= 8.0
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = 0.6 * y[k - 1] + 0.5 * np.tanh(y[k - 1]) + 0.2 * x[k - 1]
    res = structure_search(
        x, y, degrees=(1, 3), y_lags=(1,), x_lags=(1,), sign_sets=((),), input_delay=1,
        criteria=("all",), n_workers=1,
    )
    statuses = [r["status"] for r in res.rows]
    assert any(s.startswith("diverged") for s in statuses)
    diverged = [r for r in res.rows if r["status"].startswith("diverged")]
    assert all(r["rank"] is None for r in diverged)
    assert res.best_["status"] == "ok"
    assert res.best_["name"].startswith("deg1")
    res.best_model_.free_run(x, y[:1])  # the returned model does not diverge
    assert "diverged" in res.table()


def test_all_candidates_diverging_raises():
    n = 4000
    x = filtered_noise_input(n, seed=3, scale=3.0)
    x[3 * n // 4 :] *= 8.0
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = 0.6 * y[k - 1] + 0.5 * np.tanh(y[k - 1]) + 0.2 * x[k - 1]
    with pytest.raises(ConvergenceError, match="every candidate"):
        structure_search(
            x, y, degrees=(3,), y_lags=(1,), x_lags=(1,), sign_sets=((),), input_delay=1,
            criteria=("all",), refine=False, n_workers=1,
        )


def test_accept_hook_adds_columns_and_vetoes(eq13_data):
    x, y = eq13_data

    def verdict(model, row):
        n_sign = sum("sign" in str(t) for t in model.terms)
        return {"n_sign_terms": n_sign, "accept": n_sign == 0}

    res = structure_search(
        x, y, degrees=(1, 2), y_lags=(1,), x_lags=(1,), sign_sets=(("dx",), ()),
        input_delay=1, n_workers=1, accept=verdict,
    )
    assert not any("sign" in str(t) for t in res.best_model_.terms)
    assert res.best_["n_sign_terms"] == 0
    assert "n_sign_terms" in res.table()
    assert any(r["status"] == "rejected (accept)" for r in res.rows)


def test_two_workers_give_the_same_table_as_one(eq13_data):
    x, y = eq13_data
    kw = dict(degrees=(1, 2), y_lags=(1,), x_lags=(1, 2), sign_sets=(("dx",), ("dy",)),
              input_delay=1)
    one = structure_search(x, y, n_workers=1, **kw)
    two = structure_search(x, y, n_workers=2, **kw)
    key = lambda r: (r["name"], r["stage"], r["terms"], r["status"])  # noqa: E731
    assert [key(r) for r in one.rows] == [key(r) for r in two.rows]
    # numpy's SIMD reductions depend on memory alignment, which differs between processes
    np.testing.assert_allclose([r["nrmse"] for r in one.rows], [r["nrmse"] for r in two.rows],
                               rtol=1e-9)


def test_explicit_term_sets_and_validation_records(eq13_data):
    x, y = eq13_data
    terms = ["y[k-1]", "x1[k-1]", "sign(dx1[k-1])", "sign(dy[k-1])", "y[k-1]*sign(dy[k-1])",
             "y[k-1]*sign(dx1[k-1])*sign(dy[k-1])", "x1[k]"]
    res = structure_search(
        [x[:3000], x[3000:4500]], [y[:3000], y[3000:4500]], validation=(x[4500:], y[4500:]),
        degrees=(1,), y_lags=(1,), x_lags=(1,), sign_sets=((),), term_sets={"eq13": terms},
        input_delay=1, refit=True, refine=False, n_workers=1,
    )
    assert res.best_["name"].startswith("eq13")
    assert "x1[k]" not in [str(t) for t in res.best_model_.terms]  # below the delay
    # an explicit validation record starts from measured samples, without the hysteresis
    # memory of what came before (sign(dy) of its first sample is 0): a small start-up error
    assert res.best_["nrmse"] < 0.05
    assert res.best_model_.metadata["structure_search"]["refit"] is True
    yhat = res.best_model_.free_run(x, y[:1])  # eq. 13's structure: exact from the start
    assert np.sqrt(np.mean((yhat - y) ** 2)) < 1e-6 * np.std(y)


def test_bad_arguments(eq13_data):
    x, y = eq13_data
    with pytest.raises(InputError, match="sign_sets"):
        structure_search(x, y, sign_sets=(("dz",),))
    with pytest.raises(InputError, match="criteria"):
        structure_search(x, y, criteria=("aicc",))
    with pytest.raises(InputError, match="validation_fraction"):
        structure_search(x, y, validation_fraction=1.0)
    with pytest.raises(InputError, match="input_delay"):
        structure_search(x, y, input_delay="guess")
    with pytest.raises(InputError, match="x"):
        structure_search(np.ones_like(y), y)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_table(eq13_data):
    pytest.importorskip("dask.distributed")
    x, y = eq13_data
    kw = dict(degrees=(1,), y_lags=(1,), x_lags=(1,), sign_sets=(("dx",), ()), input_delay=1)
    local = structure_search(x, y, n_workers=1, **kw)
    dask = structure_search(x, y, scheduler="local", n_workers=2, **kw)
    key = lambda r: (r["name"], r["stage"], r["terms"], r["nrmse"], r["status"])  # noqa: E731
    assert [key(r) for r in dask.rows] == [key(r) for r in local.rows]
