"""Analytical inverse compensation derived from any identified polynomial NARX (§III-C).

==============  ==============================================================================
``law``         derivation of the inverse law from a model's terms and its printing (eq. 16)
``kernel``      the law lowered to the NARX lowered form and its compiled step
``compensator`` :class:`InverseCompensator`: online, batch and compiled compensation
==============  ==============================================================================
"""

from .compensator import CompiledInverse, InverseCompensator, InverseFlag
from .kernel import inverse_step
from .law import OUTPUT_SOURCES, SIGN_MODES, InverseLaw, LawTerm, derive_inverse

__all__ = [
    "OUTPUT_SOURCES",
    "SIGN_MODES",
    "CompiledInverse",
    "InverseCompensator",
    "InverseFlag",
    "InverseLaw",
    "LawTerm",
    "derive_inverse",
    "inverse_step",
]
