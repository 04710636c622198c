"""Error measures (eq. 8): the paper's nRMSE is SysIdentPy's RRSE."""

from __future__ import annotations

import numpy as np
import pytest

from hystnarx.narx.metrics import nrmse


def rrse_formula(y: np.ndarray, yhat: np.ndarray) -> float:
    """SysIdentPy's ``root_relative_squared_error`` (sysidentpy.metrics, 0.9), written out."""
    return float(np.sqrt(np.sum((yhat - y) ** 2) / np.sum((y - np.mean(y, axis=0)) ** 2)))


@pytest.mark.parametrize("seed", range(50))
def test_nrmse_is_rrse_on_random_data(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 2000))
    y = rng.normal(rng.normal(0, 10), rng.uniform(0.01, 100), n)
    yhat = y + rng.normal(0, rng.uniform(1e-6, 10), n) * rng.uniform(0, 3)
    assert nrmse(y, yhat) == pytest.approx(rrse_formula(y, yhat), rel=1e-12)
    skip = int(rng.integers(0, n - 1))
    assert nrmse(y, yhat, skip=skip) == pytest.approx(
        rrse_formula(y[skip:], yhat[skip:]), rel=1e-12)


def test_nrmse_is_sysidentpy_rrse() -> None:
    metrics = pytest.importorskip("sysidentpy.metrics")
    rng = np.random.default_rng(0)
    for _ in range(20):
        y = rng.normal(0, 3, 500)
        yhat = y + rng.normal(0, 0.5, 500)
        rrse = metrics.root_relative_squared_error(y, yhat)
        assert nrmse(y, yhat) == pytest.approx(rrse, rel=1e-12)


def test_nrmse_docstring_names_rrse() -> None:
    doc = nrmse.__doc__
    assert "root_relative_squared_error" in doc and "RRSE" in doc and "eq. 8" in doc
    # SysIdentPy's own "nrmse" divides by the range of y: a different measure, said so
    assert "normalized_root_mean_squared_error" in doc


def test_docs_say_nrmse_is_rrse() -> None:
    from conftest import REPO

    text = (REPO / "docs" / "identification.md").read_text(encoding="utf-8")
    assert "root_relative_squared_error" in text and "RRSE" in text


def test_nrmse_is_not_sysidentpy_range_normalised_rmse() -> None:
    metrics = pytest.importorskip("sysidentpy.metrics")
    rng = np.random.default_rng(1)
    y = rng.normal(0, 3, 500)
    yhat = y + rng.normal(0, 0.5, 500)
    assert nrmse(y, yhat) != pytest.approx(
        metrics.normalized_root_mean_squared_error(y, yhat), rel=1e-3)
