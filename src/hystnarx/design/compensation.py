"""Identification for compensation: a NARX model the analytical inverse can be derived from.

:func:`identify_for_compensation` is the one place :func:`~hystnarx.design.design_loop`
asks for the plant model. It calls ``hystnarx.inverse.identify_for_compensation`` when the
library has it; otherwise a structure search (:func:`~hystnarx.narx.search.structure_search`,
first-order polynomials with sign regressors, free-run ranking) whose best non-diverging
model with a derivable inverse is kept. The input delay is at least one sample: with the
timing convention of :mod:`hystnarx.plants.base` the output at ``k`` cannot depend on
``u_k``, and a lag-0 input term (a fit artefact) would be divided by in the inverse.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ConvergenceError, HystnarxError
from ..inverse import InverseCompensator
from ..narx.model import PolynomialNARX
from ..narx.search import estimate_input_delay, structure_search
from ..narx.terms import Kind

__all__ = [
    "CompensationModel",
    "InvertibilityVerdict",
    "identify_for_compensation",
    "inverse_dynamics_verdict",
]


@dataclass(frozen=True)
class InvertibilityVerdict:
    """Whether the inverse law can be derived and used on the input range."""

    ok: bool
    reasons: tuple[str, ...] = field(default=())


@dataclass(frozen=True)
class CompensationModel:
    """A model for compensation: ``.model``, ``.report`` (``.ok``) and ``.delay`` (samples)."""

    model: PolynomialNARX
    report: InvertibilityVerdict
    delay: int
    source: str = "structure search (design fallback)"


def _linear_input_polynomial(model: PolynomialNARX) -> np.ndarray:
    """Coefficients ``b_d, b_{d+1}, …`` of the pure ``x1[k-j]`` terms (zeros in between)."""
    by_lag: dict[int, float] = {}
    for term, c in zip(model.terms, model.coefficients):
        if len(term.factors) == 1:
            f = term.factors[0]
            if f.signal.kind == Kind.INPUT and f.signal.index == 1 and f.power == 1:
                by_lag[f.lag] = by_lag.get(f.lag, 0.0) + float(c)
    if not by_lag:
        return np.zeros(0)
    lags = range(min(by_lag), max(by_lag) + 1)
    return np.array([by_lag.get(j, 0.0) for j in lags])


def inverse_dynamics_verdict(model: PolynomialNARX) -> InvertibilityVerdict:
    """Whether the inverse's own dynamics are stable (the model is minimum phase in ``x1``).

    The inverse solves ``x1[k-d]`` from ``b_d x1[k-d] = … − Σ_{j>d} b_j x1[k-j]``: its input
    recursion has the roots of ``b_d z^m + … + b_{d+m}``, which must lie inside the unit circle,
    else the inverse's output grows until it sits on an actuator limit. ``b_d`` must be
    positive when the input's total effect ``Σ b_j`` is (a sign flip at the leading lag is a
    fit artefact of the same kind).
    """
    b = _linear_input_polynomial(model)
    if b.size == 0 or b[0] == 0.0:
        return InvertibilityVerdict(False, ("no linear term in x1 at the leading lag",))
    if np.sign(b[0]) != np.sign(np.sum(b)):
        return InvertibilityVerdict(False, (f"leading input coefficient {b[0]:.3g} has the "
                                            f"opposite sign of the input's total {np.sum(b):.3g}",))
    if b.size > 1:
        rmax = float(np.max(np.abs(np.roots(b))))
        if rmax >= 1.0:
            return InvertibilityVerdict(False, (f"the inverse's input recursion has a root of "
                                                f"modulus {rmax:.3g} ≥ 1 (unstable)",))
    return InvertibilityVerdict(True, ("inverse dynamics stable",))


def _fallback(u: np.ndarray, y: np.ndarray, input_range: tuple[float, float],
              seed: int) -> CompensationModel:
    delay = max(1, int(estimate_input_delay(u, y, max_delay=10)))
    res = structure_search(
        u, y, degrees=(1,), y_lags=(1, 2), x_lags=(1, 2),
        sign_sets=(("dx",),), criteria=("aic",), refine=True,
        input_delay=delay, n_workers=1, seed=seed,
    )
    reasons = []
    for row in res.rows:
        if row["rank"] is None:
            continue
        model = res.model(row)
        verdict = inverse_dynamics_verdict(model)
        if not verdict.ok:
            reasons.append(f"{row['name']} ({row['stage']}): {verdict.reasons[0]}")
            continue
        try:
            InverseCompensator(model, u_min=input_range[0], u_max=input_range[1])
        except HystnarxError as exc:
            reasons.append(f"{row['name']} ({row['stage']}): {exc}")
            continue
        return CompensationModel(
            model, InvertibilityVerdict(True, (f"{row['name']} ({row['stage']}), free-run "
                                               f"nRMSE {row['nrmse']:.3g}",)), delay)
    raise ConvergenceError("no identified model has a derivable inverse: " + "; ".join(reasons))


def identify_for_compensation(u: np.ndarray, y: np.ndarray, *,
                              input_range: tuple[float, float], seed: int = 0):
    """A NARX model of ``u → y`` with a derivable inverse (see the module docstring)."""
    try:
        from ..inverse import identify_for_compensation as library_version
    except ImportError:
        return _fallback(u, y, input_range, seed)
    return library_version(u, y, input_range=input_range, seed=seed)
