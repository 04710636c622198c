"""Loop design: from a plant or a measurement to a tuned, verified, compensated loop.

:func:`design_loop` runs excitation → identification for compensation → inverse →
identification of the system the PID sees (the loop's delay inside) → PID tuning with a
stated goal → closed-loop verification, for the paper's series structure (Fig. 5) or the
feed-forward + feedback structure; :class:`LoopDesign` holds every intermediate.
"""

from ..inverse import CompensationModel, identify_for_compensation
from .procedure import (
    DesignedLoop,
    design_loop,
    design_variant,
    designed_loop,
    loop_input,
    prepare_design,
)
from .report import DesignSection, report_section
from .result import DesignInputs, LoopDesign, LoopVerification, TuningRecord
from .simulate import run_loop

__all__ = [
    "CompensationModel",
    "DesignInputs",
    "DesignSection",
    "DesignedLoop",
    "LoopDesign",
    "LoopVerification",
    "TuningRecord",
    "design_loop",
    "design_variant",
    "designed_loop",
    "identify_for_compensation",
    "loop_input",
    "prepare_design",
    "report_section",
    "run_loop",
]
