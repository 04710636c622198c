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


def _loop(reference, y, fs):
    from hystnarx.closedloop import LoopResult

    n = len(y)
    return LoopResult(np.arange(n) / fs, np.asarray(reference, float), np.asarray(y, float),
                      np.asarray(y, float), np.asarray(y, float) * 0.5, np.zeros(n), True)


def test_table2_metrics_of_known_steps():
    """Two steps of a first-order response (not the circuit) with known rise and SSE; a
    level the output never reaches counts as the whole hold."""
    from hystnarx.experiments.table2 import step_metrics

    fs, hold = 100.0, 200
    k = np.arange(hold)
    first = 2.0 * (1 - 0.9 ** (k + 1))                 # 0 → 2 V, 10–90 % in ln(9)/ln(1/0.9)
    second = first[-1] + (1.0 - first[-1]) * (1 - 0.8 ** (k + 1))
    y = np.concatenate([first, second])
    r = np.concatenate([np.full(hold, 2.0), np.full(hold, 1.0)])
    m = step_metrics(_loop(r, y, fs), [0, hold], hold, fs)
    assert m.rise_2v == pytest.approx(np.log(9) / np.log(1 / 0.9) / fs, abs=1.5 / fs)
    assert m.sse_2v == pytest.approx(100 * abs(2.0 - first[-1]) / 2.0, rel=1e-9)
    assert m.overshoot_max == 0.0 and m.effort_mean > 0.0
    # the output stays where it is: no rise, the hold's length in s
    flat = step_metrics(_loop(r, np.concatenate([first, np.full(hold, first[-1])]), fs),
                        [0, hold], hold, fs)
    assert flat.rise_mean == pytest.approx((m.rise_2v + hold / fs) / 2)
    assert flat.settling_mean == pytest.approx((m.settling_2v + hold / fs) / 2)


def test_design_stage_records_a_failed_design_loop(monkeypatch, tmp_path):
    """Regression (`reproduce --preset diode-backlash`, seed 0): when design_loop raises, the
    stage records the error and states that nothing was met; the report is still written."""
    import json
    from types import SimpleNamespace

    from hystnarx.design import stage
    from hystnarx.errors import HystnarxError
    from hystnarx.experiments.reporting import _design
    from hystnarx.report import Report

    def failing(*args, **kwargs):
        raise HystnarxError("no stable transfer function with a positive gain fits the data")

    monkeypatch.setattr(stage, "design_loop", failing)
    st = stage.design_stage(None, u_min=-1.0, u_max=1.0, fs=100.0, seed=0,
                            output_gap=(-0.5, 0.5))
    assert st.design is None and "positive gain" in st.error
    assert not st.overshoot_met and not st.limit_cycle_free_outside_gap
    m = json.loads(json.dumps(st.metrics()))
    assert m["overshoot_met"] is False and m["steps"] == [] and "failed" in m["statement"]
    rep = Report("t")
    _design(rep, SimpleNamespace(design=st, config=ReproduceConfig(seed=0)), {})
    rep.write(tmp_path / "report.html")
    html = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert "Seed 0: design_loop failed (no stable transfer function" in html
