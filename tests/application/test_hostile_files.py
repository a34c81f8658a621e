"""Hostile and broken files: each ends in a ValueError or TypeError naming the file (and the
field, for a model file), and on the command line in one line with exit status 1; none
takes memory out of proportion to the data it holds. Each case is a regression test of a
crash, a silent wrong answer or a memory blow-up that sopi had."""

import gc
import json
import pickle
import subprocess
import sys
import textwrap
import tracemalloc
import zipfile
from io import BytesIO

import numpy as np
import pytest
import zoo
from scipy.io import savemat

import sopi
from sopi import io
from sopi.cli import main

# a reader's overflow or empty-input warning would be a case it does not handle
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning", "error::UserWarning")

PLAY = sopi.PlayModel([0.0, 1.0, 2.5], [0.5, 0.25, 0.125], 0.75)


def one_line_error(capsys, argv, *fragments):
    """main(argv) ends with exit status 1 and one line naming every fragment."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 1, err
    assert len(lines) == 1 and "Traceback" not in out + err, err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


def write_json(path, obj=None, raw=None):
    path.write_text(raw if raw is not None else json.dumps(obj), encoding="utf-8")
    return path


def fit_dict(model=None, **fields):
    d = {
        "schema": "sopi-fit",
        "version": 1,
        "model": (model or PLAY).to_dict(),
        "input_offset": 0.0,
        "output_offset": 0.0,
    }
    return {**d, **fields}


# -- model and fit files -------------------------------------------------------------------
def test_deeply_nested_json_is_a_value_error_naming_the_file(tmp_path, capsys):
    for name, raw in [
        ("lists.json", "[" * 100_000 + "]" * 100_000),
        ("objects.json", '{"a": ' * 100_000 + "1" + "}" * 100_000),
    ]:
        path = write_json(tmp_path / name, raw=raw)
        with pytest.raises(ValueError, match="nested too deeply") as e:
            sopi.load(path)
        assert name in str(e.value)
        one_line_error(capsys, ["compensate", path, "-o", tmp_path / "c.json"], name, "nested")


def test_a_key_given_twice_is_refused_as_the_c_reader_refuses_it(tmp_path):
    # json's default kept the last value silently ("q": 2 read as the model's q)
    raw = (
        '{"schema": "sopi-model", "version": 1, "type": "PlayModel", '
        '"thresholds": [0.0], "weights": [1.0], "q": 1, "q": 2}'
    )
    path = write_json(tmp_path / "twice.json", raw=raw)
    with pytest.raises(ValueError, match="the key 'q' appears twice"):
        sopi.load(path)
    nested = raw.replace('"q": 1, "q": 2}', '"q": 1}').replace(
        '"type": "PlayModel",', '"type": "PlayModel", "type": "PlayModel",'
    )
    with pytest.raises(ValueError, match="the key 'type' appears twice"):
        sopi.load(write_json(tmp_path / "type.json", raw=nested))


def test_a_series_nested_past_the_recursion_limit(tmp_path, capsys):
    # valid JSON (shallower than the parser's limit) of series in series in series ...
    inner = json.dumps(PLAY.to_dict())
    head = '{"schema": "sopi-model", "version": 1, "type": "Series", "models": ['
    path = write_json(tmp_path / "deep.json", raw=head * 400 + inner + "]}" * 400)
    with pytest.raises(ValueError, match="nested too deeply"):
        sopi.load(path)
    one_line_error(capsys, ["compensate", path, "-o", tmp_path / "c.json"], "deep.json")


@pytest.mark.parametrize(
    "mutate, fragments",
    [
        (lambda d: {**d, "type": "Series", "models": ["PlayModel"]}, ["models[0]", "string"]),
        (lambda d: {**d, "type": "Series", "models": [d, 7]}, ["models[1]", "object"]),
        (lambda d: {**d, "type": "Series", "models": "all"}, ["models", "list"]),
        (lambda d: {**d, "q": True}, ["'q'", "true"]),
        (lambda d: {**d, "q": "0.75"}, ["'q'", "string"]),
        (lambda d: {**d, "q": None}, ["'q'", "null"]),
        (lambda d: {**d, "q": [0.75]}, ["'q'", "list"]),
        (lambda d: {**d, "weights": [0.5, False, 0.125]}, ["'weights[1]'", "false"]),
        (lambda d: {**d, "weights": "0.5 0.25"}, ["'weights'", "string"]),
        (lambda d: {**d, "thresholds": {"0": 0.0}}, ["'thresholds'", "object"]),
        (lambda d: {**d, "thresholds": [[0.0, 1.0, 2.5]]}, ["'thresholds[0]'", "list"]),
        (lambda d: {**d, "version": True}, ["version"]),
        (lambda d: {k: v for k, v in d.items() if k != "weights"}, ["'weights'"]),
    ],
)
def test_wrong_types_in_a_model_file_name_the_field(tmp_path, capsys, mutate, fragments):
    path = write_json(tmp_path / "model.json", mutate(PLAY.to_dict()))
    with pytest.raises((ValueError, TypeError)) as e:
        sopi.load(path)
    for fragment in ["model.json", *fragments]:
        assert fragment in str(e.value), (fragment, str(e.value))
    one_line_error(capsys, ["compensate", path, "-o", tmp_path / "c.json"], *fragments)


def test_an_envelope_that_is_not_an_object(tmp_path, capsys):
    d = zoo.MODELS["generalized-compensator"]().to_dict()
    d["plant"]["rising"] = "Tanh(40, 0.04)"
    path = write_json(tmp_path / "env.json", d)
    with pytest.raises(TypeError, match="rising") as e:
        sopi.load(path)
    assert "plant" in str(e.value) and "env.json" in str(e.value)
    d["plant"]["rising"] = {"type": "Tanh", "a0": True, "a1": 0.04, "a2": 0.0, "a3": 0.0}
    path = write_json(tmp_path / "env.json", d)
    with pytest.raises(TypeError, match="'a0' must be a number, got true"):
        sopi.load(path)
    one_line_error(capsys, ["apply", path, path, "-o", tmp_path / "o.csv"], "a0")


def test_integers_too_large_for_a_float_name_the_field(tmp_path, capsys):
    text = json.dumps(PLAY.to_dict())
    for field, raw in [
        ("'q'", text.replace('"q": 0.75', '"q": ' + "9" * 400)),
        ("'weights[2]'", text.replace("0.125]", "-" + "1" * 320 + "]")),
    ]:
        path = write_json(tmp_path / "big.json", raw=raw)
        with pytest.raises(ValueError, match="too large for a float") as e:
            sopi.load(path)
        assert field in str(e.value) and "big.json" in str(e.value)
        one_line_error(capsys, ["compensate", path, "-o", tmp_path / "c.json"], field)
    # beyond Python's 4300-digit limit the JSON parser itself refuses the number
    path = write_json(tmp_path / "huge.json", raw=text.replace('"q": 0.75', '"q": ' + "9" * 5000))
    with pytest.raises(ValueError, match="huge.json"):
        sopi.load(path)


def test_fit_files_with_wrong_values(tmp_path, capsys):
    cases = [
        (fit_dict(fs=-1), "'fs'"),
        (fit_dict(fs=0), "'fs'"),
        (fit_dict(fs=True), "'fs'"),
        (fit_dict(input_offset=True), "'input_offset'"),
        (fit_dict(output_offset="0"), "'output_offset'"),
        (fit_dict(kind=["plant"]), "'kind'"),
        (fit_dict(kind="both"), "kind"),
        (fit_dict(peak_percent_error="small"), "'peak_percent_error'"),
        (fit_dict(model=None) | {"model": [1, 2]}, "'model'"),
        (fit_dict() | {"model": {**PLAY.to_dict(), "q": False}}, "model: field 'q'"),
        (fit_dict(version=True), "version"),
        (fit_dict() | {"model": {**zoo.MODELS["rate-dependent"]().to_dict(), "fs": -1}}, "fs"),
    ]
    for d, fragment in cases:
        path = write_json(tmp_path / "fit.json", d)
        with pytest.raises((ValueError, TypeError)) as e:
            sopi.load(path)
        assert fragment in str(e.value) and "fit.json" in str(e.value), str(e.value)
        one_line_error(capsys, ["compensate", path, "-o", tmp_path / "c.json"], fragment)


LEAF_REPLACEMENTS = [True, False, None, "1.0", [], {}, [1.0, 2.0], 10**400]


def category(x):
    """The JSON type of x; an integer too large for a float counts as its own."""
    if isinstance(x, bool):
        return "bool"
    if x is None:
        return "null"
    if isinstance(x, (str, list, dict)):
        return type(x).__name__
    return "number" if abs(x) < 1e300 else "huge"


def leaves(d, path=()):
    """(path, value) of every field of a nested dict, lists of numbers as one field each
    and element by element."""
    for key, value in d.items():
        here = (*path, key)
        if isinstance(value, dict):
            yield here, value
            yield from leaves(value, here)
        elif isinstance(value, list):
            yield here, value
            for i, item in enumerate(value[:2]):
                if isinstance(item, dict):
                    yield (*here, i), item
                    yield from leaves(item, (*here, i))
                else:
                    yield (*here, i), item
        else:
            yield here, value


def replaced(d, path, value):
    if len(path) == 1:
        out = list(d) if isinstance(d, list) else dict(d)
        out[path[0]] = value
        return out
    out = list(d) if isinstance(d, list) else dict(d)
    out[path[0]] = replaced(d[path[0]], path[1:], value)
    return out


def label(path):
    text = ""
    for p in path:
        text += f"[{p}]" if isinstance(p, int) else ("." if text else "") + p
    return text


# optional fields where null means "absent"
NULLABLE = {"fs", "peak_percent_error", "norm_percent_error", "slew"}


@pytest.mark.parametrize("name", sorted(zoo.MODELS))
def test_a_wrong_type_anywhere_in_any_model_file(name):
    """Every field of every family's file replaced by each wrong type: a TypeError or
    ValueError naming the field (its key, and the keys of the objects holding it)."""
    good = zoo.MODELS[name]().to_dict()
    for path, original in leaves(good):
        for bad in LEAF_REPLACEMENTS:
            if type(bad) is type(original) and bad == original:
                continue
            if bad is None and path[-1] in NULLABLE:
                continue
            d = replaced(good, path, bad)
            try:
                sopi.from_dict(json.loads(json.dumps(d)))
            except (TypeError, ValueError) as e:
                message = str(e)
            else:
                raise AssertionError(f"{name}: {label(path)} = {bad!r} was accepted")
            keys = [p for p in path if isinstance(p, str)]
            if keys[-1] in ("schema", "version", "type"):
                continue  # "not a sopi model", "unsupported version", "unknown type"
            if category(bad) == category(original):
                continue  # a value error (e.g. lengths), named by the core as it can
            where = label(path).split(".")[-1]
            assert keys[-1] in message and (where in message or str(path[-1]) in message), (
                label(path),
                bad,
                message,
            )
            for outer in keys[:-1]:
                assert outer in message, (label(path), message)


def test_a_fit_of_every_family_with_a_wrong_type_anywhere(tmp_path):
    for name in ("kp-compensator", "rate-dependent", "generalized"):
        good = fit_dict(zoo.MODELS[name](), fs=1e4)
        for path, original in leaves(good):
            if path[0] == "model" and len(path) > 2:
                continue  # the model's own fields: above
            for bad in (True, "x", [0.0], 10**400):
                if type(bad) is type(original) and bad == original:
                    continue
                path_file = write_json(tmp_path / "fit.json", replaced(good, path, bad))
                with pytest.raises((ValueError, TypeError)):
                    sopi.load(path_file)


def test_model_files_too_large_or_not_text(tmp_path):
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.truncate(sopi.files.MAX_BYTES + 1)  # sparse: no disk, and never read in full
    with pytest.raises(ValueError, match="larger than") as e:
        sopi.load(big)
    assert "big.json" in str(e.value)
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00\x81{}")
    with pytest.raises(ValueError, match="binary.json"):
        sopi.load(binary)


# -- measurement files: NPZ and MAT --------------------------------------------------------
@pytest.mark.parametrize(
    "arrays, match",
    [
        ({"v": np.ones(5), "fs": np.array([])}, "one sample rate"),
        ({"v": np.ones(5), "fs": np.array([1e3, 2e3])}, "one sample rate"),
        ({"v": np.ones(5), "fs": np.array(-1.0)}, "positive"),
        ({"v": np.ones(5), "fs": np.array(np.nan)}, "positive"),
        ({"v": np.ones(5), "fs": np.array(True)}, "not numeric"),
        ({"v": np.ones(5), "fs": np.array(1e3 + 1j)}, "complex"),
        ({"v": np.ones(5), "fs": np.array("1000")}, "not numeric"),
        ({"v": np.ones(5) + 1e-3j}, "complex"),
        ({"v": np.array([True, False])}, "not numeric"),
        ({"v": np.array([1.0, "2"], dtype=object)}, "not numeric"),
        ({"v": np.zeros(3, dtype=[("a", "f8")])}, "not numeric"),
        ({"v": np.array([])}, "no samples"),
        ({"v": np.ones((4, 4))}, "vector"),
    ],
)
def test_npz_arrays_that_are_no_samples_or_rate(tmp_path, capsys, arrays, match):
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=match) as e:
        io.read(path)
    assert "bad.npz" in str(e.value)
    one_line_error(capsys, ["fit", path, "-o", tmp_path / "m.json"], "bad.npz")


@pytest.mark.parametrize(
    "arrays, match",
    [
        ({"v": np.ones(5), "fs": np.zeros((0, 0))}, "one sample rate"),
        ({"v": np.ones(5), "fs": np.array([1e3, 2e3])}, "one sample rate"),
        ({"v": np.ones(5), "fs": -1.0}, "positive"),
        ({"v": np.ones(5), "fs": "1000"}, "not numeric"),
        ({"v": np.ones(5) + 1e-3j}, "complex"),
        ({"v": np.array([True, False])}, "not numeric"),
        ({"v": {"a": 1.0}}, "not numeric"),
        ({"v": np.ones((4, 4))}, "vector"),
    ],
)
def test_mat_variables_that_are_no_samples_or_rate(tmp_path, capsys, arrays, match):
    path = tmp_path / "bad.mat"
    savemat(path, arrays)
    with pytest.raises(ValueError, match=match) as e:
        io.read(path)
    assert "bad.mat" in str(e.value)
    one_line_error(capsys, ["fit", path, "-o", tmp_path / "m.json"], "bad.mat")


def npy_bytes(a):
    buf = BytesIO()
    np.lib.format.write_array(buf, a, allow_pickle=False)
    return buf.getvalue()


def npy_header(descr, shape):
    """A valid .npy header claiming any dtype and shape, whatever follows it."""
    buf = BytesIO()
    header = {"descr": descr, "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(buf, header)
    return buf.getvalue()


def test_an_npz_reads_only_the_arrays_it_uses(tmp_path):
    """A 64 MB member that compresses to 64 kB, beside v and y: reading the measurement
    must not inflate it (it took 1.7 GB for a 1.5 MB file)."""
    path = tmp_path / "bomb.npz"
    junk = 64 * 2**20
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as z:
        header = npy_header("|u1", (junk,))
        with z.open("junk.npy", "w", force_zip64=True) as f:
            f.write(header)
            zeros = bytes(2**20)
            for _ in range(junk // 2**20):
                f.write(zeros)
        z.writestr("v.npy", npy_bytes(np.arange(1000.0)))
        z.writestr("y.npy", npy_bytes(np.arange(1000.0) * 2))
    assert path.stat().st_size < 2**20
    tracemalloc.start()
    try:
        m = io.read(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert np.array_equal(m.v, np.arange(1000.0)) and np.array_equal(m.y, np.arange(1000.0) * 2)
    assert peak < 16 * 2**20, peak


def test_an_npz_header_claiming_more_than_the_member_holds(tmp_path, capsys):
    path = tmp_path / "forged.npz"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("v.npy", npy_header("<f8", (10**10,)) + bytes(32))
    with pytest.raises(ValueError, match="truncated or corrupt") as e:
        io.read(path)
    assert "forged.npz" in str(e.value)
    one_line_error(capsys, ["fit", path, "-o", tmp_path / "m.json"], "forged.npz")


def test_a_pickled_object_array_is_never_unpickled(tmp_path):
    path = tmp_path / "pickle.npz"
    with zipfile.ZipFile(path, "w") as z:
        # an object array's member: a pickle after the header, refused before it is read
        z.writestr("v.npy", npy_header("|O", (1,)) + pickle.dumps([1.0]))
    with pytest.raises(ValueError, match="not numeric"):
        io.read(path)


# -- measurement files: text ---------------------------------------------------------------
def test_a_csv_cell_over_the_csv_field_limit(tmp_path, capsys):
    path = tmp_path / "cell.csv"
    path.write_text('v,y\n1,2\n"' + "7" * 200_000 + '",3\n', encoding="utf-8")
    with pytest.raises(ValueError, match="line 3") as e:
        io.read(path)
    assert "cell.csv" in str(e.value)
    one_line_error(capsys, ["fit", path, "-o", tmp_path / "m.json"], "cell.csv", "line 3")
    digits = tmp_path / "digits.csv"  # unquoted: a number too large for a float
    digits.write_text("v,y\n1,2\n" + "7" * 200_000 + ",3\n", encoding="utf-8")
    with pytest.raises(ValueError, match="finite"):
        io.read(digits)


def test_a_line_longer_than_any_measurement_row(tmp_path, capsys):
    path = tmp_path / "line.csv"
    path.write_text("v,y\n1,2\n" + "1," * 2**20 + "\n", encoding="utf-8")
    with pytest.raises(ValueError, match="line 3: longer than") as e:
        io.read(path)
    assert "line.csv" in str(e.value)
    # a line across two blocks of text, each part shorter than the limit: it was read
    # (the check saw only the part after each block's last line break; found by audit)
    for extra in (10, 500_000):
        path.write_text("v,y,c\n1,2," + "9" * (2**20 + extra) + "\n3,4,5\n", encoding="utf-8")
        with pytest.raises(ValueError, match="line 2: longer than"):
            io.read(path)
    path.write_text("v,y,c\n1,2," + "9" * (2**20 - 10) + "\n3,4,5\n", encoding="utf-8")
    assert len(io.read(path).v) == 2  # within the limit
    header = tmp_path / "header.csv"
    header.write_text("v" * (2**21) + "\n", encoding="utf-8")
    with pytest.raises(ValueError, match="line 1: longer than"):
        io.read(header)


@pytest.mark.parametrize(
    "argv_tail, fragments",
    [
        (["--fs", "-1"], ["fs"]),
        (["--fs", "nan"], ["fs"]),
        (["--fs", "0"], ["fs"]),
        (["--fs", "7"], ["disagrees"]),
        (["--t", "none", "--v", "drive"], ["no column named 'drive'"]),
        (["--delimiter", "|"], ["delimiter"]),
    ],
)
def test_cli_read_options_with_bad_values(tmp_path, capsys, argv_tail, fragments):
    path = tmp_path / "data.csv"
    path.write_text("t,v,y\n0,1,2\n0.5,2,3\n1,3,4\n", encoding="utf-8")
    one_line_error(
        capsys, ["fit", path, "-o", tmp_path / "m.json", *argv_tail], "data.csv", *fragments
    )


ROWS = 10**6


def peak_rss_growth(path):
    """(measurement, bytes by which the peak RSS grew while sopi.io.read(path) ran). On
    Linux in this process (the peak reset through /proc/self/clear_refs), elsewhere in a
    fresh one."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")  # VmHWM := VmRSS
    except OSError:
        return peak_rss_growth_in_a_subprocess(path)

    def status(key):
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) * 1024 for line in f if line.startswith(key))

    gc.collect()
    before = status("VmRSS:")
    m = io.read(path)
    return m, status("VmHWM:") - before


def peak_rss_growth_in_a_subprocess(path):
    script = textwrap.dedent(
        f"""
        import resource, sys
        import numpy as np
        from sopi import io
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        m = io.read({str(path)!r})
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        np.savez(sys.argv[1], v=m.v, y=m.y, fs=m.fs)
        print((after - before) * 1024)
        """
    )
    out = path.with_suffix(".npz")
    done = subprocess.run(
        [sys.executable, "-c", script, str(out)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    return io.read(out), int(done.stdout)


def test_reading_a_long_csv_takes_memory_in_proportion_to_its_samples(tmp_path):
    """10^6 rows of two float64 columns are 16 MB of samples; the reader may take some more
    while it parses (blocks, the final arrays joined), but not per row of text (it took
    4.6 GB, 460 bytes a row, for 10^7 rows)."""
    rng = np.random.default_rng(3)
    block = rng.standard_normal((1000, 2))
    text = "".join(f"{a!r},{b!r}\n" for a, b in block.tolist())
    path = tmp_path / "long.csv"
    with open(path, "w", encoding="utf-8") as f:
        f.write("# fs = 10000\nvoltage [V],position [um]\n")
        for _ in range(ROWS // 1000):
            f.write(text)
    m, grown = peak_rss_growth(path)
    assert len(m) == ROWS and m.fs == 10000.0
    # every digit read back, in order
    assert np.array_equal(m.v.reshape(-1, 1000), np.tile(block[:, 0], (ROWS // 1000, 1)))
    assert np.array_equal(m.y.reshape(-1, 1000), np.tile(block[:, 1], (ROWS // 1000, 1)))
    assert grown / ROWS < 100, f"{grown / ROWS:.0f} bytes per row"
