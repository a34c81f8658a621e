"""The state protocol every model shares: zero_state, to_array / state_from_array (bit for
bit, checked in full), the side-effect-free step, settable Stream.state, immutable states,
typed errors; over every model family and its compensator."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from zoo import MODELS, noisy_input

import sopi


@pytest.fixture(params=sorted(MODELS), ids=sorted(MODELS))
def model(request):
    return MODELS[request.param]()


def _after(model, v):
    return model.simulate(v)[1]


def test_zero_state_is_where_the_model_starts(model):
    v = noisy_input(300, seed=1)
    assert np.array_equal(model.simulate(v, model.zero_state())[0], model(v))


def test_array_round_trip_is_bit_exact(model):
    v = noisy_input(800, seed=2)
    s = _after(model, v)
    a = s.to_array()
    assert a.dtype == np.float64 and a.ndim == 1
    back = model.state_from_array(a)
    assert back == s
    assert np.array_equal(back.to_array(), a)
    w = noisy_input(500, seed=3)
    assert np.array_equal(model.simulate(w, back)[0], model.simulate(w, s)[0])
    # to_array is a copy: changing it changes no state
    a[:] = 12345.0
    assert np.array_equal(model.simulate(w, s)[0], model.simulate(w, back)[0])


def test_state_from_array_refuses_bad_arrays(model):
    a = model.zero_state().to_array()
    with pytest.raises(sopi.LengthMismatchError):
        model.state_from_array(np.append(a, 0.0))
    if len(a):
        bad = a.copy()
        bad[0] = np.nan
        with pytest.raises(sopi.NonFiniteError):
            model.state_from_array(bad)


@pytest.mark.parametrize("family", ["play", "stop"])
def test_operator_outputs_that_disagree_with_the_memory_stack_are_refused(family):
    # 64 operators and more run on the memory stack, which holds the profile of the
    # operator outputs: an edited output was accepted and then ignored (-2.25 where the
    # state said -2.17), in Python and through the C interface alike
    play = sopi.PlayModel(np.arange(1.0, 65.0), np.full(64, 0.01), 1.0)
    model = play if family == "play" else play.as_stop()
    _, state = model.simulate(np.array([30.0, -30.0]))
    a = state.to_array()
    assert np.array_equal(model.state_from_array(a).to_array(), a)
    a[40] = 8.0  # operator 41's output, 0 in the profile
    with pytest.raises(sopi.ParameterError, match="memory stack"):
        model.state_from_array(a)
    # states after single steps and streams are handed out in full, and pass the check
    s = model.stream()
    for x in noisy_input(200, seed=5) * 40:
        s.step(x)
    assert model.state_from_array(s.state.to_array()) == s.state
    _, after_step = model.step(state, 3.0)
    assert model.state_from_array(after_step.to_array()) == after_step


def test_step_has_no_side_effects_and_matches_the_stream(model):
    v = noisy_input(400, seed=4)
    s0 = _after(model, v[:200])
    before = s0.to_array()
    state = s0
    ys = []
    for x in v[200:]:
        y, state = model.step(state, float(x))
        ys.append(y)
    assert np.array_equal(s0.to_array(), before)
    assert np.array_equal(np.array(ys), model.simulate(v[200:], s0)[0])
    assert state == model.simulate(v[200:], s0)[1]
    with pytest.raises(sopi.NonFiniteError):
        model.step(s0, float("nan"))


def test_stream_state_can_be_set(model):
    v = noisy_input(600, seed=5)
    s = _after(model, v[:300])
    stream = model.stream()
    stream.process(noisy_input(50, seed=6))
    stream.state = s
    assert stream.state == s
    assert np.array_equal(stream.process(v[300:]), model.simulate(v[300:], s)[0])
    with pytest.raises(TypeError):
        stream.state = "not a state"


def test_states_are_immutable_and_picklable(model):
    s = _after(model, noisy_input(300, seed=7))
    a = s.to_array()
    for name in dir(s):
        value = getattr(s, name, None)
        if isinstance(value, np.ndarray) and value.size:
            with pytest.raises(ValueError):
                value.flags.writeable = True
            with pytest.raises(ValueError):
                value[...] = 0.0
    assert pickle.loads(pickle.dumps(s)) == s
    assert np.array_equal(s.to_array(), a)


def test_errors_are_value_errors():
    for e in (
        sopi.NonFiniteError,
        sopi.LengthMismatchError,
        sopi.NotInvertibleError,
        sopi.ParameterError,
        sopi.IdentificationError,
    ):
        assert issubclass(e, ValueError)
    with pytest.raises(sopi.NonFiniteError, match="element 1"):
        sopi.PlayModel([1.0, np.inf], [1.0, 1.0])
    with pytest.raises(sopi.ParameterError, match="strictly increasing"):
        sopi.PlayModel([2.0, 1.0], [1.0, 1.0])
    with pytest.raises(sopi.LengthMismatchError):
        sopi.PlayModel([1.0, 2.0], [1.0])
    with pytest.raises(sopi.NotInvertibleError):
        sopi.PlayModel([1.0], [1.0], q=0.0).compensator()


def test_states_without_values_cannot_be_built_hollow():
    # a state class without values to give comes from its model: built bare, it failed
    # later on every use with an AttributeError
    for cls in (sopi.State, sopi.LimitsState, sopi.DelayState, sopi.CreepState):
        with pytest.raises(TypeError, match="comes from its model"):
            cls()
    assert sopi.OffsetState() == sopi.Offset(1.0).zero_state()
