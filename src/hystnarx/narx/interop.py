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

from ..errors import InputError
from .model import PolynomialNARX
from .terms import OUTPUT, Factor, Kind, Signal, Term, input_signal, parse_cluster


def _signal_of(name: Signal | str) -> Signal:
    if isinstance(name, Signal):
        return name
    cl = parse_cluster(name)
    if len(cl.powers) != 1 or cl.powers[0][1] != 1:
        raise InputError("input_signals", f"{name!r} is not a single signal")
    return cl.powers[0][0]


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
    coefficients : array_like, shape (n_terms,) or (n_terms, 1)
    input_signals : mapping, optional
        Reinterpret SysIdentPy input ``j`` (1-based) as another signal, e.g.
        ``{2: "sign(dx1)"}`` when the user fed sign(Δx1) to SysIdentPy as a second input.
    n_inputs : int, optional
        Number of inputs of the resulting model.
    """
    codes = np.atleast_2d(np.asarray(code_matrix))
    theta = np.asarray(coefficients, dtype=np.float64).reshape(-1)
    if codes.shape[0] != theta.shape[0]:
        raise InputError("coefficients", f"has {theta.shape[0]} values for {codes.shape[0]} terms")
    mapping = {int(k): _signal_of(v) for k, v in (input_signals or {}).items()}
    terms = []
    for row in codes:
        factors = []
        for code in row:
            c = int(code)
            if c == 0:
                continue
            var, lag = divmod(c, 1000)
            if var < 1 or lag < 1:
                raise InputError("code_matrix", f"invalid regressor code {c}")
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
