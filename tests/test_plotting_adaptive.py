"""The adaptive report figure (hystnarx.plotting_adaptive)."""

import matplotlib
import numpy as np
import pytest

from hystnarx.errors import InputError
from hystnarx.plotting import new_figure, render_png
from hystnarx.plotting_adaptive import adaptive_figure, drift_scenario_figure


def _arrays(n=500, m=50):
    t = np.arange(n) / 100.0
    tp = t[:: n // m]
    theta = np.column_stack([np.full(tp.size, 0.8), 0.2 * np.linspace(1.0, 0.8, tp.size),
                             np.zeros(tp.size)])
    errors = {"fixed": 0.1 * np.sin(t), "adaptive": 0.01 * np.sin(t)}
    return tp, theta, ["y[k-1]", "x1[k-1]", "sign(dx1[k-1])"], t, errors


def test_figure_has_parameters_relative_to_start_and_errors_with_rmse():
    tp, theta, terms, t, errors = _arrays()
    fig = adaptive_figure(tp, theta, terms, t, errors, scales={"gain": np.linspace(1, 0.8,
                                                                                    t.size)},
                          scored_from=2.5)
    top, bottom = fig.axes
    rel = [line.get_ydata() for line in top.get_lines()]
    assert rel[0] == pytest.approx(np.ones(tp.size))            # constant term: 1
    assert rel[1][-1] == pytest.approx(0.8)                     # gain −20 % → 0.8
    assert rel[2] == pytest.approx(np.ones(tp.size))            # zero start: 1 + θ
    labels = [text.get_text() for text in bottom.get_legend().get_texts()]
    rmse_last = np.sqrt(np.mean(errors["adaptive"][t >= 2.5] ** 2))
    assert any(f"adaptive (RMSE {rmse_last:.3g} V)" == s for s in labels), labels
    assert render_png(fig)[:4] == b"\x89PNG"


def test_figure_draws_into_given_axes():
    tp, theta, terms, t, errors = _arrays()
    fig, axes = new_figure(2, 2)
    out = adaptive_figure(tp, theta, terms, t, errors, axes=(axes[0, 1], axes[1, 1]))
    assert out is fig and len(axes[1, 1].get_lines()) == 2 and not axes[0, 0].get_lines()


@pytest.mark.parametrize("change, arg", [
    ({"parameters": np.zeros((3, 3))}, "parameters"),
    ({"terms": ["a"]}, "terms"),
    ({"errors": {}}, "errors"),
    ({"errors": {"fixed": np.zeros(3)}}, "errors['fixed']"),
    ({"parameters": np.full((50, 3), np.nan)}, "parameters"),
])
def test_bad_inputs_are_named(change, arg):
    tp, theta, terms, t, errors = _arrays()
    kw = {"t_parameters": tp, "parameters": theta, "terms": terms, "t": t, "errors": errors,
          **change}
    with pytest.raises(InputError) as exc:
        adaptive_figure(**kw)
    assert exc.value.args[0].startswith(arg)
    with pytest.raises(InputError, match="scored_from"):
        adaptive_figure(tp, theta, terms, t, errors, scored_from=1e3)
    with pytest.raises(InputError, match="axes"):
        adaptive_figure(tp, theta, terms, t, errors, axes=("a", "b"))
    with pytest.raises(InputError, match="result"):
        drift_scenario_figure("not a result")


def test_drift_scenario_figure_of_a_short_scenario():
    from hystnarx.adaptive_scenarios import run_drift_scenario
    from hystnarx.plants import Drift

    drift = Drift(ramp_start_s=1.0, ramp_duration_s=5.0, width_scale_end=1.2,
                  gain_scale_end=0.8)
    res = run_drift_scenario("backlash", drift=drift, duration=12.0, score_s=4.0)
    fig = drift_scenario_figure(res)
    top, bottom = fig.axes
    assert len(bottom.get_lines()) == 3  # fixed, adaptive, fresh
    assert len(top.get_lines()) == res.parameters.shape[1] + 2  # θ and the two factors
    assert isinstance(fig, matplotlib.figure.Figure)
