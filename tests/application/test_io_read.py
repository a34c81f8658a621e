"""`sopi.io.read` on measurement files as instruments and tools write them: columns by name
(recognised names, any case, units stripped) or index, every delimiter, headerless
files, the sample rate from a t column or given, and errors that name the file. Every
file is written here as text, not by sopi.io, and every expected value is the number
written."""

import numpy as np
import pytest
from scipy.io import savemat

import sopi
from sopi import io
from sopi.cli import main

rng = np.random.default_rng(7)
V = 50.0 + 40.0 * rng.standard_normal(40) / 3.0  # full-precision floats
Y = 1.06 * V + 1e-3 * rng.standard_normal(40)
FS = 2500.0
T = np.arange(40) / FS


def write(path, header, columns, sep=",", comments=(), encoding="utf-8"):
    """A text file: comment lines, a header (a list of names, or None), repr floats."""
    lines = [f"# {c}" for c in comments]
    if header is not None:
        lines.append(sep.join(header))
    lines += [sep.join(repr(float(x)) for x in row) for row in zip(*columns, strict=True)]
    path.write_bytes(("\n".join(lines) + "\n").encode(encoding))
    return path


def same(a, b):
    return a is not None and np.array_equal(a, b)


# -- names, units, delimiters --------------------------------------------------------------
@pytest.mark.parametrize(
    "header, roles",
    [
        (["V", "Y"], "vy"),
        (["Voltage [V]", "Displacement [um]"], "vy"),
        (["input (V)", "output (nm)"], "vy"),
        (["U", "X"], "vy"),
        (["position (um)", "voltage (V)"], "yv"),
        (["Time (s)", "voltage [V]", "POSITION [um]"], "tvy"),
        (["t", "temperature", "u", "note", "x"], "t-v-y"),
    ],
)
@pytest.mark.parametrize("sep", [",", ";", "\t", " ", "  "])
def test_recognised_names_in_any_case_with_units_and_every_delimiter(tmp_path, header, roles, sep):
    data = {"v": V, "y": Y, "t": T, "-": np.full(40, 21.5)}  # "-": a column sopi ignores
    path = write(tmp_path / "m.txt", header, [data[r] for r in roles], sep=sep)
    m = io.read(path)
    assert same(m.v, V) and same(m.y, Y)
    if "t" in roles:
        assert same(m.t, T)
        assert m.fs == pytest.approx(FS, rel=1e-12)
    else:
        assert m.t is None and m.fs is None


def test_units_with_spaces_in_a_whitespace_separated_header(tmp_path):
    path = write(tmp_path / "m.dat", ["time (s)", "voltage [V]", "position [nm]"], [T, V, Y], " ")
    m = io.read(path)
    assert same(m.t, T) and same(m.v, V) and same(m.y, Y)
    assert m.units["y"] == "nm" and m.units["v"] == "V" and m.units["t"] == "s"


@pytest.mark.parametrize(
    "unit, seconds",
    [
        ("ms", lambda x: x / 1000),
        ("us", lambda x: x / 1e6),
        ("\u00b5s", lambda x: x / 1e6),
        ("ns", lambda x: x / 1e9),
        ("min", lambda x: x * 60),
    ],
)
def test_a_time_column_in_other_units_is_converted_to_seconds(tmp_path, unit, seconds):
    stamps = np.arange(40) * 0.4
    path = write(tmp_path / "m.csv", [f"time [{unit}]", "v"], [stamps, V])
    m = io.read(path)
    assert np.array_equal(m.t, seconds(stamps))  # correctly rounded, one operation
    assert m.fs == pytest.approx(1 / seconds(0.4), rel=1e-12)
    assert m.units["t"] == "s"


def test_a_time_column_in_an_unknown_unit_is_an_error(tmp_path):
    path = write(tmp_path / "m.csv", ["t [samples]", "v"], [np.arange(40.0), V])
    with pytest.raises(ValueError, match="samples") as e:
        io.read(path)
    assert "m.csv" in str(e.value)


def test_columns_by_name_or_index_override_the_recognised_names(tmp_path):
    # x and y could both be the output: the caller says which
    path = write(tmp_path / "m.csv", ["t", "x", "y", "drive"], [T, Y, Y + 1, V])
    with pytest.raises(ValueError, match="could each be y") as e:
        io.read(path)
    assert "m.csv" in str(e.value)
    m = io.read(path, v="Drive", y="x")
    assert same(m.v, V) and same(m.y, Y) and same(m.t, T)
    m = io.read(path, v=3, y=2, t=0)
    assert same(m.v, V) and same(m.y, Y + 1)
    m = io.read(path, v="drive", y="y", t=False)  # no time column
    assert m.t is None and m.fs is None


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"v": "volts"}, "no column named 'volts'"),
        ({"v": 9}, "out of range"),
        ({"v": -1}, ">= 0"),
        ({"v": 1, "y": 1}, "both"),
        ({"v": 1.5}, "column name"),
        ({"v": True}, "column name"),
        ({"fs": 0.0}, "fs"),
        ({"fs": -1}, "fs"),
        ({"fs": float("nan")}, "fs"),
        ({"fs": float("inf")}, "fs"),
        ({"fs": "1000"}, "fs"),
        ({"fs": True}, "fs"),
        ({"delimiter": "|"}, "delimiter"),
        ({"delimiter": 3}, "delimiter"),
    ],
)
def test_bad_arguments_are_errors_naming_the_file(tmp_path, kwargs, match):
    path = write(tmp_path / "args.csv", ["v", "y"], [V, Y])
    with pytest.raises((ValueError, TypeError), match=match) as e:
        io.read(path, **kwargs)
    assert "args.csv" in str(e.value)


def test_a_given_delimiter_is_used(tmp_path):
    path = write(tmp_path / "m.txt", ["v", "y"], [V, Y], sep=";")
    assert same(io.read(path, delimiter=";").v, V)
    with pytest.raises(ValueError, match="header"):
        io.read(path, delimiter=",")  # one column "v;y"
    path = write(tmp_path / "w.txt", ["v", "y"], [V, Y], sep="\t")
    for d in ("\t", "tab", "\\t", "whitespace", " "):
        assert same(io.read(path, delimiter=d).y, Y)


def test_semicolons_with_decimal_commas_are_a_clear_error(tmp_path):
    path = tmp_path / "de.csv"
    path.write_text("Spannung [V];Weg [um]\n1,5;2,25\n", encoding="utf-8")
    with pytest.raises(ValueError, match="decimal comma") as e:
        io.read(path, v=0, y=1)
    assert "de.csv" in str(e.value) and "line 2" in str(e.value)


def test_latin1_and_utf16_files(tmp_path):
    # Windows tools write "µm" in Latin-1 or the whole file in UTF-16
    a = write(tmp_path / "a.csv", ["v", "Position [\u00b5m]"], [V, Y], encoding="latin-1")
    m = io.read(a)
    assert same(m.y, Y) and m.units["y"] == "\u00b5m"
    b = write(tmp_path / "b.txt", ["v", "y"], [V, Y], sep="\t", encoding="utf-16")
    assert same(io.read(b).v, V)


# -- headerless files ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "suffix, sep", [(".csv", ","), (".txt", " "), (".dat", "\t"), (".tsv", "\t")]
)
def test_headerless_files_read_by_index(tmp_path, suffix, sep):
    path = write(tmp_path / f"raw{suffix}", None, [T, V, Y], sep=sep)
    with pytest.raises(ValueError, match="no header") as e:
        io.read(path)
    assert f"raw{suffix}" in str(e.value) and "index" in str(e.value)
    with pytest.raises(ValueError, match="no header"):
        io.read(path, v="v", y="y")
    m = io.read(path, t=0, v=1, y=2)
    assert same(m.t, T) and same(m.v, V) and same(m.y, Y)
    assert m.fs == pytest.approx(FS, rel=1e-12)
    m = io.read(path, y=2)
    assert m.v is None and same(m.y, Y) and m.t is None


def test_a_headerless_file_with_an_empty_column_keeps_its_first_row(tmp_path):
    # an index column left empty (",0,1.5,2"): the first row is data, not a header
    cols = zip(T.tolist(), V.tolist(), Y.tolist(), strict=True)
    rows = "\n".join(f",{t!r},{y!r},{v!r}" for t, v, y in cols)
    path = tmp_path / "blank.csv"
    path.write_text(rows + "\n")
    m = io.read(path, t=1, y=2, v=3)
    assert len(m.v) == len(V) and same(m.t, T) and same(m.v, V) and same(m.y, Y)
    # a header with an unnamed column is still a header
    path.write_text(",t,y,v\n" + rows + "\n")
    m = io.read(path)
    assert len(m.v) == len(V) and same(m.v, V)


# -- the sample rate -------------------------------------------------------------------------
def test_sample_rate_from_t_from_the_file_or_given(tmp_path):
    path = write(tmp_path / "t.csv", ["t", "v"], [T, V])
    assert io.read(path).fs == pytest.approx(FS, rel=1e-12)
    assert io.read(path, fs=FS).fs == FS  # given and consistent: taken as given
    assert io.read(path, fs=FS * (1 + 1e-4)).fs == FS * (1 + 1e-4)
    for wrong in (FS * 2, FS * 1.01, FS / 1000):
        with pytest.raises(ValueError, match="disagrees") as e:
            io.read(path, fs=wrong)
        assert "t.csv" in str(e.value)
    declared = write(tmp_path / "declared.csv", ["t", "v"], [T, V], comments=[f"fs = {FS / 2}"])
    with pytest.raises(ValueError, match="disagrees"):
        io.read(declared)
    no_t = write(tmp_path / "no_t.csv", ["v"], [V], comments=["fs = 2.5 kHz"])
    assert io.read(no_t).fs == 2500.0
    assert io.read(no_t, fs=100.0).fs == 100.0  # the caller's rate overrides the file's


def test_printed_times_with_rounding_are_uniform(tmp_path):
    # a 30 kHz clock printed with microsecond resolution: steps of 33 and 34 us
    t = np.round(np.arange(3000) / 30_000.0, 6)
    m = io.read(write(tmp_path / "r.csv", ["t", "v"], [t, np.zeros(3000)]))
    assert m.fs == pytest.approx(30_000.0, rel=1e-5)


@pytest.mark.parametrize("where", [1, 20, 38])
def test_a_dropped_sample_is_a_non_uniform_clock(tmp_path, where):
    t = np.delete(np.arange(41) / FS, where)
    path = write(tmp_path / "gap.csv", ["t", "v"], [t, V])
    with pytest.raises(ValueError, match="not uniform") as e:
        io.read(path)
    assert "gap.csv" in str(e.value)
    m = io.read(path, t=False, fs=FS)  # the way out: no t column, the rate given
    assert m.t is None and m.fs == FS


def test_fs_lines_and_arrays_that_are_no_rate(tmp_path):
    for line in ("fs = 0", "fs = -5", "fs = nan", "fs = inf", "fs = fast", "fs = 1_000"):
        path = write(tmp_path / "bad.csv", ["v"], [V], comments=[line])
        with pytest.raises(ValueError, match="sample rate") as e:
            io.read(path)
        assert "bad.csv" in str(e.value)
    twice = write(tmp_path / "twice.csv", ["v"], [V], comments=["fs = 10", "fs = 20"])
    with pytest.raises(ValueError, match="second sample rate"):
        io.read(twice)


# -- NPZ and MAT -----------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_arrays_by_recognised_or_given_name(tmp_path, suffix):
    path = tmp_path / f"m{suffix}"
    arrays = {"Voltage": V, "Position": Y, "Time": T, "temperature": np.ones(40)}
    np.savez(path, **arrays) if suffix == ".npz" else savemat(path, arrays)
    m = io.read(path)
    assert same(m.v, V) and same(m.y, Y) and same(m.t, T)
    assert m.fs == pytest.approx(FS, rel=1e-12)
    m = io.read(path, v="temperature", y="voltage", t=False)
    assert same(m.v, np.ones(40)) and same(m.y, V) and m.t is None
    with pytest.raises(ValueError, match="by name") as e:
        io.read(path, v=0)
    assert f"m{suffix}" in str(e.value)
    with pytest.raises(ValueError, match="no array named 'volts'"):
        io.read(path, v="volts")
    with pytest.raises(ValueError, match="delimiter"):
        io.read(path, delimiter=",")


# -- the command line ----------------------------------------------------------------------
def test_cli_reads_columns_by_index_delimiter_and_rate(tmp_path, capsys):
    t = np.arange(4000) / 2000.0
    v = 50.0 + 40.0 * np.sin(2 * np.pi * t) + 3.0 * np.sin(9 * t)
    y = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)(v - 50.0)
    raw = write(tmp_path / "raw.dat", None, [t, y, v], sep=" ")
    named = write(tmp_path / "named.csv", ["time [ms]", "out", "drive"], [t * 1e3, y, v], sep=";")
    by_index = ["fit", raw, "-o", tmp_path / "a.json", "--v", "2", "--y", "1"]
    by_name = ["fit", named, "-o", tmp_path / "b.json", "--v", "drive", "--y", "out"]
    rate = [*by_name[:3], tmp_path / "c.json", *by_name[4:], "--model", "rate-dependent"]
    for argv in (by_index, [*by_name, "--delimiter", ";"], rate):
        code = main([str(x) for x in argv])
        assert code == 0, capsys.readouterr().err
    a, b, c = (sopi.load(tmp_path / f"{k}.json") for k in "abc")
    # the same samples, read by index or by name: the same fit, bit for bit
    assert np.array_equal(a.model.thresholds, b.model.thresholds)
    assert np.array_equal(a.model.weights, b.model.weights)
    assert c.fs == pytest.approx(2000.0, rel=1e-12)  # from the t column, in ms
    # the options act wherever a DATA file is read
    for command in (["compare"], ["plot"], ["apply", str(tmp_path / "a.json")]):
        code = main([*command, str(raw), "-o", str(tmp_path / "o.png"), "--v", "9"])
        lines = capsys.readouterr().err.strip().splitlines()
        assert code == 1 and len(lines) == 1 and "raw.dat" in lines[0] and "range" in lines[0]
