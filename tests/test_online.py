"""Recursive least squares for a fixed NARX structure (hystnarx.narx.online)."""

import numpy as np
import pytest

import hystnarx as hx
from hystnarx.errors import InputError
from hystnarx.narx.online import OnlineNARX, adapted_terms
from hystnarx.signals import filtered_noise


def _eq13_data(n_seconds=5.0, seed=1, model=None):
    x = filtered_noise(fs=800.0, duration=n_seconds, rms=1.0, seed=seed)
    m = hx.paper_model() if model is None else model
    return x, m.free_run(x)


def _zeros_like(model):
    return hx.PolynomialNARX(model.terms, np.zeros(model.n_terms))


def test_recovers_eq13_noise_free():
    true = hx.paper_model()
    x, y = _eq13_data()
    rls = OnlineNARX(_zeros_like(true), forgetting=1.0, p0=1e8).fit(x, y)
    assert np.max(np.abs(rls.coefficients_ - true.coefficients)) < 1e-6
    assert rls.n_updates_ == x.size - true.start
    assert rls.model() .coefficients == pytest.approx(rls.coefficients_, abs=0)


def test_ud_form_equals_textbook_rls_over_random_cases():
    """Bierman's UD update reproduces P-form RLS (θ and P) for many seeded cases."""
    true = hx.paper_model()
    for seed in range(8):
        rng = np.random.default_rng(seed)
        lam = float(rng.uniform(0.9, 1.0))
        x, y = _eq13_data(1.0, seed=seed + 10)
        y = y + 0.01 * rng.standard_normal(y.size)
        theta0 = rng.standard_normal(true.n_terms)
        start = hx.PolynomialNARX(true.terms, theta0)
        rls = OnlineNARX(start, forgetting=lam, p0=10.0, trace_max=1e300).fit(x, y)
        psi = true.regressor_matrix(x, y)
        P = 10.0 * np.eye(true.n_terms)
        th = theta0.copy()
        for k in range(psi.shape[0]):
            p = psi[k]
            e = y[k + true.start] - p @ th
            K = P @ p / (lam + p @ P @ p)
            th = th + K * e
            P = (P - np.outer(K, p @ P)) / lam
        assert np.allclose(rls.coefficients_, th, rtol=1e-8, atol=1e-10)
        assert np.allclose(rls.covariance_, P, rtol=1e-7, atol=1e-12 * np.max(np.abs(P)))


def test_update_equals_fit_bit_for_bit():
    true = hx.paper_model()
    x, y = _eq13_data(0.5)
    a = OnlineNARX(_zeros_like(true), forgetting=0.99).fit(x, y)
    b = OnlineNARX(_zeros_like(true), forgetting=0.99)
    errs = [b.update(x[k], y[k]) for k in range(x.size)]
    assert np.array_equal(a.coefficients_, b.coefficients_)
    assert np.array_equal(a.errors_, np.array(errs))
    assert errs[0] == 0.0 and b.last_error_ == errs[-1]


def _step_change_data(n_before=4000, n_after=1200, seed=3):
    """Eq. 13 whose gain and sign(Δx) weights jump at ``n_before``; the input is noise
    filtered at 100 Hz (at 800 Hz), rich enough that 200 samples determine θ."""
    before = hx.paper_model()
    theta_b = before.coefficients * np.array([1.0, 0.8, 1.2, 1.0, 1.0, 1.2])
    after = hx.PolynomialNARX(before.terms, theta_b)
    x = filtered_noise(fs=800.0, duration=(n_before + n_after) / 800.0, rms=1.0, seed=seed,
                       cutoff=100.0)
    y = np.zeros(x.size)
    for k in range(1, x.size):  # eq. 13 written out, its coefficients switched at n_before
        sdx = np.sign(x[k - 1] - x[k - 2]) if k >= 2 else 0.0
        sdy = np.sign(y[k - 1] - y[k - 2]) if k >= 2 else 0.0
        psi = np.array([y[k - 1], x[k - 1], sdx, sdy, y[k - 1] * sdy, y[k - 1] * sdx * sdy])
        y[k] = psi @ (before if k < n_before else after).coefficients
    return x, y, before, after, n_before


def test_tracks_a_step_change_with_memory_of_200_samples():
    """λ = 0.995 is a memory of 1/(1 − λ) = 200 samples: after 200 samples at most ~e⁻¹ of
    the change is left (λ^200 = 0.37), after 1000 samples under 1 %."""
    x, y, before, after, n0 = _step_change_data()
    rls = OnlineNARX(before, forgetting=0.995, p0=1e3)
    rls.fit(x[:n0], y[:n0])
    assert np.max(np.abs(rls.coefficients_ - before.coefficients)) < 1e-8
    step = np.linalg.norm(after.coefficients - before.coefficients)
    rls.fit(x[n0 : n0 + 200], y[n0 : n0 + 200])
    left_200 = np.linalg.norm(rls.coefficients_ - after.coefficients) / step
    rls.fit(x[n0 + 200 : n0 + 1000], y[n0 + 200 : n0 + 1000])
    left_1000 = np.linalg.norm(rls.coefficients_ - after.coefficients) / step
    assert left_200 < 0.42
    assert left_1000 < 0.01
    assert left_1000 < left_200


def test_covariance_reset_tracks_a_step_change_within_200_samples_exactly():
    """The reset path (P ← p0 I at the change) gives the new coefficients within 1e-6."""
    x, y, before, after, n0 = _step_change_data()
    rls = OnlineNARX(before, forgetting=0.995, p0=1e6)
    rls.fit(x[:n0], y[:n0])
    rls.reset_covariance()
    rls.fit(x[n0 : n0 + 200], y[n0 : n0 + 200])
    assert np.max(np.abs(rls.coefficients_ - after.coefficients)) < 1e-6


def test_automatic_reset_tracks_a_step_change_within_200_samples():
    """λ = 0.995 with covariance resetting on a detected change (|e| above a threshold well
    over the rounding level): the new coefficients within 1e-6 after 200 samples, one reset,
    none before the change."""
    x, y, before, after, n0 = _step_change_data()
    rls = OnlineNARX(before, forgetting=0.995, p0=1e6, reset_error=1e-6)
    rls.fit(x[:n0], y[:n0])
    assert rls.n_resets_ == 0
    rls.fit(x[n0 : n0 + 200], y[n0 : n0 + 200])
    assert rls.n_resets_ == 1
    assert np.max(np.abs(rls.coefficients_ - after.coefficients)) < 1e-6


def test_no_covariance_windup_without_excitation():
    """A held input after an excited stretch: the bounded trace stays bounded, the unbounded
    one grows by orders of magnitude, and the estimate does not move (noise free)."""
    true = hx.paper_model()
    x, y = _eq13_data(2.0)
    hold = np.full(20_000, x[-1])
    y_hold = true.free_run(np.concatenate([x, hold]), y_initial=y[:1])[x.size :]
    xs, ys = np.concatenate([x, hold]), np.concatenate([y, y_hold])
    bounded = OnlineNARX(true, forgetting=0.995, p0=1.0).fit(x, y)
    free = OnlineNARX(true, forgetting=0.995, p0=1.0, trace_max=1e300).fit(x, y)
    tr0 = np.trace(bounded.covariance_)
    bounded.fit(xs[x.size :], ys[x.size :])
    free.fit(xs[x.size :], ys[x.size :])
    assert np.trace(bounded.covariance_) <= bounded.trace_max / 0.995 * (1 + 1e-12)
    assert np.trace(free.covariance_) > 1e3 * max(tr0, bounded.trace_max)
    assert np.all(np.isfinite(bounded.covariance_))
    assert np.max(np.abs(bounded.coefficients_ - true.coefficients)) < 1e-9


def test_dead_zone_skips_small_errors():
    true = hx.paper_model()
    x, y = _eq13_data(0.5)
    rls = OnlineNARX(true, forgetting=0.99, dead_zone=1e-3).fit(x, y + 1e-4)
    assert rls.n_updates_ == 0
    assert np.array_equal(rls.coefficients_, true.coefficients)


def test_partial_adaptation_holds_the_other_coefficients():
    true = hx.paper_model()
    theta = true.coefficients.copy()
    theta[1] *= 0.7  # the x1 gain drifts
    theta[2] *= 1.3  # and the sign(dx1) weight
    drifted = hx.PolynomialNARX(true.terms, theta)
    x, y = _eq13_data(3.0, model=drifted)
    rls = OnlineNARX(true, forgetting=1.0, p0=1e6, adapt="input").fit(x, y)
    assert rls.adapted_ == [1, 2, 5]  # x1, sign(dx1), y*sign(dx1)*sign(dy)
    assert np.array_equal(rls.coefficients_[[0, 3, 4]], true.coefficients[[0, 3, 4]])
    assert np.max(np.abs(rls.coefficients_ - theta)) < 1e-6
    assert rls.covariance_.shape == (3, 3)
    assert adapted_terms(true, ["x1[k-1]", "y[k-1]"]) == [0, 1]


@pytest.mark.parametrize(
    ("kwargs", "arg"),
    [
        ({"forgetting": 1.5}, "forgetting"),
        ({"forgetting": 0.2}, "forgetting"),
        ({"p0": 0.0}, "p0"),
        ({"trace_max": -1.0}, "trace_max"),
        ({"dead_zone": -1.0}, "dead_zone"),
        ({"adapt": "some"}, "adapt"),
        ({"adapt": ["x1[k-3]"]}, "adapt"),
        ({"adapt": []}, "adapt"),
        ({"reset_error": 0.0}, "reset_error"),
        ({"reset_holdoff": -1}, "reset_holdoff"),
    ],
)
def test_bad_options(kwargs, arg):
    with pytest.raises(InputError) as exc:
        OnlineNARX(hx.paper_model(), **kwargs)
    assert exc.value.argument == arg


def test_bad_inputs():
    rls = OnlineNARX(hx.paper_model())
    with pytest.raises(InputError, match="y_k"):
        rls.update(0.0, float("nan"))
    with pytest.raises(InputError, match="u_k"):
        rls.update([1.0, 2.0], 0.0)
    with pytest.raises(InputError, match="y"):
        rls.fit(np.zeros(10), np.zeros(9))
    with pytest.raises(InputError, match="u"):
        rls.fit(np.zeros((10, 2)), np.zeros(10))
    with pytest.raises(InputError, match="coefficients"):
        rls.reset([1.0])
    with pytest.raises(InputError, match="model"):
        OnlineNARX("y[k-1]")
    noisy = hx.PolynomialNARX(["y[k-1]", "x1[k-1]", "e[k-1]"], [0.5, 1.0, 0.1])
    with pytest.raises(InputError, match="noise"):
        OnlineNARX(noisy)


@pytest.mark.parametrize("adapt", ["all", "input"])
def test_no_windup_during_a_long_hold_over_seeds(adapt):
    """Property (seeded cases: forgetting, hold level, noise): through 20 000 samples of
    constant input with 1 mV measurement noise, the covariance bound keeps trace P within
    trace_max/λ (the unbounded P grows by > 10³), and a 50 mV output disturbance right after
    the hold moves θ by < 5e-3 and ≥ 10× less than it moves the unbounded estimator (the
    classical symptom of wind-up: a burst when the hold ends)."""
    true = hx.paper_model()
    for seed in range(8):
        rng = np.random.default_rng(seed)
        lam, level = rng.uniform(0.98, 0.999), rng.uniform(-1.5, 1.5)
        x = filtered_noise(fs=800.0, duration=2.0, rms=1.0, seed=seed + 100)
        xs = np.concatenate([x, np.full(20_001, level)])
        ys = true.free_run(xs) + 1e-3 * rng.standard_normal(xs.size)
        ys[-1] += 0.05
        m = xs.size - 1
        jumps, traces = [], []
        for trace_max in (None, 1e300):
            kw = {} if trace_max is None else {"trace_max": trace_max}
            rls = OnlineNARX(true, forgetting=lam, p0=1.0, adapt=adapt, **kw).fit(xs[:m], ys[:m])
            before = rls.coefficients_.copy()
            traces.append(np.trace(rls.covariance_))
            rls.fit(xs[m:], ys[m:])
            assert np.all(np.isfinite(rls.coefficients_))
            jumps.append(np.max(np.abs(rls.coefficients_ - before)))
            if trace_max is None:
                bound = rls.trace_max
        assert traces[0] <= bound / lam * (1 + 1e-9), (seed, traces)
        assert traces[1] > 1e3 * bound, (seed, traces)
        assert jumps[0] < 5e-3 and jumps[0] * 10 <= jumps[1], (seed, jumps)


def test_prefilter_keeps_an_exact_model_exact():
    """Data filtering: ȳ = ψ̄ᵀθ holds for an exact model, so RLS on filtered data still
    recovers eq. 13 within 1e-6 (noise free, λ = 1), and the returned errors are the
    unfiltered ones (update equals fit)."""
    true = hx.paper_model()
    x, y = _eq13_data(5.0)
    rls = OnlineNARX(_zeros_like(true), forgetting=1.0, p0=1e8, prefilter=0.05).fit(x, y)
    assert np.max(np.abs(rls.coefficients_ - true.coefficients)) < 1e-6
    b = OnlineNARX(true, forgetting=0.99, prefilter=0.05)
    errs = np.array([b.update(x[k], y[k]) for k in range(x.size)])
    assert np.max(np.abs(errs)) < 1e-9  # started at the truth: nothing to learn
    assert np.max(np.abs(b.coefficients_ - true.coefficients)) < 1e-9
    for bad in (0.5, -0.1):
        with pytest.raises(InputError, match="prefilter"):
            OnlineNARX(true, prefilter=bad)
