"""The typed result of :func:`~hystnarx.design.design_loop` and its JSON file."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._fileio import write_versioned_json
from .._validation import as_signal
from ..closedloop import LoopResult
from ..control.loopquality import StepQuality
from ..control.pid import PIDGains
from ..control.tf import TransferFunction
from ..errors import InputError
from ..narx.model import PolynomialNARX

__all__ = ["DesignInputs", "LoopDesign", "LoopVerification", "TuningRecord"]

FILE_FORMAT = "hystnarx-loop-design"
SCHEMA_VERSION = 1
#: Direction memory of the design's inverse (``InverseCompensator(dead_band=…)``): a held
#: input keeps its last direction, so a sign(Δx) model needs no jump at the next small move.
INVERSE_DEAD_BAND = "auto"


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


@dataclass(frozen=True)
class TuningRecord:
    """How the PID was tuned: the goal, the rule and every trial (samples as time unit).

    Attributes
    ----------
    goal : str
        ``"no-overshoot"``, ``"phase-margin"`` or ``"time-constant"``.
    rule : str
        The rule that produced the gains (e.g. ``"SIMC PI, tau_c = 6 samples"``).
    gains : PIDGains
        The chosen gains (sample time: ``ki`` per sample).
    phase_margin, gain_margin, crossover : float
        Margins of the PID on the identified TF (degrees, ratio, rad/sample).
    trials : tuple of (tau_c, reference rate, worst overshoot %, reference acceleration)
        The closed-loop time constants (samples), reference-prefilter rates (output unit
        per sample, inf: none) and accelerations (output unit per sample², inf: none) tried
        on the tuning steps (goal ``no-overshoot``), with the worst overshoot of each.
    target_met : bool
        Whether the goal was met on the tuning steps.
    reference_rate : float
        The reference prefilter's largest change per sample (inf: no prefilter).
    reference_accel : float
        The prefilter's largest change of that change per sample (inf: none;
        :func:`~hystnarx.design.simulate.rate_limited`).
    """

    goal: str
    rule: str
    gains: PIDGains
    phase_margin: float
    gain_margin: float
    crossover: float
    trials: tuple[tuple[float, ...], ...] = field(default=())
    target_met: bool = True
    reference_rate: float = math.inf
    reference_accel: float = math.inf


@dataclass(frozen=True)
class LoopVerification:
    """Closed-loop verification on steps across the range and a sine.

    Attributes
    ----------
    steps : tuple of StepQuality
        One per verification step.
    step_run, sine_run : LoopResult
        The runs (arrays for figures).
    sine_rmse : float
        Tracking RMSE on the sine after the pre-roll (output unit).
    stable : bool
        No divergence and no limit cycle: the ripple after settling stays below
        ``ripple_limit_pct`` of the step size at every step whose level lies outside
        ``no_hold_band``.
    diverged : bool
        A run diverged.
    no_hold_band : (float, float) or None
        Outputs no constant input holds (a slow sweep of the input passes them at the
        plant's own speed, e.g. between the folds of an S-shaped DC curve): a loop holding
        such a level must switch the plant between branches, a limit cycle whatever the
        gains. ``None``: every output in the range is held.
    """

    steps: tuple[StepQuality, ...]
    step_run: LoopResult = field(repr=False)
    sine_run: LoopResult = field(repr=False)
    sine_rmse: float
    stable: bool
    diverged: bool = False
    no_hold_band: tuple[float, float] | None = None

    @property
    def overshoot_pct(self) -> float:
        """Worst overshoot over the steps (%)."""
        return max(s.overshoot_pct for s in self.steps)

    @property
    def sse_pct(self) -> float:
        """Worst steady-state error over the steps (% of the step size)."""
        return max(s.sse_pct for s in self.steps)

    def to_dict(self) -> dict[str, Any]:
        return {"steps": [s.to_dict() for s in self.steps],
                "overshoot_pct": _num(self.overshoot_pct), "sse_pct": _num(self.sse_pct),
                "sine_rmse": _num(self.sine_rmse), "stable": bool(self.stable),
                "diverged": bool(self.diverged),
                "no_hold_band": None if self.no_hold_band is None else
                [float(v) for v in self.no_hold_band]}


@dataclass(frozen=True)
class LoopDesign:
    """Everything :func:`~hystnarx.design.design_loop` found, stage by stage.

    Attributes
    ----------
    structure : str
        ``"series"`` (Fig. 5) or ``"feedforward"``.
    compensated : bool
        Whether the loop has the inverse (``False``: the same procedure without it).
    fs : float
        Sample rate (Hz).
    input_range, output_range : (float, float)
        Actuator range and the reachable output range (from a slow triangle on the plant).
    model : PolynomialNARX or None
        The model the inverse is derived from.
    model_source : str
        Which identification produced it, and its verdict.
    lead : int
        The compensator's look-ahead ``L``: in the series loop the PID output at ``k`` stands
        for the reference at ``k + L``, so the compensated system's TF carries ``L`` samples
        of delay (:func:`~hystnarx.design.loop_input`).
    tf : TransferFunction
        The system the PID is tuned on (samples), with its identification nRMSE ``tf_nrmse``.
    tuning : TuningRecord
    verification : LoopVerification
    baseline : LoopDesign or None
        The same procedure without the inverse (when asked for).
    warnings : tuple of str
    plant_name, plant_params : str or None, dict
        The plant as :func:`hystnarx.plants.make_plant` builds it (name and constructor
        arguments), when known: what a robustness sweep of the design varies
        (:meth:`hystnarx.sweep.LoopSpec.from_design`).
    sign_mode : str
        Sign mode of the NARX inverse (``"consistent"`` / ``"previous"``).
    correction : str
        Feed-forward structure: where the PID's correction enters, ``"input"`` (the plant
        input) or ``"reference"`` (the inverse's reference;
        :func:`~hystnarx.closedloop.closed_loop`'s ``correction``). ``"input"`` otherwise.
    max_overshoot_pct : float
        The overshoot bound of the goal (%), what ``summary()["goal_met"]`` checks.
    runner : object
        What :meth:`track` runs the loop with (not saved).
    timings : dict of str to float
        Wall time (s) of the stages: ``excitation_s``, ``identification_s`` (identification
        for compensation), ``output_range_s``, ``plant_tf_s`` (shared by every variant of a
        :class:`DesignInputs`) and ``design_s`` (this variant's TF, tuning, verification).
    """

    structure: str
    compensated: bool
    fs: float
    input_range: tuple[float, float]
    output_range: tuple[float, float]
    model: PolynomialNARX | None
    model_source: str
    lead: int
    tf: TransferFunction
    tf_nrmse: float
    tuning: TuningRecord
    verification: LoopVerification
    baseline: LoopDesign | None = None
    warnings: tuple[str, ...] = field(default=())
    seed: int = 0
    plant_name: str | None = None
    plant_params: dict[str, Any] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict, compare=False)
    sign_mode: str = "consistent"
    correction: str = "input"
    max_overshoot_pct: float = 5.0
    runner: Any = field(default=None, repr=False, compare=False)

    @property
    def gains(self) -> PIDGains:
        return self.tuning.gains

    @property
    def pid_alone_better(self) -> bool:
        """True when the PID alone (``baseline``) is stable within its overshoot bound and
        tracks the verification sine better than this loop (``False`` without a baseline)."""
        if self.baseline is None:
            return False
        c, b = self.verification, self.baseline.verification
        return bool(b.stable and b.overshoot_pct <= self.baseline.max_overshoot_pct
                    and b.sine_rmse < c.sine_rmse)

    @property
    def dead_band(self) -> float | str:
        """The inverse's direction memory in the designed loop (0.0 without an inverse)."""
        return INVERSE_DEAD_BAND if self.compensated and self.model is not None else 0.0

    @property
    def pid_limits(self) -> tuple[float, float]:
        """Limits of the PID's output in the designed loop (output or input units).

        Without the inverse the PID output is the plant input: ``input_range``. In the
        series loop it is a wanted output: the reachable ``output_range`` widened by 5 % of
        its span on each side, and so in the feed-forward loop with ``correction`` =
        ``"reference"`` (the limits bound the inverse's reference). In the feed-forward
        loop with ``correction="input"`` it corrects the input: ``±`` the input span.
        """
        lo, hi = self.input_range
        if not self.compensated:
            return (float(lo), float(hi))
        if self.structure == "series" or self.correction == "reference":
            y_lo, y_hi = self.output_range
            pad = 0.05 * (y_hi - y_lo)
            return (float(y_lo - pad), float(y_hi + pad))
        return (-float(hi - lo), float(hi - lo))
    def track(self, reference: Any) -> LoopResult:
        """Run the designed loop on a new ``reference`` (the plant, compensator, gains and
        reference prefilter of the design; a fresh compensator and PID from rest).

        Raises
        ------
        InputError
            The design was not made in this process (no plant to run).
        DivergenceError
            The loop diverged.
        """
        if self.runner is None:
            raise InputError("design", "has no plant attached (made elsewhere or loaded)")
        return self.runner.run(as_signal(reference, "reference"), self.gains)

    def summary(self) -> dict[str, Any]:
        """The headline numbers (those of ``hystnarx design --json``)."""
        v = self.verification
        out = {
            "structure": self.structure,
            "compensated": self.compensated,
            "overshoot_pct": _num(v.overshoot_pct),
            "sse_pct": _num(v.sse_pct),
            "ripple_pct": _num(max(s.ripple_pct for s in v.steps)),
            "effort_per_s": _num(float(np.mean([s.effort for s in v.steps]))),
            "tracking_rmse_compensated": _num(v.sine_rmse) if self.compensated else None,
            "tracking_rmse_uncompensated": None if self.compensated else _num(v.sine_rmse),
            "stable": bool(v.stable),
            "goal_met": bool(v.stable and v.overshoot_pct <= self.max_overshoot_pct),
        }
        if self.baseline is not None:
            out["tracking_rmse_uncompensated"] = _num(self.baseline.verification.sine_rmse)
            out["compensation_pays"] = not self.pid_alone_better
            out["uncompensated"] = {k: val for k, val in self.baseline.summary().items()
                                    if k not in ("tracking_rmse_compensated",)}
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary of every intermediate (arrays of the runs left out)."""
        t = self.tuning
        return {
            "summary": self.summary(),
            "structure": self.structure, "compensated": self.compensated, "fs": self.fs,
            "seed": self.seed,
            "input_range": list(self.input_range), "output_range": list(self.output_range),
            "model": None if self.model is None else self.model.to_dict(),
            "model_source": self.model_source, "lead": self.lead,
            "sign_mode": self.sign_mode, "correction": self.correction,
            "max_overshoot_pct": self.max_overshoot_pct,
            "plant_name": self.plant_name,
            "tf": self.tf.to_dict(), "tf_nrmse": _num(self.tf_nrmse),
            "tuning": {"goal": t.goal, "rule": t.rule, "gains": t.gains.to_dict(),
                       "phase_margin": _num(t.phase_margin),
                       "gain_margin": _num(t.gain_margin), "crossover": _num(t.crossover),
                       "trials": [[_num(v) for v in x] for x in t.trials],
                       "target_met": t.target_met,
                       "reference_rate": _num(t.reference_rate),
                       "reference_accel": _num(t.reference_accel)},
            "verification": self.verification.to_dict(),
            "baseline": None if self.baseline is None else self.baseline.to_dict(),
            "warnings": list(self.warnings),
            "timings": {k: float(v) for k, v in self.timings.items()},
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write :meth:`to_dict` as a versioned JSON file, atomically."""
        write_versioned_json(path, file_format=FILE_FORMAT, schema_version=SCHEMA_VERSION,
                             key="design", payload=self.to_dict())


@dataclass(frozen=True)
class DesignInputs:
    """What every loop variant of one plant shares (:func:`~hystnarx.design.prepare_design`).

    Attributes
    ----------
    plant : Plant
        The plant (for recorded data: the identified model standing in for it).
    fs : float
        Sample rate (Hz).
    input_range, output_range : (float, float)
        Actuator range and the reachable output range.
    u_id, y_id : ndarray
        The identification excitation and the plant's response (or the recorded data).
    ident : CompensationModel or None
        Identification for compensation (``None`` when skipped).
    plant_tf : TFIdentificationResult
        The plant's ``u → y`` TF (samples), the one the PID alone and the feed-forward
        structure are tuned on.
    seed : int
    notes : tuple of str
        Warnings every variant inherits.
    timings : dict of str to float
        Wall time (s) of each shared stage.
    wide_ident : CompensationModel or None
        Identification for compensation on the wide-band record
        (:func:`~hystnarx.design.prepare_design`'s ``wide_band``; ``None`` without one).
    """

    plant: Any
    fs: float
    input_range: tuple[float, float]
    output_range: tuple[float, float]
    u_id: np.ndarray = field(repr=False)
    y_id: np.ndarray = field(repr=False)
    ident: Any
    plant_tf: Any
    seed: int = 0
    notes: tuple[str, ...] = field(default=())
    timings: dict[str, float] = field(default_factory=dict, compare=False)
    wide_ident: Any = None
