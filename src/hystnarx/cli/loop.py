"""The ``hystnarx`` commands plants, loop and reproduce: built-in plants, closed loop (Fig.
5), the pipeline.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import Any

from ..errors import InputError, ModelFileError
from ._base import (
    _UI,
    _check_out,
    _check_plot,
    _command,
    _fmt,
    _load_model,
    _save_figure,
)

# ------------------------------------------------------------------------------- plants


def _configure_plants(p: argparse.ArgumentParser) -> None:
    del p  # no options beyond the common ones


@_command(
    "plants",
    help="list the built-in simulated plants, presets and reference models",
    example="hystnarx plants --json",
    configure=_configure_plants,
)
def _run_plants(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    from ..narx.model import paper_model, textbook_model
    from ..plants import available_plants

    rows: list[dict[str, Any]] = [
        {"name": name, "description": text, "make": f"hystnarx.plants.make_plant({name!r})"}
        for name, text in available_plants().items()
    ]
    rows += [
        {"name": "daq", "make": "hystnarx.plants.DAQ(plant)",
         "description": "wrapper: any plant seen through a 16-bit DAQ (quantised, clipped, "
                        "measurement noise)"},
        {"name": "model:eq13", "make": "hystnarx.narx.model.paper_model().as_plant()",
         "description": f"the paper's identified model, eq. 13: {paper_model().equation()}"},
        {"name": "model:textbook", "make": "hystnarx.narx.model.textbook_model().as_plant()",
         "description": f"textbook NARX (docs/analysis.md): {textbook_model().equation()}"},
    ]
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        ui.say(f"{r['name']:<{width}}  {r['description']}")
    return {"command": "plants", "plants": rows}


# ------------------------------------------------------------- loop and reproduce (lazy)


#: Default sample rate of ``loop`` (the paper's 800 Hz).
FS_DEFAULT = 800.0
_LOOP_PLANTS = ("circuit:paper-dynamics", "circuit:table1", "model:eq13", "model:textbook")
#: Table 2's software-tuned gains (read in sample time; docs/circuit.md).
# Default PI in sample time: the margin-tuned design `hystnarx reproduce` reaches on the
# built-in circuit (Kp 0.31, Ki 0.69); the paper's Table 2 gains (3.27, 0.35, 7.69) belong to
# its own circuit and destabilise ours. `hystnarx tune -o gains.json` designs for a given TF.
_DEFAULT_GAINS = (0.3, 0.6, 0.0)


def _library_forgetting() -> float:
    """Default forgetting factor of :class:`~hystnarx.inverse.adaptive.AdaptiveInverseCompensator`
    (read from its signature, so that the CLI's default is the library's)."""
    import inspect

    from ..inverse.adaptive import AdaptiveInverseCompensator

    return float(inspect.signature(AdaptiveInverseCompensator).parameters["forgetting"].default)


def _configure_loop(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", default="circuit:paper-dynamics", metavar="SPEC",
                   help=f"built-in plant ({', '.join(_LOOP_PLANTS)}; default "
                        "circuit:paper-dynamics) or FILE.py:CLASS / MODULE:CLASS (a class "
                        "built with no arguments; a Plant, or any object with reset() and "
                        "step(u))")
    p.add_argument("--daq", action="store_true",
                   help="see the plant through a 16-bit ±10 V DAQ (quantised input and output)")
    p.add_argument("--model", help="model file of the inverse compensation (default: the "
                   "loop designed for the plant by hystnarx.design_loop, goal no-overshoot)")
    p.add_argument("--no-compensation", action="store_true",
                   help="PID alone, without the inverse compensator")
    p.add_argument("--sign-mode", choices=("consistent", "previous"), default="consistent",
                   help="sign resolution of the inverse (consistent)")
    p.add_argument("--gains", metavar="GAINS.json", help="gains file from 'hystnarx tune -o'")
    p.add_argument("--kp", type=float,
                   help="proportional gain (default: the design's; 0.3 with --model)")
    p.add_argument("--ki", type=float,
                   help="integral gain (default: the design's; 0.6 per sample with --model)")
    p.add_argument("--kd", type=float, help="derivative gain (default 0)")
    p.add_argument("--tf", type=float, default=None,
                   help="derivative filter time constant (default: the gains file's, else 1)")
    p.add_argument("--gains-unit", choices=("samples", "s"), default="samples",
                   help="time unit of --kp/--ki/--kd/--tf (samples, as Table 2 is read)")
    p.add_argument("--reference", default=None, metavar="REF",
                   help="'step:V' (a step to V at t = 0), 'sine' or 'multi' (Fig. 10), "
                        "'drift' (moves and holds over the plant's output range, "
                        "hystnarx.adaptive_scenarios.drift_reference), or a data file with "
                        "--column (default step:2; drift with --adaptive)")
    p.add_argument("--column", metavar="COL", help="reference column of a reference file")
    p.add_argument("--duration", type=float, default=None,
                   help="seconds, built-in refs (1; 60 with --adaptive)")
    p.add_argument("--sample-rate", type=float, default=FS_DEFAULT, metavar="HZ",
                   help="sample rate of the plant and the loop in Hz (800)")
    p.add_argument("--noise-rms", type=float, default=0.0,
                   help="RMS of the measurement noise, output units (0)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the measurement noise and of the default design (0)")
    p.add_argument("--u-min", type=float, default=None,
                   help="actuator lower limit (default: the plant's u_min, else -10)")
    p.add_argument("--u-max", type=float, default=None,
                   help="actuator upper limit (default: the plant's u_max, else 10)")
    p.add_argument("--drift", metavar="SPEC",
                   help="let a zoo plant drift (hystnarx.plants.Drift): 'width=W,gain=G"
                        "[,start=S][,ramp=R]', relative changes (0.2 = +20 %%) of its "
                        "hysteresis width and lag gain reached by a linear ramp from S s "
                        "(default 0) over R s (default half the run)")
    p.add_argument("--adaptive", action="store_true",
                   help="adaptive inverse (RLS re-estimates the model's input terms online, "
                        "hystnarx.inverse.adaptive) beside the fixed one, on the same "
                        "reference; reports both tracking RMSEs and the parameter drift")
    p.add_argument("--forgetting", type=float, default=None,
                   help="RLS forgetting factor of --adaptive (default: the library's, "
                        "AdaptiveInverseCompensator's forgetting, 0.995)")
    p.add_argument("-o", "--out", metavar="LOOP.csv", help="write the closed-loop signals")
    p.add_argument("--plot", metavar="FIG.png",
                   help="plot reference, output and input (--adaptive: parameters over time "
                        "and tracking error, fixed vs adaptive)")


def _loop_reference(args: argparse.Namespace, fs: float, plant: Any) -> tuple[Any, str]:
    """The reference and its kind, its magnitude checked against
    ``limits.MAX_RANGE_MAGNITUDE`` (beyond it the tracking metrics overflow)."""
    import numpy as np

    from ..limits import MAX_RANGE_MAGNITUDE

    r, kind = _loop_reference_signal(args, fs, plant)
    peak = float(np.max(np.abs(r))) if r.size else 0.0
    if peak > MAX_RANGE_MAGNITUDE:
        raise InputError("--reference", f"reaches {peak:g}, beyond ±{MAX_RANGE_MAGNITUDE:g} "
                                        "(hystnarx.limits.MAX_RANGE_MAGNITUDE)")
    return r, kind


def _loop_reference_signal(args: argparse.Namespace, fs: float,
                           plant: Any) -> tuple[Any, str]:
    import numpy as np

    from .. import signals

    ref = args.reference
    if ref == "drift":
        from ..adaptive_scenarios import drift_reference

        if not hasattr(plant, "output_range"):
            raise InputError("--reference", f"'drift' needs a plant with an output range "
                                            f"(a zoo plant); {args.plant} has none")
        return drift_reference(plant, duration=args.duration), "drift"
    if ref.startswith("step:"):
        try:
            level = float(ref[5:])
        except ValueError:
            raise InputError("--reference", f"'step:V' needs a number V, got {ref!r}") from None
        return signals.step(fs=fs, duration=args.duration, final=level), "step"
    if ref in ("sine", "multi"):
        return signals.paper_reference(ref, duration=args.duration, fs=fs), ref
    if args.column is None:
        raise InputError("--column", f"is required with the reference file {ref}")
    from ..data import load_record

    record = load_record(ref, columns=[args.column])
    record.check_finite()
    if record.fs is not None and abs(record.fs - fs) > 1e-6 * fs:
        raise InputError("--reference", f"{record.source} is sampled at {record.fs:g} Hz but "
                                        f"the loop runs at {fs:g} Hz (--sample-rate)")
    return np.asarray(record.columns[record.names[0]]), "file"


def _loop_gains(args: argparse.Namespace, fs: float) -> tuple[float, float, float, float, str]:
    """(kp, ki, kd, tf, time unit) of the PID, from a gains file or the options."""
    unit, tf = args.gains_unit, args.tf
    if args.gains is not None:
        if any(v is not None for v in (args.kp, args.ki, args.kd)):
            raise InputError("--gains", "give either a gains file or --kp/--ki/--kd")
        from ..control.pid import PIDGains

        g = PIDGains.load(args.gains)
        kp, ki, kd, unit = g.kp, g.ki, g.kd, g.time_unit
        tf = g.tf if tf is None else tf
    else:
        kp, ki, kd = (d if v is None else v for v, d in
                      zip((args.kp, args.ki, args.kd), _DEFAULT_GAINS))
    if unit not in ("samples", "s"):
        raise ModelFileError(f"{args.gains}: unknown time unit {unit!r}")
    if tf is None or (tf == 0.0 and kd > 0):
        tf = 1.0 if unit == "samples" else 1.0 / fs  # one sample: a realisable derivative
    return kp, ki, kd, tf, unit


def _parse_drift(spec: str, duration: float) -> Any:
    """A :class:`~hystnarx.plants.Drift` from ``width=W,gain=G[,start=S][,ramp=R]``."""
    from ..plants import Drift

    keys = {"width": 0.0, "gain": 0.0, "start": 0.0, "ramp": 0.5 * duration}
    given = set()
    for part in spec.split(","):
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or key not in keys or key in given:
            raise InputError("--drift", f"expected 'width=W,gain=G[,start=S][,ramp=R]' (each "
                                        f"key once), got {spec!r}")
        try:
            keys[key] = float(value)
        except ValueError:
            raise InputError("--drift", f"{key}: expected a number, got {value!r}") from None
        if not math.isfinite(keys[key]):
            raise InputError("--drift", f"{key} must be finite, got {value!r}")
        given.add(key)
    for key in ("width", "gain"):
        if not keys[key] > -1.0:
            raise InputError("--drift", f"{key}={keys[key]:g} would make the {key} ≤ 0 "
                                        "(a relative change above -1 is needed)")
    if keys["start"] < 0 or not keys["ramp"] > 0:
        raise InputError("--drift", "needs start ≥ 0 and ramp > 0 (seconds)")
    return Drift(ramp_start_s=keys["start"], ramp_duration_s=keys["ramp"],
                 width_scale_end=1.0 + keys["width"], gain_scale_end=1.0 + keys["gain"])


def _zoo_plant(name: str, fs: float, drift: Any) -> Any:
    """A built-in zoo plant at the loop's rate, drifting when asked."""
    import inspect

    from ..plants import make_plant

    plant = make_plant(name, fs=fs)
    if drift is not None:
        if "drift" not in inspect.signature(type(plant)).parameters:
            raise InputError("--drift", f"{name} takes no drift schedule (the zoo plants "
                                        "backlash, prandtl-ishlinskii and bouc-wen-actuator do)")
        plant = make_plant(name, fs=fs, drift=drift)
    return plant


def _loop_plant(name: str, fs: float, daq: bool, drift: Any = None) -> Any:
    from ..plants import available_plants

    if name in available_plants() and name not in _LOOP_PLANTS:
        plant = _zoo_plant(name, fs, drift)
    elif drift is not None:
        raise InputError("--drift", f"needs a built-in zoo plant (backlash, "
                                    f"prandtl-ishlinskii, bouc-wen-actuator), not {name}")
    elif name not in _LOOP_PLANTS:
        from ..plants.base import Plant
        from .design import load_plant_spec

        plant = load_plant_spec(name)
        if not isinstance(plant, Plant):
            plant = Plant.from_callable(plant, fs=getattr(plant, "fs", fs))
        if abs(plant.fs - fs) > 1e-9 * fs:
            raise InputError("--sample-rate", f"is {fs:g} Hz but {name} runs at "
                                              f"{plant.fs:g} Hz")
    elif name.startswith("circuit:"):
        from ..plants.circuit import HystereticCircuit

        plant = HystereticCircuit(preset=name.split(":", 1)[1], fs=fs)
    else:
        from ..narx.model import paper_model, textbook_model

        model = paper_model() if name == "model:eq13" else textbook_model()
        plant = model.as_plant(fs=fs)
    if daq:
        from ..plants.daq import DAQ

        plant = DAQ(plant)
    return plant


#: Designs of this process, by (plant, sample rate, DAQ, actuator range, seed): the design
#: is deterministic, so a script (or a test) calling ``main(["loop", ...])`` again on a
#: built-in plant reuses it instead of re-running ``design_loop`` (tens of seconds).
_DESIGNS: dict[tuple[Any, ...], Any] = {}


def _default_design(args: argparse.Namespace, plant: Any) -> Any:
    """``design_loop`` on the loop's plant: goal no-overshoot, series structure, no
    uncompensated baseline."""
    from ..design import design_loop

    key = (args.plant, args.sample_rate, args.daq, args.u_min, args.u_max, args.seed)
    cacheable = args.plant in _LOOP_PLANTS or ":" not in args.plant
    if cacheable and key in _DESIGNS:
        return _DESIGNS[key]
    design = design_loop(plant, u_min=args.u_min, u_max=args.u_max, fs=args.sample_rate,
                         seed=args.seed, compare_uncompensated=False)
    if cacheable:
        _DESIGNS[key] = design
    return design


def _describe(design: Any) -> dict[str, Any]:
    from ..loop_design import describe

    return describe(design)


@_command(
    "loop",
    help="closed-loop run (inverse compensation + PID, Fig. 5) on a built-in plant",
    example="hystnarx loop --plant circuit:paper-dynamics --model model.json "
            "--reference sine --duration 2 -o loop.csv --plot loop.png",
    configure=_configure_loop,
)
def _run_loop(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    import numpy as np

    out = _check_out(args.out, "-o")
    plot = _check_plot(args.plot)
    from .. import closedloop as loop
    from ..control.pid import PID

    fs = args.sample_rate
    if not (math.isfinite(fs) and fs > 0):
        raise InputError("--sample-rate", f"must be a positive number of Hz, got {fs:g}")
    if args.duration is None:
        args.duration = 60.0 if args.adaptive else 1.0
    if args.reference is None:
        args.reference = "drift" if args.adaptive else "step:2"
    if args.forgetting is not None and not args.adaptive:
        raise InputError("--forgetting", "only applies with --adaptive")
    drift = None if args.drift is None else _parse_drift(args.drift, args.duration)
    plant = _loop_plant(args.plant, fs, args.daq, drift)
    for name, i, default in (("u_min", 0, -10.0), ("u_max", 1, 10.0)):
        if getattr(args, name) is None:  # the plant's suggested range, else ±10
            rng = getattr(plant, "input_range", None)
            value = getattr(plant, name, None) if rng is None else rng[i]
            setattr(args, name, default if value is None else float(value))
    reference, kind = _loop_reference(args, fs, plant)
    if args.adaptive:
        return _run_adaptive(args, ui, plant, reference, kind, out, plot)
    kp, ki, kd, tf, unit = _loop_gains(args, fs)
    design = blocks = None
    if args.model is None and not args.no_compensation:  # defaults designed for the plant
        from ..design import designed_loop

        ui.status(f"designing the default loop for {args.plant} (hystnarx.design_loop: "
                  "identification, inverse, no-overshoot tuning, verification)")
        design = _default_design(args, plant)
        blocks = designed_loop(design)
        if args.gains is None and all(v is None for v in (args.kp, args.ki, args.kd)):
            g = design.gains
            kp, ki, kd, unit = g.kp, g.ki, g.kd, "samples"
            tf = g.tf if args.tf is None else args.tf
    pid_limits = {} if blocks is None else {"u_min": blocks.pid.u_min,
                                            "u_max": blocks.pid.u_max}
    pid = PID(kp, ki, kd, dt=1.0 if unit == "samples" else 1.0 / fs, tf=tf, **pid_limits)
    compensator = None
    if args.no_compensation:
        if args.model is not None:
            raise InputError("--model", "makes no sense with --no-compensation")
    else:
        from ..inverse import InverseCompensator

        model = design.model if args.model is None else _load_model(args.model)
        if model.n_inputs != 1:
            raise InputError("--model", f"the closed loop needs a single-input model; "
                                        f"{args.model} has {model.n_inputs} inputs")
        compensator = InverseCompensator(model, sign_mode=args.sign_mode, u_min=args.u_min,
                                         u_max=args.u_max)
    ui.status(f"closed loop on {args.plant}: {reference.size} samples at {fs:g} Hz, "
              f"{'with' if compensator else 'without'} inverse compensation")
    from ..plants.callable import CallablePlant

    rate = math.inf if blocks is None else blocks.reference_rate
    accel = math.inf if blocks is None else blocks.reference_accel
    u_rest = 0.0 if blocks is None else blocks.u_rest
    if isinstance(plant, CallablePlant):  # a Python plant: the slow path
        from ..design import run_loop

        if args.noise_rms:
            raise InputError("--noise-rms", "is not supported with a Python plant")
        res = run_loop(plant, reference, pid=pid, compensator=compensator, structure="series",
                       u_min=args.u_min, u_max=args.u_max, u_rest=u_rest, max_step=rate,
                       max_accel=accel)
        res = dataclasses.replace(res, u_min=args.u_min, u_max=args.u_max)
    else:
        from ..design.simulate import prefiltered

        # the designed loop's reference prefilter (its limits are part of the design), from
        # the plant's initial output; the run is judged against the reference asked for
        res = loop.closed_loop(plant, prefiltered(plant, reference, rate, accel), pid=pid,
                               compensator=compensator, noise_rms=args.noise_rms,
                               seed=args.seed, u_min=args.u_min, u_max=args.u_max,
                               u_rest=u_rest)
        res = dataclasses.replace(res, reference=reference)
    track = res.tracking()
    result: dict[str, Any] = {
        "command": "loop", "plant": args.plant, "compensated": res.compensated,
        "gains": {"kp": kp, "ki": ki, "kd": kd, "tf": tf, "time_unit": unit},
        "n_samples": int(reference.size), "fs": fs, "tracking_rmse": track.rmse,
        "tracking_nrmse": track.nrmse, "max_abs_error": track.max_abs, "step_info": None,
        "design": None if design is None else _describe(design),
    }
    ui.say(f"closed loop on {args.plant} ({'with' if res.compensated else 'without'} inverse "
           f"compensation), PID Kp = {kp:g}, Ki = {ki:g}, Kd = {kd:g}, Tf = {tf:g} "
           f"(time in {unit})")
    ui.say(f"tracking RMSE {_fmt(track.rmse)}, nRMSE {_fmt(track.nrmse)}, max |error| "
           f"{_fmt(track.max_abs)}")
    if design is not None:
        v = design.verification
        ui.say(f"default design (hystnarx.design_loop, goal {design.tuning.goal}): "
               f"{design.tuning.rule}; verification on {len(v.steps)} steps: overshoot "
               f"{_fmt(v.overshoot_pct)} %, stable {v.stable}")
        for w in design.warnings:
            ui.warn(w)
    verdict = res.assess()
    result["verdict"], result["verdict_reason"] = verdict.verdict, verdict.reason
    ui.say(f"verdict: {verdict.verdict} ({verdict.reason})")
    if kind == "step":
        info = res.step_info()
        result["step_info"] = info.to_dict()
        ui.say(f"step: rise time {_fmt(info.rise_time)} s, 2 % settling "
               f"{_fmt(info.settling_time)} s, overshoot {_fmt(info.overshoot)} %, "
               f"steady-state error {_fmt(info.steady_state_error)} %")
    if out is not None:
        from ..data import save_columns

        save_columns(out, {"time": res.t, "reference": res.reference, "y": res.y,
                           "y_measured": res.y_measured, "u": res.u, "v": res.v}, fs=fs)
        ui.say(f"signals written to {out}")
    if plot is not None:
        from ..plotting import loop_figure

        fig = loop_figure(res.t, res.reference, res.y, res.u)
        _save_figure(fig, plot)
        ui.say(f"figure written to {plot}")
    result["y_final"] = float(np.asarray(res.y)[-1])
    result["output_file"] = None if out is None else str(out)
    return result


# --------------------------------------------------------------- loop --adaptive

#: PI of the adaptive loop, in sample time (hystnarx.adaptive_scenarios.loop_pid's defaults).
_ADAPTIVE_KP, _ADAPTIVE_KI = 0.3, 0.1
#: Length (s) and seed offset of the identification excitation of ``--adaptive``.
_ADAPTIVE_ID_S = 60.0


def _adaptive_record(plant: Any, lo: float, hi: float, seed: int) -> tuple[Any, Any]:
    """6 Hz filtered noise of RMS 0.4 × half the input range around its middle, clipped to
    it, and the (drift-free) plant's response (as adaptive_scenarios.identification_data)."""
    import numpy as np

    from ..signals import filtered_noise

    u = filtered_noise(fs=plant.fs, duration=_ADAPTIVE_ID_S, rms=0.4 * 0.5 * (hi - lo),
                       mean=0.5 * (hi + lo), seed=seed * 1000 + 1)
    u = np.clip(u, lo, hi)
    return u, plant.simulate(u)


def _adaptive_model(args: argparse.Namespace, ui: _UI, nominal: Any, u: Any, y: Any) -> Any:
    """``--model``, else a model identified on the drift-free plant: the physics structure
    of a drift-scenario plant (adaptive_scenarios.SCENARIO_PLANTS, least squares then
    free-run refinement), identify_for_compensation for any other."""
    if args.model is not None:
        return _load_model(args.model)
    from ..adaptive_scenarios import SCENARIO_PLANTS

    if args.plant in SCENARIO_PLANTS:
        from ..narx.identification import identify
        from ..narx.refine import refine_free_run

        terms = list(SCENARIO_PLANTS[args.plant].terms)
        ui.status(f"identifying {', '.join(terms)} on {args.plant} (drift-free)")
        model = identify(u, y, terms=terms, selection="none")
        return refine_free_run(model, u, y, max_nfev=100)[0]
    from ..inverse import identify_for_compensation

    ui.status(f"identifying a model for compensation on {args.plant} (drift-free)")
    return identify_for_compensation(u, y, input_range=(args.u_min, args.u_max),
                                     seed=args.seed).model


def _adaptive_gains(args: argparse.Namespace, fs: float) -> tuple[float, float]:
    """(kp, ki per sample) of the adaptive loop's PI."""
    kp = _ADAPTIVE_KP if args.kp is None else args.kp
    ki = _ADAPTIVE_KI if args.ki is None else args.ki
    if args.gains_unit == "s":
        ki = ki / fs
    return kp, ki


def _parameter_drift(terms: list[str], theta0: Any, theta1: Any) -> dict[str, Any]:
    rows = []
    for name, a, b in zip(terms, theta0, theta1):
        rows.append({"term": name, "initial": float(a), "final": float(b),
                     "change_pct": None if a == 0 else float(100.0 * (b - a) / abs(a))})
    changes = [abs(r["change_pct"]) for r in rows if r["change_pct"] is not None]
    return {"terms": rows, "max_abs_change_pct": max(changes) if changes else None}


def _run_adaptive(args: argparse.Namespace, ui: _UI, plant: Any, reference: Any, kind: str,
                  out: Any, plot: Any) -> dict[str, Any]:
    """``loop --adaptive``: fixed and adaptive inverse on the same reference and plant."""
    import numpy as np

    from ..adaptive_scenarios import adaptive_closed_loop, adaptive_settings
    from ..inverse import InverseCompensator
    from ..inverse.adaptive import AdaptiveFlag, AdaptiveInverseCompensator
    from ..plants.callable import CallablePlant

    for flag, given in (("--no-compensation", args.no_compensation),
                        ("--gains", args.gains is not None), ("--kd", args.kd is not None),
                        ("--tf", args.tf is not None)):
        if given:
            raise InputError(flag, "does not apply with --adaptive (a PI with setpoint "
                                   "weight, hystnarx.adaptive_scenarios.loop_pid: --kp, --ki)")
    if isinstance(plant, CallablePlant):
        raise InputError("--adaptive", f"needs a compiled plant; {args.plant} is a Python "
                                       "plant (write compiled(), docs/plants.md)")
    from ..adaptive_scenarios import loop_pid
    from ..narx.online import check_forgetting

    fs = args.sample_rate
    kp, ki = _adaptive_gains(args, fs)
    lam = check_forgetting(_library_forgetting() if args.forgetting is None
                           else args.forgetting)
    nominal = _loop_plant(args.plant, fs, args.daq)  # the same plant, without drift
    u_id, y_id = _adaptive_record(nominal, args.u_min, args.u_max, args.seed)
    model = _adaptive_model(args, ui, nominal, u_id, y_id)
    if model.n_inputs != 1:
        raise InputError("--model", f"the closed loop needs a single-input model; it has "
                                    f"{model.n_inputs} inputs")
    limits = {"u_min": args.u_min, "u_max": args.u_max}
    common = {"sign_mode": args.sign_mode, "output_source": "reference", **limits}
    # the settings run_drift_scenario uses, from the identification record: covariance bound,
    # data filter and excitation test (docs/adaptive.md), at the forgetting asked for
    memory_s = 1.0 / ((1.0 - lam) * fs) if lam < 1.0 else 1.0
    settings = adaptive_settings(model, u_id, y_id, fs=fs, memory_s=memory_s)
    settings["forgetting"] = lam
    adaptive = AdaptiveInverseCompensator(model, **settings, **common)
    comps = {"fixed": InverseCompensator(model, **common), "adaptive": adaptive}
    n = int(reference.size)
    every = max(1, n // 2000)
    scored = n - max(n // 4, 1)
    ui.status(f"fixed and adaptive loops on {args.plant}: {n} samples at {fs:g} Hz, "
              f"forgetting {adaptive.forgetting:g}")
    runs, rmse, rmse_last = {}, {}, {}
    for key, comp in comps.items():
        res = adaptive_closed_loop(plant, reference, pid=loop_pid(fs, kp=kp, ki_per_sample=ki),
                                   compensator=comp, noise_rms=args.noise_rms, seed=args.seed,
                                   record_every=every, lookahead=comp.lead, **limits)
        runs[key] = dataclasses.replace(res, u_min=args.u_min, u_max=args.u_max,
                                        noise_rms=args.noise_rms)
        e = res.y - reference
        rmse[key] = float(np.sqrt(np.mean(e ** 2)))
        rmse_last[key] = float(np.sqrt(np.mean(e[scored:] ** 2)))
    ad = runs["adaptive"]
    drift = _parameter_drift(ad.terms, model.coefficients, ad.parameters[-1])
    flags = ad.flags
    counts = {name.lower(): int(np.count_nonzero(flags & int(f)))
              for name, f in (("FROZEN", AdaptiveFlag.FROZEN),
                              ("PROJECTED", AdaptiveFlag.PROJECTED),
                              ("RESET", AdaptiveFlag.RESET),
                              ("UNEXCITED", AdaptiveFlag.UNEXCITED))}
    ratio = rmse_last["fixed"] / rmse_last["adaptive"] if rmse_last["adaptive"] > 0 else None
    verdict = ad.assess()
    t_last = float(scored / fs)
    ui.say(f"closed loop on {args.plant}{' (drifting: ' + args.drift + ')' if args.drift else ''}"
           f", fixed vs adaptive inverse, PI Kp = {kp:g}, Ki = {ki:g} per sample"
           f"; RLS forgetting {adaptive.forgetting:g}, adapted: input terms")
    ui.say(f"tracking RMSE: fixed {_fmt(rmse['fixed'])}, adaptive {_fmt(rmse['adaptive'])}; "
           f"from {t_last:g} s (last quarter): fixed {_fmt(rmse_last['fixed'])}, adaptive "
           f"{_fmt(rmse_last['adaptive'])}, ratio fixed/adaptive {_fmt(ratio)}")
    for row in drift["terms"]:
        ui.say(f"  θ[{row['term']}]: {_fmt(row['initial'])} → {_fmt(row['final'])} "
               f"({_fmt(row['change_pct'])} %)")
    ui.say(f"safeguards: {counts['frozen']} frozen, {counts['projected']} projected, "
           f"{counts['reset']} reset samples; {counts['unexcited']} samples not updated "
           "(reference held: excitation test)")
    ui.say(f"verdict (adaptive): {verdict.verdict} ({verdict.reason})")
    if out is not None:
        from ..data import save_columns

        fx = runs["fixed"]
        save_columns(out, {"time": ad.t, "reference": reference, "y": ad.y, "u": ad.u,
                           "y_fixed": fx.y, "u_fixed": fx.u}, fs=fs)
        ui.say(f"signals written to {out}")
    if plot is not None:
        from ..plotting_adaptive import adaptive_figure

        t = ad.t
        scales = None
        if plant is not nominal and getattr(plant, "drift", None) is not None:
            w, g = plant.drift.scales(t)
            scales = {"width": w, "gain": g}
        fig = adaptive_figure(ad.t_parameters, ad.parameters, ad.terms, t,
                              {k: r.y - reference for k, r in runs.items()}, scales=scales,
                              scored_from=t_last, title=f"{args.plant}: adaptive vs fixed "
                                                         "inverse")
        _save_figure(fig, plot)
        ui.say(f"figure written to {plot}")
    return {
        "command": "loop", "adaptive": True, "plant": args.plant, "drift": args.drift,
        "reference": kind, "n_samples": n, "fs": fs, "forgetting": adaptive.forgetting,
        "model": model.equation(),
        "gains": {"kp": kp, "ki": ki, "time_unit": "samples"},
        "tracking_rmse": rmse["adaptive"], "tracking_rmse_fixed": rmse["fixed"],
        "scored_from_s": t_last, "tracking_rmse_last": rmse_last["adaptive"],
        "tracking_rmse_last_fixed": rmse_last["fixed"], "ratio_vs_fixed": ratio,
        "parameter_drift": drift, "safeguards": counts,
        "verdict": verdict.verdict, "verdict_reason": verdict.reason,
        "y_final": float(ad.y[-1]), "output_file": None if out is None else str(out),
    }


#: Files that mark a folder as an earlier report, which ``reproduce --out`` may replace.
REPORT_MARKERS = ("metrics.json", "report.html")


def _configure_reproduce(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="report", metavar="DIR",
                   help="folder for report.html, metrics.json, figures and models (report)")
    p.add_argument("--preset", default="paper-dynamics", metavar="NAME",
                   help="circuit preset, one of the circuit:NAME plants listed by "
                        "'hystnarx plants' (paper-dynamics)")
    p.add_argument("--seed", type=int, default=0, help="random seed (0)")
    p.add_argument("--quick", action="store_true",
                   help="short records (a few seconds per stage): a fast smoke run")


@_command(
    "reproduce",
    help="run the paper's whole pipeline on the simulated circuit and write a report",
    example="hystnarx reproduce --out results --preset paper-dynamics --seed 1",
    configure=_configure_reproduce,
)
def _run_reproduce(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    from .. import experiments
    from .._fileio import check_output_folder
    from ..plants.presets import PRESETS

    if args.seed < 0:
        raise InputError("--seed", f"must be a non-negative integer, got {args.seed}")
    if args.preset not in PRESETS:
        raise InputError("--preset", f"must be one of {', '.join(PRESETS)}; got "
                                     f"{args.preset!r}")
    check_output_folder(args.out, "--out", replace_if=REPORT_MARKERS)
    make = experiments.ReproduceConfig.quick if args.quick else experiments.ReproduceConfig
    config = make(preset=args.preset, seed=args.seed)
    metrics = experiments.reproduce(args.out, config=config, progress=not args.quiet)
    ui.say(experiments.summary_table(metrics))
    ui.say(f"report, metrics.json, figures and models written to {args.out}")
    return {"command": "reproduce", "out": args.out, "metrics": metrics}
