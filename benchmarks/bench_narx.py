"""hystnarx vs SysIdentPy 0.9.0: FROLS fit time, free-run time, and the selected terms.

Same data, same candidate set (polynomial degree 2, lags 2, no sign terms — a model
SysIdentPy can express), LS estimator, AIC, SysIdentPy's first-minimum rule and 15 nested
sizes on both sides (hystnarx with ``prune=False``, i.e. plain FROLS). Both timings are
measured in this run, after one warm-up call each (so numba compilation is excluded; the
first-call time is printed separately).

Run:  python benchmarks/bench_narx.py [--sizes 20000 100000] [--repeat 3] [--json]
Needs: pip install -e ".[bench]"   (sysidentpy 0.9.0 requires numpy <= 2.3.5)
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from hystnarx.narx.identification import NARXIdentifier
from hystnarx.narx.interop import from_sysidentpy


def make_data(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """SysIdentPy's tutorial system y_k = 0.2 y_{k-1} + 0.1 y_{k-1} x_{k-1} + 0.9 x_{k-2} + e_k."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, n)
    e = 0.01 * rng.standard_normal(n)
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = 0.2 * y[k - 1] + 0.1 * y[k - 1] * x[k - 1] + 0.9 * x[k - 2] + e[k]
    return x, y


def best_of(fn, repeat: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def run_size(n: int, repeat: int) -> dict:
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.parameter_estimation import LeastSquares

    x, y = make_data(n)
    X, Y = x[:, None], y[:, None]

    def fit_sip():
        m = FROLS(
            order_selection=True,
            n_info_values=15,
            ylag=2,
            xlag=2,
            info_criteria="aic",
            estimator=LeastSquares(),
            basis_function=Polynomial(degree=2),
        )
        return m.fit(X=X, y=Y)

    def fit_ours():
        return (
            NARXIdentifier(
                degree=2,
                y_lags=2,
                x_lags=2,
                sign_signals=(),
                criterion="aic",
                max_terms=15,
                prune=False,
            )
            .fit(x, y)
            .model_
        )

    t0 = time.perf_counter()
    fit_ours()
    first_call = time.perf_counter() - t0
    fit_sip()
    t_sip_fit, sip = best_of(fit_sip, repeat)
    t_fit, ours = best_of(fit_ours, repeat)

    t_sip_sim, y_sip = best_of(lambda: sip.predict(X=X, y=Y[:2]).ravel(), repeat)
    t0 = time.perf_counter()
    ours.free_run(x, y)
    t_sim, y_ours = best_of(lambda: ours.free_run(x, y), repeat)

    sip_model = from_sysidentpy(sip.final_model, sip.theta)
    same = set(sip_model.terms) == set(ours.terms)
    return {
        "n_samples": n,
        "fit_s": t_fit,
        "sysidentpy_fit_s": t_sip_fit,
        "fit_speedup": t_sip_fit / t_fit,
        "free_run_s": t_sim,
        "sysidentpy_free_run_s": t_sip_sim,
        "free_run_speedup": t_sip_sim / t_sim,
        "free_run_us_per_sample": 1e6 * t_sim / n,
        "sysidentpy_free_run_us_per_sample": 1e6 * t_sip_sim / n,
        "same_terms": bool(same),
        "n_terms": ours.n_terms,
        "max_abs_coef_diff": float(
            np.max(
                np.abs(
                    np.array([ours.coefficient(t) for t in sip_model.terms])
                    - sip_model.coefficients
                )
            )
        )
        if same
        else None,
        "max_abs_free_run_diff": float(np.max(np.abs(y_ours - y_sip))) if same else None,
        "first_call_s": first_call,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--sizes", type=int, nargs="+", default=[20_000, 100_000])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    try:
        import sysidentpy  # noqa: F401
    except ImportError:
        print(
            "bench_narx: sysidentpy is not installed (pip install -e '.[bench]')", file=sys.stderr
        )
        return 2
    results = [run_size(n, a.repeat) for n in a.sizes]
    last = results[-1]
    if a.json:
        out = {k: last[k] for k in ("free_run_speedup", "fit_speedup", "same_terms")}
        out["n_samples"] = last["n_samples"]
        out["cases"] = results
        print(json.dumps(out, indent=2))
        return 0
    print(
        f"{'N':>8} {'fit ours':>10} {'fit SIP':>10} {'ratio':>7} {'sim ours':>10} "
        f"{'sim SIP':>10} {'ratio':>7} {'same terms':>10}"
    )
    for r in results:
        print(
            f"{r['n_samples']:>8} {r['fit_s']:>9.4f}s {r['sysidentpy_fit_s']:>9.4f}s "
            f"{r['fit_speedup']:>6.1f}x {r['free_run_s']:>9.5f}s "
            f"{r['sysidentpy_free_run_s']:>9.4f}s "
            f"{r['free_run_speedup']:>6.0f}x {r['same_terms']!s:>10}"
        )
    print(f"first call (compilation included): {results[0]['first_call_s']:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
