import json

import numpy as np
import pytest

from hystnarx.errors import DivergenceError, InputError, ModelFileError
from hystnarx.narx.model import PolynomialNARX, paper_model, textbook_model


def _loop_free_run_reference(x):
    """Eq. 13 written out by hand, sample by sample, as an independent reference."""
    y = np.zeros_like(x)
    for k in range(1, len(x)):
        x2 = np.sign(x[k - 1] - x[k - 2]) if k >= 2 else 0.0
        x3 = np.sign(y[k - 1] - y[k - 2]) if k >= 2 else 0.0
        y[k] = (
            0.3790 * y[k - 1]
            + 0.2721 * x[k - 1]
            + 0.2166 * x2
            + 0.4874 * x3
            - 0.0574 * y[k - 1] * x3
            - 0.2749 * y[k - 1] * x2 * x3
        )
    return y


def test_free_run_matches_hand_written_eq13(eq13_data):
    x, _ = eq13_data
    y = paper_model().free_run(x[:2000], [0.0])
    np.testing.assert_allclose(y, _loop_free_run_reference(x[:2000]), rtol=0, atol=1e-12)


def test_one_step_and_n_step_on_own_simulation(eq13_data):
    x, y = eq13_data
    m = paper_model()
    np.testing.assert_allclose(m.predict(x, y), y, atol=1e-12)
    np.testing.assert_allclose(m.predict_n_steps(x, y, 25), y, atol=1e-12)


def test_n_step_restarts_from_data():
    m = textbook_model()
    x = np.sin(np.linspace(0, 20, 400))
    y_meas = m.free_run(x, [0.0]) + 0.5  # offset data: predictions restart from it
    one = m.predict(x, y_meas)
    np.testing.assert_allclose(m.predict_n_steps(x, y_meas, 1), one, atol=1e-12)
    free = m.free_run(x, y_meas)
    np.testing.assert_allclose(m.predict_n_steps(x, y_meas, 10_000), free, atol=1e-12)
    n10 = m.predict_n_steps(x, y_meas, 10)
    assert not np.allclose(n10, one) and not np.allclose(n10, free)


def test_plant_view_equals_free_run(eq13_data):
    x, _ = eq13_data
    m = paper_model()
    plant = m.as_plant([0.0])
    np.testing.assert_array_equal(plant.simulate(x), m.free_run(x, [0.0]))
    y0 = plant.reset()
    online = [y0] + [plant.step(u) for u in x[:-1]]
    np.testing.assert_array_equal(np.array(online), m.free_run(x, [0.0]))


def test_save_load_bit_for_bit(tmp_path, eq13_data):
    x, _ = eq13_data
    m = PolynomialNARX(
        paper_model().terms,
        paper_model().coefficients * (1 + 1e-13 * np.pi),
        err=np.linspace(0.1, 0.6, 6),
    )
    path = tmp_path / "m.json"
    m.save(path)
    back = PolynomialNARX.load(path)
    assert back == m
    np.testing.assert_array_equal(back.free_run(x, [0.0]), m.free_run(x, [0.0]))
    data = json.loads(path.read_text())
    assert data["schema_version"] == 1 and data["terms"][0]["term"] == "y[k-1]"


@pytest.mark.parametrize(
    "content, fragment",
    [
        ('{"format": "hystnarx.PolynomialNARX", "schema_version": 1, "terms": [', "not valid JSON"),
        (
            '{"format": "hystnarx.PolynomialNARX", "schema_version": 99, "terms": []}',
            "schema version",
        ),
        ('{"format": "other"}', "not a hystnarx model"),
        ("[1, 2]", "JSON object"),
        (
            '{"format": "hystnarx.PolynomialNARX", "schema_version": 1, '
            '"terms": [{"term": "q[k-1]", "coefficient": 1.0}]}',
            "unknown variable",
        ),
        (
            '{"format": "hystnarx.PolynomialNARX", "schema_version": 1, '
            '"terms": [{"term": "y[k-1]", "coefficient": "a"}]}',
            "not a finite number",
        ),
    ],
)
def test_malformed_model_files(tmp_path, content, fragment):
    p = tmp_path / "bad.json"
    p.write_text(content)
    with pytest.raises(ModelFileError) as info:
        PolynomialNARX.load(p)
    assert fragment in str(info.value)


def test_missing_model_file(tmp_path):
    with pytest.raises(ModelFileError, match="no such file"):
        PolynomialNARX.load(tmp_path / "nope.json")


def test_divergence_detected_with_sample_index():
    m = PolynomialNARX(["y[k-1]", "x1[k-1]"], [1.5, 1.0])
    x = np.ones(200)
    with pytest.raises(DivergenceError) as info:
        m.free_run(x, [0.0], limit=1e6)
    k = info.value.sample
    assert 20 < k < 60
    y = m.free_run(x, [0.0], limit=1e6, on_divergence="flag")
    assert np.isnan(y[k:]).all() and np.isfinite(y[:k]).all()
    assert m.last_divergence_ == k


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(terms=["y[k-1]"], coefficients=[1.0, 2.0]), "coefficients"),
        (dict(terms=["y[k-1]"], coefficients=[np.nan]), "finite"),
        (dict(terms=["y[k-1]", "y[k-1]"], coefficients=[1.0, 2.0]), "twice"),
        (dict(terms=["x3[k-1]"], coefficients=[1.0], n_inputs=1), "x3"),
    ],
)
def test_model_construction_errors(kwargs, fragment):
    with pytest.raises(InputError, match=fragment):
        PolynomialNARX(**kwargs)


def test_simulation_input_errors():
    m = paper_model()
    with pytest.raises(InputError, match="NaN at sample 3"):
        m.free_run([0, 1, 2, np.nan, 4])
    with pytest.raises(InputError, match="needs more than 1 samples"):
        m.free_run([1.0])
    with pytest.raises(InputError, match="samples but x has"):
        m.predict(np.ones(10), np.ones(9))
    with pytest.raises(InputError, match="input column"):
        m.free_run(np.ones((10, 2)))


def test_printouts():
    m = paper_model()
    eq = m.equation()
    assert eq.startswith("y[k] = 0.3790*y[k-1] + 0.2721*x1[k-1]")
    assert "- 0.2749*y[k-1]*sign(dx1[k-1])*sign(dy[k-1])" in eq
    assert r"\operatorname{sign}(\Delta y_{k-1})" in m.equation("latex")
    assert "y[k-1]*sign(dy[k-1])" in m.summary()
