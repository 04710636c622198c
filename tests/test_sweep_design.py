"""A design_loop result is swept directly (LoopSpec.from_design), in both loop structures."""

import math

import numpy as np
import pytest

from hystnarx.design import design_loop
from hystnarx.errors import InputError
from hystnarx.plants import make_plant
from hystnarx.sweep import LoopSpec, robustness_sweep

# plants written for these tests (not the zoo defaults): a lively Prandtl–Ishlinskii stage
# for the series loop, a wide backlash with an offset input range for the feed-forward one
CASES = {
    "series": ("prandtl-ishlinskii",
               dict(n_operators=5, omega_n=2 * np.pi * 10, zeta=0.6, u_min=0.0, u_max=8.0,
                    fs=1000.0, gain=1.5)),
    "feedforward": ("backlash",
                    dict(half_width=0.8, tau=0.025, u_min=-2.0, u_max=6.0, fs=1000.0,
                         gain=1.2)),
}


@pytest.fixture(scope="module", params=[
    pytest.param("series", marks=pytest.mark.slow),  # closed_loop's series loop: test_loop
    "feedforward",
])
def designed(request):
    structure = request.param
    name, params = CASES[structure]
    # the sweep of a designed loop does not depend on how its model was chosen: one record
    d = design_loop(make_plant(name, **params), structure=structure, seed=1,
                    identification_s=8.0, wide_band=False)
    return d, name, params


def test_the_nominal_variant_runs_the_designed_loop(designed):
    d, name, params = designed
    spec = LoopSpec.from_design(d, plant_name=name, params=params)
    assert spec.correction == d.correction
    assert spec.structure == d.structure and spec.u_rest == (0.0 if d.input_range[0] <= 0
                                                               else d.input_range[0])
    run = d.verification.step_run
    mine = spec.simulate(run.reference)
    np.testing.assert_array_equal(mine.y, run.y)
    np.testing.assert_array_equal(mine.u, run.u)
    base = d.baseline.verification.step_run
    np.testing.assert_array_equal(spec.simulate(base.reference, compensated=False).y, base.y)


def test_a_design_is_swept_with_its_structure(designed):
    d, name, params = designed
    spec = LoopSpec.from_design(d, plant_name=name, params=params, noise_rms=1e-3)
    key = "half_width" if name == "backlash" else "gain"
    nominal = params[key]
    res = robustness_sweep(spec, n_variants=6, n_workers=1, progress=False, seed=3,
                           parameters={key: ("uniform", 0.9 * nominal, 1.1 * nominal)})
    assert res.failures == []
    assert len(res) == 6 and res.parameters == [key]
    for loop in ("comp", "uncomp"):
        rmse = res.column(f"{loop}_rmse")
        assert np.all(np.isfinite(rmse) & (rmse > 0))
    # the drawn values differ, and so do the loops they give
    assert len(set(res.column(key))) == 6
    assert len(set(res.column("comp_rmse"))) == 6
    assert res.columns.index("comp_rmse") < res.columns.index("uncomp_rmse")


def test_robustness_sweep_takes_a_design_that_records_its_plant(designed):
    import dataclasses

    d, name, params = designed
    with pytest.raises(InputError, match="plant_name"):
        robustness_sweep(d, n_variants=1, n_workers=1, progress=False)
    named = dataclasses.replace(d, plant_name=name, plant_params=params)
    a = robustness_sweep(named, n_variants=2, n_workers=1, progress=False, seed=5)
    b = robustness_sweep(LoopSpec.from_design(d, plant_name=name, params=params),
                         n_variants=2, n_workers=1, progress=False, seed=5)
    assert a.to_csv() == b.to_csv()


def test_from_design_checks_its_arguments(designed):
    d, name, params = designed
    with pytest.raises(InputError, match="plant_name"):
        LoopSpec.from_design(d)
    with pytest.raises(InputError, match="design"):
        LoopSpec.from_design({"model": None}, plant_name=name)
    with pytest.raises(InputError, match="plant"):
        LoopSpec.from_design(d, plant_name="no-such-plant", params=params)


def test_reference_rate_is_checked():
    from hystnarx.control import PIDGains

    for bad in (0.0, -1.0, math.nan, "fast"):
        with pytest.raises(InputError, match="reference_rate"):
            LoopSpec("backlash", None, PIDGains(0.3, 0.05, time_unit="samples"),
                     reference_rate=bad)
        with pytest.raises(InputError, match="reference_accel"):
            LoopSpec("backlash", None, PIDGains(0.3, 0.05, time_unit="samples"),
                     reference_accel=bad)
