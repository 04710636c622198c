"""Old module paths keep working after the restructuring (hystnarx._moved)."""

import importlib
import subprocess
import sys

import pytest

import hystnarx
from hystnarx._moved import MOVED


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_path_is_the_new_module(old):
    assert importlib.import_module(old) is importlib.import_module(MOVED[old])
    assert importlib.import_module(MOVED[old]).__spec__.name == MOVED[old]


def test_from_import_of_old_path():
    from hystnarx.model import PolynomialNARX, paper_model

    from hystnarx.narx.model import PolynomialNARX as New

    assert PolynomialNARX is New
    assert isinstance(paper_model(), New)


def test_unknown_submodule_still_fails():
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("hystnarx.no_such_module")


@pytest.mark.parametrize("name", sorted(hystnarx._LAZY))
def test_top_level_names(name):
    assert getattr(hystnarx, name) is not None


def test_import_hystnarx_stays_lazy():
    code = "import sys, hystnarx; print(any(m.startswith('hystnarx.narx') for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
