"""Identification of polynomial NARX models (paper §III-B, eq. 6–7).

* :func:`least_squares` — θ̂ by QR with column pivoting (never the normal equations of
  eq. 7), with rank-deficiency detection that names the collinear regressors.
* :func:`frols` — forward regression orthogonal least squares with the error-reduction
  ratio (ERR); one pass yields the nested models of every size, and an information criterion
  (AIC, BIC, FPE) picks the size.
* :class:`NARXIdentifier` — the estimator: candidates from term clusters (Def. 5), from a
  degree/lag grid, or given explicitly; optional extended least squares for a noise model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from .._validation import as_inputs, as_signal, check_choice, check_scalar
from ..errors import InputError, RankDeficiencyError
from ..limits import IDENTIFY_BLOCK_BYTES, check_limit
from .lowered import TermTable, regressor_matrix, signal_matrix
from .model import PolynomialNARX
from .streaming import block_rows, frols_kernel, frols_on_r, stacked_r
from .terms import (
    NOISE,
    Cluster,
    Term,
    as_terms,
    base_signals,
    candidate_terms,
    max_lag_of,
    terms_from_clusters,
)

CRITERIA = ("aic", "bic", "fpe", "none")


def _rank_tolerance(psi: np.ndarray) -> float:
    return max(psi.shape) * np.finfo(np.float64).eps * 10


def least_squares(
    psi: ArrayLike, y: ArrayLike, names: Sequence[str] | None = None, *, rtol: float | None = None
) -> np.ndarray:
    """Least-squares parameters θ̂ minimising ‖y − Ψθ‖ (eq. 6–7), solved by pivoted QR.

    Columns are scaled to unit norm before the factorisation so that the rank test is
    independent of units.

    Raises
    ------
    RankDeficiencyError
        When Ψ is rank deficient; the message names each dependent regressor and the
        regressors it is a combination of (``collinear`` holds the groups).
    """
    A = np.asarray(psi, dtype=np.float64)
    b = np.asarray(y, dtype=np.float64).reshape(-1)
    if A.ndim != 2 or A.shape[0] != b.shape[0]:
        raise InputError("psi", f"shape {A.shape} does not match y of length {b.shape[0]}")
    n, m = A.shape
    names = list(names) if names is not None else [f"column {j}" for j in range(m)]
    if n < m:
        raise InputError("psi", f"{n} rows cannot determine {m} parameters")
    norms = np.linalg.norm(A, axis=0)
    zero = np.flatnonzero(norms == 0)
    if zero.size:
        groups = [[names[j]] for j in zero]
        raise RankDeficiencyError(
            "regressor(s) identically zero on the data: " + ", ".join(names[j] for j in zero),
            groups,
        )
    As = A / norms
    Q, R, piv = scipy.linalg.qr(As, mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    tol = (rtol if rtol is not None else _rank_tolerance(A)) * diag[0]
    rank = int(np.sum(diag > tol))
    if rank < m:
        raise _collinearity_error(R, piv, rank, names)
    theta_s = scipy.linalg.solve_triangular(R, Q.T @ b)
    theta = np.empty(m)
    theta[piv] = theta_s
    return theta / norms


def _collinearity_error(
    R: np.ndarray, piv: np.ndarray, rank: int, names: list[str]
) -> RankDeficiencyError:
    R11 = R[:rank, :rank]
    groups, lines = [], []
    for j in range(rank, R.shape[1]):
        c = scipy.linalg.solve_triangular(R11, R[:rank, j]) if rank else np.zeros(0)
        scale = np.max(np.abs(c)) if c.size else 0.0
        partners = [names[piv[i]] for i in np.flatnonzero(np.abs(c) > 1e-6 * max(scale, 1e-300))]
        groups.append([names[piv[j]], *partners])
        lines.append(f"{names[piv[j]]} ~ " + (" + ".join(partners) if partners else "0"))
    return RankDeficiencyError(
        "regressor matrix is rank deficient (rank "
        f"{rank} of {R.shape[1]}); collinear regressors: " + "; ".join(lines),
        groups,
    )


@dataclass
class FROLSResult:
    """Outcome of :func:`frols`.

    Attributes
    ----------
    order : ndarray of int
        Column indices in the order FROLS selected them.
    err : ndarray
        ERR of each selected column (fraction of the output energy it explains).
    criterion : ndarray
        Information-criterion value for the nested models of size 1 … len(order).
    n_selected : int
        Size chosen by the criterion (or the requested size).
    """

    order: np.ndarray
    err: np.ndarray
    criterion: np.ndarray
    n_selected: int
    residual_variance: np.ndarray = field(repr=False)


# Residual variances below this fraction of the output's mean square are numerical zero: an
# exact fit. Flooring them lets the penalty, not rounding noise, decide among exact models.
_VAR_FLOOR = 1e-24


def _criterion(name: str, n: int, sizes: np.ndarray, var: np.ndarray, floor: float) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        base = n * np.log(np.maximum(var, floor))
        if name == "aic":
            return base + 2 * sizes
        if name == "bic":
            return base + sizes * np.log(n)
        if name == "fpe":
            return base + n * np.log((n + sizes) / np.maximum(n - sizes, 1))
    return base


def frols(
    psi: ArrayLike,
    y: ArrayLike,
    *,
    max_terms: int | None = None,
    criterion: str = "aic",
    rule: str = "first-minimum",
    err_tol: float | None = None,
) -> FROLSResult:
    """Forward regression orthogonal least squares with the error-reduction ratio.

    Each step orthogonalises the remaining candidate columns against the last selected one
    (modified Gram–Schmidt) and selects the column of largest ERR. One pass gives the nested
    models of every size; the residual variance of each is tracked and the information
    criterion is evaluated on all of them — no refit per size.

    Parameters
    ----------
    psi : array_like, shape (N, M)
        Candidate regressor matrix.
    y : array_like, shape (N,)
        Target.
    max_terms : int, optional
        Largest model considered (default: all candidates).
    criterion : {"aic", "bic", "fpe", "none"}
        Criterion that chooses the size; ``"none"`` keeps ``max_terms`` terms.
    rule : {"first-minimum", "global-minimum"}
        ``"first-minimum"`` stops at the first size after which the criterion increases
        (SysIdentPy's rule), ``"global-minimum"`` takes the overall minimum.
    err_tol : float, optional
        Stop once the summed ERR reaches ``err_tol`` (e.g. 0.9999).
    """
    check_choice(criterion, "criterion", CRITERIA)
    check_choice(rule, "rule", ("first-minimum", "global-minimum"))
    W = np.array(np.asarray(psi, dtype=np.float64).T, order="C", copy=True)
    b = np.ascontiguousarray(y, dtype=np.float64).reshape(-1)
    m, n = W.shape
    kmax = (
        m if max_terms is None else int(check_scalar(max_terms, "max_terms", integer=True, low=1))
    )
    kmax = min(kmax, m, n - 1)
    tol_sum = -1.0 if err_tol is None else float(err_tol)
    order_a, err_a, var_a = frols_kernel(W, b, b[:0], float(n), kmax, tol_sum, True)
    order, errs, var = list(order_a), list(err_a), list(var_a)
    sizes = np.arange(1, len(order) + 1)
    var_a = np.asarray(var)
    yy = float(b @ b) or np.finfo(float).eps
    crit = _criterion(criterion, n, sizes, var_a, _VAR_FLOOR * yy / n)
    n_sel = _pick_size(crit, rule) if criterion != "none" else len(order)
    return FROLSResult(np.asarray(order, dtype=np.int64), np.asarray(errs), crit, n_sel, var_a)


def prune(
    psi: np.ndarray,
    y: np.ndarray,
    columns: Sequence[int],
    *,
    criterion: str = "aic",
    n_samples: int | None = None,
) -> list[int]:
    """Backward elimination after FROLS: drop terms while the criterion does not get worse.

    The increase of the residual sum of squares when column j is removed is
    ``θ_j² / [(ΨᵀΨ)⁻¹]_jj``. Ψ is factorised once (Ψ = QR); removing a column only
    re-triangularises the small R, so a pass costs O(k³) plus one O(Nk) residual.
    ``n_samples`` overrides the row count when ``psi`` and ``y`` are the stacked ``R`` of
    :mod:`hystnarx.narx.streaming` (same inner products as the data, fewer rows).
    """
    cols = list(columns)
    n = psi.shape[0] if n_samples is None else int(n_samples)
    yy = float(y @ y) or np.finfo(float).eps
    floor = _VAR_FLOOR * yy / n
    A = psi[:, cols]
    norms = np.linalg.norm(A, axis=0)
    norms[norms == 0] = 1.0
    Q, R = np.linalg.qr(A / norms)
    qy = Q.T @ y
    keep = list(range(len(cols)))
    while len(keep) > 1:
        Rk, qk = R, qy
        if len(keep) < R.shape[1]:
            Q2, Rk = np.linalg.qr(R[:, keep])
            qk = Q2.T @ qy
        theta = scipy.linalg.solve_triangular(Rk, qk)
        resid = y - (A[:, keep] / norms[keep]) @ theta
        rss = float(resid @ resid)
        Rinv = scipy.linalg.solve_triangular(Rk, np.eye(len(keep)))
        delta = theta**2 / np.einsum("ij,ij->i", Rinv, Rinv)
        k = len(keep)
        now = _criterion(criterion, n, np.array([k]), np.array([rss / (n - 1)]), floor)[0]
        without = _criterion(criterion, n, np.full(k, k - 1), (rss + delta) / (n - 1), floor)
        j = int(np.argmin(without))
        if without[j] > now:
            break
        del keep[j]
    return [cols[i] for i in keep]


def _pick_size(crit: np.ndarray, rule: str) -> int:
    if crit.size == 0:
        return 0
    if rule == "global-minimum":
        return int(np.argmin(crit)) + 1
    rising = np.flatnonzero(np.diff(crit) > 0)
    return int(rising[0]) + 1 if rising.size else int(crit.size)


def _validate_data(x: ArrayLike, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    ya = as_signal(y, "y", min_length=3)
    xa = as_inputs(x, "x")
    if xa.shape[0] != ya.shape[0]:
        raise InputError("x", f"has {xa.shape[0]} samples but y has {ya.shape[0]}")
    for i in range(xa.shape[1]):
        if np.ptp(xa[:, i]) == 0:
            raise InputError("x", f"input x{i + 1} is constant; it cannot excite the model")
    if np.ptp(ya) == 0:
        raise InputError("y", "the output is constant; there is nothing to identify")
    return xa, ya


class NARXIdentifier:
    """Identify a polynomial NARX model from input/output data.

    Parameters
    ----------
    terms : sequence of Term or str, optional
        Explicit candidate terms. Overrides ``clusters`` and the degree/lag grid.
    clusters : sequence of Cluster or str, optional
        Term clusters (Def. 5), e.g. ``["y", "x1", "sign(dx1)", "sign(dy)", "y*sign(dy)",
        "y*sign(dx1)*sign(dy)"]`` — eq. 13's structure with unit lags.
    degree : int
        Polynomial degree ℓ of the grid of candidates (when neither ``terms`` nor
        ``clusters`` is given).
    y_lags, x_lags : int or sequence of int
        Lags of output-derived and input-derived signals (an int ``n`` means ``1 … n``).
    sign_signals : sequence of str
        Which derived signals enter the grid: any of ``"dx"`` (sign(Δx_i), the paper's φ),
        ``"dy"`` (sign(Δy)), ``"x"`` (sign(x_i)), ``"y"`` (sign(y)). Default ``("dx", "dy")``.
    constant : bool
        Include the constant term in the grid.
    selection : {"frols", "none"}
        ``"frols"`` selects a subset by ERR and ``criterion``; ``"none"`` keeps every
        candidate (plain least squares, as the paper does with its chosen clusters).
    criterion : {"aic", "bic", "fpe", "none"}
        Information criterion for FROLS (``"none"``: keep ``max_terms``).
    max_terms : int, optional
        Largest model FROLS considers.
    rule : {"first-minimum", "global-minimum"}
        How the criterion picks the size (see :func:`frols`).
    prune : bool
        After FROLS, drop terms by backward elimination while the criterion does not get
        worse (:func:`prune`). Greedy forward selection can pick a term early that later
        terms make redundant; pruning removes it. ``False`` reproduces plain FROLS (as
        SysIdentPy runs it).
    noise_lags : int
        With ``noise_lags > 0``, extended least squares adds ``e[k-1] … e[k-noise_lags]``
        terms (a linear MA noise model) and iterates ``els_iterations`` times to reduce the
        bias of the process parameters under coloured noise.
    els_iterations : int
        Number of ELS iterations.

    Attributes
    ----------
    model_ : PolynomialNARX
        The identified model (ERR included when FROLS was used).
    candidates_ : list of Term
        The candidate set.
    frols_ : FROLSResult or None
        Details of the structure selection.
    """

    def __init__(
        self,
        *,
        terms: Sequence[Term | str] | None = None,
        clusters: Sequence[Cluster | str] | None = None,
        degree: int = 2,
        y_lags: int | Sequence[int] = 1,
        x_lags: int | Sequence[int] = 1,
        sign_signals: Sequence[str] = ("dx", "dy"),
        constant: bool = True,
        selection: str = "frols",
        criterion: str = "aic",
        max_terms: int | None = None,
        rule: str = "first-minimum",
        prune: bool = True,
        noise_lags: int = 0,
        els_iterations: int = 10,
    ) -> None:
        self.terms = terms
        self.clusters = clusters
        self.degree = degree
        self.y_lags = y_lags
        self.x_lags = x_lags
        self.sign_signals = tuple(sign_signals)
        self.constant = constant
        self.selection = selection
        self.criterion = criterion
        self.max_terms = max_terms
        self.rule = rule
        self.prune = prune
        self.noise_lags = noise_lags
        self.els_iterations = els_iterations

    def candidate_terms(self, n_inputs: int) -> list[Term]:
        """The candidate set this identifier uses for ``n_inputs`` inputs."""
        if self.terms is not None:
            return as_terms(self.terms)
        if self.clusters is not None:
            return terms_from_clusters(self.clusters, y_lags=self.y_lags, x_lags=self.x_lags)
        for s in self.sign_signals:
            check_choice(s, "sign_signals", ("dx", "dy", "x", "y"))
        sig = base_signals(
            n_inputs,
            sign_dinput="dx" in self.sign_signals,
            sign_doutput="dy" in self.sign_signals,
            sign_input="x" in self.sign_signals,
            sign_output="y" in self.sign_signals,
        )
        return candidate_terms(
            n_inputs,
            degree=self.degree,
            y_lags=self.y_lags,
            x_lags=self.x_lags,
            signals=sig,
            constant=self.constant,
        )

    def fit(self, x: ArrayLike, y: ArrayLike) -> NARXIdentifier:
        """Identify the model from inputs ``x`` (N,) or (N, m) and output ``y`` (N,)."""
        check_choice(self.selection, "selection", ("frols", "none"))
        check_choice(self.criterion, "criterion", CRITERIA)
        noise_lags = int(check_scalar(self.noise_lags, "noise_lags", integer=True, low=0))
        xa, ya = _validate_data(x, y)
        m = xa.shape[1]
        cands = self.candidate_terms(m)
        if not cands:
            raise InputError("terms", "the candidate set is empty")
        need = max(t.n_inputs_needed for t in cands)
        if need > m:
            raise InputError("terms", f"a candidate reads x{need} but the data have {m} input(s)")
        start = max(max_lag_of(cands), noise_lags, 1)
        if ya.shape[0] - start <= len(cands) and self.selection == "none":
            raise InputError(
                "y",
                f"{ya.shape[0]} samples are too few for {len(cands)} terms with max lag {start}",
            )
        if ya.shape[0] <= start + 1:
            raise InputError("y", f"needs more than {start + 1} samples for lags up to {start}")
        check_limit(len(cands), "MAX_CANDIDATES", "terms", "the number of candidate terms")
        table = TermTable.from_terms(cands, m)
        S = signal_matrix(ya, xa, table.shapes)
        target = ya[start:]
        self.candidates_ = cands
        self.frols_ = None
        n_rows = target.shape[0]
        full_bytes = n_rows * (len(cands) + noise_lags) * 8
        if full_bytes > IDENTIFY_BLOCK_BYTES:
            if noise_lags:
                check_limit(full_bytes, "IDENTIFY_MEMORY_BYTES", "noise_lags",
                            "the regressor matrix extended least squares needs (bytes)")
            else:
                return self._fit_streamed(table, S, start, target, cands, m, ya)
        psi = regressor_matrix(table, S, start)
        if self.selection == "frols":
            res = frols(
                psi, target, max_terms=self.max_terms, criterion=self.criterion, rule=self.rule
            )
            self.frols_ = res
            idx = res.order[: res.n_selected]
            err = res.err[: res.n_selected]
            if self.prune and self.criterion != "none" and len(idx) > 1:
                kept = prune(psi, target, list(idx), criterion=self.criterion)
                keep = [i for i, c in enumerate(idx) if c in set(kept)]
                idx, err = idx[keep], err[keep]
            chosen = [cands[i] for i in idx]
        else:
            idx = np.arange(len(cands))
            chosen, err = cands, None
        names = [str(t) for t in chosen]
        theta = least_squares(psi[:, idx], target, names)
        meta = {"output_scale": float(np.max(np.abs(ya))), "n_samples": int(ya.shape[0])}
        if noise_lags:
            chosen, theta, err = self._els(psi[:, idx], target, chosen, theta, err, noise_lags)
        self.model_ = PolynomialNARX(chosen, theta, n_inputs=m, err=err, metadata=meta)
        return self

    def _fit_streamed(self, table, S, start, target, cands, m, ya) -> NARXIdentifier:
        """:meth:`fit` with Ψ streamed in row blocks (:mod:`hystnarx.narx.streaming`).

        The same selection, ERR and parameters as the in-memory path, to rounding.
        """
        n_rows = target.shape[0]
        R = stacked_r(table, S, start, target,
                      rows=block_rows(len(cands) + 2, IDENTIFY_BLOCK_BYTES))
        M = len(cands)
        psi_r, y_r = R[:, :M], np.ascontiguousarray(R[:, M])
        if self.selection == "frols":
            check_choice(self.rule, "rule", ("first-minimum", "global-minimum"))
            kmax = M if self.max_terms is None else int(
                check_scalar(self.max_terms, "max_terms", integer=True, low=1))
            kmax = min(kmax, M, n_rows - 1)
            order_a, err_a, var_a = frols_on_r(R, n_rows, kmax, -1.0)
            sizes = np.arange(1, len(order_a) + 1)
            yy = float(y_r @ y_r) or np.finfo(float).eps
            crit = _criterion(self.criterion, n_rows, sizes, var_a, _VAR_FLOOR * yy / n_rows)
            n_sel = (_pick_size(crit, self.rule) if self.criterion != "none"
                     else len(order_a))
            res = FROLSResult(np.asarray(order_a, dtype=np.int64), np.asarray(err_a), crit,
                              n_sel, np.asarray(var_a))
            self.frols_ = res
            idx = res.order[: res.n_selected]
            err = res.err[: res.n_selected]
            if self.prune and self.criterion != "none" and len(idx) > 1:
                kept = prune(psi_r, y_r, list(idx), criterion=self.criterion,
                             n_samples=n_rows)
                keep = [i for i, c in enumerate(idx) if c in set(kept)]
                idx, err = idx[keep], err[keep]
            chosen = [cands[i] for i in idx]
        else:
            idx = np.arange(M)
            chosen, err = cands, None
        names = [str(t) for t in chosen]
        theta = least_squares(psi_r[:, idx], y_r, names,
                              rtol=max(n_rows, len(idx)) * np.finfo(np.float64).eps * 10)
        meta = {"output_scale": float(np.max(np.abs(ya))), "n_samples": int(ya.shape[0])}
        self.model_ = PolynomialNARX(chosen, theta, n_inputs=m, err=err, metadata=meta)
        return self

    def _els(self, psi, target, chosen, theta, err, noise_lags):
        """Extended least squares: append lagged residuals as regressors and iterate."""
        iters = int(check_scalar(self.els_iterations, "els_iterations", integer=True, low=1))
        noise_terms = [Term((NOISE.at(j),)) for j in range(1, noise_lags + 1)]
        names = [str(t) for t in chosen] + [str(t) for t in noise_terms]
        resid = target - psi @ theta
        full = theta
        for _ in range(iters):
            E = np.zeros((len(resid), noise_lags))
            for j in range(1, noise_lags + 1):
                E[j:, j - 1] = resid[:-j]
            full = least_squares(np.hstack([psi, E]), target, names)
            resid = target - np.hstack([psi, E]) @ full
        if err is not None:
            err = np.concatenate([err, np.zeros(noise_lags)])
        return [*chosen, *noise_terms], full, err


def identify(
    x: ArrayLike,
    y: ArrayLike,
    *,
    terms: Sequence[Term | str] | None = None,
    clusters: Sequence[Cluster | str] | None = None,
    degree: int = 2,
    y_lags: int | Sequence[int] = 1,
    x_lags: int | Sequence[int] = 1,
    sign_signals: Sequence[str] = ("dx", "dy"),
    constant: bool = True,
    selection: str = "frols",
    criterion: str = "aic",
    max_terms: int | None = None,
    rule: str = "first-minimum",
    prune: bool = True,
    noise_lags: int = 0,
    els_iterations: int = 10,
) -> PolynomialNARX:
    """Identify a model from input ``x`` and output ``y``: ``NARXIdentifier(...).fit(x, y).model_``.

    The keyword arguments are those of :class:`NARXIdentifier` (same meaning and defaults).
    """
    return NARXIdentifier(
        terms=terms,
        clusters=clusters,
        degree=degree,
        y_lags=y_lags,
        x_lags=x_lags,
        sign_signals=sign_signals,
        constant=constant,
        selection=selection,
        criterion=criterion,
        max_terms=max_terms,
        rule=rule,
        prune=prune,
        noise_lags=noise_lags,
        els_iterations=els_iterations,
    ).fit(x, y).model_
