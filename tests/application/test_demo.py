"""`sopi demo`: the whole pipeline on the simulated stage, through the command line
(`sopi demo --quick --out DIR`) and through `sopi.demo.run_demo`."""

import re
from contextlib import redirect_stderr, redirect_stdout
from io import StringIO

import numpy as np
import pytest

import sopi
from sopi.cli import main
from sopi.demo import run_demo

QUICK = {"fs": 2000.0, "duration": 2.0}  # what --quick uses
SIGNALS = {
    "40 sin(2 pi t)": lambda t: 40.0 * np.sin(2 * np.pi * t),
    "40 sin(10 pi t)": lambda t: 40.0 * np.sin(10 * np.pi * t),
    "5 sin(pi t) + 35 sin(2 pi t)": lambda t: (
        5.0 * np.sin(np.pi * t) + 35.0 * np.sin(2 * np.pi * t)
    ),
}
FIGURES = ["loops.png", "errors.png", "densities.png", "identification.png"]
EXACT = ["exact inverse (paper model)", "exact inverse (free model)"]


@pytest.fixture(scope="module")
def cli_demo(tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("demo") / "results"
    out, err = StringIO(), StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main(["demo", "--quick", "--out", str(out_dir)])
    return code, out.getvalue(), err.getvalue(), out_dir


@pytest.fixture(scope="module")
def quick_numbers(tmp_path_factory):
    messages = []
    result = run_demo(
        tmp_path_factory.mktemp("numbers"), plots=False, progress=messages.append, **QUICK
    )
    return result, messages


def uncompensated_here(name):
    """The quick demo's uncompensated error, recomputed from the stage directly."""
    fs, duration = QUICK["fs"], QUICK["duration"]
    t = np.arange(0.0, duration, 1.0 / fs)
    warmup = int(min(1.0, duration / 4) * fs)
    s = SIGNALS[name](t)
    y = sopi.SimulatedActuator(seed=0).measure(50.0 + s, fs)
    return 100 * np.max(np.abs(y[warmup:] - 50.0 - s[warmup:])) / np.max(np.abs(s[warmup:]))


# -- the command -----------------------------------------------------------------------
def test_demo_command_succeeds_and_says_where_the_files_are(cli_demo):
    code, out, err, out_dir = cli_demo
    assert code == 0, err
    assert "Traceback" not in out + err
    assert str(out_dir.resolve()) in out
    assert "report.md" in out
    for heading in ("Table 3.1", "Table 3.4", "Table 4.3"):
        assert heading in out
    assert err.strip(), "progress messages go to stderr"


def test_demo_report_has_the_three_tables(cli_demo):
    *_, out_dir = cli_demo
    report = (out_dir / "report.md").read_text(encoding="utf-8")
    headings = re.findall(r"^#+ (Table \d\.\d)", report, flags=re.MULTILINE)
    assert headings == ["Table 3.1", "Table 3.4", "Table 4.3"]
    for name in SIGNALS:
        assert name in report
    # the paper's Table 3.1 values beside the stage's
    for printed in ("14.65", "15.44", "16.18"):
        assert printed in report
    for figure in FIGURES:
        assert f"({figure})" in report  # linked from the report


def test_demo_table_3_1_holds_the_stage_errors(cli_demo):
    *_, out_dir = cli_demo
    report = (out_dir / "report.md").read_text(encoding="utf-8")
    table = report[report.index("Table 3.1") : report.index("Table 3.4")]
    for name in SIGNALS:
        (line,) = [r for r in table.splitlines() if r.startswith(f"| {name} |")]
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert float(cells[1]) == pytest.approx(uncompensated_here(name), abs=0.006)


@pytest.mark.parametrize("figure", FIGURES)
def test_demo_figures_are_real_images(cli_demo, figure):
    pytest.importorskip("matplotlib")
    import matplotlib.image

    *_, out_dir = cli_demo
    path = out_dir / figure
    raw = path.read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(raw) > 10_000
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert np.ptp(image[..., :3]) > 0.5


# -- the numbers ------------------------------------------------------------------------
def test_quick_demo_uncompensated_error_is_12_to_16_percent(quick_numbers):
    result, _ = quick_numbers
    assert set(result.uncompensated) == set(SIGNALS)
    for name, pct in result.uncompensated.items():
        assert 12.0 <= pct <= 16.0, (name, pct)
        assert pct == pytest.approx(uncompensated_here(name), rel=1e-12)


@pytest.mark.parametrize("label", EXACT)
def test_quick_demo_exact_inverse_is_at_least_four_times_better(quick_numbers, label):
    result, _ = quick_numbers
    errors = result.compensated[label]
    assert set(errors) == set(SIGNALS)
    for name, pct in errors.items():
        assert 0.0 < pct * 4 <= result.uncompensated[name], (label, name, pct)


def test_quick_demo_fitted_sopi_helps(quick_numbers):
    result, _ = quick_numbers
    for name, pct in result.compensated["fitted SOPI (4.4)"].items():
        assert pct < result.uncompensated[name], name


def test_demo_is_deterministic_and_plots_do_not_change_the_numbers(cli_demo, quick_numbers):
    """The command (with figures) and run_demo (without) share seed and settings."""
    _, out, _, out_dir = cli_demo
    result, _ = quick_numbers
    report = (out_dir / "report.md").read_text(encoding="utf-8")
    # Tables 3.1, 3.4, 4.3 and the model comparison of sopi compare
    assert len(result.tables) == 4
    assert any(title.startswith("Model comparison") for title in result.tables)
    for table in result.tables.values():
        assert table in report
        assert table in out


def test_plots_false_writes_the_report_without_figures(quick_numbers):
    result, messages = quick_numbers
    assert result.figures == []
    assert result.report is not None and result.report.is_file()
    assert result.report.name == "report.md"
    assert list(result.out.glob("*.png")) == []
    report = result.report.read_text(encoding="utf-8")
    assert "Table 3.1" in report and "Table 4.3" in report
    assert "![" not in report
    assert messages, "progress went to the callback"
