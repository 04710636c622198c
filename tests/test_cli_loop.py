"""``hystnarx loop``: the default loop designed by ``design_loop``, and ``--adaptive``."""

from __future__ import annotations

import json

import pytest

from hystnarx.cli import main


def _json(capsys) -> dict:
    return json.loads(capsys.readouterr().out)


def test_default_loop_is_designed_by_design_loop_without_overshoot(capsys):
    # issue: the default `hystnarx loop` (hystnarx.loop_design.design_loop_for: a PID tuned
    # at 60° phase margin) overshot the 2 V step by 69 %; the default design goal is
    # "no-overshoot" (≤ 5 %), and the run must say whether it settled
    assert main(["loop", "--json", "-q"]) == 0
    out = _json(capsys)
    assert out["design"] is not None
    assert out["design"]["goal"] == "no-overshoot"
    assert out["step_info"]["overshoot"] <= 5.0
    assert out["verdict"] == "settled", out["verdict_reason"]
    assert abs(out["y_final"] - 2.0) < 0.04
    assert out["design"]["verification"]["overshoot_pct"] <= 5.0
    # the same design (reused within the process) with a gain that overflows the PID: the
    # design's PID limits do not hide the divergence
    assert main(["loop", "--kp", "1e308", "--json", "-q"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.strip().splitlines()[-1].startswith(
        "hystnarx: error: closed loop diverged in the PID at sample 0")


@pytest.mark.slow
def test_default_loop_on_a_user_plant_file_goes_through_design_loop(tmp_path, capsys):
    from test_cli_design import USER_PLANT

    f = tmp_path / "my_plant.py"
    f.write_text(USER_PLANT)
    assert main(["loop", "--plant", f"{f}:MyPlant", "--u-min", "-8", "--u-max", "8",
                 "--reference", "step:2", "--json", "-q"]) == 0
    out = _json(capsys)
    assert out["design"]["goal"] == "no-overshoot"
    assert out["design"]["verification"]["stable"] is True
    assert out["verdict"] == "settled", out["verdict_reason"]
    assert out["step_info"]["steady_state_error"] < 0.5


def test_adaptive_loop_on_a_drifting_plant(tmp_path, capsys):
    # issue 19: `hystnarx loop --adaptive` on a plant whose hysteresis width grows by 20 %
    # and whose lag gain falls by 20 % (plants.Drift): the adaptive inverse tracks the drift
    fig, sig = tmp_path / "adaptive.png", tmp_path / "loop.csv"
    assert main(["loop", "--adaptive", "--plant", "backlash", "--sample-rate", "100",
                 "--drift", "width=0.2,gain=-0.2,ramp=20", "--duration", "40", "--json",
                 "-q", "--plot", str(fig), "-o", str(sig)]) == 0
    out = _json(capsys)
    assert out["adaptive"] is True and out["forgetting"] == 0.995  # the library's default
    assert out["ratio_vs_fixed"] > 2.0
    assert out["tracking_rmse_last"] < out["tracking_rmse_last_fixed"] / 2
    gain = next(r for r in out["parameter_drift"]["terms"] if r["term"].startswith("x1["))
    assert -30.0 < gain["change_pct"] < -10.0  # the lag gain fell by 20 %
    held = next(r for r in out["parameter_drift"]["terms"] if r["term"] == "y[k-1]")
    assert held["change_pct"] == 0.0  # adapt="input": the output dynamics are held
    guards = out["safeguards"]
    assert {k: guards[k] for k in ("frozen", "projected", "reset")} == {
        "frozen": 0, "projected": 0, "reset": 0}
    # the excitation test holds the estimate at the reference's crests only, not throughout
    assert 0 <= guards["unexcited"] < 0.5 * 40 * 100
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from hystnarx.data import load_record

    rec = load_record(sig)
    assert {"u", "y", "y_fixed", "u_fixed", "reference"} <= set(rec.names)
    assert abs(rec.columns["u"]).max() <= 5.0  # the plant's actuator range


def test_adaptive_loop_without_drift_keeps_its_parameters_and_forgetting_option(capsys):
    assert main(["loop", "--adaptive", "--plant", "backlash", "--sample-rate", "100",
                 "--duration", "20", "--forgetting", "0.99", "--json", "-q"]) == 0
    out = _json(capsys)
    assert out["forgetting"] == 0.99 and out["drift"] is None
    # no drift: the input gain stays put (the sign(Δx) weight does move — the identification
    # excitation, 6 Hz noise, and the slow reference see the play differently)
    gain = next(r for r in out["parameter_drift"]["terms"] if r["term"].startswith("x1["))
    assert abs(gain["change_pct"]) < 5.0
    assert out["tracking_rmse_last"] <= out["tracking_rmse_last_fixed"]


@pytest.mark.parametrize("argv, where", [
    (["--drift", "width=0.2,gain"], "--drift"),
    (["--drift", "width=abc"], "--drift"),
    (["--drift", "width=-1"], "--drift"),
    (["--drift", "speed=2"], "--drift"),
    (["--drift", "width=0.1,width=0.2"], "--drift"),
    (["--drift", "width=0.1,ramp=0"], "--drift"),
    (["--drift", "width=0.1", "--plant", "model:eq13"], "--drift"),
    (["--forgetting", "0.99"], "--forgetting"),
    (["--adaptive", "--forgetting", "1.5", "--plant", "backlash"], "--forgetting"),
    (["--adaptive", "--gains", "g.json", "--plant", "backlash"], "--gains"),
    (["--adaptive", "--no-compensation", "--plant", "backlash"], "--no-compensation"),
    (["--reference", "drift", "--plant", "model:eq13", "--kp", "0.1"], "--reference"),
])
def test_adaptive_and_drift_options_are_checked(argv, where, capsys):
    assert main(["loop", *argv, "--duration", "2", "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"hystnarx: error: {where}"), err
