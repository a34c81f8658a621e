"""Arguments of the wrong kind to the helpers around the models (series and banks, the
lag estimate, compare, the online fit, measurement files): a TypeError or ValueError that
names the argument, never an unrelated IndexError, AttributeError or numpy message."""

from __future__ import annotations

import numpy as np
import pytest

import sopi
from sopi.lag import estimate_lag

PLANT = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
T = np.arange(1500) / 750
V = 50 + 5 * np.sin(np.pi * T) + 40 * np.sin(2 * np.pi * T)
Y = 3 + PLANT(V - V[0])
ONE = (("PI", "play", {"n": 5}),)


@pytest.mark.parametrize(
    ("call", "err", "match"),
    [
        (lambda: sopi.Series(3), TypeError, "Series takes a list of models"),
        (lambda: sopi.Series(PLANT), TypeError, "sopi.series"),
        (lambda: sopi.Bank(5), TypeError, "Bank takes a list of models"),
        (lambda: estimate_lag([], []), ValueError, "empty"),
        (lambda: estimate_lag([1.0, np.nan, 2.0], [1.0, 2.0, 3.0]), sopi.NonFiniteError, "v"),
        (lambda: estimate_lag([1.0, 2.0], [1.0]), sopi.LengthMismatchError, "length"),
        (lambda: sopi.compare(V, Y, holdout=(V,)), TypeError, "holdout must be a pair"),
        (lambda: sopi.compare(V, Y, holdout=(V, Y[:-1])), sopi.LengthMismatchError, "holdout"),
        (lambda: sopi.compare(V, Y, segments=[(-10, 5)], candidates=ONE), ValueError, "before"),
        (
            lambda: sopi.compare(V, Y, score=lambda p, m: float("nan"), candidates=ONE * 2),
            ValueError,
            "NaN",
        ),
        (lambda: sopi.OnlineFit.from_fit(5), TypeError, "from_fit needs a fit"),
        (
            lambda: sopi.OnlineFit([1.0, 2.0], input_offset=0.0).adaptive(limits=5.0),
            TypeError,
            "limits must be",
        ),
        (
            lambda: sopi.OnlineFit([1.0, 2.0], input_offset=0.0).adaptive(limits=(1, 2, 3)),
            TypeError,
            "limits must be",
        ),
        (lambda: sopi.io.write("x.csv", (V, Y)), TypeError, "Measurement"),
        (lambda: sopi.io.Measurement(V, Y).require("zz"), ValueError, "'zz'"),
        (lambda: sopi.KPModel([0.0, 1.0], [1e308] * 3, 1.0), sopi.ParameterError, "overflow"),
        (
            lambda: sopi.relations(
                sopi.PlayModel([1.0, 2.0, 3.0], [0.0] * 3, 1.0),
                sopi.StopModel([1.0, 2.0, 3.0], [0.5] * 3, 0.5),
            ),
            ValueError,
            "3 distinct plant weights",
        ),
        (
            lambda: sopi.envelopes.Table.sample(np.tanh, 0.0, 1.0, n="a"),
            TypeError,
            "n must be an integer",
        ),
    ],
    ids=lambda x: getattr(x, "__name__", None) if isinstance(x, type) else None,
)
def test_wrong_arguments_are_named(call, err, match, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(err, match=match):
        call()
    assert not list(tmp_path.iterdir())  # nothing written on the way


def test_the_vectorised_helpers_take_real_numbers_only():
    # the shape function, the dead zones and the envelopes refuse bools and complex
    # numbers as the models do (they converted bools to 0 and 1)
    from sopi.envelopes import Custom, Linear, Table, Tanh
    from sopi.modified import DeadZone

    zone = DeadZone([-1.0, 0.0, 1.0], [0.5, 1.0, 0.5])
    calls = [
        PLANT.initial_loading,
        zone,
        Linear(1.0, 0.0),
        Linear(1.0, 0.0).inverse,
        Tanh(2.0, 0.1, 0.0, 0.0),
        Custom(np.tanh, np.arctanh),
        Custom(np.tanh, np.arctanh).inverse,
    ]
    for f in calls:
        for bad in (np.array([True, False]), np.array([1 + 1j])):
            with pytest.raises(TypeError, match="real numbers"):
                f(bad)
        assert np.shape(f(np.zeros((2, 3)))) == (2, 3)
    with pytest.raises(TypeError, match="real numbers"):
        Table.sample(lambda x: x + 1j, 0.0, 1.0)


def test_messages_name_the_argument_and_what_it_takes():
    """Each of these surfaced numpy's or Python's own message, or misstated what is
    accepted (found by audit)."""
    m = sopi.PlayModel([0.0, 1.0], [0.5, 0.2], q=0.6)
    g = np.linspace(-3, 3, 6)
    t = np.arange(3000) / 1000.0
    v = 40 + 35 * np.sin(2 * np.pi * t)
    y = m(v - v[0])
    cases = [
        (lambda: m.initial_loading([[1.0, 2.0], [1.0]]), ValueError, "x must be an array"),
        (lambda: m(np.zeros((2, 2, 3))), ValueError, r"1-D \(one signal\) or 2-D"),
        (lambda: sopi.PreisachModel(g, np.ones((6, 6, 1))), ValueError, r"1-D \(node order\)"),
        (
            lambda: sopi.PreisachModel(g, [[[0.1]]] + [[0.1] * (i + 1) for i in range(1, 6)]),
            sopi.LengthMismatchError,
            r"'shape \(1, 1\)', 2, 3",
        ),
        (lambda: sopi.compare(v, y, candidates=[]), ValueError, "candidates is empty"),
        (lambda: sopi.compare(v, y, candidates=None), TypeError, "candidates must be"),
        (lambda: sopi.compare(v, y, progress=5), TypeError, "progress must be a callable"),
        (
            lambda: sopi.compare(v, y, score=lambda p, q: "a"),
            TypeError,
            "score callable must return a number",
        ),
    ]
    # a count below the family's least, in its words (the registry's had said ">= 0"
    # where the fit says ">= 1"), also on a record too short for it, and with creep lags
    for n in (0, -1, -(2**64)):
        cases.append((lambda n=n: sopi.fit(v, y, model="generalized", n=n), ValueError, ">= 1"))
        cases.append(
            (lambda n=n: sopi.fit(v[:5], y[:5], model="generalized", n=n), ValueError, ">= 1")
        )
    for creep in (None, 1):
        cases.append(
            (
                lambda c=creep: sopi.fit(v, y, model="rate-dependent", n=-1, fs=1e3, creep=c),
                ValueError,
                ">= 0, got -1",
            )
        )
    # with creep lags, given thresholds count, not n (40 on 20 samples had been fitted)
    many = np.linspace(0.5, 20.0, 40)
    cases.append(
        (
            lambda: sopi.fit(v[:20], y[:20], thresholds=many, creep=1, fs=1e3),
            ValueError,
            "too few samples",
        )
    )
    for call, kind, pattern in cases:
        with pytest.raises(kind, match=pattern):
            call()
