"""`hystnarx identify --search [--for-inverse]`, the divergence exit, and analyze's verdict."""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hystnarx.cli import main
from hystnarx.data import save_columns
from hystnarx.narx.model import PolynomialNARX
from hystnarx.plants import make_plant
from hystnarx.signals import filtered_noise


def run_cli(*args: object, cwd: Path) -> subprocess.CompletedProcess:
    """``main([...])`` in process (no interpreter start-up), in ``cwd``, output captured."""
    out, err = io.StringIO(), io.StringIO()
    old = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([str(a) for a in args])
    finally:
        os.chdir(old)
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())


def _first_order(u: np.ndarray) -> np.ndarray:
    y = np.zeros(u.size)
    for k in range(1, u.size):
        y[k] = 0.5 * y[k - 1] + u[k - 1]
    return y


def test_identify_exits_2_and_writes_nothing_when_the_model_diverges(tmp_path):
    # y = a y^2 + b x fitted on small inputs has no fixed point for the validation input:
    # its free run escapes in a few samples (the default-signs MR-damper case of issue 13)
    rng = np.random.default_rng(0)
    u = rng.uniform(0.0, 0.4, 600)
    save_columns(tmp_path / "train.csv", {"u": u, "y": _first_order(u)}, fs=100.0)
    v = np.full(300, 3.0)
    save_columns(tmp_path / "valid.csv", {"u": v, "y": _first_order(v)}, fs=100.0)
    out = tmp_path / "model.json"
    proc = run_cli("identify", "train.csv", "--input", "u", "--output", "y",
                   "--terms", "y[k-1]^2;x1[k-1]", "--validate", "valid.csv", "-o", out,
                   cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if "error" in ln]
    assert len(errors) == 1
    assert "diverges in free run on its validation data; nothing written" in errors[0]
    assert not out.exists()


@pytest.fixture(scope="module")
def backlash_csv(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("search")
    plant = make_plant("backlash")
    u = np.clip(filtered_noise(fs=plant.fs, duration=5.0, rms=1.6, seed=2), -5.0, 5.0)
    save_columns(d / "bl.csv", {"u": u, "y": plant.simulate(u)[: u.size]}, fs=plant.fs)
    return d


@pytest.mark.parametrize("extra", [pytest.param((), marks=pytest.mark.slow), ("--for-inverse",)])
def test_identify_search_writes_the_best_model(backlash_csv, extra):
    out = backlash_csv / f"m{len(extra)}.json"
    proc = run_cli("identify", "bl.csv", "--input", "u", "--output", "y", "--search",
                   "--degree", "1", "--workers", "1", *extra, "-o", out, cwd=backlash_csv)
    assert proc.returncode == 0, proc.stderr
    model = PolynomialNARX.load(out)
    assert model.metadata["structure_search"]["candidate"]
    assert str(model.terms[0]) in proc.stdout
    assert "nRMSE val" in proc.stdout
    assert ("invertible" in proc.stdout) == bool(extra)
    if extra:
        assert "STABLE AND WELL CONDITIONED" in proc.stdout


def test_for_inverse_needs_search(backlash_csv):
    proc = run_cli("identify", "bl.csv", "--input", "u", "--output", "y", "--for-inverse",
                   cwd=backlash_csv)
    assert proc.returncode == 2
    assert "--for-inverse" in proc.stderr


def test_analyze_prints_the_invertibility_verdict(tmp_path):
    b = 0.1 * np.poly([-2.73, 0.2])
    PolynomialNARX(["y[k-1]", "x1[k-1]", "x1[k-2]", "x1[k-3]"], [0.8, *b]).save(
        tmp_path / "nmp.json")
    proc = run_cli("analyze", "nmp.json", "--x-range", "-5", "5", "--points", "21",
                   "--period", "200", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "NOT USABLE" in proc.stdout
    assert "-2.73" in proc.stdout


def test_analyze_json_has_the_verdict(tmp_path):
    PolynomialNARX(["y[k-1]", "x1[k-1]"], [0.5, 1.0]).save(tmp_path / "ok.json")
    proc = run_cli("analyze", "ok.json", "--x-range", "-5", "5", "--points", "21",
                   "--period", "200", "--json", cwd=tmp_path)
    doc = json.loads(proc.stdout)
    assert doc["invertibility"]["ok"] is True
    assert doc["invertibility"]["zeros"] == []
