"""The creep model (a play model plus first-order creep lags), its exact compensator and
its fit, against a numpy reference written from the equations."""

from __future__ import annotations

import pickle
import warnings

import numpy as np
import pytest
from reference import piecewise_monotone

import sopi
from sopi.cli import main

FS = 1000.0
PLAY = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
C, TAU = [0.02, 0.03], [0.3, 4.0]
MODEL = sopi.CreepModel(PLAY, C, TAU, FS)
MODEL_OUT = sopi.CreepModel(PLAY, C, TAU, FS, on="output")


def reference(u, play, c, tau, fs, on="input"):
    """y_k = PI[u]_k + sum_i c_i x_{i,k}, x_{i,k} = a_i x_{i,k-1} + (1 - a_i) u_k (or
    PI[u]_k in place of u_k, on the output)."""
    a = np.exp(-1.0 / (np.asarray(tau) * fs))
    x = np.zeros(len(c))
    h = play(u)
    y = np.empty(len(u))
    for k, uk in enumerate(u):
        x = a * x + (1 - a) * (uk if on == "input" else h[k])
        y[k] = h[k] + np.dot(c, x)
    return y


def record():
    """Holds, steps and sines from rest, as a creep test would drive a stage."""
    s = np.arange(10_000) / FS
    return np.concatenate(
        [
            np.zeros(100),
            np.full(5000, 30.0),
            np.full(5000, -20.0),
            45 * np.sin(2 * np.pi * 0.5 * s),
            np.full(10_000, 10.0),
            np.full(10_000, 40.0),
            -45 * np.sin(2 * np.pi * 0.5 * s),
        ]
    )


def test_model_matches_the_equations_and_creeps_after_a_step():
    u = piecewise_monotone(np.random.default_rng(1), n_samples=4000, scale=40.0, start=0.0)
    want = reference(u, PLAY, C, TAU, FS)
    np.testing.assert_allclose(MODEL(u), want, rtol=0, atol=1e-11)
    step = np.concatenate([np.zeros(5), np.full(60_000, 10.0)])
    y = MODEL(step) - PLAY(step)
    assert 0 < y[6] < y[1000] < y[-1]
    assert y[-1] == pytest.approx(10 * sum(C), rel=1e-4)  # settles at the full creep gain


def test_compensator_is_exact_and_streams():
    comp = MODEL.compensator()
    assert isinstance(comp, sopi.CreepCompensator) and comp.plant == MODEL
    target = piecewise_monotone(np.random.default_rng(2), n_samples=5000, scale=30.0, start=0.0)
    command = comp(target)
    np.testing.assert_allclose(MODEL(command), target, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sopi.series(comp, MODEL)(target), target, rtol=0, atol=1e-9)
    y1, s = comp.simulate(target[:1234])
    y2, _ = comp.simulate(target[1234:], s)
    np.testing.assert_array_equal(np.concatenate([y1, y2]), command)
    st = comp.stream()
    np.testing.assert_array_equal([st.step(x) for x in target[:300]], command[:300])
    assert comp.state_from_array(s.to_array()) == s
    assert pickle.loads(pickle.dumps(s)) == s
    assert len(s.lags) == 2
    assert comp.compensator() == MODEL
    both = MODEL(np.stack([target, -target]))
    np.testing.assert_array_equal(both[1], MODEL(-target))


def test_creep_on_the_output_matches_the_equations_and_inverts_exactly(tmp_path):
    u = piecewise_monotone(np.random.default_rng(3), n_samples=4000, scale=40.0, start=0.0)
    want = reference(u, PLAY, C, TAU, FS, on="output")
    np.testing.assert_allclose(MODEL_OUT(u), want, rtol=0, atol=1e-11)
    assert np.max(np.abs(MODEL_OUT(u) - MODEL(u))) > 0.02  # the placement matters
    comp = MODEL_OUT.compensator()
    assert comp.on == "output" and comp.plant == MODEL_OUT and comp.plant != MODEL
    command = comp(u)
    np.testing.assert_allclose(MODEL_OUT(command), u, rtol=0, atol=1e-9)
    st = comp.stream()
    np.testing.assert_array_equal([st.step(x) for x in u[:300]], command[:300])
    y1, s = comp.simulate(u[:1000])
    y2, _ = comp.simulate(u[1000:], s)
    np.testing.assert_array_equal(np.concatenate([y1, y2]), command)
    comp.save(tmp_path / "c.json")
    assert sopi.load(tmp_path / "c.json") == comp
    assert pickle.loads(pickle.dumps(MODEL_OUT)) == MODEL_OUT
    assert "on='output'" in repr(MODEL_OUT)


def test_files_from_before_the_placement_load_as_creep_on_the_input(tmp_path):
    import json

    MODEL.save(tmp_path / "m.json")
    d = json.loads((tmp_path / "m.json").read_text())
    del d["on"]  # what the version before "on" wrote
    (tmp_path / "old.json").write_text(json.dumps(d))
    back = sopi.load(tmp_path / "old.json")
    assert back == MODEL and back.on == "input"
    d["on"] = "sideways"
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match="'on'"):
        sopi.load(tmp_path / "bad.json")
    with pytest.raises(sopi.ParameterError, match="'input' or 'output'"):
        sopi.CreepModel(PLAY, C, TAU, FS, on="sideways")
    with pytest.raises(sopi.ParameterError, match="creep_on"):
        sopi.fit(50 + record()[:5000], MODEL(record()[:5000]), creep=True, fs=FS, creep_on="x")


def test_save_load_and_errors(tmp_path):
    sopi.series(MODEL.compensator(), MODEL).save(tmp_path / "m.json")
    back = sopi.load(tmp_path / "m.json")
    u = np.linspace(-20, 20, 500)
    np.testing.assert_array_equal(back(u), sopi.series(MODEL.compensator(), MODEL)(u))
    assert pickle.loads(pickle.dumps(MODEL)) == MODEL
    with pytest.raises(sopi.ParameterError, match=">= 0"):
        sopi.CreepModel(PLAY, [-0.1], [1.0], FS)
    with pytest.raises(sopi.ParameterError, match="> 0 s"):
        sopi.CreepModel(PLAY, [0.1], [0.0], FS)
    with pytest.raises(sopi.ParameterError, match="sample rate"):
        sopi.CreepModel(PLAY, [0.1], [1.0], -1.0)
    with pytest.raises(sopi.LengthMismatchError):
        sopi.CreepModel(PLAY, [0.1, 0.2], [1.0], FS)
    tanh = sopi.envelopes.Tanh(10.0, 0.1, 0.0, 0.0)
    generalized = sopi.GeneralizedPlayModel(PLAY.thresholds, PLAY.weights, tanh, tanh)
    with pytest.raises(sopi.ParameterError, match="GeneralizedPlayModel has none.*on='output'"):
        sopi.CreepModel(generalized, [0.1], [1.0], FS)
    with pytest.raises(sopi.ParameterError, match="hysteresis model.*stop"):
        sopi.CreepModel(PLAY.as_stop(), [0.1], [1.0], FS, on="output")
    with pytest.raises(TypeError, match="sopi model"):
        sopi.CreepModel(PLAY.__call__, [0.1], [1.0], FS, on="output")  # type: ignore[arg-type]
    rate = sopi.RateDependentPlayModel(PLAY.thresholds, PLAY.weights, PLAY.q, 1e-4, fs=2 * FS)
    with pytest.raises(sopi.ParameterError, match="one sample rate"):
        sopi.CreepModel(rate, [0.1], [1.0], FS, on="output")
    not_invertible = sopi.PlayModel([1.0], [-1.0], 0.5)
    with pytest.raises(sopi.NotInvertibleError):
        sopi.CreepModel(not_invertible, [0.1], [1.0], FS).compensator()


@pytest.mark.parametrize("model", [MODEL, MODEL_OUT], ids=["on-input", "on-output"])
def test_fit_recovers_hysteresis_and_creep_together(model):
    u = record()
    y = 5 + model(u)
    f = sopi.fit(
        50 + u,
        y,
        creep=True,
        fs=FS,
        thresholds=PLAY.thresholds,
        time_constants=TAU,
        creep_on=model.on,
    )
    assert isinstance(f.model, sopi.CreepModel) and f.model.on == model.on
    np.testing.assert_allclose(f.model.weights, C, rtol=1e-6)
    np.testing.assert_allclose(f.model.hysteresis.weights, PLAY.weights, rtol=1e-6)
    assert f.peak_error < 1e-8


@pytest.mark.parametrize("warmup", [0, 40_000], ids=["all", "warmup-past-a-block"])
def test_fit_without_holds_recovers_creep_on_the_output(warmup):
    """No sample holds still: the weights come from the whole record (exact data, so the
    alternating fit must still find the model), also past a warmup longer than one block
    of the Gram matrix's rows."""
    s = np.arange(60_000) / FS
    u = 40 * np.sin(2 * np.pi * 0.2 * s) * (1 - 0.6 * np.cos(2 * np.pi * 0.03 * s))
    assert not sopi.creep.holds(u, FS)
    with pytest.warns(sopi.IdentificationWarning, match="holds still nowhere"):
        f = sopi.fit(
            50 + u,
            5 + MODEL_OUT(u),
            creep=True,
            fs=FS,
            thresholds=PLAY.thresholds,
            time_constants=TAU,
            warmup=warmup,
            input_offset=50.0,
        )
    np.testing.assert_allclose(f.model.weights, C, rtol=1e-5)
    np.testing.assert_allclose(f.model.hysteresis.weights, PLAY.weights, rtol=1e-5)
    assert f.output_offset == pytest.approx(5.0, abs=1e-6)


def test_an_output_zero_far_beyond_its_span_keeps_the_creep_fit():
    # lags on the output: 1e6 with a span of 1e-7 left nothing of the span in the
    # normal equations (relative residual 0.37); about the output's mean it fits to the
    # data's own rounding
    h = sopi.PlayModel([0, 5, 10, 15, 20], [0.5, 0.3, 0.2, 0.15, 0.1], 0.6)
    creep = sopi.CreepModel(h, [0.05, 0.1], [0.1, 1.0], 1000.0, on="output")
    t = np.arange(4000) / 1000.0
    u = np.concatenate(
        [30 * np.sin(np.pi * t), np.zeros(2000), 20 * np.sin(0.6 * np.pi * t[:2000])]
    )
    for offset in (0.0, 1e6):
        y = offset + 1e-9 * creep(u)
        f = sopi.fit(
            u, y, creep=True, fs=1000.0, thresholds=[5, 10, 15, 20], time_constants=[0.1, 1.0]
        )
        residual = np.sqrt(np.mean((f.prediction - y) ** 2)) / np.std(y)
        assert residual < 5e-3, (offset, residual)
        np.testing.assert_allclose(f.model.weights, [0.05, 0.1], rtol=0.1)


def test_creep_cuts_the_tracking_error_of_a_creeping_stage():
    u = record()
    y = 5 + MODEL(u) + 0.005 * np.random.default_rng(0).standard_normal(len(u))
    with_creep = sopi.fit(50 + u, y, creep=3, fs=FS)
    without = sopi.fit(50 + u, y, fs=FS)
    assert with_creep.norm_percent_error < 0.5 * without.norm_percent_error
    tt = np.arange(30_000) / FS
    trajectory = np.where(tt < 10, 20.0, -10.0) * (tt > 0.05) + 10 * np.sin(2 * np.pi * 0.3 * tt)
    y_d = 5 + MODEL(trajectory)

    def tracking(fit):
        return np.max(np.abs(5 + MODEL(fit.compensate(y_d) - 50) - y_d))

    assert tracking(with_creep) < 0.5 * tracking(without)  # on a grid of time constants


def test_fit_with_creep_needs_fs_and_lags_of_the_output_without_a_linear_term():
    u = record()[:5000]
    # a missing sample rate is a ParameterError (a ValueError) and a TypeError as before
    for err in (sopi.MissingSampleRateError, sopi.ParameterError, TypeError):
        with pytest.raises(err, match="sample rate"):
            sopi.fit(50 + u, MODEL(u), creep=True)
    with pytest.raises(sopi.MissingSampleRateError, match="sample rate"):
        sopi.fit(50 + u, MODEL(u), model="rate-dependent")
    for family in ("modified", "generalized"):
        with pytest.raises(sopi.ParameterError, match=f"creep_on='input'.*model='{family}'"):
            sopi.fit(50 + u, MODEL(u), model=family, creep=True, fs=FS, creep_on="input")
    with pytest.raises(sopi.ParameterError, match="free weights.*'exponential'"):
        sopi.fit(50 + u, MODEL(u), creep=True, fs=FS, family="exponential")
    with pytest.raises(TypeError, match="unknown options for the kp fit with creep"):
        sopi.fit(50 + u, MODEL(u), model="kp", creep=True, fs=FS, zones=3)
    with pytest.raises(TypeError, match="unknown options"):
        sopi.fit(50 + u, MODEL(u), creep=True, fs=FS, levels=3)


def _families() -> dict[str, sopi.Model]:
    """A model of each family besides the play model's, at the lags' sample rate."""
    import zoo

    r = zoo._rate()
    return {
        "bouc-wen": zoo._bouc_wen(),
        "rate-dependent": r.at(FS),
        "generalized": zoo._generalized(),
        "modified": zoo._modified(),
        "preisach": zoo._preisach(),
        "kp": zoo._kp(),
    }


@pytest.mark.parametrize("family", list(_families()))
def test_lags_on_the_output_of_any_family_match_the_equations(family):
    """y = h + sum c_i x_i with h the family's output and the lags settled at its output
    at rest (a KP or Preisach model rests at a nonzero output); the compensator meets
    reachable targets within its stated accuracy, and its lags are the plant's."""
    h = _families()[family]
    m = sopi.CreepModel(h, C, TAU, FS, on="output")
    u = piecewise_monotone(np.random.default_rng(4), n_samples=3000, scale=30.0, start=0.0)
    a = np.exp(-1.0 / (np.asarray(TAU) * FS))
    hv = h(u)
    x = np.full(len(C), h(np.zeros(1))[0])
    want = np.empty(len(u))
    for k in range(len(u)):
        x = a * x + (1 - a) * hv[k]
        want[k] = hv[k] + np.dot(C, x)
    np.testing.assert_allclose(m(u), want, rtol=0, atol=1e-11 * (1 + np.max(np.abs(want))))
    comp = m.compensator()
    target = m(piecewise_monotone(np.random.default_rng(5), n_samples=3000, scale=25.0))
    command, s_comp = comp.simulate(target)
    out, s_plant = m.simulate(command)
    assert np.max(np.abs(out - target)) <= comp.accuracy + 1e-9 * np.max(np.abs(target))
    if family in ("rate-dependent", "preisach", "kp"):
        # the generic solver's state is the plant's, so is the creep compensator's
        assert np.array_equal(s_plant.to_array(), s_comp.to_array())
    if family == "bouc-wen":
        # the plant's, then the last target (Bouc-Wen's own inverse keeps it), then lags
        assert np.array_equal(s_plant.hysteresis, s_comp.hysteresis[:2])
        assert np.array_equal(s_plant.lags, s_comp.lags)
    np.testing.assert_allclose(s_plant.lags, s_comp.lags, rtol=1e-12, atol=1e-12)
    for back in (sopi.from_dict(comp.to_dict()), pickle.loads(pickle.dumps(comp))):
        np.testing.assert_array_equal(back(target), command)


@pytest.mark.parametrize("family", ["bouc-wen", "rate-dependent", "preisach", "kp"])
def test_lags_on_the_input_of_a_family_with_a_linear_term_match_the_equations(family):
    """Kuhnen's form, y = H[u] + sum c_i x_i with the lags of the input, for each family
    whose H + b v is a model of its family; the compensator (H + b v's) meets reachable
    targets within its stated accuracy, its lags are the plant's bit for bit, and it
    round-trips through files and pickles."""
    h = _families()[family]
    m = sopi.CreepModel(h, C, TAU, FS, on="input")
    assert m.on == "input" and type(m.hysteresis) is type(h)
    u = piecewise_monotone(np.random.default_rng(4), n_samples=3000, scale=30.0, start=0.0)
    want = reference(u, h, C, TAU, FS, on="input")
    np.testing.assert_allclose(m(u), want, rtol=0, atol=1e-11 * (1 + np.max(np.abs(want))))
    comp = m.compensator()
    assert comp.accuracy == h.compensator().accuracy
    target = m(piecewise_monotone(np.random.default_rng(5), n_samples=3000, scale=25.0))
    command, s_comp = comp.simulate(target)
    out, s_plant = m.simulate(command)
    assert np.max(np.abs(out - target)) <= comp.accuracy + 1e-9 * np.max(np.abs(target))
    assert np.array_equal(s_plant.lags, s_comp.lags)
    first, s = comp.simulate(target[:1111])
    assert np.array_equal(np.concatenate([first, comp.simulate(target[1111:], s)[0]]), command)
    for back in (sopi.from_dict(comp.to_dict()), pickle.loads(pickle.dumps(comp))):
        np.testing.assert_array_equal(back(target), command)
    assert sopi.from_dict(m.to_dict()).on == "input"


def _fit_on_the_input(v: np.ndarray, y: np.ndarray, family: str, options: dict) -> sopi.Fit:
    """`family` with creep lags of the input at the true time constants."""
    return sopi.fit(
        v, y, model=family, creep=True, fs=FS, time_constants=TAU, creep_on="input", **options
    )


@pytest.mark.parametrize("family", ["bouc-wen", "preisach"])
def test_fit_recovers_creep_on_the_input_with_another_family(family):
    """Exact data from Kuhnen's form with a Bouc-Wen or Preisach model: the weights come
    from the holds (H is constant there), the family's fit then meets the rest."""
    h = _families()[family]
    u = record()
    y = 5 + sopi.CreepModel(h, C, TAU, FS, on="input")(u)
    options = {"grid": h.grid} if family == "preisach" else {}  # type: ignore[attr-defined]
    f = _fit_on_the_input(50 + u, y, family, options)
    assert f.model.on == "input" and type(f.model.hysteresis) is type(h)
    np.testing.assert_allclose(f.model.weights, C, rtol=1e-6)
    assert f.peak_error < 1e-5 * np.ptp(y)
    assert np.all(np.isfinite(f.compensate(y)))


@pytest.mark.parametrize("family", ["bouc-wen", "kp"])
def test_fit_without_holds_recovers_creep_on_the_input_with_another_family(family):
    """No sample holds still: the weights from Gauss-Newton steps on the family fit's
    residual (fitting the two in turn had crept along their shared direction and stopped
    at weights of [0.002, 0.095] for [0.02, 0.03], peak error 0.15)."""
    h = _families()[family]
    t = np.arange(10_000) / FS
    v = 40 * np.sin(2 * np.pi * 0.7 * t) * (0.6 + 0.4 * np.sin(2 * np.pi * 0.11 * t))
    y = 5 + sopi.CreepModel(h, C, TAU, FS)(v)
    options = {"grid": h.grid, "a": h.a} if family == "kp" else {}  # type: ignore[attr-defined]
    with pytest.warns(sopi.IdentificationWarning, match="holds still nowhere"):
        f = _fit_on_the_input(50 + v, y, family, options)
    np.testing.assert_allclose(f.model.weights, C, rtol=0.02)
    assert f.peak_error < 2e-3 * np.ptp(y)


@pytest.mark.parametrize("on", ["output", "input"])
def test_creep_fits_without_holds_do_not_depend_on_the_units(on):
    """The same record in other units of the output: the same weights on the output (they
    have none), a thousand times them on the input (output per input), and the same
    relative error. The output side's derivative had been taken with a step in the
    input side's units."""
    v, y = _no_holds()
    with pytest.warns(sopi.IdentificationWarning, match="holds still nowhere"):
        fits = [
            sopi.fit(v, scale * y, model="kp", fs=FS, creep=2, creep_on=on, warmup=300)
            for scale in (1.0, 1000.0)
        ]
    factor = 1000.0 if on == "input" else 1.0
    np.testing.assert_allclose(
        fits[1].model.weights, factor * fits[0].model.weights, rtol=1e-4, atol=1e-9
    )
    assert fits[1].norm_percent_error == pytest.approx(fits[0].norm_percent_error, rel=1e-4)


@pytest.mark.parametrize("family", ["preisach", "kp"])
def test_fit_recovers_creep_with_another_family(family):
    """Exact data from a creep model on a grid family's output: its fit on that grid
    (alternating with the lags') finds the creep weights and meets the data."""
    h = _families()[family]
    u = record()
    y = 5 + sopi.CreepModel(h, C, TAU, FS, on="output")(u)
    grid = {"grid": h.grid, **({"a": h.a} if family == "kp" else {})}  # type: ignore[attr-defined]
    f = sopi.fit(50 + u, y, model=family, creep=True, fs=FS, time_constants=TAU, **grid)
    assert type(f.model.hysteresis) is type(h)
    np.testing.assert_allclose(f.model.weights, C, rtol=1e-5)
    assert f.peak_error < 1e-5
    assert f.output_offset == pytest.approx(5.0, abs=1e-5)
    assert np.all(np.isfinite(f.compensate(y)))


def test_cli_fits_creep(tmp_path, capsys):
    u = record()
    sopi.io.write(tmp_path / "r.csv", sopi.io.Measurement(v=50 + u, y=5 + MODEL(u), fs=FS))
    out = str(tmp_path / "f.json")
    assert main(["fit", str(tmp_path / "r.csv"), "-o", out, "--creep", "3"]) == 0
    assert "CreepModel" in capsys.readouterr().out
    assert isinstance(sopi.load(out).model, sopi.CreepModel)
    assert sopi.load(out).model.on == "output"
    assert (
        main(["fit", str(tmp_path / "r.csv"), "-o", out, "--creep", "3", "--creep-on", "input"])
        == 0
    )
    assert sopi.load(out).model.on == "input"
    args = ["fit", str(tmp_path / "r.csv"), "-o", out, "--creep", "2", "--model", "preisach"]
    assert main(args) == 0
    fitted = sopi.load(out).model
    assert isinstance(fitted, sopi.CreepModel)
    assert isinstance(fitted.hysteresis, sopi.PreisachModel)


def test_creep_options_are_checked_before_fitting(tmp_path, capsys):
    u = record()[:5000]
    y = MODEL(u)
    with pytest.raises(sopi.LengthMismatchError, match="creep=3 lags, but 2 time_constants"):
        sopi.fit(50 + u, y, creep=3, fs=FS, time_constants=[0.1, 1.0])
    with pytest.raises(sopi.ParameterError, match="'input' or 'output', got 'side'"):
        sopi.fit(50 + u, y, model="kp", creep=True, fs=FS, creep_on="side")
    # the CLI says it in its own terms
    sopi.io.write(tmp_path / "r.csv", sopi.io.Measurement(v=50 + u, y=y, fs=FS))
    sopi.io.write(tmp_path / "no-fs.csv", sopi.io.Measurement(v=50 + u, y=y))
    out = str(tmp_path / "f.json")
    for data, args, needle in [
        ("r.csv", ["--creep-on", "input"], "needs --creep K"),
        ("r.csv", ["--creep", "2", "--family", "exponential"], "drop --family exponential"),
        ("no-fs.csv", ["--creep", "2", "--model", "kp"], "creep lags need the sample rate"),
    ]:
        capsys.readouterr()
        assert main(["fit", str(tmp_path / data), "-o", out, *args]) == 1
        assert needle in capsys.readouterr().err


def test_a_rate_dependent_part_is_inverted_exactly_whatever_tol():
    """As `RateDependentPlayModel.compensator`, which is exact and takes no tolerance."""
    rate = sopi.RateDependentPlayModel(PLAY.thresholds, PLAY.weights, PLAY.q, 2e-5, fs=FS)
    m = sopi.CreepModel(rate, C, TAU, FS, on="output")
    comp = m.compensator(tol=0.1)
    assert comp.accuracy == 0.0 == rate.compensator(tol=0.1).accuracy
    target = m(piecewise_monotone(np.random.default_rng(8), n_samples=3000, scale=25.0))
    assert np.max(np.abs(m(comp(target)) - target)) <= 1e-9 * np.max(np.abs(target))
    with pytest.raises(sopi.ParameterError, match="tol"):
        m.compensator(tol=-1.0)


def _no_holds() -> tuple[np.ndarray, np.ndarray]:
    """4 s at 1 kHz of a stage with creep, its input never still."""
    t = np.arange(4000) / FS
    v = 40 - 40 * np.cos(2 * np.pi * 1.3 * t) * (0.6 + 0.4 * np.sin(2 * np.pi * 0.21 * t))
    return v, sopi.SimulatedActuator(seed=1, creep=0.03).measure(v, FS)


@pytest.mark.parametrize("family", ["kp", "bouc-wen"])
def test_creep_fits_without_holds_warn_and_take_a_warmup(family):
    """The lags then come from the whole record (a warning says so); with a warmup the
    residual the weights are fitted to has the warmup's length, the model's rest value is
    another quantity (once one variable, a broadcast error)."""
    v, y = _no_holds()
    with pytest.warns(sopi.IdentificationWarning, match="holds still nowhere"):
        f = sopi.fit(v, y, model=family, fs=FS, creep=True, warmup=300)
    assert f.warmup == 300 and isinstance(f.model, sopi.CreepModel)
    # the weights minimise the record's error, so they take up some of the model's own
    # (here the amplifier's lag): sane, and a fit at least as close as without creep
    assert 0.0 < float(np.sum(f.model.weights)) < 0.5
    plain = sopi.fit(v, y, model=family, fs=FS, warmup=300)
    assert f.norm_percent_error <= plain.norm_percent_error * (1 + 1e-9)
    assert np.max(np.abs(f.predict(v)[300:] - y[300:])) < 0.05 * np.ptp(y)


def test_a_measured_inputs_noise_does_not_hide_a_hold():
    u = record()
    noisy = u + 1e-6 * np.random.default_rng(3).standard_normal(len(u))
    assert sopi.creep.holds(noisy, FS) == sopi.creep.holds(u, FS) != []
    # a slow sine's turn is no hold, though its steps are small there
    s = np.arange(60_000) / FS
    assert sopi.creep.holds(40 * np.sin(2 * np.pi * 0.01 * s), FS) == []


def test_creep_arguments_are_named():
    u = record()[:5000]
    y = MODEL(u)
    with pytest.raises(sopi.ParameterError, match="at least one"):
        sopi.fit(50 + u, y, model="kp", creep=True, fs=FS, time_constants=[])
    with pytest.raises(sopi.NonFiniteError, match="time_constants"):
        sopi.fit(50 + u, y, creep=True, fs=FS, time_constants=[np.nan, 1.0])
    with pytest.raises(sopi.ParameterError, match="at most 32"):
        sopi.fit(50 + u, y, creep=3000, fs=FS)
    with pytest.raises(TypeError, match="creep must be"):
        sopi.fit(50 + u, y, creep=np.array([3, 4]), fs=FS)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"compensator\(tol"):
        sopi.CreepCompensator(PLAY, C, TAU, FS)
    zones = sopi.ModifiedPlayModel(PLAY, [0.0], [1.0])
    d = sopi.CreepModel(zones, C, TAU, FS, "output").to_dict()
    del d["on"]
    with pytest.raises(ValueError, match="without the field 'on'.*ModifiedPlayModel"):
        sopi.from_dict(d)
    with pytest.raises(sopi.ParameterError, match="ModifiedPlayModel has none.*on='output'"):
        sopi.CreepModel(zones, C, TAU, FS, "input")
    # weights whose immediate gain overflows are named at construction
    with pytest.raises(sopi.ParameterError, match=r"immediate gain b = sum c_i \(1 - a_i\)"):
        sopi.CreepModel(PLAY, [1e308, 1e308], [1e-9, 1e-9], FS)


def test_a_rate_dependent_stage_is_exact_whatever_tol_on_every_path():
    rate = sopi.RateDependentPlayModel(PLAY.thresholds, PLAY.weights, PLAY.q, 2e-5, fs=FS)
    m = sopi.CreepModel(rate, C, TAU, FS, on="output")
    for plant in (m, rate):
        comp = sopi.series(plant).compensator(tol=0.1, max_iter=2)
        assert comp.accuracy == 0.0
        target = plant(piecewise_monotone(np.random.default_rng(9), n_samples=2000, scale=25.0))
        assert np.max(np.abs(plant(comp(target)) - target)) <= 1e-9 * np.max(np.abs(target))


def test_the_lags_follow_what_a_saturating_generalized_model_reaches():
    """Targets beyond a tanh envelope's reach, then reachable ones again: the lags follow
    the output the plant gave, so the compensator is back on target at once (they had
    followed the targets, and the error stayed 0.4 for seconds)."""
    tanh = sopi.envelopes.Tanh(10.0, 0.1, 0.0, 0.0)
    h = sopi.GeneralizedPlayModel(PLAY.thresholds, PLAY.weights, tanh, tanh, q=PLAY.q)
    m = sopi.CreepModel(h, C, TAU, FS, on="output")
    t = np.arange(4000) / FS
    target = np.concatenate([3 * np.sin(t[:500] * 5), np.full(500, 40.0), 3 * np.sin(t * 7)])
    out = m(m.compensator()(target))
    np.testing.assert_allclose(out[1010:], target[1010:], rtol=0, atol=1e-9)


def test_holds_between_slow_ramps_are_found():
    """A quasi-static profile at 10 kHz: ramps whose steps are far below any noise level,
    each followed by a hold. The holds count, the ramps do not."""
    fs = 1e4
    ramp = np.linspace(0, 80, 50_000)
    u = np.concatenate([ramp, np.full(20_000, 80.0), ramp[::-1], np.full(20_000, 0.0)])
    for x in (u, u + 1e-3 * np.random.default_rng(4).standard_normal(len(u))):
        found = sopi.creep.holds(x, fs)
        # each hold, less its first 10 ms, give or take the 5 ms of smoothing
        assert len(found) == 2, found
        for (a, b), start in zip(found, (50_000, 120_000), strict=True):
            assert abs(a - (start + 100)) <= 60 and abs(b - (start + 20_000)) <= 60
    # a ramp over the full span in 200 s beside a hold: split from it (the last 0.05 s of
    # it, within 2.5e-4 of the span of the hold's level, may join)
    slow = np.linspace(0, 80, 2_000_000)
    ((a, b),) = sopi.creep.holds(np.concatenate([slow, np.full(20_000, 80.0)]), fs)
    assert abs(a - 2_000_100) <= 500 and b == 2_020_000


@pytest.mark.filterwarnings("ignore:the input turns:sopi.IdentificationWarning")  # a short record
def test_np_true_is_true():
    u = record()[:5000]
    f = sopi.fit(50 + u, MODEL(u), creep=np.True_, fs=FS, thresholds=PLAY.thresholds)
    assert len(f.model.weights) == sopi.creep.DEFAULT_LAGS


def test_compare_keeps_its_creep_candidate_quiet():
    """compare scores every fit on the holdout: the no-holds hint is for a user's own fit."""
    v, y = _no_holds()
    candidates = [("PI", "play", {"n": 10}), ("PI + creep", "play", {"creep": 3})]
    with warnings.catch_warnings():
        warnings.simplefilter("error", sopi.IdentificationWarning)
        c = sopi.compare(v, y, fs=FS, candidates=candidates)
    assert {"PI", "PI + creep"} <= {r[0] for r in c.rows}
