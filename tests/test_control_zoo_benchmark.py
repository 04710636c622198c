"""Smoke test of benchmarks/control_zoo.py (--quick: the backlash plant, three methods)."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _bench_module():
    spec = importlib.util.spec_from_file_location(
        "bench_control_zoo", REPO / "benchmarks" / "control_zoo.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_quick_run_prints_the_json_keys(capsys, tmp_path):
    bench = _bench_module()
    bench.main(["--quick", "--json", "--workers", "1", "--plot", str(tmp_path)])
    out = json.loads(capsys.readouterr().out)
    for key in ("ratio_vs_pid_min", "ratio_vs_pi_inverse_on_pi", "paper_structure_best_nrmse",
                "plants", "targets_met"):
        assert key in out
    row = out["plants"]["backlash"]
    assert set(row["methods"]) == set(bench.QUICK_METHODS)
    assert row["pid_bandwidth_hz"] > 0
    for cell in row["methods"].values():
        assert set(cell["rmse"]) == {"steps", "sine_0.125bw", "sine_0.25bw", "sine_0.5bw",
                                     "multisine"}
        assert all(v is not None and math.isfinite(v) for v in cell["rmse"].values())
        assert cell["u_within_limits"] and not cell["nan"]
        assert cell["design_wall_s"] > 0
        small = cell["design_small_steps_overshoot_pct"]
        assert small is not None and small >= 0.0
    # the targets are stated in words, met or not
    assert any(n.startswith(("met", "MISSED")) for n in row["targets"]["notes"])
    # on a backlash the inverse beats the PID alone by far at half its bandwidth (an
    # independent bound: the PID alone cannot cross the dead band quickly)
    assert out["ratio_vs_pid_min"] > 3.0
    assert (tmp_path / "control_zoo_bars.png").is_file()
    assert (tmp_path / "control_zoo_frequency.png").is_file()


def test_bandwidth_of_a_known_loop():
    """−3 dB of CG/(1+CG) for G = 1/s (an integrator), C = kp: T = kp/(s + kp)."""
    from hystnarx.control.pid import PIDGains
    from hystnarx.control.tf import TransferFunction

    bench = _bench_module()
    g = TransferFunction([1.0], [1.0, 0.0], time_unit="samples")
    bw = bench.closed_loop_bandwidth(PIDGains(kp=0.05, ki=0.0, time_unit="samples"), g, 1000.0)
    assert math.isclose(bw, 0.05 * 1000.0 / (2 * math.pi), rel_tol=5e-3)


def test_best_structure_within_the_overshoot_target():
    bench = _bench_module()

    def cell(rmse, overshoot, nan=False, inside=True):
        return {"rmse": {"sine_0.5bw": rmse}, "overshoot_pct": overshoot, "nan": nan,
                "u_within_limits": inside}

    row = {"plant": "x", "methods": {
        "pid": cell(1.0, 0.0),
        "narx-ff-consistent": cell(0.01, 20.0),  # best RMSE, overshoots
        "narx-series-consistent": cell(0.1, 4.0),  # best within the target
        "narx-series-previous": cell(0.05, 3.0, nan=True),  # a NaN: never chosen
        "narx-ff-previous": cell(0.02, 2.0, inside=False),  # beyond the actuator's limits
    }}
    assert bench.best_narx(row) == "narx-ff-consistent"
    assert bench.best_narx_within_overshoot(row) == "narx-series-consistent"
    t = bench.targets(row)
    assert math.isclose(t["ratio_vs_pid_within_overshoot"], 10.0)
    assert not t["all_met"]  # the targets stay on the best-RMSE structure
    assert any(n.startswith("information: the best structure") for n in t["notes"])
    row["methods"]["narx-series-consistent"]["overshoot_pct"] = 6.0
    assert bench.best_narx_within_overshoot(row) is None


def test_targets_quote_the_designs_own_small_steps_only_where_overshoot_matters():
    bench = _bench_module()

    def cell(rmse, overshoot, small):
        return {"rmse": {"sine_0.5bw": rmse}, "overshoot_pct": overshoot, "nan": False,
                "u_within_limits": True, "design_small_steps_overshoot_pct": small}

    def quoted(overshoot, small):
        row = {"plant": "x", "methods": {"pid": cell(1.0, 0.0, 0.0),
                                         "narx-ff-consistent": cell(0.1, overshoot, small)}}
        notes = [n for n in bench.targets(row)["notes"] if "own small steps" in n]
        return notes[0] if notes else None

    assert quoted(2.0, 3.0) is None  # both within the target: nothing to say
    assert "12.5 %" in quoted(2.0, 12.5)  # the design's steps see what the zoo's do not
    assert "3.0 %" in quoted(8.0, 3.0)  # the zoo's steps miss; the design's did not warn
    assert quoted(8.0, None) is None  # not measured (a diverged loop)
