"""What every model of every family must do, bit for bit: whole == chunked == streamed ==
multi-channel == in a bank, composition in series, files and pickles; and every plant's
compensator cancels it within its stated accuracy on inputs it was not built from."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from zoo import MODELS, PLANTS, noisy_input

import sopi


@pytest.fixture(params=sorted(MODELS), ids=sorted(MODELS))
def model(request):
    return MODELS[request.param]()


@pytest.fixture(params=sorted(PLANTS), ids=sorted(PLANTS))
def plant(request):
    return PLANTS[request.param]()


def test_whole_chunked_streamed_are_one(model):
    v = noisy_input(3000, seed=11)
    whole = model(v)
    y1, s = model.simulate(v[:1234])
    y2, s = model.simulate(v[1234:2000], s)
    y3, _ = model.simulate(v[2000:], s)
    assert np.array_equal(np.concatenate([y1, y2, y3]), whole)
    stream = model.stream()
    stepped = np.array([stream.step(float(x)) for x in v[:1500]])
    blocks = stream.process(v[1500:])
    assert np.array_equal(np.concatenate([stepped, blocks]), whole)
    stream.reset()
    assert np.array_equal(stream.process(v), whole)


def test_channels_and_banks_equal_single_runs(model):
    v = np.stack([noisy_input(1500, seed=s) for s in (21, 22, 23)])
    singles = np.stack([model(row) for row in v])
    assert np.array_equal(model(v), singles)
    bank = sopi.Bank([model, model, model])
    y, states = bank.simulate(v)
    assert np.array_equal(y, singles)
    for row, st in zip(v, states, strict=True):
        assert st == model.simulate(row)[1]


def test_series_runs_stage_by_stage(model):
    v = noisy_input(2000, seed=31)
    first = sopi.PlayModel([0.0, 2.0], [0.7, 0.2], q=0.4)
    chain = sopi.series(first, model)
    assert np.array_equal(chain(v), model(first(v)))
    stream = chain.stream()
    assert np.array_equal(np.array([stream.step(float(x)) for x in v]), chain(v))


def test_files_and_pickles_round_trip(model, tmp_path):
    path = tmp_path / "m.json"
    model.save(path)
    back = sopi.load(path)
    v = noisy_input(1000, seed=41)
    assert type(back) is type(model)
    assert np.array_equal(back(v), model(v))
    again = pickle.loads(pickle.dumps(model))
    assert np.array_equal(again(v), model(v))


def test_compensator_cancels_the_plant(plant):
    comp = plant.compensator()
    y_d = noisy_input(4000, seed=51, amplitude=20.0)
    out = sopi.series(comp, plant)(y_d)
    scale = max(1.0, float(np.max(np.abs(y_d))))
    bound = getattr(comp, "accuracy", 0.0) + 1e-9 * scale
    assert float(np.max(np.abs(out - y_d))) <= bound
    # the compensator's state is the plant's, driven by the commands
    u, s_comp = comp.simulate(y_d)
    assert np.array_equal(comp.state_from_array(s_comp.to_array()).to_array(), s_comp.to_array())
    _, s_plant = plant.simulate(u)
    assert np.array_equal(s_plant.to_array(), s_comp.to_array()) or not _shares_state(plant, comp)


def _shares_state(plant, comp) -> bool:
    """Numerical compensators run on the plant's own state; closed-form ones (a stop
    model) have a state of their own."""
    return len(plant.zero_state().to_array()) == len(comp.zero_state().to_array()) and type(
        plant.zero_state()
    ) is type(comp.zero_state())


def test_every_model_meets_the_protocol(model):
    assert isinstance(model, sopi.HysteresisModel)
    assert isinstance(model, sopi.Model)
    assert not isinstance("not a model", sopi.HysteresisModel)
