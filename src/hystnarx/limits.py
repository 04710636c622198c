"""Size limits of hystnarx, in one place.

Every size a user can ask for — a lag, a power, a number of inputs, terms or candidates, a
grid of analysis points, a delay — is checked against these limits up front, so that an
absurd request fails at once with an :class:`~hystnarx.errors.InputError` that says what
it would need, instead of a ``MemoryError`` (or minutes of work) later. The limits are far
beyond what identification of a physical system uses; raise them here if you need more.
"""

from __future__ import annotations

from typing import Any

from .errors import InputError

__all__ = [
    "IDENTIFY_BLOCK_BYTES",
    "IDENTIFY_MEMORY_BYTES",
    "MAX_ANALYSIS_POINTS",
    "MAX_CANDIDATES",
    "MAX_DEGREE",
    "MAX_INPUTS",
    "MAX_LAG",
    "MAX_PERIOD_SAMPLES",
    "MAX_POWER",
    "MAX_PRECISION",
    "MAX_RANGE_MAGNITUDE",
    "MAX_TERMS",
    "MAX_TF_DELAY",
    "MAX_TF_ORDER",
    "check_limit",
]

#: Largest lag of a term, in samples (``y[k-10000]``).
MAX_LAG = 10_000
#: Largest exponent of a factor (``x1[k-1]^100``).
MAX_POWER = 100
#: Largest number of model inputs.
MAX_INPUTS = 1_000
#: Largest number of terms of a model.
MAX_TERMS = 100_000
#: Largest polynomial degree of a candidate grid.
MAX_DEGREE = 10
#: Largest number of candidate terms of an identification. Streamed identification holds
#: about four (M+2)² float64 matrices (the triangular factor, a stacked block, FROLS's copy):
#: 0.8 GB at this limit.
MAX_CANDIDATES = 5_000
#: Rows × columns × 8 bytes above which identification streams the regressor matrix in
#: blocks of this size (:mod:`hystnarx.narx.streaming`).
IDENTIFY_BLOCK_BYTES = 64 * 2**20
#: Largest in-memory regressor matrix (extended least squares, which needs all of it).
IDENTIFY_MEMORY_BYTES = 2 * 2**30
#: Largest grid of analysis points (bounding structure, equilibria).
MAX_ANALYSIS_POINTS = 1_000_000
#: Longest analysis period / simulated excitation, in samples.
MAX_PERIOD_SAMPLES = 10_000_000
#: Largest denominator order of an identified transfer function.
MAX_TF_ORDER = 10
#: Largest transfer-function delay: in samples (identification), or in the transfer
#: function's own time unit (tuning).
MAX_TF_DELAY = 100_000
#: Most digits printed for a coefficient.
MAX_PRECISION = 17
#: Largest magnitude of an analysis input range (beyond it the polynomial overflows).
MAX_RANGE_MAGNITUDE = 1e100


def check_limit(value: Any, limit: str, name: str, what: str) -> None:
    """Raise ``InputError(name, …)`` when ``value`` exceeds the limit named ``limit``.

    ``limit`` is the name of a constant of this module (read when called, so a changed
    limit takes effect); ``what`` describes the quantity (``"the lag"``, …). The message
    says the size asked for, the limit and the constant to change.
    """
    bound = globals()[limit]
    if value > bound:
        raise InputError(name, f"{what} is {value:,}, above the limit {bound:,} "
                               f"(hystnarx.limits.{limit})")
