"""Tests of hystnarx.signals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal as sps

from hystnarx import signals as S
from hystnarx.errors import InputError

FS = 800.0


def test_time_vector_and_lengths():
    t = S.time_vector(4, fs=FS)
    np.testing.assert_array_equal(t, np.arange(4) / FS)
    assert S.time_vector(fs=FS, duration=0.5).size == 400
    assert S.n_samples(None, fs=FS, duration=1.0) == 800
    with pytest.raises(InputError, match="exactly one"):
        S.time_vector(4, fs=FS, duration=1.0)
    with pytest.raises(InputError, match="exactly one"):
        S.time_vector(fs=FS)
    with pytest.raises(InputError, match="n"):
        S.time_vector(0, fs=FS)
    with pytest.raises(InputError, match="n"):
        S.time_vector(2.5, fs=FS)
    with pytest.raises(InputError, match="fs"):
        S.time_vector(4, fs=0.0)
    with pytest.raises(InputError, match="duration"):
        S.time_vector(fs=FS, duration=1e-5)


def test_filtered_noise_seeded_and_scaled():
    a = S.filtered_noise(5000, fs=FS, seed=3, rms=0.7, mean=1.5)
    b = S.filtered_noise(5000, fs=FS, seed=3, rms=0.7, mean=1.5)
    c = S.filtered_noise(5000, fs=FS, seed=4, rms=0.7, mean=1.5)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert a.dtype == np.float64 and a.shape == (5000,)
    assert a.mean() == pytest.approx(1.5, abs=1e-12)
    assert np.sqrt(np.mean((a - 1.5) ** 2)) == pytest.approx(0.7, rel=1e-12)
    g = np.random.default_rng(3)
    np.testing.assert_array_equal(S.filtered_noise(5000, fs=FS, seed=g, rms=0.7, mean=1.5), a)


def test_filtered_noise_spectrum_respects_cutoff():
    x = S.filtered_noise(fs=FS, duration=200.0, cutoff=6.0, seed=1)
    f, pxx = sps.welch(x, fs=FS, nperseg=8192)
    band = pxx[(f > 0.5) & (f < 4.0)].mean()
    stop = pxx[(f > 10.0) & (f < 100.0)].mean()
    assert band / stop > 1e6  # Blackman–Harris: far more than 60 dB
    # −6 dB (half amplitude, quarter power) at the cut-off
    h = S.fir_lowpass(fs=FS, cutoff=6.0)
    _, resp = sps.freqz(h, worN=[6.0], fs=FS)
    assert abs(resp[0]) == pytest.approx(0.5, abs=0.02)
    assert h.size % 2 == 1 and np.allclose(h, h[::-1])  # linear phase, type I
    # a 20 Hz cut-off keeps 15 Hz
    y = S.filtered_noise(fs=FS, duration=100.0, cutoff=20.0, seed=1)
    f, pyy = sps.welch(y, fs=FS, nperseg=8192)
    assert pyy[(f > 14) & (f < 16)].mean() / pyy[(f > 1) & (f < 5)].mean() > 0.5


def test_filtered_noise_has_no_startup_transient():
    # with the filter's warm-up kept, the first samples would ramp up from zero
    heads = [S.filtered_noise(4000, fs=FS, seed=s)[:40] for s in range(60)]
    tails = [S.filtered_noise(4000, fs=FS, seed=s)[-40:] for s in range(60)]
    ratio = np.sqrt(np.mean(np.square(heads)) / np.mean(np.square(tails)))
    assert 0.75 < ratio < 1.33


def test_filtered_noise_validation():
    with pytest.raises(InputError, match="cutoff"):
        S.filtered_noise(100, fs=FS, cutoff=400.0)
    with pytest.raises(InputError, match="cutoff"):
        S.filtered_noise(100, fs=FS, cutoff=-1.0)
    with pytest.raises(InputError, match="rms"):
        S.filtered_noise(100, fs=FS, rms=-1.0)
    with pytest.raises(InputError, match="seed"):
        S.filtered_noise(100, fs=FS, seed=-3)
    with pytest.raises(InputError, match="fs"):
        S.filtered_noise(100, fs=-FS)
    with pytest.raises(InputError, match="order"):
        S.filtered_noise(100, fs=FS, order=1)


def test_sine_triangle_in_phase():
    s = S.sine(1600, fs=FS, frequency=2.0, amplitude=3.0, offset=1.0)
    tr = S.triangle(1600, fs=FS, frequency=2.0, amplitude=3.0, offset=1.0)
    assert s[0] == pytest.approx(1.0) and tr[0] == pytest.approx(1.0)
    assert tr.max() == pytest.approx(4.0) and tr.min() == pytest.approx(-2.0)
    # same sign as the sine around the offset, peaks at the same samples
    assert np.all(np.sign(np.round(s - 1, 9)) == np.sign(np.round(tr - 1, 9)))
    assert np.argmax(tr[:400]) == np.argmax(s[:400]) == 100
    # constant rate 4·A·f = 24 /s away from the peaks
    rate = np.diff(tr[:90]) * FS
    np.testing.assert_allclose(rate, 24.0, rtol=1e-9)


def test_multisine_and_paper_references():
    t = S.time_vector(fs=FS, duration=2.0)
    ref = S.paper_reference("sine", duration=2.0, fs=FS)
    np.testing.assert_allclose(ref, 2 + 2 * np.sin(4 * np.pi * t), atol=1e-12)
    multi = S.paper_reference("multi", duration=2.0, fs=FS)
    expected = (4 * np.sin(np.pi * t) + 1.2 * np.sin(4 * np.pi * t)
                + 1.5 * np.sin(8 * np.pi * t) + 0.8 * np.sin(6 * np.pi * t))
    np.testing.assert_allclose(multi, expected, atol=1e-12)
    with pytest.raises(InputError, match="which"):
        S.paper_reference("square", duration=1.0)
    with pytest.raises(InputError, match="amplitudes"):
        S.multisine(10, fs=FS, frequencies=[1, 2], amplitudes=[1])
    with pytest.raises(InputError, match="phases"):
        S.multisine(10, fs=FS, frequencies=[1, 2], amplitudes=[1, 1], phases=[0])


def test_step_staircase_loading_unloading():
    x = S.step(100, fs=FS, at=0.05, initial=-1.0, final=2.0)
    assert x[39] == -1.0 and x[40] == 2.0 and x.dtype == np.float64
    st = S.staircase([0.0, 1.0, -2.0], 0.01, fs=FS)
    np.testing.assert_array_equal(st, np.repeat([0.0, 1.0, -2.0], 8))
    with pytest.raises(InputError, match="hold"):
        S.staircase([0, 1], 0.0, fs=FS)
    lu = S.loading_unloading([1.0, 2.0], fs=FS, frequency=1.0, offset=0.5)
    assert lu.size == 1600
    assert lu[0] == pytest.approx(0.5) and lu[800] == pytest.approx(0.5)
    assert lu[:800].max() == pytest.approx(1.5) and lu[800:].min() == pytest.approx(-1.5)
    assert lu[200] == pytest.approx(1.5)  # loading first
    with pytest.raises(InputError, match="amplitudes"):
        S.loading_unloading([-1.0], fs=FS, frequency=1.0)
    with pytest.raises(InputError, match="frequency"):
        S.triangle(10, fs=FS, frequency=0.0)
