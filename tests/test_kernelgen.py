"""Loop kernels over named steps are cached on disk; others still compile (hystnarx._kernelgen)."""

import importlib
import json
import os
import subprocess
import sys
import textwrap
import uuid
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from hystnarx import _kernelgen
from hystnarx._kernelgen import bound_kernel

_step = None  # placeholder of the template below


def _drive(params, x):  # pragma: no cover - compiled (template)
    acc = 0.0
    for k in range(x.shape[0]):
        acc += _step(params, x[k])
    return acc


STEP_SOURCE = """
from numba import njit


@njit(cache=True)
def step(params, x):
    return params[0] * x + {offset}
"""


@pytest.fixture
def kernel_dir(tmp_path, monkeypatch):
    d = tmp_path / "kernels"
    monkeypatch.setenv("HYSTNARX_KERNEL_DIR", str(d))
    return d


def _step_module(tmp_path, monkeypatch, offset: float):
    """A throw-away importable module with a cached step ``params[0] * x + offset``."""
    pkg = tmp_path / "steps"
    pkg.mkdir(exist_ok=True)
    name = f"kg_steps_{uuid.uuid4().hex[:8]}"
    (pkg / f"{name}.py").write_text(STEP_SOURCE.format(offset=offset))
    monkeypatch.syspath_prepend(str(pkg))
    return importlib.import_module(name), pkg / f"{name}.py"


def test_named_step_gives_a_generated_cached_module(tmp_path, monkeypatch, kernel_dir):
    mod, _ = _step_module(tmp_path, monkeypatch, 1.5)
    kernel = bound_kernel(_drive, _step=mod.step)
    x = np.arange(5.0)
    assert kernel(np.array([2.0]), x) == pytest.approx(float(np.sum(2.0 * x + 1.5)))
    files = list(kernel_dir.glob("_hystnarx_kernel_*.py"))
    assert len(files) == 1
    text = files[0].read_text()
    assert f"from {mod.__name__} import step as _step" in text
    assert "@numba.njit(cache=True)" in text
    assert list((kernel_dir / "__pycache__").glob("*.nbi")), "numba wrote no cache index"
    # the same binding in the same process: the same dispatcher
    assert bound_kernel(_drive, _step=mod.step) is kernel


def test_closure_step_is_compiled_in_memory(kernel_dir):
    def make(offset):
        @njit
        def step(params, x):  # pragma: no cover - compiled
            return params[0] * x + offset
        return step

    kernel = bound_kernel(_drive, _step=make(-1.0))
    x = np.linspace(0, 1, 7)
    assert kernel(np.array([3.0]), x) == pytest.approx(float(np.sum(3.0 * x - 1.0)))
    assert not kernel_dir.exists() or not list(kernel_dir.glob("*.py"))


def test_editing_a_step_module_never_loads_the_stale_kernel(tmp_path, monkeypatch, kernel_dir):
    mod, path = _step_module(tmp_path, monkeypatch, 1.0)
    x = np.arange(4.0)
    k1 = bound_kernel(_drive, _step=mod.step)
    assert k1(np.array([1.0]), x) == pytest.approx(float(np.sum(x + 1.0)))
    path.write_text(STEP_SOURCE.format(offset=10.0))
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    _kernelgen._tree_stamp.cache_clear()
    mod = importlib.reload(mod)
    k2 = bound_kernel(_drive, _step=mod.step)
    assert k2(np.array([1.0]), x) == pytest.approx(float(np.sum(x + 10.0)))
    assert len(list(kernel_dir.glob("_hystnarx_kernel_*.py"))) == 2


def test_unwritable_kernel_dir_falls_back(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("HYSTNARX_KERNEL_DIR", str(blocker / "kernels"))
    mod, _ = _step_module(tmp_path, monkeypatch, 0.25)
    kernel = bound_kernel(_drive, _step=mod.step)
    assert kernel(np.array([1.0]), np.ones(3)) == pytest.approx(3.75)


FRESH = textwrap.dedent("""
    import hashlib, json
    import numpy as np
    import hystnarx as hx
    from hystnarx import closedloop
    from hystnarx.control import PID
    from hystnarx.control.pid import pid_step
    from hystnarx.inverse.kernel import inverse_step
    from hystnarx.narx.model import paper_model
    from hystnarx.plants.circuit import circuit_step

    plant = hx.HystereticCircuit(preset="paper-dynamics")
    comp = hx.InverseCompensator(paper_model(), u_min=-10, u_max=10)
    r = np.repeat([0.0, 1.0, -1.0, 2.0], 200)
    res = closedloop.closed_loop(plant, r, pid=PID(0.2, 0.1, dt=1.0), compensator=comp,
                                 u_min=-10, u_max=10, noise_rms=1e-3, seed=4)
    k = closedloop._loop_kernel_for(circuit_step, pid_step, inverse_step)
    print(json.dumps({"hits": sum(k.stats.cache_hits.values()),
                      "misses": sum(k.stats.cache_misses.values()),
                      "y": hashlib.sha256(res.y.tobytes()).hexdigest()}))
""")


def test_a_fresh_process_loads_the_loop_kernel_instead_of_compiling(tmp_path):
    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "HYSTNARX_KERNEL_DIR": str(tmp_path / "kernels"),
           "PYTHONPATH": str(src) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    runs = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", FRESH], env=env, capture_output=True,
                             text=True, timeout=600, check=True)
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    first, second = runs
    assert first["misses"] >= 1 and first["hits"] == 0
    assert second["hits"] >= 1 and second["misses"] == 0
    assert first["y"] == second["y"]


def test_cache_false_compiles_in_memory_with_the_same_result(tmp_path, monkeypatch,
                                                             kernel_dir):
    mod, _ = _step_module(tmp_path, monkeypatch, 2.0)
    x = np.linspace(-1, 1, 11)
    memory = bound_kernel(_drive, cache=False, _step=mod.step)
    assert not kernel_dir.exists() or not list(kernel_dir.glob("*.py"))
    disk = bound_kernel(_drive, _step=mod.step)
    assert memory is not disk
    assert memory(np.array([0.5]), x) == disk(np.array([0.5]), x)
