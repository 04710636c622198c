"""A loop designed for a given plant: model identified on it, PID tuned on that model.

What ``hystnarx loop`` uses when it is given neither a model nor gains, so that its defaults
belong together (a model of the plant in the loop, gains tuned for that model) instead of the
paper's eq. 13 — identified on the paper's own circuit — with gains chosen for ours, which
limit-cycles. The stages are those of ``hystnarx reproduce`` (:mod:`hystnarx.experiments`),
on any plant:

1. excitation: filtered noise (6 Hz cut-off, RMS 2 in input units, clipped to the actuator
   range), 30 s for identification and 10 s for validation (fresh seeds), measured with
   1 mV of seeded Gaussian noise;
2. models: the candidates of :func:`hystnarx.experiments.identify_candidates` (the paper's
   clusters by least squares and refined; two FROLS selections); the one with the best
   free-run validation nRMSE (eq. 8) among those that can be inverted is kept;
3. the compensated system (inverse of that model, eq. 16, then the plant) driven by
   ``3 + filtered noise`` (40 Hz, RMS 0.5) for 20 s, identified as a transfer function with
   the loop's delay of ``lead`` samples (eq. 17's form first, then simpler ones);
4. gains: :func:`~hystnarx.control.tuning.tune_pid` at 60° phase margin (PIDF, else PID,
   else PI), in sample time.

Everything is seeded; the same plant and seed give the same design.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import check_scalar, make_rng
from .control.pid import PIDGains
from .control.tf import TransferFunction
from .design import loop_input
from .errors import ConvergenceError, InputError, NotInvertibleError
from .experiments import Acquisition, identify_candidates, identify_compensated_tf
from .inverse import InverseCompensator
from .narx.model import PolynomialNARX
from .plants.base import Plant
from .signals import filtered_noise

__all__ = ["LoopDesign", "describe", "design_loop_for"]


@dataclass
class LoopDesign:
    """A model and PID gains designed for one plant (:func:`design_loop_for`).

    Attributes
    ----------
    model : PolynomialNARX
        The compensation model identified on the plant.
    model_name : str
        Which candidate structure it is.
    validation_nrmse : float
        Its free-run nRMSE on the validation record (eq. 8).
    tf : TransferFunction
        The compensated system's transfer function (sample time).
    gains : PIDGains
        The tuned gains (sample time).
    """

    model: PolynomialNARX
    model_name: str
    validation_nrmse: float
    tf: TransferFunction
    gains: PIDGains


def _record(plant: Plant, u: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return plant.simulate(u) + 1e-3 * rng.standard_normal(u.shape[0])


def design_loop_for(
    plant: Plant, *, u_min: float = -10.0, u_max: float = 10.0, seed: int = 0
) -> LoopDesign:
    """Identify a compensation model on ``plant`` and tune a PID for it (module docstring).

    Parameters
    ----------
    plant : Plant
        Any simulated plant.
    u_min, u_max : float
        Actuator range: the excitation is clipped to it and the compensator limited by it.
    seed : int
        Seed of excitations and measurement noise.

    Returns
    -------
    LoopDesign

    Raises
    ------
    ConvergenceError
        No candidate model can be simulated, or no transfer function of the compensated
        system admits a stable design.
    """
    if not isinstance(plant, Plant):
        raise InputError("plant", f"must be a Plant, got {type(plant).__name__}")
    u_min = check_scalar(u_min, "u_min")
    u_max = check_scalar(u_max, "u_max")
    rng = make_rng(seed)
    fs = float(plant.fs)
    data: dict[str, np.ndarray] = {}
    for name, seconds, offset in (("id", 30.0, 1), ("val", 10.0, 2)):
        u = filtered_noise(round(seconds * fs), fs=fs, cutoff=6.0, rms=2.0,
                           seed=seed * 1000 + offset)
        data[f"u_{name}"] = np.clip(u, u_min, u_max)
        data[f"y_{name}"] = _record(plant, data[f"u_{name}"], rng)
    ident = identify_candidates(Acquisition(**data))
    finite = [c for c in ident.candidates if np.isfinite(c.nrmse)]
    if not finite:
        raise ConvergenceError("no candidate model of the plant can be simulated")
    comp = best = model = None
    for best in sorted(finite, key=lambda c: c.nrmse):  # the best invertible one
        model = best.model
        try:
            comp = InverseCompensator(model, u_min=u_min, u_max=u_max)
            break
        except NotInvertibleError:
            continue
    if comp is None:
        raise ConvergenceError("no candidate model of the plant can be inverted (eq. 16)")
    lead = comp.lead
    r = 3.0 + filtered_noise(round(20.0 * fs), fs=fs, cutoff=40.0, rms=0.5,
                             seed=seed * 1000 + 5)
    y = _record(plant, comp.compensate(r), rng)
    # the PID output the loop feeds stands for the reference `lead` samples ahead
    fit = identify_compensated_tf(loop_input(r, lead), y, fs=fs, lead=lead)
    return LoopDesign(model, best.name, float(best.nrmse), fit.tf, fit.gains)


def describe(design: LoopDesign) -> dict[str, Any]:
    """Plain-JSON summary of a design (for reports and ``--json``)."""
    g = design.gains
    return {"model": design.model_name, "validation_nrmse": design.validation_nrmse,
            "gains": {"kp": g.kp, "ki": g.ki, "kd": g.kd, "tf": g.tf, "time_unit": g.time_unit}}
