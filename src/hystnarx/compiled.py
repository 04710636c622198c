"""The one form in which plants, compensators and controllers meet a compiled loop.

Every block of the closed loop (Fig. 5) — a plant, the inverse compensator, the PID — can
hand out a :class:`CompiledStep`: a numba-compiled ``step`` function, the constant
``params`` it reads and a ``state`` vector it mutates, all float64. The compiled loop of
:mod:`hystnarx.closedloop` then calls ``step(params, state, …)`` once per sample without
knowing what the block is. The step's further arguments depend on the block's role:

==============  ==========================================  ==============================
role            call                                        returns
==============  ==========================================  ==============================
plant           ``step(params, state, u_k)``                ``y_{k+1}``
compensator     ``step(params, state, r_{k+L}, y_k)``       ``u_k``
controller      ``step(params, state, r_k, y_k)``           ``u_k`` (or the compensator's
                                                            reference)
==============  ==========================================  ==============================
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

__all__ = ["CompiledStep"]


class CompiledStep(NamedTuple):
    """A block in the form compiled loops drive.

    Attributes
    ----------
    step : numba dispatcher
        The compiled step (signature by role, see the module docstring); mutates ``state``.
    params : ndarray of float64
        Constant parameters read by ``step``.
    state : ndarray of float64
        The current (for plants: the reset) state, a copy owned by the caller.
    y0 : float
        Plants: the output at that state (0.0 for other blocks).
    flag_index : int
        Compensators: where the status flag of the last step sits in ``state``
        (:class:`~hystnarx.inverse.InverseFlag` bits); -1 for other blocks.
    """

    step: Any
    params: np.ndarray
    state: np.ndarray
    y0: float = 0.0
    flag_index: int = -1
