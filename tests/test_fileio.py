"""Atomic files and folders, special-file targets, and hostile JSON (hystnarx._fileio)."""

from __future__ import annotations

import json
import os
import socket

import numpy as np
import pytest

from hystnarx import _fileio
from hystnarx._fileio import (
    atomic_directory,
    atomic_write_text,
    is_schema_version,
    read_json,
    remove_temporaries,
)
from hystnarx.errors import InputError, ModelFileError


def siblings(folder):
    return sorted(p.name for p in folder.iterdir())


def test_atomic_directory_swaps_a_whole_new_folder_in(tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    (out / "metrics.json").write_text("old")
    (out / "old_figure.png").write_text("old")
    with atomic_directory(out, replace_if=("metrics.json",)) as tmp:
        assert tmp != out and tmp.parent == tmp_path and tmp.name.startswith(".report.")
        (tmp / "metrics.json").write_text("new")
        assert (out / "metrics.json").read_text() == "old"  # untouched until the end
    assert siblings(out) == ["metrics.json"]  # no mix with the old report
    assert (out / "metrics.json").read_text() == "new"
    assert siblings(tmp_path) == ["report"]


def test_atomic_directory_failure_keeps_the_old_folder(tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    (out / "metrics.json").write_text("old")
    with pytest.raises(RuntimeError), atomic_directory(out, replace_if=("metrics.json",)) as t:
        (t / "fig.png").write_text("half")
        raise RuntimeError("boom")
    assert siblings(out) == ["metrics.json"] and (out / "metrics.json").read_text() == "old"
    assert siblings(tmp_path) == ["report"]


def test_atomic_directory_new_folder_and_refusals(tmp_path):
    with atomic_directory(tmp_path / "new") as t:
        (t / "a").write_text("1")
    assert siblings(tmp_path / "new") == ["a"]
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    with pytest.raises(InputError, match="not empty"):
        with atomic_directory(mine, replace_if=("metrics.json",)):
            pass
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        with atomic_directory(tmp_path / "file"):
            pass
    with pytest.raises(InputError, match="does not exist"):
        with atomic_directory(tmp_path / "no" / "where"):
            pass
    assert (mine / "thesis.tex").read_text() == "precious"


def test_remove_temporaries_removes_what_is_being_written(tmp_path):
    """What a signal handler calls before os._exit: in-flight files and folders go."""
    with atomic_directory(tmp_path / "rep") as t:
        (t / "x").write_text("1")
        cm = _fileio.atomic_write(tmp_path / "out.csv")
        fh = cm.__enter__()
        fh.write("partial")
        remove_temporaries()
        assert siblings(tmp_path) == []
        fh.close()
        os.makedirs(t)  # let the context managers finish normally
    assert not (tmp_path / "out.csv").exists()


@pytest.mark.skipif(not hasattr(socket, "AF_UNIX"), reason="POSIX special files")
def test_special_targets(tmp_path):
    sock = tmp_path / "s.sock"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(sock))
        with pytest.raises(InputError, match="special file"):
            atomic_write_text(sock, "x")
    assert _fileio._existing_kind(tmp_path / "absent", "o") is None
    if os.path.exists("/dev/null"):
        assert _fileio._existing_kind(_fileio.Path("/dev/null"), "o") == "stream"
        atomic_write_text("/dev/null", "written in place")
        assert os.path.exists("/dev/null") and not os.path.isfile("/dev/null")
    with pytest.raises(InputError, match="folder"):
        atomic_write_text(tmp_path, "x")


@pytest.mark.parametrize("text, match", [
    ("[" * 100_000 + "]" * 100_000, "nested deeper"),
    ("[" * 65 + "]" * 65, "nested deeper"),
    ('{"a": Infinity}', "not a finite number"),
    ('{"a": -Infinity}', "not a finite number"),
    ('{"a": NaN}', "not a finite number"),
    ('{"a": 1e400}', "out of the range"),
    ('{"a": ' + "9" * 5000 + "}", "5000 digits"),
    ('{"a": 1', "not valid JSON"),
    ("", "not valid JSON"),
])
def test_read_json_refuses_hostile_files(tmp_path, text, match):
    p = tmp_path / "f.json"
    p.write_text(text)
    with pytest.raises(ModelFileError, match=match):
        read_json(p)


def test_read_json_reads_ordinary_files_exactly(tmp_path):
    rng = np.random.default_rng(0)
    data = {"x": [float(v) for v in rng.standard_normal(50)], "n": 10**300, "deep":
            [[[[1]]]], "s": "é"}
    p = tmp_path / "f.json"
    p.write_text(json.dumps(data))
    assert read_json(p) == data


def test_read_json_size_limit(tmp_path, monkeypatch):
    monkeypatch.setattr(_fileio, "MAX_JSON_BYTES", 100)
    p = tmp_path / "f.json"
    p.write_text(json.dumps(list(range(100))))
    with pytest.raises(ModelFileError, match="larger than"):
        read_json(p)


def test_schema_version_must_be_the_integer():
    assert is_schema_version(1, 1)
    for bad in (True, 1.0, "1", None, 2):
        assert not is_schema_version(bad, 1)


def test_csv_header_cannot_become_a_formula(tmp_path):
    from hystnarx.data import _spreadsheet_safe, load_record, save_columns

    assert _spreadsheet_safe("\tx") == "'\tx" and _spreadsheet_safe("\rx") == "'\rx"
    names = ["=cmd|' /C calc'!A0", "+a", "-x", "@SUM(A1)", "ok"]
    p = save_columns(tmp_path / "f.csv", {n: np.arange(3.0) for n in names})
    header = p.read_text().splitlines()[0]
    for cell in header.split(","):
        assert not cell.strip('"').startswith(("=", "+", "-", "@", "\t", "\r")), header
    rec = load_record(p)
    assert rec.names[:4] == ["'" + n for n in names[:4]] and rec.names[4] == "ok"
