"""Tests of hystnarx.control.tf: transfer functions, ZOH simulation, identification."""

import json
import math

import numpy as np
import pytest
import scipy.signal

from hystnarx.control.tf import TransferFunction, identify_tf, nrmse, validate_tf
from hystnarx.errors import HystnarxError, InputError

EQ17 = ([0.01592, 0.05524], [1.0, 0.142, 0.05544])


def eq17(**kw):
    return TransferFunction(*EQ17, time_unit="samples", fs=800.0, **kw)


def prbs(n, hold, seed):
    rng = np.random.default_rng(seed)
    return np.repeat(rng.choice([-1.0, 1.0], n // hold + 1), hold)[:n]


def test_eq17_properties():
    H = eq17()
    assert H.dc_gain == pytest.approx(0.05524 / 0.05544)
    wn = math.sqrt(0.05544)
    assert wn == pytest.approx(0.2355, abs=1e-4)
    assert np.abs(H.poles) == pytest.approx([wn, wn])
    zeta = -H.poles[0].real / wn
    assert zeta == pytest.approx(0.30, abs=0.005)
    assert H.zeros == pytest.approx([-0.05524 / 0.01592])
    assert H.is_stable and H.is_proper and H.is_strictly_proper
    assert "s^2 + 0.142 s + 0.05544" in str(H)
    assert "0.01592 s + 0.05524" in str(H)


def test_validation():
    with pytest.raises(InputError, match="proper"):
        TransferFunction([1, 0, 0], [1, 1])
    with pytest.raises(InputError, match="den"):
        TransferFunction([1], [0, 0])
    with pytest.raises(InputError, match="num"):
        TransferFunction([np.nan], [1, 1])
    with pytest.raises(InputError, match="time_unit"):
        TransferFunction([1], [1, 1], time_unit="ms")
    with pytest.raises(InputError, match="fs"):
        TransferFunction([1], [1, 1]).simulate(np.ones(10))
    # normalisation: den becomes monic
    G = TransferFunction([2.0], [2.0, 4.0])
    assert G.den == pytest.approx([1.0, 2.0]) and G.num == pytest.approx([1.0])


def test_seconds_samples_round_trip_and_same_simulation():
    H = eq17()
    Hs = H.to_seconds()
    assert Hs.time_unit == "s"
    assert Hs.den == pytest.approx([1.0, 0.142 * 800, 0.05544 * 800**2])
    assert Hs.num == pytest.approx([0.01592 * 800, 0.05524 * 800**2])
    back = Hs.to_samples()
    assert back.num == pytest.approx(H.num) and back.den == pytest.approx(H.den)
    u = prbs(500, 7, 1)
    assert np.max(np.abs(Hs.simulate(u) - H.simulate(u))) < 1e-10
    assert Hs.dc_gain == pytest.approx(H.dc_gain)


def test_zoh_simulation_is_exact_for_steps_and_matches_scipy():
    H = eq17()
    t = np.arange(300.0)
    y = H.simulate(np.ones(300))
    assert y[0] == 0.0  # strictly proper, at rest: y_0 = 0 (DAQ timing convention)
    assert np.max(np.abs(y - H.step_response(t))) < 1e-10
    # against scipy's own ZOH discretisation
    u = prbs(400, 5, 2)
    bd, ad, _ = scipy.signal.cont2discrete((H.num, H.den), 1.0, method="zoh")
    ref = scipy.signal.lfilter(np.ravel(bd), ad, u)
    assert np.max(np.abs(H.simulate(u) - ref)) < 1e-10


def test_step_response_first_order_analytic_and_fractional_delay():
    G = TransferFunction([2.0], [5.0, 1.0], delay=3.4)
    t = np.linspace(0, 30, 301)
    expected = np.where(t > 3.4, 2.0 * (1 - np.exp(-(t - 3.4) / 5.0)), 0.0)
    assert np.max(np.abs(G.step_response(t) - expected)) < 1e-12
    # ZOH simulation with a fractional delay hits the exact values at the samples
    y = G.simulate(np.ones(31), fs=1.0)
    assert np.max(np.abs(y - expected[::10])) < 1e-12
    # and a delayed pulse: the held input switches 0.4 s into the period
    u = np.zeros(20)
    u[0] = 1.0
    yp = G.simulate(u, fs=1.0)
    tt = np.arange(20.0)
    sr = G.step_response(tt)
    sr1 = G.step_response(np.maximum(tt - 1.0, 0.0)) * (tt >= 1.0)
    assert np.max(np.abs(yp - (sr - sr1))) < 1e-12


def test_freqresp_matches_scipy():
    H = eq17()
    w = np.logspace(-3, 1, 50)
    _, h = scipy.signal.freqs(H.num, H.den, worN=w)
    assert np.max(np.abs(H.freqresp(w) - h)) < 1e-12
    D = TransferFunction([1.0], [1.0, 1.0], delay=0.5)
    assert D.freqresp([2.0])[0] == pytest.approx(np.exp(-1j) / (1 + 2j))


def test_dict_json_round_trip_and_scipy_export():
    H = eq17(delay=0.0)
    d = json.loads(json.dumps(H.to_dict()))
    H2 = TransferFunction.from_dict(d)
    assert H2 == H and H2.fs == 800.0 and H2.time_unit == "samples"
    lti = H.to_scipy()
    assert np.allclose(lti.den, H.den)
    with pytest.raises(InputError, match="d"):
        TransferFunction.from_dict({"num": [1]})
    with pytest.raises(InputError, match="delay"):
        TransferFunction([1], [1, 1], delay=1.0).to_scipy()


def test_to_control():
    H = eq17()
    try:
        import control  # noqa: F401
    except ImportError:
        with pytest.raises(HystnarxError, match="control"):
            H.to_control()
    else:
        c = H.to_control()
        assert np.allclose(np.ravel(c.den[0][0]), H.den)


def test_pade_approximation_close_at_low_frequency():
    G = TransferFunction([1.0], [1.0, 1.0], delay=0.3)
    Gp = G.pade(5)
    assert Gp.delay == 0.0 and Gp.order == 6
    w = np.linspace(0.01, 3, 20)
    assert np.max(np.abs(Gp.freqresp(w) - G.freqresp(w))) < 1e-6


@pytest.mark.parametrize("seed", [0, 1])
def test_identify_eq17_in_samples_from_noisy_prbs(seed):
    """Recover eq. 17 (time in samples) from PRBS data with 5 % output noise."""
    H = eq17()
    u = prbs(6000, 8, seed)
    y = H.simulate(u)
    rng = np.random.default_rng(100 + seed)
    yn = y + 0.05 * np.std(y) * rng.standard_normal(y.size)
    r = identify_tf(u, yn, fs=800.0, order=(2, 1), time_unit="samples")
    est = np.r_[r.tf.num, r.tf.den[1:]]
    true = np.r_[H.num, H.den[1:]]
    rel = np.abs(est / true - 1)
    # denominator and b0 within 1 %, the weakly excited b1 within 5 %
    assert rel[1:].max() < 0.01, rel
    assert rel[0] < 0.05, rel
    assert r.nrmse_ == pytest.approx(0.05, abs=0.005)  # the noise floor
    assert r.nrmse_ < r.arx_nrmse_  # output error improves on the ARX start
    # validation on fresh data without noise
    u2 = prbs(3000, 11, 50 + seed)
    assert validate_tf(r.tf, u2, H.simulate(u2), initial="zero") < 0.02


def test_identify_in_seconds_filtered_noise():
    fs = 200.0
    wn, zeta = 2 * np.pi * 5.0, 0.5
    G = TransferFunction([2 * wn**2], [1.0, 2 * zeta * wn, wn**2], fs=fs)
    rng = np.random.default_rng(3)
    b, a = scipy.signal.butter(4, 20.0 / (fs / 2))
    u = scipy.signal.lfilter(b, a, rng.standard_normal(4000))
    y = G.simulate(u)
    yn = y + 0.05 * np.std(y) * rng.standard_normal(y.size)
    r = identify_tf(u, yn, fs=fs, order=(2, 0), time_unit="s")
    assert r.tf.time_unit == "s"
    assert r.tf.den == pytest.approx(G.den, rel=0.01)
    assert r.tf.num == pytest.approx(G.num, rel=0.01)
    p = r.tf.poles[0]
    assert abs(p) == pytest.approx(wn, rel=0.01)


def test_identify_fopdt():
    G = TransferFunction([2.0], [5.0, 1.0], delay=3.4, time_unit="samples")
    u = prbs(3000, 15, 4)
    rng = np.random.default_rng(5)
    y = G.simulate(u) + 0.02 * rng.standard_normal(3000)
    r = identify_tf(u, y, fs=100.0, order="fopdt", time_unit="samples")
    K = r.tf.dc_gain
    tau = 1.0 / r.tf.den[-1]
    assert K == pytest.approx(2.0, rel=0.02)
    assert tau == pytest.approx(5.0, rel=0.03)
    assert r.tf.delay == pytest.approx(3.4, abs=0.1)


def test_identify_initial_state_fit_for_a_record_cut_mid_experiment():
    H = eq17()
    u = prbs(8000, 8, 6)
    y = H.simulate(u)
    u_cut, y_cut = u[3000:], y[3000:]
    fit = identify_tf(u_cut, y_cut, fs=800.0, time_unit="samples", initial="fit")
    zero = identify_tf(u_cut, y_cut, fs=800.0, time_unit="samples", initial="zero")
    assert fit.nrmse_ < 1e-3
    assert fit.nrmse_ < zero.nrmse_


def test_identify_bad_input():
    u = prbs(50, 2, 0)
    with pytest.raises(InputError, match="y"):
        identify_tf(u, u, fs=1.0, order=(2, 1))  # 50 samples < 20 × 4 parameters
    with pytest.raises(InputError, match="order"):
        identify_tf(u, u, fs=1.0, order=(1, 2))
    with pytest.raises(InputError, match="u"):
        identify_tf(np.ones(500), np.arange(500.0), fs=1.0)
    with pytest.raises(InputError, match="lengths"):
        identify_tf(np.ones(500), np.ones(400), fs=1.0)


def test_nrmse_eq8():
    y = np.array([0.0, 1.0, 2.0, 3.0])
    assert nrmse(y, y) == 0.0
    assert nrmse(y, np.full(4, y.mean())) == pytest.approx(1.0)
    with pytest.raises(InputError, match="constant"):
        nrmse(np.ones(4), np.zeros(4))


def test_fitted_initial_state_is_exact_on_noise_free_data():
    """initial="fit" must not be worse than the true (zero) initial state (regression)."""
    from hystnarx.signals import filtered_noise

    H = TransferFunction([0.01592, 0.05524], [1, 0.142, 0.05544], time_unit="samples", fs=800)
    u = filtered_noise(2000, fs=800, cutoff=20, seed=5)
    y = H.simulate(u)
    res = identify_tf(u, y, fs=800, order=(2, 1), time_unit="samples", initial="fit")
    assert res.nrmse_ < 1e-9


def test_tf_file_round_trip_and_validation(tmp_path):
    import json

    from hystnarx.errors import ModelFileError

    tf = TransferFunction([0.01592, 0.05524], [1.0, 0.142, 0.05544], time_unit="samples")
    f = tmp_path / "tf.json"
    tf.save(f, extra={"nrmse": 0.039})
    assert TransferFunction.load(f) == tf
    data = json.loads(f.read_text())
    assert data["nrmse"] == 0.039 and data["schema_version"] == 1
    f.write_text(json.dumps(data["transfer_function"]))  # a bare to_dict() is accepted
    assert TransferFunction.load(f) == tf
    for broken, match in [
        ({**data, "schema_version": 2}, "schema version 2"),
        ({**data, "transfer_function": {"num": [1.0]}}, "not a transfer-function file"),
        ({**data, "transfer_function": {"num": [1.0], "den": [0.0]}}, "tf.json"),
    ]:
        f.write_text(json.dumps(broken))
        with pytest.raises(ModelFileError, match=match):
            TransferFunction.load(f)
    with pytest.raises(InputError, match="extra"):
        tf.save(f, extra={"format": "x"})
