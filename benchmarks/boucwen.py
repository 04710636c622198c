"""The public Bouc–Wen hysteretic benchmark (Noël & Schoukens 2016) with hystnarx and SysIdentPy.

Pipeline (hystnarx):

1. Candidates from the term algebra: a linear ARX part ``y[k-1..4]``, ``x1[k..k-4]`` and
   physics-motivated hysteresis regressors (the Bouc–Wen law ż = αẏ − β|ẏ|z(γ + δ sign(ẏ z))
   discretised with d = y[k-1] − y[k-2] ≈ ẏ/fs and the proxy sign(z) ≈ sign(y[k-1])):
   ``|d|·v``, ``d·sign(y)·v``, ``d²·v`` and ``|d|·d·sign(y)·v`` for lagged outputs/inputs v,
   with ``|d| = sign(dy[k-1])·(y[k-1] − y[k-2])``. Each such regressor is expanded into the
   monomials of the term algebra (``sign(dy[k-1])*y[k-1]*y[k-2]`` …), which PolynomialNARX
   represents exactly.
2. Structure: the full physics set (default, 61 terms; least squares on the 4-period
   estimation record), or FROLS (ERR + AIC, ``--structure frols``) over those candidates.
3. Coefficients: :func:`hystnarx.narx.refine.refine_free_run` — minimise the free-run error of
   two periods of the estimation input against the 4-period average of y_est (noise
   7.3e-6 → 3.7e-6 m), the first period being warm-up (not scored).
4. Optional (``--max-terms N``): :func:`hystnarx.narx.refine.prune_free_run` — backward
   elimination by that same free-run error down to N terms (and further while the error
   stays within ``--prune-tol`` of the full model's), then a final refinement.

SysIdentPy 0.9.0 runs in the same script on the same data: FROLS, polynomial degree 3,
ylag = xlag = 3, LeastSquares, AIC, ``n_info_values=25`` (the README's reference setting).

Scoring (the same function for both tools): free-run simulation of the given test input;
initial conditions are the first ``max_lag`` samples of the measured test output (the NARX
state; SysIdentPy's own free-run convention), and the whole record is scored, RMS in m.
For the sweep (from rest) these samples are ≈ 0, i.e. a simulation from rest. Two further
multisine conventions are printed for reference: steady state (test input repeated 3×
from zero initial conditions, last period scored) and from rest (zero initial conditions,
one period). Times: best of ``--repeat`` after a warm-up call (numba compilation excluded).

Run:  python benchmarks/boucwen.py [--quick] [--structure frols|physics] [--max-terms N]
      [--prune-tol TOL] [--lags L] [--json]
Needs: the six official files in ../shared/data/boucwen, and pip install -e ".[bench]"
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable

import numpy as np

from hystnarx.datasets import load_boucwen
from hystnarx.errors import DivergenceError
from hystnarx.narx.identification import NARXIdentifier
from hystnarx.narx.model import PolynomialNARX
from hystnarx.narx.refine import prune_free_run, refine_free_run
from hystnarx.narx.terms import Term, parse_term

PERIOD = 8192
REFERENCE = [  # README of the data set: free-run RMS error (m), multisine / sweep
    ("linear ARX (README)", 1.6e-4, 1.6e-4),
    ("SysIdentPy FROLS deg 3 lags 3 (README)", 1.39e-4, 1.37e-4),
    ("PNLSS degree 2, 34 par. (Noël 2017)", 5.4e-5, None),
    ("PNLSS degrees 3-5-7, 217 par. (Noël 2017)", 1.21e-5, None),
]

# ----------------------------------------------------------------- candidate terms

Poly = dict[Term, float]


def _mono(*texts: str) -> Poly:
    return {parse_term("*".join(texts)): 1.0}


def _mul(a: Poly, b: Poly) -> Poly:
    out: Poly = {}
    for ta, ca in a.items():
        for tb, cb in b.items():
            t = Term.of(ta.factors + tb.factors)
            # Term.of merges repeated factors; no sign factor repeats in the products used
            out[t] = out.get(t, 0.0) + ca * cb
    return {t: c for t, c in out.items() if c != 0.0}


def _y(lag: int) -> Poly:
    return _mono(f"y[k-{lag}]")


def _u(lag: int) -> Poly:
    return _mono("x1[k]" if lag == 0 else f"x1[k-{lag}]")


def hysteresis_candidates(
    y_lags: int = 4, u_lags: int = 4, *, second_order: bool = True, sign_lag: int = 1
) -> list[Term]:
    """The physics-motivated candidate set (monomials), see the module docstring.

    ``sign_lag`` is the lag of the sign(z) proxy ``sign(y[k-sign_lag])`` (2 is the notes'
    λ = −1: sign(y[k-1] − d) = sign(y[k-2])). ``second_order`` adds the d² and
    |d|·d·sign(y) groups (second-order terms of the discretised rate-independent Bouc–Wen
    law; benchmarks/boucwen_notes.md §2).
    """
    d = {parse_term("y[k-1]"): 1.0, parse_term("y[k-2]"): -1.0}
    absd = _mul(_mono("sign(dy[k-1])"), d)
    ds = _mul(_mono(f"sign(y[k-{sign_lag}])"), d)
    ys = [_y(j) for j in range(1, y_lags + 1)]
    us = [_u(j) for j in range(0, u_lags + 1)]
    groups: list[Poly] = [*ys, *us]
    groups += [_mul(absd, v) for v in ys + us]
    groups += [_mul(ds, v) for v in ys + us[1:]]
    if second_order:
        few = [*ys[:3], us[1]]
        groups += [_mul(_mul(d, d), v) for v in few]
        groups += [_mul(_mul(absd, ds), v) for v in few]
    terms: set[Term] = set()
    for g in groups:
        terms.update(g)
    return sorted(terms)


# ----------------------------------------------------------------- scoring


def score(simulate: Callable[[np.ndarray, np.ndarray], np.ndarray], u, y) -> float:
    """RMS free-run error (m): ``simulate(u, y_measured)`` takes its ICs from y_measured."""
    try:
        yhat = simulate(u, y)
    except DivergenceError:
        return float("inf")
    e = yhat - y
    return float(np.sqrt(np.mean(e * e))) if np.all(np.isfinite(e)) else float("inf")


def ours_sim(model: PolynomialNARX) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    return lambda u, y: model.free_run(u, y[: model.start])


def multisine_variants(model: PolynomialNARX, u, y) -> dict[str, float]:
    """Steady-state (3 periods from zero, last scored) and from-rest multisine errors."""
    out = {}
    try:
        ys = model.free_run(np.tile(u, 3))[-len(u) :]
        out["steady"] = float(np.sqrt(np.mean((ys - y) ** 2)))
    except DivergenceError:
        out["steady"] = float("inf")
    try:
        yr = model.free_run(u)
        out["rest"] = float(np.sqrt(np.mean((yr - y) ** 2)))
    except DivergenceError:
        out["rest"] = float("inf")
    return out


def best_of(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


# ----------------------------------------------------------------- identification


def fit_hystnarx(
    u_est: np.ndarray,
    y_est: np.ndarray,
    *,
    structure: str = "physics",
    n_periods_ls: int = 4,
    refine_periods: int = 2,
    max_nfev: int = 100,
    y_lags: int = 4,
    u_lags: int = 4,
    max_terms: int | None = None,
    prune_tol: float = 0.0,
) -> tuple[PolynomialNARX, dict]:
    """Identify the benchmark model: FROLS/LS structure, then free-run refinement.

    ``u_est``/``y_est`` hold whole periods of 8192 samples. LS uses the first
    ``n_periods_ls`` periods; the refinement simulates ``refine_periods`` periods of the
    input against the period average of the output, scoring all but the first period
    (all of it when ``refine_periods == 1``; initial conditions from the average).
    With ``max_terms``, the refined model is then pruned by free-run error on the same
    data (:func:`~hystnarx.narx.refine.prune_free_run`, tolerance ``prune_tol``) and refined
    once more.
    """
    n_per = len(u_est) // PERIOD
    cands = hysteresis_candidates(y_lags, u_lags)
    ident = NARXIdentifier(
        terms=cands,
        selection="frols" if structure == "frols" else "none",
        criterion="aic",
        prune=False,  # backward pruning costs ~6 s here and made the free-run error worse
    )
    n_ls = min(n_periods_ls, n_per) * PERIOD
    ident.fit(u_est[:n_ls], y_est[:n_ls])
    m_ls = ident.model_
    u_p = u_est[:PERIOD]
    y_avg = y_est[: n_per * PERIOD].reshape(n_per, PERIOD).mean(axis=0)
    x_r = np.tile(u_p, refine_periods)
    y_r = np.tile(y_avg, refine_periods)
    skip = PERIOD if refine_periods > 1 else 0
    m_oe, info = refine_free_run(m_ls, x_r, y_r, skip=skip, max_nfev=max_nfev)
    out = {"ls_model": m_ls, "refine": info, "n_candidates": len(cands), "prune": None}
    if max_terms is not None and m_oe.n_terms > max_terms:
        m_p, pinfo = prune_free_run(m_oe, x_r, y_r, skip=skip, max_terms=max_terms, tol=prune_tol)
        m_oe, info = refine_free_run(m_p, x_r, y_r, skip=skip, max_nfev=max_nfev)
        out.update(prune=pinfo, refine=info)
    return m_oe, out


def fit_sysidentpy(u_est: np.ndarray, y_est: np.ndarray):
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.parameter_estimation import LeastSquares

    m = FROLS(
        order_selection=True,
        n_info_values=25,
        ylag=3,
        xlag=3,
        info_criteria="aic",
        estimator=LeastSquares(),
        basis_function=Polynomial(degree=3),
    )
    return m.fit(X=u_est[:, None], y=y_est[:, None])


def sip_sim(sip, max_lag: int) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    return lambda u, y: sip.predict(X=u[:, None], y=y[:max_lag, None]).ravel()


# ----------------------------------------------------------------- main


def run(
    quick: bool,
    structure: str,
    repeat: int,
    with_sysidentpy: bool,
    max_terms: int | None = None,
    prune_tol: float = 0.0,
    lags: int = 4,
) -> dict:
    data = load_boucwen()
    u_est, y_est = np.asarray(data.u_est), np.asarray(data.y_est)
    u_ms, y_ms = np.asarray(data.u_val_multisine), np.asarray(data.y_val_multisine)
    u_sw, y_sw = np.asarray(data.u_val_sweep), np.asarray(data.y_val_sweep)
    opts = (
        dict(structure=structure, n_periods_ls=2, refine_periods=1, max_nfev=40)
        if quick
        else dict(structure=structure)
    )
    opts.update(max_terms=max_terms, prune_tol=prune_tol, y_lags=lags, u_lags=lags)
    fit = lambda: fit_hystnarx(u_est, y_est, **opts)  # noqa: E731
    t0 = time.perf_counter()
    fit()  # warm-up (numba compilation / cache load)
    first_call = time.perf_counter() - t0
    t_fit, (model, extra) = best_of(fit, repeat)
    sim = ours_sim(model)
    t_sim, _ = best_of(lambda: sim(u_sw, y_sw), repeat)
    m_ls: PolynomialNARX = extra["ls_model"]
    info = extra["refine"]
    out = {
        "quick": quick,
        "structure": structure,
        "rmse_multisine": score(sim, u_ms, y_ms),
        "rmse_sweep": score(sim, u_sw, y_sw),
        "n_terms": model.n_terms,
        "fit_s": t_fit,
        "sim_sweep_s": t_sim,
        "first_call_s": first_call,
        "n_candidates": extra["n_candidates"],
        "ls_rmse_multisine": score(ours_sim(m_ls), u_ms, y_ms),
        "ls_rmse_sweep": score(ours_sim(m_ls), u_sw, y_sw),
        "refine_nfev": info.nfev,
        "refine_s": info.time_s,
        "refine_fit_rms": info.rms_final,
        "multisine_conventions": multisine_variants(model, u_ms, y_ms),
    }
    pinfo = extra["prune"]
    if pinfo is not None:
        # the elimination path scored on the test sets (each step after its short
        # refinement; the returned model had a final refinement on top)
        out["max_terms"] = max_terms
        out["prune_tol"] = prune_tol
        out["prune_s"] = pinfo.time_s
        out["prune_path"] = [
            {
                "n_terms": st.n_terms,
                "fit_rms": st.rms,
                "rmse_multisine": score(ours_sim(m := st.model(model.n_inputs)), u_ms, y_ms),
                "rmse_sweep": score(ours_sim(m), u_sw, y_sw),
                "removed": None if st.removed is None else str(st.removed),
            }
            for st in pinfo.path
        ]
    if with_sysidentpy:
        n_sip = 2 * PERIOD if quick else len(u_est)  # quick: the same 2 periods as our LS
        fit_sip = lambda: fit_sysidentpy(u_est[:n_sip], y_est[:n_sip])  # noqa: E731
        t_sip_fit, sip = best_of(fit_sip, 1 if quick else max(1, repeat - 1))
        max_lag = int(sip.max_lag)
        ssim = sip_sim(sip, max_lag)
        ssim(u_ms, y_ms)  # warm-up
        t_sip_sim, _ = best_of(lambda: ssim(u_sw, y_sw), 1 if quick else repeat)
        out.update(
            {
                "sysidentpy_rmse_multisine": score(ssim, u_ms, y_ms),
                "sysidentpy_rmse_sweep": score(ssim, u_sw, y_sw),
                "sysidentpy_n_terms": len(sip.final_model),
                "sysidentpy_fit_s": t_sip_fit,
                "sysidentpy_sim_sweep_s": t_sip_sim,
            }
        )
        from hystnarx.narx.interop import from_sysidentpy

        try:
            sip_model = from_sysidentpy(sip.final_model, sip.theta)
            out["sysidentpy_multisine_conventions"] = multisine_variants(sip_model, u_ms, y_ms)
        except Exception as exc:  # conversion is informative only
            out["sysidentpy_multisine_conventions"] = {"error": str(exc)}
        out["fit_speedup"] = t_sip_fit / t_fit
        out["sim_speedup"] = t_sip_sim / t_sim
        out["error_ratio_multisine"] = out["sysidentpy_rmse_multisine"] / out["rmse_multisine"]
        out["error_ratio_sweep"] = out["sysidentpy_rmse_sweep"] / out["rmse_sweep"]
    out["_model"] = model
    return out


def _fmt(v: float | None) -> str:
    return "–" if v is None else f"{v:.3g}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--quick", action="store_true", help="shortened run (2 LS periods, 1 OE)")
    p.add_argument("--structure", choices=("physics", "frols"), default="physics")
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument(
        "--max-terms",
        type=int,
        help="prune by free-run error (prune_free_run) down to at most this many terms",
    )
    p.add_argument(
        "--prune-tol",
        type=float,
        default=0.0,
        help="with --max-terms: keep pruning while the fit RMS stays within (1+tol)× the "
        "full model's (default 0: stop at --max-terms)",
    )
    p.add_argument("--lags", type=int, default=4, help="y and x1 lags of the candidates")
    p.add_argument("--no-sysidentpy", action="store_true", help="skip the SysIdentPy run")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--save-model", help="write the identified model (JSON) to this path")
    a = p.parse_args(argv)
    with_sip = not a.no_sysidentpy
    if with_sip:
        try:
            import sysidentpy  # noqa: F401
        except ImportError:
            print(
                "boucwen: sysidentpy is not installed (pip install -e '.[bench]')", file=sys.stderr
            )
            return 2
    r = run(a.quick, a.structure, max(1, a.repeat), with_sip, a.max_terms, a.prune_tol, a.lags)
    model = r.pop("_model")
    if a.save_model:
        model.save(a.save_model)
    if a.json:
        print(json.dumps(r, indent=2))
        return 0
    print(
        f"Bouc–Wen benchmark, free-run RMS error (m); {'quick' if a.quick else 'full'} run, "
        f"structure={a.structure}"
    )
    print(f"{'method':<48} {'multisine':>10} {'sweep':>10} {'terms':>6} {'fit s':>8} {'sim s':>8}")
    for name, ms, sw in REFERENCE:
        print(f"{name:<48} {_fmt(ms):>10} {_fmt(sw):>10}")
    if with_sip:
        print(
            f"{'SysIdentPy 0.9.0 FROLS deg 3 lags 3 (this run)':<48} "
            f"{_fmt(r['sysidentpy_rmse_multisine']):>10} {_fmt(r['sysidentpy_rmse_sweep']):>10} "
            f"{r['sysidentpy_n_terms']:>6} {r['sysidentpy_fit_s']:>8.2f} "
            f"{r['sysidentpy_sim_sweep_s']:>8.3f}"
        )
    print(
        f"{'hystnarx FROLS/LS only (this run)':<48} {_fmt(r['ls_rmse_multisine']):>10} "
        f"{_fmt(r['ls_rmse_sweep']):>10}"
    )
    label = "hystnarx + refine_free_run (this run)"
    if "prune_path" in r:
        label = "hystnarx + refine + prune_free_run (this run)"
    print(
        f"{label:<48} {_fmt(r['rmse_multisine']):>10} "
        f"{_fmt(r['rmse_sweep']):>10} {r['n_terms']:>6} {r['fit_s']:>8.2f} "
        f"{r['sim_sweep_s']:>8.4f}"
    )
    mc = r["multisine_conventions"]
    print(
        f"multisine, other conventions (ours): steady state {_fmt(mc['steady'])}, "
        f"from rest {_fmt(mc['rest'])}"
    )
    if with_sip:
        sc = r["sysidentpy_multisine_conventions"]
        if "steady" in sc:
            print(
                f"multisine, other conventions (SysIdentPy): steady state "
                f"{_fmt(sc['steady'])}, from rest {_fmt(sc['rest'])}"
            )
        print(
            f"ratios SysIdentPy/ours: error multisine {r['error_ratio_multisine']:.1f}x, "
            f"sweep {r['error_ratio_sweep']:.1f}x; fit time {r['fit_speedup']:.1f}x; "
            f"simulation time {r['sim_speedup']:.0f}x"
        )
    if "prune_path" in r:
        print(f"free-run pruning path ({r['prune_s']:.1f} s; fit RMS, test errors):")
        for st in r["prune_path"]:
            print(
                f"  {st['n_terms']:>3} terms  fit {st['fit_rms']:.3g}  multisine "
                f"{_fmt(st['rmse_multisine'])}  sweep {_fmt(st['rmse_sweep'])}  "
                f"removed {st['removed']}"
            )
    print(
        f"candidates {r['n_candidates']}, refinement {r['refine_nfev']} evaluations "
        f"{r['refine_s']:.2f} s, first call {r['first_call_s']:.2f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
