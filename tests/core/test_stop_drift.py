"""Long runs: the stop operator does not drift away from v - F_r[v] (2.17)."""

import numpy as np
import pytest

import sopi

N_SAMPLES = 10_000_000
CHUNK = 1_000_000


@pytest.mark.slow
def test_stop_operator_does_not_drift_over_ten_million_samples():
    rng = np.random.default_rng(12345)
    k = np.arange(N_SAMPLES, dtype=np.float64)
    v = 10.0 * np.sin(2 * np.pi * k / 250_000.0) + 0.01 * rng.standard_normal(N_SAMPLES)
    s = np.array([0.3, 2.0, 7.5])
    g = np.array([1.0, -0.5, 0.25])
    stop_ops = sopi.StopModel(s, np.ones(3))
    play_ops = sopi.PlayModel(s, np.ones(3))
    stop = sopi.StopModel(s, g, q=0.4)

    s_state = p_state = m_state = None
    worst = 0.0
    for a in range(0, N_SAMPLES, CHUNK):
        chunk = v[a : a + CHUNK]
        e = stop_ops.operators(chunk, s_state)
        f = play_ops.operators(chunk, p_state)
        y, m_state = stop.simulate(chunk, m_state)
        _, s_state = stop_ops.simulate(chunk, s_state)
        _, p_state = play_ops.simulate(chunk, p_state)
        assert np.all(np.abs(e) <= s), "stop operator left [-s, s]"
        worst = max(worst, float(np.max(np.abs(e - (chunk[:, None] - f)))))
        expected = 0.4 * chunk + (chunk[:, None] - f) @ g
        assert np.max(np.abs(y - expected)) <= 1e-12 * 20
    assert worst <= 1e-12 * 20
    # the final states agree too: w = v_last - z
    assert s_state.v_prev == v[-1]
    np.testing.assert_allclose(s_state.w, v[-1] - p_state.z, rtol=0, atol=1e-12 * 20)
    np.testing.assert_allclose(m_state.w, s_state.w, rtol=0, atol=1e-12 * 20)


@pytest.mark.slow
def test_stop_model_whole_call_on_long_input():
    rng = np.random.default_rng(7)
    n = 2_000_000
    v = 10.0 * np.sin(np.linspace(0, 400 * np.pi, n)) + 0.01 * rng.standard_normal(n)
    s = np.array([0.3, 2.0, 7.5])
    e = sopi.StopModel(s, np.ones(3)).operators(v)
    f = sopi.PlayModel(s, np.ones(3)).operators(v)
    assert np.all(np.abs(e) <= s)
    np.testing.assert_allclose(e[-1000:], v[-1000:, None] - f[-1000:], rtol=0, atol=1e-12 * 20)
