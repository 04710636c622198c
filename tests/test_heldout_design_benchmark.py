"""benchmarks/heldout_design.py runs and reports every cell (slow: one design per structure)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_heldout_design_on_the_negative_gain_plant():
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "heldout_design.py"), "--json",
         "--plants", "negative-duhem"], capture_output=True, text=True, check=True, timeout=600)
    rows = json.loads(out.stdout)["rows"]
    assert [r["structure"] for r in rows] == ["series", "feedforward"]
    for r in rows:
        assert "error" not in r, r
        assert r["reverse_acting_pid"] and r["goal_met"]
        warned = any("PID alone tracks" in w for w in r["warnings"])
        assert r["compensation_pays"] == (not warned)
        if warned:
            assert r["sine_rmse"] > r["pid_sine_rmse"]
