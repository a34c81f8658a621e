"""The rate-dependent PI model: thresholds r_j + c |dv/dt|, its exact inverse, its fit."""

import pickle

import numpy as np
import pytest
from reference import piecewise_monotone

import sopi
from sopi.metrics import loop_area

FS = 1000.0
R = 30 * np.arange(1, 11) / 11
P = 0.08 * np.exp(-0.03 * R)


def rate_ref(v, r, p, q, gain, fs):
    """From the definition, sample by sample: r_j(k) = r_j + gain |v_k - v_{k-1}| fs."""
    z, prev, y = np.zeros(len(r)), 0.0, []
    for x in v:
        rk = r + gain * abs(x - prev) * fs
        z = np.maximum(x - rk, np.minimum(x + rk, z))
        y.append(q * x + p @ z)
        prev = x
    return np.array(y)


def multi_frequency(amplitude=30.0, freqs=(1, 10, 25), seconds=2.0):
    t = np.arange(0, seconds, 1 / FS)
    return np.concatenate([amplitude * np.sin(2 * np.pi * f * t) for f in freqs])


def test_equals_the_definition_and_zero_gain_is_classical():
    v = piecewise_monotone(np.random.default_rng(0), n_samples=800, scale=25.0)
    m = sopi.RateDependentPlayModel(R, P, 0.6, 3e-4)
    assert np.allclose(m(v, fs=FS), rate_ref(v, R, P, 0.6, 3e-4, FS), rtol=0, atol=1e-12)
    m0 = sopi.RateDependentPlayModel(R, P, 0.6, 0.0)
    assert np.allclose(m0(v, fs=FS), sopi.PlayModel(R, P, 0.6)(v), rtol=0, atol=1e-12)


def test_loops_widen_with_the_rate():
    m = sopi.RateDependentPlayModel(R, P, 0.6, 3e-3)  # 11 units of threshold at 20 Hz
    t = np.arange(0, 2, 1 / FS)
    areas = []
    for f in (1, 20):
        v = 30 * np.sin(2 * np.pi * f * t)
        areas.append(loop_area(v[1000:], m(v, fs=FS)[1000:]) / f)  # per loop
    assert areas[1] > 1.3 * areas[0]


def test_compensator_is_exact_and_states_continue():
    m = sopi.RateDependentPlayModel(R, P, 0.6, 2e-4)
    v = multi_frequency()
    y = m(v, fs=FS)
    comp = m.compensator()
    assert np.max(np.abs(m(comp(y, fs=FS), fs=FS) - y)) < 1e-9 * np.max(np.abs(y))
    for model, x in ((m, v), (comp, y)):
        whole = model(x, fs=FS)
        a, s = model.simulate(x[:1234], fs=FS)
        b, _ = model.simulate(x[1234:], pickle.loads(pickle.dumps(s)), fs=FS)
        assert np.array_equal(np.concatenate([a, b]), whole)
        stream = model.stream(fs=FS)
        assert np.array_equal([stream.step(q) for q in x[:30]], whole[:30])


def test_fit_recovers_the_rate_gain(tmp_path):
    m = sopi.RateDependentPlayModel(R, P, 0.6, 2e-4)
    u = multi_frequency()
    f = sopi.fit(50 + u, 3 + m(u, fs=FS), model="rate-dependent", fs=FS, thresholds=R)
    assert f.model.rate_gain == pytest.approx(2e-4, rel=1e-4)
    assert f.peak_percent_error < 1e-6
    f.save(tmp_path / "fit.json")
    back = sopi.load(tmp_path / "fit.json")
    assert back.fs == FS and np.array_equal(back.predict(50 + u), f.predict(50 + u))
    y_d = 3 + m(0.7 * u, fs=FS)
    assert np.max(np.abs(3 + m(f.compensate(y_d) - 50, fs=FS) - y_d)) < 1e-6


def test_bad_input():
    with pytest.raises(ValueError, match="rate_gain"):
        sopi.RateDependentPlayModel(R, P, 0.6, -1.0)
    m = sopi.RateDependentPlayModel(R, P, 0.6, 2e-3)
    with pytest.raises(TypeError, match="fs"):
        m([0.0, 1.0])
    with pytest.raises(ValueError, match="fs"):
        m([0.0, 1.0], fs=0.0)
    with pytest.raises(ValueError, match="invert"):
        m.compensator()([0.0, 1.0], fs=FS)  # rate_gain * fs = 2 >= 1
    with pytest.raises(TypeError, match="fs"):
        sopi.fit([0.0, 1.0, 2.0] * 20, [0.0, 1.0, 2.0] * 20, model="rate-dependent")
