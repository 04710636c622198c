"""The Bouc–Wen benchmark pipeline of benchmarks/boucwen.py on a shortened estimation record.

Needs the official files in ../shared/data/boucwen (skipped when absent). Checks that the
hysteretic NARX refined by free-run (output-error) optimisation beats, on the multisine
test set, a bound a linear ARX model cannot meet (the linear model is identified and scored
in the same test).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from hystnarx.narx.identification import NARXIdentifier

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "boucwen"

pytestmark = pytest.mark.skipif(
    not (DATA / "uest_multisine.mat").is_file(), reason="../shared/data/boucwen is absent"
)


def _bench_module():
    spec = importlib.util.spec_from_file_location(
        "bench_boucwen", REPO / "benchmarks" / "boucwen.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def data():
    from hystnarx.datasets import load_boucwen

    return load_boucwen(DATA)


def test_refined_hysteretic_narx_beats_linear_arx_on_multisine(data):
    bw = _bench_module()
    u_est, y_est = np.asarray(data.u_est), np.asarray(data.y_est)
    u_ms, y_ms = np.asarray(data.u_val_multisine), np.asarray(data.y_val_multisine)
    # shortened: least squares on 2 of the 4 periods, free-run refinement on 1 period
    model, extra = bw.fit_hystnarx(
        u_est[: 2 * bw.PERIOD],
        y_est[: 2 * bw.PERIOD],
        n_periods_ls=2,
        refine_periods=1,
        max_nfev=40,
    )
    assert model.n_terms <= 61
    ours = bw.score(bw.ours_sim(model), u_ms, y_ms)
    linear = (
        NARXIdentifier(
            terms=[
                "y[k-1]",
                "y[k-2]",
                "y[k-3]",
                "y[k-4]",
                "x1[k]",
                "x1[k-1]",
                "x1[k-2]",
                "x1[k-3]",
                "x1[k-4]",
            ],
            selection="none",
        )
        .fit(u_est, y_est)
        .model_
    )
    lin = bw.score(bw.ours_sim(linear), u_ms, y_ms)
    assert lin > 1.2e-4  # the linear ARX free-run floor (README: ≈ 1.6e-4 m)
    assert ours < 4e-5
    assert ours < 0.3 * lin
    # the refinement, not the regressors alone, is what gets there (notes §2)
    ls_only = bw.score(bw.ours_sim(extra["ls_model"]), u_ms, y_ms)
    assert ours < 0.5 * ls_only


def test_candidate_set_is_built_from_the_term_algebra():
    bw = _bench_module()
    terms = [str(t) for t in bw.hysteresis_candidates(4, 4)]
    assert len(terms) == len(set(terms)) == 61
    # |d|·y[k-1] = sign(dy[k-1])·(y[k-1]² − y[k-1]·y[k-2])
    assert "y[k-1]^2*sign(dy[k-1])" in terms
    assert "y[k-1]*y[k-2]*sign(dy[k-1])" in terms
    assert "x1[k]" in terms and "y[k-4]" in terms
    assert all("sign(y[k-2])" not in t for t in terms)
    lag2 = [str(t) for t in bw.hysteresis_candidates(3, 3, sign_lag=2)]
    assert any("sign(y[k-2])" in t for t in lag2)
