"""Peak memory of NARX identification at 10⁶ and 10⁷ samples (85 candidates).

Each size runs in a fresh subprocess (so peaks do not mix): eq. 13 (``paper_model()``)
driven by filtered noise (6 Hz at 800 Hz, RMS 2 V) plus 1 mV output noise, then
``identify(x, y, degree=2, y_lags=3, x_lags=3)`` — 85 candidate terms, FROLS + pruning.
Above ``hystnarx.limits.IDENTIFY_BLOCK_BYTES`` the regressor matrix is streamed in row
blocks (``hystnarx.narx.streaming``), so memory grows with the samples (the signals
themselves) but not with samples × candidates.

Reported per size: the process's peak resident set (``ru_maxrss``) after the data were made
and after identification, the size the full regressor matrix would have had, and the time.
Target: peak ≤ 2 GB at 10⁷ samples.

Usage::

    python benchmarks/bench_memory.py            # human-readable
    python benchmarks/bench_memory.py --json     # one JSON object (peak_gb_1e6, peak_gb_1e7, …)
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

TARGET_GB = 2.0


def _rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9  # KiB on Linux


def child(n: int) -> dict:
    import numpy as np

    from hystnarx.narx.identification import NARXIdentifier
    from hystnarx.narx.model import paper_model
    from hystnarx.signals import filtered_noise

    x = filtered_noise(n, fs=800.0, cutoff=6.0, rms=2.0, seed=1)
    y = paper_model().free_run(x, [0.0])
    y += 1e-3 * np.random.default_rng(2).standard_normal(n)
    data_gb = _rss_gb()
    est = NARXIdentifier(degree=2, y_lags=3, x_lags=3)
    t = time.perf_counter()
    est.fit(x, y)
    seconds = time.perf_counter() - t
    m = len(est.candidates_)
    return {"n": n, "candidates": m, "peak_gb": _rss_gb(), "data_gb": data_gb,
            "full_regressor_gb": n * m * 8 / 1e9, "seconds": seconds,
            "terms": len(est.model_.terms)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--sizes", default="1000000,10000000", help="comma-separated sample counts")
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child)))
        return
    out: dict = {"target_gb": TARGET_GB, "runs": []}
    for n in (int(float(s)) for s in args.sizes.split(",")):
        proc = subprocess.run([sys.executable, __file__, "--child", str(n)],
                              capture_output=True, text=True, check=True)
        run = json.loads(proc.stdout.strip().splitlines()[-1])
        out["runs"].append(run)
        out[f"peak_gb_{n:.0e}".replace("e+0", "e").replace("e+", "e")] = run["peak_gb"]
        if not args.json:
            print(f"{n:>10,} samples, {run['candidates']} candidates: peak RSS "
                  f"{run['peak_gb']:.2f} GB (data alone {run['data_gb']:.2f} GB; the full "
                  f"regressor matrix would be {run['full_regressor_gb']:.1f} GB), "
                  f"{run['seconds']:.1f} s, {run['terms']} terms selected")
    if "peak_gb_1e7" in out:
        out["ratio_to_target_1e7"] = out["peak_gb_1e7"] / TARGET_GB
    if args.json:
        print(json.dumps(out))
    elif "peak_gb_1e7" in out:
        print(f"peak at 1e7 / target {TARGET_GB} GB = {out['ratio_to_target_1e7']:.2f}")


if __name__ == "__main__":
    main()
