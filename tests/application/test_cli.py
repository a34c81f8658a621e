"""The `sopi` command line, run in-process through `sopi.cli.main` (plus real subprocess
runs of `python -m sopi` and the `sopi` console script): fit, compensate, apply and plot on
files written from the simulated stage, `reproduce` checked against numbers recomputed
here from the dissertation's parameters, and one-line errors for bad data."""

import json
import math
import shutil
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from io import StringIO

import numpy as np
import pytest
from reference import exponential_ref, inverse_ref, popi_ref, sopi_ref

import sopi
from sopi.cli import main

FS = 5000.0
DURATION = 3.0
WARMUP = int(0.5 * FS)
OFFSET = 50.0
SENSOR_OFFSET = 5.0  # um: the sensor's own zero, so the output offset matters
N_OPS = 20

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def times():
    return np.arange(int(DURATION * FS)) / FS


def stage():
    return sopi.SimulatedActuator(seed=0, sensor_offset=SENSOR_OFFSET)


def write_csv(path, columns, fs=None):
    """A CSV written here, not by sopi.io: optional `# fs` line, header, repr floats."""
    names = list(columns)
    lines = [] if fs is None else [f"# fs = {fs!r}"]
    lines.append(",".join(names))
    lines += [",".join(repr(float(x)) for x in row) for row in zip(*columns.values(), strict=True)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def run(argv):
    """main(argv) with its output captured: (return code, stdout, stderr)."""
    out, err = StringIO(), StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def peak_percent(y, desired, amplitude):
    return 100.0 * np.max(np.abs(y[WARMUP:] - desired[WARMUP:])) / amplitude


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    """Measure the stage, then `sopi fit` and `sopi compensate` on the files."""
    d = tmp_path_factory.mktemp("cli")
    t = times()
    # excite the range the compensator will be used on: its commands stay within it
    v = OFFSET + 5.0 * np.sin(np.pi * t) + 42.0 * np.sin(2 * np.pi * t)
    y = stage().measure(v, FS)
    data = write_csv(d / "measured.csv", {"t": t, "v": v, "y": y})
    fit_args = ["fit", data, "-o", d / "fit.json", "-n", N_OPS, "--warmup", WARMUP]
    fit_run = run(fit_args)
    comp_run = run(["compensate", d / "fit.json", "-o", d / "comp.json"])
    return {"dir": d, "t": t, "v": v, "y": y, "data": data, "fit": fit_run, "comp": comp_run}


# -- fit, compensate, apply ----------------------------------------------------------------
def test_fit_writes_a_fit_file_that_sopi_load_reads(pipeline):
    code, out, err = pipeline["fit"]
    assert code == 0, err
    path = pipeline["dir"] / "fit.json"
    assert "wrote" in out and str(path) in out
    raw = json.loads(path.read_text(encoding="utf-8"))
    assert raw["schema"] == "sopi-fit"
    fit = sopi.load(path)
    assert isinstance(fit, sopi.LoadedFit)
    assert fit.kind == "plant"
    assert isinstance(fit.model, sopi.PlayModel)
    assert fit.model.n == N_OPS
    assert fit.input_offset == OFFSET  # the first input sample: 50 + 0
    # the sensor's zero goes into the output offset, not into the model
    zeroed = sopi.fit_play(pipeline["v"], pipeline["y"] - SENSOR_OFFSET, n=N_OPS, warmup=WARMUP)
    assert fit.output_offset - zeroed.output_offset == pytest.approx(SENSOR_OFFSET, abs=1e-6)
    assert np.allclose(fit.model.weights, zeroed.model.weights, rtol=1e-6, atol=1e-9)
    # the fitted model describes the stage it was fitted on
    prediction = fit.predict(pipeline["v"])
    assert peak_percent(prediction, pipeline["y"], 40.0) < 1.0


def test_fit_from_the_cli_equals_fit_play_on_the_same_data(pipeline):
    fit = sopi.load(pipeline["dir"] / "fit.json")
    direct = sopi.fit_play(pipeline["v"], pipeline["y"], n=N_OPS, warmup=WARMUP)
    assert np.array_equal(fit.model.thresholds, direct.model.thresholds)
    assert np.allclose(fit.model.weights, direct.model.weights, rtol=1e-12, atol=0)
    assert fit.model.q == pytest.approx(direct.model.q, rel=1e-12)
    assert fit.output_offset == pytest.approx(direct.output_offset, rel=1e-12)


def test_compensate_writes_the_exact_compensator(pipeline):
    code, out, err = pipeline["comp"]
    assert code == 0, err
    assert "wrote" in out
    plant = sopi.load(pipeline["dir"] / "fit.json")
    comp = sopi.load(pipeline["dir"] / "comp.json")
    assert isinstance(comp, sopi.LoadedFit)
    assert comp.kind == "compensator"
    # the whole command path: output offset off, exact inverse, input offset on, limits
    path = comp.model
    assert isinstance(path, sopi.Series)
    off_out, inverse, off_in, rails = path.models
    assert off_out == sopi.Offset(-plant.output_offset) and off_in == sopi.Offset(
        plant.input_offset
    )
    assert isinstance(inverse, sopi.StopModel) and inverse == plant.model.compensator()
    lo, hi = plant.input_range
    assert (rails.lo, rails.hi) == (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
    assert comp.input_offset == 0.0 and comp.output_offset == 0.0
    u = 30.0 * np.sin(2 * np.pi * np.arange(2000) / 1000.0)
    command = path(plant.output_offset + u)
    np.testing.assert_array_equal(
        command,
        plant.input_offset
        + plant.model.compensator()(plant.output_offset + u - plant.output_offset),
    )
    assert np.allclose(plant.model(command - plant.input_offset), u, rtol=0, atol=1e-9)
    assert "commands limited to" in out


def test_apply_compensator_to_a_desired_trajectory_tracks_it(pipeline, tmp_path):
    t = pipeline["t"]
    desired = OFFSET + SENSOR_OFFSET + 40.0 * np.sin(2 * np.pi * t)
    target = write_csv(tmp_path / "desired.csv", {"y": desired}, fs=FS)
    out_path = tmp_path / "command.csv"
    code, out, err = run(["apply", pipeline["dir"] / "comp.json", target, "-o", out_path])
    assert code == 0, err
    assert "wrote" in out and str(len(t)) in out
    result = sopi.io.read(out_path)
    assert result.fs == FS
    assert np.array_equal(result.y, desired)
    command = result.v
    assert command is not None and len(command) == len(t)
    tracked = stage().measure(command, FS)
    plain = stage().measure(desired - SENSOR_OFFSET, FS)  # 1 um/V, no compensation
    after = peak_percent(tracked, desired, 40.0)
    before = peak_percent(plain, desired, 40.0)
    assert before > 12.0
    assert after < 3.0, after
    assert after * 4 < before


def test_apply_says_when_targets_leave_the_fitted_range(pipeline, tmp_path):
    # it reported the clipped commands only; fit.compensate warns of these targets too
    t = pipeline["t"]
    desired = OFFSET + SENSOR_OFFSET + 80.0 * np.sin(2 * np.pi * t)  # twice the range
    target = write_csv(tmp_path / "far.csv", {"y": desired}, fs=FS)
    code, out, err = run(["apply", pipeline["dir"] / "comp.json", target, "-o", tmp_path / "c.csv"])
    assert code == 0, err
    line = next(x for x in err.splitlines() if "RangeWarning" in x)
    assert line.startswith("sopi apply: RangeWarning: ") and "leave the output range" in line
    # within the range: no warning
    inside = write_csv(tmp_path / "near.csv", {"y": OFFSET + SENSOR_OFFSET + 0 * t}, fs=FS)
    code, out, err = run(["apply", pipeline["dir"] / "comp.json", inside, "-o", tmp_path / "d.csv"])
    assert code == 0 and "RangeWarning" not in err, err


def test_apply_plant_model_predicts_the_stage(pipeline, tmp_path):
    t = pipeline["t"]
    v = OFFSET + 40.0 * np.sin(10 * np.pi * t)
    source = write_csv(tmp_path / "validation.csv", {"v": v}, fs=FS)
    out_path = tmp_path / "predicted.npz"
    code, out, err = run(["apply", pipeline["dir"] / "fit.json", source, "-o", out_path])
    assert code == 0, err
    assert "predicted y" in out
    result = sopi.io.read(out_path)
    assert np.array_equal(result.v, v)
    fit = sopi.load(pipeline["dir"] / "fit.json")
    assert np.array_equal(result.y, fit.predict(v))
    measured = stage().measure(v, FS)
    assert peak_percent(result.y, measured, 40.0) < 2.0


def test_apply_leads_and_delays_by_the_sensor_lag_as_the_fit_does(pipeline, tmp_path):
    """`sopi compensate` dropped the fit's lag and `sopi apply` ran the command path (or
    the plant) without it: 28 times fit.compensate's tracking error on a stage whose
    sensor lags 17 samples (found by audit)."""
    lag = 17
    t, v = pipeline["t"], pipeline["v"]
    y = np.concatenate([np.full(lag, pipeline["y"][0]), pipeline["y"][:-lag]])
    data = write_csv(tmp_path / "lagged.csv", {"t": t, "v": v, "y": y})
    fit_args = ["fit", data, "-o", tmp_path / "fit.json", "-n", N_OPS, "--warmup", WARMUP]
    assert run([*fit_args, "--lag", lag])[0] == 0
    code, out, err = run(["compensate", tmp_path / "fit.json", "-o", tmp_path / "comp.json"])
    assert code == 0 and f"lead the targets by the sensor lag, {lag} samples" in out, err
    fit = sopi.load(tmp_path / "fit.json")
    assert fit.lag == lag and sopi.load(tmp_path / "comp.json").lag == lag
    desired = OFFSET + SENSOR_OFFSET + 40.0 * np.sin(2 * np.pi * 1.5 * t)
    target = write_csv(tmp_path / "desired.csv", {"y": desired}, fs=FS)
    code, _, err = run(["apply", tmp_path / "comp.json", target, "-o", tmp_path / "c.csv"])
    assert code == 0, err
    assert np.array_equal(sopi.io.read(tmp_path / "c.csv").v, fit.compensate(desired))
    source = write_csv(tmp_path / "v.csv", {"v": v}, fs=FS)
    code, _, err = run(["apply", tmp_path / "fit.json", source, "-o", tmp_path / "p.csv"])
    assert code == 0, err
    predicted = sopi.io.read(tmp_path / "p.csv").y
    assert np.array_equal(predicted, fit.predict(v))
    assert np.array_equal(
        predicted[lag:], fit.model(v[:-lag] - fit.input_offset) + fit.output_offset
    )


# -- plot -------------------------------------------------------------------------------
def assert_png(path):
    raw = path.read_bytes()
    assert raw[:8] == PNG_SIGNATURE
    assert len(raw) > 5000
    import matplotlib.image

    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert np.ptp(image[..., :3]) > 0.5  # not a blank canvas


@pytest.mark.parametrize("with_model", [True, False], ids=["with-model", "data-only"])
def test_plot_writes_a_png(pipeline, tmp_path, with_model):
    pytest.importorskip("matplotlib")
    t = pipeline["t"][::5]
    small = write_csv(
        tmp_path / "small.csv", {"t": t, "v": pipeline["v"][::5], "y": pipeline["y"][::5]}
    )
    png = tmp_path / "figure.png"
    model = [pipeline["dir"] / "fit.json"] if with_model else []
    code, out, err = run(["plot", small, *model, "-o", png])
    assert code == 0, err
    assert str(png) in out
    assert_png(png)


# -- reproduce --------------------------------------------------------------------------
SIGMA_R, ALPHA_1, BETA_1, Q = 3.548, 0.097, 0.034, 0.650  # Table 3.2
SIGMA_S, ALPHA_2, BETA_2 = 9.8722, 0.1683, 0.0058  # Table 4.1
PRINTED_P = [0.0860, 0.0762, 0.0674, 0.0597, 0.0529, 0.0468, 0.0414, 0.0367, 0.0325, 0.0287]
PRINTED_G = [0.1590, 0.1502, 0.1419, 0.1340, 0.1266, 0.1196, 0.1130, 0.1067, 0.1008, 0.0952]


@pytest.fixture(scope="module")
def reproduced():
    code, out, err = run(["reproduce"])
    assert code == 0, err
    assert "Traceback" not in out + err
    return out


def section(text, start):
    i = text.index("### " + start)
    j = text.find("\n### ", i + 1)
    return text[i : j if j >= 0 else len(text)]


def rows(text):
    """The cells of every Markdown table row (header rows included, rules left out)."""
    return [
        [c.strip() for c in line.strip().strip("|").split("|")]
        for line in text.splitlines()
        if line.startswith("|") and not line.startswith("|---")
    ]


def row(text, first):
    (found,) = [r for r in rows(text) if r[0] == first]
    return found


def test_reproduce_prints_the_papers_values(reproduced):
    for printed in ["2.782", "9.8722", "-5.458", "1.728", "0.1683", "0.0058", "3.5475"]:
        assert printed in reproduced, printed
    for p in PRINTED_P + PRINTED_G:
        assert f"{p:.4f}" in reproduced
    assert "0.90 (2.26 %)" in reproduced and "1.18 (2.95 %)" in reproduced


def test_reproduce_table_3_3_densities(reproduced):
    table = section(reproduced, "Table 3.3")
    for j in range(1, 11):
        r_j = SIGMA_R * j
        p_j = ALPHA_1 * math.exp(-BETA_1 * r_j)
        assert row(table, str(j)) == [
            str(j),
            f"{r_j:.4f}",
            f"{3.5475 * j:.4f}",
            f"{p_j:.4f}",
            f"{PRINTED_P[j - 1]:.4f}",
        ]


def test_reproduce_table_4_2_densities(reproduced):
    table = section(reproduced, "Table 4.2")
    for j in range(1, 11):
        s_j = SIGMA_S * j
        g_j = ALPHA_2 * math.exp(-BETA_2 * s_j)
        cells = row(table, str(j))
        assert cells[1] == f"{s_j:.4f}" and cells[3] == f"{g_j:.4f}"
        assert cells[4] == f"{PRINTED_G[j - 1]:.4f}"


def test_reproduce_relations(reproduced):
    table = section(reproduced, "Relations")
    assert row(table, "ratio s_j / r_j (4.7)")[1:] == [f"{SIGMA_S / SIGMA_R:.4f}", "2.782"]
    _, p = exponential_ref(SIGMA_R, ALPHA_1, BETA_1, 10)
    _, g = exponential_ref(SIGMA_S, ALPHA_2, BETA_2, 10)
    c2, c1, c0 = np.polyfit(p, g, 2)  # (4.8): g against p
    assert row(table, "g = c2 p^2 + c1 p + c0: c2")[1:] == [f"{c2:.3f}", "-5.458"]
    assert row(table, "c1")[1:] == [f"{c1:.3f}", "1.728"]
    assert row(table, "c0")[1] == f"{c0:.4f}"


def test_reproduce_table_4_3_simulation_row(reproduced):
    table = section(reproduced, "Table 4.3")
    r, p = exponential_ref(SIGMA_R, ALPHA_1, BETA_1, 10)
    s, g = exponential_ref(SIGMA_S, ALPHA_2, BETA_2, 10)
    t = np.arange(0.0, 4.0, 0.001)
    signals = {
        "40 sin(2 pi t)": 40.0 * np.sin(2 * np.pi * t),
        "5 sin(pi t) + 35 sin(2 pi t)": 5.0 * np.sin(np.pi * t) + 35.0 * np.sin(2 * np.pi * t),
    }
    for name, v in signals.items():
        y = popi_ref(sopi_ref(v, s, g), r, p, Q)
        peak = np.max(np.abs(y - v))
        cells = row(table, name)
        assert cells[1] == f"{peak:.2f} ({100 * peak / np.max(np.abs(v)):.2f} %)"
        exact = float(cells[3].rstrip(" %"))
        assert exact < 1e-9  # the exact compensator leaves only rounding


def test_reproduce_table_4_1_scores_the_printed_sopi(reproduced):
    table = section(reproduced, "Table 4.1")
    r, p = exponential_ref(SIGMA_R, ALPHA_1, BETA_1, 10)
    s, g = exponential_ref(SIGMA_S, ALPHA_2, BETA_2, 10)
    t = np.arange(0.0, 4.0, 0.005)
    v = 5.0 * np.sin(np.pi * t) + 35.0 * np.sin(2 * np.pi * t)
    y = popi_ref(sopi_ref(v, s, g), r, p, Q)
    objective = row(table, "objective (4.4), um^2")
    assert objective[2] == f"{np.sum((y - v) ** 2):.1f}"
    assert float(objective[1]) <= float(objective[2])  # sopi's fit is no worse
    peak = row(table, "peak error, %")
    assert peak[2] == f"{100 * np.max(np.abs(y - v)) / np.max(np.abs(v)):.2f}"
    assert row(table, "sigma_s")[2] == "9.8722"


def test_reproduce_figure_4_14(reproduced):
    table = section(reproduced, "Figure 4.14")
    r, p = exponential_ref(SIGMA_R, ALPHA_1, BETA_1, 10)
    s, g = exponential_ref(SIGMA_S, ALPHA_2, BETA_2, 10)
    h, p_inv, q_inv = inverse_ref(r, p, Q)
    v = 40.0 * np.sin(2 * np.pi * np.arange(0.0, 2.0, 0.001))
    inverse = popi_ref(v, h, p_inv, q_inv)
    diff = 100 * np.max(np.abs(sopi_ref(v, s, g) - inverse)) / np.max(np.abs(inverse))
    cells = row(table, "peak difference, % of peak inverse output")
    assert cells[1] == f"{diff:.2f}"
    assert cells[2] == "about 3"


# -- one-line errors --------------------------------------------------------------------
def assert_one_line_error(capsys, argv, *fragments):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"sopi {argv[0]}"), lines[0]
    assert "Traceback" not in out + err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def test_fit_nan_cell(tmp_path, capsys):
    data = tmp_path / "nan.csv"
    data.write_text("v,y\n1,2\n3,nan\n5,6\n", encoding="utf-8")
    assert_one_line_error(capsys, ["fit", data, "-o", tmp_path / "m.json"], "nan.csv", "'y'")
    assert not (tmp_path / "m.json").exists()


def test_fit_text_cell(tmp_path, capsys):
    data = tmp_path / "text.csv"
    data.write_text("v,y\n1,2\n3,oops\n", encoding="utf-8")
    assert_one_line_error(capsys, ["fit", data, "-o", tmp_path / "m.json"], "oops")


def test_fit_missing_column(tmp_path, capsys):
    data = write_csv(tmp_path / "only_y.csv", {"y": np.arange(50.0)})
    assert_one_line_error(capsys, ["fit", data, "-o", tmp_path / "m.json"], "'v'")


def test_fit_unreadable_files(tmp_path, capsys):
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00\x81\x80garbage")
    assert_one_line_error(capsys, ["fit", binary, "-o", tmp_path / "m.json"], "binary.csv")
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"not a zip archive at all" * 8)
    assert_one_line_error(capsys, ["fit", corrupt, "-o", tmp_path / "m.json"], "corrupt.npz")
    unknown = tmp_path / "data.xlsx"
    unknown.write_bytes(b"PK\x03\x04")
    assert_one_line_error(capsys, ["fit", unknown, "-o", tmp_path / "m.json"], ".xlsx")


def test_fit_nonexistent_file(tmp_path, capsys):
    missing = tmp_path / "absent.csv"
    assert_one_line_error(capsys, ["fit", missing, "-o", tmp_path / "m.json"], "absent.csv")


def test_fit_data_that_cannot_be_fitted(tmp_path, capsys):
    few = write_csv(tmp_path / "few.csv", {"v": [1.0, 2.0, 3.0], "y": [1.0, 2.0, 3.0]})
    assert_one_line_error(capsys, ["fit", few, "-o", tmp_path / "m.json"], "too few")
    k = np.arange(200.0)
    flat = write_csv(tmp_path / "flat.csv", {"v": np.full(200, 7.0), "y": k})
    assert_one_line_error(capsys, ["fit", flat, "-o", tmp_path / "m.json"], "constant")
    good = write_csv(tmp_path / "good.csv", {"v": np.sin(k / 9), "y": np.sin(k / 9)})
    assert_one_line_error(capsys, ["fit", good, "-o", tmp_path / "m.json", "-n", "0"], "n")
    missing_dir = tmp_path / "no" / "such" / "dir" / "m.json"
    assert_one_line_error(capsys, ["fit", good, "-o", missing_dir])


def test_model_file_that_is_not_json(pipeline, tmp_path, capsys):
    bad = tmp_path / "model.json"
    bad.write_text("this is { not json", encoding="utf-8")
    assert_one_line_error(capsys, ["compensate", bad, "-o", tmp_path / "c.json"], "JSON")
    target = write_csv(tmp_path / "d.csv", {"y": np.arange(10.0)})
    assert_one_line_error(capsys, ["apply", bad, target, "-o", tmp_path / "o.csv"], "JSON")
    assert_one_line_error(capsys, ["plot", pipeline["data"], bad, "-o", tmp_path / "p.png"])


def test_model_files_that_are_json_but_no_model(tmp_path, capsys):
    for i, text in enumerate(["[1, 2, 3]", '{"schema": "sopi-fit", "version": 1}', "{}"]):
        bad = tmp_path / f"model{i}.json"
        bad.write_text(text, encoding="utf-8")
        assert_one_line_error(capsys, ["compensate", bad, "-o", tmp_path / "c.json"])


def test_nonexistent_model_file(tmp_path, capsys):
    target = write_csv(tmp_path / "d.csv", {"y": np.arange(10.0)})
    missing = tmp_path / "missing.json"
    assert_one_line_error(capsys, ["compensate", missing, "-o", tmp_path / "c.json"])
    assert_one_line_error(capsys, ["apply", missing, target, "-o", tmp_path / "o.csv"])


def test_compensating_a_compensator_is_refused(pipeline, tmp_path, capsys):
    comp = pipeline["dir"] / "comp.json"
    assert_one_line_error(capsys, ["compensate", comp, "-o", tmp_path / "c2.json"], "compensator")


def test_apply_and_plot_with_bad_data(pipeline, tmp_path, capsys):
    nan = tmp_path / "nan.csv"
    nan.write_text("# fs = 100\nv,y\n1,2\nnan,3\n", encoding="utf-8")
    fit = pipeline["dir"] / "fit.json"
    assert_one_line_error(capsys, ["apply", fit, nan, "-o", tmp_path / "o.csv"], "'v'")
    only_y = write_csv(tmp_path / "only_y.csv", {"y": np.arange(10.0)})
    assert_one_line_error(capsys, ["apply", fit, only_y, "-o", tmp_path / "o.csv"], "'v'")
    assert_one_line_error(capsys, ["plot", only_y, "-o", tmp_path / "p.png"], "'v'")
    assert not (tmp_path / "p.png").exists()


# -- real processes -------------------------------------------------------------------
def test_python_dash_m_sopi_help(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "sopi", "--help"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert "usage: sopi" in done.stdout
    for command in ("demo", "reproduce", "fit", "compensate", "apply", "plot"):
        assert command in done.stdout


def test_python_dash_m_sopi_error_exit_status(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "sopi", "fit", "absent.csv", "-o", "m.json"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=60,
    )
    assert done.returncode == 1
    assert done.stderr.strip().startswith("sopi fit")
    assert len(done.stderr.strip().splitlines()) == 1
    assert "Traceback" not in done.stderr


@pytest.mark.skipif(shutil.which("sopi") is None, reason="the sopi console script is not on PATH")
def test_console_script(tmp_path):
    exe = shutil.which("sopi")
    done = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "usage: sopi" in done.stdout
    bad = tmp_path / "bad.csv"
    bad.write_text("v,y\n1,x\n", encoding="utf-8")
    done = subprocess.run(
        [exe, "fit", str(bad), "-o", str(tmp_path / "m.json")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sopi fit")
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize(
    "family", ["play", "generalized", "modified", "rate-dependent", "preisach", "kp", "bouc-wen"]
)
def test_every_family_fits_compensates_and_applies_from_the_cli(pipeline, tmp_path, family):
    """`sopi fit --model FAMILY`, then `sopi compensate` and `sopi apply`: one line each,
    no traceback, and the command drives the fitted model along the desired trajectory."""
    d = pipeline["dir"]
    model_path, comp_path = tmp_path / "m.json", tmp_path / "c.json"
    code, out, err = run(
        ["fit", pipeline["data"], "-o", model_path, "--model", family, "--warmup", WARMUP]
    )
    assert code == 0, err
    fit = sopi.load(model_path)
    assert (
        type(fit.model).__name__
        == {
            "play": "PlayModel",
            "generalized": "GeneralizedPlayModel",
            "modified": "ModifiedPlayModel",
            "rate-dependent": "RateDependentPlayModel",
            "preisach": "PreisachModel",
            "kp": "KPModel",
            "bouc-wen": "BoucWenModel",
        }[family]
    )
    code, out, err = run(["compensate", model_path, "-o", comp_path])
    assert code == 0 and "compensator" in out and "Traceback" not in err, err
    t = pipeline["t"]
    desired = fit.predict(OFFSET + 30.0 * np.sin(2 * np.pi * t))  # reachable by construction
    target = write_csv(tmp_path / "desired.csv", {"t": t, "y": desired})
    code, out, err = run(["apply", comp_path, target, "-o", tmp_path / "cmd.csv"])
    assert code == 0, err
    command = sopi.io.read(tmp_path / "cmd.csv").v
    bound = fit.model.compensator().accuracy + 1e-9 * float(np.max(np.abs(desired)))
    assert np.max(np.abs(fit.predict(command) - desired)) <= bound
    assert d.exists()


def test_fit_takes_the_sample_rate_from_the_command_line(pipeline, tmp_path):
    t, v, y = pipeline["t"], pipeline["v"], pipeline["y"]
    data = write_csv(tmp_path / "no_time.csv", {"v": v, "y": y})
    code, _, err = run(["fit", data, "-o", tmp_path / "m.json", "--model", "rate-dependent"])
    assert code == 1 and "--fs" in err
    code, _, err = run(
        ["fit", data, "-o", tmp_path / "m.json", "--model", "rate-dependent", "--fs", FS]
    )
    assert code == 0, err
    assert sopi.load(tmp_path / "m.json").fs == FS
    assert len(t) == len(v)


@pytest.mark.parametrize("name", ["bouc-wen", "kp", "preisach", "generalized", "series"])
def test_compensate_takes_a_bare_model_file_of_any_family(tmp_path, name):
    # a file written by model.save(), not by sopi fit: no offsets, any family
    from zoo import MODELS

    m = MODELS[name]()
    m.save(tmp_path / "m.json")
    code, out, err = run(
        ["compensate", tmp_path / "m.json", "-o", tmp_path / "c.json", "--no-limits"]
    )
    assert code == 0 and "compensator" in out, err
    comp = sopi.load(tmp_path / "c.json")
    y = m(np.linspace(-3.0, 3.0, 200))  # reachable by construction
    bound = m.compensator().accuracy + 1e-9 * (1 + float(np.max(np.abs(y))))
    assert np.max(np.abs(m(comp.predict(y)) - y)) <= bound
    # a compensator's own file is refused in one line, naming what it holds (a series
    # reads as a plant: its file does not say which way it maps)
    if name == "series":
        return
    m.compensator().save(tmp_path / "mc.json")
    code, out, err = run(["compensate", tmp_path / "mc.json", "-o", tmp_path / "x.json"])
    assert code == 1 and "compensator already" in err and "Traceback" not in err


def test_a_warning_is_one_line_of_the_command(pipeline, tmp_path):
    # creep lags on a record without holds warn; Python's own format printed the file,
    # the line and the source line of the call as well
    code, out, err = run(["fit", pipeline["data"], "-o", tmp_path / "m.json", "--creep", "1"])
    assert code == 0, err
    lines = [line for line in err.splitlines() if "IdentificationWarning" in line]
    assert len(lines) == 1 and lines[0].startswith("sopi fit: IdentificationWarning: ")
    assert "holds still nowhere" in lines[0] and ".py:" not in err


def test_fit_refuses_n_for_a_family_without_operators(pipeline, tmp_path):
    # -n was silently ignored for the grid families and Bouc-Wen
    for family in ("preisach", "kp", "bouc-wen"):
        code, out, err = run(
            ["fit", pipeline["data"], "-o", tmp_path / "m.json", "--model", family, "-n", "5"]
        )
        assert code == 1 and "-n (play operators) does not apply" in err, err
    # --family (the play model's weights) was silently dropped for the other families
    code, out, err = run(
        [
            "fit",
            pipeline["data"],
            "-o",
            tmp_path / "m.json",
            "--model",
            "kp",
            "--family",
            "exponential",
        ]
    )
    assert code == 1 and "--family exponential (the play model's weights)" in err, err
    code, out, err = run(
        ["fit", pipeline["data"], "-o", tmp_path / "m.json", "--family", "exponential"]
    )
    assert code == 0, err
    with pytest.raises(sopi.ParameterError, match="fs"):
        sopi.fit_play(np.arange(10.0), np.arange(10.0), fs=-1.0)
