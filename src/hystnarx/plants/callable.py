"""Any Python object with ``reset()`` and ``step(u) -> y`` as a :class:`Plant` (slow path).

:class:`CallablePlant` wraps a user's plant written in plain Python — a class with
``reset() -> y_0`` (or ``None``) and ``step(u_k) -> y_{k+1}`` following the timing convention
of :mod:`hystnarx.plants.base` — so that identification, design and closed loops accept it.
Every sample is one Python call of the user's ``step``: about 0.6 µs per sample for a
one-line lag on top of the user's own code, 12× the compiled path's 0.05 µs
(``python benchmarks/bench_callable_plant.py``, 200 000 samples; in a closed loop each sample
adds the controller's compiled calls from Python, a few µs more). For long runs write the fast
path instead: a :class:`Plant` subclass whose ``compiled()`` returns a numba step
(docs/plants.md, "Your plant in 20 lines").

It has no compiled step: :func:`hystnarx.closedloop.closed_loop` needs one, and
:func:`hystnarx.design_loop` runs such plants through a Python loop.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import as_signal, check_scalar
from ..errors import DivergenceError, InputError
from .base import CompiledPlant, Plant

__all__ = ["CallablePlant"]


def _output(value: Any, where: str) -> float:
    try:
        y = float(value)
    except (TypeError, ValueError):
        raise InputError("plant", f"{where} must return a number, got "
                                  f"{type(value).__name__}") from None
    if not math.isfinite(y):
        raise DivergenceError(f"the plant's {where} returned {y}")
    return y


class CallablePlant(Plant):
    """A Python plant object behind the :class:`Plant` interface (slow path).

    Parameters
    ----------
    plant : object
        Has ``reset()`` (returning ``y_0``, or ``None`` for a first output of 0 — then
        ``y_0`` is read as ``output()`` if the object has it) and ``step(u)`` returning the
        output at the next sample instant.
    fs : float
        Sample rate in Hz (default: the object's ``fs`` attribute).
    u_min, u_max : float, optional
        Actuator range (default: the object's ``u_min`` / ``u_max`` or ``input_range``).

    Attributes
    ----------
    plant : object
        The wrapped object.
    """

    def __init__(self, plant: Any, *, fs: float | None = None,
                 u_min: float | None = None, u_max: float | None = None) -> None:
        super().__init__()
        for name in ("reset", "step"):
            if not callable(getattr(plant, name, None)):
                raise InputError("plant", f"needs a {name}() method "
                                          f"({type(plant).__name__} has none)")
        self.plant = plant
        fs = getattr(plant, "fs", None) if fs is None else fs
        if fs is None:
            raise InputError("fs", "is required (the plant object has no fs attribute)")
        self.fs = check_scalar(fs, "fs", positive=True)
        rng = getattr(plant, "input_range", None)
        if u_min is None:
            u_min = getattr(plant, "u_min", None if rng is None else rng[0])
        if u_max is None:
            u_max = getattr(plant, "u_max", None if rng is None else rng[1])
        self.u_min = None if u_min is None else check_scalar(u_min, "u_min")
        self.u_max = None if u_max is None else check_scalar(u_max, "u_max")

    def compiled(self) -> CompiledPlant:
        """Not available: a Python plant has no compiled step."""
        raise InputError("plant", f"{type(self.plant).__name__} is a Python plant with no "
                                  "compiled step; use the slow path (step/simulate, "
                                  "hystnarx.design_loop) or write compiled() (docs/plants.md)")

    def reset(self) -> float:
        """Reset the wrapped plant; return ``y_0``."""
        y0 = self.plant.reset()
        if y0 is None:
            out = getattr(self.plant, "output", None)
            y0 = out() if callable(out) else 0.0
        return _output(y0, "reset()")

    def step(self, u: float) -> float:
        """Hold ``u`` for one sample; return the output at the next sample instant."""
        u = float(u)
        if not math.isfinite(u):
            raise InputError("u", f"must be finite, got {u}")
        return _output(self.plant.step(u), "step()")

    def simulate(self, u: ArrayLike) -> np.ndarray:
        """Simulate from the reset state, one Python call per sample (see module doc)."""
        u = as_signal(u, "u")
        y = np.empty(u.shape[0])
        if u.shape[0] == 0:
            return y
        y[0] = self.reset()
        step = self.plant.step
        for k in range(u.shape[0] - 1):
            y[k + 1] = _output(step(float(u[k])), "step()")
        _output(step(float(u[-1])), "step()")
        return y

    def __repr__(self) -> str:
        return f"CallablePlant({type(self.plant).__name__}, fs={self.fs:g})"
