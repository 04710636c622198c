"""The ``hystnarx`` command line: round trips on users' files and one-line errors on bad input.

The round trips run the real program as a subprocess (``python -m hystnarx``); most of the
bad-input table runs ``main([...])`` in process (same code path, no interpreter start-up),
and a few cases go through a subprocess to prove the real exit status.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from conftest import filtered_noise_input

from hystnarx import cli
from hystnarx.cli import main
from hystnarx.data import load_record, save_columns
from hystnarx.narx.model import PolynomialNARX, paper_model

CLUSTERS = "y,x1,sign(dx1),sign(dy),y*sign(dy),y*sign(dx1)*sign(dy)"
FS = 800.0


def run_cli(*args: object, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "hystnarx", *map(str, args)],
        capture_output=True, text=True, cwd=cwd, timeout=120,
    )


def one_json(proc: subprocess.CompletedProcess) -> dict:
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return json.loads(proc.stdout)  # exactly one JSON document, nothing else on stdout


def eq13_record(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Data simulated from eq. 13 in free run on the paper's filtered-noise input."""
    x = filtered_noise_input(n, seed=seed)
    return x, paper_model().free_run(x, [0.0])


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("cli")
    for name, seed in (("train", 1), ("valid", 2)):
        x, y = eq13_record(3000, seed)
        save_columns(d / f"{name}.csv", {"u": x, "y": y}, fs=FS)
    x, y = eq13_record(3000, 3)
    scipy.io.savemat(d / "train.mat", {"force": x[:, None], "resp": y, "fs": FS})
    t = np.arange(800) / FS
    save_columns(d / "ref.csv", {"yref": 1.0 + 0.8 * np.sin(2 * np.pi * 2.0 * t)}, fs=FS)
    return d


def assert_eq13(model: dict) -> None:
    coef = {row["term"]: row["coefficient"] for row in model["terms"]}
    truth = paper_model()
    assert len(coef) == truth.n_terms
    for term, c in zip(truth.terms, truth.coefficients):
        assert coef[str(term)] == pytest.approx(c, abs=1e-9)


# =========================================================================== round trips


@pytest.mark.slow  # the in-process round trips cover the same commands
def test_round_trip_csv_subprocess(files: Path, tmp_path: Path) -> None:
    model_file = tmp_path / "model.json"
    res = one_json(run_cli(
        "identify", files / "train.csv", "--input", "u", "--output", "y",
        "--clusters", CLUSTERS, "--validate", files / "valid.csv", "-o", model_file, "--json",
        cwd=tmp_path,
    ))
    assert_eq13(res["model"])
    assert res["fs"] == FS and res["n_samples"] == 3000
    assert res["train_nrmse"] < 1e-9 and res["validation_nrmse"] < 1e-9
    saved = PolynomialNARX.load(model_file)
    assert saved.metadata["inputs"] == ["u"] and saved.metadata["output"] == "y"

    sim = tmp_path / "sim.csv"
    res = one_json(run_cli("simulate", model_file, files / "valid.csv", "--output", "y",
                           "-o", sim, "--json", "-q", cwd=tmp_path))
    assert res["nrmse"] < 1e-9
    rec = load_record(sim)
    assert rec.names == ["u", "y", "y_sim"] and rec.fs == FS
    np.testing.assert_allclose(rec.column("y_sim"), rec.column("y"), atol=1e-9)

    fig = tmp_path / "h.png"
    res = one_json(run_cli("analyze", model_file, "--x-range", "-20", "20", "--plot", fig,
                           "--json", cwd=tmp_path))
    assert res["lemma7"]["verdict"] is True
    # eq. 15 with the paper's coefficients: loading -1.8687 < x3 < 4.1498
    (lo, hi), = res["stability_interval"]["loading"]["intervals"]
    assert (lo, hi) == pytest.approx((-1.8687, 4.1498), abs=2e-4)
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    res = one_json(run_cli("invert", model_file, "--input", "u", "--sign-mode", "previous",
                           "--json", cwd=tmp_path))
    assert res["lead"] == 1 and res["degree"] == 1
    assert "yref[k+1]" in res["equation"] and "/ 0.2721" in res["equation"]

    out = tmp_path / "input.csv"
    res = one_json(run_cli("compensate", model_file, files / "ref.csv", "--column", "yref",
                           "--u-min", "-10", "--u-max", "10", "-o", out, "--json",
                           cwd=tmp_path))
    rec = load_record(out)
    assert rec.names == ["yref", "u", "flags"] and rec.n_samples == 800
    u = rec.column("u")
    assert np.all(np.isfinite(u)) and u.min() >= -10 and u.max() <= 10
    from hystnarx.inverse import InverseCompensator

    expected = InverseCompensator(saved, u_min=-10, u_max=10).compensate(rec.column("yref"))
    np.testing.assert_array_equal(u, expected)  # the CSV holds the library's numbers exactly
    assert res["flags"]["ok"] == int(np.count_nonzero(rec.column("flags") == 0))


def test_round_trip_mat(files: Path, tmp_path: Path, capsys) -> None:
    model_file = tmp_path / "m.json"
    proc = run_cli("identify", files / "train.mat", "--input", "force", "--output", "resp",
                   "--clusters", CLUSTERS, "-o", model_file, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "0.2721*x1[k-1]" in proc.stdout and "nRMSE" in proc.stdout
    assert "identifying from 3000 samples" in proc.stderr  # progress on stderr
    model = PolynomialNARX.load(model_file)
    assert_eq13(model.to_dict())
    assert model.metadata["fs"] == FS  # the MAT file's scalar fs

    assert main(["simulate", str(model_file), str(files / "train.mat"), "--output", "resp",
                 "--json", "-q"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["nrmse"] < 1e-9 and out.err == ""  # quiet: no progress

    assert main(["invert", str(model_file), "--input", "force", "--latex"]) == 0
    assert r"\frac{y_{\mathrm{ref},k+1}" in capsys.readouterr().out


def test_identify_frols_grid_finds_eq13_terms(files: Path, capsys) -> None:
    assert main(["identify", str(files / "train.csv"), "--input", "0", "--output", "1",
                 "--degree", "3", "--json", "-q"]) == 0
    res = json.loads(capsys.readouterr().out)
    terms = {row["term"] for row in res["model"]["terms"]}
    assert {str(t) for t in paper_model().terms} <= terms
    assert res["train_nrmse"] < 1e-6


def test_time_column_and_npz(tmp_path: Path, capsys) -> None:
    x, y = eq13_record(1000, 6)
    np.savez(tmp_path / "meas.npz", t=np.arange(1000) / 400.0, x=x, y=y)
    model_file = tmp_path / "m.json"
    assert main(["identify", str(tmp_path / "meas.npz"), "--input", "x", "--output", "y",
                 "--time-column", "t", "--clusters", CLUSTERS, "-o", str(model_file),
                 "-q"]) == 0
    assert PolynomialNARX.load(model_file).metadata["fs"] == pytest.approx(400.0)
    capsys.readouterr()
    # a time column that contradicts --fs is refused
    assert main(["identify", str(tmp_path / "meas.npz"), "--input", "x", "--output", "y",
                 "--time-column", "t", "--fs", "800", "-q"]) == 2
    assert "inconsistent sample rates" in capsys.readouterr().err


def test_tf_identify_and_tune(tmp_path: Path, capsys) -> None:
    from hystnarx.control.tf import TransferFunction
    from hystnarx.signals import filtered_noise

    H = TransferFunction([0.01592, 0.05524], [1, 0.142, 0.05544], time_unit="samples")
    u = filtered_noise(2000, fs=FS, cutoff=20.0, seed=5)
    save_columns(tmp_path / "comp.csv", {"r": u, "y": H.simulate(u)}, fs=FS)
    tf_file = tmp_path / "tf.json"
    assert main(["tf-identify", str(tmp_path / "comp.csv"), "--input", "r", "--output", "y",
                 "--time-unit", "samples", "-o", str(tf_file), "--json", "-q"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["nrmse"] < 1e-6
    np.testing.assert_allclose(res["transfer_function"]["den"], [1, 0.142, 0.05544], rtol=1e-3)
    np.testing.assert_allclose(res["transfer_function"]["num"], [0.01592, 0.05524], rtol=1e-3)

    assert main(["tune", str(tf_file), "--controller", "PID", "--pm", "60", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["gains"]["kp"] > 0 and res["gains"]["ki"] > 0 and res["gains"]["kd"] > 0
    assert res["phase_margin"] == pytest.approx(60.0, abs=1.0)
    assert res["gains_seconds"]["ki"] == pytest.approx(res["gains"]["ki"] * FS)

    assert main(["tune", str(tmp_path / "comp.csv"), "--input", "r", "--output", "y",
                 "--time-unit", "samples", "--rule", "simc", "--controller", "PI",
                 "--tau-c", "5", "-q"]) == 0
    assert "PI gains (simc" in capsys.readouterr().out


def test_plants_and_help(capsys) -> None:
    assert main(["plants", "--json"]) == 0
    names = [p["name"] for p in json.loads(capsys.readouterr().out)["plants"]]
    assert {"circuit:paper-dynamics", "circuit:table1", "boucwen", "model:eq13"} <= set(names)
    for name in cli._COMMANDS:
        assert main([name, "--help"]) == 0
        text = capsys.readouterr().out
        assert "example:\n  hystnarx " + name.split()[0] in text, name


def test_loop_on_builtin_plant(tmp_path: Path, capsys) -> None:
    out = tmp_path / "loop.csv"
    assert main(["loop", "--plant", "model:textbook", "--model", str(_textbook(tmp_path)),
                 "--reference", "step:1.5", "--duration", "0.5", "-o", str(out), "--json",
                 "-q"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["compensated"] is True and res["n_samples"] == 400
    assert res["gains"] == {"kp": 0.3, "ki": 0.6, "kd": 0.0, "tf": 1.0,
                            "time_unit": "samples"}
    rec = load_record(out)
    assert rec.names == ["time", "reference", "y", "y_measured", "u", "v"] and rec.fs == FS
    assert np.all(np.isfinite(rec.column("y")))
    np.testing.assert_allclose(rec.column("reference"), 1.5)
    gains = tmp_path / "gains.json"
    gains.write_text('{"gains": {"kp": 1.0}}')
    assert main(["loop", "--gains", str(gains), "-q"]) == 2
    assert "not a gains file" in capsys.readouterr().err


def _textbook(d: Path) -> Path:
    from hystnarx.narx.model import textbook_model

    textbook_model().save(d / "textbook.json")
    return d / "textbook.json"


def test_reproduce_wiring(monkeypatch, tmp_path: Path, capsys) -> None:
    experiments = pytest.importorskip("hystnarx.experiments")
    seen = {}

    def fake_reproduce(out_dir, *, config, progress):
        seen.update(out_dir=out_dir, config=config, progress=progress)
        return {"narx_validation_nrmse": {"paper clusters": 0.12}}

    monkeypatch.setattr(experiments, "reproduce", fake_reproduce)
    monkeypatch.setattr(experiments, "summary_table", lambda m: "TABLE")
    out = str(tmp_path / "rep")
    assert main(["reproduce", "--out", out, "--preset", "table1", "--seed", "3", "--quick",
                 "-q", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["metrics"] == {"narx_validation_nrmse": {"paper clusters": 0.12}}
    assert seen["out_dir"] == out and seen["progress"] is False
    assert seen["config"] == experiments.ReproduceConfig.quick(preset="table1", seed=3)
    assert main(["reproduce", "--seed", "-1"]) == 2


# ========================================================================== bad inputs


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _good_model(d: Path) -> Path:
    paper_model().save(d / "good.json")
    return d / "good.json"


def _good_csv(d: Path) -> Path:
    x, y = eq13_record(300, 4)
    save_columns(d / "good.csv", {"u": x, "y": y}, fs=FS)
    return d / "good.csv"


def case_missing_file(d, out):
    return ["identify", str(d / "nope.csv"), "--input", "u", "--output", "y", "-o", out], \
        "nope.csv: no such file"


def case_empty_file(d, out):
    return ["identify", str(_write(d / "empty.csv", "")), "--input", "u", "--output", "y",
            "-o", out], "is empty"


def case_non_numeric(d, out):
    f = _write(d / "bad.csv", "u,y\n1,2\n3,4\n5,abc\n7,8\n")
    return ["identify", str(f), "--input", "u", "--output", "y", "-o", out], \
        "line 4, column 'y': cannot read 'abc' as a number"


def case_missing_column(d, out):
    return ["identify", str(_good_csv(d)), "--input", "volts", "--output", "y", "-o", out], \
        "no column 'volts' (available: 'u', 'y')"


def case_nan_rows(d, out):
    f = _write(d / "nan.csv", "u,y\n1,2\n3,4\n5,\nnan,8\n9,10\n")
    return ["identify", str(f), "--input", "u", "--output", "y", "-o", out], \
        "column 'y' has an empty cell or NaN at line 4"


def case_mismatched_lengths(d, out):
    np.savez(d / "lens.npz", u=np.arange(100.0), y=np.arange(90.0))
    return ["identify", str(d / "lens.npz"), "--input", "u", "--output", "y", "-o", out], \
        "variables have different lengths (u: 100, y: 90)"


def case_mat_without_variable(d, out):
    scipy.io.savemat(d / "meas.mat", {"force": np.arange(50.0), "resp": np.arange(50.0)})
    return ["identify", str(d / "meas.mat"), "--input", "u", "--output", "resp", "-o", out], \
        "no variable 'u' (available: 'force', 'resp')"


def case_truncated_model(d, out):
    text = (_good_model(d)).read_text()
    f = _write(d / "trunc.json", text[: len(text) // 2])
    return ["simulate", str(f), str(_good_csv(d)), "--input", "u", "-o", out], \
        "not valid JSON (truncated or corrupt?)"


def case_wrong_schema(d, out):
    data = json.loads(_good_model(d).read_text())
    data["schema_version"] = 99
    f = _write(d / "v99.json", json.dumps(data))
    return ["simulate", str(f), str(_good_csv(d)), "--input", "u", "-o", out], \
        "schema version 99 is not supported"


def case_output_folder_missing(d, out):
    return ["identify", str(_good_csv(d)), "--input", "u", "--output", "y", "-o",
            str(d / "no_such_dir" / "model.json")], "folder"


def case_diverging_model(d, out):
    PolynomialNARX(["y[k-1]", "x1[k-1]"], [1.5, 1.0]).save(d / "unstable.json")
    return ["simulate", str(d / "unstable.json"), str(_good_csv(d)), "--input", "u",
            "-o", out], "simulation diverged at sample"


def case_bad_plot_format(d, out):
    return ["simulate", str(_good_model(d)), str(_good_csv(d)), "--input", "u", "-o", out,
            "--plot", str(Path(out).with_suffix(".docx"))], "unknown figure format '.docx'"


def case_truncated_tf(d, out):
    f = _write(d / "tf.json", '{"format": "hystnarx.TransferFunction", "schema_')
    return ["tune", str(f), "-o", out], "not valid JSON"


def case_wrong_input_count(d, out):
    return ["simulate", str(_good_model(d)), str(_good_csv(d)), "--input", "u,y", "-o", out], \
        "--input: names 2 column(s) but the model has 1 input(s)"


BAD_INPUTS = {f.__name__[5:]: f for f in (
    case_missing_file, case_empty_file, case_non_numeric, case_missing_column, case_nan_rows,
    case_mismatched_lengths, case_mat_without_variable, case_truncated_model,
    case_wrong_schema, case_output_folder_missing, case_diverging_model,
    case_bad_plot_format, case_truncated_tf, case_wrong_input_count,
)}


def _check_failure(code: int, err: str, fragment: str, out_dir: Path, out: Path) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hystnarx: error: "), err
    assert fragment in lines[0]
    assert not out.exists()
    if out_dir.exists():
        assert list(out_dir.iterdir()) == []  # no output, no stray temporary file


@pytest.mark.parametrize("name", list(BAD_INPUTS))
def test_bad_input_in_process(name: str, tmp_path: Path, capsys) -> None:
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / ("result.json" if "tf" in name else "result.csv")
    argv, fragment = BAD_INPUTS[name](tmp_path, str(out))
    capsys.readouterr()
    code = main([*argv, "-q"])
    captured = capsys.readouterr()
    assert captured.out == ""
    _check_failure(code, captured.err, fragment, out_dir, out)


@pytest.mark.parametrize("name", ["missing_file", "truncated_model", "mismatched_lengths"])
def test_bad_input_subprocess(name: str, tmp_path: Path) -> None:
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "result.csv"
    argv, fragment = BAD_INPUTS[name](tmp_path, str(out))
    proc = run_cli(*argv, "--json", cwd=tmp_path)
    assert proc.stdout == ""
    _check_failure(proc.returncode, proc.stderr, fragment, out_dir, out)


def test_failure_keeps_an_existing_output_file(tmp_path: Path, capsys) -> None:
    out = tmp_path / "model.json"
    out.write_text("previous content")
    argv, _ = case_non_numeric(tmp_path, str(out))
    assert main(argv) == 2
    assert out.read_text() == "previous content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "model.json"]


def test_usage_errors_exit_2(capsys) -> None:
    assert main([]) == 2
    assert main(["identify", "data.csv"]) == 2  # --input and --output are required
    assert "the following arguments are required: --input, --output" in capsys.readouterr().err
    assert main(["analyze", "m.json", "--x-range", "1"]) == 2
    assert main(["no-such-command"]) == 2


def test_bad_option_values(files: Path, tmp_path: Path, capsys) -> None:
    model = _good_model(tmp_path)
    assert main(["analyze", str(model), "--x-range", "3", "1"]) == 2
    assert "--x-range: needs finite LO < HI" in capsys.readouterr().err
    assert main(["analyze", str(model)]) == 2  # eq. 13 as built has no recorded input range
    assert "--x-range: is required" in capsys.readouterr().err
    assert main(["identify", str(files / "train.csv"), "--input", "u", "--output", "y",
                 "--clusters", "y,,x1"]) == 2
    assert "--clusters: must be a ','-separated list" in capsys.readouterr().err
    assert main(["tf-identify", str(files / "train.csv"), "--input", "u", "--output", "y",
                 "--order", "two"]) == 2
    assert "--order: must be 'N,M' or 'fopdt'" in capsys.readouterr().err


def test_unexpected_error_exit_1_and_debug(monkeypatch, capsys) -> None:
    def boom(args, ui):
        raise RuntimeError("a bug\non two lines")

    cmd = dataclasses.replace(cli._COMMANDS["plants"], run=boom)
    monkeypatch.setitem(cli._COMMANDS, "plants", cmd)
    assert main(["plants"]) == 1
    err = capsys.readouterr().err
    assert err == ("hystnarx: error: unexpected RuntimeError: a bug on two lines "
                   "(run with --debug for the traceback)\n")
    with pytest.raises(RuntimeError, match="a bug"):
        main(["plants", "--debug"])


def test_import_sysidentpy_codes(tmp_path: Path, capsys) -> None:
    codes = np.array([[1001, 0], [2001, 1001], [3001, 0]])
    theta = np.array([[0.5], [0.1], [0.9]])
    np.savez(tmp_path / "sip.npz", final_model=codes, theta=theta)
    out = tmp_path / "model.json"
    assert main(["import-sysidentpy", str(tmp_path / "sip.npz"), "--input-signals",
                 "2=sign(dx1)", "-o", str(out), "--json", "-q"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["terms"] == ["y[k-1]", "y[k-1]*x1[k-1]", "sign(dx1[k-1])"]
    model = PolynomialNARX.load(out)
    assert model.coefficient("sign(dx1[k-1])") == 0.9 and model.n_inputs == 1
    (tmp_path / "bad.json").write_text('{"theta": [1.0]}')
    code = main(["import-sysidentpy", str(tmp_path / "bad.json"), "-o", str(tmp_path / "m2.json")])
    err = capsys.readouterr().err
    assert code == 2 and "missing final_model" in err and "Traceback" not in err
    assert not (tmp_path / "m2.json").exists()
