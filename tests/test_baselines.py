"""Tests of the Prandtl–Ishlinskii baseline: identification and Kuhnen's inverse."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import cont2discrete

from hystnarx.baselines import (
    PIInverseCompensator,
    PrandtlIshlinskiiModel,
    inverse_pi_parameters,
    pi_operator,
    play_outputs,
)
from hystnarx.errors import InputError, NotInvertibleError
from hystnarx.plants import Backlash, PrandtlIshlinskii
from hystnarx.signals import filtered_noise, multisine, sine


def random_pi(rng: np.random.Generator, n: int | None = None):
    n = int(rng.integers(1, 15)) if n is None else n
    thr = np.r_[0.0, np.sort(rng.uniform(0.01, 4.0, n - 1))]
    thr = np.unique(thr)
    w = rng.uniform(0.0, 1.0, thr.size)
    w[0] = rng.uniform(0.05, 1.0)
    return thr, w


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


# ----------------------------------------------------------------------- the inverse
def test_inverse_parameters_small_example():
    # Γ = F_0 + F_1: loading curve r + (r − 1)^+, its inverse s − (s − 1)^+ / 2
    thr_inv, w_inv, z_inv = inverse_pi_parameters([0.0, 1.0], [1.0, 1.0])
    np.testing.assert_allclose(thr_inv, [0.0, 1.0])
    np.testing.assert_allclose(w_inv, [1.0, -0.5])
    np.testing.assert_allclose(z_inv, [0.0, 0.0])


@pytest.mark.parametrize("seed", range(30))
def test_pi_of_inverse_is_identity(seed):
    rng = np.random.default_rng(seed)
    thr, w = random_pi(rng)
    n = 3000
    y = rng.uniform(-8, 8, n) if seed % 2 else 6 * filtered_noise(n, fs=800, seed=seed)
    comp = PIInverseCompensator(thr, w)
    u = comp.compensate(y)
    scale = max(1.0, np.max(np.abs(y)))
    assert np.max(np.abs(pi_operator(u, thr, w) - y)) < 1e-12 * scale
    # and the inverse, as a PI operator of its own, undoes Γ from a random initial state
    z0 = play_outputs(rng.uniform(-3, 3, 50), thr)[-1]
    thr_inv, w_inv, z_inv = inverse_pi_parameters(thr, w, initial_state=z0)
    x = rng.uniform(-5, 5, n)
    back = pi_operator(pi_operator(x, thr, w, initial_state=z0), thr_inv, w_inv,
                       initial_state=z_inv)
    assert np.max(np.abs(back - x)) < 1e-12 * 5


def test_step_equals_compensate_bit_for_bit():
    rng = np.random.default_rng(1)
    thr, w = random_pi(rng, 8)
    comp = PIInverseCompensator(thr, w, offset=0.2, u_min=-3.0, u_max=3.0)
    r = rng.uniform(-6, 6, 1000)
    batch = comp.compensate(r)
    comp.reset()
    online = np.array([comp.step(x) for x in r])
    np.testing.assert_array_equal(batch, online)


@pytest.mark.parametrize("seed", range(10))
def test_limits_respected_and_state_follows_the_applied_input(seed):
    rng = np.random.default_rng(100 + seed)
    thr, w = random_pi(rng)
    lo, hi = -2.0, 2.5
    comp = PIInverseCompensator(thr, w, offset=0.1, u_min=lo, u_max=hi)
    r = 6 * filtered_noise(2000, fs=800, seed=seed)  # beyond the reachable range at times
    u = comp.compensate(r)
    assert u.min() >= lo and u.max() <= hi
    assert np.any(u == lo) and np.any(u == hi)
    inside = (u > lo) & (u < hi)
    assert inside.sum() > 100
    # wherever the limits are not active the applied input achieves the reference exactly
    achieved = pi_operator(u, thr, w) + 0.1
    assert np.max(np.abs(achieved[inside] - r[inside])) < 1e-11


def test_not_invertible():
    with pytest.raises(NotInvertibleError):
        PIInverseCompensator([0.5, 1.0], [1.0, 1.0])
    with pytest.raises(NotInvertibleError):
        PIInverseCompensator([0.0, 1.0], [0.0, 1.0])
    with pytest.raises(NotInvertibleError):
        PIInverseCompensator([0.0, 1.0], [1.0, -0.1])


@pytest.mark.parametrize("kwargs, arg", [
    ({"thresholds": [0.0, 1.0, 1.0], "weights": [1, 1, 1]}, "thresholds"),
    ({"thresholds": [0.0, 1.0], "weights": [1.0]}, "weights"),
    ({"thresholds": [0.0, 1.0], "weights": [1.0, 1.0], "u_min": 1.0, "u_max": 0.0}, "u_max"),
    ({"thresholds": [0.0, 1.0], "weights": [1.0, 1.0], "offset": np.nan}, "offset"),
])
def test_compensator_bad_arguments(kwargs, arg):
    with pytest.raises(InputError) as exc:
        PIInverseCompensator(**kwargs)
    assert exc.value.argument == arg


# -------------------------------------------------------------------- identification
@pytest.mark.parametrize("seed", range(10))
def test_static_fit_recovers_known_operator(seed):
    rng = np.random.default_rng(seed)
    thr, w = random_pi(rng, 8)
    u = 4 * filtered_noise(4000, fs=800, seed=seed)
    y = pi_operator(u, thr, w) + 0.3
    model = PrandtlIshlinskiiModel(thresholds=thr, lag_order=0).fit(u, y)
    np.testing.assert_allclose(model.weights_, w, atol=1e-9)
    assert model.offset_ == pytest.approx(0.3, abs=1e-9)
    np.testing.assert_allclose(model.predict(u), y, atol=1e-9)


def test_dynamic_fit_recovers_the_pi_plant():
    plant = PrandtlIshlinskii(omega_n=2 * np.pi * 3.0, zeta=0.5, gain=2.0)
    u = np.clip(filtered_noise(fs=plant.fs, duration=20, rms=2.0, seed=3), -5, 5)
    y = plant.simulate(u)
    model = PrandtlIshlinskiiModel(thresholds=plant.thresholds, lag_order=2).fit(u, y)
    np.testing.assert_allclose(model.weights_, plant.gain * plant.weights, atol=1e-8)
    wn, z = plant.omega_n, plant.zeta
    num, den, _ = cont2discrete(([wn**2], [1.0, 2 * z * wn, wn**2]), 1 / plant.fs, "zoh")
    np.testing.assert_allclose(model.a_, den, atol=1e-9)
    np.testing.assert_allclose(model.b_, num.ravel() / (num.sum() / den.sum()), atol=1e-8)
    assert abs(model.offset_) < 1e-9
    np.testing.assert_allclose(model.predict(u), y, atol=1e-8)


def test_model_inverse_beats_static_linear_inverse_on_pi_plant():
    """Identified PI inverse vs u = (r − c)/g of a linear model fitted to the same data."""
    plant = PrandtlIshlinskii()
    # excitation not reaching the ends of the range: the model's thresholds differ from the
    # plant's (spread over the data's input range)
    u_id = np.clip(filtered_noise(fs=plant.fs, duration=30, rms=1.6, seed=11),
                   plant.u_min, plant.u_max)
    y_id = plant.simulate(u_id)
    model = PrandtlIshlinskiiModel(n_operators=10).fit(u_id, y_id)
    assert not np.allclose(model.thresholds_, plant.thresholds)
    linear = PrandtlIshlinskiiModel(n_operators=1).fit(u_id, y_id)  # an ARX(2, 2)
    lo, hi = plant.output_range
    amp = 0.4 * (hi - lo)
    refs = [sine(fs=plant.fs, duration=20, frequency=0.2, amplitude=amp),
            multisine(fs=plant.fs, duration=20, frequencies=[0.1, 0.3, 0.7],
                      amplitudes=[amp / 2, amp / 4, amp / 8])]
    for r in refs:
        u_pi = model.inverse(u_min=plant.u_min, u_max=plant.u_max).compensate(r)
        u_lin = np.clip((r - linear.offset_) / linear.weights_[0], plant.u_min, plant.u_max)
        e_pi = rms(plant.simulate(u_pi) - r)
        e_lin = rms(plant.simulate(u_lin) - r)
        assert e_pi < 0.5 * e_lin


def test_fit_on_other_plant_gives_a_usable_model():
    """On a backlash (w_0 = 0 in truth) the fit stays finite; the inverse may not exist."""
    plant = Backlash()
    u = filtered_noise(fs=plant.fs, duration=5, rms=2.0, seed=2)
    y = plant.simulate(u)
    model = PrandtlIshlinskiiModel().fit(u, y)
    assert np.all(model.weights_ >= 0) and np.all(np.isfinite(model.predict(u)))
    assert rms(model.predict(u) - y) < 0.2 * np.std(y)
    # a bounded linear share makes it invertible
    frac = 0.05
    model = PrandtlIshlinskiiModel(min_linear_fraction=frac).fit(u, y)
    assert model.weights_[0] >= frac * model.weights_.sum() * (1 - 1e-12)
    assert rms(model.predict(u) - y) < 0.2 * np.std(y)
    r = 0.5 * y
    u_c = model.inverse(u_min=plant.u_min, u_max=plant.u_max).compensate(r)
    assert np.all(np.isfinite(u_c)) and u_c.min() >= plant.u_min and u_c.max() <= plant.u_max


@pytest.mark.parametrize("frac", [0.0, 0.3, 0.6])
def test_linear_share_bound_static(frac):
    rng = np.random.default_rng(9)
    thr, w = random_pi(rng, 6)
    w[0] = 0.01  # the truth violates the bound unless frac == 0
    u = 4 * filtered_noise(3000, fs=800, seed=9)
    y = pi_operator(u, thr, w)
    model = PrandtlIshlinskiiModel(thresholds=thr, lag_order=0, min_linear_fraction=frac)
    model.fit(u, y)
    assert model.weights_[0] >= frac * model.weights_.sum() * (1 - 1e-12)
    if frac == 0.0:
        np.testing.assert_allclose(model.weights_, w, atol=1e-9)
    else:
        assert model.rmse_ > 1e-6


@pytest.mark.parametrize("kwargs, data, arg", [
    ({"n_operators": 0}, None, "n_operators"),
    ({"lag_order": -1}, None, "lag_order"),
    ({"thresholds": [0.5, 1.0]}, None, "thresholds"),
    ({"min_linear_fraction": 1.0}, None, "min_linear_fraction"),
    ({"min_linear_fraction": -0.1}, None, "min_linear_fraction"),
    ({}, (np.ones(500), np.ones(500)), "u"),
    ({}, (np.zeros(10), np.zeros(10)), "u"),
    ({}, (np.arange(500.0), np.zeros(400)), "u"),
])
def test_model_bad_arguments(kwargs, data, arg):
    if data is None:
        u = filtered_noise(1000, fs=800, seed=0)
        data = (u, u)
    with pytest.raises(InputError) as exc:
        PrandtlIshlinskiiModel(**kwargs).fit(*data)
    assert exc.value.argument == arg


def test_unfitted_model():
    with pytest.raises(InputError):
        PrandtlIshlinskiiModel().predict([0.0, 1.0])


def test_output_error_jacobian_matches_finite_differences():
    from hystnarx.baselines import _linear_share, _output_error_problem

    rng = np.random.default_rng(0)
    thr, _ = random_pi(rng, 5)
    u = 3 * filtered_noise(400, fs=800, seed=0)
    P = play_outputs(u, thr)
    y = rng.standard_normal(400)
    for p in (1, 2, 3):
        T = _linear_share(thr.size, 0.2)
        _, resid, jac, _ = _output_error_problem(P, y, p, T)
        # a stable A: poles at 0.9, 0.5, 0.2 (first p of them)
        a = np.poly([0.9, 0.5, 0.2][:p])[1:]
        x = np.r_[a, rng.uniform(0.01, 0.1, p - 1), rng.uniform(0.1, 1.0, thr.size), 0.3]
        J = jac(x)
        eps = 1e-6
        for i in range(x.size):
            dx = np.zeros_like(x)
            dx[i] = eps
            fd = (resid(x + dx) - resid(x - dx)) / (2 * eps)
            np.testing.assert_allclose(J[:, i], fd, atol=1e-6 * (1 + np.max(np.abs(fd))))


def test_output_error_is_robust_to_measurement_noise():
    """ARX is biased by noise at 800 Hz; the output-error refinement recovers the lag."""
    plant = PrandtlIshlinskii()
    u = np.clip(filtered_noise(fs=plant.fs, duration=10, rms=1.6, seed=4), -5, 5)
    y = plant.simulate(u) + 0.01 * np.random.default_rng(4).standard_normal(u.size)
    arx = PrandtlIshlinskiiModel(method="equation-error").fit(u, y)
    oe = PrandtlIshlinskiiModel(method="output-error").fit(u, y)
    _, den, _ = cont2discrete(([plant.omega_n**2],
                               [1.0, 2 * plant.zeta * plant.omega_n, plant.omega_n**2]),
                              1 / plant.fs, "zoh")
    assert np.max(np.abs(oe.a_ - den)) < 1e-3 < np.max(np.abs(arx.a_ - den))
    assert oe.rmse_ < 0.5 * arx.rmse_
    assert oe.rmse_ < 0.02  # ≈ the noise level 0.01
    assert oe.weights_.sum() == pytest.approx(plant.weights.sum(), rel=0.02)
