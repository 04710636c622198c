"""The typed result of one ``hystnarx reproduce`` run: every stage's record in one object."""

from __future__ import annotations

from dataclasses import dataclass

from ..design.stage import DesignStage
from .acquisition import Acquisition
from .bounding import Bounding
from .compensation import CompensatedTF, Compensation
from .config import ReproduceConfig
from .identification import Identification
from .table2 import Table2Steps
from .tracking import Tracking

__all__ = ["ReproduceResult"]


@dataclass(frozen=True, eq=False)
class ReproduceResult:
    """What :func:`~hystnarx.experiments.run` found, stage by stage.

    ``metrics.json`` (:func:`~hystnarx.experiments.metrics_of`), the figures and the HTML
    report are all written from this object.

    Attributes
    ----------
    config : ReproduceConfig
        The configuration with its preset defaults resolved.
    acquisition : Acquisition
        Identification and validation records (stage 1).
    identification : Identification
        The NARX candidates and the selected model (stage 2, Fig. 6).
    bounding : Bounding
        Bounding structure, eq. 15 intervals and Lemma 7 (stage 3).
    compensation : Compensation
        Inverse law and open-loop compensation (stage 4, Fig. 7).
    compensated_tf : CompensatedTF
        The compensated system's TF and the margin-based PID (stage 5, eq. 17).
    table2 : Table2Steps
        The three loops of Table 2 (stage 6, Fig. 8–9).
    tracking : Tracking
        The Fig. 10 references (stage 7).
    design : DesignStage
        :func:`hystnarx.design_loop` on the circuit, judged per step (stage 8).
    """

    config: ReproduceConfig
    acquisition: Acquisition
    identification: Identification
    bounding: Bounding
    compensation: Compensation
    compensated_tf: CompensatedTF
    table2: Table2Steps
    tracking: Tracking
    design: DesignStage
