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
