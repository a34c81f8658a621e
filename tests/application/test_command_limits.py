"""Safe commands: `sopi.Limits` and `sopi.Offset` as core models, the fitted command path
(`fit.compensator()`), `sopi.RangeWarning`, fits that refuse what the data cannot
determine, and the CLI's --limits/--slew."""

from __future__ import annotations

import pickle
import warnings
from fractions import Fraction

import numpy as np
import pytest
from reference import piecewise_monotone

import sopi
from sopi.cli import main

PLANT = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)


def limits_reference(v, lo, hi, slew=None, previous=None):
    """The limits from their definition, sample by sample: |y - previous| <= slew in
    exact arithmetic (an end of the band rounded past it is the float inside)."""
    out, clipped = [], 0
    for x in v:
        y = min(max(x, lo), hi)
        if slew is not None and previous is not None:
            y = min(max(y, previous - slew), previous + slew)
            if abs(Fraction(y) - Fraction(previous)) > Fraction(slew):
                y = float(np.nextafter(y, previous))
        clipped += y != x
        previous = y
        out.append(y)
    return np.array(out), clipped


def signal(seed, n=3000, scale=60.0):
    return piecewise_monotone(np.random.default_rng(seed), n_samples=n, scale=scale, start=0.0)


@pytest.mark.parametrize("slew", [None, 0.3, 5.0])
def test_limits_match_their_definition_in_every_path(slew):
    v = signal(1)
    m = sopi.Limits(-20.0, 35.0, slew)
    want, clipped = limits_reference(v, -20.0, 35.0, slew)
    assert clipped > 0
    y, state = m.simulate(v)
    np.testing.assert_array_equal(y, want)
    assert state.clipped == clipped
    # chunked == whole, stream == batch, step == stream
    y1, s1 = m.simulate(v[:1234])
    y2, s2 = m.simulate(v[1234:], s1)
    np.testing.assert_array_equal(np.concatenate([y1, y2]), want)
    assert s2 == state
    s = m.stream()
    np.testing.assert_array_equal([s.step(x) for x in v], want)
    assert s.clipped == clipped
    st = None
    for x, w in zip(v[:200], want[:200], strict=True):
        out, st = m.step(st, x)
        assert out == w
    # channels
    both = m(np.stack([v, v[::-1]]))
    np.testing.assert_array_equal(both[1], limits_reference(v[::-1], -20.0, 35.0, slew)[0])


def test_the_slew_limit_holds_in_exact_arithmetic():
    # c +- slew rounded to the nearest float had let 508 of these 1500 steps exceed 0.1
    # (by up to 8.5e-15; at 1e16, with a slew of 1.0000001, by twice the slew)
    y = sopi.Limits(0.0, 150.0, slew=0.1)(np.concatenate([[0.0], np.full(1510, 150.0)]))
    steps = [Fraction(b) - Fraction(a) for a, b in zip(y, y[1:], strict=False)]
    assert max(steps) <= Fraction(0.1) and y[-1] == 150.0
    far = sopi.Limits(1e16, 1e16 + 1000.0, slew=1.0000001)(np.array([1e16, 1e16 + 1000.0]))
    assert np.all(np.abs(np.diff(far)) <= 1.0000001)


def test_limits_state_ramps_from_a_known_command_and_round_trips():
    m = sopi.Limits(0.0, 100.0, slew=2.0)
    s = m.state_at(0.0)
    assert s.previous == 0.0 and s.clipped == 0
    y, end = m.simulate(np.full(10, 50.0), s)
    np.testing.assert_array_equal(y, 2.0 * np.arange(1, 11))
    assert end.clipped == 10
    assert m.state_from_array(end.to_array()) == end
    assert pickle.loads(pickle.dumps(end)) == end
    assert m.zero_state().previous is None
    stream = m.stream(end)
    assert stream.clipped == 10
    stream.step(1000.0)
    assert stream.clipped == 11
    stream.reset()
    assert stream.clipped == 10


def test_limits_validate_parameters_and_states():
    for lo, hi in [(1.0, 1.0), (2.0, 1.0)]:
        with pytest.raises(sopi.ParameterError, match="lo must be below hi"):
            sopi.Limits(lo, hi)
    with pytest.raises(sopi.NonFiniteError):
        sopi.Limits(np.nan, 1.0)
    with pytest.raises(sopi.ParameterError, match="slew"):
        sopi.Limits(0.0, 1.0, slew=0.0)
    with pytest.raises(sopi.NonFiniteError):
        sopi.Limits(0.0, 1.0, slew=np.inf)
    m = sopi.Limits(0.0, 1.0)
    for bad in ([2.0, 1.0, 0.0], [0.5, 0.5, 0.0], [0.5, 1.0, 1.5], [0.5, 1.0, -1.0]):
        with pytest.raises(ValueError):
            m.state_from_array(bad)
    with pytest.raises(sopi.NotInvertibleError, match="no compensator"):
        m.compensator()


def test_limits_and_offsets_save_load_and_compose(tmp_path):
    path = sopi.series(
        sopi.Offset(-3.0), PLANT.compensator(), sopi.Offset(50.0), sopi.Limits(10.0, 90.0, 0.5)
    )
    path.save(tmp_path / "path.json")
    back = sopi.load(tmp_path / "path.json")
    assert back == path
    v = 3.0 + PLANT(signal(2, scale=45.0))
    np.testing.assert_array_equal(back(v), path(v))
    assert pickle.loads(pickle.dumps(path)) == path
    off = sopi.Offset(2.5)
    np.testing.assert_array_equal(off(v), v + 2.5)
    assert off.compensator() == sopi.Offset(-2.5)
    assert off.zero_state().to_array().size == 0


# -- the fitted command path ---------------------------------------------------------------
@pytest.fixture(scope="module")
def fitted():
    u = signal(3, n=6000, scale=40.0)
    v, y = 50.0 + u, 7.0 + PLANT(u)
    return sopi.fit_play(v, y, n=10), v, y


def test_the_fitted_path_is_the_exact_inverse_inside_the_range(fitted):
    f, v, y = fitted
    assert f.input_range == (float(v.min()), float(v.max()))
    assert f.output_range == (float(y.min()), float(y.max()))
    target = 7.0 + PLANT(signal(4, scale=20.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error", sopi.RangeWarning)  # inside: no warning
        command = f.compensate(target)
    exact = f.input_offset + f.model.compensator()(target - f.output_offset)
    np.testing.assert_array_equal(command, exact)
    path = f.compensator()
    s = path.stream()
    np.testing.assert_array_equal([s.step(x) for x in target], command)
    assert s.clipped == 0
    assert np.max(np.abs(f.predict(command) - target)) < 1e-9


def test_no_target_drives_the_command_outside_the_fitted_range(fitted):
    f, v, _ = fitted
    lo, hi = v.min(), v.max()
    pad = 0.05 * (hi - lo)
    wild = np.array([0.0, 1e6, -1e6, 1e12, 7.0, -1e12])
    with pytest.warns(sopi.RangeWarning) as record:
        command = f.compensate(wild)
    messages = [str(w.message) for w in record]
    assert any("leave the output range" in m for m in messages)
    assert any("clipped to the limits" in m for m in messages)
    assert np.all(command >= lo - pad) and np.all(command <= hi + pad)
    assert command.min() == pytest.approx(lo - pad) and command.max() == pytest.approx(hi + pad)
    # given rails, a slew limit, none
    with pytest.warns(sopi.RangeWarning):
        cmd = f.compensate(wild, limits=(40.0, 60.0), slew=1.0)
    assert np.all((cmd >= 40.0) & (cmd <= 60.0)) and np.all(np.abs(np.diff(cmd)) <= 1.0)
    with pytest.warns(sopi.RangeWarning):
        free = f.compensate(wild, limits=None)
    assert free.max() > 1e5
    slewed = f.compensator(limits=None, slew=0.25)(np.linspace(-30, 30, 50))
    assert np.all(np.abs(np.diff(slewed)) <= 0.25 + 1e-12)
    with pytest.raises(ValueError, match="limits must be"):
        f.compensator(limits="wide")
    with pytest.raises(TypeError, match="limits must be"):
        f.compensator(limits=3.0)


def test_saved_fits_keep_their_ranges(fitted, tmp_path):
    f, _, _ = fitted
    f.save(tmp_path / "fit.json")
    back = sopi.load(tmp_path / "fit.json")
    assert back.input_range == f.input_range and back.output_range == f.output_range
    target = np.linspace(-20, 25, 100)
    np.testing.assert_array_equal(back.compensate(target), f.compensate(target))
    old = sopi.LoadedFit(f.model, f.input_offset, f.output_offset)  # no ranges known
    with pytest.raises(ValueError, match="does not know the input range"):
        old.compensator()
    np.testing.assert_array_equal(
        old.compensate(target, limits=None), f.compensate(target, limits=None)
    )
    with pytest.raises(TypeError, match="needs a fitted plant"):
        sopi.LoadedFit(PLANT.compensator(), kind="compensator").compensator()


@pytest.mark.parametrize("family", sorted(sopi.select.FAMILIES))
def test_every_family_s_path_stays_in_range(family):
    fs = 2_000.0
    t = np.arange(0, 2, 1 / fs)
    v = 50 + 30 * np.sin(2 * np.pi * t) + 8 * np.sin(2 * np.pi * 7 * t)
    y = sopi.SimulatedActuator(seed=5).measure(v, fs)
    f = sopi.fit(v, y, model=family, fs=fs if family == "rate-dependent" else None)
    with pytest.warns(sopi.RangeWarning):
        command = f.compensate(np.concatenate([y, 10 * y, -10 * y]))
    pad = 0.05 * np.ptp(v)
    assert np.all(np.isfinite(command))
    assert np.all((command >= v.min() - pad) & (command <= v.max() + pad))


# -- data that cannot determine a model --------------------------------------------------------
T = np.arange(0, 2, 1e-4)
V = 50 + 40 * np.sin(2 * np.pi * T)


@pytest.mark.parametrize(
    ("y", "match"),
    [
        (np.full(len(T), 12.5), "y is constant"),
        (0.003 * np.random.default_rng(0).standard_normal(len(T)), "does not follow"),
        (-0.1 * V + 0.01 * np.sin(7 * T), "sign-inverted"),
    ],
    ids=["stuck sensor", "noise only", "sign inverted"],
)
@pytest.mark.parametrize("family", sorted(sopi.select.FAMILIES))
def test_fits_refuse_what_the_data_cannot_determine(y, match, family):
    with pytest.raises(sopi.IdentificationError, match=match):
        sopi.fit(V, y, model=family, fs=1e4 if family == "rate-dependent" else None)


def test_fit_play_refuses_an_input_that_barely_moves_and_a_stuck_sensor():
    v = 50 + 1e-9 * np.sin(2 * np.pi * T)
    with pytest.raises(sopi.IdentificationError, match="barely moves"):
        sopi.fit_play(v, 0.1 * v)
    with pytest.raises(sopi.IdentificationError, match="stuck"):
        sopi.fit_play(V, np.full(len(T), 12.5), n=10)
    # a warmup transient in y does not hide a stuck sensor
    y = np.full(len(T), 12.5)
    y[:100] = np.linspace(0, 12.5, 100)
    with pytest.raises(sopi.IdentificationError, match="stuck"):
        sopi.fit_play(V, y, warmup=100)


# -- the command line ----------------------------------------------------------------------
def test_cli_writes_a_limited_path_and_counts_clipped_samples(tmp_path, capsys):
    fs = 1e4
    v = 50 + 40 * np.sin(2 * np.pi * T)
    y = sopi.SimulatedActuator(seed=1).measure(v, fs)
    sopi.io.write(tmp_path / "rec.csv", sopi.io.Measurement(v=v, y=y, fs=fs))
    want = 60 + 40 * np.sin(2 * np.pi * 3 * T)  # partly beyond the fitted range
    sopi.io.write(tmp_path / "want.csv", sopi.io.Measurement(v=0 * T, y=want, fs=fs))
    d = str(tmp_path)
    assert main(["fit", f"{d}/rec.csv", "-o", f"{d}/plant.json"]) == 0
    assert main(["compensate", f"{d}/plant.json", "-o", f"{d}/comp.json"]) == 0
    assert "commands limited to [6, 94]" in capsys.readouterr().out
    assert main(["apply", f"{d}/comp.json", f"{d}/want.csv", "-o", f"{d}/cmd.csv"]) == 0
    out = capsys.readouterr().out
    command = sopi.io.read(tmp_path / "cmd.csv").v
    clipped = int(np.sum((command == 6.0) | (command == 94.0)))
    assert clipped > 0 and f"{clipped} clipped to the limits" in out
    assert command.min() >= 6.0 and command.max() <= 94.0
    args = ["compensate", f"{d}/plant.json", "-o", f"{d}/c2.json", "--limits", "20", "80"]
    assert main([*args, "--slew", "0.05"]) == 0
    assert main(["apply", f"{d}/c2.json", f"{d}/want.csv", "-o", f"{d}/cmd2.csv"]) == 0
    command = sopi.io.read(tmp_path / "cmd2.csv").v
    assert command.min() >= 20.0 and command.max() <= 80.0
    assert np.max(np.abs(np.diff(command))) <= 0.05 + 1e-12
    assert main(["compensate", f"{d}/plant.json", "-o", f"{d}/c3.json", "--no-limits"]) == 0
    assert "not limited" in capsys.readouterr().out


def test_cli_refuses_a_stuck_sensor(tmp_path, capsys):
    sopi.io.write(tmp_path / "stuck.csv", sopi.io.Measurement(v=V, y=0 * V + 12.5, fs=1e4))
    assert main(["fit", str(tmp_path / "stuck.csv"), "-o", str(tmp_path / "x.json")]) == 1
    err = capsys.readouterr().err
    assert "stuck" in err and "Traceback" not in err
    assert not (tmp_path / "x.json").exists()


def test_fit_compensator_refuses_a_constant_excitation():
    plant = sopi.PlayModel.exponential(sigma=3.548, alpha=0.097, beta=0.034, q=0.65, n=10)
    for family in ("exponential", "free"):
        with pytest.raises(sopi.IdentificationError, match="constant"):
            sopi.fit_compensator(plant, np.full(1000, 5.0), family=family)
