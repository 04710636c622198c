"""The ``hystnarx design`` command: a tuned, verified compensated loop in one call.

``--plant`` takes a built-in plant name (``hystnarx plants``) or ``path/to/file.py:Class``
/ ``package.module:Class`` (the class is built with no arguments; a :class:`Plant` runs
compiled, any other object with ``reset()`` and ``step(u)`` through the slow path);
``--data`` a recorded file with ``--input`` / ``--output`` columns.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import math
import sys
from pathlib import Path
from typing import Any

from ..errors import InputError
from ._base import _UI, _add_sampling, _check_out, _command, _fmt, _load_columns


def load_plant_spec(spec: str) -> Any:
    """A plant from ``NAME`` (built-in), ``file.py:Class`` or ``module:Class`` (no arguments)."""
    from ..plants import available_plants, make_plant

    if spec in available_plants():
        return make_plant(spec)
    if ":" not in spec:
        raise InputError("--plant", f"{spec!r} is neither a built-in plant "
                                    f"({', '.join(available_plants())}) nor FILE.py:CLASS")
    where, _, cls_name = spec.rpartition(":")
    if where.endswith(".py"):
        path = Path(where)
        if not path.is_file():
            raise InputError("--plant", f"file {where!r} does not exist")
        name = f"_hystnarx_user_plant_{abs(hash(path.resolve()))}"
        module_spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[name] = module
        try:
            module_spec.loader.exec_module(module)
        except Exception as exc:
            raise InputError("--plant", f"importing {where!r} failed: {exc}") from exc
    else:
        try:
            module = importlib.import_module(where)
        except ImportError as exc:
            raise InputError("--plant", f"cannot import module {where!r}: {exc}") from exc
    cls = getattr(module, cls_name, None)
    if cls is None:
        raise InputError("--plant", f"{where!r} has no {cls_name!r}")
    try:
        return cls()
    except Exception as exc:
        raise InputError("--plant", f"{cls_name}() failed (it is built with no arguments): "
                                    f"{exc}") from exc


def _configure_design(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--plant", metavar="SPEC",
                     help="built-in plant name, FILE.py:CLASS or MODULE:CLASS")
    src.add_argument("--data", metavar="FILE", help="recorded data (CSV, NPZ, MAT)")
    p.add_argument("--input", metavar="COL", help="input column (with --data)")
    p.add_argument("--output", metavar="COL", help="output column (with --data)")
    _add_sampling(p)
    p.add_argument("--u-min", type=float, help="actuator lower limit (default: the plant's)")
    p.add_argument("--u-max", type=float, help="actuator upper limit (default: the plant's)")
    p.add_argument("--structure", choices=("series", "feedforward"), default="series",
                   help="series: PID → inverse → plant (Fig. 5); feedforward: "
                        "u = inverse(r) + PID(r − y), or u = inverse(r + PID(r − y)) when "
                        "that misses the no-overshoot goal (docs/design.md)")
    p.add_argument("--goal", choices=("no-overshoot", "phase-margin", "time-constant"),
                   default="no-overshoot", help="tuning goal (default no-overshoot, ≤ 5 %%)")
    p.add_argument("--phase-margin", type=float, default=60.0, help="degrees (goal phase-margin)")
    p.add_argument("--tau-c", type=float, help="closed-loop time constant, samples "
                                               "(goal time-constant)")
    p.add_argument("--seed", type=int, default=0, help="seed of the excitations")
    p.add_argument("-o", "--out", metavar="FILE", help="write the whole design as JSON")


@_command(
    "design",
    help="design and verify a compensated PID loop for a plant or a recording",
    example="hystnarx design --plant my_plant.py:MyPlant --fs 800 --u-min -8 --u-max 8 "
            "--seed 0 --json",
    configure=_configure_design,
)
def _run_design(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    from ..design import design_loop

    out = _check_out(args.out, "--out")
    if args.data is not None:
        if not (args.input and args.output):
            raise InputError("--input", "--data needs --input and --output columns")
        rec = _load_columns(args.data, args, inputs=[args.input], output=args.output)
        target: Any = (rec.columns[args.input], rec.columns[args.output])
        fs = rec.fs if args.fs is None else args.fs
    else:
        target = load_plant_spec(args.plant)
        fs = args.fs
    ui.status("designing the loop (identification, inverse, tuning, verification)")
    d = design_loop(target, structure=args.structure, goal=args.goal, u_min=args.u_min,
                    u_max=args.u_max, fs=fs, seed=args.seed, phase_margin=args.phase_margin,
                    tau_c=args.tau_c)
    if out is not None:
        d.save(out)
    s = d.summary()
    g = d.gains
    ui.say(f"structure {d.structure}, lead {d.lead} sample(s); TF the PID sees: {d.tf}")
    ui.say(f"PI gains (samples): Kp {g.kp:.4g}, Ki {g.ki:.4g}; {d.tuning.rule}")
    ui.say(f"verification: overshoot {_fmt(s['overshoot_pct'])} %, SSE "
           f"{_fmt(s['sse_pct'])} %, stable {s['stable']}")
    ui.say(f"tracking RMSE: compensated {_fmt(s['tracking_rmse_compensated'])}, "
           f"without inverse {_fmt(s['tracking_rmse_uncompensated'])}")
    for w in d.warnings:
        ui.warn(w)
    finite = lambda v: float(v) if math.isfinite(v) else None  # noqa: E731
    return {"command": "design", **s, "gains": g.to_dict(), "lead": d.lead,
            "reference_rate": finite(d.tuning.reference_rate),
            "reference_accel": finite(d.tuning.reference_accel),
            "warnings": list(d.warnings), "out": None if out is None else str(out)}
