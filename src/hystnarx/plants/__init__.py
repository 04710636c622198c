"""Simulated plants sharing the :class:`~hystnarx.plants.base.Plant` interface.

* :class:`HystereticCircuit` — the paper's electronic circuit (reconstruction, two presets, and
  the ``diode-backlash`` variant);
* :class:`DAQ` — 16-bit DAC/ADC quantisation and seeded measurement noise around any plant;
* :class:`BoucWen` — the Bouc–Wen hysteretic benchmark system;
* :class:`PrandtlIshlinskii` — weighted play operators followed by a second-order lag;
* :class:`BoucWenActuator` — a piezo-like actuator, Bouc–Wen hysteresis driven by the input;
* :class:`Backlash` — a backlash followed by a first-order lag.

The last three accept a :class:`Drift` schedule of their hysteresis width and gain.
:func:`available_plants` lists them for the command line (``hystnarx plants``);
:func:`make_plant` builds one by name.
"""

from __future__ import annotations

from typing import Any

from ..errors import InputError
from .backlash import Backlash
from .base import CompiledPlant, Plant
from .boucwen import BoucWen, simulate_benchmark
from .boucwen_actuator import BoucWenActuator
from .circuit import PRESETS, CircuitParameters, HystereticCircuit, dc_characteristic
from .daq import DAQ
from .drift import Drift
from .prandtl_ishlinskii import PrandtlIshlinskii

_ZOO = {
    "prandtl-ishlinskii": (PrandtlIshlinskii,
                           "Prandtl–Ishlinskii (10 plays) + 2nd-order lag (5 Hz), ±5 V, 800 Hz"),
    "bouc-wen-actuator": (BoucWenActuator,
                          "piezo-like Bouc–Wen actuator (120 Hz resonance), 0–100 V → µm, 1 kHz"),
    "backlash": (Backlash, "backlash (b = 0.6 V) + 1st-order lag (50 ms), ±5 V, 800 Hz"),
}


def available_plants() -> dict[str, str]:
    """Built-in plants and presets, name → one-line description."""
    out = {f"circuit:{name}": text for name, text in PRESETS.items()}
    out["boucwen"] = "Bouc–Wen hysteretic benchmark (Noël & Schoukens 2016), 750 Hz"
    out.update({name: text for name, (_, text) in _ZOO.items()})
    return out


def make_plant(name: str, **kwargs: Any) -> Plant:
    """Build the plant called ``name`` (a key of :func:`available_plants`).

    Keyword arguments go to the plant's constructor, e.g.
    ``make_plant("backlash", half_width=0.3, drift=Drift(width_scale_end=1.2))``;
    ``"circuit:PRESET"`` builds :class:`HystereticCircuit` with that preset.
    """
    if not isinstance(name, str) or name not in available_plants():
        raise InputError("name", f"must be one of {', '.join(map(repr, available_plants()))};"
                                 f" got {name!r}")
    if name.startswith("circuit:"):
        return HystereticCircuit(preset=name.split(":", 1)[1], **kwargs)
    if name == "boucwen":
        return BoucWen(**kwargs)
    return _ZOO[name][0](**kwargs)


__all__ = [
    "DAQ",
    "PRESETS",
    "Backlash",
    "BoucWen",
    "BoucWenActuator",
    "CircuitParameters",
    "CompiledPlant",
    "Drift",
    "HystereticCircuit",
    "Plant",
    "PrandtlIshlinskii",
    "available_plants",
    "dc_characteristic",
    "make_plant",
    "simulate_benchmark",
]
