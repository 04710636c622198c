"""The configuration of ``hystnarx reproduce`` and the paper's numbers it is compared with."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from .._validation import check_choice, check_scalar
from ..errors import InputError
from ..paper_structure import PAPER_VALIDATION_NRMSE
from ..plants.circuit import PRESETS

__all__ = ["PAPER", "PREROLL_S", "STEP_LEVELS", "ReproduceConfig"]

#: The paper's numbers (Pereira et al. 2019: eq. 13, eq. 15, eq. 17, Table 2, Fig. 10).
PAPER = {
    "narx_validation_nrmse": PAPER_VALIDATION_NRMSE,
    "tf_validation_nrmse": 0.0390,
    "tf": {"num": [0.01592, 0.05524], "den": [1.0, 0.142, 0.05544], "time_unit": "samples"},
    "stability_interval": {"loading": [-1.8687, 4.1498], "unloading": [-6.3402, 2.8551]},
    "tracking_rmse": {"sine": 0.01, "multi": 0.04},
    "table2": {
        "software, compensated": {
            "kp": 3.27,
            "ki": 0.35,
            "kd": 7.69,
            "rise_2v": 0.030,
            "rise_mean": 0.029,
            "settling_2v": 0.100,
            "settling_mean": 0.104,
            "sse_2v": 0.05,
            "sse_mean": 0.05,
        },
        "heuristic, compensated": {
            "kp": 2.23,
            "ki": 0.14,
            "kd": 4.25,
            "rise_2v": 0.330,
            "rise_mean": 0.339,
            "settling_2v": 0.359,
            "settling_mean": 0.366,
            "sse_2v": 0.16,
            "sse_mean": 0.15,
        },
        "heuristic, no compensation": {
            "kp": 2.23,
            "ki": 0.14,
            "kd": 4.25,
            "rise_2v": 0.690,
            "rise_mean": 0.682,
            "settling_2v": 0.740,
            "settling_mean": 0.742,
            "sse_2v": 3.82,
            "sse_mean": 3.51,
        },
    },
}

#: Default step levels (V) per preset (see :meth:`ReproduceConfig.resolved`).
STEP_LEVELS = {
    "paper-dynamics": (2.0, -2.0, 1.0, 3.0, -1.0, 0.5),
    "table1": (2.0, -2.0, 3.0, -3.0, 2.5, 4.0),
}

#: Settling time given to the loop at the reference's first value before tracking, in s.
PREROLL_S = 0.5


@dataclass(frozen=True)
class ReproduceConfig:
    """Settings of :func:`~hystnarx.experiments.reproduce` (durations in s, amplitudes in V)."""

    preset: str = "paper-dynamics"
    seed: int = 0
    fs: float = 800.0
    identification_s: float = 30.0
    validation_s: float = 10.0
    input_rms: float = 2.0
    noise_rms: float = 1e-3
    tf_identification_s: float = 20.0
    step_levels: tuple[float, ...] | None = None
    step_hold_s: float = 1.0
    tracking_s: float = 2.0
    u_limit: float = 10.0
    design_wide_band: bool = True

    @classmethod
    def quick(cls, **changes: Any) -> ReproduceConfig:
        """A short configuration for tests (a few seconds of signal per stage; the loop
        design on one identification record, ``design_wide_band=False``)."""
        base = dict(
            identification_s=8.0,
            validation_s=4.0,
            tf_identification_s=6.0,
            step_hold_s=0.5,
            tracking_s=1.0,
            design_wide_band=False,
        )
        base.update(changes)
        return cls(**base)

    def resolved(self) -> ReproduceConfig:
        """The configuration with preset-dependent defaults filled in.

        Default steps: with ``paper-dynamics`` they cross and end inside the band of outputs
        without a stable equilibrium (±1 V, 0.5 V), which the compensated loop holds by
        switching filtered by the output stage; ``table1`` has no such filter, so its steps
        stay outside the band.
        """
        if self.step_levels is not None:
            return self
        levels = STEP_LEVELS.get(self.preset, STEP_LEVELS["paper-dynamics"])
        return dataclasses.replace(self, step_levels=levels)

    def validate(self) -> None:
        """Raise :class:`~hystnarx.errors.InputError` naming the first bad field."""
        check_choice(self.preset, "preset", tuple(PRESETS))
        for name in (
            "fs",
            "identification_s",
            "validation_s",
            "input_rms",
            "tf_identification_s",
            "step_hold_s",
            "tracking_s",
            "u_limit",
        ):
            check_scalar(getattr(self, name), name, positive=True)
        check_scalar(self.noise_rms, "noise_rms", nonnegative=True)
        check_scalar(self.seed, "seed", integer=True, nonnegative=True)
        if not self.step_levels:
            raise InputError("step_levels", "needs at least one level")
        if not isinstance(self.design_wide_band, bool):
            raise InputError("design_wide_band", f"must be True or False, got "
                                                  f"{self.design_wide_band!r}")

    def samples(self, seconds: float) -> int:
        """``seconds`` at the configured sample rate, in samples."""
        return round(seconds * self.fs)
