import numpy as np
import pytest

from hystnarx.errors import InputError
from hystnarx.narx.interop import from_sysidentpy, to_sysidentpy
from hystnarx.narx.model import PolynomialNARX, paper_model, textbook_model


def test_codes_round_trip_plain_polynomial():
    m = PolynomialNARX(
        ["1", "y[k-1]", "x1[k-2]*y[k-1]", "y[k-2]^2", "x2[k-1]"], [0.1, 0.5, -0.2, 0.05, 1.0]
    )
    codes, theta, _cols = to_sysidentpy(m)
    assert codes.tolist() == [[0, 0], [1001, 0], [2002, 1001], [1002, 1002], [3001, 0]]
    back = from_sysidentpy(codes, theta)
    assert back == m


def test_sign_terms_need_explicit_mapping():
    with pytest.raises(InputError, match="derived_as_inputs"):
        to_sysidentpy(textbook_model())
    with pytest.raises(InputError, match="depends on the output"):
        to_sysidentpy(paper_model(), derived_as_inputs=True)
    codes, theta, cols = to_sysidentpy(textbook_model(), derived_as_inputs=True)
    assert [c.name for c in cols] == ["x1", "sign(dx1)"]
    back = from_sysidentpy(codes, theta, input_signals={2: "sign(dx1)"})
    assert back == textbook_model()


def test_sysidentpy_model_import_simulates_identically():
    sip = pytest.importorskip("sysidentpy")  # noqa: F841
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.parameter_estimation import LeastSquares

    from hystnarx.narx.interop import from_sysidentpy_model

    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, 600)
    y = np.zeros(600)
    for k in range(2, 600):
        y[k] = 0.5 * y[k - 1] + 0.3 * x[k - 1] + 0.1 * x[k - 2] * y[k - 1]
    fr = FROLS(
        order_selection=True,
        ylag=2,
        xlag=2,
        basis_function=Polynomial(degree=2),
        estimator=LeastSquares(),
        info_criteria="aic",
    )
    fr.fit(X=x[:, None], y=y[:, None])
    ours = from_sysidentpy_model(fr)
    y_sip = fr.predict(X=x[:, None], y=y[:2, None]).ravel()
    np.testing.assert_allclose(ours.free_run(x, y), y_sip, atol=1e-10)


# ------------------------------------------------ from_sysidentpy validates its arguments


@pytest.mark.parametrize(("theta", "fragment"), [
    (np.array([0.5 + 1j, 0.2]), "real"),
    ([0.5 + 1j, 0.2], "real"),
    (np.array([0.5 + 0j, 0.2]), "real"),  # complex dtype, even with a zero imaginary part
    (["a", "b"], "numeric"),
    ([np.nan, 0.2], "NaN"),
])
def test_from_sysidentpy_rejects_bad_coefficients(theta, fragment):
    with pytest.raises(InputError, match=fragment) as info:
        from_sysidentpy([[1001], [2001]], theta)
    assert info.value.argument == "coefficients"


@pytest.mark.parametrize(("codes", "fragment"), [
    (np.full((2, 1, 1), 1001), "2-D"),
    ([[1001], [2001.5]], "integer"),
    ([["y"], ["x"]], "integer"),
    ([[1001], [10**15 + 1]], "code"),
    ([[1001], [-5]], "code"),
    ([[1001], [1000]], "code"),  # lag 0
    (np.zeros((0, 1)), "empty"),
])
def test_from_sysidentpy_rejects_bad_codes(codes, fragment):
    with pytest.raises(InputError, match=fragment) as info:
        from_sysidentpy(codes, [0.5, 0.2][: max(len(codes), 0)] or [0.5])
    assert info.value.argument == "code_matrix"


@pytest.mark.parametrize("mapping", [{0: "sign(dx1)"}, {5: "sign(dx1)"}, {"a": "sign(dx1)"}])
def test_from_sysidentpy_rejects_input_signals_not_in_the_model(mapping):
    with pytest.raises(InputError) as info:
        from_sysidentpy([[1001], [2001], [3001]], [0.5, 0.2, 0.1], input_signals=mapping)
    assert info.value.argument == "input_signals"
