"""The paper's cluster structure (eq. 13) fitted to a plant, beside the paper's coefficients.

Pereira et al. (2019) identify the circuit with the clusters Ω_y, Ω_x1, Ω_x2, Ω_x3,
Ω_x3y, Ω_x3x2y, one unit-lag term each (eq. 13; x2 = sign(Δx1), x3 = sign(Δy)), and report
a free-run validation nRMSE of 0.1263 (eq. 8). :func:`fit_paper_structure` fits that fixed
structure to any identification record — by least squares (eq. 7) and refined on the
free-run error (:func:`~hystnarx.refine.refine_free_run`) — and scores both in free run on
a validation record; :func:`paper_structure_on_circuit` does it on a circuit preset with the
paper's excitation (filtered noise, 6 Hz cut-off, 800 Hz, 24 000 samples, 16-bit DAQ,
validation on a fresh seed).

What the structure describes (``docs/circuit.md``, "The paper's structure on the circuit"):
each of its four regimes (sign(Δx), sign(Δy)) is an affine contraction in y, so branches
are chosen by the direction of the input and switch at input reversals, like a play
(backlash) operator of small width or Coulomb friction; it has no term that can jump at a
fold threshold of the input, which is how the negative-resistance circuit switches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_signal, check_scalar
from .errors import InputError
from .narx.identification import identify
from .narx.metrics import nrmse
from .narx.model import PolynomialNARX, paper_model
from .narx.refine import refine_free_run
from .plants.circuit import CircuitParameters, HystereticCircuit
from .plants.daq import DAQ
from .signals import filtered_noise

__all__ = [
    "PAPER_CLUSTERS",
    "PAPER_VALIDATION_NRMSE",
    "PaperStructureFit",
    "fit_paper_structure",
    "paper_excitation",
    "paper_structure_on_circuit",
]

#: The clusters of eq. 13 (one unit-lag term each).
PAPER_CLUSTERS = ("y", "x1", "sign(dx1)", "sign(dy)", "y*sign(dy)", "y*sign(dx1)*sign(dy)")

#: Free-run validation nRMSE (eq. 8) of eq. 13 on the paper's circuit.
PAPER_VALIDATION_NRMSE = 0.1263


@dataclass
class PaperStructureFit:
    """The paper's structure fitted to one plant.

    Attributes
    ----------
    least_squares, refined : PolynomialNARX
        One-step least-squares fit (eq. 7) and its free-run refinement.
    nrmse_least_squares, nrmse_refined : float
        Free-run validation nRMSE (eq. 8) of each (``inf`` when the simulation diverged).
    """

    least_squares: PolynomialNARX
    refined: PolynomialNARX
    nrmse_least_squares: float
    nrmse_refined: float

    @property
    def best_nrmse(self) -> float:
        """The smaller of the two validation nRMSEs."""
        return min(self.nrmse_least_squares, self.nrmse_refined)

    def coefficients(self) -> list[dict[str, object]]:
        """Per term of eq. 13: the paper's coefficient, ours by LS and refined."""
        paper = paper_model()
        ls = dict(zip(map(str, self.least_squares.terms), self.least_squares.coefficients,
                      strict=True))
        rf = dict(zip(map(str, self.refined.terms), self.refined.coefficients, strict=True))
        return [
            {"term": str(t), "paper": float(c), "least_squares": float(ls.get(str(t), np.nan)),
             "refined": float(rf.get(str(t), np.nan))}
            for t, c in zip(paper.terms, paper.coefficients, strict=True)
        ]

    def coefficient_table(self, precision: int = 4) -> str:
        """Plain-text table of :meth:`coefficients` (eq. 13's beside ours)."""
        rows = self.coefficients()
        width = max(len(r["term"]) for r in rows)
        head = f"{'term':<{width}}  {'eq. 13':>9}  {'LS':>9}  {'refined':>9}"
        lines = [head, "-" * len(head)]
        for r in rows:
            lines.append(f"{r['term']:<{width}}  {r['paper']:>9.{precision}f}  "
                         f"{r['least_squares']:>9.{precision}f}  {r['refined']:>9.{precision}f}")
        lines.append(f"{'validation nRMSE':<{width}}  {PAPER_VALIDATION_NRMSE:>9.{precision}f}  "
                     f"{self.nrmse_least_squares:>9.{precision}f}  "
                     f"{self.nrmse_refined:>9.{precision}f}")
        return "\n".join(lines)


def _free_run_nrmse(model: PolynomialNARX, x: np.ndarray, y: np.ndarray) -> float:
    y_sim = model.free_run(x, y, on_divergence="flag")
    if not np.all(np.isfinite(y_sim)):
        return float("inf")
    return nrmse(y, y_sim, skip=model.start)


def fit_paper_structure(
    x: ArrayLike,
    y: ArrayLike,
    x_val: ArrayLike,
    y_val: ArrayLike,
    *,
    max_nfev: int = 50,
) -> PaperStructureFit:
    """Fit eq. 13's structure to ``(x, y)`` and score it in free run on ``(x_val, y_val)``.

    The same path as ``hystnarx reproduce`` uses for "the paper's cluster structure":
    :func:`~hystnarx.identification.identify` with ``clusters=PAPER_CLUSTERS`` and
    ``selection="none"``, then :func:`~hystnarx.refine.refine_free_run` with ``max_nfev``.

    Parameters
    ----------
    x, y : array_like, shape (N,)
        Identification input and output.
    x_val, y_val : array_like, shape (M,)
        Validation input and output (free run from the measured initial sample).
    max_nfev : int
        Evaluation budget of the free-run refinement.

    Returns
    -------
    PaperStructureFit
    """
    x, y = as_signal(x, "x"), as_signal(y, "y")
    x_val, y_val = as_signal(x_val, "x_val"), as_signal(y_val, "y_val")
    if x.size != y.size:
        raise InputError("y", f"has {y.size} samples, x has {x.size}")
    if x_val.size != y_val.size:
        raise InputError("y_val", f"has {y_val.size} samples, x_val has {x_val.size}")
    max_nfev = check_scalar(max_nfev, "max_nfev", integer=True, low=1)
    ls = identify(x, y, clusters=PAPER_CLUSTERS, selection="none")
    refined, _ = refine_free_run(ls, x, y, max_nfev=max_nfev)
    return PaperStructureFit(ls, refined, _free_run_nrmse(ls, x_val, y_val),
                             _free_run_nrmse(refined, x_val, y_val))


def paper_excitation(
    n: int = 24000, *, rms: float = 2.0, seed: int = 0, fs: float = 800.0, limit: float = 10.0
) -> np.ndarray:
    """The paper's excitation: white noise through a 6 Hz Blackman–Harris FIR, in V.

    ``n`` samples at ``fs`` Hz with RMS ``rms`` V about 0, clipped to ``±limit`` V (the
    DAQ's output range).
    """
    limit = check_scalar(limit, "limit", positive=True)
    u = filtered_noise(n, fs=fs, cutoff=6.0, rms=rms, seed=seed)
    return np.clip(u, -limit, limit)


def paper_structure_on_circuit(
    params: str | CircuitParameters = "paper-dynamics",
    *,
    R1: float | None = None,
    rms: float = 2.0,
    n: int = 24000,
    seed: int = 0,
    noise_rms: float = 1e-3,
    fs: float = 800.0,
    max_nfev: int = 50,
) -> PaperStructureFit:
    """The paper's structure on a circuit preset (or parameters), with the paper's excitation.

    Identification and validation records of ``n`` samples each (seeds ``1000 seed + 1``
    and ``1000 seed + 2``, as ``hystnarx reproduce``), through a 16-bit DAQ with
    ``noise_rms`` V of measurement noise, the circuit starting from its lower rest state.

    Parameters
    ----------
    params : str or CircuitParameters
        A preset name (:data:`~hystnarx.plants.circuit.PRESETS`) or component values.
    R1 : float, optional
        Override of the input resistance in Ω.
    rms : float
        RMS of the excitation in V.
    n : int
        Samples per record (the paper's 30 s at 800 Hz by default).
    seed, noise_rms, fs, max_nfev
        Seed of both records, measurement noise (V), sample rate (Hz), refinement budget.

    Returns
    -------
    PaperStructureFit

    Examples
    --------
    >>> fit = paper_structure_on_circuit("diode-backlash")  # doctest: +SKIP
    >>> print(fit.coefficient_table())  # doctest: +SKIP
    """
    p = CircuitParameters.preset(params) if isinstance(params, str) else params
    if not isinstance(p, CircuitParameters):
        raise InputError("params", f"must be a preset name or CircuitParameters, got "
                         f"{type(params).__name__}")
    if R1 is not None:
        p = p.replace(R1=R1)
    n = check_scalar(n, "n", integer=True, low=100)
    seed = check_scalar(seed, "seed", integer=True, nonnegative=True)
    records = []
    for offset in (1, 2):
        u = paper_excitation(n, rms=rms, seed=seed * 1000 + offset, fs=fs)
        daq = DAQ(HystereticCircuit(p, fs=fs), noise_rms=noise_rms, seed=seed * 1000 + offset)
        records.append((u, daq.simulate(u)))
    (u, y), (u_val, y_val) = records
    return fit_paper_structure(u, y, u_val, y_val, max_nfev=max_nfev)
