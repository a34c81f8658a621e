"""Kuhnen's modified PI model: a play model followed by one-sided dead zones."""

import pickle

import numpy as np
import pytest
from reference import dead_zone_ref, piecewise_monotone, popi_ref
from zoo import steps_then_sine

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


def _model(n=10):
    plant = sopi.PlayModel.exponential(35.0 / n, 0.97 / n, 0.034, 0.65, n)
    return sopi.ModifiedPlayModel(plant, [-20, -8, 0, 8, 20], [0.1, 0.05, 1.0, -0.2, 0.3])


def test_dead_zone_matches_the_reference_in_any_shape():
    rng = np.random.default_rng(5)
    z, d = [-7.0, -1.5, 0.0, 2.0, 9.0], [0.3, -0.2, 0.8, 0.5, -0.4]
    dz = DeadZone(z, d)
    x = rng.uniform(-15, 15, size=(3, 200))
    assert dz(x).shape == x.shape
    assert np.allclose(dz(x).ravel(), dead_zone_ref(x, z, d), rtol=0, atol=1e-12)
    right, left = dz.slopes()
    assert np.allclose(right, [0.8, 1.3, 0.9]) and np.allclose(left, [0.8, 0.6, 0.9])
    inv = dz.inverse()
    assert np.allclose(inv(dz(x)), x, rtol=0, atol=1e-12)
    assert pickle.loads(pickle.dumps(dz)) == dz


@pytest.mark.parametrize("n", [1, 10, 80])
def test_every_path_gives_the_same_bits(n):
    m = _model(n)
    rng = np.random.default_rng(n)
    v = piecewise_monotone(rng, n_samples=3000, scale=40.0) + 0.05 * rng.standard_normal(3000)
    whole = m(v)
    assert np.allclose(
        whole,
        dead_zone_ref(popi_ref(v, m.plant.thresholds, m.plant.weights, m.plant.q), *_zd(m)),
        rtol=0,
        atol=1e-9,
    )
    for model, signal in ((m, v), (m.compensator(), whole)):
        out = model(signal)
        y1, s1 = model.simulate(signal[:1111])
        y2, s2 = model.simulate(signal[1111:], pickle.loads(pickle.dumps(s1)))
        assert np.array_equal(np.concatenate([y1, y2]), out)
        stream = model.stream()
        assert np.array_equal([stream.step(x) for x in signal[:500]], out[:500])
        assert np.array_equal(stream.process(signal[500:]), out[500:])
        assert stream.state == s2
        block = np.stack([signal, signal[::-1]])
        y2d = model(block)
        assert np.array_equal(y2d[0], out) and np.array_equal(y2d[1], model(signal[::-1]))
        assert np.array_equal(sopi.Bank([model, model])(block), y2d)
        # states as vectors and side-effect-free steps
        assert model.state_from_array(s1.to_array()) == s1
        assert model.zero_state() == model.simulate(signal[:0])[1]
        y, nxt = model.step(s1, signal[1111])
        assert y == y2[0] and nxt == model.simulate(signal[1111:1112], s1)[1]
    assert isinstance(s1, sopi.StopState)


def _zd(m):
    return m.dead_zone.z, m.dead_zone.d


def test_compensator_cancels_the_model_on_unseen_inputs():
    m = _model()
    comp = m.compensator()
    for seed in range(3):
        rng = np.random.default_rng(100 + seed)
        y_d = piecewise_monotone(rng, n_samples=5000, scale=30.0) + 0.1 * rng.standard_normal(5000)
        out = sopi.series(comp, m)(y_d)
        assert np.max(np.abs(out - y_d)) <= 1e-12 * np.max(np.abs(y_d))
        assert np.max(np.abs(sopi.series(m, comp)(y_d) - y_d)) <= 1e-12 * np.max(np.abs(y_d))
    assert comp.plant == m and comp.stop == m.plant.compensator()
    assert comp.dead_zone == m.dead_zone.inverse()
    # a series of modified models comes back as modified models (CORE_KINDS)
    s = sopi.series(comp, m)
    assert type(s.models[0]) is sopi.ModifiedCompensator and s.models[1] == m
    assert pickle.loads(pickle.dumps(comp)) == comp


def test_files_of_the_old_format_load(tmp_path):
    import json

    m = _model()
    old = {
        "schema": "sopi-model",
        "version": 1,
        "type": "ModifiedCompensator",
        "model": {
            "type": "ModifiedPlayModel",
            "plant": m.plant._params(),
            "thresholds": [-20.0, -8.0, 0.0, 8.0, 20.0],
            "weights": [0.1, 0.05, 1.0, -0.2, 0.3],
        },
    }
    (tmp_path / "old.json").write_text(json.dumps(old))
    back = sopi.load(tmp_path / "old.json")
    assert type(back) is sopi.ModifiedCompensator and back.plant == m
    assert back.to_dict() == old


def test_fit_prints_and_always_compensates():
    m = _model()
    rng = np.random.default_rng(7)
    u = piecewise_monotone(rng, n_samples=4000, scale=35.0, start=0.0)
    y = m(u) + 0.2 * rng.standard_normal(len(u))
    f = sopi.fit(u, y, model="modified", n=6, zones=2)
    assert "ModifiedPlayModel" in repr(f) and "ModifiedPlayModel" in str(f)
    right, left = f.model.dead_zone.slopes()
    assert np.all(right > 0) and np.all(left > 0)
    assert np.all(np.isfinite(f.compensate(y)))
    assert f.norm_percent_error < 2.0
    # a fit without refinement is the alternating solution, no better than the refined one
    plain, c = sopi.modified.fit_modified(u - u[0], y, n=6, zones=2, refine=False)
    assert np.sum((c + plain(u - u[0]) - y) ** 2) >= f.cost * (1 - 1e-9)
    assert "LoadedFit(plant: ModifiedPlayModel" in repr(sopi.LoadedFit(f.model))


@pytest.mark.parametrize("scale", [1e-50, 1e-12, 1e12, 1e100])
def test_the_fit_does_not_depend_on_the_data_units(scale):
    # the floors and starting points are in units of the data's ranges: a record at
    # 1e-50 was refused inside the fit ("the dead-zone superposition is not increasing")
    rng = np.random.default_rng(4)
    shape = 1 + np.interp(np.linspace(0, 7, 300), np.arange(8), rng.uniform(-1, 1, 8))
    plain_plant = sopi.PlayModel([0.3], [1.0], 0.5)
    plain = sopi.fit(shape, plain_plant(shape - shape[0]), model="modified")
    v = scale * shape
    y = sopi.PlayModel([0.3 * scale], [1.0], 0.5)(v - v[0])
    scaled = sopi.fit(v, y, model="modified")
    assert scaled.peak_percent_error == pytest.approx(plain.peak_percent_error, rel=1e-6)
    command = scaled.compensate(y, limits=None)
    assert np.max(np.abs(scaled.predict(command) - y)) <= 1e-9 * scale


def test_a_measured_inputs_noise_about_its_start_leaves_the_fit_invertible():
    """The input rests at its start, then rises: with a noise of 1e-6 about the start, the
    dead zones' negative side spans only the noise. Zones placed there took slopes of 1e12
    and the fit raised NotInvertibleError; now it fits as the clean record does."""
    v, y = steps_then_sine()
    noisy = v + 1e-6 * np.random.default_rng(0).standard_normal(len(v))
    clean, f = sopi.fit(v, y, model="modified"), sopi.fit(noisy, y, model="modified")
    assert f.norm_percent_error == pytest.approx(clean.norm_percent_error, rel=1e-3)
    assert np.all(np.isfinite(f.compensate(y)))
