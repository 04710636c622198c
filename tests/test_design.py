"""design_loop, the loop-quality figures, Python plants (slow path) and `hystnarx design`."""

import json
import math

import numpy as np
import pytest

import hystnarx as hx
from hystnarx.control.loopquality import step_quality, total_variation_rate
from hystnarx.design import design_loop, loop_input
from hystnarx.errors import InputError, NotInvertibleError
from hystnarx.plants import Backlash, PrandtlIshlinskii, make_plant
from hystnarx.plants.base import Plant
from hystnarx.plants.callable import CallablePlant


class FirstOrderPython:
    """A user's plant in plain Python: y+ = a y + (1 − a) tanh(u) (timing of plants/base)."""

    fs = 500.0

    def __init__(self):
        self.a = float(np.exp(-1.0 / (0.02 * self.fs)))
        self.y = 0.0

    def reset(self):
        self.y = 0.0
        return self.y

    def step(self, u):
        self.y = self.a * self.y + (1.0 - self.a) * np.tanh(u)
        return self.y


# ----------------------------------------------------------------------- loop quality

def test_step_quality_figures_of_a_known_response():
    fs = 100.0
    t = np.arange(200) / fs
    y = 1.0 - np.exp(-t / 0.1) * np.cos(20 * t) * 1.0  # overshooting second-order-like step
    u = np.zeros(200)
    u[50:] = 1.0
    q = step_quality(y, u, level=1.0, fs=fs, y_initial=0.0)
    assert q.overshoot_pct == pytest.approx(100 * np.max(y - 1.0), rel=1e-12)
    assert q.sse_pct == pytest.approx(100 * abs(1 - np.mean(y[160:])), rel=1e-12)
    assert q.ripple == pytest.approx(np.ptp(y[160:]))
    assert q.effort == pytest.approx(1.0 * fs / 199)
    assert q.rise_time > 0 and np.isfinite(q.settling_time)


def test_step_quality_never_reached_and_bad_input():
    q = step_quality(np.zeros(50), np.zeros(50), level=2.0, fs=10.0, y_initial=0.0)
    assert np.isnan(q.rise_time) and q.sse_pct == pytest.approx(100.0)
    assert q.to_dict()["rise_time"] is None
    with pytest.raises(InputError, match="level"):
        step_quality(np.ones(50), np.zeros(50), level=1.0, fs=10.0)
    with pytest.raises(InputError, match="u"):
        step_quality(np.ones(50), np.zeros(40), level=2.0, fs=10.0)


def test_total_variation_rate_over_random_signals():
    rng = np.random.default_rng(0)
    for _ in range(100):
        u = rng.standard_normal(rng.integers(2, 300))
        fs = float(rng.uniform(1, 1000))
        tv = total_variation_rate(u, fs=fs)
        assert tv == pytest.approx(np.abs(np.diff(u)).sum() / ((u.size - 1) / fs))
        assert total_variation_rate(u + 3.0, fs=fs) == pytest.approx(tv)


# ----------------------------------------------------------------------- python plants

def test_callable_plant_matches_the_python_object():
    obj = FirstOrderPython()
    p = Plant.from_callable(obj)
    assert isinstance(p, CallablePlant) and p.fs == 500.0
    u = np.sin(np.arange(300) / 20.0)
    y = p.simulate(u)
    ref = FirstOrderPython()
    expect = [ref.reset()] + [ref.step(v) for v in u[:-1]]
    np.testing.assert_array_equal(y, expect)
    with pytest.raises(InputError, match="compiled"):
        p.compiled()


def test_callable_plant_rejects_objects_without_step_or_fs():
    with pytest.raises(InputError, match="reset"):
        CallablePlant(object(), fs=1.0)

    class NoFs:
        def reset(self):
            return 0.0

        def step(self, u):
            return u

    with pytest.raises(InputError, match="fs"):
        CallablePlant(NoFs())


def test_loop_input_is_the_reference_lead_samples_ahead():
    r = np.arange(10.0)
    np.testing.assert_array_equal(loop_input(r, 3), [3, 4, 5, 6, 7, 8, 9, 9, 9, 9])
    np.testing.assert_array_equal(loop_input(r, 0), r)


# ----------------------------------------------------------------------- design_loop

@pytest.fixture(scope="module")
def dev_design():
    # a plant written for development (not a zoo default): fewer, wider plays, faster lag
    plant = PrandtlIshlinskii(n_operators=6, omega_n=2 * np.pi * 12, zeta=0.5, u_min=0.0,
                              u_max=10.0, fs=1000.0, gain=2.0)
    return design_loop(plant, seed=0, identification_s=10.0)


def test_design_loop_records_every_stage(dev_design, tmp_path):
    d = dev_design
    assert d.lead >= 1 and d.tf.delay == pytest.approx(d.lead)
    assert d.tf.time_unit == "samples" and d.tf.is_stable
    assert d.model is not None and d.baseline is not None and d.baseline.model is None
    assert len(d.verification.steps) == 7
    # the tuning trials ran the verification's steps: the kept trial is the verification
    assert any(t[2] == pytest.approx(d.verification.overshoot_pct) for t in d.tuning.trials)
    assert d.verification.no_hold_band is None  # a Prandtl–Ishlinskii holds every output
    s = d.summary()
    for key in ("overshoot_pct", "sse_pct", "tracking_rmse_compensated",
                "tracking_rmse_uncompensated", "stable"):
        assert key in s
    path = tmp_path / "design.json"
    d.save(path)
    data = json.loads(path.read_text())
    assert data["format"] == "hystnarx-loop-design" and data["schema_version"] == 1
    assert data["design"]["summary"] == json.loads(json.dumps(s))
    assert data["design"]["correction"] == d.correction == "input"  # series loop


def test_report_section_renders_every_stage(dev_design, tmp_path):
    from hystnarx.design import report_section

    sec = report_section(dev_design, tmp_path)
    assert "| level |" in sec.markdown and str(dev_design.lead) in sec.markdown
    assert sec.markdown.count("\n| ") >= 1 + len(dev_design.verification.steps)
    assert set(sec.figures) == {"design_steps", "design_sine"}
    assert all(p.is_file() for p in sec.figures.values())


@pytest.mark.slow  # a whole design again (12 s); test_design_variants compares two paths too
def test_design_loop_is_deterministic(dev_design):
    plant = PrandtlIshlinskii(n_operators=6, omega_n=2 * np.pi * 12, zeta=0.5, u_min=0.0,
                              u_max=10.0, fs=1000.0, gain=2.0)
    again = design_loop(plant, seed=0, identification_s=10.0, compare_uncompensated=False)
    assert again.gains == dev_design.gains
    assert again.verification.sine_rmse == dev_design.verification.sine_rmse


def test_selection_steps_overshoot_is_what_the_model_choice_scores(dev_design):
    from hystnarx.design import procedure

    d = dev_design
    loop = d.runner
    hold = d.verification.step_run.y.shape[0] // (len(procedure.VERIFY_LEVELS) + 1)
    got = procedure.selection_steps_overshoot(loop, d.gains, hold)
    assert math.isfinite(got) and got >= 0.0
    assert procedure._selection_score(d, 0.0)[0] == got
    # the steps start from the plant at rest, after the pre-roll, and last `hold` each
    pre = round(procedure.PREROLL_S * d.fs)
    y0 = float(loop.plant.reset())
    span = loop.y_hi - loop.y_lo
    levels = [loop.y_lo + f * span for f in procedure.SELECTION_LEVELS]
    r = np.concatenate([np.full(pre, y0)] + [np.full(hold, v) for v in levels])
    res = loop.run(r, d.gains)
    each = [step_quality(res.y[pre + i * hold:pre + (i + 1) * hold],
                         res.u[pre + i * hold:pre + (i + 1) * hold], level=v, fs=d.fs,
                         y_initial=p).overshoot_pct
            for i, (v, p) in enumerate(zip(levels, [y0, *levels[:-1]], strict=True))]
    assert got == max(each)


@pytest.fixture(scope="module")
def dev_backlash_feedforward():
    # the second plant the defaults were set on (not a zoo default): half-width 1 V, 20 ms lag
    plant = Backlash(half_width=1.0, tau=0.02, u_min=-3.0, u_max=7.0, fs=1000.0, gain=1.5)
    return design_loop(plant, structure="feedforward", identification_s=10.0)


def test_feedforward_structure_on_the_development_backlash(dev_backlash_feedforward):
    d = dev_backlash_feedforward
    assert d.structure == "feedforward" and d.lead >= 1
    assert d.tf == d.baseline.tf  # the PID corrects the plant input: tuned on the plant's TF
    v = d.verification
    assert v.stable and v.overshoot_pct <= 5.0


def test_feedforward_on_the_development_backlash_tracks_better_than_without_inverse(
        dev_backlash_feedforward):
    # regression: with the reference rate as the tuner's only lever the goal was met at trial
    # 11 with the rate halved to 0.0026 per sample, and the sine's RMSE was 2.87 against 1.54
    # without the inverse; the prefilter's acceleration limit meets it at full rate
    d = dev_backlash_feedforward
    print("sine RMSE with / without inverse:", d.verification.sine_rmse,
          d.baseline.verification.sine_rmse, d.tuning.rule)
    assert d.verification.sine_rmse < d.baseline.verification.sine_rmse


@pytest.mark.slow
def test_design_loop_on_a_python_plant_without_inverse():
    d = design_loop(FirstOrderPython(), u_min=-2.0, u_max=2.0, compensate=False,
                    identification_s=6.0)
    assert d.verification.stable
    assert d.tuning.target_met  # ≤ 4 % overshoot on the tuning steps
    assert d.verification.sse_pct <= 0.5


def test_design_loop_bad_arguments():
    with pytest.raises(InputError, match="structure"):
        design_loop("backlash", structure="parallel")
    with pytest.raises(InputError, match="goal"):
        design_loop("backlash", goal="fast")
    with pytest.raises(InputError, match="u_min"):
        design_loop(FirstOrderPython())
    with pytest.raises(InputError, match="fs"):
        design_loop(Backlash(), fs=1000.0)


# ----------------------------------------------------------------------- the zoo

ZOO = ("prandtl-ishlinskii", "bouc-wen-actuator", "backlash")


def _missed(reason):
    return pytest.mark.xfail(strict=True, reason="not met yet: " + reason)


ZOO_CASES = [
    pytest.param("prandtl-ishlinskii", "series"),
    pytest.param("backlash", "series"),
    # met since identify_for_compensation fits rate-independent structures: sine RMSE
    # 0.204 µm against 0.432 without the inverse, 2.1 % overshoot
    # was "stable: false" (SSE 0.88 %, stick-slip of the inverse's held input): direction
    # memory (dead_band="auto") in the design's inverse
    pytest.param("bouc-wen-actuator", "series"),
    # met since the design moves the feed-forward correction into the inverse's reference
    # when on the plant input it misses the goal on the tuning steps (closed_loop
    # correction="reference"): was 9.7 % overshoot in verification; then 1.6 %, sine RMSE
    # 1.458 against 1.502 without the inverse (the rate-halved prefilter slowed the sine);
    # with the prefilter's acceleration limit 1.6 %, 0.035 against 1.502
    pytest.param("prandtl-ishlinskii", "feedforward"),
    # was 13.8 %: neither correction met the goal within the tuner's 8 trials (the rate,
    # halved once per trial from 7.3 per sample, had reached 0.23); 12 trials: 1.9 %
    pytest.param("bouc-wen-actuator", "feedforward"),
    # was 7.7 % overshoot and the prefilter slowed the sine to the RMSE without the
    # inverse; now 1.3 %, sine RMSE 0.005 against 1.815 (correction="reference", where the
    # rate limit alone meets the goal)
    pytest.param("backlash", "feedforward"),
]


@pytest.mark.slow
@pytest.mark.parametrize(("name", "structure"), ZOO_CASES)
def test_design_loop_on_the_zoo(name, structure):
    """No plant-specific setting: stable, SSE ≤ 0.5 %, overshoot ≤ 5 %, inverse helps."""
    d = design_loop(make_plant(name), structure=structure, seed=0)
    v = d.verification
    assert v.stable
    assert v.sse_pct <= 0.5
    assert v.overshoot_pct <= 5.0
    assert v.sine_rmse < d.baseline.verification.sine_rmse


def test_top_level_names():
    assert hx.design_loop is design_loop
    assert hx.CallablePlant is CallablePlant


# ------------------------------------------------ plants the design was not developed on

HELD_OUT = ("duhem-lag", "preisach-lag")


def _held_out_plant(name):
    from duhem_plant import DuhemLag
    from preisach_plant import PreisachLag

    return {"duhem-lag": DuhemLag, "preisach-lag": PreisachLag}[name]()


def _print_design(name, d):
    v = d.verification
    print(f"{name} {d.structure} ({d.correction}): overshoot {v.overshoot_pct:.2f} %, SSE "
          f"{v.sse_pct:.3f} %, sine RMSE {v.sine_rmse:.3g} against "
          f"{d.baseline.verification.sine_rmse:.3g} without the inverse, "
          f"{len(d.tuning.trials)} tuning trials")


@pytest.mark.slow
@pytest.mark.parametrize("name", HELD_OUT)
def test_feedforward_design_on_plants_it_was_not_developed_on(name):
    d = design_loop(_held_out_plant(name), structure="feedforward", seed=0)
    v = d.verification
    _print_design(name, d)
    assert v.stable and v.sse_pct <= 0.5 and v.overshoot_pct <= 5.0
    assert v.sine_rmse < d.baseline.verification.sine_rmse


@pytest.mark.slow
def test_series_design_on_duhem_plant():
    d = design_loop(_held_out_plant("duhem-lag"), structure="series", seed=0)
    v = d.verification
    _print_design("duhem-lag", d)
    assert v.stable and v.sse_pct <= 0.5 and v.overshoot_pct <= 5.0
    assert v.sine_rmse < d.baseline.verification.sine_rmse


@pytest.mark.slow
def test_series_design_says_why_when_the_inverse_does_not_make_the_plant_follow():
    # regression: on the Preisach plant the chosen model's inverse leaves the output
    # uncorrelated with the reference (0.06), and design_loop raised "no stable transfer
    # function with a positive gain fits the data", with no hint of what to do
    with pytest.raises(NotInvertibleError, match="structure='feedforward'"):
        design_loop(_held_out_plant("preisach-lag"), structure="series", seed=0,
                    wide_band=False)


@pytest.mark.slow
def test_series_design_on_the_preisach_plant_takes_a_wide_band_model():
    # on both records the first record's models cannot be tuned in series (above); the
    # wide-band record's best model can, and the design says why it set the first aside
    d = design_loop(_held_out_plant("preisach-lag"), structure="series", seed=0)
    _print_design("preisach-lag", d)
    assert d.model_source.endswith("on the wide-band record")
    assert d.tuning.target_met and d.verification.stable
    assert d.verification.overshoot_pct <= 5.0
    assert d.verification.sine_rmse < d.baseline.verification.sine_rmse
    assert any("could not be tuned" in w for w in d.warnings)


def test_feedforward_keeps_the_input_form_when_the_reference_form_cannot_be_tuned(
        monkeypatch):
    # the reference form needs a TF of the compensated system; when the inverse does not make
    # the plant follow (NotInvertibleError), the design must fall back to the input form
    # instead of failing as a whole
    import dataclasses

    from hystnarx.design import procedure

    real = procedure._tuned
    tried = []

    def tuned(**kw):
        tried.append(kw["correction"])
        if kw["correction"] == "reference":
            raise NotInvertibleError("the compensated system does not follow")
        res = real(**kw)
        return res._replace(tuning=dataclasses.replace(res.tuning, target_met=False))

    monkeypatch.setattr(procedure, "_tuned", tuned)
    plant = Backlash(half_width=1.0, tau=0.02, u_min=-3.0, u_max=7.0, fs=1000.0, gain=1.5)
    d = design_loop(plant, structure="feedforward", identification_s=4.0,
                    compare_uncompensated=False)
    # each model the design tries (the best, then the ranking's next ones while the goal is
    # missed, here forced) tunes the input form, then the reference form
    assert tried[:2] == ["input", "reference"] and len(tried) % 2 == 0
    assert tried == ["input", "reference"] * (len(tried) // 2)
    assert d.correction == "input"
    assert any("correction='reference'" in w and "cannot" in w for w in d.warnings)


def _fake_design(met: bool, stable: bool = True, name: str = "", score: float = 1.0):
    from types import SimpleNamespace

    return SimpleNamespace(tuning=SimpleNamespace(target_met=met),
                           verification=SimpleNamespace(stable=stable), name=name,
                           warnings=(), score=score)


INF = float("inf")


@pytest.mark.parametrize("outcomes, expected, noted", [
    # (met, selection score) per model of the ranking, best first; the score is
    # (overshoot on the selection steps, at least the bound 5 %; RMSE on the selection sines)
    (((True, (5.0, 1.0)),), "best", False),
    (((True, (5.0, 1.0)), (True, (5.0, 2.0)), (True, (5.0, 3.0))), "best", False),
    (((True, (5.0, 1.0)), (True, (5.0, 0.5)), (True, (5.0, 0.7))), "rank 2", True),
    (((True, (5.0, 1.0)), (True, (8.0, 0.1))), "best", False),  # tracks better, overshoots
    (((True, (9.0, 0.1)), (True, (6.0, 2.0))), "rank 2", True),  # overshoots least
    (((False, (5.0, 0.1)), (True, (5.0, 1.0))), "rank 2", True),  # the best misses the goal
    (((False, (5.0, 0.1)), (False, (5.0, 0.1)), (True, (5.0, 2.0))), "rank 3", True),
    (((False, (5.0, 0.1)), (False, (5.0, 0.1)), (False, (5.0, 0.1))), "best", False),
    (((True, (INF, INF)), (True, (INF, INF))), "best", False),  # a tie: the better rank
    (("error", (True, (5.0, 1.0))), "rank 2", True),  # its compensated system cannot be tuned
    (((True, (5.0, 1.0)), "error", (True, (5.0, 0.9))), "rank 3", True),
])
def test_design_keeps_the_ranked_model_that_meets_the_goal_and_tracks_best(
        monkeypatch, outcomes, expected, noted):
    import dataclasses
    from types import SimpleNamespace

    from hystnarx.design import procedure

    names = ["best", "rank 2", "rank 3", "rank 4"]
    models = {n: SimpleNamespace(label=n) for n in names}
    calls = []

    def design_on(inputs, make, model, source, kw):
        i = names.index(model.label)
        calls.append(model.label)
        out = outcomes[i] if i < len(outcomes) else (False, (5.0, 0.0))
        if out == "error":
            raise NotInvertibleError("the compensated system does not follow")
        return _fake_design(out[0], name=model.label, score=out[1])

    monkeypatch.setattr(procedure, "_design_on", design_on)
    monkeypatch.setattr(procedure, "_selection_score", lambda d, bound: d.score)
    monkeypatch.setattr(procedure, "_ident_source", lambda ident: "test")
    monkeypatch.setattr(procedure, "_ranked_models",
                        lambda ident: [(r, models[n]) for r, n in ((2, "rank 2"), (3, "rank 3"),
                                                                   (4, "rank 4"))])
    monkeypatch.setattr(dataclasses, "replace",
                        lambda d, **kw: SimpleNamespace(**{**vars(d), **kw}))
    inputs = SimpleNamespace(ident=SimpleNamespace(model=models["best"]), wide_ident=None)
    kw = {"goal": "no-overshoot", "sign_mode": "consistent", "max_overshoot": 5.0}
    d = procedure._narx_design(inputs, kw)
    assert d.name == expected
    assert calls == names[:1 + procedure.MODEL_FALLBACKS]  # every candidate is designed
    assert any("set aside" in w for w in d.warnings) == noted
    # the verification's large steps do not show a small-step overshoot: a warning does
    chosen = outcomes[names.index(expected)]
    small = chosen != "error" and chosen[0] and chosen[1][0] > 5.0
    assert any("on small steps from rest" in w for w in d.warnings) == small
    # other goals never change the model
    calls.clear()
    if outcomes[0] == "error":
        with pytest.raises(NotInvertibleError):
            procedure._narx_design(inputs, {**kw, "goal": "phase-margin"})
    else:
        assert procedure._narx_design(inputs, {**kw, "goal": "phase-margin"}).name == "best"
    assert calls == ["best"]


@pytest.mark.parametrize("wide_score, expected", [((5.0, 0.5), "wide best"),
                                                    ((5.0, 2.0), "best"),
                                                    ((7.0, 0.1), "best")])
def test_the_wide_band_records_models_compete_with_the_firsts(monkeypatch, wide_score,
                                                             expected):
    import dataclasses
    from types import SimpleNamespace

    from hystnarx.design import procedure

    first = {n: SimpleNamespace(label=n) for n in ("best", "rank 2")}
    wide = {n: SimpleNamespace(label=n) for n in ("wide best", "wide rank 2")}
    scores = {"best": (5.0, 1.0), "rank 2": (5.0, 3.0), "wide best": wide_score,
              "wide rank 2": (9.0, 9.0)}
    calls = []

    def design_on(inputs, make, model, source, kw):
        calls.append((model.label, source))
        return _fake_design(True, name=model.label, score=scores[model.label])

    ident = SimpleNamespace(model=first["best"], ranked=[(2, first["rank 2"])])
    wide_ident = SimpleNamespace(model=wide["wide best"], ranked=[(2, wide["wide rank 2"])])
    monkeypatch.setattr(procedure, "_design_on", design_on)
    monkeypatch.setattr(procedure, "_selection_score", lambda d, bound: d.score)
    monkeypatch.setattr(procedure, "_ident_source", lambda ident: "test")
    monkeypatch.setattr(procedure, "_ranked_models", lambda ident: ident.ranked)
    monkeypatch.setattr(dataclasses, "replace",
                        lambda d, **kw: SimpleNamespace(**{**vars(d), **kw}))
    inputs = SimpleNamespace(ident=ident, wide_ident=wide_ident)
    kw = {"goal": "no-overshoot", "sign_mode": "consistent", "max_overshoot": 5.0}
    d = procedure._narx_design(inputs, kw)
    assert d.name == expected
    assert [c[0] for c in calls] == ["best", "rank 2", "wide best", "wide rank 2"]
    assert all("wide-band record" in src for label, src in calls if label.startswith("wide"))
    assert any("wide-band record" in w for w in d.warnings) == (expected == "wide best")
    # without a wide-band record the first record's models alone compete
    calls.clear()
    inputs.wide_ident = None
    assert procedure._narx_design(inputs, kw).name == "best"
    assert [c[0] for c in calls] == ["best", "rank 2"]


def test_the_design_chooses_on_other_references_than_it_reports():
    from hystnarx.design import procedure

    # the design reports its verification sine and steps: it must not choose on them
    assert procedure.SINE_HZ not in procedure.SELECTION_SINES_HZ
    assert min(procedure.SELECTION_SINES_HZ) < procedure.SINE_HZ < max(
        procedure.SELECTION_SINES_HZ)
    assert not set(procedure.SELECTION_LEVELS) & set(procedure.VERIFY_LEVELS)


def test_design_raises_the_best_models_error_when_no_model_can_be_tuned(monkeypatch):
    from types import SimpleNamespace

    from hystnarx.design import procedure

    def design_on(inputs, make, model, source, kw):
        raise NotInvertibleError(f"model {model} does not make the plant follow")

    monkeypatch.setattr(procedure, "_design_on", design_on)
    monkeypatch.setattr(procedure, "_ident_source", lambda ident: "test")
    monkeypatch.setattr(procedure, "_ranked_models", lambda ident: [(2, "second")])
    inputs = SimpleNamespace(ident=SimpleNamespace(model="first"),
                             wide_ident=SimpleNamespace(model="wide"))
    with pytest.raises(NotInvertibleError, match="model first"):
        procedure._narx_design(inputs, {"goal": "no-overshoot", "sign_mode": "consistent"})


@pytest.mark.slow
def test_circuit_seed_2_design_meets_the_goal_with_the_rankings_next_model():
    # regression (issue: the circuit at seeds 0-4): at seed 2 the best-ranked model (eq. 13's
    # structure, large sign terms) gave 22.8 % overshoot in every sign mode and structure;
    # the ranking's second model meets the goal
    from hystnarx.design import procedure
    from hystnarx.experiments.acquisition import make_plant
    from hystnarx.experiments.config import ReproduceConfig

    cfg = ReproduceConfig(seed=2).resolved()
    inputs = procedure.prepare_design(make_plant(cfg, 9), u_min=-cfg.u_limit,
                                      u_max=cfg.u_limit, fs=cfg.fs, seed=2,
                                      identification_s=cfg.identification_s)
    d = procedure.design_variant(inputs, compensator="narx", structure="series")
    print("seed 2: overshoot", d.verification.overshoot_pct, "sine RMSE",
          d.verification.sine_rmse, d.model_source)
    assert d.tuning.target_met and d.verification.overshoot_pct <= 5.0


@pytest.mark.slow
def test_circuit_seed_3_design_tracks_the_sine_better_than_the_pid_alone():
    seed = 3
    # regression: with the prefilter starting at the plant's output, the seed-3 design's
    # best-ranked model met the goal only with a prefilter so slow that its loop tracked the
    # verification sine worse than the PID alone (4.37 against 4.05 V); the ranking's second
    # model meets the goal too and tracks it at 0.07 V. The design now chooses among the
    # models that meet the goal on its selection steps and sines.
    import dataclasses

    from hystnarx.design import procedure
    from hystnarx.experiments.acquisition import make_plant
    from hystnarx.experiments.config import ReproduceConfig

    cfg = ReproduceConfig(seed=seed).resolved()
    inputs = procedure.prepare_design(make_plant(cfg, 9), u_min=-cfg.u_limit,
                                      u_max=cfg.u_limit, fs=cfg.fs, seed=seed,
                                      identification_s=cfg.identification_s)
    d = procedure.design_variant(inputs, compensator="narx", structure="series")
    base = procedure.design_variant(dataclasses.replace(inputs, notes=()), compensator=None,
                                    structure="series")
    assert d.tuning.target_met and d.verification.overshoot_pct <= 5.0
    assert d.verification.sine_rmse < 0.5 * base.verification.sine_rmse
    assert any("set aside" in w for w in d.warnings)


def test_ranked_models_skip_the_chosen_model_and_repeats():
    from types import SimpleNamespace

    from hystnarx.design import procedure

    def model(terms, *coefficients):
        return SimpleNamespace(terms=terms, coefficients=np.array(coefficients))

    chosen = model(("a",), 1.0)
    ranked = {1: model(("a",), 1.0), 2: model(("b",), 2.0), 3: model(("b",), 2.0),
              4: model(("b",), 2.5), 5: model(("a",), 1.0)}
    search = SimpleNamespace(rows=[{"rank": r} for r in (3, 1, 5, 2, 4)] + [{"rank": None}],
                             model=lambda row: ranked[row["rank"]])
    out = procedure._ranked_models(SimpleNamespace(model=chosen, search=search))
    assert [r for r, _ in out] == [2, 4]  # rank 3 repeats rank 2, ranks 1 and 5 the chosen
    assert procedure._ranked_models(SimpleNamespace(model=chosen, search=None)) == []
