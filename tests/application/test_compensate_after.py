"""Compensating from where an input history left the stage: `fit.compensator_state(after)`
and `fit.compensate(y_desired, after=...)`, for every family `sopi.fit` offers (and its
creep variants), read back with `sopi.load` too, with a sensor lag, limits and a slew
limit, and the bad histories they refuse.

The reference is the fitted plant itself continuing after the history
(`fit.plant().simulate(after)` and its final state): the commands are scored by what that
plant does with them, never by the compensator's own output."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import sopi

FS = 2000.0
T = np.arange(0, 2.4, 1 / FS)
#: A record that ends inside its loops: at 60 V, falling, after minor loops (not at rest at
#: its first sample, 50 V, where the zero state takes the stage to be).
V = 50 + 30 * np.sin(2 * np.pi * T) + 8 * np.sin(2 * np.pi * 7 * T)
Y = sopi.SimulatedActuator(seed=2).measure(V, FS)

#: (family, options): every family, each with creep lags on its output, and on its input
#: for some of those with a linear term in the input
VARIANTS = [(family, {}) for family in sorted(sopi.select.FAMILIES)]
VARIANTS += [(family, {"creep": True}) for family in sorted(sopi.select.FAMILIES)]
VARIANTS += [
    (family, {"creep": True, "creep_on": "input"}) for family in ("kp", "play", "preisach")
]
IDS = [family + "".join(f"-{k}={v}" for k, v in options.items()) for family, options in VARIANTS]

_FITS: dict[str, sopi.Fit] = {}


def fitted(family: str, options: dict) -> sopi.Fit:
    key = f"{family} {sorted(options.items())}"
    if key not in _FITS:
        fs = FS if family == "rate-dependent" or options else None
        with warnings.catch_warnings():
            # the record holds still nowhere: the creep lags are fitted over all of it
            warnings.simplefilter("ignore", sopi.IdentificationWarning)
            _FITS[key] = sopi.fit(V, Y, model=family, fs=fs, **options)
    return _FITS[key]


def trajectory(fit, start: float, seconds: float = 1.0) -> np.ndarray:
    """Small targets (10 % of the output range) that set off from `start`: they never
    sweep the loops wide enough to wipe the stage's memory."""
    t = np.arange(0, seconds, 1 / FS)
    lo, hi = fit.output_range
    return start + 0.1 * (hi - lo) * np.sin(2 * np.pi * 1.5 * t) * np.minimum(1.0, 4 * t)


def tracking_errors(fit, after, desired):
    """The largest error of the fitted plant continuing after `after`, driven by the
    commands from the zero state and by those from `compensator_state(after)`."""
    plant = fit.plant()
    _, state = plant.simulate(after)
    errors = []
    for start in (None, after):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # in range: neither call warns
            command = fit.compensate(desired, after=start)
        errors.append(float(np.max(np.abs(plant.simulate(command, state)[0] - desired))))
    return errors


@pytest.mark.parametrize(("family", "options"), VARIANTS, ids=IDS)
def test_compensating_after_the_record_tracks_the_plant_that_continues_it(family, options):
    fit = fitted(family, options)
    desired = trajectory(fit, fit.predict(V)[-1])
    from_rest, from_after = tracking_errors(fit, V, desired)
    lo, hi = fit.output_range
    # the zero state's mistake: the stage keeps the record's loops through small targets
    assert from_rest > 0.02 * (hi - lo)
    accuracy = fit.model.compensator().accuracy
    if accuracy == 0.0:  # exact inverses (or to rounding): exact from the right state
        assert from_after < 1e-9 * (hi - lo), from_after
    else:  # a Preisach compensator meets targets inside a relay's jump to its accuracy
        assert from_after <= accuracy
        assert from_after < from_rest / 5


@pytest.mark.parametrize(("family", "options"), VARIANTS, ids=IDS)
def test_the_lead_in_reproduces_the_history(family, options):
    # the compensator run on what the fitted model gives for the record commands the
    # record itself back: the state it ends in is the one the record left
    fit = fitted(family, options)
    command = fit.compensator(limits=None).simulate(fit.predict(V))[0]
    np.testing.assert_allclose(command, V, rtol=0, atol=1e-11)


def test_a_play_fit_in_series_with_its_plant_continues_as_the_plant_would():
    fit = fitted("play", {})
    plant = fit.plant()  # lag 0 here: the offsets and the play model
    _, plant_state = plant.simulate(V)
    comp_state = fit.compensator_state(V, limits=None)
    loop = sopi.series(fit.compensator(limits=None), plant)
    desired = trajectory(fit, fit.predict(V)[-1])
    out, _ = loop.simulate(desired, sopi.SeriesState((*comp_state.states, *plant_state.states)))
    np.testing.assert_allclose(out, desired, rtol=0, atol=1e-12)
    # from the zero state of the compensator the same loop keeps the record's memory
    zero = fit.compensator(limits=None).zero_state()
    out0, _ = loop.simulate(desired, sopi.SeriesState((*zero.states, *plant_state.states)))
    assert np.max(np.abs(out0 - desired)) > 1.0


def test_a_history_goes_on_with_the_commands_sent_since():
    # compensate after the record, then again after the record and those commands: the
    # second run starts where the first left the stage, and tracks the plant continuing
    fit = fitted("kp", {})
    plant = fit.plant()
    first = trajectory(fit, fit.predict(V)[-1])
    sent = fit.compensate(first, after=V)
    history = np.concatenate([V, sent])
    path = fit.compensator()
    _, end_of_first = path.simulate(first, fit.compensator_state(V))
    state = fit.compensator_state(history)
    for a, b in zip(state.states[:-1], end_of_first.states[:-1], strict=True):
        np.testing.assert_allclose(a.to_array(), b.to_array(), rtol=0, atol=1e-9)
    second = trajectory(fit, first[-1])[::-1]
    _, plant_state = plant.simulate(history)
    out = plant.simulate(fit.compensate(second, after=history), plant_state)[0]
    np.testing.assert_allclose(out, second, rtol=0, atol=1e-9)


def test_the_state_streams_and_compensate_runs_from_it():
    fit = fitted("bouc-wen", {})
    desired = trajectory(fit, fit.predict(V)[-1])
    state = fit.compensator_state(V)
    stream = fit.compensator().stream(state)
    np.testing.assert_array_equal(
        [stream.step(x) for x in desired], fit.compensate(desired, after=V)
    )
    assert stream.clipped == 0


def test_with_a_sensor_lag_the_stage_has_seen_the_whole_history():
    lag = 4
    delayed = np.concatenate([np.full(lag, Y[0]), Y[:-lag]])
    fit = sopi.fit(V, delayed, lag=lag, n=10)
    assert fit.lag == lag
    plant = fit.plant()  # with its delay line
    predicted, state = plant.simulate(V)
    desired = trajectory(fit, predicted[-1])
    command = fit.compensate(desired, after=V)
    out = plant.simulate(command, state)[0]
    # the first `lag` outputs answer the history's last inputs; the rest the targets
    np.testing.assert_allclose(out[lag:], desired[lag:], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(out[:lag], plant.simulate(np.full(lag, V[-1]), state)[0])
    out0 = plant.simulate(fit.compensate(desired), state)[0]
    assert np.max(np.abs(out0[lag:] - desired[lag:])) > 1.0


@pytest.mark.parametrize("family", ["play", "rate-dependent", "preisach"])
def test_a_fit_read_back_gives_the_same_state_and_commands(family, tmp_path):
    fit = fitted(family, {})
    fit.save(tmp_path / "fit.json")
    loaded = sopi.load(tmp_path / "fit.json")
    assert isinstance(loaded, sopi.LoadedFit)
    desired = trajectory(fit, fit.predict(V)[-1])
    assert loaded.compensator_state(V) == fit.compensator_state(V)
    np.testing.assert_array_equal(
        loaded.compensate(desired, after=V), fit.compensate(desired, after=V)
    )
    from_rest, from_after = tracking_errors(loaded, V, desired)
    assert from_after < from_rest / 5


def test_a_rate_dependent_model_without_its_rate_runs_at_the_fits():
    # a fit assembled by hand from a model that carries no sample rate: the history runs
    # at the fit's fs, as the command path does
    fit = fitted("rate-dependent", {})
    params = fit.model.to_dict()
    del params["fs"]
    bare = sopi.from_dict(params)
    assert bare.fs is None
    loaded = sopi.LoadedFit(
        bare,
        fit.input_offset,
        fit.output_offset,
        fs=FS,
        input_range=fit.input_range,
        output_range=fit.output_range,
    )
    assert loaded.compensator_state(V).to_array() == pytest.approx(
        fit.compensator_state(V).to_array(), abs=1e-12
    )


def _limited(x, lo, hi, slew, previous):
    """Rails and a slew limit from their definition, ramping from `previous`; the count
    of samples changed."""
    out, clipped = [], 0
    for value in x:
        y = min(max(value, lo), hi)
        y = min(max(y, previous - slew), previous + slew)
        clipped += y != value
        previous = y
        out.append(y)
    return np.array(out), clipped


def test_limits_and_slew_start_from_the_last_command_of_the_history():
    fit = fitted("play", {})
    # a step of 5 um off where the record left the stage, then small targets
    desired = trajectory(fit, fit.predict(V)[-1] + 5.0)
    free = fit.compensate(desired, limits=None, after=V)  # the inverse alone
    rails, slew = (40.0, 75.0), 0.05
    want, clipped = _limited(free, *rails, slew, previous=V[-1])
    assert clipped > 0
    with pytest.warns(sopi.RangeWarning, match=f"{clipped} of {len(desired)} commands"):
        command = fit.compensate(desired, limits=rails, slew=slew, after=V)
    np.testing.assert_allclose(command, want, rtol=0, atol=1e-12)
    assert abs(command[0] - V[-1]) == pytest.approx(slew)
    # from the zero state there is no previous command: the first is only clamped
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sopi.RangeWarning)
        assert abs(fit.compensate(desired, limits=rails, slew=slew)[0] - V[-1]) > 1.0
    state = fit.compensator_state(V, limits=rails, slew=slew)
    assert state.states[-1].previous == V[-1] and state.clipped == 0


def test_a_history_ending_outside_the_rails_steps_inside_them_and_warns_of_the_slew():
    """The rails hold: the previous command is the nearer rail, so the first command is
    within `slew` of it and inside the rails; the step from where the stage is exceeds the
    slew limit, which the warning says (found by review: it had gone unsaid)."""
    fit = fitted("play", {})
    rails, slew = (40.0, 55.0), 0.05
    assert V[-1] > rails[1]
    desired = trajectory(fit, fit.predict(V)[-1], seconds=0.3)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        command = fit.compensate(desired, limits=rails, slew=slew, after=V)
    said = [str(w.message) for w in caught if w.category is sopi.RangeWarning]
    assert any("outside the limits" in m and "more than the slew" in m for m in said), said
    assert any("commands were clipped" in m for m in said), said  # the targets lie above
    assert rails[0] <= command.min() and command.max() <= rails[1]
    assert abs(command[0] - rails[1]) <= slew + 1e-12
    assert np.all(np.abs(np.diff(command)) <= slew + 1e-12)
    with pytest.warns(sopi.RangeWarning, match="more than the slew"):
        state = fit.compensator_state(V, limits=rails, slew=slew)
    assert state.states[-1].previous == rails[1]
    # without a slew limit a step to the rail is what the rails are for: no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit.compensator_state(V, limits=rails)


def test_a_history_whose_model_output_overflows_is_refused_naming_after():
    fit = fitted("play", {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sopi.RangeWarning)  # far outside the fitted range
        with pytest.raises(sopi.NonFiniteError, match="^after: the fitted model's output"):
            fit.compensator_state([1.7e308])


def test_the_history_is_not_clipped_and_does_not_warn_within_the_fitted_range():
    fit = fitted("play", {})
    desired = trajectory(fit, fit.predict(V)[-1], seconds=0.3)
    rails = (45.0, 80.0)  # the record goes far below: its lead-in would be clipped
    assert np.min(V) < rails[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        command = fit.compensate(desired, limits=rails, after=V)
        state = fit.compensator_state(V, limits=rails)
    assert state.clipped == 0
    np.testing.assert_array_equal(command, fit.compensate(desired, limits=None, after=V))
    # the inverse's state is the unlimited one: the rails act on the commands only
    unlimited = fit.compensator_state(V, limits=None)
    assert state.states[:-1] == unlimited.states


def test_a_history_outside_the_fitted_range_warns_that_the_state_is_extrapolated():
    fit = fitted("play", {})
    lo, hi = fit.input_range
    beyond = np.concatenate([V, np.linspace(V[-1], hi + 0.2 * (hi - lo), 200), [V[-1]]])
    with pytest.warns(sopi.RangeWarning, match="history `after` leave the input range") as rec:
        fit.compensator_state(beyond)
    assert rec[0].filename == __file__
    desired = trajectory(fit, fit.predict(V)[-1], seconds=0.2)
    with pytest.warns(sopi.RangeWarning, match="`after`") as rec:
        fit.compensate(desired, after=beyond)
    assert rec[0].filename == __file__
    # targets outside the output range still warn, with or without a history
    out_lo, out_hi = fit.output_range
    with pytest.warns(sopi.RangeWarning, match="targets leave the output range"):
        fit.compensate(desired + 2 * (out_hi - out_lo), limits=None, after=V)


def test_an_empty_history_is_the_zero_state():
    fit = fitted("modified", {})
    desired = trajectory(fit, fit.predict(V)[-1], seconds=0.2)
    assert fit.compensator_state([]) == fit.compensator().zero_state()
    np.testing.assert_array_equal(fit.compensate(desired, after=[]), fit.compensate(desired))
    # and the record's is not
    assert fit.compensator_state(V) != fit.compensator().zero_state()


@pytest.mark.parametrize(
    ("after", "error"),
    [
        (np.concatenate([V[:10], [np.nan]]), ValueError),
        (np.concatenate([V[:10], [np.inf]]), ValueError),
        (np.zeros((2, 10)), ValueError),
        (50.0, ValueError),
        (["a", "b"], TypeError),
        (V[:10] + 0j, TypeError),
        (np.ma.masked_array(V[:10]), TypeError),
    ],
    ids=["nan", "inf", "2-D", "scalar", "text", "complex", "masked"],
)
def test_bad_histories_are_refused_by_name(after, error):
    fit = fitted("play", {})
    with pytest.raises(error, match="after"):
        fit.compensator_state(after)
    with pytest.raises(error, match="after"):
        fit.compensate(fit.predict(V[:10]), after=after)


def test_nonfinite_histories_raise_nonfinite_errors_naming_the_sample():
    fit = fitted("play", {})
    with pytest.raises(sopi.NonFiniteError, match="after must be finite, but sample 3 is nan"):
        fit.compensator_state([50.0, 51.0, 52.0, np.nan])


def test_a_compensator_file_has_no_state_to_start_from(tmp_path):
    fit = fitted("play", {})
    comp = sopi.LoadedFit(fit.compensator(), kind="compensator")
    with pytest.raises(TypeError, match="fitted plant"):
        comp.compensator_state(V)
    with pytest.raises(TypeError, match="fitted plant"):
        comp.compensate(fit.predict(V), after=V)


def test_after_is_keyword_only():
    fit = fitted("play", {})
    with pytest.raises(TypeError):
        fit.compensate(fit.predict(V[:10]), "fitted", None, V)  # type: ignore[misc]
