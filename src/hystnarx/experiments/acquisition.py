"""Stage 1 of ``hystnarx reproduce``: excitation and acquisition through the DAQ."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..plants.circuit import HystereticCircuit
from ..plants.daq import DAQ
from ..signals import filtered_noise
from .config import ReproduceConfig

__all__ = ["Acquisition", "acquire", "make_plant"]


def make_plant(cfg: ReproduceConfig, seed_offset: int = 0) -> DAQ:
    """The circuit behind the 16-bit DAQ with seeded measurement noise.

    Every stage draws a fresh plant with its own offset (seed ``1000 seed + offset``), so
    that the measurement noise of one stage does not depend on another stage's length.
    """
    circuit = HystereticCircuit(preset=cfg.preset, fs=cfg.fs)
    return DAQ(
        circuit,
        noise_rms=cfg.noise_rms,
        seed=cfg.seed * 1000 + seed_offset,
        input_range=(-cfg.u_limit, cfg.u_limit),
    )


@dataclass(frozen=True, eq=False)
class Acquisition:
    """Identification and validation records (input u and measured output y, in V)."""

    u_id: np.ndarray
    y_id: np.ndarray
    u_val: np.ndarray
    y_val: np.ndarray

    def __getitem__(self, key: str) -> np.ndarray:
        """``acquisition["u_id"]``: the record by its former dictionary key."""
        if key not in ("u_id", "y_id", "u_val", "y_val"):
            raise KeyError(key)
        return getattr(self, key)


def acquire(cfg: ReproduceConfig) -> Acquisition:
    """Identification and validation records: filtered noise (6 Hz cut-off, RMS
    ``input_rms``, seeds ``1000 seed + 1`` and ``+ 2``) through the DAQ, clipped to
    ``±u_limit``."""
    out = {}
    for name, seconds, offset in (("id", cfg.identification_s, 1), ("val", cfg.validation_s, 2)):
        u = filtered_noise(
            cfg.samples(seconds),
            fs=cfg.fs,
            cutoff=6.0,
            rms=cfg.input_rms,
            seed=cfg.seed * 1000 + offset,
        )
        u = np.clip(u, -cfg.u_limit, cfg.u_limit)
        out[f"u_{name}"] = u
        out[f"y_{name}"] = make_plant(cfg, offset).simulate(u)
    return Acquisition(**out)
