"""The typed stages of ``hystnarx reproduce`` (hystnarx.experiments), one by one."""

import dataclasses

import numpy as np
import pytest

from hystnarx.experiments import (
    Acquisition,
    ReproduceConfig,
    acquire,
    identify_candidates,
    identify_compensated_tf,
)


@pytest.fixture(scope="module")
def short_identification():
    cfg = ReproduceConfig.quick(identification_s=4.0, validation_s=2.0, seed=2)
    data = acquire(cfg)
    return data, identify_candidates(data)


def test_acquisition_is_frozen_and_keeps_the_record_keys(short_identification):
    data, _ = short_identification
    assert isinstance(data, Acquisition)
    assert data["u_id"] is data.u_id and data["y_val"] is data.y_val
    with pytest.raises(KeyError):
        data["u"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        data.u_id = np.zeros(3)


def test_candidates_are_found_by_kind_not_by_name(short_identification):
    _, ident = short_identification
    kinds = [c.kind for c in ident.candidates]
    assert kinds.count("paper-structure") == 2 and kinds.count("frols") == 2
    finite = [c for c in ident.candidates if np.isfinite(c.nrmse)]
    assert ident.selected is min(finite, key=lambda c: c.nrmse)
    assert ident.paper_least_squares.fit == "least squares"
    assert ident.paper_least_squares.model is ident.paper_fit.least_squares
    # renaming every candidate changes nothing about which one is the paper's structure
    renamed = dataclasses.replace(ident, candidates=tuple(
        dataclasses.replace(c, name=f"model {i}") for i, c in enumerate(ident.candidates)))
    assert renamed.best_paper_structure.model is ident.best_paper_structure.model
    assert ident.best_paper_structure.nrmse == min(c.nrmse for c in
                                                   ident.of_kind("paper-structure"))


def test_compensated_tf_carries_the_loop_delay():
    """A first-order lag behind a delay of `lead` samples (not the circuit): the TF is
    identified with that delay and tuned."""
    rng = np.random.default_rng(0)
    lead, n = 2, 4000
    v = np.repeat(rng.standard_normal(n // 20), 20)
    y = np.zeros(n)
    for k in range(1 + lead, n):
        y[k] = 0.9 * y[k - 1] + 0.1 * v[k - 1 - lead]
    fit = identify_compensated_tf(v, y + 1e-4 * rng.standard_normal(n), fs=100.0, lead=lead)
    assert fit.tf.delay == pytest.approx(lead, abs=1e-9)
    assert fit.tf.dc_gain == pytest.approx(1.0, rel=0.05)
    assert fit.gains.kp > 0 and fit.tuning.closed_loop_stable
