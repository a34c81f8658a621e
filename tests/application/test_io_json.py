"""to_dict / from_dict / save / load: exact round trips, valid JSON, versioned."""

import copy
import json
import pickle

import numpy as np
import pytest
from hypothesis import given
from reference import piecewise_monotone
from strategies import models, seeds

import sopi


def bitwise_equal(a, b):
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def same_model(a, b):
    assert type(a) is type(b)
    assert bitwise_equal(a.thresholds, b.thresholds)
    assert bitwise_equal(a.weights, b.weights)
    assert bitwise_equal(a.q, b.q)
    assert a.n == b.n


def awkward_model(kind, seed):
    # values that do not survive a sloppy decimal round trip
    rng = np.random.default_rng(seed)
    r = np.cumsum(rng.uniform(1e-3, 3.0, size=7)) * (1 + 1e-15) + 1.0 / 3.0
    p = rng.normal(size=7) / 7.0
    p[0] = 1e-300
    p[1] = -2.2250738585072014e-308
    p[2] = 0.1 + 0.2
    q = float(np.pi / 1e7)
    return sopi.PlayModel(r, p, q) if kind == "play" else sopi.StopModel(r, p, q)


def example_series(seed):
    return sopi.series(
        awkward_model("play", seed),
        awkward_model("stop", seed + 1),
        sopi.PlayModel([0.0, 1.0], [0.5, 0.25], 0.75),
    )


@pytest.mark.parametrize("kind", ["play", "stop"])
@given(seed=seeds)
def test_dict_round_trip_is_exact(kind, seed):
    m = awkward_model(kind, seed)
    d = m.to_dict()
    assert isinstance(d, dict)
    assert "version" in d
    text = json.dumps(d)  # JSON-serialisable as it is
    back = sopi.from_dict(json.loads(text))
    same_model(back, m)
    v = piecewise_monotone(np.random.default_rng(seed), 300, scale=10.0)
    np.testing.assert_array_equal(back(v), m(v))


@given(m=models(zero_ok=True))
def test_dict_round_trip_random_play(m):
    model = sopi.PlayModel(*m)
    same_model(sopi.from_dict(json.loads(json.dumps(model.to_dict()))), model)


def test_to_dict_does_not_alias_the_model():
    m = awkward_model("play", 1)
    d = m.to_dict()
    d2 = copy.deepcopy(d)
    back = sopi.from_dict(d)
    assert d == d2  # from_dict does not modify its argument
    same_model(back, m)


@pytest.mark.parametrize("kind", ["play", "stop", "series"])
def test_save_load_round_trip(kind, tmp_path):
    m = example_series(3) if kind == "series" else awkward_model(kind, 3)
    path = tmp_path / f"{kind}.json"
    m.save(path)
    with open(path) as fh:
        data = json.load(fh)  # a valid JSON document
    assert isinstance(data, dict)
    assert "version" in data
    back = sopi.load(path)
    assert type(back) is type(m)
    v = piecewise_monotone(np.random.default_rng(5), 500, scale=12.0)
    np.testing.assert_array_equal(back(v), m(v))
    if kind != "series":
        same_model(back, m)
    # str paths work as well
    m.save(str(tmp_path / "again.json"))
    np.testing.assert_array_equal(sopi.load(str(tmp_path / "again.json"))(v), m(v))


def test_series_dict_round_trip_components():
    m = example_series(8)
    back = sopi.from_dict(json.loads(json.dumps(m.to_dict())))
    v = piecewise_monotone(np.random.default_rng(8), 400, scale=12.0)
    np.testing.assert_array_equal(back(v), m(v))
    # the states of the round-tripped series continue the original's
    _, s1 = m.simulate(v[:200])
    np.testing.assert_array_equal(back.simulate(v[200:], s1)[0], m(v)[200:])


def test_derived_models_round_trip(tmp_path):
    plant = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    v = 40 * np.sin(2 * np.pi * np.arange(0.0, 2.0, 0.001))
    for m in (plant.inverse(), plant.compensator(), plant.as_stop(), plant.compensator().as_play()):
        m.save(tmp_path / "m.json")
        back = sopi.load(tmp_path / "m.json")
        same_model(back, m)
        np.testing.assert_array_equal(back(v), m(v))


def test_models_pickle():
    for m in (awkward_model("play", 2), awkward_model("stop", 2), example_series(2)):
        v = piecewise_monotone(np.random.default_rng(2), 200, scale=10.0)
        np.testing.assert_array_equal(pickle.loads(pickle.dumps(m))(v), m(v))


@pytest.mark.parametrize("kind", ["play", "stop", "series"])
@pytest.mark.parametrize("bad", [999, -1, "bogus", None, 1.5])
def test_wrong_version_raises(kind, bad):
    m = example_series(1) if kind == "series" else awkward_model(kind, 1)
    d = m.to_dict()
    if d["version"] == bad:
        pytest.skip("that is the current version")
    d["version"] = bad
    with pytest.raises(ValueError, match=r"(?i)version"):
        sopi.from_dict(d)


@pytest.mark.parametrize("kind", ["play", "stop", "series"])
def test_unknown_type_raises(kind):
    m = example_series(1) if kind == "series" else awkward_model(kind, 1)
    d = m.to_dict()
    assert "type" in d
    d["type"] = "no-such-model"
    with pytest.raises(ValueError, match=r"(?i)type|model|unknown"):
        sopi.from_dict(d)


def test_load_rejects_a_file_with_a_wrong_version(tmp_path):
    m = awkward_model("play", 4)
    d = m.to_dict()
    d["version"] = 10**6
    path = tmp_path / "future.json"
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=r"(?i)version"):
        sopi.load(path)


def test_from_dict_validates_parameters():
    d = sopi.PlayModel([1.0, 2.0], [1.0, 1.0], 1.0).to_dict()
    text = json.dumps(d)
    # swap the thresholds inside the serialised form: the loaded model must be rejected
    bad = json.loads(text.replace("1.0, 2.0", "2.0, 1.0"))
    if bad == d:
        pytest.skip("unknown layout for thresholds")
    with pytest.raises(ValueError, match=r"(?i)increas"):
        sopi.from_dict(bad)
