"""The ``hystnarx`` commands invert, import-sysidentpy, compensate: the inverse law (eq. 9,
16) and its use.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from ..errors import InputError, ModelFileError
from ._base import (
    _UI,
    CLIError,
    _add_sampling,
    _check_out,
    _command,
    _fmt,
    _load_columns,
    _load_model,
    _model_fs,
    _split_list,
    _stack,
)

# -------------------------------------------------------------------- invert, compensate


def _add_inverse_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--input", default="1", metavar="I",
                   help="input to solve for: number, 'x1', or its data column name (1)")
    p.add_argument("--sign-mode", choices=("consistent", "previous"), default="consistent",
                   help="resolve s_k = sign(Δx_k): exact sign-consistent branch (default) or "
                        "the paper's s_k ≈ s_{k-1}")


def _input_key(model: Any, text: str) -> int | str:
    """``--input`` as the model's input number: a number, ``x1``, or a recorded column name."""
    names = model.metadata.get("inputs")
    if isinstance(names, list) and text in names:
        return names.index(text) + 1
    return int(text) if text.strip().isdigit() else text


def _configure_invert(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model file")
    _add_inverse_options(p)
    p.add_argument("--output-source", choices=("reference", "measured"), default="reference",
                   help="output values up to k from the reference (paper) or the measurement")
    p.add_argument("--latex", action="store_true", help="print the law as LaTeX")
    p.add_argument("--precision", type=int, default=4, help="digits of the coefficients (4)")


@_command(
    "invert",
    help="derive and print the analytical inverse compensation law (eq. 9, 16)",
    example="hystnarx invert model.json --input x1 --sign-mode previous --latex",
    configure=_configure_invert,
)
def _run_invert(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    from ..inverse import derive_inverse

    model = _load_model(args.model)
    law = derive_inverse(model, _input_key(model, args.input), sign_mode=args.sign_mode,
                         output_source=args.output_source)
    text = law.equation("text", precision=args.precision)
    latex = law.equation("latex", precision=args.precision)
    ui.say(latex if args.latex else text)
    ui.say()
    ui.say(f"solved for x{law.input}; reference lead L = {law.lead} sample(s); degree "
           f"{law.degree} in x{law.input}[k]; sign mode {law.sign_mode}; outputs from the "
           f"{law.output_source}")
    return {"command": "invert", "input": law.input, "lead": law.lead, "degree": law.degree,
            "sign_mode": law.sign_mode, "output_source": law.output_source,
            "equation": text, "latex": latex}


def _configure_import_sysidentpy(p: argparse.ArgumentParser) -> None:
    p.add_argument("codes", help="NPZ or JSON file holding SysIdentPy's final_model codes and "
                                 "theta (e.g. np.savez(f, final_model=m.final_model, "
                                 "theta=m.theta))")
    p.add_argument("--input-signals", metavar="J=SIGNAL[,J=SIGNAL...]",
                   help="re-read SysIdentPy input J as a derived signal, e.g. '2=sign(dx1)'")
    p.add_argument("-o", "--out", metavar="MODEL.json", required=True, help="model file to write")


def _read_sysidentpy_codes(path: str) -> tuple[Any, Any]:
    import zipfile

    import numpy as np

    from .._fileio import read_json

    if path.lower().endswith(".json"):
        data = read_json(path)
        if not isinstance(data, dict):
            raise ModelFileError(f"{path}: expected a JSON object with final_model and theta")
    else:
        try:
            npz = np.load(path, allow_pickle=False)
            if not hasattr(npz, "files"):
                raise ModelFileError(f"{path}: a single NumPy array (.npy), not an NPZ "
                                     "archive with final_model and theta")
            with npz:
                data = {k: npz[k] for k in npz.files}
        except FileNotFoundError:
            raise ModelFileError(f"{path}: no such file") from None
        except ModelFileError:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            why = ("holds Python objects, which are never read" if "pickle" in str(exc)
                   else "empty, truncated or not NumPy data")
            raise ModelFileError(f"{path}: not a readable NPZ archive ({why})") from None
    missing = [k for k in ("final_model", "theta") if k not in data]
    if missing:
        raise ModelFileError(f"{path}: missing {', '.join(missing)} (has {', '.join(data)})")
    return _checked_codes(data["final_model"], data["theta"], path)


#: Largest SysIdentPy lag and input number accepted on import (codes 1000·var + lag).
MAX_SYSIDENTPY_LAG = 999
MAX_SYSIDENTPY_INPUTS = 100


def _checked_codes(codes: Any, theta: Any, path: str) -> tuple[Any, Any]:
    """final_model as a 2-D integer array of valid codes, theta as finite real floats."""
    import numpy as np

    try:
        c = np.asarray(codes)
        t = np.asarray(theta)
    except (ValueError, TypeError):
        raise ModelFileError(f"{path}: final_model and theta must be numeric arrays") from None
    if c.ndim == 1:
        c = c[None, :]
    if c.ndim != 2 or c.size == 0:
        raise ModelFileError(f"{path}: final_model must be a non-empty 2-D code matrix, "
                             f"got shape {c.shape}")
    if c.dtype.kind not in "iuf" or t.dtype.kind not in "iuf":
        kind = "complex" if "c" in (c.dtype.kind, t.dtype.kind) else "non-numeric"
        raise ModelFileError(f"{path}: final_model and theta must be real numbers, got {kind} "
                             "values")
    if c.dtype.kind == "f" and not (np.all(np.isfinite(c)) and np.all(c == np.round(c))):
        raise ModelFileError(f"{path}: final_model codes must be integers")
    top = 1000 * (MAX_SYSIDENTPY_INPUTS + 1) + MAX_SYSIDENTPY_LAG
    if np.any(c < 0) or np.any(c > top):
        raise ModelFileError(
            f"{path}: final_model codes must be 0 or 1000·var + lag with var ≤ "
            f"{MAX_SYSIDENTPY_INPUTS + 1} and lag ≤ {MAX_SYSIDENTPY_LAG}, got "
            f"{c.max() if np.any(c > top) else c.min():g}")
    t = t.astype(np.float64).reshape(-1)
    if not np.all(np.isfinite(t)):
        raise ModelFileError(f"{path}: theta must be finite numbers")
    return c.astype(np.int64), t


@_command(
    "import-sysidentpy",
    help="convert a fitted SysIdentPy model (code matrix + coefficients) to a model file",
    example="hystnarx import-sysidentpy sip.npz --input-signals 2=sign(dx1) -o model.json\n"
            "  # sip.npz from a fitted SysIdentPy model m: "
            "np.savez('sip.npz', final_model=m.final_model, theta=m.theta)",
    configure=_configure_import_sysidentpy,
)
def _run_import_sysidentpy(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    import numpy as np

    from ..narx.interop import from_sysidentpy

    out = _check_out(args.out, "-o")
    codes, theta = _read_sysidentpy_codes(args.codes)
    mapping = {}
    used = {int(v) // 1000 - 1 for v in np.asarray(codes).reshape(-1) if int(v) >= 2000}
    for item in _split_list(args.input_signals, "--input-signals") if args.input_signals else []:
        key, sep, sig = item.partition("=")
        if not sep or not key.strip().isdigit() or not sig.strip():
            raise InputError("--input-signals", f"{item!r} is not J=SIGNAL")
        j = int(key)
        if j not in used:
            raise InputError("--input-signals", f"SysIdentPy input {j} does not occur in the "
                                                f"model (its inputs: "
                                                f"{', '.join(map(str, sorted(used))) or 'none'})")
        mapping[j] = sig.strip()
    model = from_sysidentpy(codes, theta, input_signals=mapping)
    model.save(out)
    ui.say(model.summary())
    ui.say(f"model written to {out}")
    return {"command": "import-sysidentpy", "n_terms": model.n_terms,
            "terms": [str(t) for t in model.terms], "output_file": str(out)}


def _configure_compensate(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model file")
    p.add_argument("reference", help="file with the reference y_ref to track")
    p.add_argument("--column", required=True, metavar="COL", help="reference column")
    p.add_argument("--others", metavar="COL[,COL...]",
                   help="columns of the model's other inputs (multi-input models)")
    _add_inverse_options(p)
    p.add_argument("--u-min", type=float, default=-math.inf, help="actuator lower limit")
    p.add_argument("--u-max", type=float, default=math.inf, help="actuator upper limit")
    p.add_argument("--rate-limit", type=float, help="largest |u_k − u_{k−1}| per sample")
    p.add_argument("--u0", type=float, default=0.0, help="input held before sample 0 (0)")
    _add_sampling(p)
    p.add_argument("-o", "--out", metavar="INPUT.csv", required=True,
                   help="write the reference, the compensating input and its flags here")


@_command(
    "compensate",
    help="compute the compensating input for a reference (inverse model, eq. 16)",
    example="hystnarx compensate model.json reference.csv --column yref --u-min -10 "
            "--u-max 10 -o input.csv",
    configure=_configure_compensate,
)
def _run_compensate(args: argparse.Namespace, ui: _UI) -> dict[str, Any]:
    import numpy as np

    from ..data import save_columns
    from ..inverse import InverseCompensator, InverseFlag
    from ..narx.metrics import nrmse, rmse

    out = _check_out(args.out, "-o")
    model = _load_model(args.model)
    comp = InverseCompensator(model, input=_input_key(model, args.input),
                              sign_mode=args.sign_mode, u_min=args.u_min, u_max=args.u_max,
                              rate_limit=args.rate_limit, u0=args.u0)
    others = [] if args.others is None else _split_list(args.others, "--others")
    if len(others) != model.n_inputs - 1:
        raise InputError("--others", f"the model has {model.n_inputs} input(s), so name "
                                     f"{model.n_inputs - 1} other input column(s); got "
                                     f"{len(others)}")
    record = _load_columns(args.reference, args, inputs=others, output=args.column,
                           input_option="--others", input_role="another input",
                           output_option="--column", output_role="reference")
    fs = _model_fs(model, record, ui)
    ref_name, other_names = record.names[-1], record.names[:-1]
    r = record.columns[ref_name]
    oth = _stack(record, other_names) if other_names else None
    ui.status(f"compensating {record.n_samples} reference samples (sign mode "
              f"{args.sign_mode})")
    u = comp.compensate(r, other_inputs=oth)
    flags = comp.flags_
    counts = {f.name.lower(): int(np.count_nonzero(flags & f.value)) for f in
              (InverseFlag.GUARDED, InverseFlag.CLIPPED, InverseFlag.INCONSISTENT)}
    counts["ok"] = int(np.count_nonzero(flags == 0))
    if counts["ok"] == 0:
        raise CLIError(
            f"no sample of {record.source} could be compensated (flags: "
            + ", ".join(f"{k} {v}" for k, v in counts.items() if k != "ok")
            + "); is the reference within the model's output range"
            + (" and the actuator limits wide enough?" if counts["clipped"] else "?"))
    names = model.metadata.get("inputs")
    u_name = (names[comp.input - 1] if isinstance(names, list) and len(names) >= comp.input
              and isinstance(names[comp.input - 1], str) and names[comp.input - 1].strip()
              else f"x{comp.input}")
    if u_name in record.names or u_name == "flags":
        u_name = "u"
    # the model's own prediction of the compensated output (the plant replaced by the model)
    x = u[:, None] if oth is None else np.insert(oth, comp.input - 1, u, axis=1)
    y_model = model.free_run(x, r[: model.start], on_divergence="flag")
    track_nrmse = track_rmse = None
    if np.all(np.isfinite(y_model)) and np.ptp(r[model.start:]) > 0:
        track_nrmse = nrmse(r, y_model, skip=model.start)
        track_rmse = rmse(r, y_model, skip=model.start)
    cols: dict[str, Any] = {}
    if record.time is not None:
        cols["time"] = record.time
    cols[ref_name] = r
    cols.update({n: record.columns[n] for n in other_names})
    cols[u_name] = u
    cols["flags"] = flags.astype(np.float64)
    save_columns(out, cols, fs=fs)
    ui.say(f"compensating input {u_name} for {record.n_samples} samples of {record.source}: "
           f"min {np.min(u):.6g}, max {np.max(u):.6g}")
    ui.say("flags: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    ui.say(f"model-predicted tracking (model in place of the plant): nRMSE "
           f"{_fmt(track_nrmse)}, RMSE {_fmt(track_rmse)}")
    ui.say(f"input written to {out}")
    return {"command": "compensate", "n_samples": record.n_samples, "fs": fs,
            "input": comp.input,
            "input_column": u_name, "u_min": float(np.min(u)), "u_max": float(np.max(u)),
            "flags": counts, "model_tracking_nrmse": track_nrmse,
            "model_tracking_rmse": track_rmse, "output_file": str(out)}
