"""Continuous-time transfer functions and their identification from sampled data.

After inverse compensation the cascade "inverse + plant" is close to linear, and the paper
approximates it by a second-order transfer function (§III-C end, §IV-D, eq. 17)::

    H(s) = (0.01592 s + 0.05524) / (s² + 0.142 s + 0.05544)

whose time unit the paper does not state (docs/circuit.md: read in samples, Ts = 1, it matches
Table 2 in order of magnitude). :class:`TransferFunction` therefore carries its time unit,
``"s"`` (seconds) or ``"samples"`` (one unit = one sample period), and converts between them
with :meth:`TransferFunction.to_seconds` (``s_samples = s_seconds / fs``).

Sampled simulation follows the DAQ timing convention of :mod:`hystnarx.plants.base`: the
input ``u_k`` is held (zero-order hold, ZOH) over ``[t_k, t_{k+1})`` and ``y_k`` is the
output at ``t_k``; for a strictly proper system at rest ``y_0 = 0`` and ``y_{k+1}`` depends on
``u_0 … u_k``. The ZOH discretisation is exact, including a fractional input delay
(modified z-transform), and the recursion runs in :func:`scipy.signal.lfilter` (compiled).

:func:`identify_tf` fits H(s) by an equation-error (ARX) start refined by an output-error fit
(:func:`scipy.optimize.least_squares` on the simulated ZOH output) over stable denominators
only, with the numerator solved by least squares at every step (variable projection), always
in sample time internally (coefficients of order one) and converted to seconds at the end if
asked. It returns a stable model or says why not (:class:`UnstableFitWarning`), the relative
standard error of each coefficient and the poorly determined ones.
The quality figure is the paper's normalized RMSE (eq. 8) of the simulated output.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import scipy
from numba import njit
from numpy.typing import ArrayLike

from .._fileio import read_json, versioned_payload, write_versioned_json
from .._validation import as_signal, check_choice, check_same_length, check_scalar
from ..errors import ConvergenceError, HystnarxError, InputError, ModelFileError
from ..limits import check_limit
from ..narx.metrics import nrmse  # eq. 8, one definition for models and TFs


class ControlWarning(UserWarning):
    """A control-layer result that is returned but needs the user's attention."""


class UnstableFitWarning(ControlWarning):
    """:func:`identify_tf`: the best stable fit lies on the stability boundary.

    The data are better explained by an unstable or integrating model than by any stable
    one (or the order is too low); the returned model is the best *stable* fit.
    """


class UnstablePlantWarning(ControlWarning):
    """A tuning rule was applied to a plant with right-half-plane poles."""


TimeUnit = Literal["s", "samples"]
_TIME_UNITS = ("s", "samples")
_INITIAL = ("zero", "steady", "fit")


def _as_coeffs(x: ArrayLike, name: str) -> np.ndarray:
    try:
        arr = np.atleast_1d(np.asarray(x, dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise InputError(name, f"must be a sequence of real numbers ({exc})") from None
    if arr.ndim != 1 or arr.size == 0:
        raise InputError(name, f"must be a non-empty 1-D sequence, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(name, "contains NaN or infinite coefficients")
    return arr


def _pade(delay: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Padé approximant of ``exp(−delay·s)`` (num, den, highest power first)."""
    n = order
    k = np.arange(n + 1)
    c = np.array(
        [
            math.factorial(2 * n - i) * math.factorial(n)
            / (math.factorial(2 * n) * math.factorial(i) * math.factorial(n - i))
            for i in k
        ]
    )
    den = c * delay**k
    num = den * (-1.0) ** k
    return num[::-1].copy(), den[::-1].copy()


#: File format of :meth:`TransferFunction.save` (versioned JSON).
TF_FORMAT = "hystnarx.TransferFunction"
TF_SCHEMA_VERSION = 1


class TransferFunction:
    """Continuous-time rational transfer function ``H(s) = N(s)/D(s) · exp(−L s)``.

    Parameters
    ----------
    num, den : array_like
        Polynomial coefficients, highest power of ``s`` first. Leading zeros are dropped; the
        representation is normalised so that ``den`` is monic. Must be proper
        (``deg num ≤ deg den``).
    delay : float, optional
        Input (dead-time) delay ``L ≥ 0`` in the time unit of the transfer function.
    time_unit : {"s", "samples"}
        Unit of time of ``s`` (rad/s or rad/sample) and of ``delay``.
    fs : float, optional
        Sample rate in Hz the model refers to (needed to convert ``"samples"`` to seconds).

    Examples
    --------
    The paper's eq. 17, read in sample time:

    >>> H = TransferFunction([0.01592, 0.05524], [1, 0.142, 0.05544], time_unit="samples")
    >>> round(H.dc_gain, 3)
    0.996
    """

    def __init__(
        self,
        num: ArrayLike,
        den: ArrayLike,
        *,
        delay: float = 0.0,
        time_unit: TimeUnit = "s",
        fs: float | None = None,
    ) -> None:
        num = np.trim_zeros(_as_coeffs(num, "num"), "f")
        den = np.trim_zeros(_as_coeffs(den, "den"), "f")
        if den.size == 0:
            raise InputError("den", "is identically zero")
        if num.size == 0:
            num = np.zeros(1)
        if num.size > den.size:
            raise InputError(
                "num",
                f"degree {num.size - 1} exceeds the denominator degree {den.size - 1}; "
                "the transfer function must be proper",
            )
        lead = den[0]
        self.num: np.ndarray = num / lead
        self.den: np.ndarray = den / lead
        self.delay: float = check_scalar(delay, "delay", nonnegative=True)
        self.time_unit: str = check_choice(time_unit, "time_unit", _TIME_UNITS)
        self.fs: float | None = None if fs is None else check_scalar(fs, "fs", positive=True)

    # ------------------------------------------------------------------ properties
    @property
    def order(self) -> int:
        """Degree of the denominator."""
        return self.den.size - 1

    @property
    def poles(self) -> np.ndarray:
        """Roots of the denominator (rad per time unit)."""
        return np.roots(self.den) if self.order > 0 else np.zeros(0, complex)

    @property
    def zeros(self) -> np.ndarray:
        """Roots of the numerator (rad per time unit)."""
        if self.num.size <= 1:
            return np.zeros(0, complex)
        return np.roots(self.num)

    @property
    def dc_gain(self) -> float:
        """``H(0)``; ``inf`` (signed) if there is a pole at the origin."""
        d0 = self.den[-1]
        n0 = self.num[-1]
        if d0 == 0.0:
            return math.copysign(math.inf, n0) if n0 != 0 else math.nan
        return float(n0 / d0)

    @property
    def is_stable(self) -> bool:
        """True when every pole has a strictly negative real part."""
        return bool(np.all(self.poles.real < 0))

    @property
    def is_proper(self) -> bool:
        """Always true (enforced at construction); kept for API symmetry."""
        return self.num.size <= self.den.size

    @property
    def is_strictly_proper(self) -> bool:
        """True when ``deg num < deg den``."""
        return self.num.size < self.den.size or (self.num.size == 1 and self.num[0] == 0.0)

    # ------------------------------------------------------------------ evaluation
    def __call__(self, s: ArrayLike) -> np.ndarray:
        """Evaluate ``H(s)`` at complex ``s``."""
        s = np.asarray(s, dtype=complex)
        return np.polyval(self.num, s) / np.polyval(self.den, s) * np.exp(-self.delay * s)

    def freqresp(self, w: ArrayLike) -> np.ndarray:
        """Complex frequency response ``H(jω)`` at ``w`` (rad per time unit)."""
        w = np.asarray(w, dtype=np.float64)
        if not np.all(np.isfinite(w)):
            raise InputError("w", "contains NaN or infinite frequencies")
        return self(1j * w)

    def _ss(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if self.order == 0:
            return (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                    np.array([[self.num[-1]]]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
            A, B, C, D = scipy.signal.tf2ss(self.num, self.den)
        return A, B, C, D

    def step_response(self, t: ArrayLike) -> np.ndarray:
        """Exact unit-step response ``y(t)`` (step applied at ``t = 0``, zero state).

        On a uniform grid starting at 0 this is the exact ZOH recursion (a held constant is
        exactly a step, the delay included); on any other grid, the matrix exponential of
        the augmented system at every ``t`` (vectorised). ``t`` is in the time unit of the
        function.
        """
        t = as_signal(t, "t")
        if np.any(t < 0):
            raise InputError("t", "must be ≥ 0")
        if t.size > 2 and t[0] == 0.0:
            h = (t[-1] - t[0]) / (t.size - 1)
            if h > 0 and np.allclose(np.diff(t), h, rtol=1e-9, atol=0.0):
                b, a = _zoh(self.num, self.den, self.delay, h)
                y = scipy.signal.lfilter(b, a, np.ones(t.size))
                if not np.all(np.isfinite(y)):
                    raise HystnarxError("step response overflowed (unstable system)")
                return y
        tau = np.maximum(t - self.delay, 0.0)
        A, B, C, D = self._ss()
        n = A.shape[0]
        y = np.full(t.shape, float(D[0, 0]))
        if n:
            M = np.zeros((n + 1, n + 1))
            M[:n, :n] = A
            M[:n, n] = B[:, 0]
            E = scipy.linalg.expm(tau[:, None, None] * M[None, :, :])
            y = y + E[:, :n, n] @ C[0]
        if self.delay > 0:
            y[t < self.delay] = 0.0
        if not np.all(np.isfinite(y)):
            raise HystnarxError("step response overflowed (unstable system on a long grid)")
        return y

    def _sample_period(self, fs: float | None) -> float:
        """Sample period expressed in the time unit of the transfer function."""
        if self.time_unit == "s":
            fs = self.fs if fs is None else fs
            if fs is None:
                raise InputError("fs", "is required for a transfer function in seconds")
            return 1.0 / check_scalar(fs, "fs", positive=True)
        if fs is None or self.fs is None:
            return 1.0
        return self.fs / check_scalar(fs, "fs", positive=True)

    def discretize(self, fs: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Exact ZOH discretisation ``(b, a)`` in ``z⁻¹`` for :func:`scipy.signal.lfilter`.

        A fractional delay is handled exactly (the held input switches inside the sample
        period). ``fs`` is the sample rate in Hz (optional for ``time_unit="samples"``).
        """
        return _zoh(self.num, self.den, self.delay, self._sample_period(fs))

    def simulate(
        self,
        u: ArrayLike,
        fs: float | None = None,
        *,
        initial: Literal["zero", "steady"] = "zero",
    ) -> np.ndarray:
        """Response to the sampled, zero-order-held input ``u``.

        Parameters
        ----------
        u : array_like
            Input samples, held over each sample period.
        fs : float, optional
            Sample rate in Hz. Required for ``time_unit="s"`` unless ``self.fs`` is set; for
            ``"samples"`` the period is one time unit (or ``self.fs / fs`` if both are set).
        initial : {"zero", "steady"}
            ``"zero"``: at rest; ``"steady"``: in equilibrium with a constant input ``u[0]``.

        Returns
        -------
        ndarray
            ``y`` with ``y[k]`` the output at ``t_k`` (module docstring timing).
        """
        u = as_signal(u, "u")
        check_choice(initial, "initial", ("zero", "steady"))
        b, a = self.discretize(fs)
        zi = None
        if initial == "steady":
            if not self.is_stable:
                raise InputError("initial", "'steady' needs a stable transfer function")
            zi = scipy.signal.lfilter_zi(b, a) * u[0]
        with np.errstate(over="ignore", invalid="ignore"):
            if zi is None:
                y = scipy.signal.lfilter(b, a, u)
            else:
                y = scipy.signal.lfilter(b, a, u, zi=zi)[0]
        if not np.all(np.isfinite(y)):
            raise HystnarxError("simulation overflowed (unstable transfer function)")
        return y

    # ------------------------------------------------------------------ conversions
    def to_seconds(self, fs: float | None = None) -> TransferFunction:
        """Return the same system with time in seconds (``s_samples = s_seconds / fs``).

        A transfer function already in seconds is returned unchanged (a copy).
        """
        if self.time_unit == "s":
            return TransferFunction(self.num, self.den, delay=self.delay, time_unit="s",
                                    fs=self.fs)
        fs = self.fs if fs is None else fs
        if fs is None:
            raise InputError("fs", "is required to convert from samples to seconds")
        fs = check_scalar(fs, "fs", positive=True)
        # H(s_samp) with s_samp = s/fs: coefficient of s^i gets a factor fs^-i.
        num = self.num * fs ** -np.arange(self.num.size - 1, -1, -1, dtype=float)
        den = self.den * fs ** -np.arange(self.den.size - 1, -1, -1, dtype=float)
        return TransferFunction(num, den, delay=self.delay / fs, time_unit="s", fs=fs)

    def to_samples(self, fs: float | None = None) -> TransferFunction:
        """Inverse of :meth:`to_seconds`."""
        if self.time_unit == "samples":
            return TransferFunction(self.num, self.den, delay=self.delay,
                                    time_unit="samples", fs=self.fs)
        fs = self.fs if fs is None else fs
        if fs is None:
            raise InputError("fs", "is required to convert from seconds to samples")
        fs = check_scalar(fs, "fs", positive=True)
        num = self.num * fs ** np.arange(self.num.size - 1, -1, -1, dtype=float)
        den = self.den * fs ** np.arange(self.den.size - 1, -1, -1, dtype=float)
        return TransferFunction(num, den, delay=self.delay * fs, time_unit="samples", fs=fs)

    def pade(self, order: int = 5) -> TransferFunction:
        """Rational approximation with the delay replaced by a Padé approximant."""
        if self.delay == 0:
            return self
        order = int(check_scalar(order, "order", integer=True, positive=True))
        pn, pd = _pade(self.delay, order)
        return TransferFunction(np.polymul(self.num, pn), np.polymul(self.den, pd),
                                time_unit=self.time_unit, fs=self.fs)

    def to_scipy(self) -> scipy.signal.TransferFunction:
        """:class:`scipy.signal.TransferFunction` (continuous). A delay is not representable."""
        if self.delay:
            raise InputError("delay", "scipy.signal.lti cannot hold a delay; use .pade() first")
        return scipy.signal.TransferFunction(self.num, self.den)

    def to_control(self) -> Any:
        """python-control ``TransferFunction`` (requires the optional ``control`` package)."""
        try:
            import control  # type: ignore[import-not-found]
        except ImportError:
            raise HystnarxError(
                "to_control() needs the optional package 'control' "
                "(pip install 'hystnarx[interop]')"
            ) from None
        if self.delay:
            raise InputError("delay", "python-control has no delay element; use .pade() first")
        return control.tf(self.num.tolist(), self.den.tolist())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (inverse of :meth:`from_dict`)."""
        return {
            "type": "TransferFunction",
            "num": self.num.tolist(),
            "den": self.den.tolist(),
            "delay": self.delay,
            "time_unit": self.time_unit,
            "fs": self.fs,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TransferFunction:
        """Rebuild from :meth:`to_dict` output."""
        if not isinstance(d, dict):
            raise InputError("d", f"must be a dict, got {type(d).__name__}")
        missing = [k for k in ("num", "den") if k not in d]
        if missing:
            raise InputError("d", f"lacks key(s) {', '.join(missing)}")
        return cls(d["num"], d["den"], delay=d.get("delay", 0.0),
                   time_unit=d.get("time_unit", "s"), fs=d.get("fs"))

    # ------------------------------------------------------------------ algebra
    def __mul__(self, other: TransferFunction | float) -> TransferFunction:
        if isinstance(other, TransferFunction):
            if other.time_unit != self.time_unit:
                raise InputError("other", "time units differ; convert with to_seconds() first")
            return TransferFunction(np.polymul(self.num, other.num),
                                    np.polymul(self.den, other.den),
                                    delay=self.delay + other.delay,
                                    time_unit=self.time_unit, fs=self.fs or other.fs)
        k = check_scalar(other, "other")
        return TransferFunction(self.num * k, self.den, delay=self.delay,
                                time_unit=self.time_unit, fs=self.fs)

    __rmul__ = __mul__

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TransferFunction):
            return NotImplemented
        return (
            self.num.shape == other.num.shape and self.den.shape == other.den.shape
            and bool(np.allclose(self.num, other.num, rtol=1e-12, atol=0))
            and bool(np.allclose(self.den, other.den, rtol=1e-12, atol=0))
            and self.delay == other.delay and self.time_unit == other.time_unit
        )

    __hash__ = None  # type: ignore[assignment]

    # ------------------------------------------------------------------ printing
    def __repr__(self) -> str:
        return (f"TransferFunction(num={self.num.tolist()}, den={self.den.tolist()}, "
                f"delay={self.delay:g}, time_unit={self.time_unit!r}, fs={self.fs})")

    def __str__(self) -> str:
        top = _poly_str(self.num)
        bot = _poly_str(self.den)
        width = max(len(top), len(bot))
        lines = [top.center(width), "-" * width, bot.center(width)]
        if self.delay:
            lines[1] += f"  · exp(-{self.delay:.4g} s)"
        unit = "rad/s" if self.time_unit == "s" else "rad/sample"
        lines.append(f"(s in {unit}" + (f", fs = {self.fs:g} Hz)" if self.fs else ")"))
        return "\n".join(lines)

    def save(self, path: str | os.PathLike, *, extra: Mapping[str, Any] | None = None) -> None:
        """Write the function as versioned JSON (atomically).

        Parameters
        ----------
        path : path-like
            The file.
        extra : mapping, optional
            Further JSON fields stored beside the function (its fit, its data source, …);
            they must not use the keys of the format itself.
        """
        write_versioned_json(
            path,
            file_format=TF_FORMAT,
            schema_version=TF_SCHEMA_VERSION,
            key="transfer_function",
            payload=self.to_dict(),
            extra=extra,
        )

    @classmethod
    def load(cls, path: str | os.PathLike) -> TransferFunction:
        """Read a file written by :meth:`save` (or a bare :meth:`to_dict`), validating it.

        Raises
        ------
        ModelFileError
            Missing or malformed file, another format or an unsupported schema version.
        """
        p = os.fspath(path)
        data = versioned_payload(
            read_json(p),
            p,
            file_format=TF_FORMAT,
            schema_version=TF_SCHEMA_VERSION,
            key="transfer_function",
            what="transfer-function",
            bare_ok=True,
        )
        if not (
            isinstance(data, dict)
            and data.get("type", "TransferFunction") == "TransferFunction"
            and "num" in data
            and "den" in data
        ):
            raise ModelFileError(f"{p}: not a transfer-function file")
        try:
            return cls.from_dict(data)
        except (InputError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{p}: {str(exc).splitlines()[0]}") from None


def _poly_str(c: np.ndarray) -> str:
    n = c.size - 1
    parts: list[str] = []
    for i, v in enumerate(c):
        p = n - i
        if v == 0 and c.size > 1:
            continue
        mag = abs(v)
        coef = "" if (math.isclose(mag, 1.0) and p > 0) else f"{mag:.4g}"
        term = coef + ("" if p == 0 else (" s" if p == 1 else f" s^{p}"))
        term = term.strip()
        sign = "-" if v < 0 else "+"
        parts.append((sign, term))
    if not parts:
        return "0"
    out = ("-" if parts[0][0] == "-" else "") + parts[0][1]
    for sign, term in parts[1:]:
        out += f" {sign} {term}"
    return out


# ---------------------------------------------------------------------- ZOH discretisation
def _ss2tf(A, B, C, D):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
        return scipy.signal.ss2tf(A, B, C, D)


@njit(cache=True)
def _expm_small(M):  # pragma: no cover - compiled
    """Matrix exponential of a small matrix: scaling and squaring with a Taylor series.

    ``M/2^s`` has a 1-norm ≤ 1/2 and the series is summed to 20 terms (truncation error
    below 1e-25 relative), then squared ``s`` times. Used for the ZOH discretisation of
    transfer functions (orders up to a few), where it is ~1000× faster than
    :func:`scipy.linalg.expm`'s general algorithm and agrees with it to rounding.
    """
    n = M.shape[0]
    norm = 0.0
    for j in range(n):
        col = 0.0
        for i in range(n):
            col += abs(M[i, j])
        norm = max(norm, col)
    s = 0
    while norm > 0.5 and s < 1100:
        norm *= 0.5
        s += 1
    A = M * 0.5**s
    E = np.eye(n)
    term = np.eye(n)
    for k in range(1, 21):
        term = term @ A / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


def _zoh(num: np.ndarray, den: np.ndarray, delay: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of ``num/den · exp(−delay s)`` with period ``T``.

    Returns ``(b, a)`` in powers of ``z⁻¹`` with ``a[0] = 1``. The delay is split into
    ``D·T + ε``; with ``ε > 0`` the held input switches ``ε`` into each period, which gives
    ``x_{k+1} = Φ x_k + Γ0 u_{k−D} + Γ1 u_{k−D−1}`` (modified z-transform).
    """
    D_int = math.floor(delay / T + 1e-12)
    eps = delay - D_int * T
    if eps < 1e-12 * T:
        eps = 0.0
    den = np.asarray(den, float)
    num = np.asarray(num, float)
    n = den.size - 1
    if n == 0:
        b = np.array([num[-1] / den[0]])
        a = np.array([1.0])
        if eps > 0:
            b = np.array([0.0, b[0]])
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
            A, B, C, Dm = scipy.signal.tf2ss(num, den)

        def _phi_gamma(h: float) -> tuple[np.ndarray, np.ndarray]:
            M = np.zeros((n + 1, n + 1))
            M[:n, :n] = A
            M[:n, n:] = B
            E = _expm_small(np.ascontiguousarray(M * h))
            return E[:n, :n], E[:n, n:]

        Phi, _ = _phi_gamma(T)
        if eps == 0.0:
            _, G0 = _phi_gamma(T)
            b2, a = _ss2tf(Phi, G0, C, Dm)
        else:
            Phi_r, G0 = _phi_gamma(T - eps)
            _, Ge = _phi_gamma(eps)
            G1 = Phi_r @ Ge
            Aa = np.zeros((n + 1, n + 1))
            Aa[:n, :n] = Phi
            Aa[:n, n:] = G1
            Ba = np.zeros((n + 1, 1))
            Ba[:n] = G0
            Ba[n, 0] = 1.0
            Ca = np.zeros((1, n + 1))
            Ca[0, :n] = C[0]
            Ca[0, n] = Dm[0, 0]
            b2, a = _ss2tf(Aa, Ba, Ca, np.zeros((1, 1)))
        b = np.asarray(b2)[0]
        a = np.asarray(a, float)
        b = b / a[0]
        a = a / a[0]
    if D_int:
        b = np.concatenate([np.zeros(D_int), b])
    # lfilter wants equal-length-compatible vectors; trailing zeros are harmless.
    return b, a


# ---------------------------------------------------------------------- identification
@dataclass
class TFIdentificationResult:
    """Outcome of :func:`identify_tf`.

    Attributes
    ----------
    tf : TransferFunction
        The identified model, in the requested time unit.
    nrmse_ : float
        Normalized RMSE (paper eq. 8) of the simulated (free-run) output on the data.
    y_sim_ : ndarray
        The simulated output, same length as ``y``.
    arx_tf_ : TransferFunction or None
        The equation-error (ARX) starting model.
    arx_nrmse_ : float
        Its normalized RMSE, for comparison.
    initial : str
        How the initial state was treated (``"zero"``, ``"steady"`` or ``"fit"``).
    initial_state_ : ndarray
        ``"zero"``/``"steady"``: the ``lfilter`` state ``zi`` of the discretised model at
        ``k = 0``; ``"fit"``: the ``n + ⌈delay⌉`` fitted coefficients of the free response
        (see ``_sim_samples``), in sample time.
    method : str
        ``"oe"`` (output error) or ``"arx"`` (equation error only).
    success : bool
        Whether the output-error optimiser reported convergence.
    nfev : int
        Number of output-error residual evaluations.
    rel_std_ : dict of str to float
        Relative standard error of each coefficient of the model in sample time (``a_i``:
        denominator coefficient of ``s^i``, ``b_j``: numerator, ``delay`` when estimated),
        from the output-error Jacobian and the residual variance.
    poorly_determined_ : tuple of str
        Names whose relative standard error exceeds 0.25 (the data do not pin them down;
        a lower order may fit as well).
    notes_ : tuple of str
        What the user should know about the fit (stability boundary, reflected ARX poles,
        poorly determined parameters); the stability one is also an
        :class:`UnstableFitWarning`.
    """

    tf: TransferFunction
    nrmse_: float
    y_sim_: np.ndarray = field(repr=False)
    arx_tf_: TransferFunction | None
    arx_nrmse_: float
    initial: str
    initial_state_: np.ndarray = field(repr=False)
    method: str
    success: bool
    nfev: int
    rel_std_: dict[str, float] = field(default_factory=dict)
    poorly_determined_: tuple[str, ...] = ()
    notes_: tuple[str, ...] = ()


def _sim_samples(num, den, delay, u, initial, zi_free=None):
    """Simulate in sample time (T = 1); returns ``(y, state)``.

    ``"zero"``/``"steady"``: ``state`` is the ``lfilter`` ``zi`` used. ``"fit"``: the
    forced response with the delay line holding ``u[0]`` before the record, plus a free
    response ``lfilter([1], a, e)`` whose first samples ``e`` are the fitted coefficients
    ``zi_free`` (``n + ⌈delay⌉`` of them from :func:`identify_tf`: the ``n = deg den``
    states and the unknown inputs still in the delay line); ``state`` is then ``zi_free``.
    """
    b, a = _zoh(num, den, delay, 1.0)
    m = max(len(a), len(b)) - 1
    if m == 0:
        return scipy.signal.lfilter(b, a, u), np.zeros(0)
    if initial == "zero":
        zi = np.zeros(m)
    elif initial == "steady":
        zi = scipy.signal.lfilter_zi(b, a) * u[0]
    else:
        pre = len(b)
        u_ext = np.concatenate([np.full(pre, u[0]), u])
        y = scipy.signal.lfilter(b, a, u_ext)[pre:]
        n = len(den) - 1
        coef = np.zeros(n) if zi_free is None else np.asarray(zi_free, float)
        if coef.size:
            e = np.zeros(u.size)
            e[: min(coef.size, u.size)] = coef[: u.size]
            y = y + scipy.signal.lfilter([1.0], a, e)
        return y, coef
    return scipy.signal.lfilter(b, a, u, zi=zi)[0], zi


def _arx_start(u, y, n, nk):
    """Equation-error fit, poles mapped to continuous time, numerator by linear LS."""
    N = y.size
    start = n + nk
    cols = [-y[start - i : N - i] for i in range(1, n + 1)]
    cols += [u[start - nk - j : N - nk - j] for j in range(0, n)]
    Phi = np.column_stack(cols)
    theta, *_ = np.linalg.lstsq(Phi, y[start:], rcond=None)
    res = float(np.mean((Phi @ theta - y[start:]) ** 2))
    a = np.concatenate([[1.0], theta[:n]])
    zp = np.roots(a)
    sp = []
    _arx_start.reflected = False
    for z in zp:
        if abs(z) >= 0.999 or abs(z) < 1e-6 or (abs(z.imag) < 1e-12 and z.real <= 0):
            _arx_start.reflected = _arx_start.reflected or abs(z) >= 1.0
            z = 0.9 if abs(z.imag) < 1e-12 else 0.9 * z / abs(z)
        sp.append(np.log(complex(z)))
    return np.real(np.poly(sp)), res


_arx_start.reflected = False


def _num_by_ls(u, y, den, m, delay, initial):
    """Given the denominator, the numerator enters linearly: solve it by least squares."""
    basis = []
    for j in range(m + 1):
        c = np.zeros(m + 1)
        c[j] = 1.0
        yj, _ = _sim_samples(c, den, delay, u, "steady" if initial == "steady" else "zero")
        basis.append(yj)
    Bm = np.column_stack(basis)
    num, *_ = np.linalg.lstsq(Bm, y, rcond=None)
    return num


def identify_tf(
    u: ArrayLike,
    y: ArrayLike,
    *,
    fs: float,
    order: tuple[int, int] | Literal["fopdt"] = (2, 1),
    time_unit: TimeUnit = "s",
    method: Literal["oe", "arx"] = "oe",
    delay: float | None = 0.0,
    initial: Literal["zero", "steady", "fit"] = "fit",
    max_delay: float | None = None,
    max_nfev: int = 400,
) -> TFIdentificationResult:
    """Identify a continuous-time transfer function from sampled input/output data.

    Parameters
    ----------
    u, y : array_like
        Input (held by a ZOH) and measured output, same length (module timing convention).
    fs : float
        Sample rate in Hz.
    order : (n, m) or "fopdt"
        ``(n, m)``: denominator degree ``n ≥ 1``, numerator degree ``0 ≤ m ≤ n``; the paper's
        eq. 17 is ``(2, 1)``: ``H(s) = (b1 s + b0)/(s² + a1 s + a0)``. ``"fopdt"``: first order
        plus dead time ``K exp(−L s)/(τ s + 1)`` with ``L`` estimated.
    time_unit : {"s", "samples"}
        Time unit of the returned model (identification always runs in samples).
    method : {"oe", "arx"}
        ``"arx"``: equation-error start only (discrete ARX by least squares, poles mapped to
        continuous time by ``s = ln z · fs``, numerator by linear least squares on the
        simulated ZOH responses). ``"oe"`` (default): refine it by output error, i.e.
        :func:`scipy.optimize.least_squares` on ``y − ŷ`` with ``ŷ`` the simulated ZOH output.
    delay : float or None
        Input delay in the unit ``time_unit``, held fixed (default 0). ``None``: estimate
        it (any order): the integer delay minimising the output-error cost over
        ``0 … max_delay``, then a fractional refinement within ±1 sample. For ``"fopdt"``,
        0 also means "estimate it".
    initial : {"zero", "steady", "fit"}
        Initial state: at rest, in equilibrium with ``u[0]``, or (default) fitted as extra
        output-error parameters, which covers both and records cut out of a longer
        experiment. The ARX start uses ``"zero"`` when ``"fit"`` is asked.
    max_delay : float, optional
        Upper bound for an estimated delay (unit ``time_unit``); default a tenth of the
        record, at most 200 samples.
    max_nfev : int
        Cap on output-error residual evaluations.

    Returns
    -------
    TFIdentificationResult
        ``.tf``, ``.nrmse_`` (eq. 8, simulated output) and diagnostics.

    Notes
    -----
    The output-error stage searches only stable models: the denominator is a product of
    factors ``s² + c₁ s + c₀`` (and ``s + c``) with ``c = exp(θ)``, which covers every
    Hurwitz polynomial; the numerator and the free response enter linearly and are solved by
    least squares at every step (variable projection), so only ``n`` parameters (plus the
    delay) are iterated. The returned model is therefore always stable; when the best
    stable fit sits on the stability boundary (a time constant longer than a tenth of the
    record), an :class:`UnstableFitWarning` says so.

    Warns
    -----
    UnstableFitWarning
        The best stable fit has a pole on the stability boundary (the data look
        integrating or unstable, or the order is too low).

    Raises
    ------
    InputError
        Bad arguments, or too few samples for the order (fewer than ``20 (n + m + 1)``).
    ConvergenceError
        If the fitted model cannot be simulated (non-finite output).
    """
    fs = check_scalar(fs, "fs", positive=True)
    u = as_signal(u, "u")
    y = as_signal(y, "y")
    N = check_same_length(u=u, y=y)
    check_choice(time_unit, "time_unit", _TIME_UNITS)
    check_choice(method, "method", ("oe", "arx"))
    check_choice(initial, "initial", _INITIAL)
    max_nfev = int(check_scalar(max_nfev, "max_nfev", integer=True, positive=True))
    to_samp = fs if time_unit == "s" else 1.0
    if isinstance(order, str):
        check_choice(order, "order", ("fopdt",))
        n, m, fopdt = 1, 0, True
    else:
        try:
            n, m = (int(v) for v in order)
        except (TypeError, ValueError):
            raise InputError("order", f"must be (n, m) or 'fopdt', got {order!r}") from None
        if n < 1 or m < 0 or m > n:
            raise InputError("order", f"needs n ≥ 1 and 0 ≤ m ≤ n, got {(n, m)}")
        check_limit(n, "MAX_TF_ORDER", "order", "the denominator order")
        fopdt = False
    n_par = n + m + 1 + (1 if fopdt else 0)
    if N < 20 * n_par:
        raise InputError("y", f"has {N} samples; order {order!r} needs at least {20 * n_par}")
    if np.ptp(u) == 0:
        raise InputError("u", "is constant; it does not excite the system")
    if np.ptp(y) == 0:
        raise InputError("y", "is constant")

    # --- delay handling (in samples)
    est_delay = delay is None or (fopdt and delay == 0.0)
    d_s = 0.0 if est_delay else check_scalar(delay, "delay", nonnegative=True) * to_samp
    cap = min(N / 10.0, 200.0) if max_delay is None else (
        check_scalar(max_delay, "max_delay", nonnegative=True) * to_samp)
    check_limit(d_s, "MAX_TF_DELAY", "delay", "the delay in samples")
    check_limit(cap, "MAX_TF_DELAY", "max_delay", "the largest delay searched, in samples,")
    if est_delay and n_par + 1 > 0 and N < 20 * (n_par + 1):
        raise InputError("y", f"has {N} samples; estimating the delay needs at least "
                              f"{20 * (n_par + 1)}")

    # --- equation-error start (ARX), then output error with a stable parametrisation
    notes: list[str] = []
    if est_delay:
        d_s, den0 = _delay_profile(u, y, n, m, cap, initial)
    else:
        den0, _ = _arx_start(u, y, n, math.floor(d_s) + 1)
    init0 = initial if initial != "fit" else "zero"
    num0 = _num_by_ls(u, y, den0, m, d_s, initial)
    y0sim, _ = _sim_samples(num0, den0, d_s, u, init0)
    arx_tf = TransferFunction(num0, den0, delay=d_s, time_unit="samples", fs=fs)
    arx_fit = nrmse(y, y0sim)
    if _arx_start.reflected:
        notes.append("the equation-error (ARX) fit had poles on or outside the unit circle; "
                     "they were moved inside it")

    den, dly, success, nfev = den0, d_s, True, 0
    if method == "oe" and not est_delay:
        den, dly, success, nfev = _fit_output_error(u, y, m, _stable_params(den0), d_s,
                                                    (d_s, d_s), initial, max_nfev, False)
    elif method == "oe":
        d_s, den0 = _fractional_delay(u, y, m, d_s, den0, initial, cap)
        lo_b, hi_b = max(d_s - 0.25, 0.0), min(d_s + 0.25, max(cap, 1.0))
        den, dly, success, nfev = _fit_output_error(u, y, m, _stable_params(den0), d_s,
                                                    (lo_b, hi_b), initial, max_nfev, True)
    coef, ys = _linear_part(u, y, den, m, dly, initial)
    num = coef[: m + 1]
    if not np.all(np.isfinite(ys)):
        raise ConvergenceError("the identified transfer function cannot be simulated")
    z = coef[m + 1 :] if initial == "fit" else None
    _, zi = _sim_samples(num, den, dly, u, initial, z)
    poles = np.roots(den) if den.size > 1 else np.zeros(0)
    if poles.size and (np.max(poles.real) > -10.0 / N or not np.all(poles.real < 0)):
        slow = float(np.max(poles.real))
        msg = (f"the best stable fit has a pole at {slow:.3g} rad/sample, on the stability "
               f"boundary (time constant {-1.0 / slow if slow < 0 else math.inf:.3g} "
               f"samples, longer than a tenth of the record of {N}): the data look "
               "integrating or unstable, or the order is too low")
        notes.append(msg)
        warnings.warn(UnstableFitWarning(msg), stacklevel=2)
    rel_std = _relative_std(u, y, ys, num, den, dly, initial, z, est_delay)
    poorly = tuple(k for k, v in rel_std.items() if not v <= _POORLY_DETERMINED)
    if poorly:
        notes.append(f"poorly determined parameter(s) {', '.join(poorly)} (relative standard "
                     f"error > {_POORLY_DETERMINED:g}): a lower order may do as well")
    tf = TransferFunction(num, den, delay=dly, time_unit="samples", fs=fs)
    if time_unit == "s":
        tf = tf.to_seconds(fs)
        arx_tf = arx_tf.to_seconds(fs)
    return TFIdentificationResult(
        tf=tf, nrmse_=nrmse(y, ys), y_sim_=ys, arx_tf_=arx_tf, arx_nrmse_=arx_fit,
        initial=initial, initial_state_=np.asarray(zi), method=method, success=success,
        nfev=nfev, rel_std_=rel_std, poorly_determined_=poorly, notes_=tuple(notes),
    )


#: Relative standard error above which a parameter is reported as poorly determined.
_POORLY_DETERMINED = 0.25


def _stable_params(den: np.ndarray) -> np.ndarray:
    """Log-coefficients of the factors of a Hurwitz polynomial (inverse of :func:`_den_from`).

    A monic real polynomial is Hurwitz exactly when it is a product of factors
    ``s² + c₁ s + c₀`` and ``s + c`` with positive coefficients, so ``θ = log c`` ranges
    over all of ℝⁿ while the poles stay in the open left half plane. Unstable roots of the
    start are reflected (``Re p → −|Re p|``, at least 1e-6).
    """
    r = np.roots(den) if den.size > 1 else np.zeros(0)
    r = np.where(r.real >= 0, -np.maximum(np.abs(r.real), 1e-6) + 1j * r.imag, r)
    cplx = sorted([p for p in r if p.imag > 1e-12], key=lambda p: p.real)
    real = sorted([p.real for p in r if abs(p.imag) <= 1e-12])
    theta: list[float] = []
    for p in cplx:
        theta += [math.log(-2 * p.real), math.log(abs(p) ** 2)]
    while len(real) >= 2:
        p1, p2 = real.pop(0), real.pop(0)
        theta += [math.log(-(p1 + p2)), math.log(p1 * p2)]
    if real:
        theta.append(math.log(-real[0]))
    return np.asarray(theta, float)


def _den_from(theta: np.ndarray) -> np.ndarray:
    """Monic Hurwitz denominator from the factor log-coefficients (see :func:`_stable_params`)."""
    c = np.exp(np.clip(theta, -700.0, 700.0))
    den = np.ones(1)
    for i in range(0, c.size - 1, 2):
        den = np.polymul(den, [1.0, c[i], c[i + 1]])
    if c.size % 2:
        den = np.polymul(den, [1.0, c[-1]])
    return den


def _design_matrix(den, m, delay, u, initial, max_free=None):
    """Columns whose combination is the simulated output: numerator then free response.

    The ZOH discretisation is linear in the numerator for a fixed denominator and delay,
    so ``ŷ = Φ c`` with one column per numerator coefficient (highest power first) and, for
    ``initial="fit"``, one per free-response coefficient (see :func:`_sim_samples`).
    """
    n = den.size - 1
    N = u.size
    cols = []
    a = None
    for j in range(m + 1):
        c = np.zeros(m + 1)
        c[j] = 1.0
        yj, _ = _sim_samples(c, den, delay, u, initial if initial != "fit" else "fit",
                             np.zeros(n))
        cols.append(yj)
    n_free = _n_free(n, delay) if max_free is None else min(_n_free(n, delay), max_free)
    if initial == "fit" and n_free:
        _, a = _zoh(np.ones(1), den, delay, 1.0)
        for i in range(n_free):
            e = np.zeros(N)
            e[i] = 1.0
            cols.append(scipy.signal.lfilter([1.0], a, e))
    return np.column_stack(cols)


def _n_free(n: int, delay: float) -> int:
    """Free-response coefficients of ``initial="fit"``: the ``n`` states and the inputs
    still in the delay line at the start (``⌈delay⌉`` samples, unknown before the record)."""
    return n + math.ceil(delay - 1e-9)


def _linear_part(u, y, den, m, delay, initial, max_free=None):
    """Least-squares numerator (and free response) for a given denominator and delay."""
    with np.errstate(over="ignore", invalid="ignore"):
        Phi = _design_matrix(den, m, delay, u, initial, max_free)
    if not np.all(np.isfinite(Phi)):
        return np.zeros(Phi.shape[1]), np.full(y.size, np.nan)
    coef, *_ = np.linalg.lstsq(Phi, y, rcond=None)
    return coef, Phi @ coef


def _fit_output_error(u, y, m, theta0, d0, d_bounds, initial, max_nfev, fit_delay,
                      max_free=None):
    """Output-error fit by variable projection over the stable denominator (and delay).

    The nonlinear parameters are the factor log-coefficients ``θ`` (always a stable
    denominator) and, when estimated, the delay; the numerator and the free response are
    solved by linear least squares at every evaluation. Returns ``(den, delay, success,
    nfev)``.
    """
    scale = 1e3 * (np.ptp(y) + 1.0)

    def resid(q):
        th = q[: theta0.size]
        L = float(q[theta0.size]) if fit_delay else d0
        _, ys = _linear_part(u, y, _den_from(th), m, L, initial, max_free)
        r = ys - y
        if not np.all(np.isfinite(r)):
            return np.full(y.size, scale)
        return r

    q0 = theta0.copy()
    lb = np.full(theta0.size, -np.inf)
    ub = np.full(theta0.size, np.inf)
    if fit_delay:
        q0 = np.append(q0, min(max(d0, d_bounds[0]), d_bounds[1]))
        lb = np.append(lb, d_bounds[0])
        ub = np.append(ub, d_bounds[1] + 1e-9)
    if q0.size == 0:
        return np.ones(1), d0, True, 0
    sol = scipy.optimize.least_squares(resid, q0, bounds=(lb, ub), max_nfev=max_nfev,
                                       method="trf", diff_step=1e-6)
    den = _den_from(sol.x[: theta0.size])
    L = float(sol.x[theta0.size]) if fit_delay else d0
    return den, max(L, 0.0), bool(sol.success), int(sol.nfev)


def _delay_profile(u, y, n, m, cap, initial):
    """Integer delay by the output-error cost (not the equation error) over ``0 … cap``.

    1. For every integer delay, the equation-error denominator and the least-squares
       numerator; the three delays whose simulated output fits best are refitted by output
       error (fixed delay) and the best denominator is kept.
    2. With that denominator fixed, the output-error cost over all delays again (the
       numerator by least squares): the equation-error ranking is biased by noise and
       unmodelled dynamics, the output error is not; the best delay is refitted.

    The profiles run on the first 4000 samples with at most ``n + 2`` free-response terms
    (cheap, and close enough to rank delays). Returns ``(delay, den0)``.
    """
    k = min(u.size, 4000)
    up, yp = u[:k], y[:k]
    mf = n + 2
    delays = range(int(min(cap, k / 10)) + 1)

    def cost(den, D):
        _, ys = _linear_part(up, yp, den, m, float(D), initial, mf)
        return float(np.sum((yp - ys) ** 2)) if np.all(np.isfinite(ys)) else np.inf

    def refit(den, D):
        d, _, _, _ = _fit_output_error(up, yp, m, _stable_params(den), float(D), (D, D),
                                       initial, 40, False, mf)
        return cost(d, D), float(D), d

    first = sorted((cost(den0, D), D, den0) for D in delays
                   for den0 in [_arx_start(up, yp, n, D + 1)[0]])
    best = min((refit(den0, D) for _, D, den0 in first[:3]), key=lambda t: t[0])
    prof = sorted((cost(best[2], D), D) for D in delays)
    for _, D in prof[:2]:
        cand = refit(best[2], D)
        if cand[0] < best[0]:
            best = cand
    return best[1], best[2]


def _fractional_delay(u, y, m, d_int, den0, initial, cap):
    """Quarter-sample delay grid from ``d − 2`` to ``d + 2`` (output error, warm starts).

    The output-error cost is strongly multimodal in the delay (a numerator zero can mimic
    part of it), so every grid delay is fitted from the integer profile's denominator, the
    previous grid point's (continuation) and the best so far; on the first 4000 samples.
    Returns ``(delay, den)``.
    """
    k = min(u.size, 4000)
    up, yp = u[:k], y[:k]
    n = den0.size - 1
    mf = n + 2
    best = None
    grid = np.arange(max(d_int - 2.0, 0.0), min(d_int + 2.0, max(cap, 1.0)) + 1e-9, 0.25)
    prev = None
    for L in grid:
        starts = [den0] + [x for x in (prev, None if best is None else best[2])
                           if x is not None]
        here = None
        for start in starts:
            d, _, _, _ = _fit_output_error(up, yp, m, _stable_params(start), float(L),
                                           (L, L), initial, 20, False, mf)
            _, ys = _linear_part(up, yp, d, m, float(L), initial, mf)
            c = float(np.sum((yp - ys) ** 2)) if np.all(np.isfinite(ys)) else np.inf
            if here is None or c < here[0]:
                here = (c, float(L), d)
        prev = here[2]
        if best is None or here[0] < best[0]:
            best = here
    return best[1], best[2]


def _relative_std(u, y, ys, num, den, delay, initial, z, with_delay):
    """Relative standard errors of the coefficients, from the output-error Jacobian.

    ``cov = σ² (JᵀJ)⁺`` (SVD pseudo-inverse) with ``J`` the finite-difference sensitivity
    of the simulated output to each coefficient of ``num``, ``den`` (``a_i`` of ``s^i``)
    and the delay, at the fitted initial state; ``σ²`` from the residual.
    """
    n, mm = den.size - 1, num.size - 1
    names = [f"a{n - 1 - i}" for i in range(n)] + [f"b{mm - j}" for j in range(mm + 1)]
    vals = np.concatenate([den[1:], num])
    if with_delay:
        names.append("delay")
        vals = np.append(vals, delay)

    def sim(v):
        d_ = np.concatenate([[1.0], v[:n]])
        b_ = v[n : n + mm + 1]
        L = max(float(v[-1]), 0.0) if with_delay else delay
        with np.errstate(over="ignore", invalid="ignore"):
            out, _ = _sim_samples(b_, d_, L, u, initial, z)
        return out

    J = np.empty((u.size, vals.size))
    for i in range(vals.size):
        h = 1e-6 * max(abs(vals[i]), 1e-3)
        v = vals.copy()
        v[i] += h
        J[:, i] = (sim(v) - ys) / h
    dof = max(u.size - vals.size - (z.size if z is not None else 0), 1)
    sigma2 = float(np.sum((y - ys) ** 2)) / dof
    if not np.all(np.isfinite(J)):
        return {k: math.inf for k in names}
    _, sv, Vt = np.linalg.svd(J, full_matrices=False)
    tol = sv[0] * 1e-12 if sv.size else 0.0
    good = sv > tol
    var = (Vt[good].T ** 2 / sv[good] ** 2).sum(axis=1) * sigma2
    null = (Vt[~good].T ** 2).sum(axis=1) > 1e-12  # direction not determined at all
    var = np.where(null, np.inf, var)
    return {k: float(math.sqrt(vv) / abs(x)) if x != 0 and math.isfinite(vv) else math.inf
            for k, vv, x in zip(names, var, vals)}


def validate_tf(
    tf: TransferFunction,
    u: ArrayLike,
    y: ArrayLike,
    fs: float | None = None,
    *,
    initial: Literal["zero", "steady"] = "steady",
) -> float:
    """Normalized RMSE (eq. 8) of ``tf``'s simulated output against measured ``y``.

    Parameters
    ----------
    tf : TransferFunction
        Model to validate.
    u, y : array_like
        Validation input and output.
    fs : float, optional
        Sample rate in Hz (see :meth:`TransferFunction.simulate`).
    initial : {"zero", "steady"}
        Initial state of the simulation.
    """
    if not isinstance(tf, TransferFunction):
        raise InputError("tf", f"must be a TransferFunction, got {type(tf).__name__}")
    u = as_signal(u, "u")
    y = as_signal(y, "y")
    check_same_length(u=u, y=y)
    check_choice(initial, "initial", ("zero", "steady"))
    if not tf.is_stable:
        worst = complex(tf.poles[np.argmax(tf.poles.real)])
        if initial == "steady":
            raise InputError("tf", f"is unstable (pole {worst:.4g}): it has no steady state "
                                   "to start from; validate it with initial='zero' or "
                                   "re-identify it (identify_tf returns stable models)")
    try:
        y_sim = tf.simulate(u, fs, initial=initial)
    except HystnarxError as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError("tf", f"its simulation overflows on this input ({exc})") from None
    return nrmse(y, y_sim)
