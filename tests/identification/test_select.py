"""sopi.fit across families, sopi.compare and the `sopi compare` command."""

import numpy as np
import pytest
from reference import piecewise_monotone

import sopi
from sopi.cli import main


def record(model, seed, offset_in=50.0, offset_out=7.0, n=3000):
    rng = np.random.default_rng(seed)
    u = piecewise_monotone(rng, n_samples=n, scale=35.0, start=0.0)
    return offset_in + u, offset_out + model(u)


def test_each_family_fits_data_of_its_own_kind():
    bw = sopi.BoucWenModel(1.06, 0.2, 0.04, 0.02)
    v, y = record(bw, 1)
    f = sopi.fit(v, y, model="bouc-wen")
    assert f.peak_percent_error < 1e-4
    assert np.allclose(f.model.parameters, bw.parameters, rtol=1e-4)
    assert f.input_offset == 50.0 and abs(f.output_offset - 7.0) < 1e-6
    pi = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    v, y = record(pi, 2)
    f = sopi.fit(v, y, model="play", n=10, family="exponential")
    assert f.peak_percent_error < 1e-6


def test_fitted_bouc_wen_compensates():
    bw = sopi.BoucWenModel(1.06, 0.2, 0.04, 0.02)
    v, y = record(bw, 3)
    f = sopi.fit(v, y, model="bouc-wen")
    y_d = 7.0 + 30 * np.sin(np.linspace(0, 12, 2000))
    # beyond the range the fit saw: the exact inverse extrapolates when asked to
    with pytest.warns(sopi.RangeWarning, match="leave the output range"):
        command = f.compensate(y_d, limits=None)
    achieved = 7.0 + bw(command - 50.0)
    assert np.max(np.abs(achieved - y_d)) < 1e-4


def test_unknown_and_planned_families():
    v, y = record(sopi.PlayModel([1.0], [0.5], 1.0), 4, n=200)
    with pytest.raises(ValueError, match="unknown model family"):
        sopi.fit(v, y, model="nonsense")
    with pytest.raises(TypeError):
        sopi.fit(v, y, model="bouc-wen", n=3)


def test_compare_picks_the_generating_family():
    bw = sopi.BoucWenModel(1.1, 0.45, 0.05, 0.0)
    v, y = record(bw, 5)
    v2, y2 = record(bw, 6)
    c = sopi.compare(v, y, holdout=(v2, y2))
    assert c.best == "Bouc-Wen"
    labels = [row[0] for row in c.rows]
    assert len(labels) == len(sopi.select.CANDIDATES) and "Bouc-Wen (best)" in c.table()
    for _, f, train, test in c.rows:
        e = f.predict(v2) - y2
        assert test.peak == pytest.approx(np.max(np.abs(e)))
        assert train.rms == pytest.approx(np.sqrt(np.mean((f.prediction - y) ** 2)))


def test_compare_command(tmp_path, capsys):
    act = sopi.SimulatedActuator(seed=1)
    fs = 2000.0
    t = np.arange(0, 2, 1 / fs)
    for name, v in (
        ("a.csv", 50 + 5 * np.sin(np.pi * t) + 35 * np.sin(2 * np.pi * t)),
        ("b.csv", 50 + 40 * np.sin(2 * np.pi * t)),
    ):
        sopi.io.write(tmp_path / name, sopi.io.Measurement(v=v, y=act.measure(v, fs), fs=fs))
    code = main(
        [
            "compare",
            str(tmp_path / "a.csv"),
            "--holdout",
            str(tmp_path / "b.csv"),
            "--warmup",
            "500",
            "-o",
            str(tmp_path / "cmp.png"),
        ]
    )
    out = capsys.readouterr()
    assert code == 0
    assert "holdout RMS" in out.out and "best:" in out.out
    assert (tmp_path / "cmp.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code = main(["compare", str(tmp_path / "missing.csv"), "-o", str(tmp_path / "x.png")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and err[0].startswith("sopi compare")


@pytest.mark.filterwarnings("ignore:the input turns:sopi.IdentificationWarning")  # a short record
@pytest.mark.parametrize("family", ["preisach", "kp"])
def test_grid_families_through_fit(family, tmp_path):
    grid = np.linspace(-35, 35, 8)
    rng = np.random.default_rng(9)
    weights = rng.uniform(0.0, 1.0, 36)
    truth = (
        sopi.PreisachModel(grid, weights, 0.4)
        if family == "preisach"
        else sopi.KPModel(grid, weights, 10.0, 0.4)
    )
    u = piecewise_monotone(rng, n_samples=2000, scale=34.0, start=0.0)
    options = {"grid": grid} if family == "preisach" else {"grid": grid, "a": 10.0}
    f = sopi.fit(50 + u, 2 + truth(u), model=family, **options)
    assert f.peak_percent_error < 1e-6
    f.save(tmp_path / "f.json")
    back = sopi.load(tmp_path / "f.json")
    assert np.allclose(back.predict(50 + u), f.predict(50 + u), rtol=0, atol=1e-12)
    # weights of relays/kernels the record never tells apart are not unique, so compensate
    # through the fitted model itself: that checks the offsets and the inverse
    y_d = 2 + truth(0.5 * u[:300])
    achieved = f.predict(f.compensate(y_d))
    bound = f.model.compensator().accuracy if family == "preisach" else 1e-9
    assert np.max(np.abs(achieved - y_d)) <= bound + 1e-9


def test_python_models_are_refused_by_series_and_bank():
    class PythonModel(sopi.models.Model):
        """A model that runs in Python, without a core model."""

        def __init__(self) -> None:
            pass

    g = PythonModel()
    with pytest.raises(TypeError, match="must build its core model"):
        sopi.series(g, sopi.PlayModel([1.0], [0.5], 1.0))
    with pytest.raises(TypeError, match="a bank takes sopi models"):
        sopi.Bank([g])
    with pytest.raises(TypeError, match="got str"):
        sopi.series("play")
    # the generalized family runs in the core now
    lin = sopi.envelopes.Linear()
    gen = sopi.GeneralizedPlayModel([1.0], [0.5], lin, lin, 1)
    v = np.linspace(0, 3, 20)
    assert np.array_equal(sopi.Bank([gen])(v[None])[0], gen(v))
    assert np.array_equal(
        sopi.series(gen, sopi.PlayModel([1.0], [0.5], 1.0))(v),
        sopi.PlayModel([1.0], [0.5], 1.0)(gen(v)),
    )


@pytest.mark.parametrize("family", sorted(sopi.select.FAMILIES))
@pytest.mark.parametrize("data", ["stage", "noisy"])
def test_every_fit_gives_a_model_with_a_compensator(family, data):
    """Whatever the data the fit accepts, a fitted model of every family has a
    compensator: on a simulated stage's record and on a sensor whose noise is as large as
    the signal, `fit.compensate` runs and gives finite commands within the fitted input
    range (each fit searches only invertible models, with a margin; the command path
    clamps to what the fit saw)."""
    fs = 2_000.0
    t = np.arange(0, 2, 1 / fs)
    v = 50 + 30 * np.sin(2 * np.pi * t) + 8 * np.sin(2 * np.pi * 7 * t)
    if data == "stage":
        y = sopi.SimulatedActuator(seed=2).measure(v, fs)
    else:
        y = 0.01 * (v - 50) + 0.3 * np.random.default_rng(3).standard_normal(len(t))
    f = sopi.fit(v, y, model=family, fs=fs if family == "rate-dependent" else None)
    command = f.compensate(f.predict(v))
    assert np.all(np.isfinite(command))
    lo, hi = np.min(v), np.max(v)
    margin = 0.05 * (hi - lo)
    assert np.all((command >= lo - margin) & (command <= hi + margin))
    comp = f.model.compensator()
    assert comp.accuracy >= 0.0
