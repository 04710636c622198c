"""The compensator control engineers use today: an identified Prandtl–Ishlinskii model and
its analytical inverse (Kuhnen 2003), to compare the NARX inverse with.

Prandtl–Ishlinskii (PI) operator
    With thresholds ``0 = r_0 < r_1 < … < r_{n−1}`` and weights ``w_i ≥ 0`` (``w_0 > 0``),

    .. math::

        \\Gamma[u]_k = \\sum_{i=0}^{n-1} w_i\\, z_{i,k}, \\qquad
        z_{i,k} = F_{r_i}[u]_k = \\max\\bigl(u_k - r_i,\\ \\min(u_k + r_i,\\ z_{i,k-1})\\bigr)

    (play operators; :func:`play_outputs`, :func:`pi_operator`).

Its inverse (Kuhnen 2003, §4; Krejčí & Kuhnen 2001)
    is again a PI operator, of thresholds and weights

    .. math::

        r'_i = \\sum_{j=0}^{i} w_j (r_i - r_j), \\qquad
        w'_0 = \\frac{1}{w_0}, \\qquad
        w'_i = -\\frac{w_i}{W_i\\, W_{i-1}}, \\quad W_i = \\sum_{j=0}^{i} w_j,

    with initial states ``z'_i = W_i z_i + Σ_{j>i} w_j z_j`` (:func:`inverse_pi_parameters`).
    It follows from the piecewise-linear loading curve ``φ(r) = Σ_j w_j (r − r_j)^+`` of Γ:
    the inverse's loading curve is ``φ^{-1}``, whose breakpoints are ``r'_i = φ(r_i)`` and
    whose slopes ``1/W_i`` give the weights as their increments. ``Γ[Γ^{-1}[y]] = y``
    exactly. :class:`PIInverseCompensator` evaluates it sample by sample, re-deriving the
    inverse's state from the forward plays driven by the *applied* (clipped) input, so that
    saturation at the actuator limits does not desynchronise the two.

Identification (:class:`PrandtlIshlinskiiModel`)
    The plant is taken as a Hammerstein system: the PI operator followed by a linear lag
    ``A(q) y_k = B(q) v_k + c`` with ``v = Γ[u]`` and ``B(q) = b_1 q^{-1} + … + b_m q^{-m}``
    (one sample of delay: the DAQ timing of :mod:`hystnarx.plants.base`). The regression is
    linear in the products ``b_l w_i``: it is solved unconstrained by least squares and split
    by a rank-one SVD (Bai 1998), then refined by alternating least squares — ``a, c`` and
    ``w ≥ 0`` by bounded least squares (``scipy.optimize.lsq_linear``) with ``b`` fixed,
    ``a, b, c`` by ``numpy.linalg.lstsq`` with ``w`` fixed. ``B`` is normalised to unit DC
    gain, so that ``Γ`` carries the static gain. This equation-error (ARX) estimate is
    exact on noise-free data but biased by measurement noise; by default it then starts an
    output-error refinement (free-run least squares, ``scipy.optimize.least_squares`` with
    ``w ≥ 0``). With ``lag_order=0`` the model is the
    static operator ``y = Γ[u] + c``; with ``n_operators=1`` (the threshold-0 play only) it
    is a linear ARX model, whose inverse ``u = (r − c) / g`` is the naive static linear
    compensator.

References
----------
K. Kuhnen, "Modeling, identification and compensation of complex hysteretic nonlinearities:
a modified Prandtl–Ishlinskii approach", European Journal of Control 9(4), 407–418, 2003.
P. Krejčí and K. Kuhnen, "Inverse control of systems with hysteresis and creep", IEE Proc.
Control Theory and Applications 148(3), 185–192, 2001.
E.-W. Bai, "An optimal two-stage identification algorithm for Hammerstein–Wiener nonlinear
systems", Automatica 34(3), 333–338, 1998.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy
from numba import njit
from numpy.typing import ArrayLike
from scipy.optimize import least_squares, lsq_linear

from ._validation import as_signal, check_choice, check_same_length, check_scalar
from .compiled import CompiledStep
from .errors import InputError, NotInvertibleError
from .plants.prandtl_ishlinskii import play

__all__ = [
    "PIInverseCompensator",
    "PILoopCompensator",
    "PrandtlIshlinskiiModel",
    "identify_pi_baseline",
    "inverse_pi_parameters",
    "pi_operator",
    "play_outputs",
]


_OE_MAX_NFEV = 40  # output-error refinement: trust-region iterations at most

# ------------------------------------------------------------------------- kernels
@njit(cache=True)
def _play_matrix(u, thr, z):  # pragma: no cover - compiled
    n = u.shape[0]
    m = thr.shape[0]
    out = np.empty((n, m))
    for k in range(n):
        for i in range(m):
            z[i] = play(z[i], u[k], thr[i])
            out[k, i] = z[i]
    return out


@njit(cache=True)
def _inverse_step(state, thr, w, cum, thr_inv, w_inv, lo, hi, y):  # pragma: no cover
    """One sample of the inverse: ``u`` with ``Γ[u] = y`` from the forward plays ``state``.

    The inverse's plays are re-derived from the forward ones (``z'_i = W_i z_i +
    Σ_{j>i} w_j z_j``), the inverse operator is applied, ``u`` is clipped to ``[lo, hi]``
    and the forward plays advance with the clipped ``u``.
    """
    n = thr.shape[0]
    u = 0.0
    tail = 0.0
    for i in range(n - 1, -1, -1):
        zi = cum[i] * state[i] + tail
        tail += w[i] * state[i]
        u += w_inv[i] * play(zi, y, thr_inv[i])
    if u < lo:
        u = lo
    elif u > hi:
        u = hi
    for i in range(n):
        state[i] = play(state[i], u, thr[i])
    return u


@njit(cache=True)
def _inverse_batch(state, thr, w, cum, thr_inv, w_inv, lo, hi, target):  # pragma: no cover
    out = np.empty(target.shape[0])
    for k in range(target.shape[0]):
        out[k] = _inverse_step(state, thr, w, cum, thr_inv, w_inv, lo, hi, target[k])
    return out


@njit(cache=True)
def _loop_step(params, state, r, y):  # pragma: no cover - compiled
    """Compensator step of the compiled loops (:mod:`hystnarx.compiled`): ``u_k`` for ``r_k``.

    ``params = [n, thr (n), w (n), cum (n), thr_inv (n), w_inv (n), lo, hi, offset]``;
    ``state`` the forward plays. ``y`` (the measured output) is not used.
    """
    n = int(params[0])
    thr = params[1:1 + n]
    w = params[1 + n:1 + 2 * n]
    cum = params[1 + 2 * n:1 + 3 * n]
    thr_inv = params[1 + 3 * n:1 + 4 * n]
    w_inv = params[1 + 4 * n:1 + 5 * n]
    lo = params[1 + 5 * n]
    hi = params[2 + 5 * n]
    return _inverse_step(state, thr, w, cum, thr_inv, w_inv, lo, hi, r - params[3 + 5 * n])


# ------------------------------------------------------------------------ operators
def _check_thresholds(thresholds: ArrayLike, name: str = "thresholds") -> np.ndarray:
    thr = as_signal(thresholds, name).copy()
    if np.any(thr < 0) or np.any(np.diff(thr) <= 0):
        raise InputError(name, "must be non-negative and strictly increasing")
    return thr


def _check_weights(weights: ArrayLike, n: int, name: str = "weights") -> np.ndarray:
    w = as_signal(weights, name).copy()
    if w.size != n:
        raise InputError(name, f"needs {n} values (one per threshold), got {w.size}")
    return w


def _initial_plays(initial: ArrayLike | None, n: int) -> np.ndarray:
    if initial is None:
        return np.zeros(n)
    z = as_signal(initial, "initial_state").copy()
    if z.size != n:
        raise InputError("initial_state", f"needs {n} values (one per play), got {z.size}")
    return z


def play_outputs(
    u: ArrayLike, thresholds: ArrayLike, *, initial_state: ArrayLike | None = None
) -> np.ndarray:
    """Outputs ``z_{i,k} = F_{r_i}[u]_k`` of the play operators, shape ``(N, n)``.

    Parameters
    ----------
    u : array_like, shape (N,)
        Input (V).
    thresholds : array_like, shape (n,)
        Play thresholds ``r_i`` (V), non-negative and increasing.
    initial_state : array_like, shape (n,), optional
        Play states before ``u[0]`` (default 0: at rest at ``u = 0``).
    """
    u = as_signal(u, "u")
    thr = _check_thresholds(thresholds)
    return _play_matrix(u, thr, _initial_plays(initial_state, thr.size))


def pi_operator(
    u: ArrayLike,
    thresholds: ArrayLike,
    weights: ArrayLike,
    *,
    initial_state: ArrayLike | None = None,
) -> np.ndarray:
    """The Prandtl–Ishlinskii operator ``Γ[u]_k = Σ_i w_i F_{r_i}[u]_k`` (module docstring)."""
    p = play_outputs(u, thresholds, initial_state=initial_state)
    return p @ _check_weights(weights, p.shape[1])


def inverse_pi_parameters(
    thresholds: ArrayLike, weights: ArrayLike, *, initial_state: ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thresholds, weights and initial state of the inverse PI operator (Kuhnen 2003).

    Parameters
    ----------
    thresholds : array_like, shape (n,)
        ``0 = r_0 < r_1 < …`` (V): the first play must be the identity.
    weights : array_like, shape (n,)
        ``w_0 > 0`` and ``w_i ≥ 0`` (a monotone, hence invertible, operator).
    initial_state : array_like, optional
        Forward play states (default 0).

    Returns
    -------
    thresholds_inv, weights_inv, initial_state_inv : ndarray
        ``r'_i``, ``w'_i`` and ``z'_i`` of the module docstring.

    Raises
    ------
    NotInvertibleError
        If ``r_0 ≠ 0``, ``w_0 ≤ 0`` or a weight is negative.
    """
    thr = _check_thresholds(thresholds)
    w = _check_weights(weights, thr.size)
    z = _initial_plays(initial_state, thr.size)
    if thr[0] != 0.0:
        raise NotInvertibleError("the first threshold must be 0 (the linear part)")
    if not w[0] > 0 or np.any(w[1:] < 0):
        raise NotInvertibleError("the inverse needs w_0 > 0 and w_i ≥ 0 (a monotone operator)")
    cum = np.cumsum(w)
    thr_inv = np.array([np.sum(w[: i + 1] * (thr[i] - thr[: i + 1])) for i in range(thr.size)])
    w_inv = np.empty_like(w)
    w_inv[0] = 1.0 / w[0]
    w_inv[1:] = -w[1:] / (cum[1:] * cum[:-1])
    tail = np.concatenate([np.cumsum((w * z)[::-1])[::-1][1:], [0.0]])
    return thr_inv, w_inv, cum * z + tail


# ---------------------------------------------------------------------- compensator
class PIInverseCompensator:
    """Feed-forward compensator: Kuhnen's inverse PI operator (module docstring).

    ``compensate(r)`` returns ``u`` with ``Γ[u] + offset = r`` (within the actuator limits),
    batch and compiled; :meth:`step` does the same sample by sample, bit for bit.

    Parameters
    ----------
    thresholds : array_like, shape (n,)
        Forward thresholds ``0 = r_0 < r_1 < …`` (V).
    weights : array_like, shape (n,)
        Forward weights (``w_0 > 0``, ``w_i ≥ 0``).
    offset : float
        Output offset ``c`` of the model ``y = Γ[u] + c``.
    u_min, u_max : float
        Actuator limits (V); the compensator's output is clipped to them and its state
        follows the clipped input.
    initial_state : array_like, optional
        Forward play states at reset (default 0, the plants' rest state).

    Attributes
    ----------
    thresholds_inv, weights_inv : ndarray
        The inverse operator's thresholds and weights.
    """

    def __init__(
        self,
        thresholds: ArrayLike,
        weights: ArrayLike,
        *,
        offset: float = 0.0,
        u_min: float = -np.inf,
        u_max: float = np.inf,
        initial_state: ArrayLike | None = None,
    ) -> None:
        self.thresholds = _check_thresholds(thresholds)
        self.weights = _check_weights(weights, self.thresholds.size)
        self.thresholds_inv, self.weights_inv, _ = inverse_pi_parameters(
            self.thresholds, self.weights)
        self.offset = check_scalar(offset, "offset")
        self.u_min = _check_limit(u_min, "u_min")
        self.u_max = _check_limit(u_max, "u_max")
        if not self.u_max > self.u_min:
            raise InputError("u_max", f"must exceed u_min = {self.u_min:g}, got {self.u_max:g}")
        self.initial_state = _initial_plays(initial_state, self.thresholds.size)
        self._cum = np.cumsum(self.weights)
        self._state = self.initial_state.copy()

    def reset(self) -> None:
        """Return the plays to the initial state."""
        self._state = self.initial_state.copy()

    def _args(self) -> tuple:
        return (self.thresholds, self.weights, self._cum, self.thresholds_inv, self.weights_inv,
                self.u_min, self.u_max)

    def step(self, r: float) -> float:
        """The input for the reference sample ``r`` (online; state kept between calls)."""
        r = check_scalar(r, "r")
        return float(_inverse_step(self._state, *self._args(), r - self.offset))

    def compensate(self, reference: ArrayLike) -> np.ndarray:
        """Inputs for a whole reference, from the initial state (does not touch :meth:`step`'s).

        Parameters
        ----------
        reference : array_like, shape (N,)
            Desired output.

        Returns
        -------
        ndarray, shape (N,)
            ``u`` in ``[u_min, u_max]``.
        """
        r = as_signal(reference, "reference")
        return _inverse_batch(self.initial_state.copy(), *self._args(), r - self.offset)


class PILoopCompensator:
    """Kuhnen's inverse PI operator with the compensator interface of the closed loops.

    The same law as :class:`PIInverseCompensator` (its state follows its own clipped
    output), with what :func:`hystnarx.design.design_variant` and
    :func:`hystnarx.design.run_loop` drive an
    :class:`~hystnarx.inverse.InverseCompensator` through: ``lead`` (0: the inverse of the
    static operator does not look ahead, the lag stays in the loop), ``reset(y0, u0=)``
    (plays at rest after ``u0``), ``step(r, y=)``, ``compiled()`` and ``compensate(r)``.

    Parameters
    ----------
    compensator : PIInverseCompensator
        The inverse (thresholds, weights, offset, actuator limits).
    """

    lead = 0

    def __init__(self, compensator: PIInverseCompensator) -> None:
        if not isinstance(compensator, PIInverseCompensator):
            raise InputError("compensator", f"must be a PIInverseCompensator, got "
                                            f"{type(compensator).__name__}")
        self.inverse = compensator
        self.u_min, self.u_max = compensator.u_min, compensator.u_max
        self._state = compensator.initial_state.copy()

    def _rest(self, u0: float) -> np.ndarray:
        thr = self.inverse.thresholds
        return np.array([play(z, u0, r) for z, r in zip(self.inverse.initial_state, thr,
                                                        strict=True)])

    def reset(self, reference_initial: float = 0.0, *, u0: float | None = None) -> None:
        """Plays at rest after the input ``u0`` (default 0); ``reference_initial`` unused."""
        u0 = 0.0 if u0 is None else check_scalar(u0, "u0", low=self.u_min, high=self.u_max)
        self._state = self._rest(float(u0))

    def step(self, r_next: float, *, y: float | None = None) -> float:
        """``u_k`` for the reference ``r_k`` (``y`` unused)."""
        r = check_scalar(r_next, "r_next")
        return float(_inverse_step(self._state, *self.inverse._args(), r - self.inverse.offset))

    def _params(self) -> np.ndarray:
        inv = self.inverse
        return np.concatenate([[float(inv.thresholds.size)], inv.thresholds, inv.weights,
                               inv._cum, inv.thresholds_inv, inv.weights_inv,
                               [inv.u_min, inv.u_max, inv.offset]])

    def compiled(self) -> CompiledStep:
        """The compiled step ``step(params, state, r, y) -> u`` and a copy of the state."""
        return CompiledStep(_loop_step, self._params(), self._state.copy())

    def compensate(self, reference: ArrayLike) -> np.ndarray:
        """Inputs for a whole reference from the current reset state (state untouched)."""
        r = as_signal(reference, "reference")
        return _inverse_batch(self._state.copy(), *self.inverse._args(),
                              r - self.inverse.offset)


def _check_limit(value: float, name: str) -> float:
    if isinstance(value, (int, float, np.integer, np.floating)) and np.isinf(value):
        return float(value)
    return check_scalar(value, name)


# -------------------------------------------------------------------- identification
def _bounded_lstsq(X: np.ndarray, t: np.ndarray, lb: np.ndarray) -> np.ndarray:
    """``min ‖X x − t‖`` subject to ``x ≥ lb``, solved on the QR-reduced problem.

    With ``X = Q R``, ``‖X x − t‖² = ‖R x − Qᵀ t‖² + const``: bounded-variable least squares
    (``lsq_linear``, BVLS) on the small triangular system.
    """
    q, r = np.linalg.qr(X)
    sol = lsq_linear(r, q.T @ t, bounds=(lb, np.inf), method="bvls", tol=1e-15)
    return sol.x


def _output_error_problem(P: np.ndarray, y: np.ndarray, p: int, T: np.ndarray):
    """``unpack``, residual and analytic Jacobian of the free-run criterion.

    Parameters ``x = (a_1 … a_p, b_1 … b_{p−1}, ω, offset)``; ``b_p = A(1) − Σ_{l<p} b_l``
    keeps the lag's DC gain at 1 (so the scale of ``w = T ω`` is identifiable). With
    ``y_s = (B/A) v`` and ``v = P w``: ``∂y_s/∂a_j = (1/A)(q^{−p} v − q^{−j} y_s)``,
    ``∂y_s/∂b_l = (1/A)(q^{−l} v − q^{−p} v)``, ``∂y_s/∂ω = (B/A) P T``.
    """
    m = P.shape[1]
    PT = P @ T
    big = 1e6 * (np.std(y) + 1.0)

    def unpack(x):
        af = np.r_[1.0, x[:p]]
        bf = np.r_[0.0, x[p:2 * p - 1], 0.0]
        bf[p] = af.sum() - bf[1:p].sum()
        return af, bf, T @ x[2 * p - 1:2 * p - 1 + m], x[-1]

    def unstable(af):
        return bool(np.any(np.abs(np.roots(af)) >= 1.0))

    def resid(x):
        af, bf, wf, off = unpack(x)
        if unstable(af):
            return np.full(y.size, big)
        return scipy.signal.lfilter(bf, af, P @ wf) + off - y

    def shift(x, j):
        return np.r_[np.zeros(j), x[:x.size - j]]

    def jac(x):
        af, bf, wf, _ = unpack(x)
        J = np.zeros((y.size, x.size))
        if unstable(af):
            return J
        v = P @ wf
        g = scipy.signal.lfilter([1.0], af, v)
        h = scipy.signal.lfilter([1.0], af, scipy.signal.lfilter(bf, af, v))
        gp = shift(g, p)
        for j in range(1, p + 1):
            J[:, j - 1] = gp - shift(h, j)
        for j in range(1, p):
            J[:, p + j - 1] = shift(g, j) - gp
        J[:, 2 * p - 1:2 * p - 1 + m] = scipy.signal.lfilter(bf, af, PT, axis=0)
        J[:, -1] = 1.0
        return J

    return unpack, resid, jac, unstable


def _refine_output_error(P, y, a, b, w, offset, frac):
    """Free-run least squares over (a, b_1 … b_{p−1}, ω ≥ 0, offset), from the ARX estimate.

    Keeps the starting estimate when it is unstable or when the refinement does not lower
    the criterion.
    """
    p = a.size - 1
    m = P.shape[1]
    T = _linear_share(m, frac)
    unpack, resid, jac, unstable = _output_error_problem(P, y, p, T)
    if unstable(a):
        return a, b, w, offset
    omega0 = np.maximum(np.linalg.lstsq(T, w, rcond=None)[0], 0.0)
    lb = np.r_[np.full(2 * p - 1, -np.inf), np.zeros(m), -np.inf]
    x0 = np.clip(np.r_[a[1:], b[1:p], omega0, offset], lb, np.inf)
    sol = least_squares(resid, x0, jac=jac, bounds=(lb, np.inf), method="trf",
                        x_scale="jac", ftol=1e-10, xtol=1e-10, gtol=1e-10, max_nfev=_OE_MAX_NFEV)
    if not np.sum(sol.fun**2) <= np.sum(resid(x0) ** 2):
        return a, b, w, offset
    af, bf, wf, off = unpack(sol.x)
    return af, bf, wf, float(off)


def _linear_share(m: int, frac: float) -> np.ndarray:
    """``T`` with ``w = T ω``: ``w_0 = ω_0 + f/(1−f) Σ_{i≥1} ω_i``, so ``w_0 ≥ f Σ w``."""
    T = np.eye(m)
    T[0, 1:] = frac / (1.0 - frac)
    return T


class PrandtlIshlinskiiModel:
    """A Prandtl–Ishlinskii operator + linear lag identified from input/output data.

    Parameters
    ----------
    n_operators : int
        Number of plays (default 10) when ``thresholds`` is not given; the thresholds are
        then ``r_i = i (max u − min u) / (2 n)``, i = 0 … n−1, over the data's input range.
    thresholds : sequence of float, optional
        Explicit thresholds (V), starting at 0 and increasing.
    lag_order : int
        Order of the linear lag ``A(q) y = B(q) v + c`` (numerator and denominator of this
        order, one sample of delay); 0 for a static operator ``y = Γ[u] + c``.
    method : {"output-error", "equation-error"}
        ``"equation-error"`` stops after the alternating least squares (an ARX criterion:
        exact on noise-free data, biased by measurement noise, which pulls the lag's poles
        away from 1 at high sample rates). ``"output-error"`` (default) then minimises the
        free-run error ``y − G(q) Γ[u] − offset`` over the lag, the weights (``≥ 0``) and
        the offset with ``scipy.optimize.least_squares`` (bounded trust region), starting
        from the equation-error estimate.
    min_linear_fraction : float
        Lower bound ``f`` (0 ≤ f < 1; default 0) of the linear part's share of the weights,
        ``w_0 ≥ f Σ_i w_i``. Kuhnen's inverse needs ``w_0 > 0``; a plant without a linear
        part (a backlash) fits ``w_0 = 0``, and a small ``f`` gives an invertible, steep model
        instead. Enforced exactly by the substitution ``w_0 = ω_0 + f/(1−f) Σ_{i≥1} ω_i``,
        ``w_i = ω_i`` (``ω ≥ 0``), which keeps the fit a bounded least-squares problem.
    max_iter : int
        Alternating least-squares sweeps (module docstring).
    tol : float
        Stop when the relative change of the residual falls below ``tol``.

    Attributes
    ----------
    thresholds_ : ndarray
        Play thresholds (V).
    weights_ : ndarray
        Weights ``w_i ≥ 0`` of Γ, scaled so the lag has unit DC gain.
    offset_ : float
        Static output offset (unit of ``y``).
    a_ : ndarray
        Denominator ``[1, a_1, …, a_p]`` of the lag (in ``q^{-1}``).
    b_ : ndarray
        Numerator ``[0, b_1, …, b_p]`` of the lag, unit DC gain.
    rmse_ : float
        RMSE of the free-run output ``predict(u) − y`` on the fitted data.
    equation_rmse_ : float
        RMSE of the equation-error (ARX) stage.
    n_iter_ : int
        Alternating sweeps done.
    """

    def __init__(
        self,
        *,
        n_operators: int = 10,
        thresholds: Sequence[float] | None = None,
        lag_order: int = 2,
        method: str = "output-error",
        min_linear_fraction: float = 0.0,
        max_iter: int = 50,
        tol: float = 1e-12,
    ) -> None:
        self.n_operators = n_operators
        self.thresholds = thresholds
        self.lag_order = lag_order
        self.method = method
        self.min_linear_fraction = min_linear_fraction
        self.max_iter = max_iter
        self.tol = tol

    # ------------------------------------------------------------------ fitting
    def fit(self, u: ArrayLike, y: ArrayLike) -> PrandtlIshlinskiiModel:
        """Identify the model from an input ``u`` and output ``y`` recorded from rest."""
        u = as_signal(u, "u")
        y = as_signal(y, "y")
        n = check_same_length(u=u, y=y)
        p = check_scalar(self.lag_order, "lag_order", integer=True, low=0, high=8)
        max_iter = check_scalar(self.max_iter, "max_iter", integer=True, low=1)
        tol = check_scalar(self.tol, "tol", nonnegative=True)
        method = check_choice(self.method, "method", ("output-error", "equation-error"))
        frac = check_scalar(self.min_linear_fraction, "min_linear_fraction", nonnegative=True)
        if frac >= 1.0:
            raise InputError("min_linear_fraction", f"must be < 1, got {frac:g}")
        if self.thresholds is None:
            m = check_scalar(self.n_operators, "n_operators", integer=True, low=1, high=1000)
            span = float(u.max() - u.min())
            if span <= 0:
                raise InputError("u", "is constant: no hysteresis to identify")
            thr = np.arange(m) * span / (2.0 * m)
        else:
            thr = _check_thresholds(self.thresholds)
            if thr[0] != 0.0:
                raise InputError("thresholds", "must start at 0 (the linear part)")
        m = thr.size
        if n < 4 * (m + 2 * p + 1):
            raise InputError("u", f"needs at least {4 * (m + 2 * p + 1)} samples, got {n}")
        P = _play_matrix(u, thr, np.zeros(m))
        if p == 0:
            w, c, res = self._fit_static(P, y, frac)
            a, b = np.ones(1), np.ones(1)
            it = 1
        else:
            a, b, w, c, res, it = self._fit_dynamic(P, y, p, max_iter, tol, frac)
        offset = float(c / np.sum(a))
        if p > 0 and method == "output-error":
            a, b, w, offset = _refine_output_error(P, y, a, b, w, offset, frac)
        self.thresholds_ = thr
        self.weights_ = w
        self.a_ = a
        self.b_ = b
        self.offset_ = offset
        self.equation_rmse_ = float(res)
        sim = scipy.signal.lfilter(b, a, P @ w) + offset
        if not np.all(np.isfinite(sim)):
            raise NotInvertibleError("the identified lag is unstable")
        self.rmse_ = float(np.sqrt(np.mean((sim - y) ** 2)))
        self.n_iter_ = it
        return self

    @staticmethod
    def _fit_static(P: np.ndarray, y: np.ndarray, frac: float
                    ) -> tuple[np.ndarray, float, float]:
        T = _linear_share(P.shape[1], frac)
        X = np.column_stack([P @ T, np.ones(P.shape[0])])
        lb = np.r_[np.zeros(P.shape[1]), -np.inf]
        x = _bounded_lstsq(X, y, lb)
        r = X @ x - y
        return T @ x[:-1], float(x[-1]), float(np.sqrt(np.mean(r * r)))

    @staticmethod
    def _lags(x: np.ndarray, p: int) -> np.ndarray:
        """Columns ``x_{k−1}, …, x_{k−p}`` for ``k = p … N−1``; x may be 1-D or 2-D."""
        n = x.shape[0]
        return np.stack([x[p - j - 1:n - j - 1] for j in range(p)], axis=1)

    def _fit_dynamic(self, P, y, p, max_iter, tol, frac):
        n, m = P.shape
        target = y[p:]
        ylag = -self._lags(y, p)  # columns multiply a_1 … a_p
        plag = self._lags(P, p)  # (N−p, p, m)
        ones = np.ones((n - p, 1))
        # Bai: unconstrained over-parameterised regression, rank-one split of Θ = b wᵀ
        X = np.column_stack([ylag, plag.reshape(n - p, p * m), ones])
        theta, *_ = np.linalg.lstsq(X, target, rcond=None)
        big = theta[p:p + p * m].reshape(p, m)
        uu, ss, vt = np.linalg.svd(big)
        b = uu[:, 0] * ss[0]
        w = vt[0]
        if w.sum() < 0:
            b, w = -b, -w
        w = np.maximum(w, 0.0)
        T = _linear_share(m, frac)
        prev = np.inf
        it = 0
        for it in range(1, max_iter + 1):  # noqa: B007 - it is reported
            # a, w ≥ 0, c with b fixed (B(1) > 0: a positive static gain)
            if b.sum() < 0:
                b = -b
            F = np.einsum("kjm,j->km", plag, b)
            X1 = np.column_stack([ylag, F @ T, ones])
            lb = np.r_[np.full(p, -np.inf), np.zeros(m), -np.inf]
            w = T @ _bounded_lstsq(X1, target, lb)[p:p + m]
            if not np.any(w > 0):
                raise NotInvertibleError("all Prandtl–Ishlinskii weights fitted to zero")
            # a, b, c with w fixed
            V = self._lags(P @ w, p)
            X2 = np.column_stack([ylag, V, ones])
            th, *_ = np.linalg.lstsq(X2, target, rcond=None)
            b = th[p:2 * p]
            r = X2 @ th - target
            res = float(np.sqrt(np.mean(r * r)))
            if prev - res <= tol * max(res, 1e-300) or res == 0.0:
                break
            prev = res
        a = np.r_[1.0, th[:p]]
        c = th[-1]
        gain = b.sum() / a.sum()
        if gain == 0 or not np.isfinite(gain):
            raise NotInvertibleError("the identified lag has zero DC gain")
        # unit-DC-gain lag; Γ carries the static gain (a negative gain is not monotone)
        if gain < 0:
            raise NotInvertibleError("the identified static gain is negative")
        return a, np.r_[0.0, b / gain], w * gain, c, res, it

    # --------------------------------------------------------------------- use
    def _check_fitted(self) -> None:
        if not hasattr(self, "weights_"):
            raise InputError("model", "is not fitted; call fit(u, y) first")

    def hysteresis_output(self, u: ArrayLike) -> np.ndarray:
        """The identified operator ``Γ[u]`` from rest."""
        self._check_fitted()
        return pi_operator(u, self.thresholds_, self.weights_)

    def predict(self, u: ArrayLike) -> np.ndarray:
        """Free-run output for the input ``u`` from rest: ``y = G(q) Γ[u] + offset``."""
        v = self.hysteresis_output(u)
        return scipy.signal.lfilter(self.b_, self.a_, v) + self.offset_

    def inverse(self, *, u_min: float = -np.inf, u_max: float = np.inf) -> PIInverseCompensator:
        """Kuhnen's inverse of the static part as a feed-forward compensator.

        Raises
        ------
        NotInvertibleError
            If the fitted linear weight ``w_0`` is zero.
        """
        self._check_fitted()
        return PIInverseCompensator(self.thresholds_, self.weights_, offset=self.offset_,
                                    u_min=u_min, u_max=u_max)

    def loop_compensator(self, u_min: float, u_max: float) -> PILoopCompensator:
        """:meth:`inverse` with the closed loops' compensator interface (a fresh one per call).

        ``model.loop_compensator`` is the ``compensator`` argument of
        :func:`hystnarx.design.design_variant`.
        """
        return PILoopCompensator(self.inverse(u_min=u_min, u_max=u_max))


#: Smallest linear share ``w_0 / Σ w`` :func:`identify_pi_baseline` accepts before refitting.
MIN_LINEAR_SHARE = 0.05


def identify_pi_baseline(
    u: ArrayLike,
    y: ArrayLike,
    *,
    n_operators: int = 10,
    lag_order: int = 2,
    min_linear_share: float = MIN_LINEAR_SHARE,
) -> tuple[PrandtlIshlinskiiModel, str | None]:
    """The Prandtl–Ishlinskii baseline identified as a user would: one fixed rule.

    A :class:`PrandtlIshlinskiiModel` (``n_operators`` plays, ``lag_order`` lag, output
    error) on ``(u, y)``; when the fitted linear share ``w_0 / Σ w`` is below
    ``min_linear_share`` (a backlash has no linear part, and Kuhnen's inverse of a tiny
    ``w_0`` is a near-vertical, chattering law) it is refitted with
    ``min_linear_fraction=min_linear_share``.

    Returns
    -------
    model : PrandtlIshlinskiiModel
    note : str or None
        Says when the refit happened.
    """
    share = check_scalar(min_linear_share, "min_linear_share", nonnegative=True, high=0.99)
    model = PrandtlIshlinskiiModel(n_operators=n_operators, lag_order=lag_order).fit(u, y)
    fitted = float(model.weights_[0] / model.weights_.sum())
    if fitted >= share:
        return model, None
    note = (f"linear share w_0/Σw = {fitted:.2g} < {share:g}: refitted with "
            f"min_linear_fraction={share:g}")
    model = PrandtlIshlinskiiModel(n_operators=n_operators, lag_order=lag_order,
                                   min_linear_fraction=share).fit(u, y)
    return model, note
