"""The Krasnosel'skii-Pokrovskii model (1.4-1.6): the play-operator evaluation against
(1.4)-(1.5) kernel by kernel, memory properties, the relay limit, identification and the
numerical inverse."""

import json
import pickle
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import kp_reference, piecewise_monotone, random_grid

import sopi
from sopi.kp import KPCompensator, KPModel, KPState, fit_kp
from sopi.preisach import PreisachModel


def kp_literal(grid, weights, a, q, v):
    """(1.4)-(1.6) as written, kernel by kernel in plain Python. Kernels in
    numpy.tril_indices order (alpha = grid[i] >= beta = grid[j]); zero state
    M = delta(-(alpha + beta) / 2), previous input 0."""

    def delta(x):  # (1.4)
        if x < 0:
            return -1.0
        if x > a:
            return 1.0
        return -1.0 + 2.0 * x / a

    grid = [float(g) for g in grid]
    nodes = [(grid[i], grid[j]) for i in range(len(grid)) for j in range(i + 1)]
    M = [delta(-(al + be) / 2) for al, be in nodes]
    prev, out = 0.0, []
    for s in (float(x) for x in v):
        for k, (al, be) in enumerate(nodes):  # (1.5)
            if s > prev:
                M[k] = max(M[k], delta(s - al))
            elif s < prev:
                M[k] = min(M[k], delta(s - be))
        out.append(q * s + sum(w * m for w, m in zip(weights, M, strict=True)))
        prev = s
    return np.array(out)


def random_model(rng, levels, a=1.5, q=None, positive=True, lo=-5.0, hi=5.0):
    grid, w, q = random_grid(rng, levels, positive, q, lo, hi)
    return KPModel(grid, w, a, q)


def scale(m, v):
    return 1.0 + float(np.sum(np.abs(m.weights))) + abs(m.q) * float(np.max(np.abs(v)))


@st.composite
def models_and_inputs(draw, max_len=60):
    xs = draw(st.lists(st.floats(-10.0, 10.0, allow_nan=False), min_size=1, max_size=6))
    grid = np.array(sorted({round(x, 2) for x in xs}))
    n = len(grid) * (len(grid) + 1) // 2
    w = draw(st.lists(st.floats(-2.0, 2.0, allow_nan=False), min_size=n, max_size=n))
    a = draw(st.floats(0.01, 8.0))
    q = draw(st.floats(-1.0, 1.0, allow_nan=False))
    pool = st.one_of(
        st.sampled_from([float(g) for g in grid] + [float(g) + a for g in grid] + [0.0]),
        st.floats(-15.0, 15.0, allow_nan=False),
    )
    v = draw(st.lists(pool, min_size=1, max_size=max_len))
    v = [x for x in v for _ in range(draw(st.integers(1, 2)))]
    return KPModel(grid, w, a, q), np.array(v)


@settings(max_examples=60, deadline=None)
@given(models_and_inputs())
def test_play_form_equals_the_kernels_of_1_5(case):
    m, v = case
    ref = kp_literal(m.grid, m.weights, m.a, m.q, v)
    tol = 1e-12 * scale(m, v) * (1 + float(np.ptp(np.append(v, m.grid))) / m.a)
    assert np.max(np.abs(m(v) - ref)) <= tol
    assert np.max(np.abs(kp_reference(m.grid, m.weights, m.a, m.q, v) - ref)) <= tol
    assert np.max(np.abs(m.operators(v) @ m.weights + m.q * v - ref)) <= tol
    K = m.operators(v)
    assert np.all(K >= -1) and np.all(K <= 1)


def test_minor_loops():
    rng = np.random.default_rng(0)
    m = random_model(rng, 9, a=1.2)

    def path(*turns):
        return np.concatenate([np.linspace(a, b, 31)[1:] for a, b in pairwise(turns)])

    # nested minor loops against (1.5) kernel by kernel
    v = path(0.0, 6.0, -5.0, 4.0, -3.0, 2.5, -1.0, 1.5, 0.2, 1.0, -4.0, 5.0, -6.0)
    ref = kp_literal(m.grid, m.weights, m.a, m.q, v)
    tol = 1e-12 * scale(m, v) * 10
    assert np.max(np.abs(m(v) - ref)) < tol
    # wiping out: rising past 6 erases the loops inside (-4, 6)
    tail = [6.0, 7.0, -2.0, 1.0]
    y1 = m(path(0.0, 6.0, -4.0, 3.0, -2.5, 2.0, -1.0, *tail))
    y2 = m(path(0.0, 6.0, -4.0, *tail))
    n_tail = 30 * (len(tail) - 1)
    assert np.max(np.abs(y1[-n_tail:] - y2[-n_tail:])) < tol
    # congruency: the loop between -1.5 and 2.5 has one shape whatever came before
    loop = path(-1.5, 2.5, -1.5)
    shapes = []
    for history in ([0.0, 6.0, -1.5], [0.0, 4.0, -5.0, 3.5, -1.5]):
        h = path(*history)
        y = m(np.concatenate([h, loop]))
        shapes.append(y[len(h) :] - y[len(h) - 1])
    assert np.max(np.abs(shapes[0] - shapes[1])) < tol and np.ptp(shapes[0]) > 0


def test_counterclockwise_loops_and_the_ramp():
    # one kernel alpha = 1, beta = -1, ramp width 0.5: rising branch from -1 at v = 1 to +1
    # at v = 1.5, falling branch from +1 at v = -0.5 to -1 at v = -1 (1.4, 1.5)
    m = KPModel([-1.0, 1.0], [0.0, 1.0, 0.0], 0.5)
    v = np.concatenate([np.linspace(0, 3, 61), np.linspace(3, -3, 121), np.linspace(-3, 3, 121)])
    y = m(v)
    rising = v[182:]
    assert np.allclose(y[182:], np.clip(-1 + 2 * (rising - 1) / 0.5, -1, 1))
    falling = v[61:182]
    assert np.allclose(y[61:182], np.clip(-1 + 2 * (falling + 1) / 0.5, -1, 1))
    assert sopi.metrics.loop_orientation(v[61:], y[61:]) == "counterclockwise"
    # zero state: the kernel at delta(-(alpha + beta) / 2) = delta(0) = -1
    assert m([0.0])[0] == -1.0


def test_small_ramps_approach_the_relays():
    # levels at half-integers, inputs never inside [x_k, x_k + a]: every kernel is a relay
    rng = np.random.default_rng(1)
    grid = np.arange(-4.5, 5.0)
    n = len(grid) * (len(grid) + 1) // 2
    w = rng.uniform(0, 1, n)
    a = 0.25
    kp, pre = KPModel(grid, w, a, 0.3), PreisachModel(grid, w, 0.3)
    k = rng.integers(-1, len(grid), 3000)
    v = np.where(k < 0, -6.0, grid[np.maximum(k, 0)] + rng.uniform(a + 1e-3, 1.0, 3000))
    assert np.max(np.abs(kp(v) - pre(v))) < 1e-12 * scale(kp, v)


def test_chunks_streams_states_and_files(tmp_path):
    rng = np.random.default_rng(2)
    m = random_model(rng, 7, a=2.0, positive=False, q=-0.2)
    v = piecewise_monotone(rng, n_samples=900, scale=8.0)
    whole = m(v)
    for k in (0, 1, 450, 900):
        y1, s1 = m.simulate(v[:k])
        y2, _ = m.simulate(v[k:], pickle.loads(pickle.dumps(s1)))
        assert np.array_equal(np.concatenate([y1, y2]), whole)
    _, s = m.simulate(v[:450])
    assert isinstance(s, KPState) and s.v_prev == v[449] and len(s.z) == len(m.half_widths)
    stream = m.stream()
    assert np.array_equal([stream.step(x) for x in v], whole)
    assert stream.state == m.simulate(v)[1]
    before = stream.state
    with pytest.raises(ValueError, match="finite"):
        stream.step(float("inf"))
    assert stream.state == before
    stream.reset()
    assert np.array_equal(stream.process(v), whole)
    assert m.zero_state() == KPState(np.zeros(len(m.half_widths)))
    V = np.stack([v, 0.5 * v])
    assert np.array_equal(m(V), np.stack([whole, m(0.5 * v)]))
    for model, x in ((m, v), (random_model(rng, 4).compensator(), v[:100])):
        model.save(tmp_path / "m.json")
        back = sopi.load(tmp_path / "m.json")
        assert type(back) is type(model) and back == model and hash(back) == hash(model)
        assert np.array_equal(back(x), model(x))
        assert sopi.from_dict(json.loads(json.dumps(model.to_dict()))) == model
        again = pickle.loads(pickle.dumps(model))
        assert again == model and np.array_equal(again(x), model(x))
    assert m.to_dict()["type"] == "KPModel" and m.to_dict()["a"] == 2.0


@pytest.mark.parametrize("q", [0.0, 0.3])
def test_fit_recovers_its_own_data(q):
    rng = np.random.default_rng(3)
    grid = np.linspace(-5, 5, 8)
    n = len(grid) * (len(grid) + 1) // 2
    true = KPModel(grid, rng.uniform(0.1, 1, n) * (rng.random(n) < 0.6), 1.7, q)
    t = np.linspace(0, 1, 1500)
    u = np.concatenate(
        [7 * np.sin(2 * np.pi * 8 * t) * (1.1 - t), piecewise_monotone(rng, 1500, scale=7.0)]
    )
    y = true(u) - 1.25
    model, c = fit_kp(u, y, grid=grid, a=1.7)
    assert isinstance(model, KPModel) and np.all(model.weights >= 0) and model.q >= 0
    assert np.max(np.abs(c + model(u) - y)) < 1e-6 * np.ptp(y)
    # defaults: an automatic grid over the input's range and a ramp of two cells; the
    # error (from the grid mismatch) shrinks as the grid gets finer
    errors = []
    for levels in (6, 18):
        model, c = fit_kp(u, y, levels=levels)
        assert len(model.grid) == levels and model.a > 0
        errors.append(np.max(np.abs(c + model(u) - y)) / np.ptp(y))
    assert errors[1] < errors[0] < 0.15


@pytest.mark.parametrize("q", [0.0, 0.4])
def test_compensator_is_exact_to_rounding(q):
    rng = np.random.default_rng(4)
    plant = random_model(rng, 8, a=1.0, q=q)
    comp = plant.compensator()
    assert isinstance(comp, KPCompensator) and comp.plant == plant
    total = float(np.sum(plant.weights))
    y_d = piecewise_monotone(rng, n_samples=250, scale=0.9 * total)
    commands = comp(y_d)
    assert np.max(np.abs(plant(commands) - y_d)) <= 1e-9 * (1 + total)
    cmd, s = comp.simulate(y_d[:100])
    assert s == plant.simulate(cmd)[1]
    assert np.array_equal(comp.simulate(y_d[100:], s)[0], commands[100:])
    assert np.array_equal(comp.stream().process(y_d[:50]), commands[:50])
    if q == 0.0:  # beyond the reachable range the command saturates (a few ulps out)
        out = comp([2 * total, -2 * total])
        top, bottom = plant.grid[-1] + plant.a, plant.grid[0]
        ulps = 8 * np.finfo(float).eps * max(abs(top), abs(bottom))
        assert top < out[0] <= top + ulps and bottom - ulps <= out[1] < bottom
        assert np.allclose(plant(out), [total, -total], rtol=0, atol=1e-12 * total)
    else:
        far = np.array([3 * total, -4 * total])
        assert np.max(np.abs(plant(comp(far)) - far)) <= 1e-9 * (1 + total)


def test_bad_parameters():
    w = np.ones(3)
    with pytest.raises(ValueError, match="a must be > 0"):
        KPModel([0.0, 1.0], w, 0.0)
    with pytest.raises(ValueError, match="a must be finite"):
        KPModel([0.0, 1.0], w, np.inf)
    with pytest.raises(ValueError, match="strictly increasing"):
        KPModel([1.0, 0.0], w, 1.0)
    with pytest.raises(ValueError, match="3 values"):
        KPModel([0.0, 1.0], np.ones(4), 1.0)
    with pytest.raises(ValueError, match="weights must be finite"):
        KPModel([0.0, 1.0], [1.0, np.nan, 1.0], 1.0)
    with pytest.raises(ValueError, match="q must be finite"):
        KPModel([0.0, 1.0], w, 1.0, q=np.nan)
    m = KPModel([0.0, 1.0], w, 1.0)
    with pytest.raises(sopi.NonFiniteError, match="element 2"):
        m([0.0, 1.0, np.inf])
    with pytest.raises(ValueError, match="length mismatch"):
        m.simulate([0.0], KPState([0.0]))
    with pytest.raises(TypeError, match="KPState"):
        m.simulate([0.0], sopi.PlayState([0.0, 0.0]))
    with pytest.raises(sopi.NotInvertibleError, match="not monotone"):
        KPModel([0.0, 1.0], [1.0, -1.0, 1.0], 1.0).compensator()
    with pytest.raises(sopi.NotInvertibleError, match="not monotone"):
        KPModel([0.0, 1.0], w, 1.0, q=-1.0).compensator()
    with pytest.raises(ValueError, match="length mismatch"):
        fit_kp(np.arange(5.0), np.arange(4.0))


def test_core_protocol_bit_for_bit():
    """whole == chunked == streamed == 2-D == step(state, x), states as arrays, Bank and
    series with the core's other models, compensator in series."""
    rng = np.random.default_rng(10)
    m = random_model(rng, 9, a=0.8, q=0.2)
    v = piecewise_monotone(rng, n_samples=3000, scale=7.0)
    whole, final = m.simulate(v)
    y1, s1 = m.simulate(v[:1111])
    y2, s2 = m.simulate(v[1111:], s1)
    assert np.array_equal(np.concatenate([y1, y2]), whole) and s2 == final
    stream = m.stream()
    assert np.array_equal([stream.step(x) for x in v], whole)
    assert stream.state == final
    state, ys = None, []
    for x in v[:200]:
        y, state = m.step(state, x)
        ys.append(y)
    assert np.array_equal(ys, whole[:200]) and state == m.simulate(v[:200])[1]
    y, nxt = m.step(state, 3.0)
    assert state == m.simulate(v[:200])[1]  # left as it was
    assert m.state_from_array(final.to_array()) == final
    assert isinstance(m.state_from_array(final.to_array()), KPState)
    with pytest.raises(sopi.LengthMismatchError):
        m.state_from_array(np.zeros(3))
    with pytest.raises(sopi.NonFiniteError):
        m.state_from_array(np.append(np.zeros(len(m.half_widths)), np.nan))
    V = np.stack([v, -0.5 * v, 0.3 * v])
    Y, states = m.simulate(V)
    assert np.array_equal(Y[0], whole) and np.array_equal(Y[1], m(-0.5 * v))
    assert states[0] == final
    play = sopi.PlayModel([1.0, 2.0], [0.5, 0.2], 0.7)
    bank = sopi.Bank([m, play, m.compensator()])
    B = bank(V)
    assert np.array_equal(B[0], whole) and np.array_equal(B[1], play(-0.5 * v))
    assert np.array_equal(B[2], m.compensator()(0.3 * v))
    chain = sopi.series(play, m)
    assert np.array_equal(chain(v), m(play(v)))
    _, chain_state = chain.simulate(v)
    assert chain_state.states[1] == m.simulate(play(v))[1]
    # the compensator in series with its plant reproduces the desired output
    total = float(np.sum(m.weights))
    y_d = piecewise_monotone(rng, n_samples=2000, scale=0.8 * total)
    comp = m.compensator()
    out = sopi.series(comp, m)(y_d)
    assert np.max(np.abs(out - y_d)) <= comp.accuracy + 1e-12 * (1 + total)
    cmd, cs = comp.simulate(y_d)
    assert cs == m.simulate(cmd)[1]
    assert np.array_equal(comp.stream().process(y_d), cmd)
    assert np.array_equal(comp(np.stack([y_d, y_d])), np.stack([cmd, cmd]))


def test_compensator_tolerance_and_files():
    rng = np.random.default_rng(11)
    m = random_model(rng, 6, a=1.0, q=0.1)
    loose = m.compensator(tol=1e-3, max_iter=30)
    assert loose.accuracy == 1e-3 and loose.tolerance == (1e-3, 30)
    assert m.compensator().accuracy == 0.0
    total = float(np.sum(m.weights))
    y_d = piecewise_monotone(rng, n_samples=500, scale=0.8 * total)
    assert np.max(np.abs(m(loose(y_d)) - y_d)) <= 1e-3 + 1e-12 * total
    back = sopi.from_dict(loose.to_dict())
    assert back == loose and back.tolerance == (1e-3, 30)
    assert pickle.loads(pickle.dumps(loose)) == loose
    with pytest.raises(sopi.ParameterError):
        m.compensator(tol=-1.0)
    # files written before the core had the KP model
    old = {
        "schema": "sopi-model",
        "version": 1,
        "type": "KPCompensator",
        "plant": {
            "type": "KPModel",
            "grid": [-1.0, 0.5, 2.0],
            "weights": [0.1] * 6,
            "a": 0.7,
            "q": 0.2,
        },
    }
    comp = sopi.from_dict(old)
    assert isinstance(comp, KPCompensator) and comp.accuracy == 0.0
    assert comp.plant == KPModel([-1.0, 0.5, 2.0], [0.1] * 6, 0.7, 0.2)
    plant = sopi.from_dict({"schema": "sopi-model", "version": 1, **old["plant"]})
    assert plant == comp.plant and plant.to_dict()["type"] == "KPModel"
    assert KPCompensator(plant) == plant.compensator()
    with pytest.raises(TypeError):
        KPCompensator(sopi.PlayModel([1.0], [1.0], 1.0))


def test_properties_and_density():
    m = KPModel([0.0, 1.0, 3.0], [[1.0, 0, 0], [2.0, 3.0, 0], [4.0, 5.0, 6.0]], 0.5, 0.25)
    assert np.array_equal(m.weights, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert np.array_equal(m.density, np.tril(m.density)) and m.density[2, 1] == 5.0
    assert m.n == 6 and m.a == 0.5 and m.q == 0.25
    assert np.array_equal(m.half_widths, [0.0, 0.5, 1.0, 1.5])
    assert not m.grid.flags.writeable and not m.weights.flags.writeable
    s = KPState([1.0, 2.0, 3.0, 4.0], 0.5)
    assert np.array_equal(s.z, [1.0, 2.0, 3.0, 4.0]) and s.v_prev == 0.5
    assert not s.z.flags.writeable
    assert eval(repr(s), {"KPState": KPState}) == s
    assert eval(repr(m), {"KPModel": KPModel}) == m
    with pytest.raises(ValueError, match="above the diagonal"):
        KPModel([0.0, 1.0], [[1.0, 1.0], [1.0, 1.0]], 1.0)


def test_fit_represents_a_popi_on_unseen_inputs():
    """The defaults of `sopi.fit(model="kp")` (grid and ramp from the data) represent the
    paper's POPI within 3 % peak error on inputs not used for the fit."""
    truth = sopi.PlayModel.exponential(3.548, 0.097, 0.034, q=0.65, n=10)
    t = np.linspace(0, 1, 10_000)
    train = np.concatenate(
        [
            40 * np.sin(2 * np.pi * 10 * t) * (1.05 - t),
            piecewise_monotone(np.random.default_rng(5), 10_000, scale=40.0),
        ]
    )
    f = sopi.fit(train, truth(train), model="kp")
    assert np.all(f.model.weights >= 0) and f.model.q >= 0
    for k, v in enumerate(
        [
            30 * np.sin(2 * np.pi * 3 * t[:4000]) + 8 * np.sin(2 * np.pi * 17 * t[:4000]),
            piecewise_monotone(np.random.default_rng(9), 6000, scale=38.0),
            np.concatenate([np.linspace(0, 39, 500), np.linspace(39, -39, 1000)]),
        ]
    ):
        y = truth(v)
        peak = np.max(np.abs(f.predict(v) - y)) / np.max(np.abs(y))
        assert peak < 0.03, (k, peak)
    # and it has a compensator
    y_d = truth(train[:2000])
    assert np.max(np.abs(f.predict(f.compensate(y_d)) - y_d)) < 1e-9 * np.ptp(y_d)


def test_the_fit_is_the_same_model_in_other_units_and_for_a_rounding_shift():
    # the diagonal kernels of the default grid sum to a function linear in the input,
    # as the linear term is: non-negative least squares took whichever vertex rounding
    # favoured (q = 0.30 in V, 0 for v + 1e-9, 0.64 in kV), models that agree on the
    # record and part beyond it; the tie-break makes them one
    plant = sopi.PlayModel.exponential(sigma=3.548, alpha=0.097, beta=0.034, q=0.65, n=10)
    t = np.arange(0, 4, 1 / 2000.0)
    v = 50 + 40 * np.sin(2 * np.pi * t) * (0.6 + 0.4 * np.sin(2 * np.pi * 0.25 * t))
    y = plant(v - 50)
    wider = 50 + 44 * np.sin(2 * np.pi * t[:2000])  # 10 % beyond the record's amplitude
    base = sopi.fit(v, y, model="kp")
    for scale, shift in [(1e-3, 0.0), (1.0, 1e-9), (2.0, 0.0)]:
        other = sopi.fit(scale * v + shift, y, model="kp")
        assert other.model.q / scale == pytest.approx(base.model.q, abs=1e-9 * (1 + base.model.q))
        np.testing.assert_allclose(
            other.predict(scale * wider + shift), base.predict(wider), rtol=0, atol=1e-8
        )


def test_bad_input_gets_typed_errors():
    m = KPModel([0.0, 1.0, 2.0], np.ones(6), 0.5, 0.1)
    comp = m.compensator()
    for model in (m, comp):
        with pytest.raises(sopi.NonFiniteError):
            model([0.0, np.nan])
        with pytest.raises(sopi.NonFiniteError):
            model.stream().step(np.inf)
        with pytest.raises(sopi.NonFiniteError):
            model.step(None, np.nan)
        with pytest.raises(TypeError):
            model.simulate([0.0], sopi.PlayState([0.0]))
    with pytest.raises(sopi.NonFiniteError):
        m.operators([0.0, np.inf])
    with pytest.raises(sopi.ParameterError, match="too wide"):
        KPModel([-1e308, 1e308], np.ones(3), 1.0)
    # a ramp below the levels' rounding had its sums ramp over the whole cell
    with pytest.raises(sopi.ParameterError, match="below the rounding of the grid's levels"):
        KPModel([10.0, 11.0], np.ones(3), 3e-14)
    with pytest.raises(sopi.ParameterError, match="below the rounding"):
        KPModel([-1e-323, 1e-323], np.ones(3), 5e-324)  # subnormal levels
    with pytest.raises(sopi.ParameterError, match="slope 2 rho / a overflows"):
        KPModel([-2.66, -2.0], np.full(3, 1e296), 1e-13)  # NaN outputs on its ramps
    narrow = KPModel([10.0, 11.0], np.ones(3), 64 * 2.0**-52 * 11.0)
    assert narrow([10.05])[0] == pytest.approx(narrow.operators([10.05])[0] @ narrow.weights)
    with pytest.raises(sopi.ParameterError, match="constant"):
        fit_kp(np.ones(100), np.arange(100.0))
    with pytest.raises(sopi.NonFiniteError):
        KPState([0.0, np.nan])


@settings(max_examples=40, deadline=None)
@given(models_and_inputs(max_len=40), st.floats(0.0, 1.0))
def test_compensator_meets_reachable_targets(case, q):
    m, v = case
    m = KPModel(m.grid, np.abs(m.weights), m.a, q)
    y_d = m(v)  # reachable by construction
    comp = m.compensator()
    cmd, state = comp.simulate(y_d)
    total = float(np.sum(m.weights))
    assert np.max(np.abs(m(cmd) - y_d)) <= 1e-9 * (1 + total + q * float(np.max(np.abs(v))))
    assert state == m.simulate(cmd)[1]
    assert np.array_equal([comp.stream().step(y) for y in y_d[:1]], cmd[:1])
