"""Sensor delay (`lag=`), the fitted plant as one model (`fit.plant()`), warmup in seconds and
the start-up transient note."""

from __future__ import annotations

import pickle
import warnings

import numpy as np
import pytest

import sopi
from sopi.cli import main
from sopi.lag import delayed, estimate_lag

FS = 5000.0
T = np.arange(0, 3, 1 / FS)
PLANT = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)


def late(x, k, fill):
    """x delayed by k samples, written out by hand."""
    return np.array([x[i - k] if i >= k else fill for i in range(len(x))])


SIGNALS = {
    "sine": 40 * np.sin(2 * np.pi * T),
    "harmonic": 5 * np.sin(np.pi * T) + 40 * np.sin(2 * np.pi * T),
    "triangle": 40 * (4 * np.abs((3 * T) % 1 - 0.5) - 1),
    "minor loops": 30 * np.sin(2 * np.pi * T) + 8 * np.sin(2 * np.pi * 9 * T),
}


def test_delay_model_is_a_delay_line():
    v = np.random.default_rng(0).normal(size=300)
    for k in (0, 1, 5, 299, 400):
        d = sopi.Delay(k)
        np.testing.assert_array_equal(d(v), late(v, k, 0.0))
        y1, s = d.simulate(v[:100])
        y2, _ = d.simulate(v[100:], s)
        np.testing.assert_array_equal(np.concatenate([y1, y2]), d(v))
        assert d.state_from_array(s.to_array()) == s
        assert pickle.loads(pickle.dumps(s)) == s
    s = sopi.Delay(3).simulate(np.array([1.0, 2.0, 3.0, 4.0]))[1]
    np.testing.assert_array_equal(s.line, [2.0, 3.0, 4.0])
    with pytest.raises(sopi.NotInvertibleError, match="lead the trajectory"):
        sopi.Delay(2).compensator()
    assert sopi.Delay(0).compensator() == sopi.Delay(0)
    with pytest.raises(ValueError):
        sopi.Delay(-1)
    with pytest.raises(sopi.ParameterError, match="at most"):
        sopi.Delay(2**21)
    with pytest.raises(ValueError, match="head index"):
        sopi.Delay(3).state_from_array([0.0, 0.0, 0.0, 3.0])


@pytest.mark.parametrize("name", list(SIGNALS))
@pytest.mark.parametrize("lag", [0, 1, 4, 13])
def test_auto_lag_finds_the_delay_of_a_rate_independent_plant(name, lag):
    """Exactly, on a PI plant with sensor noise, whatever the signal's shape; the fit error
    alone would not tell (a delay looks like wider hysteresis on a sine)."""
    u = SIGNALS[name]
    rng = np.random.default_rng(lag)
    y = 7 + late(PLANT(u), lag, 0.0) + 0.01 * rng.standard_normal(len(u))
    assert estimate_lag(50 + u, y) == lag
    f = sopi.fit_play(50 + u, y, lag="auto")
    assert f.lag == lag


def test_a_lagged_fit_predicts_the_measured_output_and_leads_the_command():
    u = SIGNALS["harmonic"]
    v, lag = 50 + u, 3
    y = 7 + late(PLANT(u), lag, 0.0)
    r = PLANT.thresholds  # the plant's own: the fit with the right lag is exact
    plain = sopi.fit_play(v, y, thresholds=r)
    f = sopi.fit_play(v, y, lag=lag, thresholds=r)
    assert f.lag == lag and f.peak_error < 1e-9 < 1e-3 < plain.peak_error
    # predict(v)[k] predicts y[k]: the model on v[k - lag]
    np.testing.assert_array_equal(
        f.predict(v), f.output_offset + f.model(late(v - f.input_offset, lag, 0.0))
    )
    # the fitted plant as one model, and predict continuing from a state
    plant = f.plant()
    assert [type(m) for m in plant.models] == [sopi.Offset, sopi.Delay, sopi.PlayModel, sopi.Offset]
    y1, s = plant.simulate(v[:5000])
    np.testing.assert_array_equal(np.concatenate([y1, f.predict(v[5000:], s)]), f.predict(v))
    stream = plant.stream()
    np.testing.assert_array_equal([stream.step(x) for x in v[:500]], f.predict(v[:500]))
    # compensate leads by the lag: the delayed plant follows the trajectory itself
    y_d = 7 + PLANT(30 * np.sin(2 * np.pi * 3 * T))
    command = f.compensate(y_d)
    achieved = 7 + late(PLANT(command - 50), lag, 0.0)
    inner = slice(lag, len(T) - lag)  # the delay line's start, the held end
    assert np.max(np.abs(achieved - y_d)[inner]) < 1e-9
    without = 7 + late(PLANT(f.compensate(y_d, limits=None) - 50), 0, 0.0)
    assert np.max(np.abs(without - y_d)[inner]) > 0.05  # it did lead
    # saved and read back with its lag
    d = f.to_dict()
    assert d["lag"] == lag
    back = sopi.LoadedFit.from_dict(d)
    np.testing.assert_array_equal(back.predict(v), f.predict(v))
    np.testing.assert_array_equal(back.compensate(y_d), command)


@pytest.mark.parametrize("family", sorted(sopi.select.FAMILIES))
def test_every_family_takes_a_lag(family):
    u = SIGNALS["minor loops"][:6000]
    y = 7 + late(PLANT(u), 2, 0.0)
    fs = FS if family == "rate-dependent" else None
    f = sopi.fit(50 + u, y, model=family, lag="auto", fs=fs)
    assert f.lag == 2
    assert isinstance(f.plant().models[1], sopi.Delay)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sopi.RangeWarning)
        assert np.all(np.isfinite(f.compensate(y)))


@pytest.mark.filterwarnings("ignore:the input turns:sopi.IdentificationWarning")  # a short record
def test_lag_errors():
    u = SIGNALS["sine"]
    with pytest.raises(ValueError, match="'auto'"):
        sopi.fit_play(50 + u, PLANT(u), lag="guess")
    with pytest.raises(ValueError, match="too little"):
        sopi.fit_play(50 + u, PLANT(u), lag=len(u))
    ramp = np.linspace(0, 1, 1000)
    with pytest.raises(sopi.IdentificationError, match="no clean turning point"):
        estimate_lag(ramp, ramp)
    # no lag as long as the record can be found: refused at once (10**9 took gigabytes);
    # a short record's lag="auto" keeps its own error
    with pytest.raises(ValueError, match="max_lag = 1000000000 is not below"):
        estimate_lag(u, PLANT(u), max_lag=10**9)
    # a record shorter than the default range: lags below half of it, as a given lag
    # (a range as long as the record had excluded every turn; found by review)
    k = np.arange(100)
    short = 3 * np.sin(2 * np.pi * k / 80)
    assert sopi.fit_play(short, delayed(PLANT(short), 2, PLANT(short)[0]), lag="auto").lag == 2
    with pytest.raises(ValueError, match="warmup = 1000000000 leaves none"):
        estimate_lag(u, PLANT(u), warmup=10**9)


def test_warmup_in_seconds_and_the_transient_note():
    u = SIGNALS["harmonic"]
    y = 7 + PLANT(u)
    y[:400] += np.linspace(30, 0, 400)  # the stage settling
    f = sopi.fit_play(50 + u, y, thresholds=PLANT.thresholds)
    k = f.suggested_warmup()
    assert k is not None and 300 <= k <= 400
    assert "warmup=" in f.transient_note()
    g = sopi.fit_play(50 + u, y, warmup_s=0.1, fs=FS, thresholds=PLANT.thresholds)
    assert g.warmup == 500 and g.suggested_warmup() is None and g.transient_note() is None
    assert g.peak_error < 1e-6 < f.peak_error
    assert sopi.fit(50 + u, y, model="kp", warmup_s=0.1, fs=FS).warmup == 500
    with pytest.raises(TypeError, match="sample rate"):
        sopi.fit_play(50 + u, y, warmup_s=0.1)
    with pytest.raises(ValueError, match="not both"):
        sopi.fit_play(50 + u, y, warmup=5, warmup_s=0.1, fs=FS)


def test_cli_lag_and_warmup_in_seconds(tmp_path, capsys):
    u = SIGNALS["harmonic"]
    y = 7 + late(PLANT(u), 2, 0.0)
    y[:400] += np.linspace(30, 0, 400)
    sopi.io.write(tmp_path / "rec.csv", sopi.io.Measurement(v=50 + u, y=y, fs=FS))
    out = str(tmp_path / "fit.json")
    assert main(["fit", str(tmp_path / "rec.csv"), "-o", out]) == 0
    assert "start-up transient" in capsys.readouterr().out
    args = ["fit", str(tmp_path / "rec.csv"), "-o", out, "--warmup", "0.1s", "--lag", "auto"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "lag=2" in text and "transient" not in text
    fit = sopi.load(out)
    assert fit.lag == 2
    assert main(["fit", str(tmp_path / "rec.csv"), "-o", out, "--warmup", "soon"]) == 1
    assert "--warmup" in capsys.readouterr().err


def test_turning_points_of_a_sine_and_of_records_too_short_to_turn():
    t = np.linspace(0, 2, 2001)
    v = np.sin(2 * np.pi * t)  # turns at t = 1/4, 3/4, 5/4, 7/4
    points = sopi.lag.turning_points(v)
    assert [round(t[k], 3) for k in points if 0 < k < len(v) - 1] == [0.25, 0.75, 1.25, 1.75]
    # a reversal smaller than 5 % of the span is not a turn
    assert sopi.lag.turning_points(np.array([0.0, 1.0, 0.97, 2.0])) == [0]
    for short in ([], [1.0], [1.0, 2.0], [3.0, 3.0, 3.0]):
        assert sopi.lag.turning_points(np.array(short)) == []
