"""The interface shared by every simulated plant.

Timing convention (that of a DAQ loop): at sample instant ``t_k`` the output ``y_k`` is read
and the input ``u_k`` is written and held (zero-order hold) until ``t_{k+1}``. Hence

* ``reset()`` returns ``y_0``, the output of the plant at rest (or in its initial state);
* ``step(u_k)`` holds ``u_k`` for one sample period and returns ``y_{k+1}``;
* ``simulate(u)`` returns ``y`` of the same length as ``u`` with ``y[0] = reset()`` and
  ``y[k + 1] = step(u[k])``; the last input sample is applied but its effect falls
  outside the record. Batch and online give the same numbers, bit for bit.

``compiled()`` exposes the plant to compiled closed loops: a numba ``@njit`` function
``step(params, state, u) -> float`` that advances ``state`` in place by one sample and
returns the new output, with its parameter vector and a fresh copy of the reset state.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from .._validation import as_signal
from ..compiled import CompiledStep

CompiledPlant = CompiledStep  # step(params, state, u) -> y_next, with y0 (hystnarx.compiled)


# Not cached on disk: its first argument is a dispatcher, possibly a closure made at run
# time (the DAQ wraps plants that way), which numba's cache cannot pickle.
@njit
def _simulate_compiled(step, params, state, y0, u):  # pragma: no cover - compiled
    n = u.shape[0]
    y = np.empty(n)
    if n == 0:
        return y
    y[0] = y0
    for k in range(n - 1):
        y[k + 1] = step(params, state, u[k])
    if n > 0:
        step(params, state, u[n - 1])
    return y


class Plant(ABC):
    """Abstract simulated plant with batch and online simulation.

    Subclasses implement :meth:`compiled`; :meth:`reset`, :meth:`step` and
    :meth:`simulate` are derived from it so that they agree exactly.

    Attributes
    ----------
    fs : float
        Sample rate in Hz.
    """

    fs: float

    def __init__(self) -> None:
        self._online: CompiledPlant | None = None

    @abstractmethod
    def compiled(self) -> CompiledPlant:
        """Return the compiled step function, parameters and a fresh reset state."""

    @property
    def sample_time(self) -> float:
        """Sample period ``1 / fs`` in seconds."""
        return 1.0 / self.fs

    def reset(self) -> float:
        """Return the plant to its initial state; return ``y_0``."""
        self._online = self.compiled()
        return float(self._online.y0)

    def step(self, u: float) -> float:
        """Hold ``u`` for one sample period; return the output at the next sample instant."""
        if self._online is None:
            self.reset()
        c = self._online
        u = float(u)
        if not np.isfinite(u):
            from ..errors import InputError

            raise InputError("u", f"must be finite, got {u}")
        return float(c.step(c.params, c.state, u))

    @staticmethod
    def from_callable(plant: object, *, fs: float | None = None, u_min: float | None = None,
                      u_max: float | None = None) -> Plant:
        """Wrap any object with ``reset()`` and ``step(u) -> y`` (slow path).

        See :class:`~hystnarx.plants.callable.CallablePlant`: one Python call per sample.
        """
        from .callable import CallablePlant

        return CallablePlant(plant, fs=fs, u_min=u_min, u_max=u_max)

    def simulate(self, u: ArrayLike) -> np.ndarray:
        """Simulate from the reset state; ``y[0]`` is the initial output (see module doc)."""
        u = as_signal(u, "u")
        c = self.compiled()
        return _simulate_compiled(c.step, c.params, c.state, float(c.y0), u)
