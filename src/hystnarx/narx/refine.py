"""Output-error (simulation-error) refinement of an identified polynomial NARX model.

FROLS and least squares (paper eq. 6–7) minimise the *one-step-ahead* (equation) error
``Σ_k (y_k − ψ_kᵀθ)²``, in which every lagged output in the regressors ψ_k is the measured
one. A model is then used in *free run* (simulation), where those lagged outputs are the
model's own. The two criteria differ:

* with output measurement noise the regressors are noisy, and equation-error least squares
  is biased (errors-in-variables), the more so the lighter the damping and the higher the
  sample rate relative to the dynamics;
* even without noise the one-step error weights the prediction of the next sample, not the
  accumulated error over many samples that a simulation incurs.

:func:`refine_free_run` keeps the structure (the terms) of a model and re-optimises its
coefficients to minimise the free-run error itself,

    θ* = argmin_θ  Σ_r Σ_{k ∈ K_r} ( ŷ_k^{(r)}(θ) − y_k^{(r)} )²,

where ŷ^{(r)}(θ) is the free-run simulation of record ``r`` (every output-derived signal —
``y``, ``sign(dy)``, ``sign(y)`` — computed from the simulated output) and ``K_r`` the scored
samples. The minimisation is a nonlinear least-squares problem solved by
:func:`scipy.optimize.least_squares` (Levenberg–Marquardt by default), started from the
given (least-squares) coefficients. This is the classical output-error / simulation-error
criterion (Ljung, *System Identification*, §4.2 and §7.3; Piroddi & Spinelli 2003 for NARX).

The Jacobian is exact and compiled: the sensitivities ``s_k = ∂ŷ_k/∂θ`` obey the recursion
obtained by differentiating the model equation (eq. 3–4) along the simulation,

    s_k = ψ_k + Σ_{l=1}^{L} (∂ŷ_k/∂ŷ_{k−l}) s_{k−l},

with ``s_k = 0`` over the initial conditions. Sign signals are piecewise constant in the
output, so their derivative is zero almost everywhere (the residual is discontinuous where a
sign flips; in practice these flips are rare events and the Gauss–Newton steps are
unaffected). Models with hysteresis-operator signals (``bw(y; g, h)``, whose states the
compiled recursion does not follow) take a forward-difference Jacobian instead, one
simulation per coefficient. Simulation and sensitivities run in one ``numba`` kernel, O(N·L·P) per
evaluation for N samples, max lag L and P terms.

Divergence guard: a trial parameter vector whose simulation leaves ``|ŷ| ≤ limit`` (default
100 × the largest measured ``|y|``) gets, from the diverging sample on, the finite residual
``limit`` instead of NaN or infinity, so the optimiser rejects the step and shrinks it. When
the *starting* model already diverges, the coefficients are first fitted on the stretch of
data before the divergence, then on longer and longer stretches (continuation) until the
simulation of the whole data stays bounded.

:func:`prune_free_run` selects terms by the same criterion: backward elimination in which
each step drops the term whose removal costs least *free-run* error (estimated from the
sensitivity Jacobian, checked by simulation, then followed by a short refinement), as
opposed to the one-step error reduction ratio of FROLS (eq. 6–7) or the one-step backward
pruning of :func:`hystnarx.narx.identification.prune`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike
from scipy.optimize import least_squares as _scipy_least_squares

from .._validation import as_inputs, as_signal, check_choice, check_scalar
from ..errors import ConvergenceError, InputError
from .lowered import (
    OUTPUT_ROW,
    factor_product,
    sign,
    signal_matrix,
    term_product,
    update_operators,
)
from .model import PolynomialNARX
from .terms import Term, as_terms

__all__ = [
    "PruneInfo",
    "PruneStep",
    "RefineInfo",
    "free_run_rms",
    "prune_free_run",
    "refine_free_run",
]

METHODS = ("lm", "trf", "dogbox")
_MAX_PREFIX_ROUNDS = 30
INITIAL = ("measured", "zeros")


@dataclass(frozen=True)
class RefineInfo:
    """What :func:`refine_free_run` did.

    Attributes
    ----------
    rms_initial, rms_final : float
        RMS free-run error over the scored samples before and after refinement, in the
        output's unit (e.g. m). ``rms_initial`` counts a diverging start with the penalty.
    n_residuals : int
        Number of scored samples (over all records).
    nfev, njev : int
        Residual and Jacobian evaluations.
    diverged_trials : int
        Trial parameter vectors whose simulation diverged (penalised, see module docstring).
    initial_diverged : bool
        Whether the starting model diverged on the data.
    status : int
        ``scipy.optimize.least_squares`` status code (> 0: converged by a tolerance,
        0: ``max_nfev`` reached).
    message : str
        The optimiser's message.
    time_s : float
        Wall time of the refinement in s.
    """

    rms_initial: float
    rms_final: float
    n_residuals: int
    nfev: int
    njev: int
    diverged_trials: int
    initial_diverged: bool
    status: int
    message: str
    time_s: float


@njit(cache=True)
def simulate_sensitivity_kernel(
    S, start, table, coef, sdy_row, sy_row, limit, J, want_jac, shapes
):  # pragma: no cover - compiled
    """Free-run samples ``start … N-1`` of ``S`` in place and, if asked, their sensitivities.

    ``J`` (N, P) receives ``∂ŷ_k/∂θ_t``; rows before ``start`` must be zero. Output-derived
    rows of ``S`` are row 0 (``y``, differentiable) and the sign rows ``sdy_row`` and
    ``sy_row`` (derivative 0). Operator rows (``shapes``) are simulated, but ``J`` does not
    follow them (models with operators take a finite-difference Jacobian). Returns the
    first sample with ``not |ŷ| ≤ limit`` or -1.
    """
    term_start, f_sig, f_lag, f_pow = table
    n = S.shape[0]
    nt = coef.shape[0]
    max_lag = 0
    for j in range(f_lag.shape[0]):
        if f_sig[j] == OUTPUT_ROW and f_lag[j] > max_lag:
            max_lag = f_lag[j]
    g = np.zeros(max_lag + 1)
    flat = S.reshape(-1)
    R = S.shape[1]
    for k in range(start, n):
        acc = 0.0
        for lag in range(max_lag + 1):
            g[lag] = 0.0
        for t in range(nt):
            prod = term_product(flat, R, k, t, 1.0, table)
            acc += coef[t] * prod
            if want_jac:
                J[k, t] = prod
                for j in range(term_start[t], term_start[t + 1]):
                    if f_sig[j] != OUTPUT_ROW:
                        continue
                    # ∂(term)/∂y[k-lag_j]: p·y^(p-1) times the other factors (no division)
                    p = f_pow[j]
                    x = S[k - f_lag[j], OUTPUT_ROW]
                    d = coef[t] * (1.0 if p == 1 else p * x ** (p - 1))
                    d = factor_product(flat, R, k, d, term_start[t], j, table)
                    g[f_lag[j]] += factor_product(flat, R, k, d, j + 1, term_start[t + 1], table)
        if shapes.shape[0]:
            update_operators(S, k, acc, shapes)
        S[k, OUTPUT_ROW] = acc
        if not (abs(acc) <= limit):
            return k
        S[k, sdy_row] = sign(acc - S[k - 1, OUTPUT_ROW])
        S[k, sy_row] = sign(acc)
        if want_jac:
            for lag in range(1, max_lag + 1):
                gl = g[lag]
                if gl != 0.0:
                    for t in range(nt):
                        J[k, t] += gl * J[k - lag, t]
    return -1


@dataclass
class _Record:
    x: np.ndarray  # (N, m)
    y: np.ndarray  # (N,)
    first: int  # first scored sample


def _records(
    model: PolynomialNARX,
    x: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    skip: int,
    segments: Sequence[tuple[int, int]] | None,
) -> list[_Record]:
    multi = isinstance(x, (list, tuple)) and len(x) > 0 and isinstance(x[0], np.ndarray)
    if multi:
        if not isinstance(y, (list, tuple)) or len(y) != len(x):
            raise InputError("y", "must be a list of as many records as x")
        if segments is not None:
            raise InputError("segments", "only applies to a single record (x is a list)")
        pairs = [(xi, yi, f"x[{i}]", f"y[{i}]") for i, (xi, yi) in enumerate(zip(x, y))]
    else:
        pairs = [(x, y, "x", "y")]
    recs = []
    start = model.start
    for xi, yi, xn, yn in pairs:
        ya = as_signal(yi, yn)
        xa = as_inputs(xi, xn, n_samples=ya.shape[0])
        if xa.shape[1] != model.n_inputs:
            raise InputError(
                xn, f"has {xa.shape[1]} input column(s); the model has {model.n_inputs}"
            )
        recs.append(_Record(xa, ya, 0))
    if segments is not None:
        whole = recs[0]
        n = whole.y.shape[0]
        if len(segments) == 0:
            raise InputError("segments", "is empty")
        recs = []
        for i, seg in enumerate(segments):
            try:
                a, b = (int(v) for v in seg)
            except (TypeError, ValueError):
                raise InputError("segments", f"entry {i} must be a (start, stop) pair") from None
            if not 0 <= a < b <= n:
                raise InputError(
                    "segments", f"entry {i} = ({a}, {b}) is not within 0 ≤ start < stop ≤ {n}"
                )
            recs.append(_Record(whole.x[a:b], whole.y[a:b], 0))
    for i, r in enumerate(recs):
        r.first = max(start, skip)
        if r.y.shape[0] <= r.first:
            raise InputError(
                "skip" if skip >= start else "x",
                f"record {i} has {r.y.shape[0]} samples, none scored after the first "
                f"{r.first} (max lag {model.max_lag}, skip {skip})",
            )
    return recs


class _Problem:
    """Residuals and Jacobian of the free-run error, evaluated together and cached."""

    def __init__(self, model, recs, initial, limit):
        self.lowered = model.lowered()
        self.shapes = self.lowered.table.shapes
        self.start = self.lowered.start
        self.recs = recs
        self.limit = limit
        self.nt = model.n_terms
        self.S0 = []
        for r in recs:
            y0 = np.zeros(r.y.shape[0])
            if initial == "measured":
                y0[: self.start] = r.y[: self.start]
            self.S0.append(signal_matrix(y0, r.x, self.shapes))
        self.n_res = sum(r.y.shape[0] - r.first for r in recs)
        self._key = None
        self._res = None
        self._jac = None
        self.diverged = 0
        self.last_diverged = False
        self.last_bad = [-1] * len(recs)

    def evaluate(self, theta, want_jac):
        key = theta.tobytes()
        if key == self._key and (self._jac is not None or not want_jac):
            return self._res, self._jac
        exact = want_jac and not self.shapes.shape[0]
        res, jac, any_bad, self.last_bad = self._simulate(theta, exact)
        if want_jac and not exact:
            jac = self._forward_differences(theta, res)
        if any_bad:
            self.diverged += 1
        self.last_diverged = any_bad
        self._key, self._res, self._jac = key, res, jac
        return res, jac

    def _forward_differences(self, theta, res):
        """``∂e/∂θ`` by forward differences (steps √ε·max(1, |θ_t|)), for operator models,
        whose states the compiled sensitivities do not follow."""
        jac = np.empty((self.n_res, self.nt))
        for t in range(self.nt):
            step = np.sqrt(np.finfo(float).eps) * max(1.0, abs(theta[t]))
            shifted = theta.copy()
            shifted[t] += step
            jac[:, t] = (self._simulate(shifted, False)[0] - res) / step
        return jac

    def _simulate(self, theta, want_jac):
        table = self.lowered.table
        lay = table.layout
        res = np.empty(self.n_res)
        jac = np.empty((self.n_res, self.nt)) if want_jac else None
        o = 0
        any_bad = False
        last_bad = []
        for r, S0 in zip(self.recs, self.S0):
            S = S0.copy()
            n = S.shape[0]
            J = np.zeros((n, self.nt)) if want_jac else np.zeros((1, 1))
            bad = simulate_sensitivity_kernel(
                S,
                self.start,
                table.arrays,
                theta,
                lay.sign_doutput,
                lay.sign_output,
                self.limit,
                J,
                want_jac,
                self.shapes,
            )
            last_bad.append(int(bad))
            m = n - r.first
            yhat = S[:, 0]
            if bad >= 0:
                any_bad = True
                yhat = yhat.copy()
                yhat[bad:] = np.nan
            e = yhat[r.first :] - r.y[r.first :]
            if bad >= 0:
                e = np.where(np.isfinite(e), e, self.limit)
                if want_jac:
                    J[bad:] = 0.0
            res[o : o + m] = e
            if want_jac:
                jac[o : o + m] = J[r.first :]
            o += m
        return res, jac, any_bad, last_bad

    def fun(self, theta):
        return self.evaluate(np.ascontiguousarray(theta, dtype=np.float64), False)[0]

    def jac(self, theta):
        return self.evaluate(np.ascontiguousarray(theta, dtype=np.float64), True)[1]


class _Tied:
    """The parametrisation θ = offset + T p of :func:`refine_free_run` (identity if T is None)."""

    def __init__(self, basis, offset, theta0: np.ndarray) -> None:
        nt = theta0.shape[0]
        if basis is None:
            if offset is not None:
                raise InputError("offset", "needs basis")
            self.T = None
            self.off = np.zeros(nt)
            self.p0 = theta0.copy()
            return
        T = np.asarray(basis, dtype=np.float64)
        if T.ndim != 2 or T.shape[0] != nt or T.shape[1] < 1:
            raise InputError("basis", f"must have shape ({nt}, n_p) with n_p ≥ 1, got {T.shape}")
        off = np.zeros(nt) if offset is None else np.asarray(offset, dtype=np.float64)
        if off.shape != (nt,):
            raise InputError("offset", f"must have shape ({nt},), got {off.shape}")
        if not (np.all(np.isfinite(T)) and np.all(np.isfinite(off))):
            raise InputError("basis", "basis and offset must be finite")
        p0 = np.linalg.lstsq(T, theta0 - off, rcond=None)[0]
        gap = float(np.max(np.abs(off + T @ p0 - theta0)))
        if gap > 1e-9 * max(1.0, float(np.max(np.abs(theta0)))):
            raise InputError("basis", f"the model's coefficients are not offset + basis @ p "
                                      f"(off by {gap:.3g})")
        self.T, self.off, self.p0 = T, off, p0

    def theta(self, p: np.ndarray) -> np.ndarray:
        return p if self.T is None else np.ascontiguousarray(self.off + self.T @ p)

    def fun(self, prob):
        return lambda p: prob.fun(self.theta(p))

    def jac(self, prob):
        if self.T is None:
            return prob.jac
        return lambda p: prob.jac(self.theta(p)) @ self.T


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e * e)))


def _problem(base, x, y, skip, segments, initial, limit) -> _Problem:
    """The free-run least-squares problem over the records, with its divergence limit."""
    recs = _records(base, x, y, skip, segments)
    scale = max(float(np.max(np.abs(r.y))) for r in recs)
    if limit is None:
        limit = 100.0 * scale if scale > 0 else 1e12
    else:
        limit = check_scalar(limit, "limit", positive=True)
    prob = _Problem(base, recs, initial, limit)
    if prob.n_res < base.n_terms:
        raise InputError(
            "y", f"{prob.n_res} scored samples cannot determine {base.n_terms} coefficients"
        )
    return prob


def refine_free_run(
    model: PolynomialNARX,
    x: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    *,
    skip: int = 0,
    segments: Sequence[tuple[int, int]] | None = None,
    initial: str = "measured",
    max_nfev: int = 200,
    method: str = "lm",
    limit: float | None = None,
    tol: float = 1e-10,
    basis: ArrayLike | None = None,
    offset: ArrayLike | None = None,
) -> tuple[PolynomialNARX, RefineInfo]:
    """Re-optimise a model's coefficients to minimise its free-run (simulation) error.

    The structure (terms) is kept; the coefficients start from ``model.coefficients``
    (typically the one-step least-squares estimate, eq. 7) and minimise
    ``Σ (ŷ_k − y_k)²`` over the scored samples of every record, where ŷ is the free-run
    simulation (see the module docstring for the criterion, the compiled sensitivity
    Jacobian and the divergence guard).

    When it helps: one-step least squares is biased for free-run use whenever the output
    is measured with noise (the lagged outputs in the regressors are noisy) and when the
    dynamics are slow relative to the sample rate or lightly damped (the one-step error
    then hardly constrains the long-horizon behaviour). When the model structure is exact
    and the data are noise-free, least squares is already optimal and refinement changes
    little.

    Parameters
    ----------
    model : PolynomialNARX
        The model to refine. Noise terms (``e``), if any, are dropped (free run does not
        use them).
    x : array_like, shape (N,) or (N, m), or a list of such
        Input record(s), in the model's input units.
    y : array_like, shape (N,), or a list of such
        Measured output record(s), one per input record, in the output unit (e.g. m).
        Several records (e.g. experiments, or periods) are simulated separately, each with
        its own initial conditions, and their errors are pooled. For a periodic excitation
        with independent noise per period, passing the period average (and the input of
        one or two periods with ``skip`` one period) lowers the noise in the target.
    skip : int
        Number of samples at the start of each record excluded from the criterion (a
        warm-up transient); the first ``model.start`` samples (initial conditions) are
        never scored. Default 0.
    segments : sequence of (start, stop), optional
        Split a single record into segments ``x[start:stop]``, each simulated from its
        own initial conditions (multiple shooting without continuity constraints).
    initial : {"measured", "zeros"}
        Initial conditions of each record's simulation: its first ``model.start`` measured
        output samples, or zeros (a record starting from rest).
    max_nfev : int
        Maximum number of residual evaluations of the optimiser.
    method : {"lm", "trf", "dogbox"}
        :func:`scipy.optimize.least_squares` method (``"lm"``: Levenberg–Marquardt).
    limit : float, optional
        Output magnitude beyond which a trial simulation counts as diverged; default
        100 × the largest ``|y|`` of the data.
    tol : float
        ``ftol`` and ``xtol`` of the optimiser.
    basis, offset : array_like, optional
        A linear parametrisation ``θ = offset + basis @ p`` (``basis`` of shape
        ``(n_terms, n_p)``, ``offset`` of shape ``(n_terms,)``, default zeros): only ``p``
        is optimised, so linear constraints between the coefficients hold exactly (e.g.
        the paired input-increment coefficients of a rate-independent model,
        :func:`~hystnarx.narx.search.rate_independent_set`). ``model.coefficients`` must
        lie in that affine space.

    Returns
    -------
    model : PolynomialNARX
        Same terms, refined coefficients; ``metadata["refinement"]`` records the criterion
        and the RMS errors before and after.
    info : RefineInfo
        Diagnostics (RMS errors, evaluations, diverged trials, time).

    Raises
    ------
    InputError
        Bad arguments, records too short, or fewer scored samples than coefficients.
    ConvergenceError
        When even the refined model diverges on the data (the starting model was unstable
        and the optimiser could not find a stable one).

    Examples
    --------
    >>> from hystnarx.narx.identification import identify
    >>> m0 = identify(x, y_noisy, terms=["y[k-1]", "y[k-2]", "x1[k-1]"])  # doctest: +SKIP
    >>> m1, info = refine_free_run(m0, x, y_noisy)                         # doctest: +SKIP
    >>> info.rms_final <= info.rms_initial                                 # doctest: +SKIP
    True
    """
    if not isinstance(model, PolynomialNARX):
        raise InputError("model", f"must be a PolynomialNARX, got {type(model).__name__}")
    skip = int(check_scalar(skip, "skip", integer=True, nonnegative=True))
    max_nfev = int(check_scalar(max_nfev, "max_nfev", integer=True, low=1))
    tol = check_scalar(tol, "tol", positive=True)
    check_choice(method, "method", METHODS)
    check_choice(initial, "initial", INITIAL)
    base = model.process_model() if model.has_noise_terms else model
    prob = _problem(base, x, y, skip, segments, initial, limit)
    tied = _Tied(basis, offset, base.coefficients)
    t0 = time.perf_counter()
    theta0 = base.coefficients.copy()
    r0 = prob.fun(theta0)
    initial_diverged = prob.last_diverged
    rms0 = _rms(r0)
    opts = dict(method=method, x_scale="jac", ftol=tol, xtol=tol, max_nfev=max_nfev)
    if method == "lm":
        opts["gtol"] = 1e-12
    theta_start = tied.p0
    diverged_prefix = 0
    if initial_diverged:
        # Continuation: fit the stretch before the divergence, re-simulate the whole data,
        # and repeat until the start no longer diverges (each round reaches further).
        for _ in range(_MAX_PREFIX_ROUNDS):
            stops = [
                r.y.shape[0] if b < 0 else min(r.y.shape[0], max(b // 2, r.first + 4 * prob.nt))
                for r, b in zip(prob.recs, prob.last_bad)
            ]
            short = [_Record(r.x[:s], r.y[:s], r.first) for r, s in zip(prob.recs, stops)]
            sub = _Problem(base, short, initial, prob.limit)
            sol = _scipy_least_squares(tied.fun(sub), theta_start, jac=tied.jac(sub), **opts)
            diverged_prefix += sub.diverged
            theta_start = np.asarray(sol.x, dtype=np.float64)
            prob.fun(tied.theta(theta_start))
            if not prob.last_diverged:
                break
    sol = _scipy_least_squares(tied.fun(prob), theta_start, jac=tied.jac(prob), **opts)
    theta = tied.theta(np.asarray(sol.x, dtype=np.float64))
    r1 = prob.fun(theta)
    if prob.last_diverged or not np.all(np.isfinite(theta)):
        raise ConvergenceError(
            "refine_free_run: the refined model still diverges on the data "
            f"(starting model {'diverged' if initial_diverged else 'was stable'}); "
            "check the structure or pass a shorter record"
        )
    rms1 = _rms(r1)
    if rms1 > rms0 and not initial_diverged:  # never return something worse than the start
        theta, rms1 = theta0, rms0
    elapsed = time.perf_counter() - t0
    meta = dict(base.metadata)
    meta["refinement"] = {
        "criterion": "free-run (simulation) error, least squares",
        "rms_initial": rms0,
        "rms_final": rms1,
        "n_residuals": prob.n_res,
        "n_records": len(prob.recs),
        "skip": skip,
        "initial": initial,
    }
    refined = PolynomialNARX(base.terms, theta, n_inputs=base.n_inputs, metadata=meta)
    info = RefineInfo(
        rms_initial=rms0,
        rms_final=rms1,
        n_residuals=prob.n_res,
        nfev=int(sol.nfev),
        njev=int(sol.njev or 0),
        diverged_trials=prob.diverged + diverged_prefix,
        initial_diverged=bool(initial_diverged),
        status=int(sol.status),
        message=str(sol.message),
        time_s=elapsed,
    )
    return refined, info


def free_run_rms(
    model: PolynomialNARX,
    x: ArrayLike,
    y: ArrayLike,
    *,
    skip: int = 0,
    initial: str = "measured",
) -> float:
    """RMS free-run error of ``model`` on one record (same conventions as the refinement).

    The simulation starts from the first ``model.start`` measured samples
    (``initial="measured"``) or from zeros, and samples ``max(start, skip) …`` are scored.
    Returns ``inf`` when the simulation diverges.
    """
    check_choice(initial, "initial", INITIAL)
    base = model.process_model() if model.has_noise_terms else model
    rec = _records(
        base, x, y, int(check_scalar(skip, "skip", integer=True, nonnegative=True)), None
    )[0]
    yi = rec.y if initial == "measured" else np.zeros(base.start)
    yhat = base.free_run(rec.x, yi, on_divergence="flag")
    if base.last_divergence_ is not None:
        return float("inf")
    return _rms(yhat[rec.first :] - rec.y[rec.first :])


# ----------------------------------------------------------------- free-run term selection


@dataclass(frozen=True)
class PruneStep:
    """One model on the elimination path of :func:`prune_free_run`.

    Attributes
    ----------
    n_terms : int
        Number of terms of this model.
    rms : float
        Its RMS free-run error over the scored samples, in the output's unit (e.g. m).
    removed : Term or None
        The term removed to reach this model (``None`` for the starting model).
    terms : tuple of Term
        The model's terms.
    coefficients : numpy.ndarray
        Its coefficients (after the step's short refinement), one per term.
    """

    n_terms: int
    rms: float
    removed: Term | None
    terms: tuple[Term, ...]
    coefficients: np.ndarray

    def model(self, n_inputs: int | None = None) -> PolynomialNARX:
        """This step's model as a :class:`~hystnarx.narx.model.PolynomialNARX`."""
        return PolynomialNARX(list(self.terms), self.coefficients, n_inputs=n_inputs)


@dataclass(frozen=True)
class PruneInfo:
    """What :func:`prune_free_run` did.

    Attributes
    ----------
    path : tuple of PruneStep
        The starting model and every accepted elimination, in order (terms vs error: the
        trade-off curve).
    rms_initial, rms_final : float
        RMS free-run error of the starting and the returned model (output unit).
    stopped : str
        Why elimination stopped: ``"tolerance"`` (the next removal would exceed it),
        ``"keep"`` (only protected terms left) or ``"one term"``.
    nfev : int
        Free-run simulations run (trial evaluations and refinement evaluations).
    time_s : float
        Wall time in s.
    """

    path: tuple[PruneStep, ...]
    rms_initial: float
    rms_final: float
    stopped: str
    nfev: int
    time_s: float


def _removal_costs(
    J: np.ndarray, r: np.ndarray, theta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Linearised (Gauss–Newton) cost of forcing each coefficient to zero.

    With the residual ``r(θ + Δ) ≈ r + JΔ``, the best step is ``Δ* = −H⁻¹Jᵀr`` (H = JᵀJ)
    and, for each column j, the best step under the constraint ``θ_j + Δ_j = 0`` is
    ``Δ^(j) = Δ* − H⁻¹e_j (θ_j + Δ*_j) / (H⁻¹)_jj``; its residual sum of squares exceeds
    that of ``Δ*`` by ``(θ_j + Δ*_j)² / (H⁻¹)_jj`` (the free-run analogue of the one-step
    formula of :func:`hystnarx.narx.identification.prune`). Columns are scaled to unit norm
    and H is inverted through a slightly regularised SVD, so collinear columns cost ≈ 0
    instead of overflowing. Returns ``(cost, steps)`` with ``steps[:, j] = Δ^(j)``.
    """
    norms = np.linalg.norm(J, axis=0)
    norms[norms == 0] = 1.0
    A = J / norms
    _, sv, vt = np.linalg.svd(A, full_matrices=False)
    inv = 1.0 / (sv**2 + (1e-9 * sv[0]) ** 2)
    hinv = (vt.T * inv) @ vt  # (AᵀA)⁻¹ in scaled coordinates
    z_star = -hinv @ (A.T @ r)
    c = theta * norms + z_star
    d = np.diag(hinv)
    cost = c**2 / d
    steps = z_star[:, None] - hinv * (c / d)[None, :]
    return cost, steps / norms[:, None]


def prune_free_run(
    model: PolynomialNARX,
    x: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    *,
    max_terms: int | None = None,
    tol: float = 0.05,
    keep: Sequence[Term | str] | None = None,
    skip: int = 0,
    segments: Sequence[tuple[int, int]] | None = None,
    initial: str = "measured",
    refine_nfev: int = 20,
    n_trials: int = 5,
    method: str = "lm",
    limit: float | None = None,
) -> tuple[PolynomialNARX, PruneInfo]:
    """Backward elimination of terms by free-run (simulation) error.

    Starting from ``model`` (normally already refined by :func:`refine_free_run` on the
    same data), each step

    1. computes the free-run residual r and the sensitivity Jacobian J (module docstring);
    2. ranks the removable terms by the linearised cost of forcing their coefficient to
       zero while the others take the constrained Gauss–Newton step (see
       :func:`_removal_costs`: ``ΔSSE_j ≈ (θ_j + Δ*_j)² / [(JᵀJ)⁻¹]_jj``);
    3. simulates the ``n_trials`` cheapest candidates (with the Gauss–Newton correction and
       with the plain deletion) and keeps the one with the lowest actual free-run error —
       the linearisation misses sign flips and divergence;
    4. refines the remaining coefficients for at most ``refine_nfev`` evaluations
       (Levenberg–Marquardt on the free-run error, as :func:`refine_free_run`).

    Elimination continues while the model has more than ``max_terms`` terms, and below
    that while the RMS free-run error after the step stays within ``(1 + tol)`` times the
    starting model's. The eq. 6–7 error reduction ratio of FROLS ranks terms by their
    one-step value; this ranks them by what they contribute to the simulation.

    Parameters
    ----------
    model : PolynomialNARX
        Starting model (candidate structure and coefficients). Noise terms are dropped.
    x, y : array_like or list of array_like
        Input and measured output record(s), as in :func:`refine_free_run` (output unit,
        e.g. m).
    max_terms : int, optional
        Upper bound on the number of terms of the result: elimination does not stop (for
        the tolerance) before it is reached. Default: no bound.
    tol : float
        Allowed relative increase of the RMS free-run error over the starting model's once
        the model has at most ``max_terms`` terms (0: stop at ``max_terms`` unless a
        removal does not increase the error). Default 0.05.
    keep : sequence of Term or str, optional
        Terms never removed (each must be a term of ``model``).
    skip, segments, initial, method, limit
        As in :func:`refine_free_run`. The scored samples are fixed by the starting
        model's maximum lag (``max(model.start, skip)`` of each record), so errors along
        the path are comparable even when an elimination shortens the maximum lag.
    refine_nfev : int
        Evaluation budget of the short refinement after each elimination (0: none, the
        Gauss–Newton correction only). Default 20.
    n_trials : int
        Number of the best-ranked candidates simulated at each step. Default 5.

    Returns
    -------
    model : PolynomialNARX
        The pruned model (terms in the original order); ``metadata["pruning"]`` records
        the criterion and the path (terms, RMS error, removed term).
    info : PruneInfo
        The whole path (every intermediate model) and diagnostics.

    Raises
    ------
    InputError
        Bad arguments, a ``keep`` term not in the model, ``max_terms`` smaller than the
        number of ``keep`` terms, or a starting model that diverges on the data.
    ConvergenceError
        When the model forced down to ``max_terms`` diverges on the data.

    Examples
    --------
    >>> m1, _ = refine_free_run(m_ls, x, y)                              # doctest: +SKIP
    >>> m2, info = prune_free_run(m1, x, y, max_terms=36, tol=0.0)       # doctest: +SKIP
    >>> [(s.n_terms, s.rms) for s in info.path]                          # doctest: +SKIP
    """
    if not isinstance(model, PolynomialNARX):
        raise InputError("model", f"must be a PolynomialNARX, got {type(model).__name__}")
    if max_terms is not None:
        max_terms = int(check_scalar(max_terms, "max_terms", integer=True, low=1))
    tol = check_scalar(tol, "tol", nonnegative=True)
    skip = int(check_scalar(skip, "skip", integer=True, nonnegative=True))
    refine_nfev = int(check_scalar(refine_nfev, "refine_nfev", integer=True, nonnegative=True))
    n_trials = int(check_scalar(n_trials, "n_trials", integer=True, low=1))
    check_choice(method, "method", METHODS)
    check_choice(initial, "initial", INITIAL)
    base = model.process_model() if model.has_noise_terms else model
    protected = np.zeros(base.n_terms, dtype=bool)
    if keep is not None:
        if isinstance(keep, (str, Term)):
            keep = [keep]
        index = {t: i for i, t in enumerate(base.terms)}
        for t in as_terms(keep):
            if t not in index:
                raise InputError("keep", f"term {t} is not a term of the model")
            protected[index[t]] = True
    if max_terms is not None and max_terms < int(protected.sum()):
        raise InputError(
            "max_terms", f"is {max_terms} but {int(protected.sum())} terms are in keep"
        )
    prob = _problem(base, x, y, skip, segments, initial, limit)
    t0 = time.perf_counter()
    nfev = 0

    def sse_of(theta: np.ndarray) -> float:
        nonlocal nfev
        nfev += 1
        e = prob.fun(theta)
        return float(e @ e)

    theta = base.coefficients.copy()
    sse = sse_of(theta)
    if prob.last_diverged:
        raise InputError("model", "diverges on the data; refine it (refine_free_run) first")
    sse_ref = sse
    sse_tol = (1.0 + tol) ** 2 * sse_ref
    active = np.ones(base.n_terms, dtype=bool)

    def step_record(removed: Term | None) -> PruneStep:
        idx = np.flatnonzero(active)
        return PruneStep(
            n_terms=int(idx.size),
            rms=float(np.sqrt(sse / prob.n_res)),
            removed=removed,
            terms=tuple(base.terms[i] for i in idx),
            coefficients=theta[idx].copy(),
        )

    path = [step_record(None)]
    opts = dict(method=method, x_scale="jac", ftol=1e-10, xtol=1e-10)
    if method == "lm":
        opts["gtol"] = 1e-12
    stopped = "one term"
    while active.sum() > 1:
        idx = np.flatnonzero(active)
        removable = np.flatnonzero(~protected[idx])  # positions within idx
        if removable.size == 0:
            stopped = "keep"
            break
        r, J = prob.evaluate(theta, True)
        nfev += 1
        cost, steps = _removal_costs(J[:, idx], r, theta[idx])
        order = removable[np.argsort(cost[removable], kind="stable")][:n_trials]
        best_sse, best_theta, best_pos = np.inf, None, -1
        for pos in order:
            plain = theta.copy()
            plain[idx[pos]] = 0.0
            gn = theta.copy()
            gn[idx] += steps[:, pos]
            gn[idx[pos]] = 0.0
            for cand in (gn, plain):
                s = sse_of(cand)
                if s < best_sse:
                    best_sse, best_theta, best_pos = s, cand, int(pos)
        j = int(idx[best_pos])
        new_active = active.copy()
        new_active[j] = False
        sub = np.flatnonzero(new_active)
        new_theta, new_sse = best_theta, best_sse
        if refine_nfev > 0 and prob.n_res >= sub.size:

            def embed(th_sub: np.ndarray, sub: np.ndarray = sub) -> np.ndarray:
                full = np.zeros(base.n_terms)
                full[sub] = th_sub
                return full

            sol = _scipy_least_squares(
                lambda th, sub=sub: prob.fun(embed(th)),
                best_theta[sub],
                jac=lambda th, sub=sub: prob.jac(embed(th))[:, sub],
                max_nfev=refine_nfev,
                **opts,
            )
            nfev += int(sol.nfev)
            cand = embed(np.asarray(sol.x, dtype=np.float64))
            if np.all(np.isfinite(cand)):
                s = sse_of(cand)
                if s < new_sse and not prob.last_diverged:
                    new_theta, new_sse = cand, s
        within_budget = max_terms is None or int(active.sum()) <= max_terms
        if within_budget and new_sse > sse_tol:
            stopped = "tolerance"
            break
        active, theta, sse = new_active, new_theta, new_sse
        path.append(step_record(base.terms[j]))
    sse_of(theta)
    if prob.last_diverged:
        raise ConvergenceError(
            f"prune_free_run: the model reduced to {int(active.sum())} terms diverges on the "
            "data; allow more terms (max_terms) or a larger refine_nfev"
        )
    idx = np.flatnonzero(active)
    meta = dict(base.metadata)
    meta["pruning"] = {
        "criterion": "backward elimination by free-run (simulation) error",
        "tol": tol,
        "max_terms": max_terms,
        "stopped": stopped,
        "path": [
            {
                "n_terms": p.n_terms,
                "rms": p.rms,
                "removed": None if p.removed is None else str(p.removed),
            }
            for p in path
        ],
    }
    pruned = PolynomialNARX(
        [base.terms[i] for i in idx], theta[idx], n_inputs=base.n_inputs, metadata=meta
    )
    info = PruneInfo(
        path=tuple(path),
        rms_initial=path[0].rms,
        rms_final=path[-1].rms,
        stopped=stopped,
        nfev=nfev,
        time_s=time.perf_counter() - t0,
    )
    return pruned, info
