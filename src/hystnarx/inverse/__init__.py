"""Analytical inverse compensation derived from any identified polynomial NARX (§III-C).

==============  ==============================================================================
``law``         derivation of the inverse law from a model's terms and its printing (eq. 16)
``kernel``      the law lowered to the NARX lowered form and its compiled step
``compensator`` :class:`InverseCompensator`: online, batch and compiled compensation
``invertibility`` :func:`invertibility`: is the inverse stable and well conditioned on a range?
``identify``    :func:`identify_for_compensation`: structure search for invertible models
==============  ==============================================================================
"""

from .compensator import CompiledInverse, InverseCompensator, InverseFlag
from .identify import CompensationModel, identify_for_compensation
from .invertibility import InvertibilityReport, invertibility, invertibility_accept
from .kernel import inverse_step
from .law import OUTPUT_SOURCES, SIGN_MODES, InverseLaw, LawTerm, derive_inverse

__all__ = [
    "OUTPUT_SOURCES",
    "SIGN_MODES",
    "CompensationModel",
    "CompiledInverse",
    "InverseCompensator",
    "InverseFlag",
    "InverseLaw",
    "InvertibilityReport",
    "LawTerm",
    "derive_inverse",
    "identify_for_compensation",
    "inverse_step",
    "invertibility",
    "invertibility_accept",
]
