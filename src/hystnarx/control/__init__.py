"""The linear control layer: transfer functions, PID, tuning, step metrics, closed loops."""

from .excitation import ExcitationDesign, excitation_for_tf
from .pid import PID, CompiledPID, PIDGains, controller_tf
from .stepinfo import StepInfo, TrackingError, step_info, tracking_error
from .tf import (
    ControlWarning,
    TFIdentificationResult,
    TransferFunction,
    UnstableFitWarning,
    UnstablePlantWarning,
    identify_tf,
    validate_tf,
)
from .tuning import (
    FOPDT,
    Margins,
    TuningInfo,
    amigo,
    fopdt_approximation,
    margins,
    simc,
    tune_pid,
    ultimate_gain,
    ziegler_nichols,
)

__all__ = [
    "FOPDT",
    "PID",
    "CompiledPID",
    "ControlWarning",
    "ExcitationDesign",
    "Margins",
    "PIDGains",
    "StepInfo",
    "TFIdentificationResult",
    "TrackingError",
    "TransferFunction",
    "TuningInfo",
    "UnstableFitWarning",
    "UnstablePlantWarning",
    "amigo",
    "controller_tf",
    "excitation_for_tf",
    "fopdt_approximation",
    "identify_tf",
    "margins",
    "simc",
    "step_info",
    "tracking_error",
    "tune_pid",
    "ultimate_gain",
    "validate_tf",
    "ziegler_nichols",
]
