"""Hypothesis strategies and small assertion helpers shared by the tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from reference import invertible_weights, piecewise_monotone, random_thresholds

seeds = st.integers(min_value=0, max_value=2**32 - 1)

finite_values = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False, allow_infinity=False)


@st.composite
def threshold_arrays(draw, n_min=1, n_max=8, zero_ok=False, r_max=20.0):
    """Strictly increasing thresholds > 0 (optionally a leading 0)."""
    xs = draw(
        st.lists(
            st.floats(min_value=0.01, max_value=r_max, allow_nan=False),
            min_size=n_min,
            max_size=n_max,
        )
    )
    xs = sorted(set(xs))
    if zero_ok and draw(st.booleans()):
        xs = [0.0] + xs
    return np.array(xs, dtype=float)


@st.composite
def weight_arrays(draw, n, lo=-2.0, hi=2.0):
    return np.array(
        draw(
            st.lists(st.floats(min_value=lo, max_value=hi, allow_nan=False), min_size=n, max_size=n)
        ),
        dtype=float,
    )


@st.composite
def models(draw, n_min=1, n_max=8, zero_ok=False, positive=False):
    """(thresholds, weights, q) for a random PI model."""
    r = draw(threshold_arrays(n_min=n_min, n_max=n_max, zero_ok=zero_ok))
    if positive:
        p = draw(weight_arrays(len(r), lo=0.001, hi=2.0))
        q = draw(st.floats(min_value=0.0, max_value=2.0))
    else:
        p = draw(weight_arrays(len(r)))
        q = draw(st.floats(min_value=-2.0, max_value=2.0))
    return r, p, q


@st.composite
def inputs(draw, max_len=300, scale=None):
    """A random input: either raw hypothesis floats (with repeats) or a seeded
    piecewise-monotone signal with plateaus that need not start at 0."""
    if scale is None:
        scale = draw(st.sampled_from([0.5, 5.0, 30.0]))
    if draw(st.booleans()):
        pool = st.one_of(
            st.floats(min_value=-scale, max_value=scale, allow_nan=False),
            st.sampled_from([0.0, scale / 3, -scale / 2]),
        )
        return np.array(draw(st.lists(pool, min_size=1, max_size=max_len)), dtype=float)
    seed = draw(seeds)
    n = draw(st.integers(min_value=2, max_value=max_len))
    return piecewise_monotone(np.random.default_rng(seed), n_samples=n, scale=scale)


@st.composite
def invertible_plants(draw, n_min=1, n_max=12, allow_negative=True):
    """(r, p, q) with q > 0 and every partial sum q + p_1 + ... + p_j > 0."""
    seed = draw(seeds)
    rng = np.random.default_rng(seed)
    n = draw(st.integers(min_value=n_min, max_value=n_max))
    q = draw(st.floats(min_value=0.05, max_value=3.0))
    r_max = draw(st.sampled_from([1.0, 10.0, 40.0]))
    r = random_thresholds(rng, n, r_max=r_max)
    neg = allow_negative and draw(st.booleans())
    p = invertible_weights(rng, n, q, allow_negative=neg)
    return r, p, q


def scale_of(v, r=(), p=(), q=0.0):
    """A magnitude for tolerances: |output| <= scale."""
    vmax = max(1.0, float(np.max(np.abs(v))) if len(v) else 1.0)
    wsum = abs(float(q)) + float(np.sum(np.abs(p))) + 1.0
    rmax = float(np.max(r)) if len(r) else 0.0
    return max(vmax, rmax) * wsum


def assert_close(actual, expected, atol, what=""):
    actual = np.asarray(actual)
    expected = np.asarray(expected)
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != {expected.shape}"
    err = np.max(np.abs(actual - expected)) if actual.size else 0.0
    assert err <= atol, f"{what}: max abs error {err:.3e} > {atol:.3e}"
