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
    p.add_argument("--reference", default="step:2", metavar="REF",
                   help="'step:V' (a step to V at t = 0), 'sine' or 'multi' (Fig. 10), or a "
                        "data file with --column (default step:2)")
    p.add_argument("--column", metavar="COL", help="reference column of a reference file")
    p.add_argument("--duration", type=float, default=1.0, help="seconds, built-in refs (1)")
    p.add_argument("--sample-rate", type=float, default=FS_DEFAULT, metavar="HZ",
                   help="sample rate of the plant and the loop in Hz (800)")
    p.add_argument("--noise-rms", type=float, default=0.0,
                   help="RMS of the measurement noise, output units (0)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the measurement noise and of the default design (0)")
    p.add_argument("--u-min", type=float, default=-10.0, help="actuator lower limit (-10)")
    p.add_argument("--u-max", type=float, default=10.0, help="actuator upper limit (10)")
    p.add_argument("-o", "--out", metavar="LOOP.csv", help="write the closed-loop signals")
    p.add_argument("--plot", metavar="FIG.png", help="plot reference, output and input")


def _loop_reference(args: argparse.Namespace, fs: float) -> tuple[Any, str]:
    """The reference and its kind, its magnitude checked against
    ``limits.MAX_RANGE_MAGNITUDE`` (beyond it the tracking metrics overflow)."""
    import numpy as np

    from ..limits import MAX_RANGE_MAGNITUDE

    r, kind = _loop_reference_signal(args, fs)
    peak = float(np.max(np.abs(r))) if r.size else 0.0
    if peak > MAX_RANGE_MAGNITUDE:
        raise InputError("--reference", f"reaches {peak:g}, beyond ±{MAX_RANGE_MAGNITUDE:g} "
                                        "(hystnarx.limits.MAX_RANGE_MAGNITUDE)")
    return r, kind


def _loop_reference_signal(args: argparse.Namespace, fs: float) -> tuple[Any, str]:
    import numpy as np

    from .. import signals

    ref = args.reference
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


def _loop_plant(name: str, fs: float, daq: bool) -> Any:
    if name not in _LOOP_PLANTS:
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
    reference, kind = _loop_reference(args, fs)
    kp, ki, kd, tf, unit = _loop_gains(args, fs)
    plant = _loop_plant(args.plant, fs, args.daq)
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
    u_rest = 0.0 if blocks is None else blocks.u_rest
    if isinstance(plant, CallablePlant):  # a Python plant: the slow path
        from ..design import run_loop

        if args.noise_rms:
            raise InputError("--noise-rms", "is not supported with a Python plant")
        res = run_loop(plant, reference, pid=pid, compensator=compensator, structure="series",
                       u_min=args.u_min, u_max=args.u_max, u_rest=u_rest, max_step=rate)
        res = dataclasses.replace(res, u_min=args.u_min, u_max=args.u_max)
    else:
        from ..design.simulate import rate_limited

        # the designed loop's reference prefilter (its rate is part of the design); the run
        # is judged against the reference asked for
        res = loop.closed_loop(plant, rate_limited(reference, rate), pid=pid,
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
