"""Stage 7 of ``hystnarx reproduce``: tracking the two references of Fig. 10."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..closedloop import LoopResult, closed_loop
from ..control import PIDGains
from ..narx.model import PolynomialNARX
from ..plants.circuit import HystereticCircuit, dc_characteristic
from ..signals import paper_reference
from .acquisition import make_plant
from .compensation import compensator
from .config import PREROLL_S, ReproduceConfig
from .table2 import loop_pid

__all__ = ["Tracking", "TrackingRun", "output_gap", "run_tracking"]

#: The references of Fig. 10 (:func:`hystnarx.signals.paper_reference`).
REFERENCES = ("sine", "multi")


def output_gap(cfg: ReproduceConfig) -> tuple[float, float] | None:
    """The band of outputs (V) with no stable equilibrium: between the folds of the
    circuit's S-shaped DC curve, times the output stage's DC gain (``None``: no folds)."""
    circuit = HystereticCircuit(preset=cfg.preset, fs=cfg.fs)
    folds = dc_characteristic(circuit.params).fold_v
    if len(folds) < 2:
        return None
    gain = circuit.params.output_dc_gain
    return float(min(folds) * gain), float(max(folds) * gain)


@dataclass(frozen=True, eq=False)
class TrackingRun:
    """One Fig. 10 reference: the run (with its pre-roll), RMSE after the pre-roll and
    RMSE over the reference values outside :func:`output_gap` (V)."""

    reference: str
    loop: LoopResult
    rmse: float
    rmse_reachable: float


@dataclass(frozen=True, eq=False)
class Tracking:
    """Both Fig. 10 references tracked by the margin-tuned PID with the inverse."""

    runs: tuple[TrackingRun, ...]
    output_gap: tuple[float, float] | None

    def run(self, reference: str) -> TrackingRun:
        return next(r for r in self.runs if r.reference == reference)


def run_tracking(cfg: ReproduceConfig, model: PolynomialNARX, gains: PIDGains) -> Tracking:
    """Track each reference after a pre-roll holding its first value (scored afterwards),
    so that the loop has settled from rest before the reference moves."""
    gap = output_gap(cfg)
    skip = cfg.samples(PREROLL_S)
    runs = []
    for which in REFERENCES:
        ref0 = paper_reference(which, duration=cfg.tracking_s, fs=cfg.fs)
        ref = np.concatenate([np.full(skip, ref0[0]), ref0])
        run = closed_loop(
            make_plant(cfg, 8),
            ref,
            pid=loop_pid(gains, cfg),
            compensator=compensator(model, cfg),
            u_min=-cfg.u_limit,
            u_max=cfg.u_limit,
        )
        err = run.y - ref
        reach = np.ones_like(ref, dtype=bool)
        if gap is not None:
            reach = (ref < gap[0]) | (ref > gap[1])
        reach[:skip] = False
        runs.append(TrackingRun(
            which, run, float(np.sqrt(np.mean(err[skip:] ** 2))),
            float(np.sqrt(np.mean(err[reach] ** 2))) if reach.any() else float("nan")))
    return Tracking(tuple(runs), gap)
