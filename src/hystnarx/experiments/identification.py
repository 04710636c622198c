"""Stage 2 of ``hystnarx reproduce``: NARX candidates and their free-run validation (eq. 8).

The candidates are the paper's cluster structure (eq. 13's, fitted by least squares and
refined on the free-run error, :func:`~hystnarx.paper_structure.fit_paper_structure`) and
two automatic FROLS selections (BIC). Each is a :class:`Candidate` whose ``kind`` says which
family it belongs to; the one with the best validation nRMSE is selected.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..narx.identification import identify
from ..narx.metrics import nrmse
from ..narx.model import PolynomialNARX
from ..paper_structure import PaperStructureFit, fit_paper_structure
from .acquisition import Acquisition

__all__ = ["FROLS_SPECS", "Candidate", "Identification", "identify_candidates"]

#: ``kind`` of a candidate: the paper's fixed structure (eq. 13) or a FROLS selection.
CandidateKind = Literal["paper-structure", "frols"]

#: Name → options of :func:`~hystnarx.narx.identification.identify` of the FROLS candidates.
FROLS_SPECS = {
    "FROLS, degree 1, lags 3, sign(Δx), sign(Δy), sign(x)": dict(
        degree=1, y_lags=3, x_lags=3, sign_signals=("dx", "dy", "x"), criterion="bic"
    ),
    "FROLS, degree 2, lags 2, sign(Δx), sign(Δy), sign(x)": dict(
        degree=2, y_lags=2, x_lags=2, sign_signals=("dx", "dy", "x"), criterion="bic"
    ),
}
PAPER_LS_NAME = "paper clusters (eq. 13 structure), LS"
PAPER_REFINED_NAME = "paper clusters, LS + free-run refinement"


@dataclass(frozen=True, eq=False)
class Candidate:
    """One identified model with its free-run validation.

    Attributes
    ----------
    name : str
        Label in the report and the key in ``metrics.json``.
    kind : {"paper-structure", "frols"}
        The family: eq. 13's fixed clusters, or an automatic FROLS selection.
    fit : str
        How the coefficients were found (least squares, free-run refinement, FROLS).
    model : PolynomialNARX
    nrmse : float
        Free-run nRMSE (eq. 8) on the validation record (``inf`` when the run diverged).
    y_sim : ndarray
        The free run on the validation record (V).
    """

    name: str
    kind: CandidateKind
    fit: str
    model: PolynomialNARX
    nrmse: float
    y_sim: np.ndarray


@dataclass(frozen=True, eq=False)
class Identification:
    """The candidates (in report order), the selected one and the paper-structure fit."""

    candidates: tuple[Candidate, ...]
    selected: Candidate
    paper_fit: PaperStructureFit

    def of_kind(self, kind: CandidateKind) -> tuple[Candidate, ...]:
        """The candidates of one family."""
        return tuple(c for c in self.candidates if c.kind == kind)

    @property
    def paper_least_squares(self) -> Candidate:
        """Eq. 13's structure fitted one step ahead by least squares (eq. 7)."""
        return next(c for c in self.of_kind("paper-structure") if c.fit == "least squares")

    @property
    def best_paper_structure(self) -> Candidate:
        """The paper-structure candidate with the better validation nRMSE."""
        return min(self.of_kind("paper-structure"), key=lambda c: c.nrmse)


def _free_run(model: PolynomialNARX, u: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    y_sim = model.free_run(u, y, on_divergence="flag")
    if not np.all(np.isfinite(y_sim)):
        return float("inf"), y_sim
    return nrmse(y, y_sim, skip=model.start), y_sim


def identify_candidates(data: Acquisition) -> Identification:
    """Fit every candidate on the identification record, validate it in free run, select.

    The selected candidate has the smallest finite validation nRMSE (the first in report
    order on a tie; if every free run diverged, the first).
    """
    fit = fit_paper_structure(data.u_id, data.y_id, data.u_val, data.y_val, max_nfev=50)
    cands = []
    for name, how, model in ((PAPER_LS_NAME, "least squares", fit.least_squares),
                             (PAPER_REFINED_NAME, "free-run refined", fit.refined)):
        score, y_sim = _free_run(model, data.u_val, data.y_val)
        cands.append(Candidate(name, "paper-structure", how, model, score, y_sim))
    for name, opts in FROLS_SPECS.items():
        model = identify(data.u_id, data.y_id, **opts)
        score, y_sim = _free_run(model, data.u_val, data.y_val)
        cands.append(Candidate(name, "frols", "FROLS (BIC)", model, score, y_sim))
    finite = [c for c in cands if np.isfinite(c.nrmse)]
    selected = min(finite or cands, key=lambda c: c.nrmse)
    return Identification(tuple(cands), selected, fit)
