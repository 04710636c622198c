"""Hostile and clumsy input to every command: exit 0 with a right answer or 2 with one line.

A table of model, transfer-function, gains and SysIdentPy files (truncated, nested 100 000
deep, ``Infinity``, ``1e400``, 5 000-digit integers, wrong types, ``"schema_version": true``),
option values (negative numbers in scientific notation, ``-inf``) and output targets
(``/dev/full``, a socket, a pipe, a symbolic link), plus seeded random mutations of a valid
model file. Every case runs ``main([...])`` in process; a few run the real program to prove
the exit status. Never exit 1, never a traceback, never a special file replaced.
"""

from __future__ import annotations

import copy
import json
import os
import socket
import stat
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from hystnarx.cli import main
from hystnarx.control.pid import PIDGains
from hystnarx.control.tf import TransferFunction
from hystnarx.data import save_columns
from hystnarx.narx.model import PolynomialNARX, paper_model

DEEP = "[" * 100_000 + "]" * 100_000
HUGE_INT = "1" + "0" * 5000


def check(rc: int, err: str, expect: str) -> None:
    """``expect``: "ok" (exit 0), "err" (exit 2 with one line) or "any" (one of the two)."""
    assert rc != 1, err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc in {"ok": (0,), "err": (2,), "any": (0, 2)}[expect], (rc, err)
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith("hystnarx: error: "), err


def run(capsys, *argv: object) -> tuple[int, str, str]:
    capsys.readouterr()
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def valid_model_dict() -> dict:
    m = paper_model()
    m.metadata.update({"inputs": ["u"], "output": "y", "input_range": [[-10.0, 10.0]],
                       "output_scale": 5.0})
    return m.to_dict()


# raw JSON spellings json.dumps cannot produce: substituted for placeholders
RAW = {"@INF@": "Infinity", "@NAN@": "NaN", "@BIG@": "1e400", "@HUGE@": HUGE_INT,
       "@DEEP@": DEEP}


def dump(data: object) -> str:
    text = json.dumps(data)
    for key, raw in RAW.items():
        text = text.replace(json.dumps(key), raw)
    return text


def mutated(path: tuple, value: object) -> dict:
    d = valid_model_dict()
    node = d
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return d


BAD_MODELS = {
    "row err text": mutated(("terms", 0, "err"), "abc"),
    "row err list": mutated(("terms", 0, "err"), [1, 2]),
    "metadata list": mutated(("metadata",), [1, 2]),
    "metadata text": mutated(("metadata",), "x"),
    "coefficient 1e400": mutated(("terms", 0, "coefficient"), "@BIG@"),
    "coefficient 5000 digits": mutated(("terms", 0, "coefficient"), "@HUGE@"),
    "coefficient Infinity": mutated(("terms", 0, "coefficient"), "@INF@"),
    "coefficient NaN": mutated(("terms", 0, "coefficient"), "@NAN@"),
    "coefficient text": mutated(("terms", 0, "coefficient"), "1"),
    "nested 100k deep": "@DEEP@",
    "nested in metadata": mutated(("metadata", "deep"), "@DEEP@"),
    "output_scale Infinity": mutated(("metadata", "output_scale"), "@INF@"),
    "output_scale 1e308": mutated(("metadata", "output_scale"), 1e308),
    "output_scale text": mutated(("metadata", "output_scale"), "abc"),
    "schema_version true": mutated(("schema_version",), True),
    "schema_version 1.0": mutated(("schema_version",), 1.0),
    "schema_version 2": mutated(("schema_version",), 2),
    "format missing": {k: v for k, v in valid_model_dict().items() if k != "format"},
    "terms empty": mutated(("terms",), []),
    "terms text": mutated(("terms",), "abc"),
    "term number": mutated(("terms", 0, "term"), 5),
    "term garbage": mutated(("terms", 0, "term"), "y[k-1]*)"),
    "term huge lag text": mutated(("terms", 0, "term"), "y[k-" + HUGE_INT + "]"),
    "n_inputs 1e9": mutated(("n_inputs",), 1e9),
    "n_inputs text": mutated(("n_inputs",), "2"),
    "n_inputs true": mutated(("n_inputs",), True),
    "n_inputs -1": mutated(("n_inputs",), -1),
    "top-level list": [1, 2],
    "null": None,
}
RAW_MODELS = {"empty file": "", "truncated": '{"format": "hystnarx.PolynomialNARX", "ter',
              "binary": "\udcff\udcfe\x00\x01"}


@pytest.fixture(scope="module")
def d(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fuzz")
    (root / "model.json").write_text(dump(valid_model_dict()))
    for name, data in BAD_MODELS.items():
        (root / f"bad_{name.replace(' ', '_')}.json").write_text(dump(data))
    for name, text in RAW_MODELS.items():
        (root / f"bad_{name.replace(' ', '_')}.json").write_bytes(
            text.encode("utf-8", "surrogateescape"))
    two = PolynomialNARX(["y[k-1]", "x1[k-1]", "x2[k-1]"], [0.5, 0.2, 0.1])
    two.save(root / "two_inputs.json")
    rng = np.random.default_rng(0)
    t = np.arange(400) / 800.0
    u = 5 * np.sin(2 * np.pi * 2 * t) + 0.1 * rng.standard_normal(t.size)
    y = paper_model().free_run(u[:, None], [0.0])
    save_columns(root / "data.csv", {"u": u, "y": y}, fs=800.0)
    save_columns(root / "ref.csv", {"r": 1 + 0.5 * np.sin(2 * np.pi * t)}, fs=800.0)
    save_columns(root / "huge_ref.csv", {"r": np.full(50, 1e308)}, fs=800.0)
    tf = TransferFunction([0.5], [1.0, 1.2, 0.5], time_unit="samples")
    tf.save(root / "tf.json")
    PIDGains(0.3, 0.6, time_unit="samples").save(root / "gains.json")
    return root


MODEL_COMMANDS = {
    "simulate": lambda d, m: ["simulate", m, d / "data.csv", "--input", "u", "-q"],
    "analyze": lambda d, m: ["analyze", m, "--x-range", "-1", "1", "--points", "11",
                             "--period", "50", "-q"],
    "invert": lambda d, m: ["invert", m, "-q"],
    "compensate": lambda d, m: ["compensate", m, d / "ref.csv", "--column", "r", "-o",
                                d / "u.csv", "-q"],
    "loop": lambda d, m: ["loop", "--model", m, "--duration", "0.05", "-q"],
}


@pytest.mark.parametrize("command", list(MODEL_COMMANDS))
def test_bad_model_files_exit_2_with_one_line(d, capsys, command):
    names = [*BAD_MODELS, *RAW_MODELS]
    for name in names:
        path = d / f"bad_{name.replace(' ', '_')}.json"
        rc, _, err = run(capsys, *MODEL_COMMANDS[command](d, path))
        check(rc, err, "err")
        assert str(path) in err or "model" in err, (name, err)
    rc, _, err = run(capsys, *MODEL_COMMANDS[command](d, d / "model.json"))
    check(rc, err, "ok")


def _raw_json(d: Path, name: str, data: object) -> Path:
    p = d / name
    p.write_text(dump(data))
    return p


def test_bad_tf_and_gains_files(d, capsys):
    tf = json.loads((d / "tf.json").read_text())
    gains = json.loads((d / "gains.json").read_text())

    def with_(base: dict, path: tuple, value: object) -> dict:
        out = copy.deepcopy(base)
        node = out
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
        return out

    bad_tf = {
        "tf schema true": with_(tf, ("schema_version",), True),
        "tf num text": with_(tf, ("transfer_function", "num"), "abc"),
        "tf num Infinity": with_(tf, ("transfer_function", "num"), ["@INF@"]),
        "tf den huge": with_(tf, ("transfer_function", "den"), ["@HUGE@", 1]),
        "tf deep": "@DEEP@",
        "tf is a gains file": gains,
        "tf bare list": [1, 2],
    }
    for name, data in bad_tf.items():
        rc, _, err = run(capsys, "tune", _raw_json(d, f"{name}.json", data), "-q")
        check(rc, err, "err")
    bad_gains = {
        "gains schema true": with_(gains, ("schema_version",), True),
        "gains version 2": with_(gains, ("schema_version",), 2),
        "gains kp text": with_(gains, ("gains", "kp"), "abc"),
        "gains kp Infinity": with_(gains, ("gains", "kp"), "@INF@"),
        "gains unknown field": with_(gains, ("gains", "kq"), 1.0),
        "gains time unit": with_(gains, ("gains", "time_unit"), "minutes"),
        "gains bare": gains["gains"],
        "gains deep": "@DEEP@",
        "gains is a tf file": tf,
    }
    for name, data in bad_gains.items():
        rc, _, err = run(capsys, "loop", "--gains", _raw_json(d, f"{name}.json", data),
                         "--duration", "0.05", "-q")
        check(rc, err, "err")
    rc, _, err = run(capsys, "tune", d / "tf.json", "-q")
    check(rc, err, "ok")


def test_import_sysidentpy_bad_archives(d, capsys):
    ok = {"final_model": np.array([[1001, 0], [2001, 0], [3001, 1001]]),
          "theta": np.array([0.3, 0.2, 0.1])}
    np.savez(d / "sip.npz", **ok)
    raw = (d / "sip.npz").read_bytes()
    cases = {
        "empty.npz": b"",
        "truncated.npz": raw[: len(raw) // 2],
    }
    for name, content in cases.items():
        (d / name).write_bytes(content)
    np.save(d / "single.npy", np.arange(3))
    os.replace(d / "single.npy", d / "single.npz")
    np.savez(d / "text_theta.npz", final_model=ok["final_model"], theta=np.array(["a"] * 3))
    np.savez(d / "complex_theta.npz", final_model=ok["final_model"], theta=ok["theta"] + 1j)
    np.savez(d / "codes_3d.npz", final_model=ok["final_model"][None], theta=ok["theta"])
    np.savez(d / "code_1e15.npz", final_model=np.array([[10**15 + 1]]), theta=np.array([1.0]))
    np.savez(d / "objects.npz", final_model=np.array([[1001]], dtype=object),
             theta=np.array([1.0]))
    (d / "codes.json").write_text('{"final_model": [["a"]], "theta": [1]}')
    (d / "ragged.json").write_text('{"final_model": [[1001], [1001, 2001]], "theta": [1, 2]}')
    out = d / "imported.json"
    for name in ("empty.npz", "truncated.npz", "single.npz", "text_theta.npz",
                 "complex_theta.npz", "codes_3d.npz", "code_1e15.npz", "objects.npz",
                 "codes.json", "ragged.json"):
        rc, _, err = run(capsys, "import-sysidentpy", d / name, "-o", out, "-q")
        check(rc, err, "err")
        assert "pickle" not in err, err
        assert not out.exists(), name
    for spec in ("0=sign(dx1)", "7=sign(dx1)", "2="):
        rc, _, err = run(capsys, "import-sysidentpy", d / "sip.npz", "--input-signals", spec,
                         "-o", out, "-q")
        check(rc, err, "err")
    rc, _, err = run(capsys, "import-sysidentpy", d / "sip.npz", "--input-signals",
                     "2=sign(dx1)", "-o", out, "-q")
    check(rc, err, "ok")
    model = PolynomialNARX.load(out)
    assert [str(t) for t in model.terms] == ["y[k-1]", "x1[k-1]", "y[k-1]*sign(dx1[k-1])"]


def test_option_values(d, capsys):
    m, ref, data = d / "model.json", d / "ref.csv", d / "data.csv"
    cases = [
        (["compensate", m, ref, "--column", "r", "--u-min", "-1e3", "--u-max", "1E3", "-o",
          d / "u.csv"], "ok"),
        (["compensate", m, ref, "--column", "r", "--fs", "-inf", "-o", d / "u.csv"], "err"),
        (["compensate", m, d / "huge_ref.csv", "--column", "r", "-o", d / "u_huge.csv"],
         "err"),
        (["analyze", m, "--x-range", "-1e308", "1e308"], "err"),
        (["analyze", m, "--x-range", "-2e0", "2e0", "--points", "11", "--period", "50"],
         "ok"),
        (["analyze", m, "--x-range", "-inf", "1"], "err"),
        (["tf-identify", data, "--input", "u", "--output", "y", "--order", "-1,0"], "err"),
        (["tf-identify", data, "--input", "u", "--output", "y", "--fs", "-inf"], "err"),
        (["identify", data, "--input", "u", "--output", "y", "--fs", "-1e3"], "err"),
        (["loop", "--sample-rate", "-inf", "--duration", "0.05"], "err"),
        (["loop", "--kp", "-1e-3", "--model", m, "--duration", "0.05"], "any"),
        (["loop", "--model", d / "two_inputs.json", "--duration", "0.05"], "err"),
        (["tune", d / "tf.json", "--wc", "1e308"], "err"),  # numpy overflow warnings held
        (["tune", d / "tf.json", "--wc", "-inf"], "err"),
        (["tune", d / "tf.json", "--pm", "nan"], "err"),
    ]
    for argv, expect in cases:
        rc, _, err = run(capsys, *argv, "-q")
        check(rc, err, expect)
        assert "expected one argument" not in err
        for internal in ("other_inputs", "y_hat:", ".tmp"):
            assert internal not in err, err
    assert not (d / "u_huge.csv").exists()
    # errors name the option the user typed, not the library argument behind it
    for argv, option in ((["tf-identify", data, "--input", "u", "--output", "y", "--order",
                           "-1,0"], "--order"),
                         (["tf-identify", data, "--input", "u", "--output", "y", "--delay",
                           "-1e9"], "--delay"),
                         (["identify", data, "--input", "u", "--output", "y", "--fs", "-inf"],
                          "--fs")):
        rc, _, err = run(capsys, *argv, "-q")
        check(rc, err, "err")
        assert f"error: {option}:" in err, err
    u = np.loadtxt(d / "u.csv", delimiter=",", skiprows=2)
    assert np.all(np.isfinite(u))


def test_input_names_cannot_become_spreadsheet_formulas(d, capsys):
    model = valid_model_dict()
    model["metadata"]["inputs"] = ["=HYPERLINK(\"http://x\")"]
    p = _raw_json(d, "formula.json", model)
    rc, _, err = run(capsys, "compensate", p, d / "ref.csv", "--column", "r", "-o",
                     d / "formula.csv", "-q")
    check(rc, err, "ok")
    header = (d / "formula.csv").read_text().splitlines()[1]
    cells = header.split(",")
    assert any(c.strip('"').startswith("'=") for c in cells), header
    assert not any(c.strip('"').startswith(("=", "+", "-", "@")) for c in cells), header


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX special files")
def test_special_output_files_are_never_replaced(d, capsys):
    from hystnarx import _fileio

    m, data = d / "model.json", d / "data.csv"
    sim = ["simulate", m, data, "--input", "u", "-q", "-o"]
    # /dev/full: a character device, written in place (and full): exit 2, still a device.
    # Checked first through the classifier, so that a regression cannot replace it here.
    if Path("/dev/full").exists():
        assert _fileio._existing_kind(Path("/dev/full"), "-o") == "stream"
        rc, _, err = run(capsys, *sim, "/dev/full")
        check(rc, err, "err")
        assert "/dev/full: No space left on device" in err, err
        assert stat.S_ISCHR(os.stat("/dev/full").st_mode)
    # a socket: refused, left alone
    sock_path = d / "out.sock"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(sock_path))
        rc, _, err = run(capsys, *sim, sock_path)
        check(rc, err, "err")
        assert "special file" in err
        assert stat.S_ISSOCK(os.stat(sock_path).st_mode)
    # a pipe: written in place
    fifo = d / "out.fifo"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    rc, _, err = run(capsys, *sim, fifo)
    reader.join(timeout=30)
    check(rc, err, "ok")
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert b"y_sim" in got[0]
    # a symbolic link: the file it points to is replaced, the link kept
    target = d / "real.csv"
    target.write_text("old")
    link = d / "link.csv"
    link.symlink_to(target)
    rc, _, err = run(capsys, *sim, link)
    check(rc, err, "ok")
    assert link.is_symlink() and "y_sim" in target.read_text()
    assert not [p for p in d.iterdir() if p.name.endswith(".tmp")]


def test_reproduce_refuses_a_folder_that_is_not_a_report(d, capsys, monkeypatch):
    mine = d / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    monkeypatch.chdir(d)
    for out in (mine, ".", d / "data.csv"):
        rc, _, err = run(capsys, "reproduce", "--quick", "--out", out, "-q")
        check(rc, err, "err")
    rc, _, err = run(capsys, "reproduce", "--quick", "--preset", "nonsense", "--out",
                     d / "new", "-q")
    check(rc, err, "err")
    assert (mine / "thesis.tex").read_text() == "precious"


@pytest.mark.parametrize("command, seed", [("simulate", 0), ("simulate", 1), ("simulate", 2),
                                           ("compensate", 3), ("analyze", 4), ("invert", 5)])
def test_random_model_mutations(d, capsys, command, seed):
    """Seeded random mutations of a valid model file: exit 0 with a right result, or 2."""
    rng = np.random.default_rng(seed)
    pool = ["abc", "", [1, 2], {}, None, True, False, -1, 0, 0.5, 1e308, 1e9, "@INF@",
            "@NAN@", "@BIG@", "@HUGE@", [[[]]], "y[k-1]", "x9[k-1]", "@DEEP@"]
    paths = [("format",), ("schema_version",), ("n_inputs",), ("terms",), ("terms", 0),
             ("terms", 1, "term"), ("terms", 2, "coefficient"), ("terms", 3, "err"),
             ("metadata",), ("metadata", "inputs"), ("metadata", "output_scale"),
             ("metadata", "input_range"), ("metadata", "fs")]
    statuses = []
    for i in range(20):
        data = valid_model_dict()
        for _ in range(int(rng.integers(1, 3))):
            path = paths[int(rng.integers(len(paths)))]
            node = data
            try:
                for k in path[:-1]:
                    node = node[k]
                node[path[-1]] = copy.deepcopy(pool[int(rng.integers(len(pool)))])
            except (KeyError, IndexError, TypeError):
                pass
        p = d / f"mut_{seed}_{i}.json"
        p.write_text(dump(data))
        argv = MODEL_COMMANDS[command](d, p)
        if command == "simulate":
            argv += ["--json"]
        rc, out, err = run(capsys, *argv)
        check(rc, err, "any")
        statuses.append(rc)
        if rc == 0 and command == "simulate":
            res = json.loads(out)
            assert res["y_sim_max"] is not None and np.isfinite(res["y_sim_max"])
        if rc == 0 and command == "compensate":
            u = np.loadtxt(d / "u.csv", delimiter=",", skiprows=2)
            assert u.shape[0] == 400 and np.all(np.isfinite(u))
    assert 0 in statuses and 2 in statuses, statuses  # both paths exercised


def run_cli(*args: object, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hystnarx", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=120)


def test_real_exit_statuses(d):
    cases = [
        (["simulate", "bad_nested_100k_deep.json", "data.csv", "--input", "u"], 2),
        (["invert", "bad_schema_version_true.json"], 2),
        (["import-sysidentpy", "empty.npz", "-o", "x.json"], 2),
        (["compensate", "model.json", "ref.csv", "--column", "r", "--u-min", "-1e3", "-o",
          "/dev/full"], 2),
        (["invert", "model.json", "--precision", "3"], 0),
    ]
    if not (d / "empty.npz").exists():
        (d / "empty.npz").write_bytes(b"")
    for argv, status in cases:
        proc = run_cli(*argv, "-q", cwd=d)
        check(proc.returncode, proc.stderr, "ok" if status == 0 else "err")


def test_messages_speak_the_users_language(d, capsys):
    import pickle

    from hystnarx.cli._base import _describe
    from hystnarx.errors import DataFileError, InputError

    with open(d / "pickled.npz", "wb") as fh:
        pickle.dump({"u": [1.0, 2.0]}, fh)
    rc, _, err = run(capsys, "simulate", d / "model.json", d / "pickled.npz", "--input", "u",
                     "-q")
    check(rc, err, "err")
    assert "unsafely" not in err and "pickle.load" not in err and "allow_pickle" not in err
    numpy_advice = DataFileError("x.npz: This file contains pickled (object) data. If you "
                                 "trust the file you can load it unsafely using the "
                                 "`allow_pickle=` keyword argument or `pickle.load()`.")
    assert "unsafely" not in _describe(numpy_advice)
    assert _describe(OSError(28, "No space left on device", "/a/.out.csv.k2j3h4_a.tmp")) == \
        "/a/out.csv: No space left on device"
    assert _describe(InputError("y_hat", "contains NaN at sample 3")) == \
        "the simulated output: contains NaN at sample 3"
    assert not _describe(InputError("v", "contains NaN")).startswith("v:")


def test_plants_lists_every_builtin_plant_and_presets_come_from_one_table(capsys):
    from hystnarx.plants import available_plants
    from hystnarx.plants.presets import PRESETS

    rc, out, err = run(capsys, "plants", "--json")
    check(rc, err, "ok")
    names = {row["name"] for row in json.loads(out)["plants"]}
    assert set(available_plants()) <= names
    assert {"prandtl-ishlinskii", "bouc-wen-actuator", "backlash"} <= names
    assert {f"circuit:{p}" for p in PRESETS} <= names
    code = ("import sys; from hystnarx.cli import build_parser; build_parser(); "
            "print('numba' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.strip() == "False", proc.stderr
