"""The paper's pipeline on a short configuration (``hystnarx reproduce``)."""

import json
import math

import pytest

from hystnarx.experiments import METRIC_KEYS, PAPER, ReproduceConfig, reproduce, summary_table


def _numbers(obj, path=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _numbers(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _numbers(v, f"{path}[{i}]")
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield path, obj


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    metrics = reproduce(out, config=ReproduceConfig.quick(seed=3), progress=False)
    return out, metrics


def test_every_file_is_written(quick_run):
    out, _ = quick_run
    assert (out / "report.html").stat().st_size > 10_000
    assert (out / "metrics.json").is_file()
    for fig in (
        "fig6a_validation",
        "fig6b_loops",
        "bounding_structure",
        "fig7a_hysteresis",
        "fig7b_compensated",
        "fig8a_heuristic_compensated",
        "fig8b_heuristic_uncompensated",
        "fig9_software_compensated",
        "fig10a_tracking_sine",
        "fig10c_tracking_multi",
    ):
        assert (out / f"{fig}.png").stat().st_size > 1000, fig
        assert (out / f"{fig}.svg").stat().st_size > 1000, fig
    models = sorted(out.glob("model_*.json"))
    assert len(models) == 4
    from hystnarx.narx.model import PolynomialNARX

    for p in models:
        PolynomialNARX.load(p)
    assert not list(out.glob(".*.tmp"))


def test_metrics_are_finite_and_documented(quick_run):
    out, metrics = quick_run
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk == json.loads(json.dumps(metrics))
    for key in ("narx_validation_nrmse", "tf_validation_nrmse", "table2", "tracking_rmse"):
        assert key in on_disk
    assert set(on_disk) <= set(METRIC_KEYS)
    numbers = list(_numbers(on_disk))
    assert len(numbers) > 50
    for path, v in numbers:
        assert math.isfinite(v), path
    assert set(on_disk["table2"]) == set(PAPER["table2"])
    for row in on_disk["table2"].values():
        assert set(row) == {
            "rise_2v",
            "rise_mean",
            "settling_2v",
            "settling_mean",
            "sse_2v",
            "sse_mean",
            "overshoot_max",
            "overshoot_mean",
            "ripple_max",
            "effort_mean",
        }
        assert row["overshoot_max"] >= row["overshoot_mean"] >= 0.0
        assert row["effort_mean"] > 0.0
    assert set(on_disk["tracking_rmse"]) == {"sine", "multi"}


def test_compensation_beats_no_compensation(quick_run):
    _, m = quick_run
    comp = m["table2"]["heuristic, compensated"]
    raw = m["table2"]["heuristic, no compensation"]
    assert comp["sse_mean"] < 0.5 * raw["sse_mean"]
    assert comp["settling_mean"] < raw["settling_mean"]
    # the selected model is the one with the best validation nRMSE and fits the circuit well
    best = m["narx_validation_nrmse"][m["selected_model"]]
    assert best == min(v for v in m["narx_validation_nrmse"].values() if v is not None)
    assert best < 0.3


@pytest.mark.slow  # reproduce twice; design determinism stays in the default run
def test_same_seed_same_metrics(quick_run, tmp_path):
    """`run` gives the typed ReproduceResult; metrics.json written from it on the same seed
    is byte-identical to the file `reproduce` wrote."""
    from hystnarx.experiments import ReproduceResult, metrics_of, run
    from hystnarx.report import write_metrics_json

    out, _ = quick_run
    res = run(ReproduceConfig.quick(seed=3))
    assert isinstance(res, ReproduceResult)
    assert [r.label for r in res.table2.rows] == list(PAPER["table2"])
    write_metrics_json(tmp_path / "metrics.json", metrics_of(res))
    assert (tmp_path / "metrics.json").read_bytes() == (out / "metrics.json").read_bytes()


def test_summary_table_mentions_paper_values(quick_run):
    _, m = quick_run
    text = summary_table(m)
    assert "0.1263" in text and "software, compensated" in text


def test_bad_configuration():
    from hystnarx.errors import InputError

    with pytest.raises(InputError, match="preset"):
        reproduce("unused", config=ReproduceConfig(preset="nope"), progress=False)
    with pytest.raises(InputError, match="out_dir"):
        reproduce("/nonexistent-folder/x", config=ReproduceConfig.quick(), progress=False)


def test_reproduce_states_what_design_loop_met(quick_run):
    out, m = quick_run
    d = m["design"]
    assert len(d["steps"]) == 7
    for s in d["steps"]:
        assert s["overshoot_met"] == (s["overshoot_pct"] <= 5.0)
        assert isinstance(s["in_gap"], bool) and isinstance(s["limit_cycle_free"], bool)
    assert d["overshoot_met"] == all(s["overshoot_met"] for s in d["steps"])
    assert d["limit_cycle_free_outside_gap"] == all(
        s["limit_cycle_free"] for s in d["steps"] if not s["in_gap"])
    assert "Seed 3: overshoot" in (out / "report.html").read_text(encoding="utf-8")
    assert d["tuning_trials"] and all(len(t) == 4 for t in d["tuning_trials"])
    # which model the loop compensates with, and why when the design set the best aside
    from html import escape

    html = (out / "report.html").read_text(encoding="utf-8")
    assert d["model_source"] and "Model for compensation: " in html
    assert d["warnings"]  # this run's design notes the circuit's band, for one
    assert all(escape(w, quote=False) in html for w in d["warnings"])
    # the band the design finds by slow sweeps agrees with the DC curve's folds
    (a, b), (g0, g1) = d["no_hold_band"], m["output_gap"]
    assert a < 0.0 < b and g0 - 0.5 <= a and b <= g1 + 0.5


def test_paper_structure_coefficients_beside_eq13(quick_run):
    """metrics.json, the report and the console summary show eq. 13's coefficients beside
    the paper structure's fitted to the preset."""
    from hystnarx.narx.model import paper_model

    out, m = quick_run
    ps = m["paper_structure"]
    eq13 = paper_model()
    assert [r["term"] for r in ps["coefficients"]] == [str(t) for t in eq13.terms]
    assert [r["paper"] for r in ps["coefficients"]] == [float(c) for c in eq13.coefficients]
    ls = m["narx_models"]["paper clusters (eq. 13 structure), LS"]
    assert [r["least_squares"] for r in ps["coefficients"]] == [ls[str(t)] for t in eq13.terms]
    assert ps["validation_nrmse"]["least_squares"] == m["narx_validation_nrmse"][
        "paper clusters (eq. 13 structure), LS"]
    text = summary_table(m)
    assert "eq. 13" in text and all(str(t) in text for t in eq13.terms)
    assert "design_loop, seed 3:" in text
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "fitted to preset paper-dynamics" in html


@pytest.mark.slow
def test_diode_backlash_preset_fits_the_paper_structure(tmp_path):
    """On the preset built for eq. 13's structure, reproduce shows it fitting (issue: free-run
    nRMSE ≤ 0.15) with its coefficients beside eq. 13's."""
    m = reproduce(tmp_path, config=ReproduceConfig.quick(preset="diode-backlash", seed=0),
                  progress=False)
    nr = m["paper_structure"]["validation_nrmse"]
    assert min(nr["least_squares"], nr["refined"]) <= 0.15
    assert "The paper's structure on preset diode-backlash" in summary_table(m)
