"""The package as users get it: an sdist and a wheel built from the checkout, the wheel
installed into a fresh virtual environment (not editable, no checkout on the path), and a
smoke test of the installed command line: ``--version``, ``plants``, identify → invert on a
tiny CSV.

Offline: the build runs without isolation (setuptools and build come with the ``test``
extra), and the fresh environment finds the dependencies (numpy, numba, …) of the running
interpreter through a ``.pth`` line naming its site-packages — a plain path line, so the
``.pth`` files there (an editable install of the checkout) are *not* processed. The test
checks that ``hystnarx`` is imported from the wheel's copy.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest

import hystnarx

REPO = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "MANIFEST.in", "CHANGELOG.md",
           "CONTRIBUTING.md", "src", "docs", "examples")
IGNORE = shutil.ignore_patterns("__pycache__", "*.py[cod]", "*.nbi", "*.nbc", "_build", "api",
                                "auto_examples", "*.egg-info")

# ~30 s (a build, a venv, five command-line runs): excluded from the default run; .ci/run
# runs it explicitly on every CI run.
pytestmark = [
    pytest.mark.slow,
    pytest.mark.packaging,
    pytest.mark.skipif(not (REPO / "pyproject.toml").is_file(), reason="needs the source tree"),
]


def _run(cmd: list[str], *, cwd: Path, env: dict[str, str] | None = None, timeout: int = 300):
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout, check=False)
    assert proc.returncode == 0, f"{cmd} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    """``python -m build`` (sdist and wheel) on a copy of the sources."""
    pytest.importorskip("build")
    src = tmp_path_factory.mktemp("src")
    for name in SOURCES:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=IGNORE)
        elif path.is_file():
            shutil.copy2(path, src / name)
    out = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(out), str(src)],
         cwd=src)
    return out


def _wheel(dist: Path) -> Path:
    (wheel,) = dist.glob("hystnarx-*.whl")
    return wheel


def test_one_version_everywhere(dist):
    wheel, (sdist,) = _wheel(dist), list(dist.glob("hystnarx-*.tar.gz"))
    assert wheel.name.startswith(f"hystnarx-{hystnarx.__version__}-")
    assert sdist.name == f"hystnarx-{hystnarx.__version__}.tar.gz"
    with zipfile.ZipFile(wheel) as zf:
        meta = zf.read(f"hystnarx-{hystnarx.__version__}.dist-info/METADATA").decode()
    assert f"\nVersion: {hystnarx.__version__}\n" in meta
    assert "version =" not in (REPO / "pyproject.toml").read_text().split("[project]")[1].split(
        "[")[0], "pyproject.toml must not repeat the version"


def test_wheel_carries_only_the_package(dist):
    with zipfile.ZipFile(_wheel(dist)) as zf:
        names = zf.namelist()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"hystnarx", f"hystnarx-{hystnarx.__version__}.dist-info"}, tops
    package = [n for n in names if n.startswith("hystnarx/")]
    assert package and all(n.endswith(".py") for n in package), [
        n for n in package if not n.endswith(".py")]
    # every module of the checkout is there (nothing forgotten by the package discovery)
    expected = {p.relative_to(REPO / "src").as_posix()
                for p in (REPO / "src" / "hystnarx").rglob("*.py")}
    assert set(package) == expected


@pytest.fixture(scope="module")
def venv(dist, tmp_path_factory) -> Path:
    """A fresh venv with the wheel installed; dependencies seen through one path line."""
    root = tmp_path_factory.mktemp("venv") / "env"
    _run([sys.executable, "-m", "venv", "--without-pip", str(root)], cwd=root.parent)
    py = root / ("Scripts" if os.name == "nt" else "bin") / "python"
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     cwd=root).stdout.strip())
    (site / "_host_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    # the running interpreter's pip installs into the new environment (--prefix / --target
    # would skip the console script; --python points pip at the new interpreter)
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps",
          "--no-index", "--no-compile", str(_wheel(dist))], cwd=root.parent)
    return root


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["MPLBACKEND"] = "agg"
    return env


def test_installed_wheel_smoke(venv, tmp_path):
    bindir = venv / ("Scripts" if os.name == "nt" else "bin")
    py, cli = str(bindir / "python"), str(bindir / "hystnarx")
    env = _env()
    where = _run([py, "-c", "import hystnarx; print(hystnarx.__file__)"], cwd=tmp_path, env=env)
    installed = Path(where.stdout.strip()).resolve()
    assert venv.resolve() in installed.parents, f"hystnarx imported from {installed}"
    assert REPO.resolve() not in installed.parents

    assert _run([cli, "--version"], cwd=tmp_path, env=env).stdout.strip() == (
        f"hystnarx {hystnarx.__version__}")
    plants = json.loads(_run([cli, "plants", "--json"], cwd=tmp_path, env=env).stdout)
    assert {"boucwen", "circuit:paper-dynamics"} <= {p["name"] for p in plants["plants"]}

    # a tiny record from eq. 13 itself: identification recovers its structure's coefficients
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.normal(scale=0.2, size=600))
    x = 1.5 * x / np.abs(x).max()
    y = hystnarx.paper_model().free_run(x, [0.0])
    np.savetxt(tmp_path / "rec.csv", np.column_stack([x, y]), delimiter=",", header="u,y",
               comments="")
    clusters = "y,x1,sign(dx1),sign(dy),y*sign(dy),y*sign(dx1)*sign(dy)"
    _run([cli, "identify", "-q", "rec.csv", "--input", "u", "--output", "y", "--fs", "800",
          "--clusters", clusters, "-o", "model.json"], cwd=tmp_path, env=env)
    model = json.loads((tmp_path / "model.json").read_text())
    assert model["hystnarx_version"] == hystnarx.__version__
    found = {row["term"]: row["coefficient"] for row in model["terms"]}
    truth = {str(t): c for t, c in zip(hystnarx.paper_model().terms,
                                        hystnarx.paper_model().coefficients)}
    assert found.keys() == truth.keys()
    np.testing.assert_allclose([found[k] for k in truth], list(truth.values()), atol=1e-6)
    law = _run([cli, "invert", "model.json", "--input", "x1", "--json"], cwd=tmp_path, env=env)
    assert "x1[k]" in json.loads(law.stdout)["equation"]
