"""prepare_design + design_variant (one identification, many loops), LoopDesign.track, the
PI-inverse baseline in the loops, and the feed-forward structure's PID limits."""

from __future__ import annotations

import numpy as np
import pytest

from hystnarx.baselines import (
    PIInverseCompensator,
    PILoopCompensator,
    PrandtlIshlinskiiModel,
    identify_pi_baseline,
    pi_operator,
)
from hystnarx.control.pid import PID
from hystnarx.design import design_loop, design_variant, prepare_design, run_loop
from hystnarx.design.procedure import _ranked_models
from hystnarx.errors import InputError
from hystnarx.inverse import InverseCompensator
from hystnarx.plants import Backlash, PrandtlIshlinskii
from hystnarx.plants.callable import CallablePlant


def _dev_plant():
    # written for these tests (not a zoo default): fewer, wider plays, faster lag
    return PrandtlIshlinskii(n_operators=6, omega_n=2 * np.pi * 12, zeta=0.5, u_min=0.0,
                             u_max=10.0, fs=1000.0, gain=2.0)


@pytest.fixture(scope="module")
def inputs():
    return prepare_design(_dev_plant(), seed=0, identification_s=6.0)


@pytest.mark.slow
def test_variants_share_one_identification(inputs):
    series = design_variant(inputs)
    prev = design_variant(inputs, structure="feedforward", sign_mode="previous")
    alone = design_variant(inputs, compensator=None)
    # the design keeps the best of the rankings' first models (design.procedure
    # MODEL_FALLBACKS, both records): each variant's model is one of the same two
    # identifications'
    ranked = [ident.model for ident in (inputs.ident, inputs.wide_ident) if ident] + [
        m for ident in (inputs.ident, inputs.wide_ident) if ident
        for _, m in _ranked_models(ident)]
    for d in (series, prev):
        assert any(d.model.terms == m.terms and np.array_equal(d.model.coefficients,
                                                                m.coefficients)
                   for m in ranked)
    assert series.sign_mode == "consistent" and prev.sign_mode == "previous"
    assert alone.model is None and not alone.compensated and alone.lead == 0
    assert alone.tf == inputs.plant_tf.tf == prev.tf  # tuned on the plant's TF
    for d in (series, prev, alone):
        assert {"identification_s", "plant_tf_s", "design_s"} <= set(d.timings)
        assert d.to_dict()["timings"]["design_s"] > 0
    # design_loop is prepare_design + design_variant
    again = design_loop(_dev_plant(), seed=0, identification_s=6.0,
                        compare_uncompensated=False)
    assert again.gains == series.gains
    assert again.verification.sine_rmse == series.verification.sine_rmse


def test_track_reruns_the_designed_loop(inputs):
    d = design_variant(inputs)
    run = d.verification.sine_run
    again = d.track(run.reference)
    np.testing.assert_array_equal(again.y, run.y)
    np.testing.assert_array_equal(again.u, run.u)


def test_pi_baseline_in_both_structures(inputs):
    model, _ = identify_pi_baseline(inputs.u_id, inputs.y_id)
    for structure in ("feedforward", "series"):
        d = design_variant(inputs, compensator=model.loop_compensator, structure=structure,
                           compensator_source="PI + Kuhnen")
        assert d.compensated and d.model is None and d.model_source == "PI + Kuhnen"
        assert d.lead == 0
        assert np.isfinite(d.verification.sine_rmse)
        lo, hi = d.input_range
        assert np.all((d.verification.step_run.u >= lo) & (d.verification.step_run.u <= hi))


def test_design_variant_bad_arguments(inputs):
    with pytest.raises(InputError, match="compensator"):
        design_variant(inputs, compensator="kuhnen")
    with pytest.raises(InputError, match="sign_mode"):
        design_variant(inputs, sign_mode="next")
    with pytest.raises(InputError, match="inputs"):
        design_variant({"plant": None})
    with pytest.raises(InputError, match="sign_mode"):
        design_loop("backlash", sign_mode="next")
    bare = prepare_design(Backlash(), identify=False, identification_s=2.0)
    assert bare.ident is None
    with pytest.raises(InputError, match="compensator"):
        design_variant(bare)


@pytest.mark.parametrize("seed", range(8))
def test_pi_loop_compensator_matches_the_batch_inverse(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 8))
    thr = np.r_[0.0, np.sort(rng.uniform(0.05, 2.0, n - 1))]
    w = np.r_[rng.uniform(0.2, 1.0), rng.uniform(0.0, 1.0, n - 1)]
    inv = PIInverseCompensator(thr, w, offset=float(rng.normal()), u_min=-4.0, u_max=4.0)
    loop = PILoopCompensator(inv)
    r = np.cumsum(rng.normal(0, 0.3, 300))
    batch = inv.compensate(r)
    loop.reset()
    np.testing.assert_array_equal(loop.compensate(r), batch)
    np.testing.assert_array_equal([loop.step(v) for v in r], batch)
    loop.reset()
    c = loop.compiled()
    np.testing.assert_array_equal([c.step(c.params, c.state, v, 0.0) for v in r], batch)
    # reset(u0): the plays at rest after the input u0, as the forward operator
    u0 = float(rng.uniform(-3, 3))
    loop.reset(u0=u0)
    target = pi_operator([u0], thr, w)[0] + inv.offset
    assert loop.step(target) == pytest.approx(u0, abs=1e-9)


def test_pi_loop_compensator_bad_input():
    with pytest.raises(InputError, match="compensator"):
        PILoopCompensator(PrandtlIshlinskiiModel())
    loop = PILoopCompensator(PIInverseCompensator([0.0, 0.5], [1.0, 0.5], u_min=-1, u_max=1))
    with pytest.raises(InputError, match="u0"):
        loop.reset(u0=5.0)


def _ff_run(model, plant, r, lo, hi):
    comp = InverseCompensator(model, u_min=lo, u_max=hi, on_not_invertible="ignore")
    pid = PID(0.5, 0.2, dt=1.0, u_min=-(hi - lo), u_max=hi - lo)
    res = run_loop(plant, r, pid=pid, compensator=comp, structure="feedforward", u_min=lo,
                   u_max=hi)
    return res, comp


def test_feedforward_pid_gets_only_the_room_the_feedforward_leaves(inputs):
    """The sum never needs clipping: v_k ∈ [u_min − u_ff,k, u_max − u_ff,k] (anti-windup on
    the actuator's real saturation), compiled and Python loops alike."""
    lo, hi = 0.0, 10.0
    model = inputs.ident.model
    # a reference beyond the reachable range for a while saturates the feed-forward
    r = np.concatenate([np.full(500, 8.0), np.full(1500, 30.0), np.full(1500, 10.0)])
    res, comp = _ff_run(model, _dev_plant(), r, lo, hi)
    comp.reset(float(res.y[0]), u0=0.0)
    lead = comp.lead
    r_ahead = np.concatenate([r[lead:], np.full(lead, r[-1])])
    uff = np.array([comp.step(r_ahead[k], y=res.y[k]) for k in range(r.size)])
    np.testing.assert_allclose(res.u, uff + res.v, atol=1e-12)
    assert np.all(res.v <= hi - uff + 1e-12) and np.all(res.v >= lo - uff - 1e-12)
    py = CallablePlant(_dev_plant(), u_min=lo, u_max=hi)
    res_py, _ = _ff_run(model, py, r, lo, hi)
    np.testing.assert_allclose(res_py.u, res.u, atol=1e-9)


def test_fopdt_of_a_degenerate_identified_tf_does_not_overflow():
    """Regression: the compensated TF identified on a recorded backlash (design_loop on
    data) has a pole at 9e9 rad/sample; its FOPDT fit overflowed in exp (RuntimeWarning)."""
    from hystnarx.control.tf import TransferFunction
    from hystnarx.control.tuning import fopdt_approximation, simc

    tf = TransferFunction([906628430014.6412, 40911182421.96092],
                          [1.0, 8951930251.731056, 40962935592.61486], delay=1.0,
                          time_unit="samples")
    f = fopdt_approximation(tf)
    assert f.gain == pytest.approx(tf.dc_gain) and f.time_constant > 0
    assert np.isfinite(simc(tf, controller="PI", tau_c=2.0).kp)
