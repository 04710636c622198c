"""CLI: the control commands report what the control layer warns about."""

import json

import numpy as np

from hystnarx.cli import main
from hystnarx.control import TransferFunction


def test_tune_zn_on_unstable_plant_says_so(tmp_path, capsys):
    tf = TransferFunction([10.0], np.poly([0.5, -2.0, -3.0]))
    path = tmp_path / "tf.json"
    path.write_text(json.dumps(tf.to_dict()), encoding="utf-8")
    assert main(["tune", str(path), "--rule", "zn", "--controller", "PID"]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "right-half-plane" in err


def test_tune_pure_delay_answers_with_a_note(tmp_path, capsys):
    tf = TransferFunction([1.0], [1.0], delay=1.0, time_unit="samples", fs=800.0)
    path = tmp_path / "tf.json"
    path.write_text(json.dumps(tf.to_dict()), encoding="utf-8")
    assert main(["tune", str(path), "--controller", "PI", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["info"]["target_met"] is False
    assert "not reachable" in res["info"]["note"]
    assert res["info"]["closed_loop_stable"] is True
