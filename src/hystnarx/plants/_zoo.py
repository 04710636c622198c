"""What the zoo plants (Prandtl–Ishlinskii, Bouc–Wen actuator, backlash) share.

Each is a :class:`~hystnarx.plants.base.Plant` with a compiled step whose state starts with
the sample counter (read by the :class:`~hystnarx.plants.drift.Drift` schedule), a
suggested actuator range ``[u_min, u_max]`` and the output range reachable in steady state
with inputs in that range (:attr:`ZooPlant.output_range`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._validation import as_signal, check_scalar
from ..errors import DivergenceError, InputError
from .base import Plant, _simulate_compiled
from .drift import Drift, check_drift


class ZooPlant(Plant):
    """Base of the zoo plants: input range, drift schedule, divergence check.

    Attributes
    ----------
    u_min, u_max : float
        Suggested actuator range (in :attr:`input_unit`).
    fs : float
        Sample rate in Hz.
    drift : Drift
        Parameter schedule (no drift by default).
    input_unit, output_unit : str
        Units of ``u`` and ``y``.
    """

    input_unit = "V"
    output_unit = "V"

    def _init_common(self, u_min: float, u_max: float, fs: float, drift: Drift | None) -> None:
        super().__init__()
        self.u_min = check_scalar(u_min, "u_min")
        self.u_max = check_scalar(u_max, "u_max")
        if not self.u_max > self.u_min:
            raise InputError("u_max", f"must exceed u_min = {self.u_min:g}, got {self.u_max:g}")
        self.fs = check_scalar(fs, "fs", positive=True)
        self.drift = check_drift(drift)

    @property
    def input_range(self) -> tuple[float, float]:
        """``(u_min, u_max)``, the suggested actuator range."""
        return (self.u_min, self.u_max)

    @property
    def output_range(self) -> tuple[float, float]:
        """Steady-state output reachable with inputs in range, without drift.

        ``(y at u_min after u_max, y at u_max after u_min)``: the ends of the major loop.
        """
        u = np.array([self.u_max, self.u_min, self.u_max])
        y = self.static_output(u)
        return (float(y[1]), float(y[2]))

    def static_output(self, u: ArrayLike) -> np.ndarray:
        """Steady-state output for a quasi-static input sequence ``u`` from rest (no drift).

        The rate-independent hysteresis followed by the DC gain of the lag: the output the
        plant settles to if each ``u[k]`` were held long enough.
        """
        raise NotImplementedError

    def _checked(self, y: np.ndarray) -> np.ndarray:
        bad = ~np.isfinite(y)
        if bad.any():
            i = int(np.argmax(bad))
            raise DivergenceError(f"{type(self).__name__} output is not finite at sample {i}", i)
        return y

    def step(self, u: float) -> float:
        """Hold ``u`` for one sample period; return the output at the next sample instant."""
        y = super().step(u)
        self._checked(np.array([y]))
        return y

    def simulate(self, u: ArrayLike) -> np.ndarray:
        """Simulate from rest; ``y[0]`` is the rest output (see :mod:`hystnarx.plants.base`)."""
        u = as_signal(u, "u")
        c = self.compiled()
        return self._checked(_simulate_compiled(c.step, c.params, c.state, float(c.y0), u))
