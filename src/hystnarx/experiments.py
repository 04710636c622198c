"""The paper end to end on the built-in circuit: ``hystnarx reproduce``.

:func:`reproduce` runs every step of Pereira et al. (2019) on the simulated circuit and writes a
report that puts our numbers beside the paper's:

1. excitation (filtered noise, 800 Hz) and acquisition through a 16-bit DAQ;
2. NARX identification with the paper's clusters (eq. 13's structure) and by automatic
   structure selection; free-run validation (eq. 8) beside the paper's 0.1263 (Fig. 6);
3. bounding-structure analysis and the Lemma 7 verdict with the stability intervals (eq. 15);
4. the analytical inverse derived from the model, compensated loops in both sign modes (Fig. 7);
5. a transfer function of the compensated system beside eq. 17;
6. PID by the margin-based tuner and by a heuristic rule; steps and Table 2 (Fig. 8–9);
7. tracking of the two references of Fig. 10.

Every number the report shows is in ``metrics.json`` (keys documented in
:data:`METRIC_KEYS`); the same seed gives an identical file.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import plotting
from ._fileio import atomic_directory
from ._progress import Progress
from ._validation import check_choice, check_scalar
from .analysis import bounding_structure, hysteresis_check, stability_interval
from .closedloop import LoopResult, closed_loop
from .control import PID, PIDGains, identify_tf, simc, tune_pid, validate_tf
from .control.loopquality import step_quality
from .control.tf import TransferFunction
from .design.stage import design_stage
from .errors import ConvergenceError, HystnarxError, InputError
from .inverse import InverseCompensator, derive_inverse
from .narx.identification import identify
from .narx.metrics import nrmse
from .narx.model import PolynomialNARX
from .narx.refine import refine_free_run
from .plants.circuit import PRESETS, HystereticCircuit
from .plants.daq import DAQ
from .report import Report, terminal_table, write_metrics_json
from .signals import filtered_noise, paper_reference, staircase, triangle

#: The paper's numbers (Pereira et al. 2019: eq. 13, eq. 15, eq. 17, Table 2, Fig. 10).
PAPER = {
    "narx_validation_nrmse": 0.1263,
    "tf_validation_nrmse": 0.0390,
    "tf": {"num": [0.01592, 0.05524], "den": [1.0, 0.142, 0.05544], "time_unit": "samples"},
    "stability_interval": {"loading": [-1.8687, 4.1498], "unloading": [-6.3402, 2.8551]},
    "tracking_rmse": {"sine": 0.01, "multi": 0.04},
    "table2": {
        "software, compensated": {
            "kp": 3.27,
            "ki": 0.35,
            "kd": 7.69,
            "rise_2v": 0.030,
            "rise_mean": 0.029,
            "settling_2v": 0.100,
            "settling_mean": 0.104,
            "sse_2v": 0.05,
            "sse_mean": 0.05,
        },
        "heuristic, compensated": {
            "kp": 2.23,
            "ki": 0.14,
            "kd": 4.25,
            "rise_2v": 0.330,
            "rise_mean": 0.339,
            "settling_2v": 0.359,
            "settling_mean": 0.366,
            "sse_2v": 0.16,
            "sse_mean": 0.15,
        },
        "heuristic, no compensation": {
            "kp": 2.23,
            "ki": 0.14,
            "kd": 4.25,
            "rise_2v": 0.690,
            "rise_mean": 0.682,
            "settling_2v": 0.740,
            "settling_mean": 0.742,
            "sse_2v": 3.82,
            "sse_mean": 3.51,
        },
    },
}

#: Default step levels (V) per preset (see :meth:`ReproduceConfig.resolved`).
STEP_LEVELS = {
    "paper-dynamics": (2.0, -2.0, 1.0, 3.0, -1.0, 0.5),
    "table1": (2.0, -2.0, 3.0, -3.0, 2.5, 4.0),
}

#: Settling time given to the loop at the reference's first value before tracking, in s.
PREROLL_S = 0.5

PAPER_CLUSTERS = ("y", "x1", "sign(dx1)", "sign(dy)", "y*sign(dy)", "y*sign(dx1)*sign(dy)")

#: Documented keys of ``metrics.json`` (each maps to a number, a list or a nested dict).
METRIC_KEYS = {
    "config": "the run's configuration (preset, seed, durations, amplitudes)",
    "narx_validation_nrmse": "free-run nRMSE (eq. 8) on the validation record, per model",
    "narx_models": "terms and coefficients of each identified model",
    "selected_model": "the model the inverse is derived from (best validation nRMSE)",
    "stability_interval": "eq. 15 intervals of the free variable sign(Δy), per regime",
    "lemma7": "verdict of the sufficient condition and the simulated loop area",
    "compensation_rmse": "open-loop tracking RMSE of inverse + plant, per sign mode (V)",
    "compensation_rmse_paper_structure": "the same with the better paper-clusters model",
    "tf": "numerator/denominator of the compensated system's transfer function (samples)",
    "tf_validation_nrmse": "nRMSE of that transfer function on a validation record",
    "gains": "PID gains per tuning (sample-time units: Ki per sample, Kd in samples)",
    "tuning_info": "crossover and achieved margins of the margin-based design",
    "table2": "per tuning × compensation: rise, settling (s) and steady-state error (%) "
    "at the 2 V step and averaged over all steps; overshoot (% of the step, max and mean), "
    "ripple after settling (V, max) and control effort (V/s, mean)",
    "tracking_rmse": "closed-loop RMSE (V) on the two Fig. 10 references",
    "tracking_rmse_reachable": "the same, leaving out reference values inside output_gap",
    "output_gap": "the band of outputs (V) with no stable equilibrium of the reconstruction",
    "design": "hystnarx.design_loop on the circuit (series, no-overshoot goal): summary, "
    "per-step overshoot / ripple / SSE, whether overshoot ≤ 5 % and no limit cycle outside "
    "output_gap were met",
}


@dataclass(frozen=True)
class ReproduceConfig:
    """Settings of :func:`reproduce` (durations in s, amplitudes in V)."""

    preset: str = "paper-dynamics"
    seed: int = 0
    fs: float = 800.0
    identification_s: float = 30.0
    validation_s: float = 10.0
    input_rms: float = 2.0
    noise_rms: float = 1e-3
    tf_identification_s: float = 20.0
    step_levels: tuple[float, ...] | None = None
    step_hold_s: float = 1.0
    tracking_s: float = 2.0
    u_limit: float = 10.0

    @classmethod
    def quick(cls, **changes: Any) -> ReproduceConfig:
        """A short configuration for tests (a few seconds of signal per stage)."""
        base = dict(
            identification_s=8.0,
            validation_s=4.0,
            tf_identification_s=6.0,
            step_hold_s=0.5,
            tracking_s=1.0,
        )
        base.update(changes)
        return cls(**base)

    def resolved(self) -> ReproduceConfig:
        """The configuration with preset-dependent defaults filled in.

        Default steps: with ``paper-dynamics`` they cross and end inside the band of outputs
        without a stable equilibrium (±1 V, 0.5 V), which the compensated loop holds by
        switching filtered by the output stage; ``table1`` has no such filter, so its steps
        stay outside the band.
        """
        if self.step_levels is not None:
            return self
        levels = STEP_LEVELS.get(self.preset, STEP_LEVELS["paper-dynamics"])
        return dataclasses.replace(self, step_levels=levels)

    def validate(self) -> None:
        check_choice(self.preset, "preset", tuple(PRESETS))
        for name in (
            "fs",
            "identification_s",
            "validation_s",
            "input_rms",
            "tf_identification_s",
            "step_hold_s",
            "tracking_s",
            "u_limit",
        ):
            check_scalar(getattr(self, name), name, positive=True)
        check_scalar(self.noise_rms, "noise_rms", nonnegative=True)
        check_scalar(self.seed, "seed", integer=True, nonnegative=True)
        if not self.step_levels:
            raise InputError("step_levels", "needs at least one level")


# ----------------------------------------------------------------------------- stages


def _n(cfg: ReproduceConfig, seconds: float) -> int:
    return round(seconds * cfg.fs)


def make_plant(cfg: ReproduceConfig, seed_offset: int = 0) -> DAQ:
    """The circuit behind the 16-bit DAQ with seeded measurement noise."""
    circuit = HystereticCircuit(preset=cfg.preset, fs=cfg.fs)
    return DAQ(
        circuit,
        noise_rms=cfg.noise_rms,
        seed=cfg.seed * 1000 + seed_offset,
        input_range=(-cfg.u_limit, cfg.u_limit),
    )


def acquire(cfg: ReproduceConfig) -> dict[str, np.ndarray]:
    """Identification and validation records (filtered noise, 6 Hz, through the DAQ)."""
    out = {}
    for name, seconds, offset in (("id", cfg.identification_s, 1), ("val", cfg.validation_s, 2)):
        u = filtered_noise(
            _n(cfg, seconds),
            fs=cfg.fs,
            cutoff=6.0,
            rms=cfg.input_rms,
            seed=cfg.seed * 1000 + offset,
        )
        u = np.clip(u, -cfg.u_limit, cfg.u_limit)
        out[f"u_{name}"] = u
        out[f"y_{name}"] = make_plant(cfg, offset).simulate(u)
    return out


def _validation(model: PolynomialNARX, u: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    y_sim = model.free_run(u, y, on_divergence="flag")
    if not np.all(np.isfinite(y_sim)):
        return float("inf"), y_sim
    return nrmse(y, y_sim, skip=model.start), y_sim


def identify_models(data: dict[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """The paper's cluster structure (by least squares, and refined on the free-run error)
    and automatic FROLS selections, each with its free-run validation nRMSE."""
    u, y = data["u_id"], data["y_id"]
    specs = {
        "paper clusters (eq. 13 structure), LS": dict(clusters=PAPER_CLUSTERS, selection="none"),
        "FROLS, degree 1, lags 3, sign(Δx), sign(Δy), sign(x)": dict(
            degree=1, y_lags=3, x_lags=3, sign_signals=("dx", "dy", "x"), criterion="bic"
        ),
        "FROLS, degree 2, lags 2, sign(Δx), sign(Δy), sign(x)": dict(
            degree=2, y_lags=2, x_lags=2, sign_signals=("dx", "dy", "x"), criterion="bic"
        ),
    }
    out = {}
    for name, opts in specs.items():
        model = identify(u, y, **opts)
        score, y_sim = _validation(model, data["u_val"], data["y_val"])
        out[name] = {"model": model, "nrmse": score, "y_sim": y_sim}
        if name.startswith("paper clusters"):
            # the same structure fitted for simulation (output error) rather than one step
            refined, _ = refine_free_run(model, u, y, max_nfev=50)
            score, y_sim = _validation(refined, data["u_val"], data["y_val"])
            out["paper clusters, LS + free-run refinement"] = {
                "model": refined, "nrmse": score, "y_sim": y_sim}
    return out


def _interval_dict(model: PolynomialNARX) -> dict[str, list[float]] | None:
    try:
        res = stability_interval(model)
    except HystnarxError:
        return None
    names = {1: "loading", -1: "unloading"}
    out = {}
    for regime, iv in res.items():
        out[names[regime]] = [[_finite_or_none(a), _finite_or_none(b)] for a, b in iv.intervals]
    return out


def _compensation_reference(cfg: ReproduceConfig, n: int) -> tuple[np.ndarray, int]:
    """A 3 ± 1 V, 1 Hz sine after a pre-roll at 3 V (from rest); returns it and the pre-roll."""
    pre = _n(cfg, PREROLL_S)
    t = np.arange(n) / cfg.fs
    return np.concatenate([np.full(pre, 3.0), 3.0 + 1.0 * np.sin(2 * np.pi * 1.0 * t)]), pre


def _compensator(model: PolynomialNARX, cfg: ReproduceConfig, mode: str) -> InverseCompensator:
    return InverseCompensator(model, sign_mode=mode, u_min=-cfg.u_limit, u_max=cfg.u_limit)


def _steps(cfg: ReproduceConfig, y_rest: float) -> tuple[np.ndarray, list[int]]:
    pre = _n(cfg, 0.25)
    hold = _n(cfg, cfg.step_hold_s)
    r = np.concatenate(
        [np.full(pre, y_rest), staircase(cfg.step_levels, cfg.step_hold_s, fs=cfg.fs)]
    )
    starts = [pre + i * hold for i in range(len(cfg.step_levels))]
    return r, starts


def _step_metrics(res: LoopResult, starts: list[int], hold: int) -> dict[str, float]:
    rise, settle, sse = [], [], []
    for s in starts:
        try:
            info = res.step_info(start=s, stop=s + hold)
        except InputError:  # the output did not move at all: no step to characterise
            ref = float(res.reference[s + hold - 1])
            rise.append(np.nan)
            settle.append(np.nan)
            sse.append(100.0 * abs(ref - float(res.y[s + hold - 1])) / abs(ref))
            continue
        rise.append(info.rise_time)
        settle.append(info.settling_time)
        sse.append(info.steady_state_error)
    quality = []
    for s in starts:
        level, before = float(res.reference[s]), float(res.reference[max(s - 1, 0)])
        if level != before:
            quality.append(step_quality(res.y[s:s + hold], res.u[s:s + hold], level=level,
                                        fs=1.0 / (res.t[1] - res.t[0]), y_initial=before))
    # an unreached level counts as the whole hold time (and is visible in the figures)
    cap = hold / res.t.shape[0] * res.t[-1]
    rise = [cap if not np.isfinite(v) else v for v in rise]
    settle = [cap if not np.isfinite(v) else v for v in settle]
    return {
        "rise_2v": float(rise[0]),
        "rise_mean": float(np.mean(rise)),
        "settling_2v": float(settle[0]),
        "settling_mean": float(np.mean(settle)),
        "sse_2v": float(sse[0]),
        "sse_mean": float(np.mean(sse)),
        # loop quality (control.loopquality.step_quality), % of the step size / input per s
        "overshoot_max": float(max(q.overshoot_pct for q in quality)),
        "overshoot_mean": float(np.mean([q.overshoot_pct for q in quality])),
        "ripple_max": float(max(q.ripple for q in quality)),
        "effort_mean": float(np.mean([q.effort for q in quality])),
    }


def _pid(gains: PIDGains, cfg: ReproduceConfig) -> PID:
    tf = gains.tf
    if gains.kd > 0 and tf <= 0:
        tf = gains.kd / max(gains.kp, 1e-12) / 10.0
    return PID(
        max(gains.kp, 0.0),
        max(gains.ki, 0.0),
        max(gains.kd, 0.0),
        dt=1.0,
        tf=tf,
        u_min=-cfg.u_limit,
        u_max=cfg.u_limit,
    )


def _tune(tf: TransferFunction) -> tuple[Any, Any]:
    for controller in ("PIDF", "PID", "PI"):
        try:
            return tune_pid(tf, controller=controller, phase_margin=60.0)
        except (ConvergenceError, InputError):
            continue
    raise ConvergenceError("the margin-based tuner found no PID, PIDF or PI design")


#: Desired closed-loop time constant of the heuristic (SIMC) design, in samples.
HEURISTIC_TAU_C = 10.0


def _heuristic(tf: TransferFunction) -> Any:
    """Skogestad's SIMC PI rule on the FOPDT approximation of the compensated system."""
    return simc(tf, controller="PI", tau_c=HEURISTIC_TAU_C)


def _as_loop_input(reference: np.ndarray, lead: int) -> np.ndarray:
    """What the compensator receives in the loop at sample k: the reference ``lead`` ahead.

    ``compensate(r)`` makes ``y[k] ≈ r[k]`` by looking ``lead`` samples ahead; in the loop the
    PID output ``v_k`` plays ``r[k + lead]``, so the compensated system seen by the PID is
    ``v → y`` with a delay of ``lead`` samples, which the identified TF must carry.
    """
    return np.concatenate([reference[lead:], np.full(lead, reference[-1])])


def _identify_compensated_tf(
    v: np.ndarray, y: np.ndarray, cfg: ReproduceConfig, lead: int
) -> Any:
    """A transfer function of the compensated system that the margin-based tuner can use.

    Eq. 17's form, a second-order model fitted by output error with the loop's delay of
    ``lead`` samples, is tried first; then its equation-error fit, a second-order model
    without zero, and a first-order model. The first that is stable and admits a 60° design
    is kept (``result.form`` records which): when the inverse cancels the plant's dynamics,
    the compensated system is close to a pure delay and eq. 17's form is poorly determined.
    """
    attempts = (((2, 1), "oe"), ((2, 1), "arx"), ((2, 0), "oe"), ((1, 0), "oe"))
    last: Exception | None = None
    for order, method in attempts:
        try:
            res = identify_tf(
                v, y, fs=cfg.fs, order=order, time_unit="samples", method=method, max_nfev=120,
                delay=float(lead),
            )
            if not res.tf.is_stable:
                raise ConvergenceError("unstable fit")
            res.gains, res.info = _tune(res.tf)
        except HystnarxError as exc:
            last = exc
            continue
        res.form = f"order {order}, {'output error' if method == 'oe' else 'equation error'}"
        return res
    raise ConvergenceError(
        f"no transfer function of the compensated system could be tuned ({last})"
    )


def _output_gap(cfg: ReproduceConfig) -> list[float] | None:
    from .plants.circuit import dc_characteristic

    circuit = HystereticCircuit(preset=cfg.preset, fs=cfg.fs)
    dc = dc_characteristic(circuit.params)
    gain = circuit.params.output_dc_gain
    folds = dc.fold_v
    if len(folds) < 2:
        return None
    return [float(min(folds) * gain), float(max(folds) * gain)]


# ----------------------------------------------------------------------------- pipeline


def run(cfg: ReproduceConfig, progress: Progress | None = None) -> dict[str, Any]:
    """Run the pipeline; return every number and the arrays the figures need."""
    cfg = cfg.resolved()
    cfg.validate()
    p = progress or Progress(8, enabled=False)
    res: dict[str, Any] = {"config": dataclasses.asdict(cfg)}

    with p.step("exciting the circuit (filtered noise, 800 Hz, 16-bit DAQ)"):
        data = acquire(cfg)
        res["data"] = data

    with p.step("identifying NARX models (paper clusters and FROLS)"):
        models = identify_models(data)
        res["models"] = models
        finite = {k: v for k, v in models.items() if np.isfinite(v["nrmse"])}
        best = min(finite or models, key=lambda k: models[k]["nrmse"])
        res["selected_model"] = best

    model = models[best]["model"]
    lo, hi = np.percentile(data["u_id"], [2, 98])
    with p.step("bounding structure, stability intervals and Lemma 7"):
        res["intervals"] = _interval_dict(models[next(iter(models))]["model"])
        res["intervals_selected"] = _interval_dict(model)
        res["bounding"] = bounding_structure(model, (float(lo), float(hi)), n=201)
        try:
            res["lemma7"] = hysteresis_check(model, (float(lo), float(hi)))
        except HystnarxError as exc:
            res["lemma7"] = None
            res["lemma7_error"] = str(exc)

    with p.step("deriving the inverse and compensating (both sign modes)"):
        plant = make_plant(cfg, 3)
        n = _n(cfg, 3.0)
        r, pre = _compensation_reference(cfg, n)
        res["law"] = derive_inverse(model, 1)
        comp_runs = {}
        for mode in ("consistent", "previous"):
            u = _compensator(model, cfg, mode).compensate(r)
            y = plant.simulate(u)
            comp_runs[mode] = {
                "u": u[pre:],
                "y": y[pre:],
                "rmse": float(np.sqrt(np.mean((y[pre:] - r[pre:]) ** 2))),
            }
        # the sign modes differ only when sign(Δx1) enters at the solved lag, as in the paper's
        # structure: compensate with the better paper-clusters model too
        paper_best = min((k for k in models if k.startswith("paper clusters")),
                         key=lambda k: models[k]["nrmse"])
        res["paper_structure_model"] = paper_best
        paper_rmse = {}
        for mode in ("consistent", "previous"):
            y = plant.simulate(_compensator(models[paper_best]["model"], cfg, mode).compensate(r))
            paper_rmse[mode] = float(np.sqrt(np.mean((y[pre:] - r[pre:]) ** 2)))
        res["compensation_paper_structure"] = paper_rmse
        r = r[pre:]
        tri = triangle(fs=cfg.fs, duration=3.0, frequency=1.0, amplitude=float(max(abs(lo), hi)))
        comp_runs["open"] = {"u": tri, "y": plant.simulate(tri)}
        res["compensation"] = {"reference": r, **comp_runs}

    with p.step("identifying the compensated system's transfer function"):
        comp = _compensator(model, cfg, "consistent")
        n_tf = _n(cfg, cfg.tf_identification_s)
        lead = comp.lead
        r_tf = 3.0 + filtered_noise(n_tf, fs=cfg.fs, cutoff=40.0, rms=0.5, seed=cfg.seed * 1000 + 5)
        y_tf = make_plant(cfg, 5).simulate(comp.compensate(r_tf))
        tf_res = _identify_compensated_tf(_as_loop_input(r_tf, lead), y_tf, cfg, lead)
        r_v = 3.0 + filtered_noise(
            n_tf // 2, fs=cfg.fs, cutoff=40.0, rms=0.5, seed=cfg.seed * 1000 + 6
        )
        y_v = make_plant(cfg, 6).simulate(comp.compensate(r_v))
        v_v = _as_loop_input(r_v, lead)
        res["tf"] = tf_res.tf
        res["tf_validation_nrmse"] = float(validate_tf(tf_res.tf, v_v, y_v))
        res["tf_data"] = {"r": v_v, "y": y_v, "y_tf": tf_res.tf.simulate(v_v)}

    with p.step("tuning PIDs and running the steps of Table 2"):
        software, info = tf_res.gains, tf_res.info
        res["tf_form"] = tf_res.form
        heuristic = _heuristic(res["tf"])
        res["gains"] = {"software": software, "heuristic": heuristic}
        res["tuning_info"] = info
        y_rest = float(make_plant(cfg, 7).reset())
        r_steps, starts = _steps(cfg, y_rest)
        hold = _n(cfg, cfg.step_hold_s)
        runs = {}
        for label, gains, compensated in (
            ("software, compensated", software, True),
            ("heuristic, compensated", heuristic, True),
            ("heuristic, no compensation", heuristic, False),
        ):
            c = _compensator(model, cfg, "consistent") if compensated else None
            run_ = closed_loop(
                make_plant(cfg, 7),
                r_steps,
                pid=_pid(gains, cfg),
                compensator=c,
                u_min=-cfg.u_limit,
                u_max=cfg.u_limit,
            )
            runs[label] = {
                "loop": run_,
                "metrics": _step_metrics(run_, starts, hold),
                "gains": gains,
            }
        res["steps"] = runs

    with p.step("tracking the references of Fig. 10"):
        gap = _output_gap(cfg)
        res["output_gap"] = gap
        tracking = {}
        for which in ("sine", "multi"):
            # the run starts with a pre-roll holding the reference's first value, so that the
            # loop has settled from rest before the reference moves (scored afterwards)
            ref0 = paper_reference(which, duration=cfg.tracking_s, fs=cfg.fs)
            skip = _n(cfg, PREROLL_S)
            ref = np.concatenate([np.full(skip, ref0[0]), ref0])
            run_ = closed_loop(
                make_plant(cfg, 8),
                ref,
                pid=_pid(software, cfg),
                compensator=_compensator(model, cfg, "consistent"),
                u_min=-cfg.u_limit,
                u_max=cfg.u_limit,
            )
            err = run_.y - ref
            reach = np.ones_like(ref, dtype=bool)
            if gap is not None:
                reach = (ref < gap[0]) | (ref > gap[1])
            reach[:skip] = False
            tracking[which] = {
                "loop": run_,
                "rmse": float(np.sqrt(np.mean(err[skip:] ** 2))),
                "rmse_reachable": float(np.sqrt(np.mean(err[reach] ** 2)))
                if reach.any()
                else float("nan"),
            }
        res["tracking"] = tracking

    with p.step("designing the loop with design_loop (no-overshoot goal)"):
        res["design"] = design_stage(
            make_plant(cfg, 9), u_min=-cfg.u_limit, u_max=cfg.u_limit, fs=cfg.fs,
            seed=cfg.seed, output_gap=None if gap is None else (gap[0], gap[1]),
            identification_s=cfg.identification_s)
    return res


def metrics_of(res: dict[str, Any]) -> dict[str, Any]:
    """The JSON-ready numbers of a :func:`run` result (see :data:`METRIC_KEYS`)."""

    def gains_dict(g: PIDGains) -> dict[str, float]:
        return {"kp": float(g.kp), "ki": float(g.ki), "kd": float(g.kd), "tf": float(g.tf)}

    info = res["tuning_info"]
    lemma = res["lemma7"]
    m: dict[str, Any] = {
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in res["config"].items()},
        "narx_validation_nrmse": {k: _finite_or_none(v["nrmse"]) for k, v in res["models"].items()},
        "narx_models": {
            k: {str(t): float(c) for t, c in zip(v["model"].terms, v["model"].coefficients)}
            for k, v in res["models"].items()
        },
        "selected_model": res["selected_model"],
        "stability_interval": res["intervals"],
        "lemma7": None
        if lemma is None
        else {
            "verdict": bool(lemma.verdict),
            "loop_area": _finite_or_none(lemma.loop_area),
            "reasons": list(lemma.reasons),
        },
        "compensation_rmse": {
            k: res["compensation"][k]["rmse"] for k in ("consistent", "previous")
        },
        "compensation_rmse_paper_structure": res["compensation_paper_structure"],
        "tf": {
            "num": [float(v) for v in res["tf"].num],
            "den": [float(v) for v in res["tf"].den],
            "time_unit": "samples",
        },
        "tf_validation_nrmse": res["tf_validation_nrmse"],
        "gains": {k: gains_dict(g) for k, g in res["gains"].items()},
        "tuning_info": {
            "crossover_rad_per_sample": float(info.crossover),
            "phase_margin_deg": float(info.phase_margin),
            "gain_margin": _finite_or_none(info.gain_margin),
            "closed_loop_stable": bool(info.closed_loop_stable),
            "controller": info.controller,
        },
        "table2": {k: v["metrics"] for k, v in res["steps"].items()},
        "tracking_rmse": {k: v["rmse"] for k, v in res["tracking"].items()},
        "tracking_rmse_reachable": {
            k: _finite_or_none(v["rmse_reachable"]) for k, v in res["tracking"].items()
        },
        "output_gap": res["output_gap"],
        "design": res["design"].metrics(),
    }
    return m


def _fmt3(v: float | None) -> str:
    return "—" if v is None else f"{v:.3g}"


def _finite_or_none(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if np.isfinite(f) else None


# ----------------------------------------------------------------------------- outputs


def _figures(res: dict[str, Any], out: Path) -> dict[str, Path]:
    figs: dict[str, Path] = {}
    cfg = res["config"]
    fs = cfg["fs"]
    data = res["data"]
    sel = res["models"][res["selected_model"]]
    paper_m = min((v for k, v in res["models"].items() if k.startswith("paper clusters")),
                  key=lambda v: v["nrmse"])
    n = min(len(data["y_val"]), round(4 * fs))
    t = np.arange(n) / fs

    def save(name: str, fig: Any) -> None:
        figs[name] = plotting.save_figure(fig, out / name)[0]

    series = {"circuit (measured)": data["y_val"][:n], "selected model": sel["y_sim"][:n]}
    if paper_m is not sel and np.isfinite(paper_m["nrmse"]) and paper_m["nrmse"] < 1.0:
        series["paper clusters"] = paper_m["y_sim"][:n]
    save(
        "fig6a_validation",
        plotting.time_series(
            t,
            series,
            xlabel="time (s)",
            ylabel="output y (V)",
            title="Free-run validation (Fig. 6a)",
        ),
    )
    save(
        "fig6b_loops",
        plotting.xy_loops(
            {
                "circuit": (data["u_val"][:n], data["y_val"][:n]),
                "selected model": (data["u_val"][:n], sel["y_sim"][:n]),
            },
            xlabel="input u (V)",
            ylabel="output y (V)",
            title="Hysteresis loops (Fig. 6b)",
        ),
    )
    bs = res["bounding"]
    save(
        "bounding_structure",
        plotting.bounding_structure_overlay(
            bs.x,
            bs.loading,
            bs.unloading,
            {"circuit": (data["u_val"][:n], data["y_val"][:n])},
            xlabel="input x̄ (V)",
            ylabel="equilibrium ȳ (V)",
            title="Bounding structure H of the selected model (Def. 6)",
        ),
    )
    comp = res["compensation"]
    save(
        "fig7a_hysteresis",
        plotting.xy_loops(
            {"circuit, 1 Hz triangle": (comp["open"]["u"], comp["open"]["y"])},
            xlabel="input u (V)",
            ylabel="output y (V)",
            title="Hysteresis of the circuit (Fig. 7a)",
        ),
    )
    save(
        "fig7b_compensated",
        plotting.xy_loops(
            {
                f"sign mode {m}": (comp["reference"], comp[m]["y"])
                for m in ("consistent", "previous")
            },
            xlabel="reference y_ref (V)",
            ylabel="output y (V)",
            title="Inverse compensation, open loop (Fig. 7b)",
        ),
    )
    for label, fname, title in (
        (
            "heuristic, compensated",
            "fig8a_heuristic_compensated",
            "Heuristic PID, compensated (Fig. 8a)",
        ),
        (
            "heuristic, no compensation",
            "fig8b_heuristic_uncompensated",
            "Heuristic PID, no compensation (Fig. 8b)",
        ),
        (
            "software, compensated",
            "fig9_software_compensated",
            "Margin-tuned PID, compensated (Fig. 9)",
        ),
    ):
        lp = res["steps"][label]["loop"]
        save(
            fname,
            plotting.step_responses(
                lp.t,
                lp.reference,
                {"output": lp.y},
                xlabel="time (s)",
                ylabel="output y (V)",
                title=title,
            ),
        )
    for which, fname in (("sine", "fig10a_tracking_sine"), ("multi", "fig10c_tracking_multi")):
        lp = res["tracking"][which]["loop"]
        save(
            fname,
            plotting.tracking(
                lp.t,
                lp.reference,
                lp.y,
                xlabel="time (s)",
                ylabel="output y (V)",
                title=f"Tracking the Fig. 10 reference '{which}'",
            ),
        )
    v = res["design"].design.verification
    for run_, fname, title in ((v.step_run, "design_steps", "design_loop: verification steps"),
                               (v.sine_run, "design_sine", "design_loop: sine tracking")):
        if run_ is not None:
            save(fname, plotting.step_responses(run_.t, run_.reference, {"output": run_.y},
                                                xlabel="time (s)", ylabel="output y (V)",
                                                title=title))
    return figs


CAPTIONS = {
    "fig6a_validation": "Free-run simulation of the selected model on the validation record "
    "(first 4 s) against the circuit; the better paper-clusters model is drawn when its nRMSE < 1.",
    "fig6b_loops": "Input–output loops of the circuit and of the model's free run.",
    "bounding_structure": "Stable loading and unloading equilibria of the selected model "
    "(bounding structure H, Def. 6) with the circuit's validation loops.",
    "fig7a_hysteresis": "The circuit driven directly by a 1 Hz triangle: the hysteresis to "
    "compensate.",
    "fig7b_compensated": "Inverse + circuit driven by a 3 ± 1 V, 1 Hz reference (after a 0.5 s "
    "pre-roll at 3 V), in both sign modes: output against reference (a line of slope 1 is "
    "perfect compensation).",
    "fig8a_heuristic_compensated": "Steps with the heuristic (SIMC) PI and the inverse.",
    "fig8b_heuristic_uncompensated": "The same PI without the inverse: the loop limit-cycles on "
    "the circuit's branch jumps.",
    "fig9_software_compensated": "Steps with the margin-tuned PID (60° phase margin) and the "
    "inverse.",
    "fig10a_tracking_sine": "Tracking 2 + 2 sin(4πt) with the margin-tuned PID and the inverse "
    "(after a 0.5 s pre-roll at the first value).",
    "fig10c_tracking_multi": "Tracking 4 sin(πt) + 1.2 sin(4πt) + 1.5 sin(8πt) + 0.8 sin(6πt).",
}


def _report(res: dict[str, Any], metrics: dict[str, Any], figs: dict[str, Path]) -> Report:
    cfg = res["config"]
    rep = Report(
        "hystnarx reproduce — Pereira et al. (2019) on the simulated circuit",
        subtitle=f"preset {cfg['preset']}, seed {cfg['seed']}, fs {cfg['fs']:g} Hz",
    )
    rep.section("What was run")
    rep.paragraph(
        "Every step of the paper on the built-in reconstruction of its circuit (the schematic is "
        "not published; see docs/circuit.md). The paper's numbers come from its hardware; ours "
        "from the simulation. Absolute values are expected to differ; the claims to check are the "
        "relations: the model shows hysteresis, the inverse linearises the plant, compensation "
        "beats no compensation."
    )
    rep.section("Identification and validation (Fig. 6)")
    rows = [
        {
            "model": k,
            "terms": v["model"].n_terms,
            "validation nRMSE (ours)": v["nrmse"],
            "paper": PAPER["narx_validation_nrmse"],
        }
        for k, v in res["models"].items()
    ]
    rep.table(rows, caption="Free-run normalised RMSE (eq. 8) on the validation record")
    paper_nr = next(iter(res["models"].values()))["nrmse"]
    if not np.isfinite(paper_nr) or paper_nr > 2 * PAPER["narx_validation_nrmse"]:
        rep.note(
            "Fitted one step ahead by least squares (the paper's eq. 7), the paper's structure "
            "(first order, unit lags) free-runs poorly on the reconstructed circuit; fitted on "
            "the free-run error instead (hystnarx.refine_free_run) it does much better. Either "
            "way, first order with unit lags cannot follow the reconstructed "
            "circuit: its jumps between branches and the output stage's ringing need lag-2 "
            "terms and sign(x) regressors, which automatic selection finds."
        )
    rep.equation(res["models"][res["selected_model"]]["model"].equation())
    for key in ("fig6a_validation", "fig6b_loops"):
        rep.figure(figs[key], caption=CAPTIONS[key])
    rep.section("Bounding structure and Lemma 7 (eq. 14–15)")
    iv = res["intervals"]
    if iv:
        rep.table(
            [
                {
                    "regime": k,
                    "stable interval of sign(Δy) (ours)": str(v),
                    "paper": str(PAPER["stability_interval"][k]),
                }
                for k, v in iv.items()
            ],
            caption="Stability intervals, paper clusters model",
        )
    lemma = res["lemma7"]
    if lemma is not None:
        rep.paragraph(f"Lemma 7 verdict for the selected model: {lemma.verdict}.")
        for reason in lemma.reasons:
            rep.paragraph("– " + reason)
    rep.figure(figs["bounding_structure"], caption=CAPTIONS["bounding_structure"])
    rep.section("Inverse compensation (eq. 16, Fig. 7)")
    rep.equation(res["law"].equation())
    rep.table(
        [
            {
                "sign mode": m,
                "selected model (V)": res["compensation"][m]["rmse"],
                f"{res['paper_structure_model']} (V)": res["compensation_paper_structure"][m],
            }
            for m in ("consistent", "previous")
        ],
        caption="Open-loop tracking RMSE of inverse + circuit, 3 ± 1 V sine. The sign modes "
        "differ only where sign(Δx1) enters at the solved lag (the paper's structure); the "
        "selected model has it only at a longer lag",
    )
    for key in ("fig7a_hysteresis", "fig7b_compensated"):
        rep.figure(figs[key], caption=CAPTIONS[key])
    rep.section("Transfer function of the compensated system (eq. 17)")
    rep.equation(f"ours:  {res['tf']}")
    rep.equation(
        "paper: H(s) = (0.01592 s + 0.05524) / (s² + 0.142 s + 0.05544)  (s in rad/sample)"
    )
    rep.table(
        [
            {
                "": "validation nRMSE",
                "ours": res["tf_validation_nrmse"],
                "paper": PAPER["tf_validation_nrmse"],
            }
        ]
    )
    rep.paragraph(f"Form used: {res['tf_form']}.")
    rep.note(
        "Our inverse comes from a model that captures the output stage's dynamics (lags up "
        "to 3), so it cancels them and the compensated system is close to a one-sample "
        "delay; eq. 17's 30 Hz resonance, left over by the paper's first-order model, is "
        "absent, and a second-order fit of a near-delay is poorly determined (larger nRMSE)."
    )
    rep.section("PID control and Table 2 (Fig. 8–9)")
    keys = ("rise_2v", "rise_mean", "settling_2v", "settling_mean", "sse_2v", "sse_mean")
    heads = ("rise 2 V (s)", "rise mean (s)", "settling 2 V (s)", "settling mean (s)",
             "SSE 2 V (%)", "SSE mean (%)")
    rows, gains = [], []
    for label, v in res["steps"].items():
        g = v["gains"]
        pm = PAPER["table2"][label]
        gains.append([label, g.kp, g.ki, g.kd, pm["kp"], pm["ki"], pm["kd"]])
        row = [label]
        for key in keys:
            row += [v["metrics"][key], pm[key]]
        rows.append(row)
    rep.table(
        gains,
        columns=["tuning", "Kp", "Ki", "Kd", "Kp", "Ki", "Kd"],
        groups=[("", 1), ("ours (sample time)", 3), ("paper", 3)],
        number_format="{:.3g}",
        caption="PID gains; ours in sample-time units (Ki per sample, Kd in samples)",
    )
    rep.table(
        rows,
        columns=["tuning", *(["ours", "paper"] * len(keys))],
        groups=[("", 1), *((h, 2) for h in heads)],
        number_format="{:.3g}",
        caption="Table 2 beside the paper: rise and settling time (s), steady-state error (%)",
    )
    rep.table(
        [[label, v["metrics"]["overshoot_max"], v["metrics"]["overshoot_mean"],
          v["metrics"]["ripple_max"], v["metrics"]["effort_mean"]]
         for label, v in res["steps"].items()],
        columns=["tuning", "overshoot max (%)", "overshoot mean (%)", "ripple max (V)",
                 "effort mean (V/s)"],
        number_format="{:.3g}",
        caption="Table 2, loop quality: overshoot in % of each step, output ripple "
        "(peak-to-peak over the last 20 % of the hold) and control effort (total variation "
        "of u per second), over the same steps",
    )
    rep.note(
        "Without compensation the PI limit-cycles on the circuit's branch jumps: its "
        "'rise time' is short only because the output oscillates through the levels; the "
        "settling time (the whole hold when it never settles) and the steady-state error "
        "are the meaningful figures for that row. Steps that end inside the band with no "
        "stable equilibrium (±1 V, 0.5 V) are included on purpose: the paper's reference "
        "also 'operates in a transition band of the hysteresis loop'."
    )
    for key in (
        "fig8a_heuristic_compensated",
        "fig8b_heuristic_uncompensated",
        "fig9_software_compensated",
    ):
        rep.figure(figs[key], caption=CAPTIONS[key])
    rep.section("Tracking (Fig. 10)")
    rep.table(
        [
            {
                "reference": k,
                "RMSE ours (V)": v["rmse"],
                "RMSE ours, reachable part (V)": v["rmse_reachable"],
                "paper": PAPER["tracking_rmse"][k],
            }
            for k, v in res["tracking"].items()
        ]
    )
    if res["output_gap"]:
        a, b = res["output_gap"]
        rep.note(
            f"The reconstructed circuit has no stable equilibrium with an output between "
            f"{a:.2f} V and {b:.2f} V (its S-shaped DC curve jumps across the band). The "
            "compensated loop still holds such outputs by switching the circuit between its "
            "branches every few samples, which the output stage filters; the second RMSE "
            "column leaves those samples out."
        )
    for key in ("fig10a_tracking_sine", "fig10c_tracking_multi"):
        rep.figure(figs[key], caption=CAPTIONS[key])
    stage = res["design"]
    d = stage.design
    summ = d.summary()
    rep.section("The loop by design_loop (no-overshoot goal)")
    rep.paragraph(
        f"hystnarx.design_loop on the circuit behind the DAQ, seed {cfg['seed']}, no other "
        f"setting: structure {d.structure}, lead {d.lead} sample(s), {d.tuning.rule}. "
        f"Tracking RMSE on mid + 0.35·span·sin(4πt): "
        f"{_fmt3(summ['tracking_rmse_compensated'])} V with the inverse, "
        f"{_fmt3(summ['tracking_rmse_uncompensated'])} V without.")
    rep.paragraph(f"Seed {cfg['seed']}: {stage.statement()}.")
    rep.table(
        [[s.level, "yes" if s.in_gap else "no", s.overshoot_pct, s.ripple_pct, s.sse_pct,
          "met" if s.overshoot_met else "missed",
          "met" if s.limit_cycle_free else ("in the band" if s.in_gap else "missed")]
         for s in stage.steps],
        columns=["level (V)", "in band", "overshoot (%)", "ripple (%)", "SSE (%)",
                 "overshoot ≤ 5 %", "no limit cycle"],
        number_format="{:.3g}",
        caption="Verification steps of design_loop (ripple and SSE in % of the step)",
    )
    for key in ("design_steps", "design_sine"):
        if key in figs:
            rep.figure(figs[key], caption=f"The loop designed by design_loop ({key[7:]}).")
    return rep


def reproduce(
    out_dir: str | os.PathLike = "report",
    *,
    config: ReproduceConfig | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the paper's pipeline and write ``report.html``, ``metrics.json``, figures, models.

    Returns the metrics dictionary (also written to ``metrics.json``).
    """
    cfg = config or ReproduceConfig()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("out_dir", f"{str(out)!r} exists and is not a folder")
    if not out.parent.is_dir():
        raise InputError("out_dir", f"folder {str(out.parent)!r} does not exist")
    with Progress(9, enabled=progress) as p:
        res = run(cfg, p)
        # the whole report is written into a temporary sibling folder and swapped in at the
        # end: never a partial folder, never new figures mixed with an older report
        with p.step("writing the report, figures and models"), atomic_directory(
                out, name="out_dir", replace_if=("metrics.json", "report.html")) as out:
            metrics = metrics_of(res)
            figs = _figures(res, out)
            for name, v in res["models"].items():
                slug = "".join(c if c.isascii() and c.isalnum() else "_" for c in name)
                slug = "_".join(filter(None, slug.split("_")))[:48]
                v["model"].save(out / f"model_{slug}.json")
            write_metrics_json(out / "metrics.json", metrics)
            _report(res, metrics, figs).write(out / "report.html")
    return metrics


def summary_table(metrics: dict[str, Any]) -> str:
    """Table 2 and the headline numbers as terminal text."""
    rows = []
    for label, v in metrics["table2"].items():
        pm = PAPER["table2"][label]
        rows.append(
            {
                "tuning": label,
                "rise 2V (s)": v["rise_2v"],
                "paper": pm["rise_2v"],
                "settle 2V (s)": v["settling_2v"],
                "paper ": pm["settling_2v"],
                "SSE 2V (%)": v["sse_2v"],
                "paper  ": pm["sse_2v"],
            }
        )
    head = terminal_table(rows, title="Table 2 (ours beside the paper)")
    sel = metrics["selected_model"]
    lines = [
        head,
        f"NARX validation nRMSE ({sel}): {metrics['narx_validation_nrmse'][sel]} "
        f"(paper {PAPER['narx_validation_nrmse']})",
        f"TF validation nRMSE: {metrics['tf_validation_nrmse']:.4g} (paper "
        f"{PAPER['tf_validation_nrmse']})",
        "tracking RMSE (V): "
        + ", ".join(
            f"{k} {v:.3g} (paper {PAPER['tracking_rmse'][k]})"
            for k, v in metrics["tracking_rmse"].items()
        ),
    ]
    return "\n".join(lines)


__all__ = ["METRIC_KEYS", "PAPER", "ReproduceConfig", "reproduce", "run", "summary_table"]
