"""Interoperability with SysIdentPy's regressor-code representation (SysIdentPy 0.9 docs).

SysIdentPy describes a polynomial model by a code matrix with one row per term and one
column per factor slot: ``0`` is an empty slot (a row of zeros is the constant),
``1000 + n`` is ``y(k−n)``, ``2000 + n`` is ``x1(k−n)``, ``3000 + n`` is ``x2(k−n)``, and so
on. A power appears as a repeated code: ``[1001, 1001]`` is ``y(k−1)²``; ``[2001, 1001]`` is
``x1(k−1)·y(k−1)``. SysIdentPy has no sign signals, so a hystnarx model that uses them can be
exported only by treating each derived signal as an extra input column
(``derived_as_inputs=True``), and a SysIdentPy input column can be re-read as a derived signal
on import (``input_signals``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import as_signal
from ..errors import InputError
from ..limits import MAX_INPUTS
from .model import PolynomialNARX
from .terms import OUTPUT, Factor, Kind, Signal, Term, input_signal, parse_cluster


def _signal_of(name: Signal | str) -> Signal:
    if isinstance(name, Signal):
        return name
    cl = parse_cluster(name)
    if len(cl.powers) != 1 or cl.powers[0][1] != 1:
        raise InputError("input_signals", f"{name!r} is not a single signal")
    return cl.powers[0][0]


#: Largest lag a SysIdentPy code can hold (a code is ``1000·var + lag``).
MAX_CODE_LAG = 999


def _code_matrix(code_matrix: ArrayLike) -> np.ndarray:
    """SysIdentPy's codes as a 2-D int64 array of valid codes, or ``InputError``."""
    try:
        raw = np.asarray(code_matrix)
    except (TypeError, ValueError) as exc:
        raise InputError("code_matrix", f"must be an integer array ({exc})") from None
    if raw.ndim < 2:
        raw = np.atleast_2d(raw)
    if raw.ndim != 2:
        raise InputError("code_matrix", f"must be a 2-D code matrix (one row per term), got "
                                        f"shape {raw.shape}")
    if raw.size == 0:
        raise InputError("code_matrix", f"is empty (shape {raw.shape}); a model needs a term")
    if raw.dtype.kind == "b" or raw.dtype.kind not in "iuf":
        raise InputError("code_matrix", f"must hold integer codes, got {raw.dtype.name} values")
    if raw.dtype.kind == "f" and not (np.all(np.isfinite(raw)) and np.all(raw == np.round(raw))):
        raise InputError("code_matrix", "must hold integer codes, got non-integer values")
    top = 1000 * (MAX_INPUTS + 1) + MAX_CODE_LAG
    bad = (raw < 0) | (raw > top) | ((raw > 0) & ((raw < 1000) | (raw % 1000 == 0)))
    if np.any(bad):
        c = raw[bad][0]
        raise InputError(
            "code_matrix",
            f"invalid regressor code {int(c) if abs(c) < 1e18 else c:g}: a code is 0 (empty) "
            f"or 1000·var + lag with 1 ≤ var ≤ {MAX_INPUTS + 1} (1: y, j + 1: input j; "
            f"hystnarx.limits.MAX_INPUTS) and 1 ≤ lag ≤ {MAX_CODE_LAG}")
    return raw.astype(np.int64)


def from_sysidentpy(
    code_matrix: ArrayLike,
    coefficients: ArrayLike,
    *,
    input_signals: Mapping[int, Signal | str] | None = None,
    n_inputs: int | None = None,
) -> PolynomialNARX:
    """A :class:`PolynomialNARX` from SysIdentPy's ``final_model`` codes and ``theta``.

    Parameters
    ----------
    code_matrix : array_like of int, shape (n_terms, degree)
        Codes ``0`` (empty slot) or ``1000·var + lag`` (``var`` 1: y, ``j + 1``: input j;
        ``1 ≤ lag ≤ 999``).
    coefficients : array_like of float, shape (n_terms,) or (n_terms, 1)
        Real, finite coefficients (a complex array is refused, never truncated).
    input_signals : mapping, optional
        Reinterpret SysIdentPy input ``j`` (1-based) as another signal, e.g.
        ``{2: "sign(dx1)"}`` when the user fed sign(Δx1) to SysIdentPy as a second input.
        Every ``j`` must be an input that occurs in ``code_matrix``.
    n_inputs : int, optional
        Number of inputs of the resulting model.

    Raises
    ------
    InputError
        Naming ``code_matrix`` (not a 2-D matrix of valid integer codes),
        ``coefficients`` (not real, not finite, or not one per term) or ``input_signals``
        (an input that is not in the model, or not a single signal).
    """
    codes = _code_matrix(code_matrix)
    theta = as_signal(coefficients, "coefficients")
    if codes.shape[0] != theta.shape[0]:
        raise InputError("coefficients", f"has {theta.shape[0]} values for {codes.shape[0]} terms")
    used = sorted({int(c) // 1000 - 1 for c in codes.reshape(-1) if c >= 2000})
    mapping = {}
    for k, v in (input_signals or {}).items():
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or int(k) not in used:
            raise InputError("input_signals", f"key {k!r} is not a SysIdentPy input of the "
                                              f"model (its inputs: "
                                              f"{', '.join(map(str, used)) or 'none'})")
        mapping[int(k)] = _signal_of(v)
    terms = []
    for row in codes:
        factors = []
        for code in row:
            c = int(code)
            if c == 0:
                continue
            var, lag = divmod(c, 1000)
            sig = OUTPUT if var == 1 else mapping.get(var - 1, input_signal(var - 1))
            factors.append(Factor(sig, lag))
        terms.append(Term.of(factors))
    return PolynomialNARX(
        terms, theta, n_inputs=n_inputs, metadata={"source": "imported from SysIdentPy codes"}
    )


def from_sysidentpy_model(fitted: Any, **kwargs) -> PolynomialNARX:
    """Import a fitted SysIdentPy model (reads its ``final_model`` and ``theta``)."""
    try:
        codes, theta = fitted.final_model, fitted.theta
    except AttributeError:
        raise InputError(
            "fitted", "is not a fitted SysIdentPy model (no final_model/theta)"
        ) from None
    return from_sysidentpy(codes, theta, **kwargs)


def to_sysidentpy(
    model: PolynomialNARX, *, derived_as_inputs: bool = False
) -> tuple[np.ndarray, np.ndarray, list[Signal]]:
    """SysIdentPy codes and coefficients of ``model``.

    Returns
    -------
    codes : ndarray of int, shape (n_terms, degree)
    theta : ndarray, shape (n_terms, 1)
    columns : list of Signal
        The signal each SysIdentPy input column stands for (``x1 … xm`` first, then any
        derived signals when ``derived_as_inputs``).
    """
    columns: list[Signal] = [input_signal(i) for i in range(1, model.n_inputs + 1)]
    rows = []
    for t in model.terms:
        row = []
        for f in t.factors:
            s = f.signal
            if s.kind == Kind.OUTPUT:
                var = 1
            elif s.kind == Kind.INPUT:
                var = s.index + 1
            elif s.kind == Kind.NOISE:
                raise InputError("model", f"noise term {t} has no SysIdentPy code")
            elif derived_as_inputs:
                if s.depends_on_output:
                    raise InputError(
                        "model",
                        f"{s.name} depends on the output; SysIdentPy "
                        "cannot compute it during simulation",
                    )
                if s not in columns:
                    columns.append(s)
                var = columns.index(s) + 2
            else:
                raise InputError(
                    "model",
                    f"term {t} uses {s.name}, which SysIdentPy cannot "
                    "express (pass derived_as_inputs=True to map it to an input)",
                )
            row += [var * 1000 + f.lag] * f.power
        rows.append(row)
    width = max((len(r) for r in rows), default=1) or 1
    codes = np.zeros((len(rows), width), dtype=np.int64)
    for i, r in enumerate(rows):
        codes[i, : len(r)] = sorted(r, reverse=True)
    return codes, model.coefficients.reshape(-1, 1).copy(), columns
