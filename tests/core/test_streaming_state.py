"""Chunked simulation, streams and states: everything agrees with m(v) exactly."""

import copy
import pickle

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from reference import piecewise_monotone
from strategies import inputs, models, seeds

import sopi


def make_models(r, p, q):
    play = sopi.PlayModel(r, p, q)
    stop = (
        sopi.StopModel(r[r > 0], p[r > 0], q) if np.any(r > 0) else sopi.StopModel([1.0], [1.0], q)
    )
    return {
        "play": play,
        "stop": stop,
        "series": sopi.series(play, stop),
        "series3": sopi.series(stop, play, sopi.PlayModel([0.5, 1.5], [0.2, -0.1], 0.9)),
    }


KINDS = ["play", "stop", "series", "series3"]


def state_class(kind):
    return {"play": sopi.PlayState, "stop": sopi.StopState}.get(kind, sopi.SeriesState)


@pytest.mark.parametrize("kind", KINDS)
@given(m=models(zero_ok=True), v=inputs(max_len=300))
def test_simulate_from_none_equals_call(kind, m, v):
    model = make_models(*m)[kind]
    y, state = model.simulate(v)
    np.testing.assert_array_equal(y, model(v))
    assert isinstance(state, state_class(kind))
    y2, state2 = model.simulate(v, None)
    np.testing.assert_array_equal(y2, y)
    assert state2 == state


@pytest.mark.parametrize("kind", KINDS)
@given(
    m=models(zero_ok=True), v=inputs(max_len=300), cuts=st.lists(st.floats(0.0, 1.0), max_size=5)
)
def test_chunked_simulate_equals_whole(kind, m, v, cuts):
    model = make_models(*m)[kind]
    whole, final = model.simulate(v)
    points = sorted({int(c * len(v)) for c in cuts} | {0, len(v)})
    pieces, state = [], None
    for a, b in zip(points[:-1], points[1:], strict=True):
        y, state = model.simulate(v[a:b], state)
        pieces.append(y)
    np.testing.assert_array_equal(np.concatenate(pieces), whole)
    assert state == final


@pytest.mark.parametrize("kind", KINDS)
@given(m=models(zero_ok=True), v=inputs(max_len=200))
def test_stream_step_equals_call(kind, m, v):
    model = make_models(*m)[kind]
    stream = model.stream()
    out = [stream.step(float(x)) for x in v]
    assert all(isinstance(y, float) for y in out)
    out = np.array(out)
    np.testing.assert_array_equal(out, model(v))
    _, final = model.simulate(v)
    assert stream.state == final


@pytest.mark.parametrize("kind", KINDS)
@given(
    m=models(zero_ok=True), v=inputs(max_len=300), sizes=st.lists(st.integers(0, 60), max_size=8)
)
def test_stream_process_blocks_equals_call(kind, m, v, sizes):
    model = make_models(*m)[kind]
    stream = model.stream()
    pieces, pos = [], 0
    for size in sizes:
        pieces.append(stream.process(v[pos : pos + size]))
        pos = min(len(v), pos + size)
    pieces.append(stream.process(v[pos:]))
    np.testing.assert_array_equal(np.concatenate(pieces), model(v))
    assert stream.state == model.simulate(v)[1]


@pytest.mark.parametrize("kind", KINDS)
@given(m=models(zero_ok=True), v=inputs(max_len=300), k=st.floats(0.0, 1.0))
def test_stream_mixing_step_and_process(kind, m, v, k):
    model = make_models(*m)[kind]
    k = int(k * len(v))
    stream = model.stream()
    head = stream.process(v[:k])
    tail = [stream.step(x) for x in v[k:]]
    np.testing.assert_array_equal(np.r_[head, tail], model(v))


@pytest.mark.parametrize("kind", KINDS)
@given(m=models(zero_ok=True), v=inputs(max_len=300), k=st.floats(0.0, 1.0))
def test_stream_from_state_and_reset(kind, m, v, k):
    model = make_models(*m)[kind]
    k = int(k * len(v))
    _, mid = model.simulate(v[:k])
    expected = model(v)[k:]
    stream = model.stream(mid)
    assert stream.state == mid
    np.testing.assert_array_equal(stream.process(v[k:]), expected)
    stream.reset()  # back to the state the stream started from, not the zero state
    assert stream.state == mid
    np.testing.assert_array_equal(stream.process(v[k:]), expected)
    # a stream from no state resets to the zero state
    fresh = model.stream()
    fresh.process(v)
    fresh.reset()
    assert fresh.state == model.stream().state
    np.testing.assert_array_equal(fresh.process(v), model(v))


@pytest.mark.parametrize("kind", KINDS)
@given(m=models(zero_ok=True), v=inputs(max_len=300), k=st.floats(0.0, 1.0))
def test_state_pickles_and_continues_identically(kind, m, v, k):
    model = make_models(*m)[kind]
    k = int(k * len(v))
    _, mid = model.simulate(v[:k])
    for clone in (pickle.loads(pickle.dumps(mid)), copy.deepcopy(mid), copy.copy(mid)):
        assert clone == mid
        assert type(clone) is type(mid)
        y1, s1 = model.simulate(v[k:], mid)
        y2, s2 = model.simulate(v[k:], clone)
        np.testing.assert_array_equal(y1, y2)
        assert s1 == s2
        np.testing.assert_array_equal(model.stream(clone).process(v[k:]), model(v)[k:])


@given(m=models(zero_ok=True), seed=seeds)
def test_operators_chunked(m, seed):
    r, p, q = m
    models_ = make_models(r, p, q)
    v = piecewise_monotone(np.random.default_rng(seed), 400, scale=15.0)
    k = int(np.random.default_rng(seed).integers(0, len(v)))
    for kind in ("play", "stop"):
        model = models_[kind]
        whole = model.operators(v)
        _, mid = model.simulate(v[:k])
        np.testing.assert_array_equal(
            np.vstack([model.operators(v[:k]), model.operators(v[k:], mid)]), whole
        )


def test_play_state_contents():
    model = sopi.PlayModel([1.0, 2.0], [1.0, 1.0])
    v = np.array([0.5, 3.0, 2.5])
    _, state = model.simulate(v)
    np.testing.assert_array_equal(state.z, model.operators(v)[-1])
    np.testing.assert_allclose(state.z, [2.0, 1.0], atol=0)
    assert state == sopi.PlayState(np.array([2.0, 1.0]))
    assert state != sopi.PlayState(np.array([2.0, 1.5]))


def test_stop_state_contents():
    model = sopi.StopModel([1.0, 2.0], [1.0, 1.0])
    v = np.array([0.5, 3.0, 2.5])
    _, state = model.simulate(v)
    assert state.v_prev == 2.5
    np.testing.assert_allclose(state.w, model.operators(v)[-1], atol=1e-15)
    np.testing.assert_allclose(state.w, [0.5, 1.5], atol=1e-15)
    assert state == sopi.StopState(np.array([0.5, 1.5]), 2.5)
    assert state != sopi.StopState(np.array([0.5, 1.5]), 2.0)


def test_series_state_holds_component_states():
    a = sopi.PlayModel([1.0, 2.0], [1.0, 0.5], 0.5)
    b = sopi.StopModel([1.0], [2.0], 0.1)
    model = sopi.series(a, b)
    v = piecewise_monotone(np.random.default_rng(2), 200, scale=8.0)
    _, state = model.simulate(v)
    assert isinstance(state.states, tuple)
    assert len(state.states) == 2
    _, sa = a.simulate(v)
    _, sb = b.simulate(a(v))
    assert state.states[0] == sa
    assert state.states[1] == sb


def test_zero_state_is_default():
    model = sopi.PlayModel([1.0, 2.0], [1.0, 0.5], 0.5)
    v = piecewise_monotone(np.random.default_rng(4), 200, scale=8.0)
    np.testing.assert_array_equal(model.simulate(v, sopi.PlayState(np.zeros(2)))[0], model(v))
    stop = sopi.StopModel([1.0, 2.0], [1.0, 0.5], 0.5)
    np.testing.assert_array_equal(stop.simulate(v, sopi.StopState(np.zeros(2), 0.0))[0], stop(v))
    assert model.stream().state == sopi.PlayState(np.zeros(2))
    assert stop.stream().state == sopi.StopState(np.zeros(2), 0.0)


def test_states_are_immutable():
    model = sopi.PlayModel([1.0, 2.0], [1.0, 0.5], 0.5)
    v = piecewise_monotone(np.random.default_rng(6), 200, scale=8.0)
    _, state = model.simulate(v[:100])
    expected = model(v)[100:]
    with pytest.raises((AttributeError, TypeError)):
        state.z = np.zeros(2)
    try:  # either the array is read-only or it is a copy
        state.z[0] = 1e6
    except ValueError:
        pass
    np.testing.assert_array_equal(model.simulate(v[100:], state)[0], expected)
    stop = sopi.StopModel([1.0, 2.0], [1.0, 0.5], 0.5)
    _, sstate = stop.simulate(v[:100])
    with pytest.raises((AttributeError, TypeError)):
        sstate.v_prev = 3.0
    with pytest.raises((AttributeError, TypeError)):
        sstate.w = np.zeros(2)
    # the array given to the constructor is copied
    z = np.array([0.5, -0.5])
    st_ = sopi.PlayState(z)
    z[0] = 100.0
    assert st_.z[0] == 0.5


def test_stream_state_is_a_snapshot():
    model = sopi.StopModel([1.0, 2.0], [1.0, 0.5], 0.5)
    stream = model.stream()
    stream.process([1.0, 2.0, 3.0])
    snap = stream.state
    stream.process([-5.0, 4.0])
    assert snap == model.simulate([1.0, 2.0, 3.0])[1]
    assert stream.state == model.simulate([1.0, 2.0, 3.0, -5.0, 4.0])[1]


def test_model_attributes_are_read_only():
    model = sopi.PlayModel([1.0, 2.0], [1.0, 0.5], 0.5)
    v = piecewise_monotone(np.random.default_rng(8), 100, scale=8.0)
    expected = model(v)
    for name in ("thresholds", "weights"):
        arr = getattr(model, name)
        assert arr.dtype == np.float64
        try:
            arr[0] = 42.0
        except ValueError:
            pass
    np.testing.assert_array_equal(model(v), expected)
    with pytest.raises((AttributeError, TypeError)):
        model.q = 3.0
    # the caller's arrays are not aliased either
    r = np.array([1.0, 2.0])
    p = np.array([1.0, 0.5])
    other = sopi.PlayModel(r, p, 0.5)
    r[0], p[0] = 1.5, -7.0
    np.testing.assert_array_equal(other(v), expected)


def test_input_array_is_not_modified():
    v = piecewise_monotone(np.random.default_rng(9), 100, scale=8.0)
    before = v.copy()
    for model in make_models(np.array([1.0, 2.0]), np.array([1.0, -0.5]), 0.3).values():
        model(v)
        model.simulate(v)
        model.stream().process(v)
    np.testing.assert_array_equal(v, before)


@pytest.mark.slow
def test_long_stream_blocks():
    rng = np.random.default_rng(10)
    v = np.cumsum(rng.normal(size=200_000))
    model = sopi.series(
        sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10),
        sopi.StopModel.exponential(9.8722, 0.1683, 0.0058, 10),
    )
    stream = model.stream()
    out = np.concatenate([stream.process(b) for b in np.array_split(v, 37)])
    np.testing.assert_array_equal(out, model(v))


def test_a_stream_busy_in_another_thread_says_so():
    """A stream whose process() runs (the GIL released) in one thread, called from another:
    pyo3's RuntimeError('Already borrowed') named nothing (found by audit)."""
    import threading

    model = sopi.PlayModel(np.linspace(0.1, 5.0, 200), np.full(200, 0.01), 1.0)
    stream = model.stream()
    v = 3.0 * np.sin(np.arange(3_000_000) / 50.0)
    started = threading.Event()

    def run():
        started.set()
        stream.process(v)

    worker = threading.Thread(target=run)
    worker.start()
    started.wait()
    errors = []
    while worker.is_alive():
        try:
            stream.step(0.5)
        except RuntimeError as e:
            errors.append(str(e))
    worker.join()
    assert errors, "the steps never met the running process()"
    assert all("in use by another thread" in e and "model.stream()" in e for e in errors)
    with pytest.raises(RuntimeError, match="in use by another thread"):
        worker = threading.Thread(target=run)
        worker.start()
        started.wait()
        try:
            while worker.is_alive():
                _ = stream.state
        finally:
            worker.join()
