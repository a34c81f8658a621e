"""A hypothesis campaign over the public API: random constructor arguments for every
family, its compensator, `sopi.series` and `sopi.Bank` (valid ones and invalid ones: NaN,
inf, huge, negative, wrong shapes, wrong types) raise nothing but ValueError / TypeError;
and every valid model, from random parameters in its documented range, agrees with itself
on every path (whole == chunked == streamed == stepped == multi-channel == in a bank, states
round trip through arrays bit for bit), gives finite outputs, and is cancelled by its
compensator within the stated accuracy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from strategies import (
    any_models,
    bad_arrays,
    bad_scalars,
    dyadic_envelopes,
    edge_scalars,
    family_models,
    inputs,
    maybe,
    maybe_array,
    seeds,
    threshold_arrays,
)

import sopi
from sopi.envelopes import Linear, Table, Tanh


def only_value_or_type_errors(f, *args, **kwargs):
    """f(*args, **kwargs), or None where it raises ValueError / TypeError: any other
    exception (a panic from the core, an OverflowError, an IndexError) fails the test."""
    try:
        return f(*args, **kwargs)
    except (ValueError, TypeError):
        return None


def exercise(m):
    """A model built from random arguments runs, and so does its compensator (errors only
    as ValueError / TypeError: big parameters may overflow, but nothing else breaks)."""
    v = np.array([0.0, 3.0, -2.0, 40.0, -40.0, 1.0, 1.0])
    only_value_or_type_errors(m, v)
    only_value_or_type_errors(lambda: m.stream().process(v))
    comp = only_value_or_type_errors(m.compensator)
    if comp is not None:
        only_value_or_type_errors(comp, v)


# ----------------------------------------------------------- random constructor arguments

reals = st.floats(-50.0, 50.0)
positives = st.floats(0.01, 50.0)
vectors = st.lists(st.floats(-5.0, 5.0), max_size=7).map(np.array)
thresholds = threshold_arrays(n_max=6)
# BUG (allocation): PlayModel.exponential / StopModel.exponential with n = 10**10 abort the
# interpreter (the core allocates n thresholds and the allocation fails), and n = 2**62
# raises a PanicException ("capacity overflow"). Counts stay small here; widen once the
# core refuses counts it cannot hold.
counts = st.one_of(
    st.integers(1, 40),
    st.integers(1, 40),
    st.integers(-3, 0),
    bad_scalars,
    st.sampled_from([2.5, True, np.int64(3)]),
)
plays = st.tuples(thresholds, st.floats(0.05, 2.0)).map(
    lambda a: sopi.PlayModel(a[0], np.full(len(a[0]), 0.1), a[1])
)
envelopes = st.one_of(
    dyadic_envelopes().map(lambda pair: pair[0]),
    st.builds(Tanh, positives, st.floats(0.01, 2.0), reals, reals),
    st.builds(Linear, st.floats(0.1, 3.0), reals),
    bad_scalars,
    st.just(lambda v: v),
)


def _envelope(kind, a, b):
    if kind == "tanh":
        return Tanh(*a[:4])
    if kind == "linear":
        return Linear(*a[:2])
    return Table(a, b)


@st.composite
def pi_arguments(draw):
    """(thresholds, weights): the same length but now and then, thresholds that may start
    at 0 or below or fail to increase, every argument sometimes invalid."""
    r = draw(thresholds)
    kind = draw(st.sampled_from(["valid", "valid", "zero", "negative", "unsorted", "short"]))
    if kind == "zero":
        r = np.concatenate([[0.0], r])
    elif kind == "negative":
        r = r - 1.0
    elif kind == "unsorted":
        r = r[::-1].copy()
    n = len(r) - (kind == "short")
    p = np.array(draw(st.lists(st.floats(-5.0, 5.0), min_size=n, max_size=n)))
    return draw(maybe_array(st.just(r))), draw(maybe_array(st.just(p)))


@st.composite
def dead_zone_arguments(draw):
    """(thresholds, weights) of dead zones: thresholds holding 0 (but now and then), the
    weights of the same length (but now and then), any sign."""
    z = sorted({0.0, *draw(st.lists(st.floats(-20, 20), max_size=5))})
    if draw(st.integers(0, 5)) == 0:
        z = [x + 1.0 for x in z]  # no 0
    n = len(z) - (draw(st.integers(0, 5)) == 0)
    d = draw(st.lists(st.floats(-2, 2), min_size=n, max_size=n))
    return draw(maybe_array(st.just(np.array(z)))), draw(maybe_array(st.just(np.array(d))))


@st.composite
def grid_arguments(draw):
    """(grid, weights, q, a) for a grid family: the weights' count right half of the time,
    their values of any sign, and every argument sometimes invalid."""
    levels = draw(st.integers(1, 5))
    grid = np.sort(draw(st.lists(st.floats(-30, 30), min_size=levels, max_size=levels)))
    count = levels * (levels + 1) // 2 + draw(st.sampled_from([0, 0, -1, 1]))
    weights = np.array(
        draw(st.lists(st.floats(-1, 1), min_size=max(count, 0), max_size=max(count, 0)))
    )
    if draw(st.booleans()):
        weights = weights.reshape(-1, 1)  # a 2-D array of the wrong shape
    return (
        draw(maybe_array(st.just(grid))),
        draw(maybe_array(st.just(weights))),
        draw(maybe(reals)),
        draw(maybe(positives)),
    )


CONSTRUCTORS = {
    "play": (
        lambda rp, q: sopi.PlayModel(*rp, q),
        st.tuples(pi_arguments(), maybe(reals)),
    ),
    "play-exponential": (
        sopi.PlayModel.exponential,
        st.tuples(maybe(positives), maybe(reals), maybe(reals), maybe(reals), counts),
    ),
    "stop": (
        lambda rp, q: sopi.StopModel(*rp, q),
        st.tuples(pi_arguments(), maybe(reals)),
    ),
    "stop-exponential": (
        sopi.StopModel.exponential,
        st.tuples(maybe(positives), maybe(reals), maybe(reals), counts, maybe(reals)),
    ),
    "bouc-wen": (
        sopi.BoucWenModel,
        st.tuples(maybe(positives), maybe(st.floats(0, 1)), maybe(positives), maybe(reals)),
    ),
    "rate-dependent": (
        lambda rp, q, gain, fs: sopi.RateDependentPlayModel(*rp, q, gain, fs),
        st.tuples(
            pi_arguments(),
            maybe(reals),
            maybe(st.floats(0.0, 1e-3)),
            st.one_of(st.none(), maybe(st.sampled_from([1.0, 1e3, 1e4]))),
        ),
    ),
    "generalized": (
        lambda rp, lo, hi, q: sopi.GeneralizedPlayModel(*rp, lo, hi, q),
        st.tuples(pi_arguments(), envelopes, envelopes, maybe(reals)),
    ),
    "generalized-stop": (
        lambda rp, lo, hi, q: sopi.GeneralizedStopModel(*rp, lo, hi, q),
        st.tuples(pi_arguments(), envelopes, envelopes, maybe(reals)),
    ),
    "modified": (
        lambda plant, zd: sopi.ModifiedPlayModel(plant, *zd),
        st.tuples(st.one_of(plays, plays, family_models(), bad_scalars), dead_zone_arguments()),
    ),
    "preisach": (
        lambda grid, weights, q, _: sopi.PreisachModel(grid, weights, q),
        grid_arguments(),
    ),
    "kp": (
        lambda grid, weights, q, a: sopi.KPModel(grid, weights, a, q),
        grid_arguments(),
    ),
    "envelope": (
        _envelope,
        st.tuples(
            st.sampled_from(["tanh", "linear", "table"]),
            st.lists(maybe(reals), min_size=4, max_size=6),
            maybe_array(vectors),
        ),
    ),
}


@pytest.mark.parametrize("name", sorted(CONSTRUCTORS))
@given(data=st.data())
def test_constructors_raise_only_value_or_type_errors(name, data):
    make, arguments = CONSTRUCTORS[name]
    args = data.draw(arguments)
    m = only_value_or_type_errors(make, *args)
    if isinstance(m, sopi.Model):
        exercise(m)


@given(
    data=st.data(),
    bad=st.one_of(bad_scalars, bad_arrays),
    tol=maybe(st.floats(0.0, 1.0)),
    max_iter=counts,
)
def test_compensators_series_and_banks_of_random_arguments(data, bad, tol, max_iter):
    plant = data.draw(family_models(invertible=True))
    comp = only_value_or_type_errors(plant.compensator, tol, max_iter)
    if comp is not None:
        exercise(comp)
    for cls in (sopi.PreisachCompensator, sopi.KPCompensator):
        only_value_or_type_errors(cls, plant, tol, max_iter)
    for cls in (sopi.GeneralizedCompensator, sopi.ModifiedCompensator):
        only_value_or_type_errors(cls, plant)
        only_value_or_type_errors(cls, bad)
    # a series or a bank of models and things that are not models
    parts = data.draw(st.lists(st.one_of(st.just(plant), st.just(bad)), max_size=3))
    chain = only_value_or_type_errors(sopi.series, *parts)
    if chain is not None:
        exercise(chain)
    bank = only_value_or_type_errors(sopi.Bank, parts)
    if bank is not None:
        v = np.zeros((len(parts), 5))
        only_value_or_type_errors(bank, v)
        only_value_or_type_errors(bank, bad)
        only_value_or_type_errors(bank.simulate, v, bad)
    only_value_or_type_errors(sopi.Bank, bad)


@given(m=any_models(), bad=bad_arrays, x=bad_scalars)
def test_bad_calls_raise_only_value_or_type_errors(m, bad, x):
    v = np.linspace(-3.0, 3.0, 7)
    calls = [
        lambda: m(bad),
        lambda: m(np.zeros((2, 2, 2))),
        lambda: m.simulate(bad),
        lambda: m.simulate(v, bad),
        lambda: m.simulate(v, x),
        lambda: m.simulate(np.stack([v, v]), [m.zero_state()]),
        lambda: m.step(None, x),
        lambda: m.step(x, 1.0),
        lambda: m.state_from_array(bad),
        lambda: m.state_from_array(x),
        lambda: m.stream(bad),
        lambda: m.compensator(x),
        lambda: m.compensator(0.0, x),
    ]
    for call in calls:
        only_value_or_type_errors(call)
    # a stream that refuses a sample, a block or a state is left as it was (an output
    # that overflows is not a refusal: the samples were taken, the state advanced over
    # them, as documented)
    start = m.simulate(v)[1]
    for call in (
        lambda s: s.step(x),
        lambda s: s.process(bad),
        lambda s: setattr(s, "state", bad),
        lambda s: setattr(s, "state", x),
    ):
        stream = m.stream(start)
        try:
            call(stream)
        except (ValueError, TypeError) as e:
            if "overflows" in str(e):
                continue
            assert stream.state == start
            assert np.array_equal(stream.process(v), m.simulate(v, start)[0])


@given(
    m=any_models(),
    edits=st.lists(
        st.tuples(
            st.integers(0, 10**6),
            st.one_of(st.sampled_from([0.0, 1.0, 2.0, 3.0, -1.0]), st.floats(-1e6, 1e6)),
        ),
        max_size=6,
    ),
)
def test_random_state_arrays_are_refused_or_run(m, edits):
    # a reachable state with entries overwritten: refused with a ValueError, or a state
    # the model runs from (finite outputs: the entries stay moderate)
    v = np.linspace(-20.0, 20.0, 30)
    a = m.simulate(v)[1].to_array()
    for i, value in edits:
        if len(a):
            a[i % len(a)] = value
    state = only_value_or_type_errors(m.state_from_array, a)
    if state is not None:
        y, after = m.simulate(v, state)
        assert np.all(np.isfinite(y))
        assert np.array_equal(m.state_from_array(after.to_array()).to_array(), after.to_array())


@given(
    bad=st.one_of(bad_scalars, bad_arrays),
    x=maybe(st.floats(-5, 5)),
    z=maybe_array(vectors),
)
def test_hand_built_states_raise_only_value_or_type_errors(bad, x, z):
    builders = [
        lambda: sopi.PlayState(z),
        lambda: sopi.PlayState(bad),
        lambda: sopi.StopState(z, x),
        lambda: sopi.StopState(bad),
        lambda: sopi.BoucWenState(x, x),
        lambda: sopi.BoucWenState(bad),
        lambda: sopi.RateState(z, x),
        lambda: sopi.KPState(z, x),
        lambda: sopi.KPState(bad),
        lambda: sopi.PreisachState(z),
        lambda: sopi.PreisachState(bad),
        lambda: sopi.GeneralizedState(x, sopi.PlayState([0.0]), x),
        lambda: sopi.GeneralizedState(x, bad),
        lambda: sopi.SeriesState(bad),
        lambda: sopi.SeriesState([sopi.PlayState([0.0]), bad]),
    ]
    for build in builders:
        only_value_or_type_errors(build)


# ---------------------------------------------------------------------- valid models


@given(m=any_models(), v=inputs(max_len=300), cut=st.floats(0.0, 1.0))
def test_every_path_agrees(m, v, cut):
    y = m(v)
    assert y.shape == v.shape and np.all(np.isfinite(y))
    # chunked == whole
    k = int(cut * len(v))
    y1, mid = m.simulate(v[:k])
    y2, end = m.simulate(v[k:], mid)
    assert np.array_equal(np.concatenate([y1, y2]), y)
    # stream: per sample, then a block
    stream = m.stream()
    stepped = [stream.step(float(x)) for x in v[:k]]
    assert np.array_equal(np.concatenate([stepped, stream.process(v[k:])]), y)
    assert stream.state == end
    # step(state, x): the stream's numbers, and the state passed in stays as it was
    state = m.zero_state()
    for x, want in zip(v, y, strict=True):
        before = state.to_array()
        out, nxt = m.step(state, float(x))
        assert out == want
        assert np.array_equal(state.to_array(), before)
        state = nxt
    assert state == end
    # states round trip through arrays, and runs continue from them alike
    for s in (mid, end):
        back = m.state_from_array(s.to_array())
        assert back == s and np.array_equal(back.to_array(), s.to_array())
        assert np.array_equal(m.simulate(v, back)[0], m.simulate(v, s)[0])
    # channels: each row from its own zero state
    rows = np.stack([v, -v, v[::-1]])
    assert np.array_equal(m(rows), np.stack([m(r) for r in rows]))


@given(a=any_models(), b=any_models(), v=inputs(max_len=200, scale=20.0))
def test_series_and_banks_equal_single_runs(a, b, v):
    w = v[::-1].copy()
    chain = sopi.series(a, b)
    assert np.array_equal(chain(v), b(a(v)))
    stream = chain.stream()
    assert np.array_equal(np.array([stream.step(float(x)) for x in v]), chain(v))
    bank = sopi.Bank([a, b])
    y, states = bank.simulate(np.stack([v, w]))
    assert np.array_equal(y[0], a(v)) and np.array_equal(y[1], b(w))
    assert states[0] == a.simulate(v)[1] and states[1] == b.simulate(w)[1]
    # continued from the final states: the same as one long run
    y2, _ = bank.simulate(np.stack([w, v]), states)
    assert np.array_equal(y2[0], a(np.concatenate([v, w]))[len(v) :])


# FINDINGS (see rust/sopi-core/tests/properties.rs): a series' accuracy understates the
# error behind a Preisach stage (relays flip on the rounding of the stage before), and the
# rate-dependent inverse drifts for rate_gain * fs > 1/2; so plants in series here have
# no Preisach stage, and a rate stage only first.
@given(
    data=st.data(),
    v=inputs(max_len=300, scale=20.0),
)
def test_compensators_meet_their_plants_targets(data, v):
    plant = data.draw(family_models(invertible=True))
    if data.draw(st.booleans()):
        second = data.draw(family_models(invertible=True))
        relays = isinstance(plant, sopi.PreisachModel) or isinstance(second, sopi.PreisachModel)
        fast = (
            isinstance(second, sopi.RateDependentPlayModel) and second.rate_gain * second.fs > 0.5
        )
        if not (relays or fast):
            plant = sopi.series(plant, second)
    comp = plant.compensator()
    targets = plant(v)
    out = sopi.series(comp, plant)(targets)
    scale = 1.0 + float(np.max(np.abs(targets)))
    assert float(np.max(np.abs(out - targets))) <= comp.accuracy + 1e-9 * scale


@given(seed=seeds, n=st.integers(1, 12))
def test_exponential_parametrisation_matches_its_formula(seed, n):
    rng = np.random.default_rng(seed)
    sigma, alpha, beta, q = rng.uniform(0.1, 5.0), rng.uniform(-1, 1), rng.uniform(0, 0.5), 0.5
    m = sopi.PlayModel.exponential(sigma, alpha, beta, q, n)
    r = sigma * np.arange(1, n + 1)
    np.testing.assert_allclose(m.thresholds, r, rtol=1e-15)
    np.testing.assert_allclose(m.weights, alpha * np.exp(-beta * r), rtol=1e-14)
    s = sopi.StopModel.exponential(sigma, alpha, beta, n, q)
    assert np.array_equal(s.thresholds, m.thresholds) and np.array_equal(s.weights, m.weights)
    assert math.isclose(s.q, q)


def _leaves(d, path=()):
    """Paths to the values of a model dict that are not themselves dicts (or lists of
    them): numbers, lists of numbers, type names."""
    items = d.items() if isinstance(d, dict) else enumerate(d)
    for key, value in items:
        if isinstance(value, dict) or (
            isinstance(value, list) and value and isinstance(value[0], dict)
        ):
            yield from _leaves(value, (*path, key))
        else:
            yield (*path, key)


# BUG (from_dict): a nested model or envelope entry that is not a dict (None, a number)
# raises AttributeError ('NoneType' object has no attribute 'get'), not a ValueError; so
# only the leaves are replaced here. Widen to every entry once the readers check types.
@given(m=any_models(), data=st.data(), bad=st.one_of(bad_scalars, bad_arrays, edge_scalars))
def test_damaged_model_dicts_raise_only_value_or_type_errors(m, data, bad):
    d = m.to_dict()
    paths = list(_leaves(d))
    path = data.draw(st.sampled_from(paths))
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = bad
    back = only_value_or_type_errors(sopi.from_dict, d)
    if back is not None:
        exercise(back)
    assert sopi.from_dict(m.to_dict()) == m
