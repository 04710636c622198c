"""identify_tf on random stable second-order systems with delay and 1 % output noise.

For each seeded case: ``K (b1 s + 1)/(s²/ωn² + 2ζ s/ωn + 1) · exp(−L s)`` in sample time
(ωn log-uniform in 0.03…0.6 rad/sample, ζ in 0.2…1.5, half the cases with a zero, L uniform
in 0…5 samples), excited by the input :func:`hystnarx.control.excitation_for_tf` proposes
from a perturbed prior model (ωn and L off by up to ±30 %), 1 % output noise (std of the
noise / std of the output). ``identify_tf(order=(2, 1), delay=None)`` estimates the delay.
Printed per case: the true and estimated delay, stability of the model, the fit nRMSE, the
nRMSE on fresh data (new input and new noise; the noise floor is 0.01) and on fresh
noise-free data, the poorly determined parameters and the time taken. The last lines time
orders (2, 0), (2, 1) and FOPDT on 16 000 samples.

Usage: ``python benchmarks/bench_tf.py [--cases 20] [--json]``
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings

import numpy as np

from hystnarx.control import TransferFunction, excitation_for_tf, identify_tf
from hystnarx.control.tf import (
    UnstableFitWarning,
    validate_tf,
)


def random_case(seed: int) -> tuple[TransferFunction, TransferFunction]:
    """A true system and a prior guess of it (sample time)."""
    rng = np.random.default_rng(seed)
    wn = 10 ** rng.uniform(math.log10(0.03), math.log10(0.6))
    zeta = rng.uniform(0.2, 1.5)
    K = rng.uniform(0.5, 3.0)
    b1 = rng.uniform(0.2, 2.0) / wn if rng.random() < 0.5 else 0.0
    L = rng.uniform(0.0, 5.0)
    num = [K * b1 * wn**2, K * wn**2] if b1 else [K * wn**2]
    true = TransferFunction(num, [1.0, 2 * zeta * wn, wn**2], delay=L, time_unit="samples")
    f = rng.uniform(0.7, 1.3, 2)
    wg = wn * f[0]
    prior = TransferFunction([wg**2], [1.0, 2 * zeta * wg, wg**2], delay=L * f[1],
                             time_unit="samples")
    return true, prior


def run_case(seed: int, fs: float = 800.0) -> dict:
    true, prior = random_case(seed)
    ex = excitation_for_tf(prior, fs=fs)
    rng = np.random.default_rng(10_000 + seed)
    u = ex.signal(seed=rng)
    y = true.simulate(u)
    yn = y + 0.01 * np.std(y) * rng.standard_normal(y.size)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnstableFitWarning)
        res = identify_tf(u, yn, fs=fs, order=(2, 1), time_unit="samples", delay=None)
    elapsed = time.perf_counter() - t0
    u2 = ex.signal(seed=rng)
    y2 = true.simulate(u2)
    y2n = y2 + 0.01 * np.std(y2) * rng.standard_normal(y2.size)
    fresh = validate_tf(res.tf, u2, y2n, initial="zero")
    fresh_clean = validate_tf(res.tf, u2, y2, initial="zero")
    return {
        "seed": seed, "wn": float(math.sqrt(true.den[-1])),
        "zeta": float(true.den[1] / (2 * math.sqrt(true.den[-1]))),
        "zero": bool(true.num.size > 1), "delay_true": true.delay,
        "delay_est": res.tf.delay, "stable": bool(res.tf.is_stable),
        "fit_nrmse": res.nrmse_, "fresh_nrmse": fresh, "fresh_clean_nrmse": fresh_clean,
        "poorly_determined": list(res.poorly_determined_), "n_samples": int(u.size),
        "cutoff_hz": ex.cutoff, "warnings": len(caught), "seconds": elapsed,
    }


def timing(n: int = 16_000) -> list[dict]:
    true = TransferFunction([0.01592, 0.05524], [1.0, 0.142, 0.05544], delay=3.0,
                            time_unit="samples")
    ex = excitation_for_tf(true, fs=800.0)
    rng = np.random.default_rng(7)
    u = ex.signal(seed=rng, n=n)
    y = true.simulate(u)
    y = y + 0.01 * np.std(y) * rng.standard_normal(n)
    out = []
    for order, delay in (((2, 0), 3.0), ((2, 1), 3.0), ((2, 1), None), ("fopdt", None)):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnstableFitWarning)
            res = identify_tf(u, y, fs=800.0, order=order, time_unit="samples", delay=delay)
        out.append({"order": str(order), "delay": "estimated" if delay is None else delay,
                    "n_samples": n, "seconds": time.perf_counter() - t0,
                    "nrmse": res.nrmse_, "stable": bool(res.tf.is_stable)})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=20)
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = ap.parse_args()
    rows = [run_case(s) for s in range(args.cases)]
    times = timing()
    summary = {
        "cases": len(rows), "all_stable": all(r["stable"] for r in rows),
        "max_fresh_nrmse": max(r["fresh_nrmse"] for r in rows),
        "max_delay_error": max(abs(r["delay_est"] - r["delay_true"]) for r in rows),
    }
    if args.json:
        print(json.dumps({"cases": rows, "timing": times, "summary": summary}, indent=2))
        return
    print(f"{'seed':>4} {'ωn':>6} {'ζ':>5} {'zero':>4} {'L true':>6} {'L est':>6} {'stable':>6} "
          f"{'fit':>7} {'fresh':>7} {'clean':>7} {'N':>6} {'s':>5}  poorly determined")
    for r in rows:
        print(f"{r['seed']:4d} {r['wn']:6.3f} {r['zeta']:5.2f} {'yes' if r['zero'] else 'no':>4} "
              f"{r['delay_true']:6.2f} {r['delay_est']:6.2f} {r['stable']!s:>6} "
              f"{r['fit_nrmse']:7.4f} {r['fresh_nrmse']:7.4f} {r['fresh_clean_nrmse']:7.4f} "
              f"{r['n_samples']:6d} {r['seconds']:5.2f}  {','.join(r['poorly_determined'])}")
    print(f"all stable: {summary['all_stable']}; max fresh nRMSE {summary['max_fresh_nrmse']:.4f}"
          f" (noise floor 0.01); max |L error| {summary['max_delay_error']:.2f} samples")
    for t in times:
        print(f"order {t['order']:>7}, delay {t['delay']!s:>9}: {t['seconds']:.2f} s on "
              f"{t['n_samples']} samples (nRMSE {t['nrmse']:.4f}, stable {t['stable']})")


if __name__ == "__main__":
    main()
