"""Simulated plants sharing the :class:`~hystnarx.plants.base.Plant` interface.

* :class:`HystereticCircuit` — the paper's electronic circuit (reconstruction, two presets, and
  the ``diode-backlash`` variant);
* :class:`DAQ` — 16-bit DAC/ADC quantisation and seeded measurement noise around any plant;
* :class:`BoucWen` — the Bouc–Wen hysteretic benchmark system.

:func:`available_plants` lists them for the command line (``hystnarx plants``).
"""

from __future__ import annotations

from .base import CompiledPlant, Plant
from .boucwen import BoucWen, simulate_benchmark
from .circuit import PRESETS, CircuitParameters, HystereticCircuit, dc_characteristic
from .daq import DAQ


def available_plants() -> dict[str, str]:
    """Built-in plants and presets, name → one-line description."""
    out = {f"circuit:{name}": text for name, text in PRESETS.items()}
    out["boucwen"] = "Bouc–Wen hysteretic benchmark (Noël & Schoukens 2016), 750 Hz"
    return out


__all__ = [
    "DAQ",
    "PRESETS",
    "BoucWen",
    "CircuitParameters",
    "CompiledPlant",
    "HystereticCircuit",
    "Plant",
    "available_plants",
    "dc_characteristic",
    "simulate_benchmark",
]
