"""Multi-channel runs: a 2-D input (channels x samples, channels first) through one
model, and a bank of models, one per channel; each channel equals its own 1-D run."""

import numpy as np
import pytest
from reference import piecewise_monotone, popi_ref

import sopi


def block(rng, channels, samples, scale=10.0):
    rows = [piecewise_monotone(rng, n_samples=samples, scale=scale) for _ in range(channels)]
    shortest = min(len(row) for row in rows)  # the generator may return a few less
    return np.stack([row[:shortest] for row in rows])


@pytest.mark.parametrize("n", [3, 20, 150])
def test_each_channel_equals_its_own_run(n):
    rng = np.random.default_rng(n)
    r = np.cumsum(rng.uniform(0.1, 1.0, n))
    p = rng.uniform(0.0, 0.2, n)
    plant = sopi.PlayModel(r, p, 0.5)
    for model in (plant, plant.compensator(), sopi.series(plant.compensator(), plant)):
        v = block(rng, 4, 300, scale=r[-1])
        y = model(v)
        assert y.shape == v.shape
        for c in range(4):
            assert np.array_equal(y[c], model(v[c]))
    # against the plain reference, too
    v = block(rng, 2, 200, scale=r[-1])
    for c, yc in enumerate(plant(v)):
        ref = popi_ref(v[c], r, p, 0.5)
        assert np.allclose(yc, ref, rtol=0, atol=1e-12 * (1 + np.abs(ref).max()))


def test_channel_states_continue_exactly_and_layout_is_channels_first():
    rng = np.random.default_rng(1)
    model = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    v = block(rng, 3, 1000, scale=40.0)
    y1, states = model.simulate(v[:, :400])
    assert len(states) == 3 and all(isinstance(s, sopi.PlayState) for s in states)
    y2, _ = model.simulate(v[:, 400:], states)
    assert np.array_equal(np.hstack([y1, y2]), model(v))
    # a Fortran-ordered or strided block gives the same numbers
    assert np.array_equal(model(np.asfortranarray(v)), model(v))
    assert np.array_equal(model(v[:, ::2]), np.stack([model(row[::2]) for row in v]))


def test_bank_runs_one_model_per_channel():
    rng = np.random.default_rng(2)
    plant = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    models = [plant, plant.compensator(), sopi.series(plant.compensator(), plant)]
    bank = sopi.Bank(models)
    v = block(rng, 3, 500, scale=35.0)
    y, states = bank.simulate(v)
    for c, m in enumerate(models):
        assert np.array_equal(y[c], m(v[c]))
    y2, _ = bank.simulate(v, states)
    for c, m in enumerate(models):
        _, s = m.simulate(v[c])
        assert np.array_equal(y2[c], m.simulate(v[c], s)[0])


def test_channel_errors():
    plant = sopi.PlayModel([1.0, 2.0], [0.5, 0.5], 1.0)
    v = np.zeros((2, 5))
    with pytest.raises(ValueError, match="mismatch"):
        plant.simulate(v, [sopi.PlayState([0.0, 0.0])])
    bad = v.copy()
    bad[1, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        plant(bad)
    with pytest.raises(ValueError, match="1 x samples|one row per model"):
        sopi.Bank([plant])(v)
    with pytest.raises(TypeError):
        sopi.Bank([plant, "not a model"])
    with pytest.raises(ValueError):
        sopi.Bank([])
    with pytest.raises(TypeError):
        plant(np.array([["a", "b"]]))
