"""Tests of hystnarx.data: reading and writing users' measurement files."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from hystnarx.data import Record, load_record, load_signals, save_columns
from hystnarx.errors import DataFileError, InputError

BOUCWEN = Path(__file__).resolve().parents[2] / "shared" / "data" / "boucwen"


def fails(exc_type, path, *fragments, call, **kwargs):
    """Assert ``call(path, **kwargs)`` raises a one-line ``exc_type`` naming the file."""
    with pytest.raises(exc_type) as info:
        call(path, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    if exc_type is DataFileError:
        assert message.startswith(str(path))
    for fragment in fragments:
        assert fragment in message, message
    return message


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture
def signals():
    rng = np.random.default_rng(8)
    return rng.standard_normal(50), rng.standard_normal(50) * 1e-5 + 3.0


# --------------------------------------------------------------------------- round trips


def test_csv_with_header_round_trip_is_exact(tmp_path, signals):
    u, y = signals
    path = save_columns(tmp_path / "io.csv", {"u (V)": u, "y, out": y}, fs=800.0)
    record = load_record(path)
    assert record.names == ["u (V)", "y, out"]
    assert record.fs == 800.0
    assert record.n_samples == 50
    np.testing.assert_array_equal(record.column("u (V)"), u)
    np.testing.assert_array_equal(record.column(1), y)
    assert record.line_numbers[0] == 3  # after the "# fs" comment and the header


def test_csv_without_header_names_columns_by_index(tmp_path):
    path = write(tmp_path / "raw.csv", "1,10\n2,20\n# a comment\n\n3,30\n")
    record = load_record(path)
    assert record.names == ["col0", "col1"]
    assert record.fs is None
    np.testing.assert_array_equal(record.column("1"), [10, 20, 30])
    np.testing.assert_array_equal(record.column(0), [1, 2, 3])
    np.testing.assert_array_equal(record.line_numbers, [1, 2, 5])
    (second,) = load_signals(path, [1])
    np.testing.assert_array_equal(second, [10, 20, 30])


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("semi.csv", "t;u;y\n0;1.5;-2\n0.5;2.5;-3e-1\n1;3;4\n"),
        ("comma_decimal.csv", "t;u;y\n0;1,5;-2\n0,5;2,5;-3e-1\n1;3;4\n"),
        ("tabs.tsv", "t\tu\ty\n0\t1.5\t-2\n0.5\t2.5\t-3e-1\n1\t3\t4\n"),
        ("no_header.csv", "0;1,5;-2\n0,5;2,5;-3e-1\n1;3;4\n"),
        ("spaces.txt", "t   u  y\n0 1.5   -2\n 0.5 2.5 -3e-1\n1 3 4\n"),
        ("quoted.csv", '"t","u","y"\n0,1.5,-2\n0.5,2.5,-3e-1\n1,3,4\n'),
    ],
)
def test_delimiters_are_detected(tmp_path, name, text):
    record = load_record(write(tmp_path / name, text), time_column=0)
    assert record.names == (["col1", "col2"] if text[0].isdigit() else ["u", "y"])
    assert record.fs == pytest.approx(2.0)
    np.testing.assert_array_equal(record.time, [0, 0.5, 1])
    np.testing.assert_array_equal(record.column(0), [1.5, 2.5, 3])
    np.testing.assert_array_equal(record.column(1), [-2, -0.3, 4])


def test_explicit_delimiter_and_column_selection(tmp_path):
    path = write(tmp_path / "d.txt", "a;b|c\n1;2|3\n")
    # Read with ";" the second field is "2|3", which is not a number.
    with pytest.raises(DataFileError, match=r"line 2, column 'b\|c': cannot read '2\|3'"):
        load_record(path, delimiter=";", columns=["b|c"])
    record = load_record(path, delimiter=";", columns=[0])
    assert record.names == ["a"]
    fails(InputError, path, "delimiter", call=load_record, delimiter="|")


def test_columns_are_kept_in_the_asked_order(tmp_path):
    path = write(tmp_path / "o.csv", "t,a,b\n0,1,2\n1,3,4\n")
    record = load_record(path, columns=["b", 1], time_column=0)
    assert record.names == ["b", "a"]
    assert record.select("a").names == ["a"]
    assert record.select(0).names == ["b"]
    with pytest.raises(InputError, match="twice"):
        load_record(path, columns=["a", 1])


def test_npz_round_trip_with_declared_fs(tmp_path, signals):
    u, y = signals
    path = tmp_path / "rig.npz"
    np.savez(path, u=u, y=y.reshape(-1, 1), fs=750.0, notes=np.array("rig 3"))
    record = load_record(path)
    assert record.names == ["u", "y"]  # the scalar fs and the text are not signals
    assert record.fs == 750.0
    np.testing.assert_array_equal(record.column("y"), y)
    u2, _ = load_signals(path, ["u", "y"])
    np.testing.assert_array_equal(u2, u)
    assert not u2.flags.writeable


def test_mat_v5_round_trip_squeezes_row_and_column_vectors(tmp_path, signals):
    u, y = signals
    path = tmp_path / "rig.mat"
    scipy.io.savemat(
        path, {"u": u.reshape(1, -1), "y": y.reshape(-1, 1), "Fs": 800.0, "label": "rig"}
    )
    record = load_record(path)
    assert record.names == ["u", "y"]
    assert record.fs == 800.0
    np.testing.assert_array_equal(record.column("u"), u)
    np.testing.assert_array_equal(record.column("y"), y)


def test_mat_v5_time_variable_gives_fs(tmp_path):
    t = np.arange(100) / 800.0
    path = tmp_path / "t.mat"
    scipy.io.savemat(path, {"t": t, "x": np.sin(t)})
    record = load_record(path, time_column="t", variables=["x"])
    assert record.names == ["x"]
    assert record.fs == pytest.approx(800.0, rel=1e-12)


def _write_mat73(path: Path, variables: dict) -> None:
    """A file laid out as MATLAB writes v7.3: 512-byte header, transposed datasets."""
    h5py = pytest.importorskip("h5py")
    with h5py.File(path, "w", userblock_size=512) as fh:
        for name, value in variables.items():
            if isinstance(value, str):
                ds = fh.create_dataset(
                    name,
                    data=np.frombuffer(value.encode(), np.uint8).astype(np.uint16).reshape(-1, 1),
                )
                ds.attrs["MATLAB_class"] = np.bytes_("char")
            else:
                ds = fh.create_dataset(name, data=np.atleast_2d(value).T)
                ds.attrs["MATLAB_class"] = np.bytes_("double")
        fh.create_group("#refs#")
    with open(path, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: test HDF5 schema 1.00 .")


def test_mat_v73_round_trip(tmp_path, signals):
    u, y = signals
    path = tmp_path / "big.mat"
    _write_mat73(path, {"u": u, "y": y, "fs": 800.0, "label": "rig"})
    record = load_record(path)
    assert record.names == ["u", "y"]
    assert record.fs == 800.0
    np.testing.assert_array_equal(record.column("u"), u)
    np.testing.assert_array_equal(record.column("y"), y)
    fails(
        DataFileError, path, "variable 'label'", "not numeric", call=load_record, variables="label"
    )
    fails(DataFileError, path, "no variable 'v'", "'u', 'y'", call=load_record, variables="v")


def test_mat_v73_without_h5py_says_how_to_install(tmp_path, signals, monkeypatch):
    path = tmp_path / "big.mat"
    _write_mat73(path, {"u": signals[0]})
    monkeypatch.setitem(sys.modules, "h5py", None)  # makes "import h5py" fail
    fails(DataFileError, path, "v7.3", "pip install hystnarx[mat73]", call=load_record)


def test_time_column_gives_fs_and_record_to_csv_round_trips(tmp_path):
    t = 1.0 + np.arange(200) / 800.0
    path = save_columns(tmp_path / "t.csv", {"time": t, "u": np.cos(t)})
    record = load_record(path, time_column="time")
    assert record.fs == pytest.approx(800.0, rel=1e-9)
    assert load_record(path, time_column="time", fs=800.2).fs == 800.2  # within 1 %
    out = record.to_csv(tmp_path / "again.csv")
    again = load_record(out, time_column=0)
    np.testing.assert_array_equal(again.time, t)
    np.testing.assert_array_equal(again.column("u"), record.column("u"))
    assert again.fs == record.fs  # also declared by the "# fs" comment, and consistent


def test_boucwen_benchmark_file_reads():
    path = BOUCWEN / "uest_multisine.mat"
    if not path.exists():
        pytest.skip("shared Bouc-Wen data absent")
    (u,) = load_signals(path, "u", fs=750.0)
    assert u.shape == (32768,)
    assert 40 < np.sqrt(np.mean(u**2)) < 60  # RMS 50 N per the benchmark's description


# ----------------------------------------------------------------------------- bad input


def test_missing_file_and_folder(tmp_path):
    fails(DataFileError, tmp_path / "nope.csv", "no such file", call=load_record)
    fails(DataFileError, tmp_path, "is a folder", call=load_record)
    folder = tmp_path / "looks.csv"
    folder.mkdir()
    fails(DataFileError, folder, "is a folder", call=load_signals, names="u")


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("", "is empty"),
        ("\n  \n", "is empty"),
        ("# only\n# comments\n", "no data"),
        ("u,y\n", "header but no data rows"),
    ],
)
def test_empty_files(tmp_path, text, fragment):
    fails(DataFileError, write(tmp_path / "e.csv", text), fragment, call=load_record)


def test_empty_binary_files(tmp_path):
    for name in ("e.npz", "e.mat"):
        (tmp_path / name).write_bytes(b"")
        fails(DataFileError, tmp_path / name, "is empty", call=load_record)


def test_non_numeric_cell_names_line_and_column(tmp_path):
    path = write(tmp_path / "n.csv", "# header follows\nu,y\n1,2\n3,abc\n")
    fails(DataFileError, path, "line 4", "column 'y'", "'abc'", call=load_record)
    # A bad cell in a column that is not asked for does not matter.
    np.testing.assert_array_equal(load_record(path, columns="u").column("u"), [1, 3])


def test_ragged_row(tmp_path):
    path = write(tmp_path / "r.csv", "u,y\n1,2\n3\n")
    fails(DataFileError, path, "line 3 has 1 fields but the header has 2", call=load_record)


def test_missing_column_lists_available(tmp_path):
    path = write(tmp_path / "m.csv", "u,y\n1,2\n")
    fails(DataFileError, path, "no column 'x'", "'u', 'y'", call=load_record, columns="x")
    fails(DataFileError, path, "no column 5", call=load_signals, names=[5])
    record = load_record(path)
    with pytest.raises(DataFileError, match=r"no column 'z' \(available: 'u', 'y'\)"):
        record.column("z")


def test_nan_and_empty_rows_are_reported_with_line(tmp_path):
    path = write(tmp_path / "nan.csv", "u,y\n1,2\n3,NaN\n")
    fails(
        DataFileError, path, "column 'y'", "line 3 (sample 1)", call=load_signals, names=["u", "y"]
    )
    (u,) = load_signals(path, "u")  # the NaN is in a column not asked for
    np.testing.assert_array_equal(u, [1, 3])
    path = write(tmp_path / "gap.csv", "u,y\n1,2\n,4\n5,inf\n")
    fails(
        DataFileError,
        path,
        "column 'u'",
        "empty cell or NaN at line 3",
        call=load_signals,
        names=["y", "u"],
    )
    fails(DataFileError, path, "infinite value at line 4", call=load_signals, names="y")
    record = load_record(path)  # load_record itself keeps gaps as NaN
    assert np.isnan(record.column("u")[1])


def test_nan_in_mat_reports_sample(tmp_path):
    path = tmp_path / "nan.mat"
    scipy.io.savemat(path, {"u": np.array([1.0, np.nan, 3.0])})
    fails(DataFileError, path, "column 'u' has NaN at sample 1", call=load_signals, names="u")


def test_mismatched_lengths(tmp_path):
    npz = tmp_path / "m.npz"
    np.savez(npz, u=np.zeros(10), y=np.zeros(9))
    fails(DataFileError, npz, "different lengths", "u: 10, y: 9", call=load_record)
    mat = tmp_path / "m.mat"
    scipy.io.savemat(mat, {"u": np.zeros(10), "y": np.zeros(9)})
    fails(DataFileError, mat, "different lengths", call=load_signals, names=["u", "y"])
    (u,) = load_signals(mat, "u")
    assert u.size == 10


def test_mat_without_the_named_variable_lists_available(tmp_path):
    path = tmp_path / "v.mat"
    scipy.io.savemat(path, {"uval": np.zeros(5), "yval": np.ones(5)})
    fails(DataFileError, path, "no variable 'u'", "'uval', 'yval'", call=load_signals, names=["u"])


def test_mat_matrix_struct_and_text_are_refused_when_asked(tmp_path):
    path = tmp_path / "s.mat"
    scipy.io.savemat(path, {"data": np.zeros((20, 2)), "s": {"a": 1.0}, "label": "rig"})
    fails(DataFileError, path, "no numeric vector", call=load_record)
    fails(DataFileError, path, "'data' has shape (20, 2)", call=load_record, variables="data")
    fails(DataFileError, path, "'s' is not numeric (a struct)", call=load_record, variables="s")
    fails(DataFileError, path, "'label' is not numeric (text)", call=load_record, columns=2)


def test_corrupt_binary_files(tmp_path):
    for name in ("c.npz", "c.mat"):
        (tmp_path / name).write_bytes(b"not really a binary file at all\n" * 10)
        fails(DataFileError, tmp_path / name, "is not a readable", call=load_record)
    np.save(tmp_path / "one.npy", np.zeros(3))
    (tmp_path / "one.npy").rename(tmp_path / "one.npz")
    fails(DataFileError, tmp_path / "one.npz", "single .npy array", call=load_record)
    (tmp_path / "bin.csv").write_bytes(b"PK\x03\x04\x00\x00binary")
    fails(DataFileError, tmp_path / "bin.csv", "binary file", call=load_record)


def test_unsupported_extension(tmp_path):
    path = write(tmp_path / "data.xlsx", "u\n1\n")
    fails(DataFileError, path, "unsupported file type '.xlsx'", ".csv", call=load_record)
    fails(DataFileError, write(tmp_path / "noext", "1\n"), "(no extension)", call=load_record)


def test_time_column_problems(tmp_path):
    path = write(tmp_path / "t.csv", "t,u\n0,1\n0.1,2\n0.2,3\n0.3,4\n")
    message = fails(
        DataFileError, path, "inconsistent sample rates", call=load_record, time_column="t", fs=20.0
    )
    assert "fs=20 Hz" in message and "implies 10 Hz" in message
    path = write(tmp_path / "back.csv", "t,u\n0,1\n0.1,2\n0.1,3\n0.3,4\n")
    fails(
        DataFileError, path, "not strictly increasing at line 4", call=load_record, time_column="t"
    )
    path = write(tmp_path / "jitter.csv", "t,u\n0,1\n0.1,2\n0.25,3\n0.35,4\n")
    fails(DataFileError, path, "not uniformly sampled", "line 4", call=load_record, time_column=0)
    path = write(tmp_path / "one.csv", "t,u\n0,1\n")
    fails(DataFileError, path, "at least 2 samples", call=load_record, time_column="t")
    path = write(tmp_path / "only.csv", "t\n0\n1\n")
    fails(
        DataFileError, path, "no column besides the time column", call=load_record, time_column="t"
    )


def test_declared_fs_must_agree_with_the_given_one(tmp_path):
    path = save_columns(tmp_path / "fs.csv", {"u": [1.0, 2.0]}, fs=800)
    assert load_record(path, fs=800).fs == 800
    fails(
        DataFileError,
        path,
        "fs=1000 Hz was given but the file declares fs = 800 Hz",
        call=load_record,
        fs=1000,
    )


def test_bad_arguments(tmp_path):
    path = write(tmp_path / "a.csv", "u\n1\n2\n")
    fails(InputError, path, "fs:", call=load_record, fs=-1.0)
    fails(InputError, path, "variables:", call=load_record, variables="u")
    fails(InputError, path, "min_length:", call=load_signals, names="u", min_length=0)
    fails(
        DataFileError, path, "has 2 samples; at least 3", call=load_signals, names="u", min_length=3
    )
    mat = tmp_path / "a.mat"
    scipy.io.savemat(mat, {"u": np.zeros(3)})
    fails(InputError, mat, "delimiter:", call=load_record, delimiter=",")
    fails(
        InputError, mat, "either columns or variables", call=load_record, columns="u", variables="u"
    )


# ------------------------------------------------------------------------------- writing


def test_save_columns_refuses_bad_output(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        save_columns(tmp_path / "missing" / "out.csv", {"u": [1.0]})
    with pytest.raises(InputError, match="is a folder"):
        save_columns(tmp_path, {"u": [1.0]})
    with pytest.raises(InputError, match="NaN at sample 1"):
        save_columns(tmp_path / "nan.csv", {"u": [1.0, np.nan]})
    with pytest.raises(InputError, match="lengths differ"):
        save_columns(tmp_path / "len.csv", {"u": [1.0, 2.0], "y": [1.0]})
    with pytest.raises(InputError, match="would not read back"):
        save_columns(tmp_path / "num.csv", {"1": [1.0]})
    with pytest.raises(InputError, match="at least one"):
        save_columns(tmp_path / "none.csv", {})
    assert list(tmp_path.iterdir()) == []  # nothing half-written


def test_save_columns_replaces_atomically(tmp_path):
    path = save_columns(tmp_path / "x.csv", {"u": [1.0, 2.0]})
    with pytest.raises(InputError):
        save_columns(path, {"u": [1.0, np.inf]})
    np.testing.assert_array_equal(load_record(path).column("u"), [1.0, 2.0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.csv"]


def test_record_is_immutable_and_validated():
    record = Record({"u": [1.0, 2.0]}, fs=10)
    with pytest.raises(ValueError, match="read-only"):
        record.column("u")[0] = 5.0
    with pytest.raises(TypeError):
        record.columns["v"] = np.zeros(2)
    with pytest.raises(InputError, match="lengths differ"):
        Record({"u": [1.0, 2.0], "y": [1.0]})
    with pytest.raises(InputError, match="time"):
        Record({"u": [1.0, 2.0]}, time=[0.0])
    with pytest.raises(InputError, match="fs"):
        Record({"u": [1.0]}, fs=0)
    assert "n_samples=2" in repr(record)


def test_empty_mat_variable_and_record_to_missing_folder(tmp_path):
    path = tmp_path / "e.mat"
    scipy.io.savemat(path, {"u": np.zeros(0), "y": np.ones(3)})
    assert load_record(path).names == ["y"]  # an empty placeholder is not a signal
    fails(DataFileError, path, "has no samples", "'u' is empty", call=load_signals, names="u")
    record = load_record(path)
    with pytest.raises(InputError, match="does not exist"):
        record.to_csv(tmp_path / "missing" / "out.csv")


def test_non_utf8_and_utf16_text(tmp_path):
    path = tmp_path / "latin.csv"
    path.write_bytes("Spannung (µV);Strom\n1,5;2\n".encode("cp1252"))
    assert load_record(path).names == ["Spannung (µV)", "Strom"]
    path = tmp_path / "utf16.txt"
    path.write_bytes("u\ty\n1\t2\n".encode("utf-16"))
    np.testing.assert_array_equal(load_record(path).column("y"), [2.0])
