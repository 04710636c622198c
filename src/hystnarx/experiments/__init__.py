"""The paper end to end on the built-in circuit: ``hystnarx reproduce``.

:func:`reproduce` runs every step of Pereira et al. (2019) on the simulated circuit and writes a
report that puts our numbers beside the paper's. Each stage is a function returning a frozen
record, gathered in one :class:`ReproduceResult` from which ``metrics.json``
(:func:`metrics_of`, keys in :data:`METRIC_KEYS`), the figures and the report are written:

1. :func:`acquire` → :class:`Acquisition`: excitation (filtered noise, 800 Hz) through a
   16-bit DAQ;
2. :func:`identify_candidates` → :class:`Identification`: NARX models with the paper's
   clusters (eq. 13's structure) and by automatic structure selection, typed by ``kind``;
   free-run validation (eq. 8) beside the paper's 0.1263 (Fig. 6), and eq. 13's
   coefficients beside the paper structure's fitted to the preset;
3. :func:`analyse_bounding` → :class:`Bounding`: bounding structure, the Lemma 7 verdict and
   the stability intervals (eq. 15);
4. :func:`compensate` → :class:`Compensation`: the analytical inverse derived from the model,
   compensated in both sign modes (Fig. 7);
5. :func:`identify_compensated_system` → :class:`CompensatedTF`: a transfer function of the
   compensated system, the loop's delay inside, beside eq. 17;
6. :func:`run_table2` → :class:`Table2Steps`: PID by the margin-based tuner and by a
   heuristic rule; steps and Table 2 (Fig. 8–9);
7. :func:`run_tracking` → :class:`Tracking`: the two references of Fig. 10;
8. :func:`hystnarx.design.stage.design_stage` → :class:`~hystnarx.design.stage.DesignStage`:
   :func:`hystnarx.design_loop` on the circuit, judged per step.

The same seed gives an identical ``metrics.json``.
"""

from ..paper_structure import PAPER_CLUSTERS
from .acquisition import Acquisition, acquire, make_plant
from .bounding import Bounding, analyse_bounding
from .compensation import (
    CompensatedTF,
    Compensation,
    CompensationRun,
    TunedTF,
    compensate,
    identify_compensated_system,
    identify_compensated_tf,
    tune_margin_based,
)
from .config import PAPER, PREROLL_S, STEP_LEVELS, ReproduceConfig
from .identification import Candidate, Identification, identify_candidates
from .metrics import METRIC_KEYS, metrics_of
from .pipeline import reproduce, run
from .reporting import build_report, summary_table
from .result import ReproduceResult
from .table2 import HEURISTIC_TAU_C, StepMetrics, Table2Row, Table2Steps, run_table2
from .tracking import Tracking, TrackingRun, output_gap, run_tracking

__all__ = [
    "HEURISTIC_TAU_C",
    "METRIC_KEYS",
    "PAPER",
    "PAPER_CLUSTERS",
    "PREROLL_S",
    "STEP_LEVELS",
    "Acquisition",
    "Bounding",
    "Candidate",
    "CompensatedTF",
    "Compensation",
    "CompensationRun",
    "Identification",
    "ReproduceConfig",
    "ReproduceResult",
    "StepMetrics",
    "Table2Row",
    "Table2Steps",
    "Tracking",
    "TrackingRun",
    "TunedTF",
    "acquire",
    "analyse_bounding",
    "build_report",
    "compensate",
    "identify_candidates",
    "identify_compensated_system",
    "identify_compensated_tf",
    "make_plant",
    "metrics_of",
    "output_gap",
    "reproduce",
    "run",
    "run_table2",
    "run_tracking",
    "summary_table",
    "tune_margin_based",
]
