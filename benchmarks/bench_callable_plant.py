"""Cost per sample of a Python plant (CallablePlant, slow path) against the compiled path.

Both simulate the same first-order lag for N samples; prints µs per sample and the ratio,
``--json`` one JSON object. Run: ``python benchmarks/bench_callable_plant.py``.
"""

import argparse
import json
import math
import time

import numpy as np
from numba import njit

from hystnarx.plants.base import CompiledPlant, Plant


class PyLag:
    fs = 800.0

    def __init__(self):
        self.a = math.exp(-1.0 / (0.02 * self.fs))
        self.y = 0.0

    def reset(self):
        self.y = 0.0
        return self.y

    def step(self, u):
        self.y = self.a * self.y + (1.0 - self.a) * u
        return self.y


@njit(cache=True)
def lag_step(params, state, u):
    state[0] = params[0] * state[0] + (1.0 - params[0]) * u
    return state[0]


class FastLag(Plant):
    def __init__(self, fs=800.0):
        super().__init__()
        self.fs = fs
        self.a = math.exp(-1.0 / (0.02 * fs))

    def compiled(self):
        return CompiledPlant(lag_step, np.array([self.a]), np.zeros(1), 0.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("-n", type=int, default=200_000)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    u = np.sin(np.arange(a.n) / 50.0)
    slow, fast = Plant.from_callable(PyLag()), FastLag()
    fast.simulate(u[:10])  # compile
    t0 = time.perf_counter()
    ys = slow.simulate(u)
    t1 = time.perf_counter()
    yf = fast.simulate(u)
    t2 = time.perf_counter()
    assert np.allclose(ys, yf)
    res = {"n": a.n, "slow_us_per_sample": 1e6 * (t1 - t0) / a.n,
           "fast_us_per_sample": 1e6 * (t2 - t1) / a.n, "ratio": (t1 - t0) / (t2 - t1)}
    print(json.dumps(res) if a.json else
          f"slow {res['slow_us_per_sample']:.3f} µs/sample, fast "
          f"{res['fast_us_per_sample']:.4f} µs/sample, ratio {res['ratio']:.0f}×")


if __name__ == "__main__":
    main()
