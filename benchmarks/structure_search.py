"""Automatic structure search (hystnarx.narx.search.structure_search) on two problems.

1. **The built-in circuit** (paper-dynamics preset behind the 16-bit DAQ, the
   identification record of ``hystnarx reproduce``: 30 s of 6 Hz filtered noise at 800 Hz):
   a grid over degree × y lags × x lags × the five sign sets (sign Δx, sign Δy, both,
   sign x, none) × criterion, each candidate by least squares (FROLS) and refined in free
   run; the last 25 % of the record is the validation part. The winner is scored once on
   the separate validation record of ``reproduce``.
2. **The Bouc–Wen benchmark** (Noël & Schoukens 2016; data loaded as benchmarks/boucwen.py
   does): the estimation record's four periods are four records; the last 25 % of each is
   held out for validation (free run from the period's start, the first 75 % as warm-up).
   Candidates: a small generic grid, explicit physics-motivated term sets (the
   discretised Bouc–Wen law, benchmarks/boucwen_notes.md §2) and an ARX model with a bank
   of Bouc–Wen operators of the output (``bouc_wen_operator_set``, shapes scaled by the
   training output's standard deviation), each by least squares, refined
   (``refine_free_run``) and pruned to ≤ 60 terms (``prune_free_run``) — all compete on the
   validation part. The test sets are scored once, at the end, on the selected model only
   (RMS in m over the whole record): the sweep in free run from its first ``max_lag``
   measured samples (the record starts at rest); the multisine, one steady-state period of
   a periodic input, in steady state — free run from rest over three periods of the test
   input, the last one scored (the convention of the PNLSS reference result). The multisine
   is also scored as benchmarks/boucwen.py does (free run from its first ``max_lag``
   measured samples), which gives a model with operator states a start-up transient:
   its operators start at 0 whatever the output's history.

Both searches run on 1 process (in the calling process) and on 2 local processes
(``hystnarx.execution.run_tasks``); the tables are checked identical and the wall-time ratio
is ``speedup_2_vs_1``. The 1-process run is the reference measured in the same run.
"Identical" allows 1e-6 relative differences in nRMSE (floating-point reductions in numpy
depend on memory alignment, which differs between processes; docs/search.md); the bitwise
comparison is printed too.

Run:  python benchmarks/structure_search.py [--quick] [--json] [--workers 1 2]
      [--skip-circuit] [--skip-boucwen]
With --json the JSON object goes to stdout and the tables to stderr.
Needs: the six official Bouc–Wen files in ../shared/data/boucwen (else that part is skipped).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from boucwen import PERIOD, _mono, _mul, _u, _y, hysteresis_candidates
from hystnarx.metrics import nrmse
from hystnarx.terms import parse_term

from hystnarx.datasets import load_boucwen
from hystnarx.errors import DataFileError
from hystnarx.experiments import ReproduceConfig, acquire
from hystnarx.narx.search import SIGN_SETS, bouc_wen_operator_set, structure_search

TARGET_RMSE = 1.2e-5  # m, both test sets (PNLSS 3-5-7: 1.21e-5 on the multisine)
MAX_TERMS = 60


# ----------------------------------------------------------------- Bouc–Wen term sets


def extended_candidates(
    y_lags: int = 4, u_lags: int = 4, *, sign_lags=(1,), absd_lags=(1,), third: bool = False
) -> list:
    """The physics set of benchmarks/boucwen.py with more sign(z) proxies and orders.

    ``sign_lags``: lags j of the sign(z) proxies sign(y[k-j]) in the d·sign(y)·v group;
    ``absd_lags``: lags of sign(dy) in the |d|·v group; ``third``: add the third-order
    terms d²·|d|·v and d²·d·sign(y)·v of the discretised rate-independent law (v in
    y[k-1], y[k-2]).
    """
    d = {parse_term("y[k-1]"): 1.0, parse_term("y[k-2]"): -1.0}
    ys = [_y(j) for j in range(1, y_lags + 1)]
    us = [_u(j) for j in range(0, u_lags + 1)]
    terms = set(hysteresis_candidates(y_lags, u_lags))
    for al in absd_lags:
        absd = _mul(_mono(f"sign(dy[k-{al}])"), d)
        for v in ys + us:
            terms.update(_mul(absd, v))
    for sl in sign_lags:
        ds = _mul(_mono(f"sign(y[k-{sl}])"), d)
        for v in ys + us[1:]:
            terms.update(_mul(ds, v))
    if third:
        absd = _mul(_mono("sign(dy[k-1])"), d)
        ds = _mul(_mono("sign(y[k-1])"), d)
        for v in ys[:2]:
            terms.update(_mul(_mul(_mul(d, d), absd), v))
            terms.update(_mul(_mul(_mul(d, d), ds), v))
    return sorted(terms)


def boucwen_term_sets(quick: bool, y_scale: float) -> dict[str, list]:
    operators = {"Bouc–Wen operators": bouc_wen_operator_set(y_scale, delay=1)}
    if quick:
        return {"physics L3": hysteresis_candidates(3, 3), **operators}
    return {
        **operators,
        "physics L4": hysteresis_candidates(4, 4),
        "physics L5": hysteresis_candidates(5, 5),
        "physics L4 +3rd": extended_candidates(4, 4, third=True),
        "physics L4 +sign lags": extended_candidates(4, 4, absd_lags=(1, 2), third=True),
    }


# ----------------------------------------------------------------- runs


def _key(rows):
    return [(r["name"], r["stage"], r["terms"], r["nrmse"], r["status"]) for r in rows]


def _same(a, b, rtol: float = 1e-6) -> bool:
    """Same rows in the same order, nRMSE equal to ``rtol`` (see docs/search.md)."""
    if len(a) != len(b):
        return False
    for ra, rb in zip(a, b):
        if ra[:3] != rb[:3] or ra[4] != rb[4]:
            return False
        if ra[3] != rb[3] and not abs(ra[3] - rb[3]) <= rtol * abs(ra[3]):
            return False
    return True


def timed_search(workers: list[int], *args, **kwargs):
    """Run the same search on each worker count; return the last result and wall times.

    ``same`` (tables equal to ``rtol`` 1e-6) and ``bitwise`` (exactly equal) compare
    the tables of all worker counts.
    """
    times, result, tables = {}, None, []
    for n in workers:
        t0 = time.perf_counter()
        result = structure_search(*args, n_workers=n, progress=True, **kwargs)
        times[n] = time.perf_counter() - t0
        tables.append(_key(result.rows))
    bitwise = all(t == tables[0] for t in tables)
    same = all(_same(t, tables[0]) for t in tables)
    if not bitwise:  # say where the tables differ
        for n, t in zip(workers, tables):
            diff = [(a, b) for a, b in zip(t, tables[0]) if a != b]
            if diff:
                print(f"{n} workers: {len(diff)} row(s) differ from {workers[0]}, first "
                      f"{diff[0][0]} vs {diff[0][1]}", file=sys.stderr)
    return result, times, same, bitwise


def run_circuit(quick: bool, workers: list[int]) -> dict:
    cfg = ReproduceConfig.quick() if quick else ReproduceConfig()
    data = acquire(cfg)
    grid = (
        dict(degrees=(1, 2), y_lags=(1,), x_lags=(1,), sign_sets=(("dx", "dy"), ("dx",), ()))
        if quick
        else dict(degrees=(1, 2, 3), y_lags=(1, 2), x_lags=(1, 2), sign_sets=SIGN_SETS)
    )
    res, times, same, bitwise = timed_search(
        workers, data["u_id"], data["y_id"], criteria=("bic",), refine=True,
        refine_options={"max_nfev": 50}, **grid,
    )
    m = res.best_model_
    y_sim = m.free_run(data["u_val"], data["y_val"], on_divergence="flag")
    test = float("inf") if not np.all(np.isfinite(y_sim)) else nrmse(
        data["y_val"], y_sim, skip=m.start)
    return {"result": res, "times": times, "same_table": same, "bitwise": bitwise,
            "test_nrmse": test,
            "n_candidates": sum(r["stage"] == "ls" for r in res.rows)}


def boucwen_score(model, u, y) -> float:
    """Free run from the first ``max_lag`` measured samples, the whole record scored."""
    yhat = model.free_run(u, y[: model.start], on_divergence="flag")
    if model.last_divergence_ is not None:
        return float("inf")
    return float(np.sqrt(np.mean((yhat - y) ** 2)))


def boucwen_score_steady(model, u, y, warmup_periods: int = 2) -> float:
    """A periodic record in steady state: free run from rest over ``warmup_periods`` + 1
    periods of ``u``, the last period scored."""
    yhat = model.free_run(np.tile(u, warmup_periods + 1), on_divergence="flag")
    if model.last_divergence_ is not None:
        return float("inf")
    return float(np.sqrt(np.mean((yhat[warmup_periods * len(u):] - y) ** 2)))


def training_scale(ys) -> float:
    """Standard deviation of the output over the training parts (the first 75 % of each
    record): the unit of the operators' shape grid, taken from the estimation data only."""
    return float(np.std(np.concatenate([y[: int(0.75 * len(y))] for y in ys])))


def run_boucwen(quick: bool, workers: list[int]) -> dict | None:
    try:
        data = load_boucwen()
    except DataFileError as exc:
        print(f"structure_search: Bouc–Wen part skipped ({exc})", file=sys.stderr)
        return None
    u_est, y_est = np.asarray(data.u_est), np.asarray(data.y_est)
    n_per = 2 if quick else len(u_est) // PERIOD
    xs = list(u_est[: n_per * PERIOD].reshape(n_per, PERIOD))
    ys = list(y_est[: n_per * PERIOD].reshape(n_per, PERIOD))
    grid = (
        dict(degrees=(1,), y_lags=(3,), x_lags=(3,), sign_sets=(("dy",),))
        if quick
        else dict(degrees=(1, 2), y_lags=(3,), x_lags=(4,), sign_sets=(("dy",), ("dx", "dy")))
    )
    res, times, same, bitwise = timed_search(
        workers, xs, ys, criteria=("aic",), term_set_criteria=("all",),
        term_sets=boucwen_term_sets(quick, training_scale(ys)), refine=True, prune=MAX_TERMS,
        refit=not quick,
        refine_options={"max_nfev": 30 if quick else 100},
        prune_options={"refine_nfev": 10 if quick else 20},
        validation_fraction=0.25, **grid,
    )
    m = res.best_model_
    u_ms, y_ms = np.asarray(data.u_val_multisine), np.asarray(data.y_val_multisine)
    u_sw, y_sw = np.asarray(data.u_val_sweep), np.asarray(data.y_val_sweep)
    return {  # the test sets, scored once on the selected model
        "result": res, "times": times, "same_table": same, "bitwise": bitwise,
        "rmse_multisine": boucwen_score_steady(m, u_ms, y_ms),
        "rmse_multisine_measured_start": boucwen_score(m, u_ms, y_ms),
        "rmse_sweep": boucwen_score(m, u_sw, y_sw),
        "n_terms": m.n_terms,
        "n_candidates": sum(r["stage"] == "ls" for r in res.rows),
    }


def _speedup(times: dict) -> float | None:
    return times[1] / times[2] if 1 in times and 2 in times else None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--quick", action="store_true", help="small grids, short data (smoke test)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--skip-circuit", action="store_true")
    p.add_argument("--skip-boucwen", action="store_true")
    p.add_argument("--rows", type=int, default=20, help="table rows printed")
    a = p.parse_args(argv)
    out: dict = {"quick": a.quick, "workers": a.workers}
    circ = None if a.skip_circuit else run_circuit(a.quick, a.workers)
    bw = None if a.skip_boucwen else run_boucwen(a.quick, a.workers)
    if circ is not None:
        best = circ["result"].best_
        out.update(
            circuit_wall_s={str(k): v for k, v in circ["times"].items()},
            circuit_speedup_2_vs_1=_speedup(circ["times"]),
            circuit_same_table=circ["same_table"],
            circuit_bitwise_identical=circ["bitwise"],
            circuit_n_candidates=circ["n_candidates"],
            circuit_best=best["name"] + " / " + best["stage"],
            circuit_best_terms=best["terms"],
            circuit_validation_nrmse=best["nrmse"],
            circuit_test_nrmse=circ["test_nrmse"],
            circuit_input_delay=circ["result"].input_delay_,
        )
    if bw is not None:
        best = bw["result"].best_
        out.update(
            boucwen_rmse_multisine=bw["rmse_multisine"],
            boucwen_rmse_multisine_measured_start=bw["rmse_multisine_measured_start"],
            boucwen_rmse_sweep=bw["rmse_sweep"],
            boucwen_n_terms=bw["n_terms"],
            boucwen_target_met=bool(
                bw["rmse_multisine"] <= TARGET_RMSE and bw["rmse_sweep"] <= TARGET_RMSE
                and bw["n_terms"] <= MAX_TERMS
            ),
            boucwen_best=best["name"] + " / " + best["stage"],
            boucwen_validation_rmse=best["rmse"],
            boucwen_wall_s={str(k): v for k, v in bw["times"].items()},
            boucwen_speedup_2_vs_1=_speedup(bw["times"]),
            boucwen_same_table=bw["same_table"],
            boucwen_bitwise_identical=bw["bitwise"],
            boucwen_n_candidates=bw["n_candidates"],
            boucwen_input_delay=bw["result"].input_delay_,
        )
    main_times = bw["times"] if bw is not None else (circ["times"] if circ else {})
    out["speedup_2_vs_1"] = _speedup(main_times)
    out["deterministic"] = all(r["same_table"] for r in (circ, bw) if r is not None)
    stream = sys.stderr if a.json else sys.stdout  # --json: the tables go to stderr
    for label, r in (("circuit", circ), ("Bouc–Wen", bw)):
        if r is None:
            continue
        walls = ", ".join(f"{k} process(es) {v:.1f} s" for k, v in r["times"].items())
        print(f"== {label}: {r['n_candidates']} candidates; wall time {walls}; "
              f"speed-up 2 vs 1: {_speedup(r['times']) or float('nan'):.2f}; "
              f"tables identical: {r['same_table']} (bitwise: {r['bitwise']})", file=stream)
        print(r["result"].table(max_rows=a.rows), file=stream)
    if circ is not None:
        print(f"circuit: selected {out['circuit_best']} ({out['circuit_best_terms']} terms), "
              f"free-run nRMSE validation part {out['circuit_validation_nrmse']:.4g}, "
              f"separate validation record {out['circuit_test_nrmse']:.4g}", file=stream)
    if bw is not None:
        print(f"Bouc–Wen: selected {out['boucwen_best']} ({bw['n_terms']} terms); test sets "
              f"(scored once): multisine {bw['rmse_multisine']:.3g} m in steady state "
              f"({bw['rmse_multisine_measured_start']:.3g} m from its first measured samples), "
              f"sweep {bw['rmse_sweep']:.3g} m; target ≤ {TARGET_RMSE:g} m on both with ≤ "
              f"{MAX_TERMS} terms: {'met' if out['boucwen_target_met'] else 'NOT met'}",
              file=stream)
    if a.json:
        print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
