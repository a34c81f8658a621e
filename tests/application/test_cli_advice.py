"""The command line follows compare's advice: version, help, progress, the compensator
column, figures only when asked, and plot refusing a compensator."""

from __future__ import annotations

import numpy as np
import pytest
from reference import piecewise_monotone

import sopi
from sopi.cli import main

PLANT = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    d = tmp_path_factory.mktemp("advice")
    u = piecewise_monotone(np.random.default_rng(0), n_samples=3000, scale=40.0, start=0.0)
    sopi.io.write(d / "r.csv", sopi.io.Measurement(v=50 + u, y=7 + PLANT(u), fs=1000.0))
    return d


def test_version_and_bare_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and sopi.__version__ in capsys.readouterr().out
    assert main([]) == 0
    assert "COMMAND" in capsys.readouterr().out


def test_compare_shows_progress_and_compensator_speed_and_writes_its_figure(
    record, capsys, monkeypatch
):
    monkeypatch.chdir(record)
    assert main(["compare", str(record / "r.csv"), "--no-figure"]) == 0
    captured = capsys.readouterr()
    assert "[1/" in captured.err and "fitting" in captured.err and " s" in captured.err
    assert "compensator (Msamples/s)" in captured.out
    assert "among the families with a compensator" in captured.out
    assert not list(record.glob("*.png"))
    # unasked, the figure goes to sopi-compare.png in the working directory
    pytest.importorskip("matplotlib")
    assert main(["compare", str(record / "r.csv")]) == 0
    assert "wrote sopi-compare.png" in capsys.readouterr().out
    assert [p.name for p in record.glob("*.png")] == ["sopi-compare.png"]


def test_plot_refuses_a_compensator_file(record, capsys):
    d = str(record)
    assert main(["fit", f"{d}/r.csv", "-o", f"{d}/fit.json"]) == 0
    assert main(["compensate", f"{d}/fit.json", "-o", f"{d}/comp.json"]) == 0
    capsys.readouterr()
    assert main(["plot", f"{d}/r.csv", f"{d}/comp.json", "-o", f"{d}/p.png"]) == 1
    err = capsys.readouterr().err
    assert "holds a compensator" in err and "Traceback" not in err
