"""The command-line contract of `hystnarx design` (scripts rely on these keys)."""

import json
import textwrap

import pytest

from hystnarx.cli import main

USER_PLANT = textwrap.dedent('''
    import math


    class MyPlant:
        """A user's plant in plain Python: a play operator (backlash 0.5) + first-order lag."""

        fs = 800.0

        def __init__(self):
            self.reset()

        def reset(self):
            self.z = 0.0
            self.y = 0.0
            return self.y

        def step(self, u):
            self.z = min(max(self.z, u - 0.5), u + 0.5)
            a = math.exp(-1.0 / (0.03 * self.fs))
            self.y = a * self.y + (1.0 - a) * 0.5 * self.z
            return self.y
''')


def test_design_json_contract_on_a_user_plant_file(tmp_path, capsys):
    f = tmp_path / "my_plant.py"
    # at 200 Hz: the contract does not need the 800 Hz record (a quarter of the samples)
    f.write_text(USER_PLANT.replace("fs = 800.0", "fs = 200.0"))
    code = main(["design", "--plant", f"{f}:MyPlant", "--fs", "200", "--u-min", "-8",
                 "--u-max", "8", "--seed", "0", "--json", "-q"])
    out = capsys.readouterr().out
    assert code == 0
    data = json.loads(out)
    for key in ("overshoot_pct", "sse_pct", "tracking_rmse_compensated",
                "tracking_rmse_uncompensated"):
        assert isinstance(data[key], float)
    assert isinstance(data["stable"], bool)
    # the reference prefilter is part of the loop (null: no limit)
    for key in ("reference_rate", "reference_accel"):
        assert data[key] is None or (isinstance(data[key], float) and data[key] > 0)


def test_design_bad_plant_spec(tmp_path, capsys):
    assert main(["design", "--plant", "nowhere.py:X", "--json"]) == 2
    assert "does not exist" in capsys.readouterr().err
    f = tmp_path / "p.py"
    f.write_text("class A:\n    pass\n")
    assert main(["design", "--plant", f"{f}:B"]) == 2
    assert "has no 'B'" in capsys.readouterr().err


@pytest.mark.slow
def test_design_on_a_built_in_plant_name(capsys):
    assert main(["design", "--plant", "backlash", "--json", "-q"]) == 0
    assert "sse_pct" in json.loads(capsys.readouterr().out)


def test_loop_runs_a_user_plant_file(tmp_path, capsys):
    f = tmp_path / "my_plant.py"
    f.write_text(USER_PLANT)
    code = main(["loop", "--plant", f"{f}:MyPlant", "--no-compensation", "--reference",
                 "sine", "--duration", "0.5", "--json", "-q"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["plant"].endswith(":MyPlant")
    assert data["tracking_rmse"] >= 0.0 and data["n_samples"] > 0
    assert main(["loop", "--plant", "no-such-plant", "--json"]) == 2


@pytest.mark.slow
def test_design_on_recorded_data(tmp_path, capsys):
    import numpy as np

    from hystnarx.plants import Backlash
    from hystnarx.signals import filtered_noise

    u = np.clip(1 + filtered_noise(8000, fs=800.0, cutoff=8.0, rms=2.0, seed=1), -3, 5)
    y = Backlash(half_width=0.8, u_min=-3, u_max=5).simulate(u)
    f = tmp_path / "rec.csv"
    np.savetxt(f, np.column_stack([u, y]), delimiter=",", header="u,y", comments="")
    out = tmp_path / "design.json"
    code = main(["design", "--data", str(f), "--input", "u", "--output", "y", "--fs", "800",
                 "-o", str(out), "--json", "-q"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert any("recorded data" in w for w in data["warnings"])
    assert json.loads(out.read_text())["design"]["summary"]["sse_pct"] == data["sse_pct"]
