"""The discrete Preisach model (1.1-1.3): staircase evaluation against relays one by one,
memory properties, the PI special case, identification and the numerical inverse."""

import json
import pickle
import warnings
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import piecewise_monotone, random_grid
from reference_preisach import brute_force, pattern

import sopi
from sopi.preisach import (
    PreisachCompensator,
    PreisachModel,
    PreisachState,
    fit_preisach,
)


def relays_literal(grid, weights, q, v):
    """(1.1)-(1.3) relay by relay in plain Python. Relays in numpy.tril_indices order;
    zero state: +1 iff alpha + beta < 0, previous input 0; a diagonal relay at v = alpha
    takes the direction of the move (the documented tie rule)."""
    grid = [float(g) for g in grid]
    nodes = [(grid[i], grid[j]) for i in range(len(grid)) for j in range(i + 1)]
    state = [1.0 if a + b < 0 else -1.0 for a, b in nodes]
    prev, out = 0.0, []
    for s in (float(x) for x in v):
        for k, (a, b) in enumerate(nodes):
            up, down = s >= a, s <= b
            if up and down:
                if s > prev:
                    state[k] = 1.0
                elif s < prev:
                    state[k] = -1.0
            elif up:
                state[k] = 1.0
            elif down:
                state[k] = -1.0
        out.append(q * s + sum(w * g for w, g in zip(weights, state, strict=True)))
        prev = s
    return np.array(out)


def random_model(rng, levels, positive=True, q=None, lo=-5.0, hi=5.0):
    grid, w, q = random_grid(rng, levels, positive, q, lo, hi)
    return PreisachModel(grid, w, q)


grids = st.lists(
    st.floats(-10.0, 10.0, allow_nan=False).map(lambda x: round(x, 2)), min_size=1, max_size=6
).map(lambda xs: np.array(sorted(set(xs))))


@st.composite
def models_and_inputs(draw, max_len=60):
    grid = draw(grids)
    n = len(grid) * (len(grid) + 1) // 2
    w = draw(st.lists(st.floats(-2.0, 2.0, allow_nan=False), min_size=n, max_size=n))
    q = draw(st.floats(-1.0, 1.0, allow_nan=False))
    pool = st.one_of(
        st.sampled_from([float(g) for g in grid] + [0.0]),
        st.floats(-12.0, 12.0, allow_nan=False),
    )
    v = draw(st.lists(pool, min_size=1, max_size=max_len))
    v = [x for x in v for _ in range(draw(st.integers(1, 2)))]  # repeats
    return PreisachModel(grid, w, q), np.array(v)


def scale(m, v):
    return 1.0 + float(np.sum(np.abs(m.weights))) + abs(m.q) * float(np.max(np.abs(v)))


@settings(max_examples=60, deadline=None)
@given(models_and_inputs())
def test_staircase_equals_relays_one_by_one(case):
    m, v = case
    ref = relays_literal(m.grid, m.weights, m.q, v)
    tol = 1e-12 * scale(m, v)
    assert np.max(np.abs(m(v) - ref)) <= tol
    assert np.max(np.abs(brute_force(m, v) - ref)) <= tol
    assert np.max(np.abs(m.operators(v) @ m.weights + m.q * v - ref)) <= tol
    # from a state reached elsewhere, the relays (replayed from its extrema) agree too
    k = len(v) // 2
    _, s = m.simulate(v[:k])
    assert np.max(np.abs(m.simulate(v[k:], s)[0] - ref[k:])) <= tol
    assert np.max(np.abs(brute_force(m, v[k:], s) - ref[k:])) <= tol
    assert np.max(np.abs(m.operators(v[k:], s) @ m.weights + m.q * v[k:] - ref[k:])) <= tol


def test_zero_state_is_demagnetised():
    rng = np.random.default_rng(0)
    for grid in ([-3.0, -1.0, 0.0, 0.5, 2.0], [1.0, 2.0], [-2.0, -1.0], [0.0], [-1.0, 2.0]):
        n = len(grid) * (len(grid) + 1) // 2
        m = PreisachModel(grid, rng.uniform(0, 1, n))
        relays = m.operators([0.0])[0]
        rows, cols = np.tril_indices(len(grid))
        expected = np.where(np.add(np.array(grid)[rows], np.array(grid)[cols]) < 0, 1.0, -1.0)
        assert np.array_equal(relays, expected)
        # the staircase of the zero state switches the same relays
        assert np.array_equal(pattern(m, m.zero_state())[0], expected)
        assert m.zero_state().v_prev == 0.0
    # a symmetric density starts at about 0, as the play models do
    x = np.arange(-4.5, 5.0)
    m = PreisachModel(x, np.ones(len(x) * (len(x) + 1) // 2))
    rows, cols = np.tril_indices(len(x))
    on = np.sum(x[rows] + x[cols] < 0)
    assert m([0.0])[0] == on - (m.n - on)


def test_wiping_out():
    rng = np.random.default_rng(1)
    m = random_model(rng, 9)

    def path(*turns):
        return np.concatenate([np.linspace(a, b, 25)[1:] for a, b in pairwise(turns)])

    # a minor loop inside (-4, 6) is wiped out by the rise past 6: the outputs after it and
    # the final state are those of the history without the loop
    tail = [6.0, 7.0, -2.0, 1.0]
    with_loop = path(0.0, 6.0, -4.0, 3.0, -2.5, 2.0, -1.0, *tail)
    without = path(0.0, 6.0, -4.0, *tail)
    y1, s1 = m.simulate(with_loop)
    y2, s2 = m.simulate(without)
    n_tail = 24 * (len(tail) - 1)
    assert np.array_equal(y1[-n_tail:], y2[-n_tail:])
    assert s1 == s2
    ref = relays_literal(m.grid, m.weights, m.q, with_loop)
    assert np.max(np.abs(y1 - ref)) < 1e-12 * scale(m, with_loop)


def test_congruent_minor_loops():
    rng = np.random.default_rng(2)
    m = random_model(rng, 10)
    loop = np.concatenate([np.linspace(-1.5, 2.5, 30)[1:], np.linspace(2.5, -1.5, 30)[1:]])
    outs = []
    for history in ([0.0, 6.0, -1.5], [0.0, 4.0, -5.0, 3.5, -1.5], [0.0, -6.0, 5.0, -1.5]):
        v = np.concatenate([np.linspace(a, b, 40) for a, b in pairwise(history)])
        y = m(np.concatenate([v, loop]))
        outs.append(y[len(v) :] - y[len(v) - 1])  # the loop relative to its start
        ref = relays_literal(m.grid, m.weights, m.q, np.concatenate([v, loop]))
        assert np.max(np.abs(y - ref)) < 1e-12 * scale(m, v)
    # same input extrema, different histories: the same loop shape
    assert np.max(np.abs(outs[0] - outs[1])) < 1e-12 * scale(m, loop)
    assert np.max(np.abs(outs[0] - outs[2])) < 1e-12 * scale(m, loop)
    assert np.ptp(outs[0]) > 0


def test_memory_stays_bounded():
    m = random_model(np.random.default_rng(3), 6)
    t = np.linspace(0, 200, 20001)
    v = 6 * np.exp(-t / 80) * np.sin(t)  # 30 decaying cycles: many distinct extrema
    _, s = m.simulate(v)
    assert len(s.extrema) <= 2 * len(m.grid) + 4


def test_chunks_streams_states_and_files(tmp_path):
    rng = np.random.default_rng(4)
    m = random_model(rng, 8, positive=False, q=0.3)
    v = piecewise_monotone(rng, n_samples=900, scale=7.0)
    v[100:110] = m.grid[3]  # exactly on a level, repeated
    whole = m(v)
    for k in (0, 1, 333, 899, 900):
        y1, s1 = m.simulate(v[:k])
        y2, _ = m.simulate(v[k:], pickle.loads(pickle.dumps(s1)))
        assert np.array_equal(np.concatenate([y1, y2]), whole)
    stream = m.stream()
    assert np.array_equal([stream.step(x) for x in v], whole)
    assert stream.state == m.simulate(v)[1]
    before = stream.state
    with pytest.raises(ValueError, match="finite"):
        stream.step(float("nan"))
    with pytest.raises(ValueError, match="finite"):
        stream.process([1.0, float("inf")])
    assert stream.state == before
    stream.reset()
    assert np.array_equal(stream.process(v), whole)
    # a stream from a state continues the run
    _, s = m.simulate(v[:500])
    assert np.array_equal(m.stream(s).process(v[500:]), whole[500:])
    # channels
    V = np.stack([v, -v])
    assert np.array_equal(m(V), np.stack([whole, m(-v)]))
    # files and pickles
    for model in (m, random_model(rng, 5).compensator()):
        model.save(tmp_path / "m.json")
        back = sopi.load(tmp_path / "m.json")
        assert type(back) is type(model) and back == model and hash(back) == hash(model)
        assert np.array_equal(back(v), model(v))
        assert sopi.from_dict(json.loads(json.dumps(model.to_dict()))) == model
        again = pickle.loads(pickle.dumps(model))
        assert again == model and np.array_equal(again(v), model(v))
    assert m.to_dict()["type"] == "PreisachModel"
    assert PreisachModel(m.grid, m.density, m.q) == m  # 2-D weights, same model


def pi_on_grid(r, p, q, levels, h=1.0):
    """A PI model as a Preisach model: weight p_j h / 2 on the nodes of alpha - beta =
    2 r_j, on levels at half-integer multiples of h (symmetric about 0)."""
    x = (np.arange(levels) - (levels - 1) / 2) * h
    rows, cols = np.tril_indices(levels)
    w = np.zeros(len(rows))
    for rj, pj in zip(r, p, strict=True):
        on_line = np.isclose(x[rows] - x[cols], 2 * rj)
        assert on_line.any()
        w[on_line] = pj * h / 2
    return PreisachModel(x, w, q)


def test_pi_model_is_a_preisach_model():
    rng = np.random.default_rng(5)
    r = np.array([0.0, 1.0, 2.0, 3.0])
    p = np.array([0.5, 0.25, 0.75, 0.125])  # dyadic: every sum exact
    q = 0.375
    pre, pi = pi_on_grid(r, p, q, levels=12), sopi.PlayModel(r, p, q)
    # inputs on the integers (midway between levels) within the grid reach: exact
    v = np.clip(np.cumsum(rng.integers(-2, 3, 3000)), -6, 6).astype(float)
    assert np.array_equal(pre(v), pi(v))
    # any weights: equal to rounding
    p2 = rng.uniform(0.0, 1.0, 4)
    pre2, pi2 = pi_on_grid(r, p2, 0.2, levels=12), sopi.PlayModel(r, p2, 0.2)
    assert np.max(np.abs(pre2(v) - pi2(v))) < 1e-12
    # off the grid: within the grid error, half a level spacing times the weights
    vr = 6 * np.sin(np.linspace(0, 20, 2000)) * np.linspace(1, 0.2, 2000)
    err = np.max(np.abs(pre2(vr) - pi2(vr)))
    assert 0 < err <= np.sum(p2) / 2 + 1e-12
    # a finer grid halves it
    pre3 = pi_on_grid(r, p2, 0.2, levels=24, h=0.5)
    assert np.max(np.abs(pre3(vr) - pi2(vr))) <= np.sum(p2) / 4 + 1e-12


def sparse_model(rng, grid, q):
    n = len(grid) * (len(grid) + 1) // 2
    w = rng.uniform(0.1, 1.0, n) * (rng.random(n) < 0.6)
    return PreisachModel(grid, w, q)


def excitation(rng, n, reach):
    t = np.linspace(0, 1, n)
    v = reach * np.sin(2 * np.pi * 8 * t) * (1.1 - t)
    return np.concatenate([v, piecewise_monotone(rng, n_samples=n, scale=reach)])


@pytest.mark.parametrize("q", [0.0, 0.4])
def test_fit_recovers_its_own_data(q):
    rng = np.random.default_rng(6)
    grid = np.linspace(-5, 5, 9)
    true = sparse_model(rng, grid, q)
    u = excitation(rng, 1500, 6.0)
    y = true(u) + 2.5
    model, c = fit_preisach(u, y, grid=grid)
    assert isinstance(model, PreisachModel) and np.all(model.weights >= 0) and model.q >= 0
    assert np.max(np.abs(c + model(u) - y)) < 1e-6 * np.ptp(y)
    # without the offset and the linear term, on data without them
    y0 = sparse_model(rng, grid, 0.0)(u)
    model, c = fit_preisach(u, y0, grid=grid, offset=False, linear=False, warmup=100)
    assert c == 0.0 and model.q == 0.0
    assert np.max(np.abs(model(u) - y0)[100:]) < 1e-6 * np.ptp(y0)


def test_fit_on_a_long_record():
    # long enough that the fit runs on the Gram matrix of the relay outputs
    rng = np.random.default_rng(10)
    grid = np.linspace(-5, 5, 9)
    true = sparse_model(rng, grid, 0.4)
    u = np.tile(excitation(rng, 1500, 6.0), 30)
    y = true(u) + 2.5
    model, c = fit_preisach(u, y, grid=grid, warmup=10)
    assert np.max(np.abs(c + model(u) - y)) < 1e-6 * np.ptp(y)


def test_fit_a_pi_plant_with_an_automatic_grid():
    rng = np.random.default_rng(7)
    plant = sopi.PlayModel.exponential(3.548, 0.097, 0.034, q=0.65, n=10)
    u = excitation(rng, 1500, 40.0)
    y = plant(u)
    errors = []
    for levels in (6, 16):
        model, c = fit_preisach(u, y, levels=levels)
        assert len(model.grid) == levels
        errors.append(np.max(np.abs(c + model(u) - y)) / np.ptp(y))
    assert errors[1] < errors[0] < 0.05


@pytest.mark.parametrize("q", [0.0, 0.5])
def test_compensator_within_its_documented_accuracy(q):
    rng = np.random.default_rng(8)
    for levels in (6, 25):
        plant = random_model(rng, levels, q=q)
        comp = plant.compensator()
        assert isinstance(comp, PreisachCompensator) and comp.plant == plant
        total = float(np.sum(plant.weights))
        y_d = piecewise_monotone(rng, n_samples=400, scale=0.9 * total)
        commands = comp(y_d)
        err = np.max(np.abs(plant(commands) - y_d))
        assert err <= comp.accuracy + 1e-9 * (1 + total)
        # the compensator's state is the plant's as driven by the commands
        cmd, s = comp.simulate(y_d[:200])
        assert s == plant.simulate(cmd)[1]
        assert np.array_equal(comp.simulate(y_d[200:], s)[0], commands[200:])
        assert np.array_equal([comp.stream().step(y) for y in y_d[:1]], commands[:1])
    # a fine grid makes the staircase, and so the error, small
    assert comp.accuracy < 0.15 * total


def test_levels_that_are_neighbouring_floats_count_as_one_line_in_the_accuracy():
    # No input lies between two such levels, so a target between the outputs on either
    # side of both is missed by up to half their joint jump: the stated accuracy covers
    # it (it was half of one line's jump, exceeded up to 1.6 times on these models).
    rng = np.random.default_rng(1)
    for trial in range(200):
        grid = np.sort(rng.uniform(-1, 1, rng.integers(2, 8)))
        i = rng.integers(0, len(grid))
        grid = np.unique(np.concatenate([grid, [np.nextafter(grid[i], 2)]]))
        n = len(grid)
        w = rng.uniform(0, 1, n * (n + 1) // 2) * (rng.uniform(size=n * (n + 1) // 2) < 0.7)
        plant = PreisachModel(grid, w, q=(0.0, 0.1)[trial % 2])
        comp = plant.compensator()
        y_d = rng.uniform(-0.99, 0.99, 400) * np.sum(w)
        miss = np.max(np.abs(plant(comp(y_d)) - y_d))
        assert miss <= comp.accuracy * (1 + 1e-12), (trial, miss, comp.accuracy)


@pytest.mark.parametrize(
    ("grid", "weights", "targets", "outputs"),
    [
        # a grid 0.002 wide at 1000: the move off a jump, 2^-36 of the span, was below an
        # ulp of the level and left the command on the jump (output 6 for a target 0.25)
        ([1000.0, 1000.001, 1000.002], [1.0] * 6, [-6.0, 0.25], [-6.0, 0.0]),
        # levels that are neighbouring floats: the move crossed the other one
        ([-1.0, np.nextafter(-1.0, 0)], [0.63, 0.0, 0.92], [0.0, 1.5], [-0.29, 1.55]),
        ([1.0, 1 + 2**-52, 1 + 2**-51], [1.0] * 6, [-6.0, 6.0], [-6.0, 6.0]),
    ],
    ids=["narrow-far-from-0", "two-neighbours", "three-neighbours"],
)
def test_a_root_at_a_jump_stays_on_its_side_of_it(grid, weights, targets, outputs):
    plant = PreisachModel(grid, weights)
    comp = plant.compensator()
    y = plant(comp(targets))
    # the output nearest each target that an input reaches from the state
    np.testing.assert_allclose(y, outputs, atol=1e-12)
    assert np.max(np.abs(y - targets)) <= comp.accuracy


@pytest.mark.parametrize("x0", [0.0, 50.0, 1234.5])
def test_a_fits_command_path_keeps_the_stated_accuracy_through_its_offsets(x0):
    # a target inside a jump puts the command at a grid level, where the relays switch;
    # a fit's command path adds the input offset and its plant takes it off again, and
    # that rounding must not flip a relay (it cost a second jump)
    truth = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    t = np.arange(0, 2, 1e-3)
    v = x0 + 50 + 40 * np.sin(2 * np.pi * t)
    y = 3 + truth(v - v[0])
    fit = sopi.fit(v, y, model="preisach")
    accuracy = fit.model.compensator().accuracy
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sopi.RangeWarning)
        command = fit.compensate(y, limits=None)
    assert np.max(np.abs(fit.predict(command) - y)) <= accuracy * (1 + 1e-9)
    # with a linear part the move off the level changes the output: never beyond the
    # stated accuracy (a tiny jump at a large level: the move is not taken)
    m = PreisachModel([1e5], [1e-9], 1.0)
    comp = m.compensator()
    y_d = m(np.array([1e5, 0.0, 1e5]))
    assert np.max(np.abs(m(comp(y_d)) - y_d)) <= comp.accuracy
    # and no command sits on a grid level
    grid = fit.model.grid
    u = command - fit.input_offset
    assert np.min(np.abs(u[:, None] - grid[None, :])) > 1e-12 * np.ptp(grid)


def test_compensator_saturates_and_extends():
    rng = np.random.default_rng(9)
    plant = random_model(rng, 5, q=0.0)
    total = float(np.sum(plant.weights))
    commands = plant.compensator()([2 * total, -2 * total, 0.0])
    # at the saturation levels, or a hair beyond (2^-36 of the grid's span): at the level
    # itself the last relay's switch sits on the edge, and an offset's rounding flips it
    span = np.ptp(plant.grid)
    assert 0 <= commands[0] - plant.grid[-1] <= 1e-10 * span
    assert 0 <= plant.grid[0] - commands[1] <= 1e-10 * span
    assert np.allclose(plant(commands[:2]), [total, -total], rtol=0, atol=1e-12 * total)
    # with q > 0 every output is reachable
    plant = random_model(rng, 5, q=0.5)
    comp = plant.compensator()
    y_d = np.array([50.0, -80.0, 3.0, 3.0])
    assert np.max(np.abs(plant(comp(y_d)) - y_d)) <= comp.accuracy + 1e-12


def test_weights_as_the_triangles_rows():
    grid = [0.0, 1.0, 2.0]
    rows = [[0.5], [0.25, 1.0], [0.125, 2.0, 0.75]]
    flat = [0.5, 0.25, 1.0, 0.125, 2.0, 0.75]
    v = np.array([0.0, 2.5, -0.5, 1.5, 0.2, 2.2])
    by_rows = PreisachModel(grid, rows, q=0.1)
    np.testing.assert_array_equal(by_rows.weights, flat)
    np.testing.assert_array_equal(by_rows(v), PreisachModel(grid, flat, q=0.1)(v))
    np.testing.assert_array_equal(sopi.KPModel(grid, rows, 0.5).weights, flat)
    with pytest.raises(sopi.LengthMismatchError, match=r"rows of 1, 2, ..., 3 values; got rows"):
        PreisachModel(grid, [[0.5], [0.25, 1.0, 3.0], [0.125, 2.0]])
    with pytest.raises(sopi.LengthMismatchError, match="rows of 1, 2, ..., 2"):
        PreisachModel([0.0, 1.0], [[0.5], [0.25, 1.0], [1.0]])


def test_bad_parameters():
    w3 = np.ones(6)
    with pytest.raises(ValueError, match="strictly increasing"):
        PreisachModel([0.0, 2.0, 1.0], w3)
    with pytest.raises(ValueError, match="strictly increasing"):
        PreisachModel([0.0, 1.0, 1.0], w3)
    with pytest.raises(ValueError, match="grid must be finite"):
        PreisachModel([0.0, np.nan, 1.0], w3)
    with pytest.raises(ValueError, match="at least one"):
        PreisachModel([], [])
    with pytest.raises(ValueError, match="6 values"):
        PreisachModel([0.0, 1.0, 2.0], np.ones(5))
    with pytest.raises(ValueError, match="weights must be finite"):
        PreisachModel([0.0, 1.0, 2.0], [1, 1, np.inf, 1, 1, 1])
    with pytest.raises(ValueError, match="above the diagonal"):
        PreisachModel([0.0, 1.0], [[1.0, 1.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match="2 x 2"):
        PreisachModel([0.0, 1.0], np.ones((3, 3)))
    with pytest.raises(ValueError, match="q must be finite"):
        PreisachModel([0.0, 1.0, 2.0], w3, np.nan)
    with pytest.raises(TypeError):
        PreisachModel([0.0, 1.0, 2.0], w3, "1")
    m = PreisachModel([0.0, 1.0, 2.0], w3)
    with pytest.raises(sopi.NonFiniteError, match="element 1"):
        m([0.0, np.nan])
    with pytest.raises(TypeError, match="PreisachState"):
        m.simulate([0.0], sopi.PlayState([0.0]))
    with pytest.raises(ValueError, match="alternate"):
        PreisachState([1.0, 2.0])
    with pytest.raises(ValueError, match="alternate"):
        PreisachState([3.0, -1.0, 4.0])
    with pytest.raises(ValueError, match="finite"):
        PreisachState([np.inf])
    with pytest.raises(ValueError, match="not monotone"):
        PreisachModel([0.0, 1.0], [1.0, -0.5, 1.0]).compensator()
    with pytest.raises(ValueError, match="not monotone"):
        PreisachModel([0.0, 1.0], [1.0, 0.5, 1.0], q=-0.1).compensator()
    with pytest.raises(sopi.NotInvertibleError):
        PreisachModel([0.0, 1.0], [1.0, -0.5, 1.0]).compensator()
    with pytest.raises(ValueError, match="tol must be >= 0"):
        m.compensator(tol=-1.0)
    with pytest.raises(TypeError, match="PreisachModel"):
        PreisachCompensator(sopi.PlayModel([0.0], [1.0]))
    # a state array of another model is refused in full
    other = PreisachModel([0.0, 1.5, 2.0], w3 * 2).simulate([3.0, 0.5])[1].to_array()
    with pytest.raises(sopi.ParameterError):
        m.state_from_array(other)
    with pytest.raises(AttributeError):
        m.q = 2.0
    with pytest.raises(ValueError):
        fit_preisach(np.zeros(10), np.zeros(10))  # a constant input switches nothing
    with pytest.raises(ValueError, match="length mismatch"):
        fit_preisach(np.arange(10.0), np.zeros(9))


def test_core_model_protocol():
    """series, Bank, 2-D input, streams, step, state vectors: the common model protocol."""
    rng = np.random.default_rng(11)
    plant = random_model(rng, 12, q=0.3)
    comp = plant.compensator()
    v = piecewise_monotone(rng, n_samples=1500, scale=6.0)
    y = plant(v)
    # whole == chunked == streamed == channels, bit for bit
    y1, s1 = plant.simulate(v[:700])
    y2, s2 = plant.simulate(v[700:], s1)
    assert np.array_equal(np.concatenate([y1, y2]), y)
    stream = plant.stream()
    assert isinstance(stream, sopi.Stream)
    assert np.array_equal([stream.step(x) for x in v], y)
    assert stream.state == s2 == plant.simulate(v)[1]
    V = np.stack([v, v[::-1], np.zeros_like(v)])
    Y, states = plant.simulate(V)
    assert np.array_equal(Y[0], y) and np.array_equal(Y[1], plant(v[::-1]))
    assert states[0] == s2
    bank = sopi.Bank([plant, comp, plant])
    B = bank(V)
    assert np.array_equal(B[0], y) and np.array_equal(B[1], comp(v[::-1]))
    # step from a state leaves it as it is; state vectors round-trip bit for bit
    out, nxt = plant.step(s1, v[700])
    assert out == y[700] and nxt == plant.simulate(v[700:701], s1)[1]
    a = s2.to_array()
    back = plant.state_from_array(a)
    assert back == s2 and np.array_equal(back.to_array(), a)
    assert plant.zero_state() == plant.simulate(np.zeros(0))[1]
    assert plant.zero_state().v_prev == 0.0
    bad = a.copy()
    bad[1 + int(a[0])] = 1.0  # a value beyond the depth
    with pytest.raises(ValueError):
        plant.state_from_array(bad)
    with pytest.raises(sopi.LengthMismatchError):
        plant.state_from_array(a[:-1])
    # a hand-built state works on any model; extrema no grid level separates merge
    g = plant.grid
    hand = PreisachState([g[8] + 0.01, g[2], g[8] + 0.001])
    assert plant.simulate([], hand)[1] == PreisachState([g[8] + 0.001])
    assert np.max(np.abs(plant.simulate(v, hand)[0] - brute_force(plant, v, hand))) < 1e-10
    s_other = random_model(rng, 12, q=0.3).simulate(v[:300])[1]
    assert np.allclose(plant.simulate(v[300:], s_other)[0], brute_force(plant, v[300:], s_other))
    assert pickle.loads(pickle.dumps(s2)) == s2 and pickle.loads(pickle.dumps(hand)) == hand
    # series: the compensator cancels the plant within its accuracy
    y_d = piecewise_monotone(rng, n_samples=1500, scale=0.8 * float(np.sum(plant.weights)))
    chain = sopi.series(comp, plant)
    assert np.max(np.abs(chain(y_d) - y_d)) <= comp.accuracy + 1e-9
    assert type(chain.models[0]) is PreisachCompensator and chain.models[1] == plant
    assert sopi.series(plant).models[0] == plant
    # the compensator's state is the plant's as driven by the commands
    cmd, s = comp.simulate(y_d)
    assert s == plant.simulate(cmd)[1]
    assert np.array_equal(comp.stream().process(y_d), cmd)
    # a tolerance: looser, still within it, and saved with the model
    loose = plant.compensator(tol=0.5, max_iter=20)
    assert loose.accuracy == max(0.5, comp.accuracy)
    assert np.max(np.abs(plant(loose(y_d)) - y_d)) <= loose.accuracy + 1e-9
    again = sopi.from_dict(loose.to_dict())
    assert again == loose and again.accuracy == loose.accuracy
    assert loose != comp


def test_old_files_load(tmp_path):
    # written by the pure-Python version
    model = {
        "schema": "sopi-model",
        "version": 1,
        "type": "PreisachModel",
        "grid": [-1.0, 0.5, 2.0],
        "weights": [0.5, 0.25, 1.0, 0.0, 0.75, 0.125],
        "q": 0.25,
    }
    plant = {k: v for k, v in model.items() if k not in ("schema", "version")}
    comp = {"schema": "sopi-model", "version": 1, "type": "PreisachCompensator", "plant": plant}
    for d in (model, comp):
        path = tmp_path / "m.json"
        path.write_text(json.dumps(d))
        m = sopi.load(path)
        assert m.to_dict() == d
    m = sopi.load(path)
    assert isinstance(m, PreisachCompensator) and m.plant == sopi.from_dict(model)
    assert m.plant.compensator() == m


def test_fit_represents_a_popi_on_unseen_inputs():
    """With its defaults the fit represents a known POPI within 3 % peak error on inputs
    it was not fitted to."""
    plant = sopi.PlayModel.exponential(3.548, 0.097, 0.034, q=0.65, n=10)
    t = np.linspace(0.0, 1.0, 4000)
    envelope = np.concatenate([np.linspace(1.0, 0.1, 2000), np.linspace(0.1, 1.0, 2000)])
    u = 40.0 * envelope * np.sin(2 * np.pi * 12 * t)  # multi-amplitude training input
    fit = sopi.fit(u, plant(u), model="preisach")
    model = fit.model
    assert np.all(model.weights >= 0) and model.q >= 0
    model.compensator()  # always exists
    tv = np.linspace(0.0, 1.0, 3000)
    for v in (
        38.0 * np.sin(2 * np.pi * 5 * tv) * np.exp(-2 * tv),
        20.0 * np.sin(2 * np.pi * 3 * tv) + 15.0 * np.sin(2 * np.pi * 11 * tv),
        piecewise_monotone(np.random.default_rng(12), n_samples=3000, scale=35.0),
    ):
        y = plant(v)
        err = np.max(np.abs(fit.predict(v) - y))
        assert err / np.ptp(y) < 0.03, err / np.ptp(y)
