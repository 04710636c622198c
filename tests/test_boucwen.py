"""Tests of the Bouc–Wen benchmark plant and its data loader."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.io as sio
from scipy.signal import cont2discrete, dlsim, lfilter

from hystnarx.datasets import BOUCWEN_FILES, BoucWenData, find_boucwen_dir, load_boucwen
from hystnarx.errors import ConvergenceError, DataFileError, InputError
from hystnarx.plants.base import Plant
from hystnarx.plants.boucwen import (
    BoucWen,
    decimate_fir,
    fir1,
    simulate_benchmark,
    upsample_input,
)

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "boucwen"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"benchmark data absent ({DATA})")


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


@pytest.fixture(scope="module")
def data() -> BoucWenData:
    if not DATA.is_dir():
        pytest.skip(f"benchmark data absent ({DATA})")
    return load_boucwen(DATA)


# ---------------------------------------------------------------------------- loader
@needs_data
def test_loader_shapes_and_content(data):
    assert data.fs == 750.0
    assert data.source == DATA.resolve()
    for name, n in [("u_est", 32768), ("u_val_multisine", 8192), ("u_val_sweep", 153000)]:
        u = getattr(data, name)
        y = getattr(data, name.replace("u_", "y_", 1))
        assert u.shape == y.shape == (n,)
        assert u.dtype == np.float64
        assert not u.flags.writeable
    # the README's description of the inputs
    assert rms(data.u_est) == pytest.approx(50.0, rel=1e-4)
    assert np.allclose(data.u_est[:8192], data.u_est[8192:16384])  # periodic multisine
    t = np.arange(data.u_val_sweep.size) / data.fs
    sweep = 40.0 * np.sin(2 * np.pi * (18.0 * t + t**2 / 12.0))
    assert np.max(np.abs(sweep - data.u_val_sweep)) < 1e-8


@needs_data
def test_loader_verify_checksums(data):
    assert load_boucwen(DATA, verify=True).y_val_sweep[-1] == data.y_val_sweep[-1]


@needs_data
def test_loader_default_path_from_repo_root(tmp_path, monkeypatch):
    repo = tmp_path / "repo"
    (repo / "sub" / "deeper").mkdir(parents=True)
    (repo / "pyproject.toml").write_text("")
    shared = tmp_path / "shared" / "data"
    shared.mkdir(parents=True)
    (shared / "boucwen").symlink_to(DATA, target_is_directory=True)
    monkeypatch.chdir(repo / "sub" / "deeper")
    assert find_boucwen_dir() == (shared / "boucwen").resolve()
    assert load_boucwen().u_val_multisine.shape == (8192,)


def test_loader_default_path_absent(tmp_path, monkeypatch):
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    with pytest.raises(DataFileError, match="not shipped") as info:
        load_boucwen()
    assert str(tmp_path / "shared" / "data" / "boucwen") in str(info.value)


def test_loader_missing_folder(tmp_path):
    with pytest.raises(DataFileError, match="no such folder"):
        load_boucwen(tmp_path / "nowhere")


def _copy_data(dst: Path) -> None:
    for name in BOUCWEN_FILES:
        shutil.copy(DATA / name, dst / name)


@needs_data
def test_loader_bad_files(tmp_path):
    _copy_data(tmp_path)
    (tmp_path / "yval_sinesweep.mat").unlink()
    with pytest.raises(DataFileError, match=r"yval_sinesweep\.mat: file missing"):
        load_boucwen(tmp_path)
    sio.savemat(tmp_path / "yval_sinesweep.mat", {"y": np.zeros((1, 153000))})
    with pytest.raises(DataFileError, match="variable 'yval_sinesweep' missing"):
        load_boucwen(tmp_path)
    sio.savemat(tmp_path / "yval_sinesweep.mat", {"yval_sinesweep": np.zeros((1, 10))})
    with pytest.raises(DataFileError, match=r"shape \(1, 10\)"):
        load_boucwen(tmp_path)
    bad = np.zeros((1, 153000))
    bad[0, 7] = np.nan
    sio.savemat(tmp_path / "yval_sinesweep.mat", {"yval_sinesweep": bad})
    with pytest.raises(DataFileError, match="non-finite value at sample 7"):
        load_boucwen(tmp_path)
    sio.savemat(tmp_path / "yval_sinesweep.mat", {"yval_sinesweep": np.zeros((1, 153000))})
    assert load_boucwen(tmp_path).y_val_sweep[0] == 0.0  # shape fine, checksum not asked
    with pytest.raises(DataFileError, match="sha256"):
        load_boucwen(tmp_path, verify=True)
    (tmp_path / "yval_sinesweep.mat").write_bytes(b"not a mat file at all")
    with pytest.raises(DataFileError, match=r"yval_sinesweep\.mat"):
        load_boucwen(tmp_path)


# ------------------------------------------------------- reproduction of the benchmark
@needs_data
def test_reproduces_official_multisine_test_output(data):
    y = simulate_benchmark(data.u_val_multisine, periodic=True)
    err = rms(y - data.y_val_multisine)
    assert err < 1e-10  # 2.2e-16 m measured (output RMS 6.7e-4 m)
    # the interpolation matters: a zero-order hold is far off
    y_zoh = simulate_benchmark(data.u_val_multisine, periodic=True, interpolation="zoh")
    assert rms(y_zoh - data.y_val_multisine) > 1e-5


@needs_data
def test_reproduces_official_sweep_start(data):
    n = 15000  # first 20 s, from rest
    y = simulate_benchmark(data.u_val_sweep[:n], stages=(20,))
    # the record is cut here, so the last outputs see a different end reflection
    err = rms(y[: n - 40] - data.y_val_sweep[: n - 40])
    assert err < 1e-11  # 1.7e-13 m measured, output RMS there 3.5e-4 m
    y_staged = simulate_benchmark(data.u_val_sweep[:n])
    assert rms(y_staged[: n - 40] - data.y_val_sweep[: n - 40]) > 1e-7


@pytest.mark.slow
@needs_data
def test_reproduces_official_sweep_output(data):
    y = simulate_benchmark(data.u_val_sweep, stages=(20,))
    assert rms(y - data.y_val_sweep) < 1e-9  # 2.7e-11 m measured


def test_decimate_matches_centred_fir():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.standard_normal(400))
    b = fir1(5)
    # interior: out[j] = sum_i b[i] x[5 j + 15 - i]
    out = decimate_fir(x, 5)
    full = np.convolve(x, b)
    assert np.allclose(out[3:-3], full[15 : 15 + 5 * len(out) : 5][3:-3], rtol=0, atol=1e-12)
    assert len(out) == 80
    # a linear ramp passes unchanged, ends included (odd reflection keeps ramps)
    ramp = np.linspace(-1.0, 2.0, 301)
    assert np.allclose(decimate_fir(ramp, 2), ramp[::2], atol=1e-12)
    # periodic mode is circular
    s = np.sin(2 * np.pi * 3 * np.arange(200) / 200)
    b2 = fir1(2)
    assert b2.size == 31
    np.testing.assert_allclose(decimate_fir(s, 2, periodic=True), s[::2] * _gain(b2), atol=1e-12)


def _gain(b: np.ndarray) -> float:
    w = 2 * np.pi * 3 / 200
    return float(abs(np.sum(b * np.exp(-1j * w * np.arange(b.size)))))


def test_upsample_input_methods():
    u = np.sin(2 * np.pi * 5 * np.arange(64) / 64)
    f = upsample_input(u, 4, periodic=True)
    t = np.arange(256) / 256
    np.testing.assert_allclose(f, np.sin(2 * np.pi * 5 * t), atol=1e-12)
    np.testing.assert_array_equal(upsample_input(u, 4, method="zoh")[:8], np.repeat(u[:2], 4))
    lin = upsample_input(u, 4, method="linear")
    assert lin[2] == pytest.approx(0.5 * (u[0] + u[1]))
    with pytest.raises(InputError, match="method"):
        upsample_input(u, 4, method="cubic")


# ------------------------------------------------------------------------ the plant
def test_is_a_plant_and_linear_resonance():
    p = BoucWen()
    assert isinstance(p, Plant)
    fn, zeta = p.linear_resonance()
    assert fn == pytest.approx(35.59, abs=5e-3)
    assert zeta == pytest.approx(0.0112, abs=5e-5)


def test_linear_limit_resonance_and_response():
    """beta = 0: z = alpha y, a linear oscillator of stiffness k + alpha."""
    p = BoucWen(beta=0.0, antialias=False)
    fs, n = p.fs, 2**15
    u = np.zeros(n)
    u[0] = 1.0  # a one-sample force pulse (1 N for 1/750 s)
    y = p.simulate(u)
    Y = np.abs(np.fft.rfft(y))
    i = int(np.argmax(Y[1:])) + 1
    a, b, c = np.log(Y[i - 1 : i + 2])
    f_peak = (i + 0.5 * (a - c) / (a - 2 * b + c)) * fs / n  # parabolic interpolation
    kt, m, cc = p.k + p.alpha, p.m, p.c
    zeta = cc / (2 * math.sqrt(kt * m))
    f_analytic = math.sqrt(kt / m) * math.sqrt(1 - 2 * zeta**2) / (2 * math.pi)
    assert f_analytic == pytest.approx(35.5837, abs=1e-3)
    assert f_peak == pytest.approx(f_analytic, abs=0.01)
    # whole response against the exact ZOH discretisation of m y'' + c y' + kt y = u
    A = np.array([[0.0, 1.0], [-kt / m, -cc / m]])
    B = np.array([[0.0], [1.0 / m]])
    sysd = cont2discrete((A, B, np.array([[1.0, 0.0]]), np.zeros((1, 1))), 1 / fs, "zoh")
    _, y_ref, _ = dlsim(sysd, u[:3000])
    scale = np.max(np.abs(y_ref))
    assert np.max(np.abs(y[:3000] - y_ref[:, 0])) < 2e-3 * scale  # Newmark at 15 kHz


def test_hysteresis_present_with_default_parameters():
    p = BoucWen(antialias=False)
    lin = BoucWen(beta=0.0, antialias=False)
    t = np.arange(3000) / 750
    u = 40 * np.sin(2 * np.pi * 10 * t)
    y, yl = p.simulate(u), lin.simulate(u)
    assert rms(y - yl) > 0.05 * rms(yl)  # the hysteretic force changes the response
    assert np.all(np.isfinite(y))


@pytest.mark.parametrize("antialias", [True, False])
def test_online_equals_batch(antialias):
    rng = np.random.default_rng(7)
    u = 50 * rng.standard_normal(600)
    p = BoucWen(antialias=antialias)
    yb = p.simulate(u)
    y0 = p.reset()
    yo = np.array([y0] + [p.step(x) for x in u[:-1]])
    np.testing.assert_array_equal(yo, yb)
    assert yb[0] == 0.0
    # a reset starts over
    p.reset()
    assert p.step(u[0]) == yb[1]


def test_causal_filter_equals_scipy_cascade():
    """Plant = ZOH input on the fine grid, integration, causal fir1 cascade 2·2·5."""
    rng = np.random.default_rng(11)
    u = 30 * rng.standard_normal(300)
    p = BoucWen()
    y = p.simulate(u)
    fine = p.simulate_fine(u)
    assert fine.shape == (20 * u.size + 1,)
    x = fine
    for q in (2, 2, 5):
        x = lfilter(fir1(q), 1.0, x)[::q]
    scale = np.max(np.abs(y))
    np.testing.assert_allclose(y, x[: y.size], rtol=0, atol=1e-11 * scale)
    assert p.filter_delay == pytest.approx(5.25)
    # without the filter the output is the fine-grid displacement at the sample instants
    y_raw = BoucWen(antialias=False).simulate(u)
    np.testing.assert_array_equal(y_raw, fine[::20][: u.size])
    # integrate() with a continuous force differs from the held one (smoothed jumps)
    uf = np.concatenate([[0.0], np.repeat(u, 20)])
    assert np.max(np.abs(p.integrate(uf)[:-1] - fine[:-1])) > 1e-3 * scale


@pytest.mark.parametrize(
    ("kwargs", "arg"),
    [
        ({"m": 0.0}, "m"),
        ({"m": -2.0}, "m"),
        ({"k": 0.0}, "k"),
        ({"c": -1.0}, "c"),
        ({"beta": -1.0}, "beta"),
        ({"nu": 0.5}, "nu"),
        ({"fs": 0.0}, "fs"),
        ({"upsample": 0}, "upsample"),
        ({"upsample": 2.5}, "upsample"),
        ({"gamma": float("nan")}, "gamma"),
        ({"antialias": "yes"}, "antialias"),
    ],
)
def test_bad_parameters(kwargs, arg):
    with pytest.raises(InputError) as info:
        BoucWen(**kwargs)
    assert info.value.argument == arg


def test_bad_input():
    p = BoucWen()
    with pytest.raises(InputError, match="u: contains NaN at sample 2"):
        p.simulate([0.0, 1.0, float("nan")])
    with pytest.raises(InputError, match="u: must be finite"):
        p.step(float("inf"))
    with pytest.raises(InputError, match="stages"):
        simulate_benchmark(np.zeros(100), stages=(2, 5))
    with pytest.raises(InputError, match="plant"):
        simulate_benchmark(np.zeros(100), plant="boucwen")
    with pytest.raises(InputError, match="u_fine"):
        p.integrate(np.array([0.0, np.nan]))


def test_general_exponent_and_blow_up():
    u = 50 * np.random.default_rng(0).standard_normal(300)
    y = BoucWen(nu=2.0, delta=0.5).simulate(u)  # bounded shape: gamma ± delta > 0
    assert np.all(np.isfinite(y)) and 1e-4 < np.max(np.abs(y)) < 1e-2
    with pytest.raises(ConvergenceError, match="did not converge"):
        BoucWen(nu=2.0).simulate(u)  # gamma + delta < 0: z blows up, reported, no NaN
