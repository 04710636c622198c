"""benchmarks/prefilter_tradeoff.py runs and reports the diagnosis it is cited for (slow:
an identification and two designs)."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_prefilter_tradeoff_on_the_bouc_wen_actuator():
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "prefilter_tradeoff.py"), "--json"],
        capture_output=True, text=True, check=True, timeout=900)
    res = json.loads(out.stdout)
    rows = {r["prefilter"]: r for r in res["rows"]}
    assert rows["designed"]["overshoot_pct"] <= 5.0
    # the inverse itself tracks the half-bandwidth sine far better than the PID alone ...
    assert rows["none"]["ratio_vs_pid"] >= 3.0
    # ... and the designed prefilter is what loses it (benchmarks/README.md)
    assert rows["designed"]["ratio_vs_pid"] < 3.0
    assert math.isfinite(res["fopdt_time_constant_samples"])
    for r in rows.values():
        assert set(r["rmse"]) == {"sine_0.125bw", "sine_0.25bw", "sine_0.5bw"}
        assert math.isfinite(r["tuning_steps_overshoot_pct"])
    # the conflict benchmarks/README.md states: no acceleration limit both passes the
    # half-bandwidth sine (≥ 3×) and keeps the design's small steps within 5 %, while the
    # tuning steps pass all of them
    accel = [r for r in rows.values() if r["prefilter"].startswith("accel")]
    assert accel and all(r["tuning_steps_overshoot_pct"] <= 4.0 for r in accel)
    assert not any(r["ratio_vs_pid"] >= 3.0 and r["small_steps_overshoot_pct"] <= 5.0
                   for r in accel)
    assert any(r["ratio_vs_pid"] >= 3.0 for r in accel)
