"""The generalized PI model (asymmetric envelopes), its stop form and its compensator."""

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import piecewise_monotone, popi_ref

import sopi
from sopi.envelopes import Custom, Linear, Table, Tanh


def envelope_ref(g, x):
    """An envelope from its formula, in numpy (independent of the core's evaluation)."""
    x = np.asarray(x, dtype=float)
    if isinstance(g, Tanh):
        return g.a0 * np.tanh(g.a1 * x + g.a2) + g.a3
    if isinstance(g, Linear):
        return g.k * x + g.c
    gx, gy = np.asarray(g.x), np.asarray(g.y)
    inside = np.interp(x, gx, gy)
    left = gy[0] + (x - gx[0]) * (gy[1] - gy[0]) / (gx[1] - gx[0])
    right = gy[-1] + (x - gx[-1]) * (gy[-1] - gy[-2]) / (gx[-1] - gx[-2])
    return np.where(x < gx[0], left, np.where(x > gx[-1], right, inside))


def generalized_ref(v, r, p, q, g_l, g_r):
    """The generalized play written from its definition, operator by operator:
    w_k = max(g_l(v_k) - r, min(g_r(v_k) + r, w_{k-1})), y = q S_0 + sum p_j S_{r_j}."""
    rs = np.concatenate([[0.0], r])
    w = np.zeros(len(rs))
    y = np.empty(len(v))
    for k, x in enumerate(v):
        lo, hi = float(envelope_ref(g_l, x)), float(envelope_ref(g_r, x))
        w = np.maximum(lo - rs, np.minimum(hi + rs, w))
        y[k] = q * w[0] + p @ w[1:]
    return y


ENVELOPES = {
    "tanh": (Tanh(40.0, 1 / 30, 0.2, -40 * np.tanh(0.2)),) * 2,
    "band": (Linear(1.0, -1.5), Linear(1.0, 1.5)),
    "asymmetric": (Tanh(40.0, 1 / 25, 0.0, 0.0), Tanh(40.0, 1 / 25, 0.1, 1.0)),
    "table": (
        Table([-40.0, 0.0, 15.0, 40.0], [-25.0, 0.0, 12.0, 20.0]),
        Table([-40.0, 0.0, 15.0, 40.0], [-23.5, 1.5, 13.0, 22.0]),
    ),
}


@pytest.mark.parametrize("name", ENVELOPES)
def test_equals_the_definition(name):
    g_l, g_r = ENVELOPES[name]
    r, p, q = np.array([1.0, 4.0, 9.0]), np.array([0.2, 0.15, 0.1]), 0.6
    v = piecewise_monotone(np.random.default_rng(1), n_samples=600, scale=30.0)
    m = sopi.GeneralizedPlayModel(r, p, g_l, g_r, q)
    assert np.allclose(m(v), generalized_ref(v, r, p, q, g_l, g_r), rtol=0, atol=1e-12)
    assert np.allclose(m.as_stop()(v), m(v), rtol=0, atol=1e-12)
    assert np.allclose(m.as_stop().as_play()(v), m(v), rtol=0, atol=1e-12)


def test_identity_envelopes_give_the_classical_model():
    r, p = np.array([1.0, 3.0]), np.array([0.4, 0.2])
    v = piecewise_monotone(np.random.default_rng(2), n_samples=500, scale=8.0)
    ident = Linear(1.0, 0.0)
    m = sopi.GeneralizedPlayModel(r, p, ident, ident, 0.5)
    assert np.array_equal(m(v), sopi.PlayModel(r, p, 0.5)(v))
    assert np.allclose(m(v), popi_ref(v, r, p, 0.5), rtol=0, atol=1e-12)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), name=st.sampled_from(sorted(ENVELOPES)))
def test_compensator_reproduces_the_desired_output(seed, name):
    g_l, g_r = ENVELOPES[name]
    rng = np.random.default_rng(seed)
    r = np.cumsum(rng.uniform(0.5, 3.0, 6))
    p = rng.uniform(0.02, 0.2, 6)
    m = sopi.GeneralizedPlayModel(r, p, g_l, g_r, 0.5)
    y_d = m(piecewise_monotone(rng, n_samples=1500, scale=25.0))  # reachable targets
    out = m(m.compensator()(y_d))
    assert np.max(np.abs(out - y_d)) <= 1e-9 * (1 + np.max(np.abs(y_d)))


def test_states_streams_and_files(tmp_path):
    g_l, g_r = ENVELOPES["asymmetric"]
    m = sopi.GeneralizedPlayModel([1.0, 4.0], [0.3, 0.2], g_l, g_r, 0.7)
    comp = m.compensator()
    v = piecewise_monotone(np.random.default_rng(3), n_samples=700, scale=20.0)
    for model, x in ((m, v), (comp, m(v))):
        whole = model(x)
        y1, s1 = model.simulate(x[:250])
        y2, _ = model.simulate(x[250:], pickle.loads(pickle.dumps(s1)))
        assert np.array_equal(np.concatenate([y1, y2]), whole)
        stream = model.stream()
        assert np.array_equal([stream.step(a) for a in x[:50]], whole[:50])
        assert np.array_equal(stream.process(x[50:]), whole[50:])
        model.save(tmp_path / "g.json")
        assert np.array_equal(sopi.load(tmp_path / "g.json")(x), whole)


def test_fit_recovers_its_own_family():
    g = Tanh(35.0, 1 / 30, 0.15, -35 * np.tanh(0.15))
    r = 35 * np.arange(1, 11) / 11
    p = 0.1 * np.exp(-0.05 * r)
    plant = sopi.GeneralizedPlayModel(r, p, g, g, 0.6)
    u = piecewise_monotone(np.random.default_rng(4), n_samples=3000, scale=35.0, start=0.0)
    u *= 35.0 / np.max(np.abs(u))  # the fitted family scales its envelope to the reach
    # the fit spreads its thresholds over the envelope's reach; give it the plant's instead
    f = sopi.fit(50 + u, 3 + plant(u), model="generalized", thresholds=r)
    assert f.peak_percent_error < 1e-3
    y_d = 3 + plant(0.8 * u)
    assert np.max(np.abs(3 + plant(f.compensate(y_d) - 50) - y_d)) < 1e-3 * np.ptp(y_d)
    # every model the fit searches has a compensator: even unreachable targets (beyond
    # the envelope's saturation) get finite commands instead of an error
    with pytest.warns(sopi.RangeWarning) as caught:
        assert np.all(np.isfinite(f.compensate(3 + 10 * (y_d - 3))))
    said = " ".join(str(w.message) for w in caught)
    assert "leave the output range" in said and "clipped to the limits" in said


def test_bad_envelopes():
    with pytest.raises(sopi.ParameterError, match="exceeds"):
        sopi.GeneralizedPlayModel([1.0], [1.0], Linear(1.0, 1.0), Linear(1.0, -1.0))
    # a bounded and an unbounded envelope cross somewhere
    with pytest.raises(sopi.ParameterError, match="exceeds"):
        sopi.GeneralizedPlayModel([1.0], [1.0], Tanh(1.0, 1.0), Linear(1.0, 0.0))
    with pytest.raises(ValueError, match="k > 0"):
        Linear(-1.0)
    with pytest.raises(ValueError, match="a0, a1 > 0"):
        Tanh(1.0, -1.0)
    with pytest.raises(sopi.NonFiniteError):
        Tanh(1.0, np.inf)
    with pytest.raises(sopi.ParameterError, match="strictly increasing"):
        Table([0.0, 1.0, 2.0], [0.0, 2.0, 1.0])
    with pytest.raises(sopi.ParameterError, match="two knots"):
        Table([0.0], [0.0])
    with pytest.raises(TypeError):
        sopi.GeneralizedPlayModel([1.0], [1.0], "up", Linear())
    g = Tanh(1.0, 1.0)
    with pytest.raises(sopi.NotInvertibleError, match="outside"):
        g.inverse([0.0, 5.0])
    with pytest.raises(sopi.NonFiniteError):
        g([0.0, np.inf])  # never the silent finite saturation level
    m = sopi.GeneralizedPlayModel([1.0], [1.0], g, g, 0.5)
    # a target beyond the saturation gets the command of the nearest level reached
    v = m.compensator()([0.0, 5.0, -5.0])
    assert np.all(np.isfinite(v))
    assert np.allclose(m(v)[1], m(np.array([0.0, 40.0]))[1], rtol=0, atol=1e-12)
    with pytest.raises(sopi.NonFiniteError):
        m([0.0, np.inf])
    with pytest.raises(sopi.NonFiniteError):
        m.compensator()([0.0, -np.inf])
    with pytest.raises(sopi.NonFiniteError):
        m.stream().step(np.nan)


def test_custom_callables_are_sampled_into_a_table():
    # a Python callable would run per sample: refused, naming the fix
    for f in (Custom(np.cbrt), np.cbrt, lambda x: 2 * x):
        with pytest.raises(TypeError, match=r"Table\.sample"):
            sopi.GeneralizedPlayModel([1.0], [1.0], f, f, 0.5)
    g = Table.sample(np.cbrt, -30.0, 30.0, 2001)
    m = sopi.GeneralizedPlayModel([1.0], [1.0], g, g, 0.5)
    v = np.linspace(-20, 20, 300)
    assert np.allclose(m.envelope_output(v), np.cbrt(v), atol=1e-2)
    with pytest.raises(sopi.ParameterError, match="not increasing"):
        Table.sample(np.cos, 0.0, 3.0, 50)
    with pytest.raises(ValueError, match="cannot be saved"):
        Custom(np.cbrt).to_dict()


def test_envelopes_in_the_core_match_their_formulas():
    v = np.linspace(-300, 300, 20001)
    for pair in ENVELOPES.values():
        for g in pair:
            assert np.allclose(g(v), envelope_ref(g, v), rtol=0, atol=1e-13)
            w = g(v[::50])
            inside = np.abs(w - getattr(g, "a3", 0.0)) < 0.999 * getattr(g, "a0", np.inf)
            assert np.allclose(envelope_ref(g, g.inverse(w[inside])), w[inside], atol=1e-12)
        assert pickle.loads(pickle.dumps(pair[0])) == pair[0]


@pytest.mark.parametrize("name", ENVELOPES)
def test_core_models_everywhere(name):
    g_l, g_r = ENVELOPES[name]
    m = sopi.GeneralizedPlayModel(np.array([1.0, 4.0, 9.0]), [0.3, 0.2, 0.1], g_l, g_r, 0.7)
    comp = m.compensator()
    rng = np.random.default_rng(7)
    v = piecewise_monotone(rng, n_samples=900, scale=30.0)
    for model, x in ((m, v), (comp, m(v)), (m.as_stop(), v)):
        whole = model(x)
        # 2-D input: channels in parallel, each from its own zero state
        block = model(np.stack([x, x[::-1]]))
        assert np.array_equal(block[0], whole)
        assert np.array_equal(block[1], model(x[::-1]))
        # step and state vectors
        s = model.zero_state()
        out = []
        for a in x[:40]:
            y, s = model.step(s, a)
            out.append(y)
        assert np.array_equal(out, whole[:40])
        assert model.state_from_array(s.to_array()) == s
        _, end = model.simulate(x[:40])
        assert end == s
        st = model.stream(s)
        assert np.array_equal(st.process(x[40:]), whole[40:])
        st.state = s
        assert st.step(x[40]) == whole[40]
        assert np.array_equal(pickle.loads(pickle.dumps(model))(x), whole)
        assert np.array_equal(sopi.from_dict(model.to_dict())(x), whole)
    # series and banks take them; a series of compensator and plant is the identity
    y_d = m(piecewise_monotone(rng, n_samples=1200, scale=28.0))
    assert np.max(np.abs(sopi.series(comp, m)(y_d) - y_d)) <= 1e-9 * (1 + np.max(np.abs(y_d)))
    assert np.array_equal(sopi.Bank([m, comp])(np.stack([v, y_d[: len(v)]]))[0], m(v))
    assert comp.accuracy == 0.0
    assert np.max(np.abs(m(m.as_stop().compensator()(y_d)) - y_d)) <= 1e-9 * np.max(np.abs(y_d))


def test_old_files_still_load(tmp_path):
    import json

    old = {
        "schema": "sopi-model",
        "version": 1,
        "type": "GeneralizedCompensator",
        "plant": {
            "type": "GeneralizedPlayModel",
            "inner": {
                "type": "PlayModel",
                "thresholds": [1.0, 4.0],
                "weights": [0.3, 0.2],
                "q": 0.7,
            },
            "rising": {"type": "Tanh", "a0": 40.0, "a1": 0.04, "a2": 0.0, "a3": 0.0},
            "falling": {"type": "Tanh", "a0": 40.0, "a1": 0.04, "a2": 0.1, "a3": 1.0},
        },
    }
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old))
    comp = sopi.load(path)
    assert isinstance(comp, sopi.GeneralizedCompensator)
    assert comp.plant.to_dict()["inner"] == old["plant"]["inner"] | {"type": "PlayModel"}
    assert comp.to_dict() == old
    # a state built by hand, as the old version's constructor allows
    m = comp.plant
    state = sopi.GeneralizedState(2.0, sopi.PlayState([1.0, 0.0]), 3.0)
    y, s = m.simulate([3.5, 2.0], state)
    assert isinstance(s, sopi.GeneralizedState) and s.v_prev == 2.0
    with pytest.raises(TypeError):
        m.simulate([1.0], sopi.GeneralizedState(0.0, sopi.StopState([0.0, 0.0])))


def test_many_operators_use_the_stack_kernel_and_keep_their_state():
    g_l, g_r = ENVELOPES["asymmetric"]
    r = np.linspace(0.5, 30.0, 40)
    m = sopi.GeneralizedPlayModel(r, np.full(40, 0.02), g_l, g_r, 0.5)
    v = piecewise_monotone(np.random.default_rng(9), n_samples=3000, scale=35.0)
    whole = m(v)
    assert np.allclose(whole, generalized_ref(v, r, np.full(40, 0.02), 0.5, g_l, g_r), atol=1e-11)
    y1, s1 = m.simulate(v[:1000])
    assert m.state_from_array(s1.to_array()) == s1
    y2, _ = m.simulate(v[1000:], pickle.loads(pickle.dumps(s1)))
    assert np.array_equal(np.concatenate([y1, y2]), whole)
    # the operator outputs alone (no memory stack) are a valid state too
    bare = sopi.GeneralizedState(s1.w, sopi.PlayState(s1.inner.z), s1.v_prev)
    assert np.allclose(m.simulate(v[1000:], bare)[0], y2, atol=1e-12)
    comp = m.compensator()
    assert np.max(np.abs(m(comp(whole)) - whole)) <= 1e-9 * np.max(np.abs(whole))


def test_fit_of_a_pi_plant_is_well_conditioned():
    """On data of a classical PI plant the envelope's gain and the PI weights could trade
    scale without bound: a fit with weights of 1e8 predicted well but its compensator
    missed by 2e-5 (found by review). Softness and centre are bounded now."""
    plant = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    v = 40 * np.sin(np.linspace(0, 12, 800))
    f = sopi.fit(v, plant(v) + 3, model="generalized")
    assert np.max(np.abs(f.model.weights)) < 1e3
    w = 30 * np.sin(np.linspace(0, 7, 500)) * np.linspace(1, 0.3, 500)
    target = f.model(w)
    assert np.max(np.abs(f.model(f.model.compensator()(target)) - target)) < 1e-9


def test_fit_search_scores_the_true_residual():
    """The search scored trials by yy - 2 a.rhs + a.G.a; with an envelope that saturates
    over most of the record the columns are nearly collinear, the expansion cancelled to
    noise and a model with an output offset of -7e13 won (found on a simulated stage)."""
    fs = 2000.0
    t = np.arange(0, 3, 1 / fs)
    v = 50 + 30 * np.sin(2 * np.pi * t) + 8 * np.sin(2 * np.pi * 5 * t)
    y = sopi.SimulatedActuator(seed=1).measure(v, fs)
    f = sopi.fit(v, y, model="generalized", warmup=1000)
    assert abs(f.output_offset - np.mean(y)) < np.ptp(y)
    assert f.peak_percent_error < 2.0


def test_fit_searches_its_envelope_with_at_most_16_operators():
    """Each trial of the envelope search costs O(samples x n^2): at n = 500 the fit of
    20 000 samples took 107 s (found by audit). The trials fit 16 operators; the final
    weights all n. So n = 33, whose thresholds hold n = 16's, finds the same envelope
    and, with the extra operators, a residual no larger."""
    fs = 2000.0
    t = np.arange(0, 3, 1 / fs)
    v = 50 + 30 * np.sin(2 * np.pi * t) + 8 * np.sin(2 * np.pi * 5 * t)
    y = sopi.SimulatedActuator(seed=2).measure(v, fs)
    few = sopi.fit(v, y, model="generalized", n=16, warmup=1000)
    many = sopi.fit(v, y, model="generalized", n=33, warmup=1000)
    assert many.model.n == 33
    assert many.model.rising == few.model.rising
    assert many.cost <= few.cost * (1 + 1e-9)
    assert many.cost < 0.999 * few.cost  # the extra operators are used
