"""hystnarx: control of hysteretic systems through polynomial NARX models.

Identification of polynomial NARX models with hysteresis regressors, bounding-structure
analysis, analytical inverse compensation and PID control, after Pereira et al.,
"Control of Hysteretic Systems Through an Analytical Inverse Compensation Based on a
NARX Model", IEEE Access, 2019.
"""

from __future__ import annotations

__version__ = "0.1.0"

from .errors import (
    ConvergenceError,
    DataFileError,
    DivergenceError,
    HystnarxError,
    InputError,
    ModelFileError,
    NotInvertibleError,
    RankDeficiencyError,
    TermSyntaxError,
)

__all__ = [
    "ConvergenceError",
    "DataFileError",
    "DivergenceError",
    "HystnarxError",
    "InputError",
    "ModelFileError",
    "NotInvertibleError",
    "RankDeficiencyError",
    "TermSyntaxError",
    "__version__",
]
