"""The stateful inverse compensator (§III-C, §IV-B): online steps, batch, compiled form."""

from __future__ import annotations

import enum
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import as_inputs, as_signal, check_scalar
from ..compiled import CompiledStep
from ..errors import InputError
from ..narx.model import PolynomialNARX
from .kernel import (
    H_NOPS,
    compensate_kernel,
    initial_state,
    inverse_step,
    inverse_step_operators,
    law_step,
    law_step_operators,
    lower,
)
from .law import derive_inverse

__all__ = ["CompiledInverse", "InverseCompensator", "InverseFlag"]

_NO_OTHERS = np.zeros(0)


class InverseFlag(enum.IntFlag):
    """Per-sample status bits of the compensator (``flags_``, ``last_flag_``).

    OK
        The law was solved exactly on a sign-consistent branch, inside the admissible range.
    GUARDED
        Every coefficient of ``x_k`` was below ``min_gain`` in magnitude (a division by a
        vanishing signal, e.g. the velocity ``x2`` of Example 8): the previous input is held.
    CLIPPED
        No real root lay in the admissible range (actuator limits and rate limit): the
        admissible input of least model residual was applied.
    INCONSISTENT
        The sign assumption could not be met. In ``"previous"`` mode: the applied input's own
        increment sign differs from the assumed one (the paper's approximation was wrong at
        this sample). In ``"consistent"`` mode: no branch solution agreed with its own assumed
        signs; the sign-consistent point of least model residual was applied.
    """

    OK = 0
    GUARDED = 1
    CLIPPED = 2
    INCONSISTENT = 4


CompiledInverse = CompiledStep  # step(params, state, r_next, y) -> u, flag_index (compiled.py)


class InverseCompensator:
    """Online and batch analytical inverse compensation (§III-C, §IV-B, eq. 16).

    At sample ``k`` the compensator receives the reference ``L`` samples ahead,
    ``r_{k+L} = y_ref,k+L`` (``L = law_.lead``, 1 for eq. 13), and returns the input ``u_k``
    that makes the model's output at ``k+L`` equal to it, given everything known at ``k``.

    Parameters
    ----------
    model : PolynomialNARX
        The identified model (a plant model; noise terms are ignored).
    input : int or str
        The input to compensate (``1`` or ``"x1"``); the others are supplied at every step.
    sign_mode : {"consistent", "previous"}
        ``"previous"``: the paper's ``s_k ≈ s_{k−1}`` (and ``σ_k ≈ σ_{k−1}`` for ``sign(x_k)``
        terms). ``"consistent"``: the law is solved on each branch ``s ∈ {+1, −1, 0}`` (× the
        same for σ) and a branch whose solution has the assumed signs is kept. Rules:
        several consistent branches → the one nearest the previous input (the smallest
        actuator move, which keeps the input continuous); none → among the branch solutions,
        their projections onto the sign-consistent side (``x_{k−1} ± min_step``, or
        ``x_{k−1}`` for ``s = 0``) and the held input, the one with the least one-step model
        residual ``|y_ref,k+L − ŷ_{k+L}|`` evaluated with its *true* signs, flagged
        ``INCONSISTENT`` (only ``CLIPPED`` when it is a sign-consistent branch solution that
        the limits clipped). The projection matters for held references: a model with
        ``sign(Δx)`` terms (eq. 13) leaves its loading branch when the input stops
        (``sign(0) = 0``), so it can hold a constant output only with an input that keeps
        creeping by ``min_step`` per sample.
    output_source : {"reference", "measured"}
        ``"reference"``: every output value in the law is the reference (the paper's
        anticipatory scheme). ``"measured"``: output values at samples ``≤ k`` are the
        measured ``y`` passed to :meth:`step` (future ones still come from the reference).
    u_min, u_max : float
        Actuator limits; the law's roots are searched inside them.
    rate_limit : float, optional
        Largest ``|u_k − u_{k−1}|`` per sample (input units per sample).
    u0 : float
        The input held before the first sample (its history). It must lie in the limits.
    min_gain : float
        Guard: when every coefficient of ``x_k`` (e.g. ``c·x2_k`` in Example 8) is below it in
        magnitude, the previous input is held and the sample is flagged ``GUARDED``.
    min_step : float
        Relative smallest input increment (× ``max(1, |u_{k−1}|)``) used by the projection
        described under ``sign_mode``.
    dead_band : float or "auto"
        The steady inverse (docs/inverse.md, "A steady inverse at constant references"):
        an input increment ``|u_k − u_{k−1}| ≤ dead_band`` keeps the last direction as
        ``s_k`` instead of ``sign(0) = 0`` (direction memory, as the play operators of a
        real actuator do), so at a constant reference the input settles instead of
        toggling or creeping. ``"auto"``: one step of a 16-bit converter over the actuator
        range, ``(u_max − u_min)/65536``, when both limits are finite, else 0. Default 0:
        the exact ``sign(Δx)`` of the model, which the model itself needs to hold a
        constant output (it creeps); input units.
    output_dead_band : float or "auto"
        Direction memory of the output increments that ``sign(Δy)`` terms read (the
        references, or the measured outputs): the direction turns only when the output has
        moved back from its last extreme by more than this band, as a play operator of that
        width turns, and holds otherwise (also when ``Δy = 0``). In a loop, where a PID output
        that settles wanders by a few converter steps, this keeps a model whose
        ``sign(Δy)`` terms are large from jumping between its branches at a constant
        reference. ``"auto"``: one 16-bit step of the output range of the invertibility
        check (``invertibility_.y_range``), or 0 when there is none. Default 0: the exact
        ``sign(Δy)``; output units.
    on_not_invertible : {"warn", "raise", "ignore"}
        What to do when :func:`~hystnarx.inverse.invertibility` gives a negative verdict
        (over ``[u_min, u_max]`` when both are finite; otherwise only the range-free check
        of the zero dynamics): warn with :class:`~hystnarx.errors.NotInvertibleWarning`,
        raise :class:`~hystnarx.errors.NotInvertibleError`, or nothing.

    Attributes
    ----------
    law_ : InverseLaw
        The derived law (print it with ``law_.equation()``).
    flags_ : ndarray of uint8
        Per-sample :class:`InverseFlag` bits of the last :meth:`compensate` call.
    last_flag_ : InverseFlag
        Status of the last :meth:`step`.
    invertibility_ : InvertibilityReport or None
        The verdict computed at construction (None when not computed: ``"ignore"``, a
        multi-input model, or infinite limits).

    Notes
    -----
    Timing (that of :mod:`hystnarx.plants.base`): ``y_k`` is read, then ``u_k`` is applied.
    At the first step the input increment counts as 0 (the convention of free-run
    simulation and of :class:`~hystnarx.narx.model.NARXPlant`), so ``s_0 = 0`` in both modes.
    References before the first one given are held at it, as are the measured outputs
    before the first measurement and the other inputs before their first value.
    A real root nearest the previous input is chosen when the input enters with a power
    ≥ 2; with no real root in range the admissible input of least residual is applied and
    flagged ``CLIPPED``.
    """

    def __init__(
        self,
        model: PolynomialNARX,
        *,
        input: int | str = 1,
        sign_mode: str = "consistent",
        output_source: str = "reference",
        u_min: float = -math.inf,
        u_max: float = math.inf,
        rate_limit: float | None = None,
        u0: float = 0.0,
        min_gain: float = 1e-9,
        min_step: float = 1e-12,
        dead_band: float | str = 0.0,
        output_dead_band: float | str = 0.0,
        on_not_invertible: str = "warn",
    ) -> None:
        self.law_ = derive_inverse(model, input, sign_mode=sign_mode, output_source=output_source,
                                   on_not_invertible="ignore")
        self.model = self.law_.model
        self.input = self.law_.input
        self.sign_mode = sign_mode
        self.output_source = output_source
        self.u_min = _limit(u_min, "u_min")
        self.u_max = _limit(u_max, "u_max")
        if not self.u_min < self.u_max:
            raise InputError("u_max", f"must exceed u_min ({self.u_min:g}), got {self.u_max:g}")
        self.rate_limit = (
            None if rate_limit is None else check_scalar(rate_limit, "rate_limit", positive=True)
        )
        self.u0 = check_scalar(u0, "u0", low=self.u_min, high=self.u_max)
        self.min_gain = check_scalar(min_gain, "min_gain", nonnegative=True)
        self.min_step = check_scalar(min_step, "min_step", nonnegative=True)
        finite = math.isfinite(self.u_min) and math.isfinite(self.u_max)
        if isinstance(dead_band, str):
            if dead_band != "auto":
                raise InputError("dead_band", f"must be a number or 'auto', got {dead_band!r}")
            self.dead_band = (self.u_max - self.u_min) / 65536.0 if finite else 0.0
        else:
            self.dead_band = check_scalar(dead_band, "dead_band", nonnegative=True)
        from .invertibility import check_invertible

        self.invertibility_ = check_invertible(
            self.model, input=self.input, x_range=(self.u_min, self.u_max),
            action=on_not_invertible, stacklevel=3)
        self.output_dead_band = self._output_band(output_dead_band)
        settings = {
            "u_min": self.u_min,
            "u_max": self.u_max,
            "min_gain": self.min_gain,
            "rate_limit": math.inf if self.rate_limit is None else self.rate_limit,
            "min_step": self.min_step,
            "dead_band": self.dead_band,
            "output_dead_band": self.output_dead_band,
        }
        self._params, self._rows, self._width = lower(self.law_, settings)
        self._n_other = self.model.n_inputs - 1
        self.flags_ = np.zeros(0, dtype=np.uint8)
        self.last_flag_ = InverseFlag.OK
        self.reset()

    def _output_band(self, band: float | str) -> float:
        if not isinstance(band, str):
            return check_scalar(band, "output_dead_band", nonnegative=True)
        if band != "auto":
            raise InputError("output_dead_band", f"must be a number or 'auto', got {band!r}")
        report = self.invertibility_
        if report is None or not all(map(math.isfinite, report.y_range)):
            return 0.0
        return abs(report.y_range[1] - report.y_range[0]) / 65536.0

    # ----------------------------------------------------------------- state
    @property
    def lead(self) -> int:
        """``L``: :meth:`step` at sample ``k`` takes the reference at ``k + L``."""
        return self.law_.lead

    def _fresh_state(self, reference_initial: ArrayLike, u0: float) -> np.ndarray:
        L = self.lead
        r = np.asarray(reference_initial, dtype=np.float64)
        if r.ndim == 0:
            r = np.full(L, float(r))
        r = as_signal(r, "reference_initial", min_length=L)
        if r.shape[0] != L:
            raise InputError(
                "reference_initial",
                f"needs the {L} reference value(s) y_ref,0 … y_ref,{L - 1}, got {r.shape[0]}",
            )
        return initial_state(self.law_, self._rows, self._width, r, u0)

    def reset(self, reference_initial: float | ArrayLike = 0.0, *, u0: float | None = None) -> None:
        """Return to the initial state before sample 0.

        Parameters
        ----------
        reference_initial : float or array_like
            The references known before the first step, ``y_ref,0 … y_ref,L−1`` (a scalar
            for all of them); earlier ones are held at ``y_ref,0``. Ignored when ``L = 0``
            (then the first reference given to :meth:`step` is held backwards). For exact
            tracking it should equal the plant's initial output.
        u0 : float, optional
            Input held before sample 0 (default: the constructor's ``u0``).
        """
        if u0 is not None:
            u0 = check_scalar(u0, "u0", low=self.u_min, high=self.u_max)
        self._state = self._fresh_state(reference_initial, self.u0 if u0 is None else u0)
        self.last_flag_ = InverseFlag.OK

    # ----------------------------------------------------------------- stepping
    def _others(self, other_inputs: ArrayLike | None, name: str = "other_inputs") -> np.ndarray:
        if self._n_other == 0:
            if other_inputs is not None and np.size(other_inputs) != 0:
                raise InputError(name, "the model has a single input; pass None")
            return _NO_OTHERS
        if other_inputs is None:
            raise InputError(
                name, f"the model has {self._n_other} other input(s); pass their values at k"
            )
        v = as_signal(other_inputs, name)
        if v.shape[0] != self._n_other:
            raise InputError(name, f"needs {self._n_other} value(s), got {v.shape[0]}")
        return v

    def step(
        self, r_next: float, *, y: float | None = None, other_inputs: ArrayLike | None = None
    ) -> float:
        """Compute the input ``u_k`` for sample ``k``.

        Parameters
        ----------
        r_next : float
            The reference ``L`` samples ahead, ``y_ref,k+L`` (output units).
        y : float, optional
            The measured output ``y_k``; required when ``output_source="measured"``.
        other_inputs : array_like, optional
            The other inputs at sample ``k`` (in input-number order, the solved one left out).

        Returns
        -------
        float
            ``u_k``. Its status is in :attr:`last_flag_`.
        """
        r = _finite(r_next, "r_next")
        if self.output_source == "measured":
            if y is None:
                raise InputError("y", "output_source='measured' needs the measured output y_k")
            ym = _finite(y, "y")
        else:
            ym = 0.0 if y is None else _finite(y, "y")
        if self._n_other == 0 and other_inputs is None:
            u = self._step_function()(self._params, self._state, r, ym)
        else:
            law = law_step_operators if self._params[H_NOPS] else law_step
            u = law(self._params, self._state, r, ym, self._others(other_inputs))
        self.last_flag_ = InverseFlag(int(self._state[self._rows * self._width + 1]))
        return float(u)

    def compensate(
        self,
        reference: ArrayLike,
        *,
        y: ArrayLike | None = None,
        other_inputs: ArrayLike | None = None,
    ) -> np.ndarray:
        """Inputs ``u`` for a whole reference, from the reset state (batch).

        Alignment: ``u[k]`` is applied at sample ``k`` and aims at ``y[k + L] = reference[k + L]``
        (``L = lead``); hence ``plant.simulate(u)`` tracks ``reference`` from sample ``L`` on
        (and from sample 0 when the plant starts at ``reference[0]``). The last ``L`` inputs
        aim at the reference held at its last value. The compensator is reset with
        ``reference_initial = reference[:L]`` and the result equals calling :meth:`step`
        with ``reference[k + L]`` for ``k = 0 … N−1``, bit for bit.

        Parameters
        ----------
        reference : array_like, shape (N,)
            ``y_ref,0 … y_ref,N−1`` (N ≥ L + 1, at least 2).
        y : array_like, shape (N,), optional
            Measured outputs ``y_0 … y_{N−1}`` (``output_source="measured"``, e.g. a replay).
        other_inputs : array_like, shape (N, m − 1), optional
            The other inputs at every sample.

        Returns
        -------
        ndarray, shape (N,)
            The inputs; per-sample status bits in :attr:`flags_`.
        """
        L = self.lead
        r = as_signal(reference, "reference", min_length=max(2, L + 1))
        n = r.shape[0]
        r_ahead = np.concatenate([r[L:], np.full(L, r[-1])])
        if self.output_source == "measured":
            if y is None:
                raise InputError("y", "output_source='measured' needs the measured output")
            ya = as_signal(y, "y")
            if ya.shape[0] != n:
                raise InputError("y", f"has {ya.shape[0]} samples but reference has {n}")
        else:
            ya = np.zeros(n)
        if self._n_other:
            if other_inputs is None:
                raise InputError("other_inputs", f"the model needs {self._n_other} other input(s)")
            oth = as_inputs(other_inputs, "other_inputs", n_samples=n)
            if oth.shape[1] != self._n_other:
                raise InputError(
                    "other_inputs", f"has {oth.shape[1]} column(s); needs {self._n_other}"
                )
        else:
            oth = np.zeros((n, 0))
        self.reset(r[:L])
        u = np.empty(n)
        flags = np.empty(n, dtype=np.uint8)
        compensate_kernel(self._params, self._state, r_ahead, ya, oth, u, flags)
        self.flags_ = flags
        self.last_flag_ = InverseFlag(int(flags[-1]))
        return u

    def compiled(self) -> CompiledInverse:
        """The compiled step with its parameters and a copy of the current state.

        Only for single-input models (the step signature has no other inputs).
        """
        if self._n_other:
            raise InputError(
                "model",
                f"compiled() needs a single-input model; this one has "
                f"{self.model.n_inputs} inputs (use step(..., other_inputs=...))",
            )
        return CompiledInverse(
            self._step_function(),
            self._params.copy(),
            self._state.copy(),
            flag_index=self._rows * self._width + 1,
        )

    def _step_function(self):
        """The compiled step: :func:`inverse_step`, or its variant for output operators."""
        return inverse_step_operators if self._params[H_NOPS] else inverse_step

    def __repr__(self) -> str:
        return (
            f"InverseCompensator(input=x{self.input}, lead={self.lead}, "
            f"sign_mode={self.sign_mode!r}, output_source={self.output_source!r})"
        )


def _limit(v: Any, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise InputError(name, f"must be a number, got {type(v).__name__}")
    v = float(v)
    if math.isnan(v):
        raise InputError(name, "must not be NaN")
    return v


def _finite(v: Any, name: str) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise InputError(name, f"must be a number, got {type(v).__name__}") from None
    if not math.isfinite(f):
        raise InputError(name, f"must be finite, got {f}")
    return f
