"""Deprecated: a loop designed for a plant — use :func:`hystnarx.design.design_loop`.

:func:`design_loop_for` was what ``hystnarx loop`` used when given neither a model nor
gains: a model identified on the plant and a PID tuned at 60° phase margin on the
compensated system's transfer function. On the built-in circuit that loop overshot the
default 2 V step by about 69 %. ``hystnarx loop`` now designs its default loop with
:func:`~hystnarx.design.design_loop` (goal ``"no-overshoot"``, ≤ 5 %, verified on steps
across the range), and :func:`design_loop_for` is a thin wrapper over it kept so that old
imports keep working; it warns with :class:`DeprecationWarning`.
"""

from __future__ import annotations

import warnings
from typing import Any

from .design import LoopDesign, design_loop
from .errors import InputError
from .plants.base import Plant

__all__ = ["LoopDesign", "describe", "design_loop_for"]


def design_loop_for(
    plant: Plant, *, u_min: float = -10.0, u_max: float = 10.0, seed: int = 0
) -> LoopDesign:
    """Deprecated: ``design_loop(plant, u_min=…, u_max=…, seed=…,
    compare_uncompensated=False)``.

    Parameters
    ----------
    plant : Plant
        Any simulated plant.
    u_min, u_max : float
        Actuator range.
    seed : int
        Seed of every excitation.

    Returns
    -------
    LoopDesign
        The :class:`hystnarx.design.LoopDesign` (``.model``, ``.gains``, ``.tf`` as before;
        the verification in ``.verification``).
    """
    warnings.warn("hystnarx.loop_design.design_loop_for is deprecated; use "
                  "hystnarx.design_loop(plant, compare_uncompensated=False)",
                  DeprecationWarning, stacklevel=2)
    if not isinstance(plant, Plant):
        raise InputError("plant", f"must be a Plant, got {type(plant).__name__}")
    return design_loop(plant, u_min=u_min, u_max=u_max, seed=seed,
                       compare_uncompensated=False)


def describe(design: LoopDesign) -> dict[str, Any]:
    """Plain-JSON summary of a design: model, gains, tuning goal and verification."""
    if not isinstance(design, LoopDesign):
        raise InputError("design", f"must be a LoopDesign, got {type(design).__name__}")
    t = design.tuning
    return {
        "model": None if design.model is None else design.model.equation(),
        "model_source": design.model_source,
        "gains": design.gains.to_dict(),
        "goal": t.goal, "rule": t.rule, "target_met": bool(t.target_met),
        "reference_rate": None if t.reference_rate == float("inf") else t.reference_rate,
        "reference_accel": None if t.reference_accel == float("inf") else t.reference_accel,
        "lead": design.lead,
        "output_range": list(design.output_range),
        "verification": design.summary(),
        "warnings": list(design.warnings),
    }
