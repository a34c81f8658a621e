"""Measurement files (`sopi.io`): CSV with a header v, y[, t] and an optional `# fs = ...`
line, NPZ and MATLAB .mat; round trips, tolerant headers, and clear errors."""

import csv
import zipfile

import numpy as np
import pytest

from sopi import io
from sopi.io import Measurement

N = 257


@pytest.fixture
def data():
    rng = np.random.default_rng(2024)
    v = 50.0 + 40.0 * rng.standard_normal(N) / 3.0  # full-precision floats
    y = 1.0e-3 * rng.standard_normal(N) + v * 1.06
    # a 10 kHz clock with full-precision times a little off the grid (a DAQ's jitter)
    t = 0.25 + (np.arange(N) + rng.uniform(-0.01, 0.01, N)) * 1e-4
    return v, y, t


def write_text(path, text):
    path.write_text(text, encoding="utf-8", newline="")
    return path


def assert_same(a, b):
    for name in ("v", "y", "t"):
        x, z = getattr(a, name), getattr(b, name)
        assert (x is None) == (z is None), name
        if x is not None:
            assert x.dtype == np.float64
            assert np.array_equal(x, z), name
    if b.fs is None and b.t is not None:
        # read back, the rate is the t column's: the line through its end points
        assert a.fs == (len(b.t) - 1) / (b.t[-1] - b.t[0])
    else:
        assert a.fs == b.fs


# -- round trips ------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".csv", ".txt", ".tsv", ".dat", ".npz", ".mat"])
@pytest.mark.parametrize("columns", ["v,y,t", "v,y,fs", "y", "y,fs", "v"])
def test_round_trip_keeps_the_data_exactly(tmp_path, data, suffix, columns):
    v, y, t = data
    names = columns.split(",")
    m = Measurement(
        v if "v" in names else None,
        y if "y" in names else None,
        fs=12_345.678 if "fs" in names else None,
        t=t if "t" in names else None,
    )
    path = tmp_path / f"m{suffix}"
    io.write(path, m)
    back = io.read(path)
    assert_same(back, m)
    assert len(back) == N


def test_csv_layout_is_plain_csv(tmp_path, data):
    """The written CSV is readable without sopi: a `# fs = ...` line, a header naming the
    columns, then repr floats."""
    v, y, _ = data
    path = tmp_path / "m.csv"
    io.write(path, Measurement(v, y, fs=5000.0))
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("#") and "fs" in lines[0] and "5000" in lines[0]
    rows = list(csv.reader(lines[1:]))
    assert [h.strip() for h in rows[0]] == ["v", "y"]
    table = np.array([[float(c) for c in r] for r in rows[1:]])
    assert np.array_equal(table[:, 0], v)
    assert np.array_equal(table[:, 1], y)
    loaded = np.loadtxt(path, delimiter=",", skiprows=2)
    assert np.array_equal(loaded, np.column_stack([v, y]))


def test_a_sample_rate_that_disagrees_with_t_is_refused_as_read_refuses_it():
    # fs = 10 Hz beside t sampled at 1 kHz had been taken, fs winning silently
    t = np.arange(100) / 1000.0
    with pytest.raises(ValueError, match="fs = 10 Hz disagrees with the t column"):
        Measurement(np.zeros(100), np.zeros(100), fs=10.0, t=t)
    assert Measurement(np.zeros(100), np.zeros(100), fs=1000.0, t=t).sample_rate == 1000.0


def test_write_rejects_an_unknown_suffix(tmp_path, data):
    v, y, _ = data
    with pytest.raises(ValueError, match="unknown file type"):
        io.write(tmp_path / "m.xlsx", Measurement(v, y))


# -- tolerant reading ---------------------------------------------------------------------
def test_headers_with_units_are_accepted(tmp_path):
    path = write_text(
        tmp_path / "units.csv",
        "t [s], v [V] ,Y (um)\n0.0,1.5,2.25\n0.001,3.0,4.5\n0.002,4.5,6.75\n",
    )
    m = io.read(path)
    assert np.array_equal(m.t, [0.0, 0.001, 0.002])
    assert np.array_equal(m.v, [1.5, 3.0, 4.5])
    assert np.array_equal(m.y, [2.25, 4.5, 6.75])
    assert m.sample_rate == pytest.approx(1000.0, rel=1e-9)


def test_column_order_extra_columns_comments_and_blank_lines(tmp_path):
    path = write_text(
        tmp_path / "lab.csv",
        "# recorded on the bench\n# fs = 2500\n\ny,temperature,v\n2,21.5,1\n\n4,21.6,3\n",
    )
    m = io.read(path)
    assert np.array_equal(m.v, [1.0, 3.0])
    assert np.array_equal(m.y, [2.0, 4.0])
    assert m.t is None
    assert m.fs == 2500.0
    assert m.sample_rate == 2500.0
    assert np.array_equal(m.time, [0.0, 1 / 2500.0])


def test_windows_line_endings(tmp_path):
    m = io.read(write_text(tmp_path / "crlf.csv", "v,y\r\n1,2\r\n3,4\r\n"))
    assert np.array_equal(m.v, [1.0, 3.0])
    assert np.array_equal(m.y, [2.0, 4.0])


def test_a_byte_order_mark_does_not_hide_the_first_column(tmp_path):
    # Excel's "CSV UTF-8" starts with a byte-order mark
    m = io.read(write_text(tmp_path / "excel.csv", "\ufeffv,y\n1,2\n3,4\n"))
    assert m.v is not None and np.array_equal(m.v, [1.0, 3.0])


def test_a_desired_trajectory_has_only_y(tmp_path):
    m = io.read(write_text(tmp_path / "desired.csv", "# fs = 1000\ny\n50\n51.5\n53\n"))
    assert m.v is None
    assert np.array_equal(m.y, [50.0, 51.5, 53.0])
    assert m.fs == 1000.0
    m.require("y")
    with pytest.raises(ValueError, match="'v'"):
        m.require("v")
    with pytest.raises(ValueError, match="'v'"):
        m.require("y", "v")


def test_an_npz_with_only_y(tmp_path):
    path = tmp_path / "desired.npz"
    np.savez(path, y=np.arange(5.0), fs=np.float64(200.0))
    m = io.read(path)
    assert m.v is None and np.array_equal(m.y, np.arange(5.0)) and m.fs == 200.0


# -- Measurement itself -------------------------------------------------------------------
def test_sample_rate_from_t_fs_or_neither():
    t = np.arange(100) / 2500.0
    assert Measurement(np.ones(100), None, t=t).sample_rate == pytest.approx(2500.0, rel=1e-9)
    assert Measurement(np.ones(100), None, fs=300.0).sample_rate == 300.0
    m = Measurement(np.ones(4), np.ones(4))
    assert m.sample_rate is None
    assert np.array_equal(m.time, np.arange(4.0))
    # a jittered clock: the median spacing
    jitter = t + np.where(np.arange(100) % 2, 1e-6, 0.0)
    assert Measurement(None, np.ones(100), t=jitter).sample_rate == pytest.approx(2500.0, rel=0.01)


def test_measurement_checks_its_columns():
    with pytest.raises(ValueError, match="at least one"):
        Measurement(None, None)
    with pytest.raises(ValueError, match="length mismatch"):
        Measurement(np.ones(3), np.ones(4))
    with pytest.raises(ValueError, match="length mismatch"):
        Measurement(np.ones(3), np.ones(3), t=np.arange(4.0))
    with pytest.raises(ValueError, match="finite"):
        Measurement(np.array([1.0, np.nan]), np.ones(2))
    with pytest.raises(ValueError, match="increasing"):
        Measurement(np.ones(3), None, t=np.array([0.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="fs"):
        Measurement(np.ones(3), None, fs=0.0)
    with pytest.raises(ValueError, match="fs"):
        Measurement(np.ones(3), None, fs=-5.0)
    # columns become 1-D float64 arrays (lists too), or are refused naming the column
    m = Measurement([1, 2, 3], [0.5, 1.5, 2.5], fs=1000)
    assert m.v.dtype == np.float64 and m.y.dtype == np.float64 and isinstance(m.fs, float)
    for bad, err in (
        (np.array([1 + 2j, 2]), TypeError),
        (np.array([True, False]), TypeError),
        ("ab", TypeError),
        (np.ones((2, 2)), ValueError),
    ):
        with pytest.raises(err, match="v must"):
            Measurement(bad, np.ones(2))
    with pytest.raises(TypeError, match="fs"):
        Measurement(np.ones(3), None, fs="fast")


def test_a_measurement_of_lists_writes_and_reads_back(tmp_path):
    m = Measurement([1.0, 2.0, 4.0], [3.0, 4.0, 5.5], fs=100.0)
    io.write(tmp_path / "m.csv", m)
    back = io.read(tmp_path / "m.csv")
    assert np.array_equal(back.v, m.v) and np.array_equal(back.y, m.y) and back.fs == 100.0


# -- errors -------------------------------------------------------------------------------
def test_missing_file(tmp_path):
    with pytest.raises(ValueError, match="no such file") as e:
        io.read(tmp_path / "nothing.csv")
    assert "nothing.csv" in str(e.value)
    (tmp_path / "dir.csv").mkdir()  # it said "no such file" of what exists
    with pytest.raises(ValueError, match="dir.csv: not a regular file"):
        io.read(tmp_path / "dir.csv")


def test_unknown_suffix(tmp_path):
    path = write_text(tmp_path / "data.xlsx", "v,y\n1,2\n")
    with pytest.raises(ValueError, match="unknown file type") as e:
        io.read(path)
    assert ".xlsx" in str(e.value)


@pytest.mark.parametrize(
    "text, match",
    [
        ("a,b\n1,2\n", "header"),
        ("a;b\n1;2\n", "header"),
        ("", "empty"),
        ("# fs = 1000\n", "empty"),
        ("v,y\n1,2\n3,nan\n", "finite"),
        ("v,y\n1,2\n3,inf\n", "finite"),
        ("v,y\n1,2\n3,abc\n", "'abc' is not a number"),
        ("v,y\n1,2\n3\n", "not a number"),
        ("t,v,y\n0,1,2\n0,3,4\n", "increasing"),
        ("t,v,y\n1,1,2\n0,3,4\n", "increasing"),
        ("# fs = fast\nv,y\n1,2\n", "sample rate"),
        ("# fs = -10\nv,y\n1,2\n", "sample rate"),
    ],
    ids=[
        "no-v-or-y",
        "semicolons",
        "empty",
        "comment-only",
        "nan-cell",
        "inf-cell",
        "text-cell",
        "short-row",
        "repeated-t",
        "decreasing-t",
        "bad-fs",
        "negative-fs",
    ],
)
def test_bad_csv_is_a_value_error_naming_the_file(tmp_path, text, match):
    path = write_text(tmp_path / "bad.csv", text)
    with pytest.raises(ValueError, match=match) as e:
        io.read(path)
    assert "bad.csv" in str(e.value)


def test_bad_cell_message_names_line_and_column(tmp_path):
    path = write_text(tmp_path / "bad.csv", "v,y\n1,2\n3,4\n5,x7\n")
    with pytest.raises(ValueError) as e:
        io.read(path)
    msg = str(e.value)
    assert "line 4" in msg and "'y'" in msg and "x7" in msg


def test_a_row_longer_than_the_header_is_an_error(tmp_path):
    # decimal commas: "1,5,2,25" must not be read as v = 1, y = 5
    path = write_text(tmp_path / "ragged.csv", "v,y\n1,2\n1,5,2,25\n")
    with pytest.raises(ValueError, match="line 3 has 4 cells"):
        io.read(path)


def test_duplicate_columns_header_only_and_matrices_are_errors(tmp_path):
    with pytest.raises(ValueError, match="twice"):
        io.read(write_text(tmp_path / "dup.csv", "v,y,v\n1,2,3\n"))
    with pytest.raises(ValueError, match="no data rows"):
        io.read(write_text(tmp_path / "empty.csv", "v,y\n"))
    np.savez(tmp_path / "m.npz", v=np.ones((3, 2)), y=np.ones(6))
    with pytest.raises(ValueError, match="vector"):
        io.read(tmp_path / "m.npz")


def test_undecodable_csv(tmp_path):
    path = tmp_path / "binary.csv"
    path.write_bytes(b"\xff\xfe\x00\x81garbage\x80")
    with pytest.raises(ValueError, match="binary.csv"):
        io.read(path)


def test_length_mismatch_in_npz_and_mat(tmp_path):
    np.savez(tmp_path / "m.npz", v=np.arange(10.0), y=np.arange(9.0))
    with pytest.raises(ValueError, match="length mismatch"):
        io.read(tmp_path / "m.npz")
    from scipy.io import savemat

    savemat(tmp_path / "m.mat", {"v": np.arange(10.0), "y": np.arange(9.0)})
    with pytest.raises(ValueError, match="length mismatch"):
        io.read(tmp_path / "m.mat")


def test_npz_without_v_or_y_and_with_text(tmp_path):
    np.savez(tmp_path / "other.npz", a=np.arange(3.0), b=np.arange(3.0))
    with pytest.raises(ValueError, match="'v' or 'y'"):
        io.read(tmp_path / "other.npz")
    np.savez(tmp_path / "text.npz", v=np.array(["a", "b"]), y=np.arange(2.0))
    with pytest.raises(ValueError, match="not numeric"):
        io.read(tmp_path / "text.npz")
    np.savez(tmp_path / "nan.npz", v=np.array([1.0, np.nan]), y=np.arange(2.0))
    with pytest.raises(ValueError, match="finite"):
        io.read(tmp_path / "nan.npz")
    np.savez(tmp_path / "t.npz", v=np.ones(3), t=np.array([0.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match="increasing"):
        io.read(tmp_path / "t.npz")


def test_corrupt_npz(tmp_path, data):
    v, y, _ = data
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a zip archive" * 10)
    with pytest.raises(ValueError, match="NPZ"):
        io.read(garbage)
    good = tmp_path / "good.npz"
    np.savez(good, v=v, y=y)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ValueError, match="NPZ"):
        io.read(truncated)
    # a valid zip whose member is no array (numpy hands back its raw bytes)
    weird = tmp_path / "weird.npz"
    with zipfile.ZipFile(weird, "w") as z:
        z.writestr("v.npy", b"not an npy header")
    with pytest.raises(ValueError, match="weird.npz"):
        io.read(weird)


def test_corrupt_mat(tmp_path, data):
    garbage = tmp_path / "garbage.mat"
    garbage.write_bytes(b"MATLAB? no." * 40)
    with pytest.raises(ValueError, match="MATLAB"):
        io.read(garbage)
    v, y, _ = data
    good = tmp_path / "good.mat"
    io.write(good, Measurement(v, y, fs=100.0))
    truncated = tmp_path / "truncated.mat"
    truncated.write_bytes(good.read_bytes()[:300])
    with pytest.raises(ValueError, match="MATLAB"):
        io.read(truncated)
