"""The ``hystnarx`` commands tf-identify and tune: transfer function of the compensated
system (eq. 17), PID.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from ..errors import InputError
from ._base import (
    _UI,
    _add_sampling,
    _check_out,
    _command,
    _fmt,
    _load_columns,
)

# ---------------------------------------------------------------- tf-identify and tune


def _add_tf_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--order", default="2,1",
                   help="'N,M' (denominator, numerator degree; eq. 17 is 2,1) or 'fopdt'")
    p.add_argument("--time-unit", choices=("s", "samples"), default="s",
                   help="time unit of the transfer function (s)")
    p.add_argument("--method", choices=("oe", "arx"), default="oe",
                   help="output error (default) or equation error only")
    p.add_argument("--delay", type=float,
                   help="fixed input delay in the time unit (fopdt: estimated when omitted)")
    p.add_argument("--initial", choices=("fit", "zero", "steady"), default="fit",
                   help="initial state: fitted (default), at rest, or in equilibrium with u[0]")


def _parse_order(text: str) -> Any:
    if text.strip().lower() == "fopdt":
        return "fopdt"
    try:
        n, m = (int(v) for v in text.split(","))
    except ValueError:
        raise InputError("--order", f"must be 'N,M' or 'fopdt', got {text!r}") from None
    return (n, m)


def _identify_tf(args: argparse.Namespace, ui: _UI, data: str) -> tuple[Any, Any, Any]:
    from ..control.tf import identify_tf

    if args.input is None or args.output is None:
        raise InputError("--input/--output", "are required to identify a transfer function "
                                             f"from the data file {data}")
    record = _load_columns(data, args, inputs=[args.input], output=args.output)
    if record.fs is None:
        raise InputError("--fs", f"the sample rate of {record.source} is unknown; give --fs "
                                 "or --time-column")
    order = _parse_order(args.order)
    delay = args.delay if args.delay is not None else (None if order == "fopdt" else 0.0)
    ui.status(f"identifying a transfer function of order {args.order} from "
              f"{record.n_samples} samples at {record.fs:g} Hz")
    u, y = (record.columns[n] for n in record.names)
    res = identify_tf(u, y, fs=record.fs, order=order, time_unit=args.time_unit,
                      method=args.method, delay=delay, initial=args.initial)
    return res, record, order


def _tf_report(tf: Any, ui: _UI) -> dict[str, Any]:
    ui.say("H(s) =")
    ui.say("\n".join("  " + line for line in str(tf).splitlines()))
    poles = [complex(p) for p in tf.poles]
    ui.say(f"DC gain {tf.dc_gain:.6g}; poles " + ", ".join(f"{p:.4g}" for p in poles))
    return {"transfer_function": tf.to_dict(), "dc_gain": tf.dc_gain, "poles": poles,
            "stable": tf.is_stable}


def _configure_tf_identify(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help="input/output record of the (compensated) system")
    p.add_argument("--input", required=True, metavar="COL", help="input column")
    p.add_argument("--output", required=True, metavar="COL", help="output column")
    _add_sampling(p)
    _add_tf_options(p)
    p.add_argument("-o", "--out", metavar="TF.json", help="write the transfer function here")


@_command(
    "tf-identify",
    help="identify a continuous transfer function from data (eq. 17)",
    example="hystnarx tf-identify compensated.csv --input r --output y --fs 800 "
            "--order 2,1 --time-unit samples -o tf.json",
    configure=_configure_tf_identify,
)
def _run_tf_identify(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    out = _check_out(args.out, "-o")
    res, record, _ = _identify_tf(args, ui, args.data)
    if out is not None:
        res.tf.save(out, extra={
            "nrmse": res.nrmse_, "source": record.source, "input": record.names[0],
            "output": record.names[1], "fs": record.fs,
        })
    result = {"command": "tf-identify", **_tf_report(res.tf, ui), "nrmse": res.nrmse_,
              "arx_nrmse": res.arx_nrmse_, "converged": res.success,
              "output_file": None if out is None else str(out)}
    ui.say(f"simulated-output nRMSE (eq. 8): {res.nrmse_:.4g} "
           f"(equation-error start: {_fmt(res.arx_nrmse_)})")
    if out is not None:
        ui.say(f"transfer function written to {out}")
    return result


def _load_tf(path: str) -> Any:
    from ..control.tf import TransferFunction

    return TransferFunction.load(path)


def _configure_tune(p: argparse.ArgumentParser) -> None:
    p.add_argument("plant", metavar="TF_OR_DATA",
                   help="tf.json from 'tf-identify', or a data file (then --input/--output)")
    p.add_argument("--controller", choices=("P", "PI", "PD", "PID", "PIDF"), default="PID",
                   help="controller type (PID)")
    p.add_argument("--rule", choices=("pidtune", "simc", "amigo", "zn"), default="pidtune",
                   help="pidtune: loop shaping at a phase margin like MATLAB pidtune "
                        "(default); simc, amigo: FOPDT rules; zn: Ziegler–Nichols ultimate gain")
    p.add_argument("--pm", type=float, default=60.0, help="target phase margin, degrees (60)")
    p.add_argument("--wc", type=float,
                   help="fixed crossover, rad per plant time unit (default: automatic)")
    p.add_argument("--focus", choices=("balanced", "reference-tracking",
                                       "disturbance-rejection"), default="balanced",
                   help="design focus: T_i/T_d = 4, 8, 2.5 (balanced)")
    p.add_argument("--tau-c", type=float, help="SIMC closed-loop time constant")
    p.add_argument("--input", metavar="COL", help="input column (data file only)")
    p.add_argument("--output", metavar="COL", help="output column (data file only)")
    _add_sampling(p)
    _add_tf_options(p)
    p.add_argument("-o", "--out", metavar="GAINS.json", help="write the gains here")


@_command(
    "tune",
    help="tune a P/PI/PID controller on a transfer function (Table 2)",
    example="hystnarx tune tf.json --controller PID --pm 60\n"
            "  hystnarx tune compensated.csv --input r --output y --fs 800 --rule simc "
            "--controller PI",
    configure=_configure_tune,
)
def _run_tune(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    from ..control import tuning

    out = _check_out(args.out, "-o")
    for option, value in (("--wc", args.wc), ("--pm", args.pm), ("--tau-c", args.tau_c)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise InputError(option, f"must be a positive number, got {value:g}")
    result: dict[str, Any] = {"command": "tune", "rule": args.rule,
                              "controller": args.controller}
    if Path(args.plant).suffix.lower() == ".json":
        plant = _load_tf(args.plant)
    else:
        res, _, _ = _identify_tf(args, ui, args.plant)
        plant = res.tf
        result["tf_nrmse"] = res.nrmse_
    result.update(_tf_report(plant, ui))
    ui.say()
    if args.rule == "pidtune":
        gains, info = tuning.tune_pid(plant, controller=args.controller, phase_margin=args.pm,
                                      crossover=args.wc, design_focus=args.focus)
        result["info"] = info.to_dict()
        achieved = (info.phase_margin, info.gain_margin, info.crossover)
    else:
        if args.rule == "simc":
            gains = tuning.simc(plant, tau_c=args.tau_c, controller=_pi_or_pid(args))
        elif args.rule == "amigo":
            gains = tuning.amigo(plant, controller=_pi_or_pid(args))
        else:
            if args.controller not in ("P", "PI", "PID"):
                raise InputError("--controller", "the Ziegler–Nichols rule gives P, PI or PID")
            gains = tuning.ziegler_nichols(plant, controller=args.controller)
        m = tuning.margins(gains, plant)
        achieved = (m.phase_margin, m.gain_margin, m.gain_crossover)
    result["gains"] = gains.to_dict()
    result["phase_margin"], result["gain_margin"], result["crossover"] = achieved
    unit = "1/sample" if gains.time_unit == "samples" else "1/s"
    ui.say(f"{args.controller} gains ({args.rule}, parallel form, time in {gains.time_unit}): "
           f"Kp = {gains.kp:.5g}, Ki = {gains.ki:.5g} {unit}, Kd = {gains.kd:.5g}"
           + (f", Tf = {gains.tf:.5g}" if gains.tf else ""))
    fs = args.fs or plant.fs
    if gains.time_unit == "samples" and fs:
        g_s = gains.to_seconds(fs)
        result["gains_seconds"] = g_s.to_dict()
        ui.say(f"in seconds at fs = {fs:g} Hz: Kp = {g_s.kp:.5g}, Ki = {g_s.ki:.5g} 1/s, "
               f"Kd = {g_s.kd:.5g} s")
    ui.say(f"phase margin {_fmt(achieved[0])}°, gain margin {_fmt(achieved[1])}, "
           f"crossover {_fmt(achieved[2])} rad/{'sample' if plant.time_unit == 'samples' else 's'}")
    if args.rule == "pidtune" and result["info"]["note"]:
        ui.say(f"note: {result['info']['note']}")
    if out is not None:
        gains.save(out, extra={k: result[k] for k in (
            "rule", "controller", "phase_margin", "gain_margin", "crossover",
            "transfer_function")})
        ui.say(f"gains written to {out}")
    result["output_file"] = None if out is None else str(out)
    return result


def _pi_or_pid(args: argparse.Namespace) -> str:
    if args.controller not in ("PI", "PID"):
        raise InputError("--controller", f"the {args.rule} rule gives PI or PID, "
                                         f"not {args.controller}")
    return args.controller
