"""Error metrics for model validation (paper eq. 8).

All functions take the measured signal first and the model output second, validate both and
return a float. ``skip`` drops the first samples (initial conditions copied from the data).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._validation import as_signal, check_same_length
from ..errors import InputError


def _pair(y: ArrayLike, y_hat: ArrayLike, skip: int) -> tuple[np.ndarray, np.ndarray]:
    ya = as_signal(y, "y")
    yh = as_signal(y_hat, "y_hat")
    check_same_length(y=ya, y_hat=yh)
    if skip < 0 or skip >= ya.shape[0]:
        raise InputError("skip", f"must be in [0, {ya.shape[0] - 1}], got {skip}")
    return ya[skip:], yh[skip:]


def rmse(y: ArrayLike, y_hat: ArrayLike, *, skip: int = 0) -> float:
    """Root mean squared error ``sqrt(mean((y − ŷ)²))`` (units of y)."""
    a, b = _pair(y, y_hat, skip)
    return float(np.sqrt(np.mean((a - b) ** 2)))


def nrmse(y: ArrayLike, y_hat: ArrayLike, *, skip: int = 0) -> float:
    """The paper's normalized RMSE (eq. 8): ``‖y − ŷ‖ / ‖y − ȳ‖`` (dimensionless).

    ``sqrt(Σ_k (y_k − ŷ_k)² / Σ_k (y_k − ȳ)²)`` over the samples from ``skip`` on, with ȳ
    their mean. 1 means "no better than the mean of the data"; 0 is a perfect fit.

    This is the root relative squared error (RRSE) of SysIdentPy,
    ``sysidentpy.metrics.root_relative_squared_error`` — the number SysIdentPy's examples
    report for free-run validation — and not SysIdentPy's
    ``normalized_root_mean_squared_error``, which divides the RMSE by the range
    ``max(y) − min(y)`` instead (``tests/test_metrics.py`` checks both on random data).

    Parameters
    ----------
    y : array_like, shape (N,)
        Measured output (any unit).
    y_hat : array_like, shape (N,)
        Model output, e.g. a free-run simulation, in the unit of ``y``.
    skip : int
        Leading samples left out (initial conditions copied from the data).

    Raises
    ------
    InputError
        ``y`` constant over the scored samples (the denominator is 0), NaN or infinite
        samples, different lengths, or ``skip`` outside ``[0, N − 1]``.
    """
    a, b = _pair(y, y_hat, skip)
    den = np.linalg.norm(a - a.mean())
    if den == 0:
        raise InputError("y", "is constant, so the normalized RMSE is undefined")
    return float(np.linalg.norm(a - b) / den)


def relative_rmse(y: ArrayLike, y_hat: ArrayLike, *, skip: int = 0) -> float:
    """RMSE relative to the RMS of the measured signal: ``‖y − ŷ‖ / ‖y‖``."""
    a, b = _pair(y, y_hat, skip)
    den = np.linalg.norm(a)
    if den == 0:
        raise InputError("y", "is identically zero, so the relative RMSE is undefined")
    return float(np.linalg.norm(a - b) / den)


def score(model, x: ArrayLike, y: ArrayLike, *, mode: str = "free-run") -> dict[str, float]:
    """nRMSE, RMSE and relative RMSE of ``model`` on (x, y) in free-run or one-step mode."""
    if mode == "free-run":
        y_hat = model.free_run(x, y)
    elif mode == "one-step":
        y_hat = model.predict(x, y)
    else:
        raise InputError("mode", f"must be 'free-run' or 'one-step', got {mode!r}")
    s = model.start
    return {
        "nrmse": nrmse(y, y_hat, skip=s),
        "rmse": rmse(y, y_hat, skip=s),
        "relative_rmse": relative_rmse(y, y_hat, skip=s),
    }
