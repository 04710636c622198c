"""``hystnarx sweep``: the table, the figure, JSON, and one-line errors."""

import csv
import json

import pytest

from hystnarx.cli import main
from hystnarx.control import PIDGains


@pytest.fixture()
def gains(tmp_path):
    path = tmp_path / "gains.json"
    PIDGains(0.1, 0.02, time_unit="samples").save(path)
    return path


def test_sweep_writes_table_plot_and_json(tmp_path, gains, capsys):
    table, hist = tmp_path / "t.csv", tmp_path / "h.png"
    code = main(["sweep", "--plant", "backlash", "--gains", str(gains), "--n", "3",
                 "--param", "half_width=uniform:-0.3:0.8", "--levels", "1,-1", "--workers",
                 "1", "--seed", "4", "-o", str(table), "--plot", str(hist), "--json"])
    out = capsys.readouterr()
    assert code == 0, out.err
    res = json.loads(out.out)
    assert res["n_variants"] == 3 and res["summary"]["n_variants"] == 3
    rows = list(csv.DictReader(table.open()))
    assert [int(r["index"]) for r in rows] == [0, 1, 2]
    failed = [r for r in rows if r["error"]]
    assert len(failed) == len(res["failures"])
    assert all(float(r["half_width"]) < 0 for r in failed)
    assert hist.read_bytes()[:4] == b"\x89PNG"


def test_sweep_bad_param_is_one_line(gains, capsys):
    code = main(["sweep", "--plant", "backlash", "--gains", str(gains), "--n", "2",
                 "--param", "half_width=0.5"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--param" in err[0]


def test_sweep_tolerance_on_a_zoo_plant_is_refused(gains, capsys):
    code = main(["sweep", "--plant", "backlash", "--gains", str(gains), "--n", "2",
                 "--tolerance", "0.05"])
    assert code == 2 and "tolerance" in capsys.readouterr().err


def test_sweep_feedforward_structure(tmp_path, gains, capsys):
    import hystnarx as hx
    from hystnarx.plants import make_plant
    from hystnarx.signals import filtered_noise

    plant = make_plant("backlash")
    u = filtered_noise(3000, fs=plant.fs, cutoff=4, rms=2.0, seed=1)
    model = hx.identify(u, plant.simulate(u), degree=1, y_lags=1, x_lags=1,
                        sign_signals=("dx",), criterion="bic")
    model.save(tmp_path / "m.json")
    runs = {}
    for structure in ("series", "feedforward"):
        code = main(["sweep", "--plant", "backlash", "--model", str(tmp_path / "m.json"),
                     "--gains", str(gains), "--n", "2", "--levels", "1,-1", "--workers", "1",
                     "--structure", structure, "--reference-rate", "0.01",
                     "--reference-accel", "0.001", "--json"])
        out = capsys.readouterr()
        assert code == 0, out.err
        runs[structure] = json.loads(out.out)
        assert runs[structure]["structure"] == structure and not runs[structure]["failures"]
    q = [runs[s]["summary"]["compensated"]["rmse"]["q50"] for s in runs]
    assert q[0] != q[1]


def test_sweep_bad_reference_rate_is_one_line(gains, capsys):
    code = main(["sweep", "--plant", "backlash", "--gains", str(gains), "--n", "2",
                 "--reference-rate", "-1"])
    assert code == 2 and "--reference-rate" in capsys.readouterr().err
    code = main(["sweep", "--plant", "backlash", "--gains", str(gains), "--n", "2",
                 "--reference-accel", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "--reference-accel" in err and len(err.strip().splitlines()) == 1
