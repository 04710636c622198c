"""Names and descriptions of the built-in circuit's presets (no numerical code).

:class:`hystnarx.plants.circuit.HystereticCircuit` builds them; the command line offers them
(``hystnarx reproduce --preset``, ``hystnarx plants``). One table, so that a new preset
appears everywhere at once.
"""

from __future__ import annotations

__all__ = ["DEFAULT_PRESET", "PRESETS"]

#: The preset :class:`~hystnarx.plants.circuit.HystereticCircuit` and
#: :func:`~hystnarx.plants.circuit.dc_characteristic` use by default.
DEFAULT_PRESET = "paper-dynamics"

#: Preset name → one-line description.
PRESETS: dict[str, str] = {
    "table1": "Table 1 component values; output stage the series R8-L2-C2 (1.78 kHz, "
    "invisible at 800 Hz)",
    "paper-dynamics": "hysteresis stage as table1; output stage eq. 17 read in sample time "
    "at 800 Hz (~30 Hz, zeta ~0.30, DC gain 0.996)",
    "diode-backlash": "variant: C1 charged through R1 and an anti-parallel Schottky pair "
    "(0.3 V dead band, a play operator) instead of the NIC; output stage as paper-dynamics",
}
