"""Stages 4–5 of ``hystnarx reproduce``: the inverse (eq. 16, Fig. 7) and the transfer
function of the compensated system (eq. 17).

The compensated system is identified as the loop sees it: the PID output at sample k stands
for the reference ``lead`` samples ahead (:func:`hystnarx.design.loop_input`), so the TF is
fitted from that shifted signal to the output with the delay of ``lead`` samples held fixed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control import PIDGains, identify_tf, tune_pid, validate_tf
from ..control.tf import TransferFunction
from ..control.tuning import TuningInfo
from ..design import loop_input
from ..errors import ConvergenceError, HystnarxError, InputError
from ..inverse import InverseCompensator, InverseLaw, derive_inverse
from ..narx.model import PolynomialNARX
from ..signals import filtered_noise, triangle
from .acquisition import Acquisition, make_plant
from .config import PREROLL_S, ReproduceConfig
from .identification import Identification

__all__ = [
    "CompensatedTF",
    "Compensation",
    "CompensationRun",
    "TunedTF",
    "compensate",
    "compensator",
    "identify_compensated_system",
    "identify_compensated_tf",
    "tune_margin_based",
]

SIGN_MODES = ("consistent", "previous")


def compensator(model: PolynomialNARX, cfg: ReproduceConfig,
                mode: str = "consistent") -> InverseCompensator:
    """The inverse of ``model`` limited to the DAQ's range ``±u_limit``."""
    return InverseCompensator(model, sign_mode=mode, u_min=-cfg.u_limit, u_max=cfg.u_limit)


@dataclass(frozen=True, eq=False)
class CompensationRun:
    """Inverse + circuit in open loop, one sign mode: input, output (after the pre-roll)
    and the tracking RMSE (V)."""

    mode: str
    u: np.ndarray
    y: np.ndarray
    rmse: float


@dataclass(frozen=True, eq=False)
class Compensation:
    """The inverse law and the open-loop compensation of a 3 ± 1 V, 1 Hz sine (Fig. 7).

    Attributes
    ----------
    law : InverseLaw
        Eq. 16 derived from the selected model.
    reference : ndarray
        The sine after the pre-roll (V).
    runs : tuple of CompensationRun
        With the selected model, one per sign mode.
    paper_structure_name : str
        The paper-structure candidate also tried (the sign modes differ only where
        sign(Δx1) enters at the solved lag, as in eq. 13's structure).
    paper_structure_rmse : dict
        Sign mode → its open-loop RMSE (V).
    open_u, open_y : ndarray
        The circuit driven directly by a 1 Hz triangle: the hysteresis to compensate.
    """

    law: InverseLaw
    reference: np.ndarray
    runs: tuple[CompensationRun, ...]
    paper_structure_name: str
    paper_structure_rmse: dict[str, float]
    open_u: np.ndarray
    open_y: np.ndarray

    def run(self, mode: str) -> CompensationRun:
        """The run of one sign mode."""
        return next(r for r in self.runs if r.mode == mode)


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def compensate(cfg: ReproduceConfig, data: Acquisition, ident: Identification) -> Compensation:
    """Derive the inverse of the selected model and compensate the circuit in open loop."""
    plant = make_plant(cfg, 3)
    pre = cfg.samples(PREROLL_S)
    t = np.arange(cfg.samples(3.0)) / cfg.fs
    r = np.concatenate([np.full(pre, 3.0), 3.0 + 1.0 * np.sin(2 * np.pi * 1.0 * t)])
    model = ident.selected.model
    runs = []
    for mode in SIGN_MODES:
        u = compensator(model, cfg, mode).compensate(r)
        y = plant.simulate(u)
        runs.append(CompensationRun(mode, u[pre:], y[pre:], _rmse(y[pre:], r[pre:])))
    paper = ident.best_paper_structure
    paper_rmse = {}
    for mode in SIGN_MODES:
        y = plant.simulate(compensator(paper.model, cfg, mode).compensate(r))
        paper_rmse[mode] = _rmse(y[pre:], r[pre:])
    lo, hi = np.percentile(data.u_id, [2, 98])
    tri = triangle(fs=cfg.fs, duration=3.0, frequency=1.0, amplitude=float(max(abs(lo), hi)))
    return Compensation(derive_inverse(model, 1), r[pre:], tuple(runs), paper.name, paper_rmse,
                        tri, plant.simulate(tri))


# --------------------------------------------------------------- the compensated system's TF


@dataclass(frozen=True, eq=False)
class TunedTF:
    """A transfer function of the compensated system and the margin-based PID on it.

    Attributes
    ----------
    tf : TransferFunction
        Time unit samples, with the loop's delay.
    form : str
        Which of the tried forms was kept (order, output or equation error).
    nrmse : float
        Its fit nRMSE on the identification record.
    gains : PIDGains
        :func:`~hystnarx.control.tune_pid` at 60° phase margin (PIDF, else PID, else PI).
    tuning : TuningInfo
        The tuner's crossover and achieved margins.
    """

    tf: TransferFunction
    form: str
    nrmse: float
    gains: PIDGains
    tuning: TuningInfo


def tune_margin_based(tf: TransferFunction) -> tuple[PIDGains, TuningInfo]:
    """:func:`~hystnarx.control.tune_pid` at 60° phase margin: PIDF, else PID, else PI."""
    for controller in ("PIDF", "PID", "PI"):
        try:
            return tune_pid(tf, controller=controller, phase_margin=60.0)
        except (ConvergenceError, InputError):
            continue
    raise ConvergenceError("the margin-based tuner found no PID, PIDF or PI design")


#: Forms tried, in order: eq. 17's (2 poles, 1 zero) by output error, by equation error,
#: then simpler ones.
TF_FORMS = (((2, 1), "oe"), ((2, 1), "arx"), ((2, 0), "oe"), ((1, 0), "oe"))


def identify_compensated_tf(v: np.ndarray, y: np.ndarray, *, fs: float, lead: int) -> TunedTF:
    """A TF of the compensated system ``v → y`` that the margin-based tuner can use.

    ``v`` is what the PID feeds the compensator (:func:`hystnarx.design.loop_input` of the
    reference). Eq. 17's form is tried first, then the simpler forms of :data:`TF_FORMS`;
    the first that is stable and admits a 60° design is kept: when the inverse cancels the
    plant's dynamics the compensated system is close to a pure delay of ``lead`` samples and
    eq. 17's form is poorly determined.

    Raises
    ------
    ConvergenceError
        No form gives a stable, tunable transfer function.
    """
    last: Exception | None = None
    for order, method in TF_FORMS:
        try:
            res = identify_tf(v, y, fs=fs, order=order, time_unit="samples", method=method,
                              max_nfev=120, delay=float(lead))
            if not res.tf.is_stable:
                raise ConvergenceError("unstable fit")
            gains, info = tune_margin_based(res.tf)
        except HystnarxError as exc:
            last = exc
            continue
        form = f"order {order}, {'output error' if method == 'oe' else 'equation error'}"
        return TunedTF(res.tf, form, float(res.nrmse_), gains, info)
    raise ConvergenceError(
        f"no transfer function of the compensated system could be tuned ({last})"
    )


@dataclass(frozen=True, eq=False)
class CompensatedTF:
    """The compensated system's TF (eq. 17), its margin-based PID and its validation.

    Attributes
    ----------
    fit : TunedTF
        TF, form and the 60° design.
    lead : int
        The compensator's lead = the loop delay (samples).
    validation_nrmse : float
        nRMSE of ``fit.tf`` on a fresh validation record.
    v_val, y_val, y_tf : ndarray
        That record's loop input, measured output and the TF's simulation.
    """

    fit: TunedTF
    lead: int
    validation_nrmse: float
    v_val: np.ndarray
    y_val: np.ndarray
    y_tf: np.ndarray

    @property
    def tf(self) -> TransferFunction:
        return self.fit.tf


def identify_compensated_system(cfg: ReproduceConfig, ident: Identification) -> CompensatedTF:
    """Drive inverse + circuit with ``3 V + filtered noise`` (40 Hz, RMS 0.5 V), identify the
    TF the PID sees (:func:`identify_compensated_tf`), validate it on a fresh record."""
    comp = compensator(ident.selected.model, cfg)
    lead = comp.lead
    n = cfg.samples(cfg.tf_identification_s)
    records = []
    for offset, length in ((5, n), (6, n // 2)):
        r = 3.0 + filtered_noise(length, fs=cfg.fs, cutoff=40.0, rms=0.5,
                                 seed=cfg.seed * 1000 + offset)
        records.append((loop_input(r, lead), make_plant(cfg, offset).simulate(comp.compensate(r))))
    (v, y), (v_val, y_val) = records
    fit = identify_compensated_tf(v, y, fs=cfg.fs, lead=lead)
    return CompensatedTF(fit, lead, float(validate_tf(fit.tf, v_val, y_val)), v_val, y_val,
                         fit.tf.simulate(v_val))
