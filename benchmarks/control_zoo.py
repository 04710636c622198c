"""Control benchmark across hysteretic plants: the NARX inverse against what engineers use.

For every plant of the zoo (``hystnarx.plants.make_plant``: ``prandtl-ishlinskii``,
``bouc-wen-actuator``, ``backlash``, ``circuit:diode-backlash``, ``circuit:paper-dynamics``)
and every method, the loop is designed by the one design procedure
(:func:`hystnarx.design.prepare_design` + :func:`hystnarx.design.design_variant`, the path
of ``hystnarx design``; default goal: SIMC PI, ≤ 5 % overshoot on its tuning steps) and then
run on fresh references:

methods
    ``pid``: (a) the PID alone, tuned on the uncompensated plant's TF;
    ``pi-ff`` / ``pi-series``: (b) a Prandtl–Ishlinskii model identified from the design's
    excitation record (:func:`hystnarx.baselines.identify_pi_baseline`: 10 plays,
    2nd-order lag, output error, weights ≥ 0) with Kuhnen's inverse as feed-forward + PID
    (``pi-ff``, the issue's baseline) or in series (PID → inverse → plant);
    ``narx-series-consistent``, ``narx-series-previous``, ``narx-ff-consistent``,
    ``narx-ff-previous``: (c) the NARX inverse (eq. 16) of the model of
    :func:`hystnarx.inverse.identify_for_compensation`, both sign modes, both structures.
references (not used by the design; the step levels are drawn with seed ``SEED`` + plant
    index, the design's excitations use seeds 1–6)
    ``steps``: 0.15 → 0.85 of the reachable output range, then eight levels inside it
    alternating in direction (inner-loop reversals), 2 s each; sines ``mid + 0.35 span
    sin(2π f t)`` at 1/8, 1/4 and 1/2 of the PID alone's closed-loop bandwidth (−3 dB of
    ``|CG / (1 + CG)|`` on the TF it was tuned on), four periods, the first not scored;
    ``multisine``: the paper's Fig. 10 multi-sine (``signals.paper_reference("multi")``)
    scaled to ``mid ± 0.4 span``, 4 s.
metrics per cell
    tracking RMSE on each reference (output unit), on the steps the worst overshoot (%),
    steady-state error (% of the step), ripple (% of the step) and the mean control effort
    (total variation of ``u`` per second; :func:`hystnarx.control.loopquality.step_quality`),
    the share of samples at an actuator limit, and the wall time of identification + design
    (the shared stages a method needs plus its own); in the JSON also the worst overshoot
    on the design's own small steps from rest (``design_small_steps_overshoot_pct``,
    ``procedure.SELECTION_LEVELS``: what the design's warnings quote), which the targets
    table quotes where the overshoot target is missed.

Targets (issue "A control benchmark across hysteretic plants"): on every plant the best
NARX-inverse structure (by RMSE on the half-bandwidth sine) reduces that RMSE ≥ 3× against
the PID alone, with ≤ 5 % overshoot on the steps and no NaN; it is within 1.5× of the PI
inverse (feed-forward) on the Prandtl–Ishlinskii plant and better than it on the Bouc–Wen
and circuit plants. The table says per plant which target is met and which is missed.

``paper_structure_best_nrmse``: the best free-run validation nRMSE of eq. 13's structure on
any circuit preset, from :func:`hystnarx.paper_structure.paper_structure_on_circuit` (the
function behind ``benchmarks/paper_structure.py``).

Usage::

    python benchmarks/control_zoo.py [--quick] [--json] [--markdown] [--plot DIR]
                                     [--workers N] [--plants NAME ...]

``--quick``: the backlash plant, the PID alone, the PI inverse (feed-forward) and the NARX
inverse (series, consistent), a 6 s identification record; no paper-structure fits.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from hystnarx.baselines import identify_pi_baseline
from hystnarx.control.loopquality import step_quality
from hystnarx.control.pid import controller_tf
from hystnarx.design import design_variant, prepare_design
from hystnarx.design.procedure import VERIFY_LEVELS, selection_steps_overshoot
from hystnarx.errors import DivergenceError, HystnarxError
from hystnarx.execution import run_tasks
from hystnarx.plants import make_plant
from hystnarx.plants.circuit import PRESETS
from hystnarx.signals import paper_reference

PLANTS = ("prandtl-ishlinskii", "bouc-wen-actuator", "backlash", "circuit:diode-backlash",
          "circuit:paper-dynamics")
#: Actuator range of the circuit plants (the DAQ's ±10 V, as ``hystnarx reproduce``).
CIRCUIT_RANGE = (-10.0, 10.0)
METHODS = ("pid", "pi-ff", "pi-series", "narx-series-consistent", "narx-series-previous",
           "narx-ff-consistent", "narx-ff-previous")
NARX = tuple(m for m in METHODS if m.startswith("narx"))
QUICK_METHODS = ("pid", "pi-ff", "narx-series-consistent")
SINE_FRACTIONS = (0.125, 0.25, 0.5)
SEED = 20261215
HOLD_S = 2.0
SINE_AMPLITUDE = 0.35
MULTI_AMPLITUDE = 0.4
PREROLL_S = 1.0
TARGET_RATIO_VS_PID = 3.0
TARGET_OVERSHOOT_PCT = 5.0
TARGET_VS_PI_ON_PI = 1.5


# ---------------------------------------------------------------------------- references
def closed_loop_bandwidth(gains, tf, fs: float) -> float:
    """−3 dB frequency (Hz) of ``CG / (1 + CG)`` (C the PI, G the TF, both in samples)."""
    c = controller_tf(gains.kp, gains.ki, gains.kd, gains.tf, time_unit="samples")
    w = np.logspace(-6, np.log10(np.pi), 4000)
    lg = c.freqresp(w) * tf.freqresp(w)
    mag = np.abs(lg / (1.0 + lg))
    below = np.nonzero(mag < 1.0 / math.sqrt(2.0))[0]
    w_bw = w[below[0]] if below.size else np.pi
    return float(w_bw * fs / (2.0 * np.pi))


def step_reference(y_range, fs: float, seed: int):
    """Levels (output unit) and the reference: a major swing, then alternating inner steps."""
    lo, hi = y_range
    span = hi - lo
    rng = np.random.default_rng(seed)
    fr = [0.15, 0.85]
    x = 0.5
    for i in range(8):
        size = rng.uniform(0.06, 0.3)
        x = x + size if i % 2 == 0 else x - size
        x = float(np.clip(x, 0.2, 0.8))
        fr.append(x)
    levels = [lo + f * span for f in fr]
    hold = round(HOLD_S * fs)
    start = lo + 0.5 * span
    r = np.concatenate([np.full(hold, start)] + [np.full(hold, v) for v in levels])
    return np.array(levels), r, hold, start


def sine_reference(y_range, fs: float, freq: float):
    lo, hi = y_range
    mid, span = 0.5 * (lo + hi), hi - lo
    pre = round(PREROLL_S * fs)
    n = round(4.0 / freq * fs)
    t = np.arange(n) / fs
    wave = mid + SINE_AMPLITUDE * span * np.sin(2 * np.pi * freq * t)
    r = np.concatenate([np.full(pre, mid), wave])
    return r, pre + round(1.0 / freq * fs)  # score from the second period on


def multisine_reference(y_range, fs: float):
    lo, hi = y_range
    mid, span = 0.5 * (lo + hi), hi - lo
    m = paper_reference("multi", duration=4.0, fs=fs)
    m = mid + MULTI_AMPLITUDE * span * m / np.max(np.abs(m))
    pre = round(PREROLL_S * fs)
    return np.concatenate([np.full(pre, m[0]), m]), pre


# ---------------------------------------------------------------------------- one plant
def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _num(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def _evaluate(design, refs: dict, lo: float, hi: float, fs: float) -> dict:
    out: dict = {"rmse": {}, "nan": False}
    sat = []
    for key, ref in refs.items():
        r, skip = ref["r"], ref["skip"]
        try:
            res = design.track(r)
        except DivergenceError:
            out["rmse"][key] = math.inf
            out["nan"] = True
            continue
        if not (np.all(np.isfinite(res.y)) and np.all(np.isfinite(res.u))):
            out["nan"] = True
        out["rmse"][key] = _rms(res.y[skip:] - r[skip:])
        span_u = hi - lo
        sat.append(np.mean((res.u <= lo + 1e-9 * span_u) | (res.u >= hi - 1e-9 * span_u)))
        out["u_within_limits"] = bool(np.all((res.u >= lo) & (res.u <= hi)))
        if key == "steps":
            hold, levels = ref["hold"], ref["levels"]
            prev = [ref["start"], *levels[:-1]]
            q = [step_quality(res.y[(i + 1) * hold:(i + 2) * hold],
                              res.u[(i + 1) * hold:(i + 2) * hold], level=float(lv),
                              fs=fs, y_initial=float(p0))
                 for i, (lv, p0) in enumerate(zip(levels, prev, strict=True))]
            out["overshoot_pct"] = max(s.overshoot_pct for s in q)
            out["sse_pct"] = max(s.sse_pct for s in q)
            out["ripple_pct"] = max(s.ripple_pct for s in q)
            out["effort_per_s"] = float(np.mean([s.effort for s in q]))
            out["settled_steps"] = int(sum(math.isfinite(s.settling_time) for s in q))
    out["saturated_fraction"] = float(np.mean(sat)) if sat else math.nan
    return out


def _method_kwargs(method: str, pi_model) -> dict:
    if method == "pid":
        return {"compensator": None}
    if method.startswith("pi-"):
        return {"compensator": pi_model.loop_compensator,
                "compensator_source": "identified Prandtl–Ishlinskii model + Kuhnen inverse",
                "structure": "feedforward" if method == "pi-ff" else "series"}
    _, structure, mode = method.split("-")
    return {"compensator": "narx", "structure": "series" if structure == "series"
            else "feedforward", "sign_mode": mode}


def plant_task(shared, config, seed) -> dict:
    """All methods on one plant (a :func:`run_tasks` task; returns numbers only)."""
    warnings.simplefilter("ignore")
    name, methods, ident_s, index = (config["plant"], config["methods"],
                                     config["identification_s"], config["index"])
    kw = {"u_min": CIRCUIT_RANGE[0], "u_max": CIRCUIT_RANGE[1]} if name.startswith(
        "circuit") else {}
    plant = make_plant(name)
    t0 = time.perf_counter()
    # the plants run in parallel: each identification searches in its own process only
    inputs = prepare_design(plant, seed=0, identification_s=ident_s,
                            n_workers=config.get("search_workers"), **kw)
    row = evaluate_plant(inputs, name, methods, index)
    row["task_wall_s"] = time.perf_counter() - t0
    return row


def evaluate_plant(inputs, name: str, methods, index: int) -> dict:
    """Every method designed on the shared ``inputs`` and run on the fresh references."""
    shared_t = inputs.timings
    fs = inputs.fs
    lo, hi = inputs.input_range
    t = time.perf_counter()
    pi_model, pi_note = identify_pi_baseline(inputs.u_id, inputs.y_id)
    pi_fit_s = time.perf_counter() - t
    designs = {}
    rows: dict = {}
    for method in methods:
        try:
            designs[method] = design_variant(inputs, **_method_kwargs(method, pi_model))
        except HystnarxError as exc:
            rows[method] = {"error": f"{type(exc).__name__}: {exc}"}
    pid = designs["pid"]
    bw = closed_loop_bandwidth(pid.gains, pid.tf, fs)
    levels, r_steps, hold, start = step_reference(inputs.output_range, fs, SEED + index)
    refs = {"steps": {"r": r_steps, "skip": hold, "hold": hold, "levels": levels,
                      "start": start}}
    for f in SINE_FRACTIONS:
        r, skip = sine_reference(inputs.output_range, fs, f * bw)
        refs[f"sine_{f:g}bw"] = {"r": r, "skip": skip}
    r, skip = multisine_reference(inputs.output_range, fs)
    refs["multisine"] = {"r": r, "skip": skip}
    common = shared_t["excitation_s"] + shared_t["output_range_s"] + shared_t["plant_tf_s"]
    for method, d in designs.items():
        row = _evaluate(d, refs, lo, hi, fs)
        extra = (shared_t.get("identification_s", 0.0) if method.startswith("narx") else
                 pi_fit_s if method.startswith("pi-") else 0.0)
        row.update({
            "design_wall_s": common + extra + d.timings["design_s"],
            "design_stable": bool(d.verification.stable),
            "design_overshoot_pct": _num(d.verification.overshoot_pct),
            "kp": d.gains.kp, "ki": d.gains.ki,
            "reference_rate": _num(d.tuning.reference_rate),
            "tuning_target_met": bool(d.tuning.target_met),
            "design_small_steps_overshoot_pct": _num(_design_small_steps(d)),
        })
        rows[method] = row
    return {"plant": name, "fs": fs, "input_range": [lo, hi],
            "output_range": list(inputs.output_range), "pid_bandwidth_hz": bw,
            "sine_hz": {f"sine_{f:g}bw": f * bw for f in SINE_FRACTIONS},
            "narx_model": None if inputs.ident is None else str(inputs.ident.model.terms),
            "pi_note": pi_note, "pi_fit_s": pi_fit_s, "shared_timings_s": shared_t,
            "methods": rows}


def _design_small_steps(design) -> float:
    """Worst overshoot (%) of the designed loop on the design's own small steps from rest
    (``procedure.SELECTION_LEVELS``, 6-12 % of the range; what its warnings quote)."""
    run = design.verification.step_run
    if run is None:
        return math.inf
    hold = run.y.shape[0] // (len(VERIFY_LEVELS) + 1)
    try:
        return selection_steps_overshoot(design.runner, design.gains, hold)
    except DivergenceError:
        return math.inf


def paper_task(shared, config, seed) -> dict:
    """eq. 13's structure on every circuit preset (hystnarx.paper_structure)."""
    from hystnarx.paper_structure import paper_structure_on_circuit

    warnings.simplefilter("ignore")
    out = {}
    for preset in PRESETS:
        try:
            fit = paper_structure_on_circuit(preset)
            out[preset] = fit.best_nrmse
        except HystnarxError:
            out[preset] = math.inf
    return {"paper_structure": out}


def _task(shared, config, seed):
    return paper_task(shared, config, seed) if config["plant"] == "paper-structure" \
        else plant_task(shared, config, seed)


# ---------------------------------------------------------------------------- summary
def best_narx(row: dict, key: str = "sine_0.5bw") -> str | None:
    cand = [(m, row["methods"][m]["rmse"][key]) for m in NARX
            if m in row["methods"] and "rmse" in row["methods"][m]]
    cand = [c for c in cand if math.isfinite(c[1])]
    return min(cand, key=lambda c: c[1])[0] if cand else None


def targets(row: dict) -> dict:
    """Per plant: the issue's targets, met or missed, in words."""
    m = row["methods"]
    best = best_narx(row)
    out: dict = {"best_narx": best}
    if best is None:
        out["notes"] = ["no NARX-inverse loop ran"]
        return out
    half = "sine_0.5bw"
    b = m[best]
    notes = []
    ratio = m["pid"]["rmse"][half] / b["rmse"][half]
    out["ratio_vs_pid"] = ratio
    notes.append(f"{'met' if ratio >= TARGET_RATIO_VS_PID else 'MISSED'}: RMSE at ½ bandwidth "
                 f"{ratio:.2f}× lower than the PID alone (target ≥ {TARGET_RATIO_VS_PID:g}×)")
    ov = b.get("overshoot_pct", math.inf)
    notes.append(f"{'met' if ov <= TARGET_OVERSHOOT_PCT else 'MISSED'}: step overshoot "
                 f"{ov:.1f} % (target ≤ {TARGET_OVERSHOOT_PCT:g} %)")
    small = b.get("design_small_steps_overshoot_pct")
    if small is not None and max(ov, small) > TARGET_OVERSHOOT_PCT:
        notes.append(f"information: on the design's own small steps from rest (6–12 % of the "
                     f"range) this loop overshoots {small:.1f} %")
    ok = not b["nan"] and b.get("u_within_limits", False)
    notes.append(f"{'met' if ok else 'MISSED'}: no NaN, actuator within its limits")
    if "pi-ff" in m and "rmse" in m["pi-ff"]:
        vs = b["rmse"][half] / m["pi-ff"]["rmse"][half]
        out["ratio_vs_pi_inverse"] = vs
        if row["plant"] == "prandtl-ishlinskii":
            notes.append(f"{'met' if vs <= TARGET_VS_PI_ON_PI else 'MISSED'}: NARX / PI-inverse "
                         f"RMSE {vs:.2f} (target ≤ {TARGET_VS_PI_ON_PI:g} on its home ground)")
        elif row["plant"] != "backlash":
            notes.append(f"{'met' if vs < 1 else 'MISSED'}: NARX / PI-inverse RMSE {vs:.2f} "
                         "(target < 1)")
        else:
            notes.append(f"information: NARX / PI-inverse RMSE {vs:.2f} (no target)")
    within = best_narx_within_overshoot(row)
    out["best_narx_within_overshoot"] = within
    if within is not None:
        w = m["pid"]["rmse"][half] / m[within]["rmse"][half]
        out["ratio_vs_pid_within_overshoot"] = w
        if within != best:
            notes.append(f"information: the best structure with ≤ {TARGET_OVERSHOOT_PCT:g} % "
                         f"overshoot on these steps is {within}, {w:.2f}× lower RMSE at ½ "
                         "bandwidth than the PID alone (chosen on the test references, so "
                         "no target)")
    out["notes"] = notes
    out["all_met"] = all(not n.startswith("MISSED") for n in notes)
    return out


def best_narx_within_overshoot(row: dict, key: str = "sine_0.5bw") -> str | None:
    """The NARX structure of least RMSE among those within the overshoot target, with no
    NaN and the actuator within its limits (information: it is picked on the test steps)."""
    ok = [(k, c["rmse"][key]) for k, c in row["methods"].items()
          if k in NARX and "rmse" in c and c.get("overshoot_pct", math.inf)
          <= TARGET_OVERSHOOT_PCT and not c["nan"] and c.get("u_within_limits", False)
          and math.isfinite(c["rmse"][key])]
    return min(ok, key=lambda c: c[1])[0] if ok else None


def summarise(rows: list[dict], paper: dict | None) -> dict:
    plants = {r["plant"]: r for r in rows}
    for r in rows:
        r["targets"] = targets(r)
    ratios = [r["targets"].get("ratio_vs_pid") for r in rows]
    ratios = [x for x in ratios if x is not None]
    pi = plants.get("prandtl-ishlinskii")
    vs_pi = None if pi is None else pi["targets"].get("ratio_vs_pi_inverse")
    vs_best_pi = None
    if pi is not None and pi["targets"]["best_narx"]:
        best = pi["methods"][pi["targets"]["best_narx"]]["rmse"]["sine_0.5bw"]
        pis = [pi["methods"][k]["rmse"]["sine_0.5bw"] for k in ("pi-ff", "pi-series")
               if k in pi["methods"] and "rmse" in pi["methods"][k]]
        vs_best_pi = best / min(pis) if pis else None
    return {
        "ratio_vs_pid_min": min(ratios) if ratios else None,
        "ratio_vs_pi_inverse_on_pi": vs_pi,
        "ratio_vs_best_pi_inverse_on_pi": vs_best_pi,
        "paper_structure_best_nrmse": None if paper is None else min(paper.values()),
        "paper_structure_per_preset": paper,
        "targets_met": {r["plant"]: r["targets"].get("all_met", False) for r in rows},
        "plants": plants,
    }


# ---------------------------------------------------------------------------- output
def _f(v, fmt=".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return format(v, fmt)


def markdown(result: dict) -> str:
    lines = ["| plant | method | RMSE ⅛ bw | ¼ bw | ½ bw | multi-sine | steps | overshoot % | "
             "SSE % | ripple % | effort /s | sat. % | design s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, row in result["plants"].items():
        for method, c in row["methods"].items():
            if "error" in c:
                lines.append(f"| {name} | {method} | error: {c['error']} |" + " |" * 11)
                continue
            rm = c["rmse"]
            lines.append(
                f"| {name} | {method} | {_f(rm['sine_0.125bw'])} | {_f(rm['sine_0.25bw'])} | "
                f"{_f(rm['sine_0.5bw'])} | {_f(rm['multisine'])} | {_f(rm['steps'])} | "
                f"{_f(c.get('overshoot_pct'), '.1f')} | {_f(c.get('sse_pct'), '.2f')} | "
                f"{_f(c.get('ripple_pct'), '.2f')} | {_f(c.get('effort_per_s'))} | "
                f"{_f(100 * c['saturated_fraction'], '.1f')} | {_f(c['design_wall_s'], '.1f')} |")
    lines += ["", "| plant | PID-alone bandwidth (Hz) | best NARX structure | targets |",
              "|---|---|---|---|"]
    for name, row in result["plants"].items():
        t = row["targets"]
        lines.append(f"| {name} | {row['pid_bandwidth_hz']:.3g} | {t['best_narx']} | "
                     + "; ".join(t["notes"]) + " |")
    lines += ["", f"ratio_vs_pid_min = {_f(result['ratio_vs_pid_min'])}, "
              f"ratio_vs_pi_inverse_on_pi = {_f(result['ratio_vs_pi_inverse_on_pi'])}, "
              f"paper_structure_best_nrmse = {_f(result['paper_structure_best_nrmse'], '.4f')}"]
    return "\n".join(lines)


def plot(result: dict, out_dir: str | os.PathLike) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plants = result["plants"]
    n = len(plants)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.6), squeeze=False)
    for ax, (name, row) in zip(axes[0], plants.items(), strict=True):
        ms = [m for m, c in row["methods"].items() if "rmse" in c]
        x = np.arange(len(ms))
        for j, (key, lab) in enumerate((("sine_0.5bw", "sine ½ bw"),
                                        ("multisine", "multi-sine"), ("steps", "steps"))):
            ax.bar(x + (j - 1) * 0.27, [row["methods"][m]["rmse"][key] for m in ms], 0.27,
                   label=lab)
        ax.set_xticks(x, ms, rotation=60, ha="right", fontsize=7)
        ax.set_yscale("log")
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("tracking RMSE")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    bars = out / "control_zoo_bars.png"
    fig.savefig(bars, dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.4), squeeze=False)
    for ax, (name, row) in zip(axes[0], plants.items(), strict=True):
        keys = list(row["sine_hz"])
        f = [row["sine_hz"][k] for k in keys]
        for m, c in row["methods"].items():
            if "rmse" in c:
                ax.loglog(f, [c["rmse"][k] for k in keys], "o-", label=m)
        ax.set_xlabel("sine frequency (Hz)")
        ax.set_title(f"{name} (PID bw {row['pid_bandwidth_hz']:.2g} Hz)", fontsize=9)
        ax.set_ylabel("tracking RMSE")
    axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    freq = out / "control_zoo_frequency.png"
    fig.savefig(freq, dpi=110)
    plt.close(fig)
    return [str(bars), str(freq)]


def _clean(v):
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, np.generic):
        return _clean(v.item())
    return v


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a subset in well under a minute")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--markdown", action="store_true", help="print the Markdown table")
    ap.add_argument("--plot", metavar="DIR", help="write the figures into DIR")
    ap.add_argument("--workers", type=int, default=2, help="local worker processes")
    ap.add_argument("--plants", nargs="+", choices=PLANTS, help="a subset of the plants")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.quick:
        names, methods, ident_s = args.plants or ["backlash"], QUICK_METHODS, 6.0
    else:
        names, methods, ident_s = args.plants or list(PLANTS), METHODS, 20.0
    configs = [{"plant": p, "methods": methods, "identification_s": ident_s,
                "index": PLANTS.index(p), "search_workers": 1 if args.workers > 1 else None}
               for p in names]
    if not args.quick:
        configs.append({"plant": "paper-structure"})
    results = run_tasks(_task, configs, n_workers=min(args.workers, len(configs)),
                        progress=not (args.json or args.markdown))
    rows, paper = [], None
    for res in results:
        if res.error is not None:
            raise RuntimeError(f"task {res.config} failed: {res.error}\n{res.traceback}")
        if "paper_structure" in res.value:
            paper = res.value["paper_structure"]
        else:
            rows.append(res.value)
    result = summarise(rows, paper)
    result.update({"quick": bool(args.quick), "workers": args.workers,
                   "wall_s": time.perf_counter() - t0})
    if args.plot:
        result["figures"] = plot(result, args.plot)
    result = _clean(result)
    if args.json:
        print(json.dumps(result))
    elif args.markdown:
        print(markdown(result))
    else:
        print(markdown(result))
        print(f"\nwall time {result['wall_s']:.0f} s on {args.workers} worker(s)")
    return result


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
