"""sopi against the plain numpy reference written from the equations (2.1-2.27)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from reference import (
    exponential_ref,
    initial_loading_play_ref,
    initial_loading_stop_ref,
    piecewise_monotone,
    play_ref,
    popi_ref,
    sopi_ref,
    stop_ref,
)
from strategies import assert_close, inputs, models, scale_of, seeds

import sopi

REL = 1e-12  # play operators: same arithmetic as the reference, only summation order differs
STOP_REL = 1e-9  # the reference stop uses the incremental recurrence, which drifts by rounding


# ----------------------------------------------------------------------------- operators


@given(m=models(), v=inputs())
def test_play_operators_match_reference(m, v):
    r, p, q = m
    model = sopi.PlayModel(r, p, q)
    expected, _ = play_ref(v, r)
    got = model.operators(v)
    assert got.shape == (len(v), len(r))
    assert got.dtype == np.float64
    assert_close(got, expected, REL * scale_of(v, r), "play operators")


@given(m=models(), v=inputs())
def test_stop_operators_match_reference(m, v):
    r, p, q = m
    r = r[r > 0]
    if len(r) == 0:
        r = np.array([1.0])
        p = np.array([1.0])
    model = sopi.StopModel(r, p[: len(r)], q)
    expected, _ = stop_ref(v, r)
    got = model.operators(v)
    assert got.shape == (len(v), len(r))
    assert got.dtype == np.float64
    assert_close(got, expected, STOP_REL * scale_of(v, r), "stop operators")


@given(m=models(), v=inputs(), seed=seeds)
def test_play_operators_from_a_given_state(m, v, seed):
    r, p, q = m
    rng = np.random.default_rng(seed)
    z0 = rng.uniform(-20, 20, size=len(r))
    model = sopi.PlayModel(r, p, q)
    expected, z_end = play_ref(v, r, z0)
    got = model.operators(v, sopi.PlayState(z0))
    assert_close(got, expected, REL * scale_of(v, r, z0), "play operators from state")
    y, state = model.simulate(v, sopi.PlayState(z0))
    assert_close(
        y, popi_ref(v, r, p, q, z0), REL * scale_of(np.r_[v, z0], r, p, q), "popi from state"
    )
    assert_close(state.z, z_end, REL * scale_of(np.r_[v, z0], r), "final play state")


@given(m=models(), v=inputs(), seed=seeds)
def test_stop_operators_from_a_given_state(m, v, seed):
    r, p, q = m
    r = r[r > 0]
    if len(r) == 0:
        r, p = np.array([2.0]), np.array([1.0])
    p = p[: len(r)]
    rng = np.random.default_rng(seed)
    w0 = rng.uniform(-1, 1, size=len(r)) * r
    v_prev = float(rng.uniform(-20, 20))
    model = sopi.StopModel(r, p, q)
    expected, w_end = stop_ref(v, r, w0, v_prev)
    tol = STOP_REL * scale_of(np.r_[v, v_prev], r)
    got = model.operators(v, sopi.StopState(w0, v_prev))
    assert_close(got, expected, tol, "stop operators from state")
    y, state = model.simulate(v, sopi.StopState(w0, v_prev))
    assert_close(
        y, sopi_ref(v, r, p, q, w0, v_prev), STOP_REL * scale_of(np.r_[v, v_prev], r, p, q), "sopi"
    )
    assert_close(state.w, w_end, tol, "final stop state w")
    assert state.v_prev == v[-1]


def test_operators_first_sample_from_zero_state():
    # z(0) = f_r(v(0), 0), w(0) = e_s(v(0))  (2.1, 2.7)
    r = np.array([0.5, 1.0, 3.0])
    v = np.array([2.0])
    np.testing.assert_allclose(
        sopi.PlayModel(r, np.ones(3)).operators(v)[0], [1.5, 1.0, 0.0], atol=1e-15
    )
    np.testing.assert_allclose(
        sopi.StopModel(r, np.ones(3)).operators(v)[0], [0.5, 1.0, 2.0], atol=1e-15
    )
    v = np.array([-2.0])
    np.testing.assert_allclose(
        sopi.PlayModel(r, np.ones(3)).operators(v)[0], [-1.5, -1.0, 0.0], atol=1e-15
    )
    np.testing.assert_allclose(
        sopi.StopModel(r, np.ones(3)).operators(v)[0], [-0.5, -1.0, -2.0], atol=1e-15
    )


def test_hand_computed_play_and_stop_sequence():
    # r = s = 1: v = 0, 2, 1, 3, -1, 0.5 worked out by hand from (2.2) and (2.14)
    v = [0.0, 2.0, 1.0, 3.0, -1.0, 0.5]
    z = [0.0, 1.0, 1.0, 2.0, 0.0, 0.0]
    w = [0.0, 1.0, 0.0, 1.0, -1.0, 0.5]
    np.testing.assert_allclose(sopi.PlayModel([1.0], [1.0]).operators(v)[:, 0], z, atol=1e-15)
    np.testing.assert_allclose(sopi.StopModel([1.0], [1.0]).operators(v)[:, 0], w, atol=1e-15)
    np.testing.assert_allclose(
        sopi.PlayModel([1.0], [2.0], q=0.5)(v), 0.5 * np.array(v) + 2 * np.array(z), atol=1e-15
    )
    np.testing.assert_allclose(
        sopi.StopModel([1.0], [-3.0], q=0.25)(v), 0.25 * np.array(v) - 3 * np.array(w), atol=1e-15
    )


def test_zero_threshold_play_operator_is_identity():
    v = piecewise_monotone(np.random.default_rng(3), 400, scale=7.0)
    ops = sopi.PlayModel([0.0, 1.0], [1.0, 1.0]).operators(v)
    np.testing.assert_array_equal(ops[:, 0], v)


# ----------------------------------------------------------------------------- models


@given(m=models(zero_ok=True), v=inputs())
def test_play_model_matches_popi_reference(m, v):
    r, p, q = m
    y = sopi.PlayModel(r, p, q)(v)
    assert y.shape == (len(v),)
    assert y.dtype == np.float64
    assert_close(y, popi_ref(v, r, p, q), REL * scale_of(v, r, p, q), "POPI")


@given(m=models(), v=inputs())
def test_stop_model_matches_sopi_reference(m, v):
    r, p, q = m
    y = sopi.StopModel(r, p, q)(v)
    assert y.shape == (len(v),)
    assert y.dtype == np.float64
    assert_close(y, sopi_ref(v, r, p, q), STOP_REL * scale_of(v, r, p, q), "SOPI")


@given(a=models(), b=models(), v=inputs(max_len=150))
def test_series_matches_composition_of_references(a, b, v):
    ra, pa, qa = a
    rb, pb, qb = b
    play_a = sopi.PlayModel(ra, pa, qa)
    stop_b = sopi.StopModel(rb, pb, qb)
    expected = sopi_ref(popi_ref(v, ra, pa, qa), rb, pb, qb)
    u = popi_ref(v, ra, pa, qa)
    got = sopi.series(play_a, stop_b)(v)
    assert got.shape == (len(v),)
    assert_close(
        got, expected, STOP_REL * scale_of(u, rb, pb, qb) * scale_of(v, ra, pa, qa), "series"
    )
    # and in the other order: the second argument acts on the output of the first
    expected = popi_ref(sopi_ref(v, rb, pb, qb), ra, pa, qa)
    got = sopi.series(stop_b, play_a)(v)
    assert_close(
        got,
        expected,
        STOP_REL * scale_of(v, rb, pb, qb) * scale_of(v, ra, pa, qa),
        "series reversed",
    )


def test_series_of_three_models_applies_in_order():
    rng = np.random.default_rng(11)
    v = piecewise_monotone(rng, 300, scale=10.0)
    a = sopi.PlayModel([1.0, 2.0], [0.5, 0.3], 1.0)
    b = sopi.StopModel([0.5, 4.0], [1.0, -0.2], 0.1)
    c = sopi.PlayModel([0.0, 3.0], [2.0, -0.5], 0.0)
    expected = popi_ref(
        sopi_ref(popi_ref(v, [1.0, 2.0], [0.5, 0.3], 1.0), [0.5, 4.0], [1.0, -0.2], 0.1),
        [0.0, 3.0],
        [2.0, -0.5],
        0.0,
    )
    np.testing.assert_allclose(sopi.series(a, b, c)(v), expected, rtol=0, atol=1e-9 * 100)
    # series is not commutative: a different order gives a different map
    assert np.max(np.abs(sopi.series(c, b, a)(v) - expected)) > 1e-3


def test_paper_examples_2_1_and_2_2_match_reference():
    # Example 2.1: v = 12 sin(4 pi t), r = 1.6..8, p = 2 exp(-0.1 r), q = 1.4, dt = 0.01
    t = np.arange(0.0, 8.0, 0.01)
    v = 12 * np.sin(4 * np.pi * t)
    r = np.array([1.6, 3.2, 4.8, 6.4, 8.0])
    p = 2 * np.exp(-0.1 * r)
    assert_close(sopi.PlayModel(r, p, 1.4)(v), popi_ref(v, r, p, 1.4), 1e-11, "example 2.1")
    # Example 2.2: v = 4 sin(4 pi t), s = 0.8..4, g = 0.1 exp(-0.1 s), dt = 0.01
    t = np.arange(0.0, 5.0, 0.01)
    v = 4 * np.sin(4 * np.pi * t)
    s = np.array([0.8, 1.6, 2.4, 3.2, 4.0])
    g = 0.1 * np.exp(-0.1 * s)
    assert_close(sopi.StopModel(s, g)(v), sopi_ref(v, s, g), 1e-11, "example 2.2")


# ----------------------------------------------------------------------------- initial loading


@given(m=models(zero_ok=True), seed=seeds)
def test_play_initial_loading_matches_reference(m, seed):
    r, p, q = m
    x = np.random.default_rng(seed).uniform(-30, 30, size=50)
    x = np.r_[x, 0.0, r, -r]
    got = sopi.PlayModel(r, p, q).initial_loading(x)
    assert got.shape == x.shape
    assert_close(
        got, initial_loading_play_ref(x, r, p, q), REL * scale_of(x, r, p, q), "play loading"
    )


@given(m=models(), seed=seeds)
def test_stop_initial_loading_matches_reference(m, seed):
    r, p, q = m
    x = np.random.default_rng(seed).uniform(-30, 30, size=50)
    x = np.r_[x, 0.0, r, -r]
    got = sopi.StopModel(r, p, q).initial_loading(x)
    assert got.shape == x.shape
    assert_close(
        got, initial_loading_stop_ref(x, r, p, q), REL * scale_of(x, r, p, q), "stop loading"
    )


@pytest.mark.parametrize("kind", ["play", "stop"])
@given(m=models(), top=st.floats(min_value=0.1, max_value=40.0), sign=st.sampled_from([1.0, -1.0]))
def test_initial_loading_is_the_response_to_a_monotone_ramp_from_zero(kind, m, top, sign):
    # the loading curve is what the model traces from the zero state under a monotone input
    r, p, q = m
    model = sopi.PlayModel(r, p, q) if kind == "play" else sopi.StopModel(r, p, q)
    x = sign * np.linspace(0.0, top, 257)
    assert_close(
        model(x), model.initial_loading(x), 1e-11 * scale_of(x, r, p, q), "ramp vs loading"
    )


@given(m=models(positive=True))
def test_play_initial_loading_is_convex_and_stop_concave(m):
    # (2.22), (2.26): theta_f'' = p >= 0 (convex), theta_e'' = -g <= 0 (concave), for x >= 0
    r, p, q = m
    x = np.linspace(0.0, 1.5 * float(r[-1]) + 1.0, 2001)
    tol = 1e-12 * scale_of(x, r, p, q)
    yp = sopi.PlayModel(r, p, q).initial_loading(x)
    ys = sopi.StopModel(r, p, q).initial_loading(x)
    assert np.all(np.diff(yp, 2) >= -tol)
    assert np.all(np.diff(ys, 2) <= tol)
    # strictly somewhere: the kinks at the thresholds are real
    assert np.max(np.diff(yp, 2)) > 0
    assert np.min(np.diff(ys, 2)) < 0


def test_exponential_constructors_follow_3_1_3_2_and_4_5():
    m = sopi.PlayModel.exponential(2.0, 0.5, 0.1, 0.7, 6)
    r, p = exponential_ref(2.0, 0.5, 0.1, 6)
    np.testing.assert_allclose(m.thresholds, r, rtol=1e-15)
    np.testing.assert_allclose(m.weights, p, rtol=1e-14)
    assert m.q == 0.7 and m.n == 6
    s = sopi.StopModel.exponential(3.0, 0.2, 0.05, 4)
    r, g = exponential_ref(3.0, 0.2, 0.05, 4)
    np.testing.assert_allclose(s.thresholds, r, rtol=1e-15)
    np.testing.assert_allclose(s.weights, g, rtol=1e-14)
    assert s.q == 0.0 and s.n == 4
    s = sopi.StopModel.exponential(3.0, 0.2, 0.05, 4, q=0.3)
    assert s.q == 0.3
