"""Smoke test of benchmarks/structure_search.py (--quick, one process)."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "boucwen"


def _bench_module():
    spec = importlib.util.spec_from_file_location(
        "bench_structure_search", REPO / "benchmarks" / "structure_search.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.skipif(not (DATA / "uest_multisine.mat").is_file(),
                    reason="../shared/data/boucwen is absent")
def test_quick_run_prints_the_json_keys(capsys):
    bench = _bench_module()
    assert bench.main(["--quick", "--json", "--workers", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("boucwen_rmse_multisine", "boucwen_rmse_sweep", "boucwen_n_terms",
                "speedup_2_vs_1", "circuit_validation_nrmse", "deterministic"):
        assert key in out
    assert out["speedup_2_vs_1"] is None  # one worker count only
    assert math.isfinite(out["boucwen_rmse_multisine"]) and math.isfinite(out["boucwen_rmse_sweep"])
    # the quick search (2 periods) selects the Bouc–Wen operator set on the held-out part,
    # and it meets the target on both test sets, scored once
    assert out["boucwen_best"].startswith("Bouc–Wen operators")
    assert out["boucwen_rmse_multisine"] < 1.2e-5 and out["boucwen_rmse_sweep"] < 1.2e-5
    assert out["boucwen_n_terms"] <= 60 and out["boucwen_target_met"]
    assert out["circuit_validation_nrmse"] < 1.0
