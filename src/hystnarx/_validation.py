"""Validation helpers used at every public boundary.

They turn user input into well-formed float arrays or raise :class:`InputError`
naming the argument. Nothing here imports other hystnarx modules except ``errors``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .errors import InputError


def _as_float_array(x: ArrayLike, name: str) -> np.ndarray:
    """``x`` as float64; complex data is rejected (never silently truncated to its real part)."""
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as exc:
        raise InputError(name, f"must be numeric ({exc})") from None
    if np.iscomplexobj(raw):
        raise InputError(name, "must be real; got a complex array (pass .real explicitly "
                               "if the imaginary part is noise)")
    if raw.dtype.kind == "O" and any(isinstance(v, complex) for v in raw.ravel()):
        raise InputError(name, "must be real; got complex values")
    try:
        return np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(name, f"must be numeric ({exc})") from None


def as_signal(
    x: ArrayLike, name: str, *, min_length: int = 1, allow_nonfinite: bool = False
) -> np.ndarray:
    """Return ``x`` as a contiguous 1-D float64 array, or raise ``InputError``.

    A column or row vector (shape ``(N, 1)`` or ``(1, N)``) is flattened.
    """
    arr = _as_float_array(x, name)
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.reshape(-1)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise InputError(name, f"must be one-dimensional, got shape {arr.shape}")
    if arr.size < min_length:
        raise InputError(name, f"needs at least {min_length} samples, got {arr.size}")
    if not allow_nonfinite:
        check_finite(arr, name)
    return np.ascontiguousarray(arr)


def check_finite(arr: np.ndarray, name: str) -> None:
    """Raise ``InputError`` naming the first NaN or infinite sample of ``arr``."""
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), arr.shape))
        what = "NaN" if np.isnan(arr[idx]) else "an infinite value"
        where = f"sample {idx[0]}" if len(idx) == 1 else f"sample {idx[0]} (column {idx[1]})"
        raise InputError(name, f"contains {what} at {where}")


def as_inputs(x: ArrayLike, name: str, *, n_samples: int | None = None) -> np.ndarray:
    """Return inputs as a float64 array of shape ``(N, m)`` (a 1-D input becomes ``m = 1``)."""
    arr = _as_float_array(x, name)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise InputError(name, f"must be 1-D or 2-D (samples × inputs), got shape {arr.shape}")
    check_finite(arr, name)
    if n_samples is not None and arr.shape[0] != n_samples:
        raise InputError(name, f"has {arr.shape[0]} samples but the output has {n_samples}")
    return np.ascontiguousarray(arr)


def check_same_length(**arrays: np.ndarray) -> int:
    """Raise ``InputError`` unless all arrays have the same first dimension; return it."""
    lengths = {k: len(v) for k, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        desc = ", ".join(f"{k} has {n}" for k, n in lengths.items())
        raise InputError(next(iter(lengths)), f"lengths differ ({desc})")
    return next(iter(lengths.values()))


def check_scalar(
    value: Any,
    name: str,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    integer: bool = False,
    low: float | None = None,
    high: float | None = None,
) -> float:
    """Validate a finite real scalar (optionally positive / integer / within bounds)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(name, f"must be a number, got {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(name, f"must be finite, got {v}")
    if integer and v != int(v):
        raise InputError(name, f"must be an integer, got {v}")
    if positive and v <= 0:
        raise InputError(name, f"must be > 0, got {v:g}")
    if nonnegative and v < 0:
        raise InputError(name, f"must be ≥ 0, got {v:g}")
    if low is not None and v < low:
        raise InputError(name, f"must be ≥ {low:g}, got {v:g}")
    if high is not None and v > high:
        raise InputError(name, f"must be ≤ {high:g}, got {v:g}")
    return int(v) if integer else v


def check_choice(value: Any, name: str, choices: Sequence[str]) -> str:
    """Raise ``InputError`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise InputError(name, f"must be one of {', '.join(map(repr, choices))}; got {value!r}")
    return value


def make_rng(seed: int | np.random.Generator | None, name: str = "seed") -> np.random.Generator:
    """A NumPy ``Generator`` from an integer seed (or a Generator, passed through)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None:
        return np.random.default_rng()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(name, f"must be a non-negative integer, got {seed!r}")
    return np.random.default_rng(int(seed))
