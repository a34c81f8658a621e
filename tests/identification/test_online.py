"""Online identification (`sopi.OnlineFit`) and the adaptive compensator
(`of.adaptive()`): recursive least squares in the core, constrained to invertible models,
on a stage that drifts."""

from __future__ import annotations

import numpy as np
import pytest
from reference import piecewise_monotone

import sopi

BASE = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
R = BASE.thresholds


def test_learns_a_fixed_stage_exactly_sample_by_sample_or_in_blocks():
    u = piecewise_monotone(np.random.default_rng(0), n_samples=20_000, scale=40.0, start=0.0)
    v, y = 50 + u, 3 + BASE(u)
    block = sopi.OnlineFit(R, forgetting=1.0, input_offset=50.0)
    errors = block.update(v, y)
    # (the prior, of covariance 1e4, pulls the least excited weight by 2e-6 of itself)
    np.testing.assert_allclose(block.model.weights, BASE.weights, rtol=1e-5, atol=1e-9)
    assert block.model.q == pytest.approx(BASE.q, rel=1e-6)
    assert block.output_offset == pytest.approx(3.0, abs=1e-6)
    assert abs(errors[-1]) < 1e-6 and block.samples == len(v)
    single = sopi.OnlineFit(R, forgetting=1.0, input_offset=50.0)
    e1 = [single.update(a, b) for a, b in zip(v[:500], y[:500], strict=True)]
    np.testing.assert_array_equal(e1, errors[:500])
    np.testing.assert_allclose(block.predict(v), y, atol=1e-5)
    # the model always has an exact inverse
    assert isinstance(block.compensator(), sopi.StopModel)


def test_the_model_stays_invertible_whatever_the_data():
    v = 50 + 10 * np.sin(np.linspace(0, 60, 6000))
    for y in (-2 * v, np.zeros_like(v), np.random.default_rng(1).normal(size=len(v))):
        of = sopi.OnlineFit(R[:4], forgetting=0.99, min_slope=1e-3)
        of.update(v, y)
        slopes = of.model.q + np.concatenate([[0], np.cumsum(of.model.weights)])
        assert np.all(slopes >= 1e-3 * (1 - 1e-12)) and np.all(np.isfinite(slopes))
        of.model.compensator()


def test_bad_settings():
    with pytest.raises(sopi.ParameterError, match="forgetting"):
        sopi.OnlineFit(R, forgetting=1.5)
    with pytest.raises(ValueError, match="thresholds"):
        sopi.OnlineFit([2.0, 1.0])
    with pytest.raises(ValueError, match="same thresholds"):
        sopi.OnlineFit(R[:3], initial=BASE)
    of = sopi.OnlineFit(R)
    with pytest.raises(ValueError, match="input offset"):
        of.adaptive()
    with pytest.raises(sopi.NonFiniteError):
        of.update(np.nan, 1.0)
    with pytest.raises(sopi.LengthMismatchError):
        of.update([1.0, 2.0], [1.0])
    # flags are True or False, not anything truthy ("no" had switched the offset on)
    for bad in ("no", None, np.array([1, 2])):
        with pytest.raises(TypeError, match="offset must be True or False"):
            sopi.OnlineFit(R, offset=bad)
    # an input offset far from the data: NaN errors, nothing learnt (found by audit)
    far = sopi.OnlineFit(R, input_offset=1e308)
    for v, y in ((np.linspace(0, 5, 5), np.linspace(0, 4, 5)), (1.0, 1.0)):
        with pytest.raises(sopi.ParameterError, match="input_offset"):
            far.update(v, y)
    assert far.samples == 0
    # (n + 1)^2 values: refused by the allocator, not an abort of the process (n = 10^5
    # asked for 80 GB); this many cannot be mapped at all
    with pytest.raises(MemoryError, match="information matrix"):
        sopi.OnlineFit(np.arange(1.0, 5e6 + 1))


def drifting_stage(k, n):
    """The stage after k of n samples: its gain and its hysteresis grow by 20 % each."""
    g = 1 + 0.2 * k / n
    return sopi.PlayModel(R, BASE.weights * g * g, BASE.q * g)


@pytest.mark.parametrize("mode", ["adaptive", "fixed"])
def test_the_adaptive_compensator_follows_a_drifting_stage(mode):
    """A minute at 1 kHz; the stage's gain and hysteresis drift by 20 %. The compensator
    fixed at the start degrades (about 27 % peak error at the end); the adaptive one stays
    within 1.5 % of the amplitude."""
    fs, n, block = 1000.0, 60_000, 50
    t = np.arange(n) / fs
    desired = 50 + 35 * np.sin(2 * np.pi * t)
    of = sopi.OnlineFit(R, input_offset=50.0, initial=BASE, output_offset=50.0)
    comp = of.adaptive(refresh=100, limits=(0.0, 100.0))
    fixed, fixed_state, state = BASE.compensator(), None, None
    error = np.empty(n)
    for k in range(0, n, block):
        target = desired[k : k + block]
        if mode == "adaptive":
            command = comp.process(target)
        else:
            u, fixed_state = fixed.simulate(target - 50.0, fixed_state)
            command = 50.0 + u
        y, state = drifting_stage(k, n).simulate(command - 50.0, state)
        if mode == "adaptive":
            of.update(command, 50.0 + y)
        error[k : k + block] = 50.0 + y - target
    peak = 100 * np.max(np.abs(error[n // 10 :])) / 35
    if mode == "adaptive":
        assert peak < 1.5, peak
        assert comp.refreshes == n // 100 - 1
    else:
        assert peak > 15.0, peak


def test_adaptive_step_equals_process_and_respects_limits():
    of = sopi.OnlineFit(R, input_offset=50.0, initial=BASE)
    a, b = of.adaptive(refresh=7), of.adaptive(refresh=7)
    target = 20 * np.sin(np.linspace(0, 20, 300))
    steps = [a.step(x) for x in target]
    np.testing.assert_array_equal(
        steps, np.concatenate([b.process(target[:100]), b.process(target[100:])])
    )
    # the exact inverse of the model it holds
    np.testing.assert_allclose(BASE(np.array(steps) - 50.0), target, atol=1e-9)
    c = of.adaptive(limits=(40.0, 60.0))
    out = c.process(10 * target)
    assert out.min() >= 40.0 and out.max() <= 60.0


@pytest.mark.parametrize("falling", [False, True])
def test_block_updates_equal_per_sample_updates(falling):
    # n = 20 with forgetting, an output offset, and (falling) the slope floor active, so
    # the projection runs: any split into blocks gives the per-sample bits
    r = np.linspace(2.0, 40.0, 20)
    rng = np.random.default_rng(5)
    u = piecewise_monotone(rng, n_samples=3000, scale=40.0, start=0.0)
    plant = sopi.PlayModel(r, 0.02 * np.exp(-0.03 * r), q=0.6)
    y = (-1.0 if falling else 1.0) * plant(u) + 2.0 + 0.01 * rng.standard_normal(len(u))
    single = sopi.OnlineFit(r, forgetting=0.999, min_slope=1e-3)
    e1 = np.array([single.update(float(a), float(b)) for a, b in zip(u, y, strict=True)])
    for cuts in ([], [1, 2, 700, 701, 2999], list(range(0, 3000, 333))):
        block = sopi.OnlineFit(r, forgetting=0.999, min_slope=1e-3)
        pieces = np.split(np.arange(len(u)), cuts)
        e2 = np.concatenate([block.update(u[p], y[p]) for p in pieces])
        np.testing.assert_array_equal(e2, e1)
        np.testing.assert_array_equal(block.model.weights, single.model.weights)
        assert block.model.q == single.model.q
        assert block.output_offset == single.output_offset
        assert block.samples == single.samples == len(u)
    slopes = single.model.q + np.concatenate([[0.0], np.cumsum(single.model.weights)])
    assert np.all(slopes >= 1e-3 * (1 - 1e-12))
    if falling:
        assert np.any(slopes <= 1e-3 * (1 + 1e-9))  # the floor was reached


def test_samples_whose_squares_overflow_are_refused_and_leave_the_fit():
    of = sopi.OnlineFit([1.0, 2.0], input_offset=0.0)
    of.update(np.linspace(0, 3, 20), np.linspace(0, 3, 20))
    before, count = of.model, of.samples
    for v, y in ((1e200, 1.0), (np.linspace(0, 1, 5), np.linspace(0, 1, 5) * 1e200)):
        with pytest.raises(sopi.ParameterError, match="rescale"):
            of.update(v, y)
    with pytest.raises(sopi.NonFiniteError):
        of.update(np.inf, 1.0)
    assert of.model == before and of.samples == count


@pytest.mark.parametrize("scale", [1e6, 1e10, 1e12])
def test_large_samples_keep_the_estimates_finite(scale):
    # y = 2 v at |v| up to 1e10: the information matrix's entries reach 1e22, and pivots
    # left at the prior's share (1e-4) turned the elimination's noise into NaN estimates
    t = np.arange(400)
    v = scale * np.sin(2 * np.pi * t / 100)
    of = sopi.OnlineFit(np.logspace(-9, 0, 20) * scale)
    errors = of.update(v, 2 * v)
    assert np.all(np.isfinite(errors)) and np.isfinite(of.output_offset)
    assert np.max(np.abs(errors[200:])) < 0.1 * scale
    comp = of.adaptive()
    assert np.isfinite(comp.step(0.5 * scale))


@pytest.mark.parametrize(("gain", "min_slope"), [(1e11, 1e-6), (1e4, 1e-12)])
def test_the_model_stays_invertible_when_min_slope_is_below_the_gains_rounding(gain, min_slope):
    # a slope beyond the band below zero: projected to min_slope, which the weights
    # p_j = a_j - a_{j-1} lost to the rounding of the large slope (q + p_1 came back 0)
    v = 3 * np.sin(2 * np.pi * np.arange(2000) / 200)
    y = sopi.PlayModel([1.0], [-1.1 * gain], gain)(v)
    of = sopi.OnlineFit([1.0], min_slope=min_slope, input_offset=0.0)
    of.update(v, y)
    m = of.model
    assert m.q + m.weights[0] > 0
    of.compensator()
    of.adaptive()


def test_an_online_fit_or_compensator_busy_in_another_thread_says_so():
    """Their block calls release the GIL: a second thread's call got pyo3's bare
    'Already borrowed' (found by review)."""
    import threading

    of = sopi.OnlineFit(np.linspace(0.1, 5.0, 50), input_offset=0.0)
    of.update(np.linspace(0, 3, 200), 0.8 * np.linspace(0, 3, 200))
    ad = of.adaptive(refresh=10**9)
    t = 3.0 * np.sin(np.arange(300_000) / 50.0)
    v = 3.0 * np.sin(np.arange(30_000) / 50.0)
    for block, other, what in (
        (lambda: ad.process(t), lambda: ad.step(0.5), "adaptive compensator"),
        (lambda: of.update(v, 0.8 * v), lambda: of.update(0.5, 0.4), "online fit"),
        (lambda: of.update(v, 0.8 * v), lambda: of.samples, "online fit"),
    ):
        worker = threading.Thread(target=block)
        worker.start()
        errors = set()
        while worker.is_alive():
            try:
                other()
            except RuntimeError as e:
                errors.add(str(e))
        worker.join()
        assert len(errors) == 1 and f"the {what} is in use" in errors.pop()
