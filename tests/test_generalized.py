"""The generalized PI model (asymmetric envelopes), its stop form and its compensator."""

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import piecewise_monotone, popi_ref

import sopi
from sopi.envelopes import Custom, Linear, Tanh


def generalized_ref(v, r, p, q, g_l, g_r):
    """The generalized play written from its definition, operator by operator:
    w_k = max(g_l(v_k) - r, min(g_r(v_k) + r, w_{k-1})), y = q S_0 + sum p_j S_{r_j}."""
    rs = np.concatenate([[0.0], r])
    w = np.zeros(len(rs))
    y = np.empty(len(v))
    for k, x in enumerate(v):
        lo, hi = float(g_l(np.array([x]))[0]), float(g_r(np.array([x]))[0])
        w = np.maximum(lo - rs, np.minimum(hi + rs, w))
        y[k] = q * w[0] + p @ w[1:]
    return y


ENVELOPES = {
    "tanh": (Tanh(40.0, 1 / 30, 0.2, -40 * np.tanh(0.2)),) * 2,
    "band": (Linear(1.0, -1.5), Linear(1.0, 1.5)),
    "asymmetric": (Tanh(40.0, 1 / 25, 0.0, 0.0), Tanh(40.0, 1 / 25, 0.1, 1.0)),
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


def test_bad_envelopes():
    with pytest.raises(ValueError, match="exceeds"):
        sopi.GeneralizedPlayModel([1.0], [1.0], Linear(1.0, 1.0), Linear(1.0, -1.0))([0.0, 1.0])
    with pytest.raises(ValueError, match="k > 0"):
        Linear(-1.0)
    with pytest.raises(ValueError, match="a0, a1 > 0"):
        Tanh(1.0, -1.0)
    with pytest.raises(TypeError):
        sopi.GeneralizedPlayModel([1.0], [1.0], "up", Linear())
    m = sopi.GeneralizedPlayModel([1.0], [1.0], Tanh(1.0, 1.0), Tanh(1.0, 1.0), 0.5)
    with pytest.raises(ValueError, match="outside"):
        m.compensator()([0.0, 5.0])  # beyond the envelope's saturation
    custom = sopi.GeneralizedPlayModel([1.0], [1.0], Custom(np.cbrt), Custom(np.cbrt), 0.5)
    with pytest.raises(ValueError, match="no inverse"):
        custom.compensator()([0.0, 0.5, 0.2])
    with pytest.raises(ValueError, match="cannot be saved"):
        custom.to_dict()


def test_a_non_increasing_custom_envelope_is_refused():
    m = sopi.GeneralizedPlayModel([1.0], [1.0], Custom(np.cos), Custom(np.cos), 0.5)
    with pytest.raises(ValueError, match="not increasing"):
        m(np.linspace(0, 3, 50))
