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

# The public API, imported lazily so that ``import hystnarx`` (and the CLI's --help) stays
# fast: numba kernels compile or load only when a module that needs them is first used.
_LAZY = {
    "PolynomialNARX": "model",
    "paper_model": "model",
    "textbook_model": "model",
    "load_model": "model",
    "NARXIdentifier": "identification",
    "identify": "identification",
    "refine_free_run": "refine",
    "prune_free_run": "refine",
    "structure_search": "search",
    "estimate_input_delay": "search",
    "run_tasks": "execution",
    "nrmse": "metrics",
    "rmse": "metrics",
    "parse_term": "terms",
    "candidate_terms": "terms",
    "cluster_table": "analysis",
    "equilibria": "analysis",
    "stability_interval": "analysis",
    "bounding_structure": "analysis",
    "hysteresis_check": "analysis",
    "derive_inverse": "inverse",
    "InverseCompensator": "inverse",
    "HystereticCircuit": "plants",
    "DAQ": "plants",
    "BoucWen": "plants",
    "reproduce": "experiments",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'hystnarx' has no attribute {name!r}")


__all__ = [
    *sorted(_LAZY),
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
