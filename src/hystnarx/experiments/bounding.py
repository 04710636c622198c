"""Stage 3 of ``hystnarx reproduce``: bounding structure, eq. 15 intervals and Lemma 7."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..analysis import (
    BoundingStructure,
    HysteresisVerdict,
    bounding_structure,
    hysteresis_check,
    stability_interval,
)
from ..errors import HystnarxError
from ..narx.model import PolynomialNARX
from .acquisition import Acquisition
from .identification import Identification

__all__ = ["Bounding", "analyse_bounding", "interval_table"]

#: Regime (sign of Δx) → its name in the report and ``metrics.json``.
REGIMES = {1: "loading", -1: "unloading"}

Interval = tuple[float | None, float | None]


def _finite_or_none(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def interval_table(model: PolynomialNARX) -> dict[str, tuple[Interval, ...]] | None:
    """Eq. 15's stable intervals of sign(Δy) per regime (``None`` ends: unbounded), or
    ``None`` when the model has no such interval to compute."""
    try:
        res = stability_interval(model)
    except HystnarxError:
        return None
    return {REGIMES[regime]: tuple((_finite_or_none(a), _finite_or_none(b))
                                   for a, b in iv.intervals)
            for regime, iv in res.items()}


@dataclass(frozen=True, eq=False)
class Bounding:
    """Reading the models (eq. 14–15, Def. 6, Lemma 7).

    Attributes
    ----------
    intervals : dict or None
        Eq. 15 intervals of the paper-structure model fitted by least squares (the paper's
        own table is for eq. 13).
    x_range : (float, float)
        The input range analysed: the 2–98 % percentiles of the identification input (V).
    structure : BoundingStructure
        H of the selected model over ``x_range``.
    lemma7 : HysteresisVerdict or None
        The Lemma 7 check of the selected model; ``None`` with ``lemma7_error`` when it
        could not be run.
    """

    intervals: dict[str, tuple[Interval, ...]] | None
    x_range: tuple[float, float]
    structure: BoundingStructure
    lemma7: HysteresisVerdict | None
    lemma7_error: str | None = None


def analyse_bounding(data: Acquisition, ident: Identification) -> Bounding:
    """The bounding structure and Lemma 7 of the selected model; eq. 15 of eq. 13's fit."""
    lo, hi = (float(v) for v in np.percentile(data.u_id, [2, 98]))
    model = ident.selected.model
    structure = bounding_structure(model, (lo, hi), n=201)
    try:
        lemma, error = hysteresis_check(model, (lo, hi)), None
    except HystnarxError as exc:
        lemma, error = None, str(exc)
    return Bounding(interval_table(ident.paper_least_squares.model), (lo, hi), structure,
                    lemma, error)
