"""Automatic structure search with free-run validation on held-out data.

A polynomial NARX model is chosen in three decisions: the candidate terms (degree ℓ, lags,
sign signals of eq. 3–4 and Def. 5), the structure-selection criterion (FROLS with AIC/BIC/FPE,
or all candidates by least squares, eq. 6–7) and the coefficient criterion (one-step least
squares, or the free-run refinement :func:`~hystnarx.refine.refine_free_run` followed, on
request, by the free-run elimination :func:`~hystnarx.refine.prune_free_run`).
:func:`structure_search` tries every combination of a grid and ranks them by the one figure
that matters for a model used in simulation or for inversion: its **free-run** error on
data it was not fitted on.

Procedure
---------
1. **Split.** Each record (one array, or a list of records, e.g. experiments or periods) is
   split in time: the first ``1 − validation_fraction`` is the training part, the rest the
   validation part (or pass ``validation=(x_val, y_val)`` explicitly). Each record is
   simulated in free run from its start (initial conditions: its first measured samples)
   and only the validation part is scored, the same samples for every candidate; the
   training part is the warm-up, so the model enters the validation part with its own
   hysteresis memory (a restart from measured samples would not know the branch).
2. **Input delay.** With ``input_delay="auto"`` the dead time d is estimated on the training
   part (:func:`estimate_input_delay`: linear ARX fits with the input lags starting at
   d = 0, 1, …, compared by BIC), and every input-derived signal (``x``, ``sign(dx)``,
   ``sign(x)``) of the grid gets lags ``d, d+1, …``: no spurious leading input lag can be
   selected (and then divided by in an inverse).
3. **Candidates.** For each grid point (degree, y lags, x lags, sign set, criterion; and each
   explicit term set of ``term_sets``) one task fits the least-squares / FROLS model on the
   training part and scores it; with ``refine=True`` it then refines the coefficients in free
   run on the training part and scores that model too; with ``prune=N`` the refined model is
   also reduced to at most N terms by free-run elimination, refined once more and scored.
   All of these compete in one table. Tasks run through
   :func:`hystnarx.execution.run_tasks` (local processes, or Dask with ``scheduler=``).
4. **Ranking.** A candidate whose free-run simulation of the validation part diverges (or
   whose refinement cannot find a non-diverging model) gets that status and is never
   returned. The others are ranked by free-run nRMSE (eq. 8) on the validation part.
   An optional ``accept(model, row)`` hook, run in the calling process on each non-diverging
   candidate, can add columns to the table and veto candidates (e.g. an invertibility
   verdict).
5. **Refit** (``refit=True``): the winning configuration is fitted once more on the whole
   records (training and validation parts); the returned ``best_model_`` is that model when
   it does not diverge on the data, else the model fitted on the training part.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from .._validation import as_inputs, as_signal, check_choice, check_scalar
from ..errors import ConvergenceError, HystnarxError, InputError
from ..execution import run_tasks, workers_used
from .identification import frols, least_squares
from .identification import prune as prune_one_step
from .model import PolynomialNARX
from .refine import prune_free_run, refine_free_run
from .terms import (
    Kind,
    Term,
    as_terms,
    base_signals,
    bouc_wen_output,
    candidate_terms,
    max_lag_of,
)

__all__ = [
    "SIGN_SETS",
    "SearchCandidate",
    "SearchResult",
    "TiedTermSet",
    "bouc_wen_operator_set",
    "estimate_input_delay",
    "rate_independent_set",
    "structure_search",
]

#: the sign-signal sets of the default grid: sign(Δx), sign(Δy), both, sign(x), none
SIGN_SETS: tuple[tuple[str, ...], ...] = (("dx",), ("dy",), ("dx", "dy"), ("x",), ())
SEARCH_CRITERIA = ("aic", "bic", "fpe", "all")
_INPUT_KINDS = (Kind.INPUT, Kind.SIGN_DINPUT, Kind.SIGN_INPUT)


# ----------------------------------------------------------------- data


def _records(x: Any, y: Any, xname: str, yname: str) -> list[tuple[np.ndarray, np.ndarray]]:
    if isinstance(y, (list, tuple)):
        if not isinstance(x, (list, tuple)) or len(x) != len(y) or not y:
            raise InputError(xname, f"must be a list of as many records as {yname}")
        pairs = list(zip(x, y))
    else:
        pairs = [(x, y)]
    out = []
    for i, (xi, yi) in enumerate(pairs):
        tag = "" if len(pairs) == 1 else f"[{i}]"
        ya = as_signal(yi, yname + tag, min_length=3)
        xa = as_inputs(xi, xname + tag, n_samples=ya.shape[0])
        out.append((xa, ya))
    m = {xa.shape[1] for xa, _ in out}
    if len(m) != 1:
        raise InputError(xname, "records must all have the same number of inputs")
    return out


def _lag_values(lags: int | Sequence[int], name: str) -> list[int]:
    vals = [lags] if isinstance(lags, (int, np.integer)) else list(lags)
    if not vals:
        raise InputError(name, "is empty")
    return [int(check_scalar(v, name, integer=True, low=1)) for v in vals]


# ----------------------------------------------------------------- input delay


def _whitening_filter(x: np.ndarray, order: int, loading: float) -> np.ndarray:
    """Prediction-error filter a (a[0] = 1) of an AR(order) model of x, diagonally loaded.

    Yule–Walker equations with the autocovariance at lag 0 raised by ``loading`` × r(0)
    (as if white noise of that relative power were added): a band-limited input (a
    multisine, low-pass filtered noise) has no innovation outside its band, and an unloaded
    prediction-error filter would amplify rounding noise there by orders of magnitude.
    """
    n = x.shape[0]
    r = np.array([float(x[: n - i] @ x[i:]) / n for i in range(order + 1)])
    R = scipy.linalg.toeplitz(r[:order])
    R[np.diag_indices(order)] += loading * r[0]
    coef = scipy.linalg.solve(R, r[1:], assume_a="pos")
    return np.concatenate([[1.0], -coef])


def estimate_input_delay(
    x: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    *,
    max_delay: int = 10,
    ar_order: int = 20,
    threshold: float = 0.2,
    loading: float = 1e-3,
) -> int:
    """Estimate the input dead time (in samples) by prewhitened cross-correlation.

    The classical Box–Jenkins procedure: an AR(``ar_order``) prediction-error filter A(q)
    is fitted to the input by least squares, the input's innovations ``e = A(q)x`` and the
    identically filtered output ``y_f = A(q)y`` are cross-correlated, and

        r(τ) = Σ_k e_{k−τ} y_{f,k} / (‖e‖ ‖y_f‖),  τ = 0 … max_delay,

    is proportional to the impulse response of the (linearised) plant at lag τ. Prewhitening
    matters: for a smooth (low-pass) input every lag of x correlates with y, whereas the
    innovation at lag τ < d cannot influence ``y_k``. The delay is the first lag with
    ``|r(τ)| ≥ threshold · max_τ |r(τ)|`` and above the 99.9 % white-noise band
    ``3.3/√N``. With several inputs the smallest delay is returned. Hysteretic plants have
    a linear part (the play operator passes increments); the method estimates its delay.

    Parameters
    ----------
    x, y : array_like or list of array_like
        Input(s) and output, one record or a list of records (statistics pooled).
    max_delay : int
        Largest delay considered (samples).
    ar_order : int
        Order of the prewhitening filter.
    threshold : float
        Fraction of the peak correlation a lag must reach to count (0 < threshold ≤ 1).

    Returns
    -------
    int
        The estimated delay d ≥ 0 (samples). When no lag stands out of the noise band
        (e.g. a very smooth, band-limited input), 1: the one-sample delay of a sampled
        plant without direct feedthrough (the paper's models read ``x1[k-1]``).
    """
    max_delay = int(check_scalar(max_delay, "max_delay", integer=True, nonnegative=True))
    ar_order = int(check_scalar(ar_order, "ar_order", integer=True, low=1))
    threshold = check_scalar(threshold, "threshold", positive=True, high=1.0)
    recs = _records(x, y, "x", "y")
    m = recs[0][0].shape[1]
    need = ar_order + max_delay + 2
    if all(ya.shape[0] <= 2 * need for _, ya in recs):
        raise InputError("y", f"records are too short for delays up to {max_delay}")
    delays = []
    for i in range(m):
        num = np.zeros(max_delay + 1)
        ee = yy = 0.0
        count = 0
        xs = [xa[:, i] - xa[:, i].mean() for xa, ya in recs if ya.shape[0] > 2 * need]
        ys = [ya - ya.mean() for _, ya in recs if ya.shape[0] > 2 * need]
        a = _whitening_filter(np.concatenate(xs), ar_order, loading)
        for xi, yi in zip(xs, ys):
            e = np.convolve(xi, a, mode="valid")  # e[j] belongs to sample j + ar_order
            yf = np.convolve(yi, a, mode="valid")
            nv = e.shape[0]
            for tau in range(max_delay + 1):
                num[tau] += float(e[: nv - tau] @ yf[tau:])
            ee += float(e @ e)
            yy += float(yf @ yf)
            count += nv
        r = np.abs(num) / max(math.sqrt(ee * yy), np.finfo(float).tiny)
        noise_band = 3.3 / math.sqrt(count)
        if float(r.max()) < noise_band:  # no evidence: a sampled strictly proper plant
            delays.append(1)
            continue
        above = np.flatnonzero(r >= max(threshold * float(r.max()), noise_band))
        delays.append(int(above[0]))
    return min(delays)


# ----------------------------------------------------------------- tied term sets


@dataclass(frozen=True)
class TiedTermSet:
    """Candidate terms with linearly tied coefficients, ``θ = offset + basis @ p``.

    An explicit term set of :func:`structure_search` (``term_sets={name: TiedTermSet}``):
    the free parameters ``p`` are fitted by least squares (no term selection) and refined
    in free run with the same parametrisation
    (:func:`~hystnarx.narx.refine.refine_free_run` ``basis=``), so the constraints hold
    exactly in every model of the set.

    Attributes
    ----------
    terms : tuple of str
        The model's terms.
    basis : tuple of tuple of float
        ``(n_terms, n_p)`` matrix T, row per term.
    offset : tuple of float
        ``(n_terms,)`` fixed part of θ.
    """

    terms: tuple[str, ...]
    basis: tuple[tuple[float, ...], ...]
    offset: tuple[float, ...]

    def basis_array(self) -> np.ndarray:
        """``basis`` as an array."""
        return np.array(self.basis, dtype=np.float64)

    def offset_array(self) -> np.ndarray:
        """``offset`` as an array."""
        return np.array(self.offset, dtype=np.float64)


def _monomials(factors: Sequence[str], degree: int) -> list[str]:
    out = ["1"]
    for p in range(1, degree + 1):
        out += ["*".join(c) for c in itertools.combinations_with_replacement(factors, p)]
    return out


def rate_independent_set(
    delay: int = 1, *, y_lags: int = 1, x_lags: int = 1, degree: int = 1, state_lags: int = 1
) -> TiedTermSet:
    """A rate-independent (Duhem-form) NARX structure for a hysteretic single-input plant.

    .. math::

        y_k = y_{k-1} + \\sum_{i=1}^{n_y-1} a_i\\,\\Delta y_{k-i}
              + \\sum_{j=d}^{d+n_x-1} \\Delta x_{k-j} \\sum_m \\bigl(b_{jm}
              + c_{jm}\\,\\mathrm{sign}(\\Delta x_{k-j})\\bigr)\\,
              m(y_{k-1}, \\dots, y_{k-n_s}, x_{k-j-1})

    with Δ the one-sample increment and ``m`` the monomials of degree ≤ ``degree`` in
    ``y[k-1] … y[k-n_s]`` and ``x1[k-j-1]`` (the state at the start of the increment). It is the
    discrete form of a Duhem operator ``dy = g(y, x, sign dx) dx`` (Bouc–Wen, Dahl,
    Coleman–Hodgdon; A. Visintin, *Differential Models of Hysteresis*, 1994) followed by
    linear dynamics in the output increments: at a held input every output level is an
    equilibrium (the model has no leak towards a DC gain), and the branch slope after a
    reversal depends on the state, so minor loops differ from the major loop. Written as a
    polynomial NARX (eq. 3–4) the increments are pairs of terms with opposite coefficients,
    ``b (x[k-j]·m − x[k-j-1]·m)``, and the output-lag coefficients sum to 1; the pairing is
    the tie. Free least-squares coefficients would break it by rounding-size amounts, which
    turn into a slow spurious leak of the free-run output and a jump at every reversal of
    the inverse.

    Parameters
    ----------
    delay : int
        Input delay d ≥ 1 (samples).
    y_lags : int
        ``n_y``: output lags (``n_y − 1`` increment terms besides ``y[k-1]``).
    x_lags : int
        ``n_x``: input-increment lags ``d … d+n_x−1``.
    degree : int
        Degree of the state monomials ``m``.
    state_lags : int
        ``n_s``: output lags in the state of the monomials (1 ≤ n_s ≤ ``y_lags``). With
        ``n_s = 1`` the Duhem state is the output itself. When the hysteresis acts before
        linear dynamics (a lag after a Prandtl–Ishlinskii or Preisach operator), its state is
        the lag's *input*, a linear combination of the output lags
        (``v_{k-1} ∝ y_k − φ y_{k-1}`` for a first-order lag), which ``n_s = n_y`` lets the
        monomials express.

    Returns
    -------
    TiedTermSet
    """
    d = int(check_scalar(delay, "delay", integer=True, low=1))
    ny = int(check_scalar(y_lags, "y_lags", integer=True, low=1))
    nx = int(check_scalar(x_lags, "x_lags", integer=True, low=1))
    deg = int(check_scalar(degree, "degree", integer=True, nonnegative=True))
    ns = int(check_scalar(state_lags, "state_lags", integer=True, low=1, high=ny))
    state_y = tuple(f"y[k-{i}]" for i in range(1, ns + 1))
    index: dict[str, int] = {}
    cols: list[dict[int, float]] = []

    def idx(text: str) -> int:
        key = str(as_terms([text])[0])
        return index.setdefault(key, len(index))

    offset_term = idx("y[k-1]")
    for i in range(1, ny):
        cols.append({idx(f"y[k-{i}]"): 1.0, idx(f"y[k-{i + 1}]"): -1.0})
    for j in range(d, d + nx):
        for m in _monomials((*state_y, f"x1[k-{j + 1}]"), deg):
            tail = "" if m == "1" else "*" + m
            for pre in ("", f"sign(dx1[k-{j}])*"):
                a, b = idx(f"{pre}x1[k-{j}]{tail}"), idx(f"{pre}x1[k-{j + 1}]{tail}")
                col: dict[int, float] = {}
                col[a] = col.get(a, 0.0) + 1.0
                col[b] = col.get(b, 0.0) - 1.0
                cols.append(col)
    n = len(index)
    basis = np.zeros((n, len(cols)))
    for c, col in enumerate(cols):
        for r, v in col.items():
            basis[r, c] += v
    offset = np.zeros(n)
    offset[offset_term] = 1.0
    terms = tuple(sorted(index, key=index.__getitem__))
    return TiedTermSet(terms, tuple(map(tuple, basis.tolist())), tuple(offset.tolist()))


#: default Bouc–Wen operator shapes, in units of 1/(the output's standard deviation)
OPERATOR_G = (0.2, 0.6, 2.0)
OPERATOR_H = (-2.0, -0.6, -0.2, 0.2, 0.6, 2.0)


def bouc_wen_operator_set(
    y_scale: float,
    *,
    delay: int = 1,
    y_lags: int = 3,
    x_lags: int = 3,
    g: Sequence[float] = OPERATOR_G,
    h: Sequence[float] = OPERATOR_H,
) -> list[str]:
    """An ARX model plus a bank of Bouc–Wen operators of the output (grey-box candidates).

    .. math::

        y_k = \\sum_{i=1}^{n_y} a_i y_{k-i} + \\sum_{j=d}^{d+n_x-1} b_j x_{k-j}
              + \\sum_{r} c_r\\,w^{(r)}_{k-1},
        \\qquad w^{(r)} = \\mathrm{bw}(y;\\,g_r, h_r)

    for every pair ``(g_r, h_r)`` of the grid ``g × h`` divided by ``y_scale``. It is the
    structure of a mass–spring system with a Bouc–Wen element (the benchmark law
    ``m ÿ + c ẏ + k y + z = u``, ``z`` a Bouc–Wen operator of ``y``) discretised, with the
    unknown shape of ``z`` spanned by operators of fixed shape and fitted weights, as the
    play-operator weights of a Prandtl–Ishlinskii model are: the operators carry the
    hysteresis memory that finite lags of ``y`` and signs of its increments can only
    approximate. Fit with ``term_set_criteria=("all",)`` and refine in free run.

    Parameters
    ----------
    y_scale : float
        The output's scale, e.g. the standard deviation of the training output (its unit).
    delay : int
        Input delay d ≥ 0 (samples).
    y_lags, x_lags : int
        ``n_y`` output lags and ``n_x`` input lags.
    g, h : sequence of float
        The shape grid, dimensionless (times ``1/y_scale``); each shape is rounded to three
        significant digits so that the terms print readably.

    Returns
    -------
    list of str
        The terms, for ``structure_search(..., term_sets={name: terms})``.
    """
    scale = check_scalar(y_scale, "y_scale", positive=True)
    d = int(check_scalar(delay, "delay", integer=True, nonnegative=True))
    ny = int(check_scalar(y_lags, "y_lags", integer=True, low=1))
    nx = int(check_scalar(x_lags, "x_lags", integer=True, low=1))
    if not len(g) or not len(h):
        raise InputError("g" if not len(g) else "h", "needs at least one shape value")
    shapes = {(float(f"{gi / scale:.3g}"), float(f"{hi / scale:.3g}")) for gi in g for hi in h}
    terms = [f"y[k-{i}]" for i in range(1, ny + 1)]
    terms += [f"x1[k-{j}]" for j in range(d, d + nx)]
    terms += [str(bouc_wen_output(a, b).at(1)) for a, b in sorted(shapes)]
    return terms


# ----------------------------------------------------------------- candidates


@dataclass(frozen=True)
class SearchCandidate:
    """One configuration of the search grid (a task of :func:`structure_search`).

    Attributes
    ----------
    name : str
        Short description, e.g. ``"deg2 y2 x1-2 dx,dy aic"``.
    terms : tuple of str
        The candidate terms (before selection).
    criterion : str
        ``"aic"``, ``"bic"``, ``"fpe"`` (FROLS with that criterion) or ``"all"`` (least
        squares on every candidate).
    degree, y_lags, x_lags, signs : optional
        The grid coordinates (``None`` for an explicit term set).
    """

    name: str
    terms: tuple[str, ...]
    criterion: str
    degree: int | None = None
    y_lags: int | None = None
    x_lags: tuple[int, ...] | None = None
    signs: tuple[str, ...] | None = None
    tied: TiedTermSet | None = None

    def as_dict(self) -> dict[str, Any]:
        """The configuration as a JSON-friendly dict (without the term list)."""
        return {
            "name": self.name,
            "criterion": self.criterion,
            "degree": self.degree,
            "y_lags": self.y_lags,
            "x_lags": None if self.x_lags is None else list(self.x_lags),
            "signs": None if self.signs is None else list(self.signs),
            "n_candidates": len(self.terms),
            "tied": self.tied is not None,
        }


def _drop_early_input_lags(terms: Sequence[Term], delay: int) -> list[Term]:
    return [
        t
        for t in terms
        if all(f.lag >= delay for f in t.factors if f.signal.kind in _INPUT_KINDS)
    ]


def _grid(
    n_inputs: int,
    degrees,
    y_lags,
    x_lags,
    sign_sets,
    criteria,
    term_sets,
    set_criteria,
    delay,
    constant,
    max_candidates,
) -> tuple[list[SearchCandidate], list[tuple[str, str]]]:
    cands, skipped = [], []
    for deg, ny, nx, signs, crit in itertools.product(
        degrees, y_lags, x_lags, sign_sets, criteria
    ):
        xl = tuple(range(delay, delay + nx))
        sig = base_signals(
            n_inputs,
            sign_dinput="dx" in signs,
            sign_doutput="dy" in signs,
            sign_input="x" in signs,
            sign_output="y" in signs,
        )
        terms = candidate_terms(
            n_inputs, degree=deg, y_lags=ny, x_lags=list(xl), signals=sig, constant=constant
        )
        label = ",".join(signs) if signs else "no sign"
        name = f"deg{deg} y{ny} x{xl[0]}-{xl[-1]} {label} {crit}"
        if len(terms) > max_candidates:
            skipped.append((name, f"skipped: {len(terms)} candidates > max_candidates"))
            continue
        cands.append(
            SearchCandidate(name, tuple(map(str, terms)), crit, deg, ny, xl, tuple(signs))
        )
    for set_name, terms in (term_sets or {}).items():
        if isinstance(terms, TiedTermSet):
            early = _drop_early_input_lags(as_terms(terms.terms), delay)
            if len(early) != len(terms.terms):
                raise InputError("term_sets", f"tied set {set_name!r} reads the input at a lag "
                                              f"below the delay {delay}")
            cands.append(SearchCandidate(f"{set_name} tied", terms.terms, "all", tied=terms))
            continue
        ts = _drop_early_input_lags(as_terms(terms), delay)
        if not ts:
            raise InputError("term_sets", f"set {set_name!r} has no term at input lags ≥ {delay}")
        for crit in set_criteria:
            cands.append(SearchCandidate(f"{set_name} {crit}", tuple(map(str, ts)), crit))
    return cands, skipped


# ----------------------------------------------------------------- one task


def _stack(model: PolynomialNARX, recs, start: int) -> tuple[np.ndarray, np.ndarray]:
    psis, ys = [], []
    for xa, ya in recs:
        if ya.shape[0] <= start + 1:
            continue
        psi = model.regressor_matrix(xa, ya)  # rows model.start … N-1
        off = start - model.start
        psis.append(psi[off:])
        ys.append(ya[start:])
    if not ys:
        raise InputError("y", "the training records are shorter than the largest lag")
    return np.vstack(psis), np.concatenate(ys)


def _fit_ls(cand: SearchCandidate, train, n_inputs: int, start: int) -> PolynomialNARX:
    """Least squares / FROLS (eq. 6–7) on the stacked training records."""
    terms = as_terms(cand.terms)
    probe = PolynomialNARX(terms, np.zeros(len(terms)), n_inputs=n_inputs)
    # one sample more than the lags: the increment signals sign(Δ·) of a record's first
    # sample are undefined (0), so no row reads them
    psi, target = _stack(probe, train, max(start, probe.start) + 1)
    if cand.tied is not None:
        return _fit_tied(cand.tied, terms, psi, target, train, n_inputs)
    if cand.criterion == "all":
        idx = list(range(len(terms)))
    else:
        res = frols(psi, target, criterion=cand.criterion)
        idx = [int(i) for i in res.order[: res.n_selected]]
        if len(idx) > 1:
            idx = prune_one_step(psi, target, idx, criterion=cand.criterion)
        idx = sorted(idx)
    if psi.shape[0] <= len(idx):
        raise InputError("y", f"{psi.shape[0]} training samples are too few for {len(idx)} terms")
    chosen = [terms[i] for i in idx]
    theta = least_squares(psi[:, idx], target, [str(t) for t in chosen])
    scale = max(float(np.max(np.abs(ya))) for _, ya in train)
    return PolynomialNARX(chosen, theta, n_inputs=n_inputs, metadata={"output_scale": scale})


def _fit_tied(tied, terms, psi, target, train, n_inputs) -> PolynomialNARX:
    """Least squares in the free parameters p of θ = offset + T p."""
    T, off = tied.basis_array(), tied.offset_array()
    if psi.shape[0] <= T.shape[1]:
        raise InputError("y", f"{psi.shape[0]} training samples are too few for "
                              f"{T.shape[1]} parameters")
    A = psi @ T
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    p = np.linalg.lstsq(A / scale, target - psi @ off, rcond=None)[0] / scale
    theta = off + T @ p
    out_scale = max(float(np.max(np.abs(ya))) for _, ya in train)
    return PolynomialNARX(terms, theta, n_inputs=n_inputs, metadata={"output_scale": out_scale})


def _validate(model: PolynomialNARX, val) -> tuple[float, float, bool]:
    """Pooled free-run nRMSE (eq. 8) and RMSE over the scored part of the validation records.

    Each record ``(x, y, first)`` is simulated from its first ``model.start`` measured
    samples and scored from sample ``first`` on.
    """
    err, ref = [], []
    for xa, ya, first in val:
        yhat = model.free_run(xa, ya[: model.start], on_divergence="flag")
        if model.last_divergence_ is not None:
            return math.inf, math.inf, True
        err.append(yhat[first:] - ya[first:])
        ref.append(ya[first:])
    e, r = np.concatenate(err), np.concatenate(ref)
    if not np.all(np.isfinite(e)):
        return math.inf, math.inf, True
    den = float(np.linalg.norm(r - r.mean()))
    return float(np.linalg.norm(e) / den), float(np.sqrt(np.mean(e * e))), False


def _row(cand, stage, model, t, val, status=None) -> dict[str, Any]:
    row = {
        "name": cand.name,
        "stage": stage,
        "terms": None if model is None else model.n_terms,
        "fit_s": t,
        "nrmse": math.inf,
        "rmse": math.inf,
        "status": status or "ok",
        "config": cand.as_dict(),
        "model_terms": None,
        "coefficients": None,
    }
    if model is not None:
        row["model_terms"] = [str(s) for s in model.terms]
        row["coefficients"] = [float(c) for c in model.coefficients]
        if status is None:
            nr, rm, diverged = _validate(model, val)
            row.update(nrmse=nr, rmse=rm, status="diverged (validation)" if diverged else "ok")
    return row


def _search_task(shared: Mapping[str, Any], cand: SearchCandidate, seed: int) -> list[dict]:
    """Fit one candidate and its refined / pruned variants; return their table rows."""
    train, val = shared["train"], shared["val"]
    m, opts = shared["n_inputs"], shared["options"]
    rows = []
    t0 = time.perf_counter()
    try:
        ls_model = _fit_ls(cand, train, m, shared["start"])
    except HystnarxError as exc:
        return [_row(cand, "ls", None, time.perf_counter() - t0, val, f"failed: {exc}")]
    rows.append(_row(cand, "ls", ls_model, time.perf_counter() - t0, val))
    if not opts["refine"]:
        return rows
    xs, ys = [xa for xa, _ in train], [ya for _, ya in train]
    ropts = dict(opts["refine_options"])
    if cand.tied is not None:
        ropts.update(basis=cand.tied.basis_array(), offset=cand.tied.offset_array())
    try:
        ref_model, _ = refine_free_run(ls_model, xs, ys, **ropts)
    except ConvergenceError:
        rows.append(
            _row(cand, "refined", None, time.perf_counter() - t0, val,
                 "diverged (refinement)")
        )
        return rows
    except HystnarxError as exc:
        rows.append(_row(cand, "refined", None, time.perf_counter() - t0, val,
                         f"failed: {exc}"))
        return rows
    rows.append(_row(cand, "refined", ref_model, time.perf_counter() - t0, val))
    max_terms = opts["prune"]
    if max_terms is None or ref_model.n_terms <= max_terms or cand.tied is not None:
        return rows
    try:
        pruned, _ = prune_free_run(
            ref_model, xs, ys, max_terms=max_terms, tol=0.0, **opts["prune_options"]
        )
        pruned, _ = refine_free_run(pruned, xs, ys, **opts["refine_options"])
    except ConvergenceError:
        rows.append(_row(cand, "pruned", None, time.perf_counter() - t0, val,
                         "diverged (pruning)"))
        return rows
    except HystnarxError as exc:
        rows.append(_row(cand, "pruned", None, time.perf_counter() - t0, val,
                         f"failed: {exc}"))
        return rows
    rows.append(_row(cand, "pruned", pruned, time.perf_counter() - t0, val))
    return rows


# ----------------------------------------------------------------- result


@dataclass
class SearchResult:
    """Outcome of :func:`structure_search`.

    Attributes
    ----------
    rows : list of dict
        One row per fitted model (a candidate's least-squares, refined and pruned variants),
        ranked: non-diverging accepted models by validation nRMSE first, then the others.
        Keys: ``rank`` (None when not eligible), ``name``, ``stage`` (``"ls"``,
        ``"refined"``, ``"pruned"``), ``terms``, ``fit_s``, ``nrmse`` and ``rmse`` (free run
        on the validation part; RMSE in the output's unit), ``status``, ``config``,
        ``model_terms``, ``coefficients`` and any column added by the ``accept`` hook.
    best_model_ : PolynomialNARX
        The returned model (see ``refit`` in :func:`structure_search`).
    best_ : dict
        The row of the winning candidate.
    input_delay_ : int
        The input delay used (estimated or given), samples.
    n_workers : int
        Workers of the run (1 = in-process).
    wall_s : float
        Wall time of the candidate fits in s.
    """

    rows: list[dict[str, Any]]
    best_model_: PolynomialNARX
    best_: dict[str, Any]
    input_delay_: int
    n_workers: int
    wall_s: float
    extra_columns: tuple[str, ...] = field(default=())

    def model(self, row: Mapping[str, Any] | int) -> PolynomialNARX:
        """The model of a row (or of the row with that rank)."""
        if isinstance(row, (int, np.integer)):
            row = next(r for r in self.rows if r["rank"] == row)
        if row["model_terms"] is None:
            raise InputError("row", f"candidate {row['name']!r} has no model ({row['status']})")
        return PolynomialNARX(row["model_terms"], row["coefficients"],
                              n_inputs=self.best_model_.n_inputs)

    def table(self, max_rows: int | None = 25) -> str:
        """The ranked table as text (``max_rows=None``: every row)."""
        cols = ["rank", "candidate", "stage", "terms", "fit s", "nRMSE val", "RMSE val"]
        cols += [*list(self.extra_columns), "status"]
        lines = []
        shown = self.rows if max_rows is None else self.rows[:max_rows]
        for r in shown:
            cells = [
                "-" if r["rank"] is None else str(r["rank"]),
                r["name"],
                r["stage"],
                "-" if r["terms"] is None else str(r["terms"]),
                f"{r['fit_s']:.2f}",
                _fmt(r["nrmse"]),
                _fmt(r["rmse"]),
                *[str(r.get(c, "")) for c in self.extra_columns],
                r["status"],
            ]
            lines.append(cells)
        widths = [max(len(c), *(len(row[i]) for row in lines)) if lines else len(c)
                  for i, c in enumerate(cols)]
        out = ["  ".join(c.ljust(w) for c, w in zip(cols, widths)).rstrip()]
        out += ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in lines]
        if max_rows is not None and len(self.rows) > max_rows:
            out.append(f"... {len(self.rows) - max_rows} more rows")
        out.append(
            f"input delay {self.input_delay_} samples; {len(self.rows)} models; "
            f"{self.wall_s:.1f} s on {self.n_workers} worker(s)"
        )
        return "\n".join(out)


def _fmt(v: float) -> str:
    return "inf" if not math.isfinite(v) else f"{v:.3e}"


# ----------------------------------------------------------------- entry point


def _split(recs, fraction: float, lead: int):
    """Training parts (heads of the records) and validation records (scored tails).

    A validation record is the whole record: the model runs in free run from the record's
    start through its training part (warm-up, not scored) into the held-out tail, so the
    hysteresis memory (sign signals, the branch it is on) is the model's own at the split.
    """
    train, val = [], []
    for i, (xa, ya) in enumerate(recs):
        n = ya.shape[0]
        cut = round(n * (1.0 - fraction))
        if cut <= lead + 2 or n - cut < 2:
            raise InputError(
                "validation_fraction",
                f"leaves record {i} ({n} samples) without enough training or validation "
                f"samples for lags up to {lead}",
            )
        train.append((xa[:cut], ya[:cut]))
        val.append((xa, ya, cut))
    return train, val


def structure_search(
    x: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    *,
    degrees: Sequence[int] = (1, 2),
    y_lags: int | Sequence[int] = (1, 2),
    x_lags: int | Sequence[int] = (1, 2),
    sign_sets: Sequence[Sequence[str]] = SIGN_SETS,
    criteria: Sequence[str] = ("aic",),
    term_sets: Mapping[str, Sequence[Term | str] | TiedTermSet] | None = None,
    term_set_criteria: Sequence[str] | None = None,
    constant: bool = True,
    refine: bool = True,
    prune: int | None = None,
    refine_options: Mapping[str, Any] | None = None,
    prune_options: Mapping[str, Any] | None = None,
    validation_fraction: float = 0.25,
    validation: tuple[Any, Any] | None = None,
    input_delay: int | str = "auto",
    max_delay: int = 10,
    max_candidates: int = 400,
    refit: bool = False,
    accept: Callable[[PolynomialNARX, Mapping[str, Any]], bool | Mapping[str, Any]]
    | None = None,
    scheduler: Any = None,
    n_workers: int | None = None,
    seed: int = 0,
    progress: bool | Callable[[int, int, int], None] = False,
) -> SearchResult:
    """Search model structures; rank them by free-run error on held-out data.

    See the module docstring for the procedure (split, input delay, candidates, ranking,
    refit).

    Parameters
    ----------
    x : array_like, shape (N,) or (N, m), or a list of such records
        Input(s), in the input's unit (e.g. V).
    y : array_like, shape (N,), or a list of such records
        Measured output (e.g. V or m), one per input record.
    degrees : sequence of int
        Polynomial degrees ℓ of the grid (eq. 4).
    y_lags : int or sequence of int
        Output lags of the grid: each value n gives lags ``1 … n``.
    x_lags : int or sequence of int
        Number of input lags of the grid: each value n gives lags ``d … d+n−1`` with d the
        input delay.
    sign_sets : sequence of sequence of str
        Sign-signal sets, each a subset of ``"dx"`` (sign Δx, the paper's φ), ``"dy"``
        (sign Δy), ``"x"`` (sign x), ``"y"`` (sign y); ``()`` is no sign signal.
    criteria : sequence of str
        ``"aic"``, ``"bic"``, ``"fpe"`` (FROLS with that criterion and one-step backward
        pruning) and/or ``"all"`` (least squares on every candidate term).
    term_sets : mapping of str to sequence of terms, optional
        Explicit candidate sets searched besides the grid (e.g. physics-motivated
        regressors); terms reading an input at a lag below the delay are dropped. A
        :class:`TiedTermSet` value (e.g. :func:`rate_independent_set`) is fitted with its
        coefficient ties (least squares in its free parameters, no term selection, once,
        whatever the criteria; refined with the same ties, never pruned).
    term_set_criteria : sequence of str, optional
        Criteria for the explicit term sets (default: ``criteria``).
    constant : bool
        Include the constant term in the grid's candidates.
    refine : bool
        Also refine each least-squares model in free run on the training part
        (:func:`~hystnarx.refine.refine_free_run`); both compete.
    prune : int, optional
        Also reduce each refined model with more terms than this by free-run elimination
        (:func:`~hystnarx.refine.prune_free_run`, ``tol=0``) and refine it again.
    refine_options, prune_options : mapping, optional
        Keyword arguments for :func:`~hystnarx.refine.refine_free_run` (e.g.
        ``max_nfev``) and :func:`~hystnarx.refine.prune_free_run` (e.g. ``refine_nfev``).
    validation_fraction : float
        Fraction at the end of each record held out for validation (0 < f < 1).
    validation : (x_val, y_val), optional
        Explicit validation record(s) instead of the split; each is simulated from its own
        first samples (the ``max lag`` of the grid), which are not scored.
    input_delay : "auto" or int
        Input dead time in samples; ``"auto"`` estimates it on the training part
        (:func:`estimate_input_delay`, up to ``max_delay``).
    max_delay : int
        Largest delay ``"auto"`` considers.
    max_candidates : int
        Grid points with more candidate terms than this are reported as skipped.
    refit : bool
        Fit the winning configuration again on the whole records (training + validation).
    accept : callable, optional
        ``accept(model, row)`` for every non-diverging model, in the calling process. It
        returns a bool (False: not eligible) or a mapping whose entries become table columns
        and whose optional ``"accept"`` entry (default True) decides eligibility. The hook
        for verdicts computed by higher layers (e.g. invertibility).
    scheduler, n_workers, seed, progress
        Passed to :func:`hystnarx.execution.run_tasks` (``scheduler=None``: local processes,
        ``"local"`` or ``"tcp://host:8786"``: Dask; ``n_workers=1``: in-process).

    Returns
    -------
    SearchResult
        The ranked table and the best model (``best_model_``).

    Raises
    ------
    InputError
        Bad arguments or data.
    ConvergenceError
        When no candidate gives a non-diverging, accepted model.

    Examples
    --------
    >>> res = structure_search(x, y, degrees=(1, 2), y_lags=(1,), x_lags=(1,))  # doctest: +SKIP
    >>> print(res.table())                                                       # doctest: +SKIP
    >>> model = res.best_model_                                                  # doctest: +SKIP
    """
    recs = _records(x, y, "x", "y")
    n_inputs = recs[0][0].shape[1]
    for xa, _ya in recs:
        for i in range(n_inputs):
            if np.ptp(xa[:, i]) == 0:
                raise InputError("x", f"input x{i + 1} is constant; it cannot excite the model")
    degrees = [int(check_scalar(d, "degrees", integer=True, low=1)) for d in degrees]
    ylags = _lag_values(y_lags, "y_lags")
    xlags = _lag_values(x_lags, "x_lags")
    sign_sets = [tuple(s) for s in sign_sets]
    for s in sign_sets:
        for v in s:
            check_choice(v, "sign_sets", ("dx", "dy", "x", "y"))
    criteria = list(criteria)
    if not criteria:
        raise InputError("criteria", "is empty")
    for c in criteria:
        check_choice(c, "criteria", SEARCH_CRITERIA)
    set_criteria = criteria if term_set_criteria is None else list(term_set_criteria)
    if not set_criteria:
        raise InputError("term_set_criteria", "is empty")
    for c in set_criteria:
        check_choice(c, "term_set_criteria", SEARCH_CRITERIA)
    if not degrees or not sign_sets:
        raise InputError("degrees" if not degrees else "sign_sets", "is empty")
    fraction = check_scalar(validation_fraction, "validation_fraction", low=0.0, high=1.0)
    if validation is None and not 0.0 < fraction < 1.0:
        raise InputError("validation_fraction", f"must be in (0, 1), got {fraction:g}")
    if prune is not None:
        prune = int(check_scalar(prune, "prune", integer=True, low=1))
    max_delay = int(check_scalar(max_delay, "max_delay", integer=True, nonnegative=True))
    max_candidates = int(check_scalar(max_candidates, "max_candidates", integer=True, low=1))
    explicit_lag = max(
        (max_lag_of(as_terms(t.terms if isinstance(t, TiedTermSet) else t))
         for t in (term_sets or {}).values()),
        default=0,
    )

    # the delay is estimated on the training part only
    lead_guess = max(max(ylags), max_delay + max(xlags), explicit_lag, 1)
    if input_delay == "auto":
        if validation is None:
            pre_train, _ = _split(recs, fraction, lead_guess)
        else:
            pre_train = recs
        delay = estimate_input_delay(
            [a for a, _ in pre_train], [b for _, b in pre_train], max_delay=max_delay
        )
    elif isinstance(input_delay, str):
        raise InputError("input_delay", f"must be 'auto' or an integer, got {input_delay!r}")
    else:
        delay = int(check_scalar(input_delay, "input_delay", integer=True, nonnegative=True))
    lead = max(max(ylags), delay + max(xlags) - 1, explicit_lag, 1)
    if validation is None:
        train, val = _split(recs, fraction, lead)
    else:
        train = recs
        val = [(xv, yv, lead) for xv, yv in
               _records(validation[0], validation[1], "validation x", "validation y")]
        for i, (_, yv, _) in enumerate(val):
            if yv.shape[0] <= lead + 1:
                raise InputError("validation", f"record {i} is shorter than the lags ({lead})")
        if val[0][0].shape[1] != n_inputs:
            raise InputError("validation", "has a different number of inputs than x")

    cands, skipped = _grid(
        n_inputs, degrees, ylags, xlags, sign_sets, criteria, term_sets, set_criteria, delay,
        constant, max_candidates,
    )
    if not cands:
        raise InputError("max_candidates", "every grid point has too many candidate terms")
    shared = {
        "train": train,
        "val": val,
        "lead": lead,
        "start": lead,
        "n_inputs": n_inputs,
        "options": {
            "refine": bool(refine),
            "prune": prune,
            "refine_options": dict(refine_options or {}),
            "prune_options": dict(prune_options or {}),
        },
    }
    t0 = time.perf_counter()
    results = run_tasks(
        _search_task, cands, shared=shared, seed=seed, scheduler=scheduler,
        n_workers=n_workers, progress=progress,
    )
    wall = time.perf_counter() - t0
    rows: list[dict[str, Any]] = []
    for res in results:
        if res.ok:
            rows.extend(res.value)
        else:
            rows.append(_row(res.config, "ls", None, res.time_s, val,
                             f"error: {res.error}"))
    for name, why in skipped:
        rows.append({"name": name, "stage": "-", "terms": None, "fit_s": 0.0, "nrmse": math.inf,
                     "rmse": math.inf, "status": why, "config": None, "model_terms": None,
                     "coefficients": None})
    extra = _apply_accept(rows, accept, n_inputs)
    eligible = sorted(
        (r for r in rows if r["status"] == "ok"), key=lambda r: (r["nrmse"], r["terms"])
    )
    rest = [r for r in rows if r["status"] != "ok"]
    for i, r in enumerate(eligible, start=1):
        r["rank"] = i
    for r in rest:
        r["rank"] = None
    if not eligible:
        raise ConvergenceError(
            "structure_search: every candidate diverged, failed or was rejected on the "
            "validation data; widen the grid or check the data"
        )
    best = eligible[0]
    best_model = PolynomialNARX(best["model_terms"], best["coefficients"], n_inputs=n_inputs)
    if refit:
        best_model = _refit(best, cands, recs, shared, lead, best_model)
    meta = dict(best_model.metadata)
    meta["structure_search"] = {
        "candidate": best["name"],
        "stage": best["stage"],
        "validation_nrmse": best["nrmse"],
        "input_delay": delay,
        "refit": bool(refit),
    }
    best_model = PolynomialNARX(best_model.terms, best_model.coefficients,
                                n_inputs=n_inputs, metadata=meta)
    used = workers_used(n_workers, scheduler)
    return SearchResult(eligible + rest, best_model, best, delay, used, wall, extra)


def _apply_accept(rows, accept, n_inputs) -> tuple[str, ...]:
    if accept is None:
        return ()
    columns: list[str] = []
    for r in rows:
        if r["status"] != "ok":
            continue
        model = PolynomialNARX(r["model_terms"], r["coefficients"], n_inputs=n_inputs)
        verdict = accept(model, dict(r))
        if isinstance(verdict, Mapping):
            ok = bool(verdict.get("accept", True))
            for k, v in verdict.items():
                if k == "accept":
                    continue
                if k in r:
                    raise InputError("accept", f"column {k!r} would overwrite a table column")
                r[k] = v
                if k not in columns:
                    columns.append(k)
        else:
            ok = bool(verdict)
        if not ok:
            r["status"] = "rejected (accept)"
    return tuple(columns)


def _refit(best, cands, recs, shared, lead, fallback) -> PolynomialNARX:
    """Fit the winning configuration on the whole records; keep it if it does not diverge."""
    cand = next(c for c in cands if c.name == best["name"])
    opts = shared["options"]
    rows = _search_task({**shared, "train": recs, "options": {
        **opts,
        "refine": best["stage"] != "ls",
        "prune": opts["prune"] if best["stage"] == "pruned" else None,
    }}, cand, 0)
    row = next((r for r in rows if r["stage"] == best["stage"]), None)
    if row is None or row["model_terms"] is None or row["status"] != "ok":
        return fallback
    return PolynomialNARX(row["model_terms"], row["coefficients"], n_inputs=fallback.n_inputs)
