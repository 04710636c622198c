"""Adaptive inverse compensation: the inverse law evaluated with parameters estimated online.

:class:`AdaptiveInverseCompensator` runs, at every sample ``k`` (one compiled call,
:func:`adaptive_step`):

1. recursive least squares (:mod:`hystnarx.narx.online`, Bierman UD form, forgetting with a
   covariance bound, optional data filtering) on the pair (previous input ``u_{k−1}``,
   measured ``y_k``): the model's coefficients θ̂_k for its fixed structure — only while the
   law's target is exciting (**excitation test**, conditional updating: once the target
   ``r_{k+L}`` has stayed within ±``excitation`` of an anchor for ``excitation_window``
   samples, θ̂ and P are held; Åström & Wittenmark 1995, §11.2);
2. the safeguards, which turn θ̂_k into the parameters θ_k the law uses:

   * **freeze** — when the input gain estimate ``σ θ̂_g`` (``θ_g`` the coefficient of
     ``x_i[k−L]``, ``σ`` its sign in the initial model) falls below ``freeze_gain``, the law
     keeps the last accepted θ; after ``reset_after`` frozen samples in a row the estimator
     is **reset** to the last accepted θ with ``P = p0 I``;
   * **projection** — otherwise θ_k = θ̂_k projected onto the set where the inverse stays
     usable: ``σ θ_g ≥ gain_min`` (sign of the input gain fixed, no division by a vanishing
     gain) and, for laws linear in the input, the zeros of the input polynomial
     ``B(z) = θ_g z^n + θ_{g+1} z^{n−1} + … + θ_{g+n}`` (the coefficients of
     ``x_i[k−L]``, ``x_i[k−L−1]``, …) of modulus ``≤ root_max < 1``: the law computes
     ``u_k`` from ``u_{k−1}, …`` through ``B``, so a zero outside the unit circle would make
     the compensator's own recursion unstable. The projection scales the tail coefficients
     ``θ_{g+j} ← θ_{g+j} ρ^j`` with ``ρ = root_max / max|z|``, which scales the zeros by ρ;
3. the inverse law (eq. 16, :func:`~hystnarx.inverse.kernel.law_step`) with θ_k — the law
   reads its coefficients from its parameter vector, so no re-derivation is needed: the
   cost per sample is that of the law itself plus the RLS step.

The compiled form is a :class:`~hystnarx.compiled.CompiledStep` in the compensator role,
``u_k = step(params, state, r_{k+L}, y_k)``, so :func:`hystnarx.closedloop.closed_loop`
drives it like the fixed compensator. The status of every sample (``state[flag_index]``)
holds the :class:`~hystnarx.inverse.InverseFlag` bits of the law and the
:class:`AdaptiveFlag` bits of the safeguards.

References: L. Ljung and T. Söderström, *Theory and Practice of Recursive Identification*,
MIT Press, 1983; G. J. Bierman, *Factorization Methods for Discrete Sequential Estimation*,
Academic Press, 1977; G. C. Goodwin and K. S. Sin, *Adaptive Filtering, Prediction and
Control*, Prentice-Hall, 1984 (parameter projection, covariance resetting); K. J. Åström and
B. Wittenmark, *Adaptive Control*, 2nd ed., Addison-Wesley, 1995 (§11.2: conditional
updating, data filtering).
"""

from __future__ import annotations

import enum
import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from .._validation import check_scalar
from ..compiled import CompiledStep
from ..errors import InputError
from ..narx.lowered import n_signal_rows
from ..narx.model import PolynomialNARX
from ..narx.online import (
    adapted_terms,
    check_forgetting,
    check_reset_error,
    check_structure,
    default_holdoff,
    rls_observe,
    rls_params,
    rls_reset_covariance,
    rls_set_input,
    rls_state,
    rls_update,
    state_offsets,
)
from ..narx.terms import Kind, Signal, Term
from .compensator import InverseCompensator
from .kernel import H_NF, H_NT, HEAD, law_step

__all__ = ["AdaptiveFlag", "AdaptiveInverseCompensator", "adaptive_step", "input_polynomial"]


class AdaptiveFlag(enum.IntFlag):
    """Per-sample status bits of :class:`AdaptiveInverseCompensator`.

    The low three bits are those of :class:`~hystnarx.inverse.InverseFlag` (the law's
    status); the others report the safeguards.
    """

    OK = 0
    GUARDED = 1
    CLIPPED = 2
    INCONSISTENT = 4
    FROZEN = 8
    """The input gain estimate was under ``freeze_gain``: the law kept the last θ."""
    PROJECTED = 16
    """θ̂ was projected (gain raised to ``gain_min`` or input-polynomial zeros pulled in)."""
    RESET = 32
    """The estimator was reset to the last accepted θ with ``P = p0 I``."""
    UNEXCITED = 64
    """Excitation test: the law's target had stayed within ±``excitation`` for
    ``excitation_window`` samples, so RLS did not update (θ̂ and P kept)."""


# parameter header (float64); followed by the tail term indices, then the RLS parameters
(A_ORP, A_NRP, A_NRS, A_OLP, A_NLP, A_OLS, A_NLS, A_OAD, A_OTH, A_OCF, A_NT, A_GAIN,
 A_SIGN, A_GMIN, A_FREEZE, A_RMAX, A_RESET, A_P0, A_LFLAG, A_NTAIL, A_EXC, A_EXCW) = range(22)
A_HEAD = 22
# adaptive scalars in the state: status, frozen run length, resets, projections; the
# excitation test's anchor (target value), quiet run length and unexcited samples
AD_FLAG, AD_FROZEN, AD_RESETS, AD_PROJ, AD_ANCHOR, AD_QUIET, AD_UNEXC = range(7)
AD_SIZE = 7


@njit(cache=True)
def _max_root_modulus(b, o, g, params, ntail):  # pragma: no cover - compiled
    """Largest |zero| of θ_g z^n + θ_{t1} z^{n−1} + … (tail indices in ``params``)."""
    b0 = b[o + g]
    if ntail == 1:
        i1 = int(params[A_HEAD])
        return abs(b[o + i1] / b0) if i1 >= 0 else 0.0
    if ntail == 2:
        i1 = int(params[A_HEAD])
        i2 = int(params[A_HEAD + 1])
        p = b[o + i1] / b0 if i1 >= 0 else 0.0
        q = b[o + i2] / b0 if i2 >= 0 else 0.0
        disc = p * p - 4.0 * q
        if disc < 0.0:
            return math.sqrt(q)  # complex pair: |z|² = q
        sq = math.sqrt(disc)
        return max(abs(0.5 * (-p + sq)), abs(0.5 * (-p - sq)))
    c = np.zeros(ntail + 1, dtype=np.complex128)
    c[0] = b0
    for j in range(ntail):
        idx = int(params[A_HEAD + j])
        if idx >= 0:
            c[j + 1] = b[o + idx]
    z = np.roots(c)
    rho = 0.0
    for zi in z:
        rho = max(rho, abs(zi))
    return rho


@njit(cache=True, inline="always")
def _excited(params, state, o_ad, r_next):  # pragma: no cover - compiled
    """Excitation test (conditional updating): False once the law's target has stayed
    within ±``excitation`` of an anchor for ``excitation_window`` samples; the anchor moves
    to the target whenever it leaves that band. Always True with ``excitation = 0``."""
    thr = params[A_EXC]
    if not thr > 0.0:
        return True
    if abs(r_next - state[o_ad + AD_ANCHOR]) > thr:
        state[o_ad + AD_ANCHOR] = r_next
        state[o_ad + AD_QUIET] = 0.0
    else:
        state[o_ad + AD_QUIET] += 1.0
    return state[o_ad + AD_QUIET] < params[A_EXCW]


@njit(cache=True)
def adaptive_step(params, state, r_next, y):  # pragma: no cover - compiled
    """One sample: RLS update with (``u_{k−1}``, ``y_k``), safeguards, inverse law with θ_k.

    Compensator role of :class:`~hystnarx.compiled.CompiledStep`: returns ``u_k`` for the
    reference ``r_{k+L}`` and the measured output ``y_k``.
    """
    o_rp = int(params[A_ORP])
    rp = params[o_rp : o_rp + int(params[A_NRP])]
    rs = state[0 : int(params[A_NRS])]
    o_lp = int(params[A_OLP])
    lp = state[o_lp : o_lp + int(params[A_NLP])]
    o_ls = int(params[A_OLS])
    ls = state[o_ls : o_ls + int(params[A_NLS])]
    o_ad = int(params[A_OAD])
    o_th = int(params[A_OTH])
    o_cf = int(params[A_OCF])
    nt = int(params[A_NT])
    g = int(params[A_GAIN])
    s0 = params[A_SIGN]

    flag = 0
    rls_observe(rp, rs, y)
    if _excited(params, state, o_ad, r_next):
        rls_update(rp, rs)
    else:
        flag |= 64
        state[o_ad + AD_UNEXC] += 1.0
    if s0 * rs[o_th + g] < params[A_FREEZE]:
        flag |= 8
        state[o_ad + AD_FROZEN] += 1.0
        if state[o_ad + AD_FROZEN] >= params[A_RESET]:
            for t in range(nt):
                rs[o_th + t] = lp[o_cf + t]
            rls_reset_covariance(rp, rs, params[A_P0])
            state[o_ad + AD_FROZEN] = 0.0
            state[o_ad + AD_RESETS] += 1.0
            flag |= 32
    else:
        state[o_ad + AD_FROZEN] = 0.0
        for t in range(nt):
            lp[o_cf + t] = rs[o_th + t]
        projected = False
        if s0 * lp[o_cf + g] < params[A_GMIN]:
            lp[o_cf + g] = s0 * params[A_GMIN]
            projected = True
        ntail = int(params[A_NTAIL])
        if ntail > 0:
            rho = _max_root_modulus(lp, o_cf, g, params, ntail)
            if rho > params[A_RMAX]:
                c = params[A_RMAX] / rho
                f = c
                for j in range(ntail):
                    idx = int(params[A_HEAD + j])
                    if idx >= 0:
                        lp[o_cf + idx] *= f
                    f *= c
                projected = True
        if projected:
            flag |= 16
            state[o_ad + AD_PROJ] += 1.0
    u = law_step(lp, ls, r_next, y, ls[:0])
    rls_set_input(rp, rs, 1, u)
    flag |= int(ls[int(params[A_LFLAG])])
    state[o_ad + AD_FLAG] = flag
    return u


def input_polynomial(model: PolynomialNARX, input: int = 1) -> tuple[int, list[int]]:
    """Indices of the input gain term ``x_i[k−L]`` and of the tail ``x_i[k−L−1], …``.

    Returns ``(g, tail)``; a tail entry is −1 where the model has no such term (its
    coefficient is 0), and the tail stops at the largest lag of a pure linear input term.

    Raises
    ------
    InputError
        The model has no pure linear term ``x_i[k−L]`` at the input's smallest lag ``L``.
    """
    own = (Signal(Kind.INPUT, input), Signal(Kind.SIGN_DINPUT, input),
           Signal(Kind.SIGN_INPUT, input))
    lags = [f.lag for t in model.terms for f in t.factors if f.signal in own]
    lead = min(lags) if lags else 0
    index = {t: j for j, t in enumerate(model.terms)}
    g = index.get(Term.parse(f"x{input}[k-{lead}]"), -1) if lead > 0 else -1
    if g < 0:
        raise InputError(
            "model", f"needs a linear input term x{input}[k-{lead}] at the input's smallest lag "
                     f"(the input gain the adaptive law divides by)")
    pure = [t.factors[0].lag for t in model.terms
            if len(t.factors) == 1 and t.factors[0].power == 1
            and t.factors[0].signal == Signal(Kind.INPUT, input)]
    tail = [index.get(Term.parse(f"x{input}[k-{lag}]"), -1)
            for lag in range(lead + 1, max(pure) + 1)]
    return g, tail


class AdaptiveInverseCompensator:
    """The analytical inverse (eq. 16) with its coefficients re-estimated online by RLS.

    See the module docstring for the algorithm and the safeguards. Single-input models whose
    input enters with a lag ``L ≥ 1`` and through a linear term ``x1[k−L]``.

    Parameters
    ----------
    model : PolynomialNARX
        The initial model (structure and θ_0), e.g. identified on excitation data. No noise
        terms.
    sign_mode, output_source, u_min, u_max, rate_limit, u0, min_gain, min_step
        As for :class:`~hystnarx.inverse.InverseCompensator` (``output_source`` defaults to
        ``"measured"``: the adaptive law reads the output it also learns from).
    forgetting : float
        RLS forgetting factor λ (memory about ``1/(1 − λ)`` samples).
    p0 : float
        Initial RLS covariance ``p0 I`` (uncertainty of θ_0; also the covariance after a
        reset).
    trace_max : float, optional
        RLS covariance bound (default ``n_terms · p0``; see :mod:`hystnarx.narx.online`).
    prefilter : float, optional
        RLS data filter cutoff in cycles per sample (see
        :class:`~hystnarx.narx.online.OnlineNARX`); default None (off).
    dead_zone : float
        No RLS update when the a-priori error is within ±``dead_zone`` (output units).
    gain_min : float, optional
        Smallest admissible ``|θ_g|`` (projection). Default ``|θ_g,0| / 4``.
    freeze_gain : float, optional
        The law freezes when ``σ θ̂_g < freeze_gain``. Default ``gain_min / 2``.
    root_max : float
        Largest admissible modulus of the input polynomial's zeros (``0 < root_max < 1``).
    reset_after : int
        Frozen samples in a row after which the estimator is reset.
    adapt : "all", "input" or sequence of terms
        Which coefficients RLS re-estimates (:func:`hystnarx.narx.online.adapted_terms`);
        ``"input"`` holds the output dynamics. The input gain term must be among them.
    reset_error, reset_holdoff
        Automatic covariance resetting on a large prediction error, as for
        :class:`~hystnarx.narx.online.OnlineNARX` (off by default).
    excitation : float
        Excitation test (conditional updating, docs/adaptive.md): RLS updates only while the
        law's target ``r_{k+L}`` has left a band of ±``excitation`` (output units) around
        its last anchor within the last ``excitation_window`` samples; at a constant
        reference the estimate and ``P`` are held (flag ``UNEXCITED``). 0 (default): off.
        A data-derived value is the model's one-step residual RMS on its identification
        record (:func:`~hystnarx.narx.online.one_step_rms`), what
        :func:`~hystnarx.adaptive_scenarios.run_drift_scenario` uses.
    excitation_window : int, optional
        Quiet samples after which the test stops the update (≥ 1; default
        ``model.start + 1``, the regressors' window).

    Attributes
    ----------
    law_ : InverseLaw
        The derived law (structure; its coefficients are the initial ones).
    gain_index_ : int
        Index of the input gain term ``x1[k−L]`` in ``model.terms``.
    tail_indices_ : list of int
        Indices of ``x1[k−L−1], …`` (−1 where absent); empty for laws of degree ≥ 2.
    last_flag_ : AdaptiveFlag
        Status of the last :meth:`step`.
    """

    def __init__(
        self,
        model: PolynomialNARX,
        *,
        sign_mode: str = "consistent",
        output_source: str = "measured",
        u_min: float = -math.inf,
        u_max: float = math.inf,
        rate_limit: float | None = None,
        u0: float = 0.0,
        min_gain: float = 1e-9,
        min_step: float = 1e-12,
        forgetting: float = 0.995,
        p0: float = 1.0,
        trace_max: float | None = None,
        dead_zone: float = 0.0,
        gain_min: float | None = None,
        freeze_gain: float | None = None,
        root_max: float = 0.95,
        reset_after: int = 1000,
        adapt: Any = "all",
        reset_error: float = math.inf,
        reset_holdoff: int | None = None,
        excitation: float = 0.0,
        excitation_window: int | None = None,
        prefilter: float | None = None,
    ) -> None:
        model = check_structure(model)
        if model.n_inputs != 1:
            raise InputError("model", f"the adaptive compensator needs a single-input model, "
                                      f"got {model.n_inputs} inputs")
        self._base = InverseCompensator(
            model, sign_mode=sign_mode, output_source=output_source, u_min=u_min, u_max=u_max,
            rate_limit=rate_limit, u0=u0, min_gain=min_gain, min_step=min_step)
        self.law_ = self._base.law_
        if self.law_.lead < 1:
            raise InputError("model", "the input must enter with a lag ≥ 1 (the RLS step "
                                      "uses y_k before u_k is known)")
        self.model0 = model
        self.gain_index_, tail = input_polynomial(model, 1)
        self.tail_indices_ = tail if self.law_.degree == 1 else []
        theta_g = float(model.coefficients[self.gain_index_])
        if theta_g == 0.0:
            raise InputError("model", "the input gain coefficient is 0: no inverse")
        self.gain_sign = 1.0 if theta_g > 0 else -1.0
        self.forgetting = check_forgetting(forgetting)
        self.p0 = check_scalar(p0, "p0", positive=True)
        self.adapted_ = adapted_terms(model, adapt)
        if self.gain_index_ not in self.adapted_:
            raise InputError("adapt", f"must include the input gain term "
                                      f"{model.terms[self.gain_index_]}")
        n = len(self.adapted_)
        self.trace_max = n * self.p0 if trace_max is None else check_scalar(
            trace_max, "trace_max", positive=True)
        self.dead_zone = check_scalar(dead_zone, "dead_zone", nonnegative=True)
        self.gain_min = (abs(theta_g) / 4.0 if gain_min is None
                         else check_scalar(gain_min, "gain_min", positive=True))
        self.freeze_gain = (self.gain_min / 2.0 if freeze_gain is None
                            else check_scalar(freeze_gain, "freeze_gain", positive=True))
        if self.freeze_gain > self.gain_min:
            raise InputError("freeze_gain", f"must not exceed gain_min ({self.gain_min:g})")
        if abs(theta_g) < self.gain_min:
            raise InputError("gain_min", f"exceeds the initial model's |input gain| "
                                         f"{abs(theta_g):g}")
        self.root_max = check_scalar(root_max, "root_max", positive=True)
        if not self.root_max < 1.0:
            raise InputError("root_max", f"must be < 1 (zeros inside the unit circle), "
                                         f"got {self.root_max:g}")
        self.reset_after = int(check_scalar(reset_after, "reset_after", integer=True, low=1))
        self.reset_error = check_reset_error(reset_error)
        self.reset_holdoff = default_holdoff(reset_holdoff, self.forgetting)
        self.excitation = check_scalar(excitation, "excitation", nonnegative=True)
        self.excitation_window = (
            model.start + 1 if excitation_window is None
            else int(check_scalar(excitation_window, "excitation_window", integer=True, low=1)))
        self._rls_params = rls_params(model, self.forgetting, self.trace_max, self.dead_zone,
                                      self.adapted_, reset_error=self.reset_error,
                                      reset_holdoff=self.reset_holdoff, p0=self.p0,
                                      prefilter=prefilter)
        self.prefilter = prefilter
        self._rls_offsets = state_offsets(model.n_terms, model.start + 1, n_signal_rows(1), n)
        self.last_flag_ = AdaptiveFlag.OK
        self.reset()

    # ------------------------------------------------------------------ state
    @property
    def lead(self) -> int:
        """``L``: :meth:`step` at sample ``k`` takes the reference at ``k + L``."""
        return self.law_.lead

    def reset(self, reference_initial: float | ArrayLike = 0.0, *, u0: float | None = None,
              coefficients: ArrayLike | None = None) -> None:
        """Fresh law state and estimator (θ̂ = θ_law = ``coefficients``, default θ_0).

        ``reference_initial`` and ``u0`` as for :meth:`InverseCompensator.reset`.
        """
        self._base.reset(reference_initial, u0=u0)
        law = self._base.compiled()
        theta = self.model0.coefficients if coefficients is None else np.asarray(
            coefficients, dtype=np.float64)
        if theta.shape != self.model0.coefficients.shape or not np.all(np.isfinite(theta)):
            raise InputError("coefficients", f"needs {self.model0.n_terms} finite values")
        rs = rls_state(self.model0, theta, self.p0, len(self.adapted_))
        lp = law.params.copy()
        nt, nf = int(lp[H_NT]), int(lp[H_NF])
        o_cf = HEAD + nt + 1 + 3 * nf
        lp[o_cf : o_cf + nt] = theta
        ls = law.state
        o_lp = rs.size
        o_ls = o_lp + lp.size
        o_ad = o_ls + ls.size
        ad = np.zeros(AD_SIZE)
        ad[AD_ANCHOR] = math.inf  # the first target always moves the anchor
        self._state = np.concatenate([rs, lp, ls, ad])
        head = np.zeros(A_HEAD)
        tail = np.asarray(self.tail_indices_, dtype=np.float64)
        head[A_ORP] = A_HEAD + tail.size
        head[A_NRP] = self._rls_params.size
        head[A_NRS] = rs.size
        head[A_OLP], head[A_NLP] = o_lp, lp.size
        head[A_OLS], head[A_NLS] = o_ls, ls.size
        head[A_OAD] = o_ad
        head[A_OTH] = self._rls_offsets["theta"]
        head[A_OCF] = o_cf
        head[A_NT] = nt
        head[A_GAIN] = self.gain_index_
        head[A_SIGN] = self.gain_sign
        head[A_GMIN] = self.gain_min
        head[A_FREEZE] = self.freeze_gain
        head[A_RMAX] = self.root_max
        head[A_RESET] = self.reset_after
        head[A_P0] = self.p0
        head[A_LFLAG] = law.flag_index
        head[A_NTAIL] = tail.size
        head[A_EXC] = self.excitation
        head[A_EXCW] = self.excitation_window
        self._params = np.concatenate([head, tail, self._rls_params])
        self._o_cf = o_lp + o_cf
        self.last_flag_ = AdaptiveFlag.OK

    def reset_estimator(self, coefficients: ArrayLike | None = None) -> None:
        """The reset path: θ̂ ← ``coefficients`` (default: θ the law uses now), ``P ← p0 I``.

        The law's θ becomes the same vector (after projection at the next step); the history
        of signals is kept.
        """
        nt = self.model0.n_terms
        theta = self.coefficients_ if coefficients is None else np.asarray(
            coefficients, dtype=np.float64)
        if theta.shape != (nt,) or not np.all(np.isfinite(theta)):
            raise InputError("coefficients", f"needs {nt} finite values")
        o = self._rls_offsets["theta"]
        self._state[o : o + nt] = theta
        self._state[self._o_cf : self._o_cf + nt] = theta
        rls_reset_covariance(self._rls_params, self._state, self.p0)

    # ------------------------------------------------------------------ results
    @property
    def coefficients_(self) -> np.ndarray:
        """θ the law uses now (after the safeguards), one per model term."""
        return self._state[self._o_cf : self._o_cf + self.model0.n_terms].copy()

    @property
    def estimate_(self) -> np.ndarray:
        """The raw RLS estimate θ̂ (before freeze and projection)."""
        o = self._rls_offsets["theta"]
        return self._state[o : o + self.model0.n_terms].copy()

    @property
    def coefficient_slice(self) -> slice:
        """Where θ (the law's) sits in the compiled state (for loops that record it)."""
        return slice(self._o_cf, self._o_cf + self.model0.n_terms)

    @property
    def counters_(self) -> dict[str, int]:
        """Frozen samples in a row now; estimator resets, projected samples and samples
        without an RLS update by the excitation test so far."""
        o = int(self._params[A_OAD])
        return {"frozen_run": int(self._state[o + AD_FROZEN]),
                "resets": int(self._state[o + AD_RESETS]),
                "projected": int(self._state[o + AD_PROJ]),
                "unexcited": int(self._state[o + AD_UNEXC])}

    def model(self) -> PolynomialNARX:
        """Snapshot of the model the law uses now (θ after the safeguards)."""
        m = self.model0
        return PolynomialNARX(m.terms, self.coefficients_, n_inputs=1,
                              metadata={**m.metadata, "adaptive": True})

    # ------------------------------------------------------------------ stepping
    def step(self, r_next: float, *, y: float) -> float:
        """Input ``u_k`` for reference ``r_{k+L}`` and measured ``y_k`` (RLS, then the law)."""
        r = check_scalar(r_next, "r_next")
        ym = check_scalar(y, "y")
        u = adaptive_step(self._params, self._state, r, ym)
        self.last_flag_ = AdaptiveFlag(int(self._state[int(self._params[A_OAD]) + AD_FLAG]))
        return float(u)

    def compiled(self) -> CompiledStep:
        """The compiled step (compensator role), its parameters and a copy of the state."""
        return CompiledStep(adaptive_step, self._params.copy(), self._state.copy(),
                            flag_index=int(self._params[A_OAD]) + AD_FLAG)

    def __repr__(self) -> str:
        return (f"AdaptiveInverseCompensator(n_terms={self.model0.n_terms}, lead={self.lead}, "
                f"forgetting={self.forgetting:g}, p0={self.p0:g}, gain_min={self.gain_min:g}, "
                f"root_max={self.root_max:g})")

