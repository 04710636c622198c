"""hystnarx: control of hysteretic systems through polynomial NARX models.

Identification of polynomial NARX models with hysteresis regressors, bounding-structure
analysis, analytical inverse compensation and PID control, after Pereira et al.,
"Control of Hysteretic Systems Through an Analytical Inverse Compensation Based on a
NARX Model", IEEE Access, 2019.
"""

from __future__ import annotations

#: The package version (PEP 440), defined here only: the wheel's metadata reads it.
__version__ = "0.1.0"

from . import _moved
from .errors import (
    ConvergenceError,
    DataFileError,
    DivergenceError,
    HystnarxError,
    InputError,
    ModelFileError,
    NotInvertibleError,
    NotInvertibleWarning,
    RankDeficiencyError,
    TermSyntaxError,
)

_moved.install()  # old module paths (hystnarx.narx.model, …) keep working

# The public API, imported lazily so that ``import hystnarx`` (and the CLI's --help) stays
# fast: numba kernels compile or load only when a module that needs them is first used.
_LAZY = {
    "PolynomialNARX": "narx.model",
    "paper_model": "narx.model",
    "textbook_model": "narx.model",
    "load_model": "narx.model",
    "NARXIdentifier": "narx.identification",
    "identify": "narx.identification",
    "refine_free_run": "narx.refine",
    "prune_free_run": "narx.refine",
    "structure_search": "narx.search",
    "estimate_input_delay": "narx.search",
    "run_tasks": "execution",
    "robustness_sweep": "sweep",
    "LoopSpec": "sweep",
    "SweepResult": "sweep",
    "nrmse": "narx.metrics",
    "rmse": "narx.metrics",
    "parse_term": "narx.terms",
    "candidate_terms": "narx.terms",
    "cluster_table": "analysis",
    "equilibria": "analysis",
    "stability_interval": "analysis",
    "bounding_structure": "analysis",
    "hysteresis_check": "analysis",
    "derive_inverse": "inverse",
    "InverseCompensator": "inverse",
    "invertibility": "inverse",
    "identify_for_compensation": "inverse",
    "HystereticCircuit": "plants",
    "DAQ": "plants",
    "BoucWen": "plants",
    "reproduce": "experiments",
    "design_loop": "design",
    "LoopDesign": "design",
    "Plant": "plants",
    "CallablePlant": "plants.callable",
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
    "NotInvertibleWarning",
    "RankDeficiencyError",
    "TermSyntaxError",
    "__version__",
]
