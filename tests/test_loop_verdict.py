"""The closed-loop verdict (settled / limit cycle / not settled) and the divergence limit."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hystnarx.closedloop import DIVERGENCE_FACTOR, closed_loop
from hystnarx.control.pid import PID
from hystnarx.control.verdict import VERDICTS, loop_verdict
from hystnarx.errors import DivergenceError
from hystnarx.plants import Backlash


def _step(n=800, level=2.0):
    return np.where(np.arange(n) < 10, 0.0, level)


def test_verdict_rules_on_synthetic_signals():
    r = _step()
    k = np.arange(r.size)
    settled = r * (1 - np.exp(-k / 30.0))
    assert loop_verdict(r, settled, settled).verdict == "settled"
    oscillating = r + 0.5 * np.sin(k / 3.0)
    assert loop_verdict(r, oscillating, oscillating).verdict == "limit cycle"
    offset = r * 0.9
    assert loop_verdict(r, offset, offset).verdict == "not settled"
    decaying = r + 0.5 * np.exp(-k / 2000.0)  # still outside the band, no oscillation
    assert loop_verdict(r, decaying, decaying).verdict == "not settled"
    bang = np.where(k % 20 < 10, 10.0, -10.0)
    v = loop_verdict(r, offset, bang, u_min=-10, u_max=10)
    assert v.verdict == "limit cycle" and v.limit_switches >= 4


def test_verdict_moving_reference_is_not_a_limit_cycle_by_error_alone():
    k = np.arange(2000)
    r = np.sin(k / 40.0)
    lagging = np.sin((k - 2) / 40.0)
    v = loop_verdict(r, lagging, lagging)
    assert v.verdict == "not settled" and v.alternations == 0
    assert loop_verdict(r, r, r).verdict == "settled"


def test_verdict_band_widened_by_noise():
    rng = np.random.default_rng(3)
    r = _step()
    y = r + 0.05 * rng.standard_normal(r.size) * (np.arange(r.size) > 100)
    assert loop_verdict(r, y, y).verdict == "limit cycle"
    assert loop_verdict(r, y, y, noise_rms=0.05).verdict == "settled"


def test_closed_loop_verdicts_on_a_lag_and_a_backlash():
    r = _step(2000, 1.0)
    lag = Backlash(half_width=0.0)  # a first-order lag
    res = closed_loop(lag, r, pid=PID(0.5, 0.05, dt=1), u_min=-5, u_max=5)
    assert res.verdict == "settled"
    assert res.verdict in VERDICTS
    # an integrating controller on a backlash hunts (classic backlash limit cycle)
    res = closed_loop(Backlash(half_width=1.0), r, pid=PID(4.0, 0.4, dt=1), u_min=-5,
                      u_max=5)
    assert res.verdict in ("limit cycle", "not settled")
    assert res.assess().verdict == res.verdict


def test_default_divergence_limit_is_relative_to_the_reachable_range():
    plant = Backlash(half_width=0.0)
    r = np.r_[0.0, np.ones(400)]
    with pytest.raises(DivergenceError) as exc:  # unstable P gain, no actuator limits
        closed_loop(plant, r, pid=PID(500.0, dt=1))
    reach = max(abs(v) for v in plant.output_range)
    assert exc.value.stage == "plant"
    assert f"{DIVERGENCE_FACTOR * max(1.0, reach):g}" in str(exc.value)


def test_cli_loop_prints_the_verdict(tmp_path, capsys):
    from hystnarx.cli import main
    from hystnarx.narx.model import paper_model

    model = tmp_path / "eq13.json"
    paper_model().save(model)
    argv = ["loop", "--plant", "model:eq13", "--model", str(model)]
    assert main([*argv, "--kp", "0.02", "--ki", "0.01", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["verdict"] in VERDICTS and out["verdict_reason"]
    assert main([*argv, "--kp", "1e308", "--json"]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert captured.out == ""
    assert err[-1].startswith("hystnarx: error: closed loop diverged in the PID at sample")
    # a reference beyond limits.MAX_RANGE_MAGNITUDE is refused up front (the tracking
    # metrics of a 1e308 reference overflow, whatever the loop does)
    for more in ([], ["--model", str(model)]):
        assert main(["loop", "--reference", "step:1e308", *more, "--json"]) == 2
        captured = capsys.readouterr()
        assert captured.out == ""
        assert captured.err.strip().splitlines()[-1].startswith(
            "hystnarx: error: --reference: reaches 1e+308")


def test_deprecated_design_loop_for_is_a_thin_wrapper_over_design_loop(monkeypatch):
    import hystnarx.loop_design as ld
    from hystnarx.errors import InputError
    from hystnarx.narx.model import textbook_model

    seen = {}

    def fake(plant, **kw):
        seen.update(kw, plant=plant)
        return "design"

    monkeypatch.setattr(ld, "design_loop", fake)
    plant = textbook_model().as_plant(fs=800.0)
    with pytest.warns(DeprecationWarning, match="design_loop"):
        assert ld.design_loop_for(plant, u_min=-4.0, u_max=5.0, seed=3) == "design"
    assert seen == {"plant": plant, "u_min": -4.0, "u_max": 5.0, "seed": 3,
                    "compare_uncompensated": False}
    with pytest.warns(DeprecationWarning), pytest.raises(InputError, match="plant"):
        ld.design_loop_for("not a plant")


@pytest.mark.slow
def test_loop_design_on_another_plant_is_deterministic_and_judged():
    from hystnarx.closedloop import closed_loop as run
    from hystnarx.design import designed_loop
    from hystnarx.design.simulate import prefiltered
    from hystnarx.loop_design import describe, design_loop_for
    from hystnarx.narx.model import textbook_model

    plant = textbook_model().as_plant(fs=800.0)  # a plant other than the circuit
    with pytest.warns(DeprecationWarning):
        a = design_loop_for(plant, seed=3)
        b = design_loop_for(plant, seed=3)
    assert a.gains == b.gains and a.model == b.model
    assert describe(a) == describe(b)
    blocks = designed_loop(a)
    r = np.r_[np.zeros(10), np.full(790, 2.0)]
    res = run(plant, prefiltered(plant, r, blocks.reference_rate, blocks.reference_accel),
              pid=blocks.pid,
              compensator=blocks.compensator, u_min=-10, u_max=10, u_rest=blocks.u_rest)
    # not every design settles (benchmarks/loop_design.py counts them); none passes silently
    assert res.verdict in ("settled", "limit cycle", "not settled")
    assert np.all(np.abs(res.u) <= 10)
