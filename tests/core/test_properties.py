"""Mathematical properties of the PI models (hypothesis)."""

import numpy as np
from hypothesis import assume, given
from hypothesis import strategies as st
from reference import piecewise_monotone, shoelace_area
from strategies import assert_close, inputs, models, scale_of, seeds, threshold_arrays

import sopi


@given(r=threshold_arrays(n_max=10), v=inputs(max_len=400))
def test_play_plus_stop_is_identity(r, v):
    # complementarity (2.15-2.17): F_r[v] + E_r[v] = v for equal thresholds
    ones = np.ones(len(r))
    total = sopi.PlayModel(r, ones).operators(v) + sopi.StopModel(r, ones).operators(v)
    assert_close(total, np.broadcast_to(v[:, None], total.shape), 1e-12 * scale_of(v, r), "F + E")


@given(r=threshold_arrays(n_max=6), v=inputs(max_len=400))
def test_stop_operator_output_is_bounded_by_threshold(r, v):
    # (2.14): e_s maps into [-s, s] exactly; no rounding excuse, the clamp is exact
    ops = sopi.StopModel(r, np.ones(len(r))).operators(v)
    assert np.all(np.abs(ops) <= r[None, :])


@given(r=threshold_arrays(n_max=6), v=inputs(max_len=400))
def test_play_operator_stays_within_r_of_input(r, v):
    # (2.2): v - r <= z <= v + r
    ops = sopi.PlayModel(r, np.ones(len(r))).operators(v)
    tol = 1e-12 * scale_of(v, r)
    assert np.all(ops >= v[:, None] - r[None, :] - tol)
    assert np.all(ops <= v[:, None] + r[None, :] + tol)


@given(m=models(zero_ok=True), v=inputs(max_len=300))
def test_play_as_stop_preserves_outputs(m, v):
    r, p, q = m
    play = sopi.PlayModel(r, p, q)
    stop = play.as_stop()
    assert isinstance(stop, sopi.StopModel)
    assert_close(stop(v), play(v), 1e-11 * scale_of(v, r, p, q), "as_stop")
    # rewritten through F_r = v - E_r: a zero threshold becomes part of the linear term
    pos = r > 0
    np.testing.assert_allclose(stop.thresholds, r[pos], rtol=1e-15)
    np.testing.assert_allclose(stop.weights, -p[pos], rtol=1e-15)
    np.testing.assert_allclose(
        stop.q, q + np.sum(p), rtol=1e-12, atol=1e-12 * (abs(q) + np.sum(np.abs(p)))
    )


@given(m=models(), v=inputs(max_len=300))
def test_stop_as_play_preserves_outputs(m, v):
    r, p, q = m
    stop = sopi.StopModel(r, p, q)
    play = stop.as_play()
    assert isinstance(play, sopi.PlayModel)
    assert_close(play(v), stop(v), 1e-11 * scale_of(v, r, p, q), "as_play")
    back = play.as_stop()
    assert_close(back(v), stop(v), 1e-11 * scale_of(v, r, p, q), "as_play().as_stop()")


def _densify(v, rng, max_extra=5):
    """Insert monotone extra samples between consecutive samples of v.

    Returns the dense input and the indices of the original samples in it."""
    parts, idx, pos = [], [], 0
    for k in range(len(v)):
        if k > 0:
            m = int(rng.integers(0, max_extra + 1))
            a, b = v[k - 1], v[k]
            extra = a + (b - a) * np.sort(rng.uniform(0.0, 1.0, size=m))
            parts.append(extra)
            pos += m
        parts.append(np.array([v[k]]))
        idx.append(pos)
        pos += 1
    return np.concatenate(parts), np.array(idx)


@given(m=models(zero_ok=True), v=inputs(max_len=120), seed=seeds)
def test_rate_independence_play(m, v, seed):
    # (2.3): resampling inside monotone segments leaves the output at the original samples unchanged
    r, p, q = m
    model = sopi.PlayModel(r, p, q)
    dense, idx = _densify(v, np.random.default_rng(seed))
    assert_close(
        model(dense)[idx], model(v), 1e-12 * scale_of(v, r, p, q), "play rate independence"
    )


@given(m=models(), v=inputs(max_len=120), seed=seeds)
def test_rate_independence_stop(m, v, seed):
    # (2.9)
    r, p, q = m
    model = sopi.StopModel(r, p, q)
    dense, idx = _densify(v, np.random.default_rng(seed))
    assert_close(
        model(dense)[idx], model(v), 1e-12 * scale_of(v, r, p, q), "stop rate independence"
    )


@given(seed=seeds, n_turns=st.integers(min_value=1, max_value=15))
def test_output_at_turning_points_depends_only_on_the_extrema(seed, n_turns):
    # the same path sampled only at its turning points, and densely with two different
    # resamplings: identical outputs at the turning points
    rng = np.random.default_rng(seed)
    turns = np.r_[rng.uniform(-1, 1), rng.uniform(-20, 20, size=n_turns)]
    model = sopi.series(
        sopi.PlayModel([0.5, 2.0, 7.0], [0.3, -0.1, 0.2], 1.0),
        sopi.StopModel([1.0, 5.0], [0.4, 0.7], 0.2),
    )
    coarse = model(turns)
    for _ in range(2):
        dense, idx = _densify(turns, rng, max_extra=50)
        assert_close(model(dense)[idx], coarse, 1e-11 * 100, "turning points")


@given(m=models(zero_ok=True), v=inputs(max_len=300))
def test_odd_symmetry(m, v):
    # f_r(-v, -z) = -f_r(v, z): from the zero state, Phi[-v] = -Phi[v]
    r, p, q = m
    for model in (sopi.PlayModel(r, p, q), sopi.PlayModel(r, p, q).as_stop()):
        assert_close(model(-v), -model(v), 1e-12 * scale_of(v, r, p, q), "odd symmetry")


@given(m=models(zero_ok=True, positive=True), seed=seeds)
def test_positive_popi_is_monotone_along_monotone_input(m, seed):
    # q >= 0, p >= 0: the output rises while the input rises and falls while it falls
    r, p, q = m
    rng = np.random.default_rng(seed)
    v = piecewise_monotone(rng, 400, scale=25.0, plateaus=False)
    y = sopi.PlayModel(r, p, q)(v)
    dv, dy = np.diff(v), np.diff(y)
    tol = 1e-12 * scale_of(v, r, p, q)
    assert np.all(dy[dv > 0] >= -tol)
    assert np.all(dy[dv < 0] <= tol)
    assert np.all(np.abs(dy[dv == 0]) <= tol)


@given(m=models(zero_ok=True), v=inputs(max_len=200), seed=seeds)
def test_lipschitz_in_sup_norm(m, v, seed):
    # |F_r[v] - F_r[u]|_inf <= |v - u|_inf, so |Phi[v] - Phi[u]| <= (|q| + sum |p|) |v - u|
    r, p, q = m
    u = v + np.random.default_rng(seed).uniform(-0.5, 0.5, size=len(v))
    model = sopi.PlayModel(r, p, q)
    bound = (abs(q) + np.sum(np.abs(p))) * np.max(np.abs(v - u))
    assert np.max(np.abs(model(v) - model(u))) <= bound * (1 + 1e-12) + 1e-12 * scale_of(v, r, p, q)
    ops_v = model.operators(v)
    ops_u = model.operators(u)
    assert np.max(np.abs(ops_v - ops_u)) <= np.max(np.abs(v - u)) * (1 + 1e-12) + 1e-12 * scale_of(
        v, r
    )


@given(m=models(positive=True), amp=st.floats(min_value=1.0, max_value=50.0))
def test_loop_orientation_of_positive_models(m, amp):
    # POPI: counterclockwise, SOPI: clockwise (sections 2.2.2, 2.3.2)
    r, p, q = m
    t = np.arange(0.0, 3.0, 0.002)
    v = amp * np.sin(2 * np.pi * t)
    assume(amp > r[0] + 0.5)  # otherwise no operator is switched: no loop
    one_period = t >= 1.0
    y_play = sopi.PlayModel(r, p, q)(v)
    y_stop = sopi.StopModel(r, p, q)(v)
    assert shoelace_area(v[one_period], y_play[one_period]) > 0
    assert shoelace_area(v[one_period], y_stop[one_period]) < 0
    assert sopi.metrics.loop_orientation(v, y_play) == "counterclockwise"
    assert sopi.metrics.loop_orientation(v, y_stop) == "clockwise"


def test_linear_model_without_operators_is_linear():
    v = piecewise_monotone(np.random.default_rng(5), 300, scale=9.0)
    np.testing.assert_allclose(
        sopi.PlayModel([1.0, 2.0], [0.0, 0.0], q=1.75)(v), 1.75 * v, rtol=1e-15
    )
    np.testing.assert_allclose(
        sopi.StopModel([1.0, 2.0], [0.0, 0.0], q=-0.5)(v), -0.5 * v, rtol=1e-15
    )


def test_stop_operator_bound_is_exact_on_a_known_rounding_case():
    # v - (v - s) rounds to more than s here: 20.79926355 - 20.78926355 > 0.01 in float64
    v = np.array([-13.81279717, -20.79926355])
    ops = sopi.StopModel([0.01], [1.0]).operators(v)
    assert np.all(np.abs(ops) <= 0.01)
    # the model's weighted sum runs in the play form (2.17), q v + sum g E = (q + sum g) v
    # - sum g F, so it meets the bound to within the rounding of v, not exactly
    y = sopi.StopModel([0.01], [1.0])(v)
    assert np.all(np.abs(y) <= 0.01 + 2 * np.spacing(np.abs(v)))
