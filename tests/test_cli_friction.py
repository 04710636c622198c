"""Command-line friction met with a user's own CSV (issue 14): row ranges and a held-out
validation stretch, free-run refinement and pruning from ``identify``, the model's sample
rate in ``simulate``, plots of multi-input models, and the output column listed as an input.

The commands run in process through ``main([...])``, as in ``tests/test_cli.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import filtered_noise_input

from hystnarx import cli
from hystnarx.cli import main
from hystnarx.data import save_columns
from hystnarx.narx.metrics import nrmse
from hystnarx.narx.model import PolynomialNARX, paper_model

CLUSTERS = "y,x1,sign(dx1),sign(dy),y*sign(dy),y*sign(dx1)*sign(dy)"
FS = 800.0


def run_json(capsys, *argv: object) -> dict:
    capsys.readouterr()
    code = main([*map(str, argv), "--json", "-q"])
    out = capsys.readouterr()
    assert code == 0, out.err
    return json.loads(out.out)


def run_fails(capsys, *argv: object) -> str:
    """Run a command that must fail: exit 2 and exactly one line on stderr; that line."""
    capsys.readouterr()
    code = main([*map(str, argv), "-q"])
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert code == 2, out.err
    assert len(lines) == 1 and lines[0].startswith("hystnarx: error: "), out.err
    assert "Traceback" not in out.err and out.out == ""
    return lines[0]


def model_of(res: dict) -> PolynomialNARX:
    return PolynomialNARX.from_dict(res["model"])


@pytest.fixture(scope="module")
def noisy(tmp_path_factory) -> tuple[Path, np.ndarray, np.ndarray]:
    """3000 rows of eq. 13 with output noise: rows 2000… are a different input record."""
    d = tmp_path_factory.mktemp("friction")
    x = filtered_noise_input(3000, seed=4)
    y = paper_model().free_run(x, [0.0]) + np.random.default_rng(4).normal(0, 0.05, 3000)
    save_columns(d / "rig.csv", {"u": x, "y": y}, fs=FS)
    return d / "rig.csv", x, y


# ============================================================== 1. rows and validation rows


def test_rows_train_on_the_selected_rows_only(tmp_path: Path, capsys) -> None:
    x = filtered_noise_input(3000, seed=1)
    y = paper_model().free_run(x, [0.0])
    y[2000:] = np.random.default_rng(0).normal(0, 1, 1000)  # rows the model must not see
    save_columns(tmp_path / "d.csv", {"u": x, "y": y}, fs=FS)
    res = run_json(capsys, "identify", tmp_path / "d.csv", "--input", "u", "--output", "y",
                   "--clusters", CLUSTERS, "--rows", "0:2000")
    truth = paper_model()
    got = model_of(res)
    assert np.allclose([got.coefficient(t) for t in truth.terms], truth.coefficients,
                       atol=1e-9)
    assert res["rows"] == [0, 2000] and res["n_samples"] == 2000
    assert res["train_nrmse"] < 1e-9
    assert got.metadata["rows"] == [0, 2000]


def test_validation_rows_of_the_same_file(noisy, capsys) -> None:
    path, x, y = noisy
    res = run_json(capsys, "identify", path, "--input", "u", "--output", "y",
                   "--clusters", CLUSTERS, "--rows", ":2000", "--validation-rows", "2000:")
    model = model_of(res)
    assert res["rows"] == [0, 2000] and res["validation_rows"] == [2000, 3000]
    xv, yv = x[2000:], y[2000:]
    expected = nrmse(yv, model.free_run(xv, yv), skip=model.start)
    assert res["validation_nrmse"] == pytest.approx(expected, rel=1e-12)
    # the training score is on the training rows only
    xt, yt = x[:2000], y[:2000]
    assert res["train_nrmse"] == pytest.approx(
        nrmse(yt, model.free_run(xt, yt), skip=model.start), rel=1e-12)


def test_negative_rows_count_from_the_end(noisy, capsys) -> None:
    path, _, _ = noisy
    res = run_json(capsys, "identify", path, "--input", "u", "--output", "y",
                   "--clusters", CLUSTERS, "--rows", "-3000:-1000", "--validation-rows",
                   "-1000:")
    assert res["rows"] == [0, 2000] and res["validation_rows"] == [2000, 3000]


def test_validation_rows_select_rows_of_the_validation_file(noisy, tmp_path, capsys) -> None:
    path, x, y = noisy
    res = run_json(capsys, "identify", path, "--input", "u", "--output", "y",
                   "--clusters", CLUSTERS, "--rows", "0:1500", "--validate", path,
                   "--validation-rows", "1500:2500")
    model = model_of(res)
    xv, yv = x[1500:2500], y[1500:2500]
    assert res["validation_rows"] == [1500, 2500]
    assert res["validation_nrmse"] == pytest.approx(
        nrmse(yv, model.free_run(xv, yv), skip=model.start), rel=1e-12)


def test_overlapping_validation_rows_warn(noisy, capsys) -> None:
    path, _, _ = noisy
    capsys.readouterr()
    assert main(["identify", str(path), "--input", "u", "--output", "y", "--clusters",
                 CLUSTERS, "--rows", "0:2000", "--validation-rows", "1000:3000", "-q"]) == 0
    assert "overlap" in capsys.readouterr().err


@pytest.mark.parametrize(("spec", "fragment"), [
    ("10", "START:STOP"), ("a:b", "START:STOP"), ("1:2:3", "START:STOP"),
    ("2000:1000", "no rows"), ("5000:", "no rows"), ("0:1", "rows"),
])
def test_bad_rows_one_line(noisy, capsys, spec: str, fragment: str) -> None:
    path, _, _ = noisy
    line = run_fails(capsys, "identify", path, "--input", "u", "--output", "y",
                     "--clusters", CLUSTERS, f"--rows={spec}")
    assert "--rows" in line and fragment in line


def test_simulate_rows(noisy, tmp_path: Path, capsys) -> None:
    path, x, y = noisy
    res = run_json(capsys, "identify", path, "--input", "u", "--output", "y",
                   "--clusters", CLUSTERS, "--rows", ":2000", "-o", tmp_path / "m.json")
    model = model_of(res)
    sim = run_json(capsys, "simulate", tmp_path / "m.json", path, "--output", "y",
                   "--rows", "2000:")
    assert sim["n_samples"] == 1000 and sim["rows"] == [2000, 3000]
    assert sim["nrmse"] == pytest.approx(
        nrmse(y[2000:], model.free_run(x[2000:], y[2000:]), skip=model.start), rel=1e-12)


# ====================================================================== 2. refine, prune


def test_refine_reports_before_and_after_on_the_validation_rows(noisy, capsys) -> None:
    from hystnarx.narx.refine import refine_free_run

    path, x, y = noisy
    common = ("identify", path, "--input", "u", "--output", "y", "--clusters", CLUSTERS,
              "--rows", ":2000", "--validation-rows", "2000:")
    plain = run_json(capsys, *common)
    refined = run_json(capsys, *common, "--refine")
    m0 = model_of(plain)
    expected, _ = refine_free_run(m0, x[:2000], y[:2000])
    m1 = model_of(refined)
    assert m1.terms == expected.terms
    assert np.allclose(m1.coefficients, expected.coefficients, rtol=1e-9, atol=1e-12)
    stages = refined["stages"]
    assert [s["stage"] for s in stages] == ["identified", "refined"]
    xv, yv = x[2000:], y[2000:]
    for s, m in zip(stages, (m0, m1)):
        assert s["validation_nrmse"] == pytest.approx(
            nrmse(yv, m.free_run(xv, yv), skip=m.start), rel=1e-9)
        assert s["n_terms"] == m.n_terms
    assert refined["validation_nrmse"] == stages[-1]["validation_nrmse"]
    assert stages[0]["validation_nrmse"] == pytest.approx(plain["validation_nrmse"])


def test_prune_after_refine(noisy, capsys) -> None:
    from hystnarx.narx.refine import prune_free_run, refine_free_run

    path, x, y = noisy
    common = ("identify", path, "--input", "u", "--output", "y", "--degree", "1",
              "--rows", ":2000", "--validation-rows", "2000:")
    plain = run_json(capsys, *common)
    res = run_json(capsys, *common, "--refine", "--prune", "--prune-tol", "0.1")
    m0 = model_of(plain)
    m1, _ = refine_free_run(m0, x[:2000], y[:2000])
    m2, _ = prune_free_run(m1, x[:2000], y[:2000], tol=0.1)
    got = model_of(res)
    assert got.terms == m2.terms
    assert np.allclose(got.coefficients, m2.coefficients, rtol=1e-9, atol=1e-12)
    assert [s["stage"] for s in res["stages"]] == ["identified", "refined", "pruned"]
    assert res["stages"][-1]["n_terms"] == m2.n_terms <= m1.n_terms


def test_refine_report_lines(noisy, capsys) -> None:
    path, _, _ = noisy
    capsys.readouterr()
    assert main(["identify", str(path), "--input", "u", "--output", "y", "--clusters",
                 CLUSTERS, "--rows", ":2000", "--validation-rows", "2000:", "--refine",
                 "-q"]) == 0
    out = capsys.readouterr().out
    assert "identified" in out and "refined" in out and "validation" in out


# ======================================================== 3. the model's fs in simulate


def test_simulate_uses_the_model_sample_rate(tmp_path: Path, capsys) -> None:
    x = filtered_noise_input(1000, seed=3)
    y = paper_model().free_run(x, [0.0])
    save_columns(tmp_path / "nofs.csv", {"u": x, "y": y})  # no fs in the file
    model = paper_model()
    model.metadata.update(inputs=["u"], fs=500.0)
    model.save(tmp_path / "m.json")
    res = run_json(capsys, "simulate", tmp_path / "m.json", tmp_path / "nofs.csv",
                   "--output", "y")
    assert res["fs"] == 500.0
    res = run_json(capsys, "simulate", tmp_path / "m.json", tmp_path / "nofs.csv",
                   "--output", "y", "--fs", "250")
    assert res["fs"] == 250.0  # the user's --fs wins
    save_columns(tmp_path / "fs800.csv", {"u": x, "y": y}, fs=FS)
    capsys.readouterr()
    assert main(["simulate", str(tmp_path / "m.json"), str(tmp_path / "fs800.csv"), "--json",
                 "-q"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["fs"] == FS and "500" in out.err  # the file's, with a warning


# ================================================================ 4. plots of every input


def two_input_files(d: Path) -> Path:
    rng = np.random.default_rng(7)
    x = np.column_stack([filtered_noise_input(1500, seed=8), rng.uniform(-1, 1, 1500)])
    model = PolynomialNARX(["y[k-1]", "x1[k-1]", "x2[k-1]", "y[k-1]*sign(dx1[k-1])"],
                           [0.6, 0.3, 0.5, 0.1], n_inputs=2)
    y = model.free_run(x, [0.0])
    save_columns(d / "two.csv", {"E": x[:, 0], "v": x[:, 1], "f": y}, fs=FS)
    model.metadata.update(inputs=["E", "v"], output="f", fs=FS,
                          input_range=[[float(c.min()), float(c.max())] for c in x.T])
    model.save(d / "two.json")
    return d


def capture_figures(monkeypatch, module) -> list:
    figures = []
    original = module._save_figure

    def keep(fig, path):
        figures.append(fig)
        original(fig, path)

    monkeypatch.setattr(module, "_save_figure", keep)
    return figures


def test_simulate_plot_draws_every_input(tmp_path: Path, monkeypatch, capsys) -> None:
    from hystnarx.cli import models

    d = two_input_files(tmp_path)
    figures = capture_figures(monkeypatch, models)
    res = run_json(capsys, "simulate", d / "two.json", d / "two.csv", "--output", "f",
                   "--plot", tmp_path / "sim.png")
    assert (tmp_path / "sim.png").stat().st_size > 0 and res["plot_file"]
    labels = [ax.get_xlabel() for ax in figures[0].axes]
    assert any("E" in s for s in labels) and any("v" in s for s in labels)


def test_analyze_plot_says_which_input(tmp_path: Path, monkeypatch, capsys) -> None:
    from hystnarx.cli import analyze

    d = two_input_files(tmp_path)
    figures = capture_figures(monkeypatch, analyze)
    capsys.readouterr()
    assert main(["analyze", str(d / "two.json"), "--input", "2", "--plot",
                 str(tmp_path / "h.png"), "-q"]) == 0
    out = capsys.readouterr().out
    label = figures[0].axes[0].get_xlabel()
    assert "x2" in label and "v" in label and "held at 0" in label
    assert "x2 (v)" in out and "held at 0" in out


# ============================================================ 5. the output listed as input


@pytest.mark.parametrize("inputs", ["E,f", "E,2"])
def test_output_also_listed_as_input(tmp_path: Path, capsys, inputs: str) -> None:
    d = two_input_files(tmp_path)
    line = run_fails(capsys, "identify", d / "two.csv", "--input", inputs, "--output", "f")
    assert "the output column 'f' is also listed as an input" in line
    assert "twice" not in line


def test_input_listed_twice(tmp_path: Path, capsys) -> None:
    d = two_input_files(tmp_path)
    line = run_fails(capsys, "identify", d / "two.csv", "--input", "E,E", "--output", "f")
    assert "--input" in line and "'E'" in line and "twice" in line


def test_simulate_output_also_an_input(tmp_path: Path, capsys) -> None:
    d = two_input_files(tmp_path)
    line = run_fails(capsys, "simulate", d / "two.json", d / "two.csv", "--input", "E,f",
                     "--output", "f")
    assert "the output column 'f' is also listed as an input" in line


def test_parser_still_takes_negative_numbers() -> None:
    parser = cli.build_parser()
    args = parser.parse_args(["identify", "d.csv", "--input", "u", "--output", "y",
                              "--rows", "-100:", "--validation-rows", "-100:-5"])
    assert args.rows == "-100:" and args.validation_rows == "-100:-5"


def test_compensate_reference_also_an_other_input(tmp_path: Path, capsys) -> None:
    d = two_input_files(tmp_path)
    line = run_fails(capsys, "compensate", d / "two.json", d / "two.csv", "--column", "v",
                     "--others", "v", "--input", "1", "-o", tmp_path / "u.csv")
    assert "the reference column 'v' is also listed as another input" in line


def test_tf_identify_output_also_the_input(tmp_path: Path, capsys) -> None:
    d = two_input_files(tmp_path)
    line = run_fails(capsys, "tf-identify", d / "two.csv", "--input", "f", "--output", "2")
    assert "the output column 'f' is also listed as an input" in line


def test_compensate_uses_the_model_sample_rate(tmp_path: Path, capsys) -> None:
    from hystnarx.data import load_record

    model = paper_model()
    model.metadata.update(inputs=["u"], fs=500.0)
    model.save(tmp_path / "m.json")
    t = np.arange(400) / 500.0
    save_columns(tmp_path / "ref.csv", {"r": 1.0 + 0.8 * np.sin(2 * np.pi * 2.0 * t)})
    res = run_json(capsys, "compensate", tmp_path / "m.json", tmp_path / "ref.csv",
                   "--column", "r", "-o", tmp_path / "u.csv")
    assert res["fs"] == 500.0 and load_record(tmp_path / "u.csv").fs == 500.0


def test_refine_of_a_hopeless_structure_is_one_line(noisy, tmp_path: Path, capsys) -> None:
    path, _, _ = noisy
    out = tmp_path / "m.json"
    line = run_fails(capsys, "identify", path, "--input", "u", "--output", "y",
                     "--degree", "2", "--no-prune", "--rows", ":2000", "--refine", "-o", out)
    assert "--refine" in line and "diverges" in line and "refine_free_run" not in line
    assert not out.exists()


@pytest.mark.parametrize(("extra", "option"), [
    (["--prune-tol", "0.1"], "--prune-tol"), (["--prune", "--prune-tol", "-1"], "--prune-tol"),
    (["--prune", "--prune-max-terms", "0"], "--prune-max-terms"),
])
def test_prune_option_errors(noisy, capsys, extra, option) -> None:
    path, _, _ = noisy
    line = run_fails(capsys, "identify", path, "--input", "u", "--output", "y",
                     "--clusters", CLUSTERS, *extra)
    assert option in line


def test_design_on_data_output_also_the_input(tmp_path: Path, capsys) -> None:
    d = two_input_files(tmp_path)
    line = run_fails(capsys, "design", "--data", d / "two.csv", "--input", "f", "--output", "f")
    assert "the output column 'f' is also listed as an input" in line
