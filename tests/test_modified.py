"""Kuhnen's modified PI model: a play model followed by one-sided dead zones."""

import pickle

import numpy as np
import pytest
from reference import piecewise_monotone, popi_ref

import sopi
from sopi.modified import DeadZone


def test_dead_zone_and_its_inverse_by_hand():
    # S(x) = 0.5 min(x + 2, 0) + 1.0 x + 2.0 max(x - 3, 0)
    dz = DeadZone([-2.0, 0.0, 3.0], [0.5, 1.0, 2.0])
    x = np.array([-4.0, -2.0, 0.0, 1.0, 3.0, 5.0])
    expected = np.array([-4 - 1.0, -2.0, 0.0, 1.0, 3.0, 5.0 + 4.0])
    assert np.array_equal(dz(x), expected)
    inv = dz.inverse()
    # kinks at y = -2 (slope 1.5 -> 1) and y = 3 (slope 1 -> 3): weights from 1/slope
    assert np.allclose(inv.z, [-2.0, 0.0, 3.0])
    assert np.allclose(inv.d, [1 / 1.5 - 1.0, 1.0, 1 / 3 - 1.0])
    assert np.allclose(inv(expected), x, rtol=0, atol=1e-14)


def test_model_is_play_then_dead_zone_and_compensates_exactly():
    plant = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    m = sopi.ModifiedPlayModel(plant, [-20, -8, 0, 8, 20], [0.1, 0.05, 1.0, -0.2, 0.3])
    u = piecewise_monotone(np.random.default_rng(1), n_samples=2000, scale=35.0)
    x = popi_ref(u, plant.thresholds, plant.weights, plant.q)
    dz = DeadZone([-20, -8, 0, 8, 20], [0.1, 0.05, 1.0, -0.2, 0.3])
    assert np.allclose(m(u), dz(x), rtol=0, atol=1e-12)
    y_d = m(u)
    assert np.max(np.abs(m(m.compensator()(y_d)) - y_d)) < 1e-9 * np.max(np.abs(y_d))


def test_fit_recovers_its_own_family_and_states_round_trip(tmp_path):
    plant = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    z = [-20, -8, 0, 8, 20]
    m = sopi.ModifiedPlayModel(plant, z, [0.1, 0.05, 1.0, -0.2, 0.3])
    u = piecewise_monotone(np.random.default_rng(2), n_samples=3000, scale=35.0, start=0.0)
    f = sopi.fit(50 + u, 1 + m(u), model="modified", thresholds=plant.thresholds, dead_zones=z)
    assert f.peak_percent_error < 1e-8
    fm = f.model
    y1, s1 = fm.simulate(u[:900])
    y2, _ = fm.simulate(u[900:], pickle.loads(pickle.dumps(s1)))
    assert np.array_equal(np.concatenate([y1, y2]), fm(u))
    stream = fm.stream()
    assert np.array_equal([stream.step(a) for a in u[:40]], fm(u[:40]))
    f.save(tmp_path / "fit.json")
    back = sopi.load(tmp_path / "fit.json")
    assert np.array_equal(back.predict(50 + u), f.predict(50 + u))
    fm.compensator().save(tmp_path / "c.json")
    assert np.array_equal(sopi.load(tmp_path / "c.json")(u[:100]), fm.compensator()(u[:100]))


def test_bad_dead_zones():
    plant = sopi.PlayModel([1.0], [0.5], 1.0)
    with pytest.raises(ValueError, match="contain 0"):
        sopi.ModifiedPlayModel(plant, [1.0, 2.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="increasing"):
        sopi.ModifiedPlayModel(plant, [0.0, 2.0, 1.0], [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="length"):
        sopi.ModifiedPlayModel(plant, [0.0, 2.0], [1.0])
    falling = sopi.ModifiedPlayModel(plant, [0.0, 2.0], [1.0, -1.5])
    with pytest.raises(ValueError, match="no inverse"):
        falling.compensator()
    with pytest.raises(TypeError):
        sopi.ModifiedPlayModel("plant", [0.0], [1.0])
