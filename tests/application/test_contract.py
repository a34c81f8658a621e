"""The public API that outside scripts rely on (docs/api.md): the names, the order of the
positional parameters and the defaults that the reference promises. New parameters may be
added after them; renaming or reordering one fails here."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

import sopi
import sopi.io

EMPTY = inspect.Parameter.empty

# (callable, its documented leading parameters as (name, default); EMPTY: required)
SIGNATURES = [
    (sopi.PlayModel, [("thresholds", EMPTY), ("weights", EMPTY), ("q", 0.0)]),
    (sopi.StopModel, [("thresholds", EMPTY), ("weights", EMPTY), ("q", 0.0)]),
    (
        sopi.PlayModel.exponential,
        [("sigma", EMPTY), ("alpha", EMPTY), ("beta", EMPTY), ("q", EMPTY), ("n", EMPTY)],
    ),
    (
        sopi.StopModel.exponential,
        [("sigma", EMPTY), ("alpha", EMPTY), ("beta", EMPTY), ("n", EMPTY), ("q", 0.0)],
    ),
    (sopi.Model.simulate, [("self", EMPTY), ("v", EMPTY), ("state", None)]),
    (sopi.Model.stream, [("self", EMPTY), ("state", None)]),
    (sopi.Model.step, [("self", EMPTY), ("state", EMPTY), ("x", EMPTY)]),
    (sopi.Model.state_from_array, [("self", EMPTY), ("a", EMPTY)]),
    (sopi.PlayModel.operators, [("self", EMPTY), ("v", EMPTY), ("state", None)]),
    (sopi.StopModel.operators, [("self", EMPTY), ("v", EMPTY), ("state", None)]),
    (sopi.PlayModel.initial_loading, [("self", EMPTY), ("x", EMPTY)]),
    (
        sopi.fit_play,
        [
            ("v", EMPTY),
            ("y", EMPTY),
            ("n", 10),
            ("family", "free"),
            ("thresholds", None),
            ("offset", True),
            ("warmup", 0),
        ],
    ),
    (
        sopi.fit_compensator,
        [("plant", EMPTY), ("v", EMPTY), ("n", 10), ("family", "exponential"), ("linear", False)],
    ),
    (sopi.relations, [("plant", EMPTY), ("comp", EMPTY)]),
    (
        sopi.compare,
        [
            ("v", EMPTY),
            ("y", EMPTY),
            ("holdout", None),
            ("warmup", 0),
            ("lag", None),
            ("segments", None),
            ("detrend", None),
            ("score", None),
            ("fs", None),
        ],
    ),
    (
        sopi.GeneralizedPlayModel,
        [
            ("thresholds", EMPTY),
            ("weights", EMPTY),
            ("rising", EMPTY),
            ("falling", EMPTY),
            ("q", 0.0),
        ],
    ),
    (sopi.ModifiedPlayModel, [("plant", EMPTY), ("thresholds", EMPTY), ("weights", EMPTY)]),
    (
        sopi.RateDependentPlayModel,
        [("thresholds", EMPTY), ("weights", EMPTY), ("q", 0.0), ("rate_gain", 0.0)],
    ),
    (
        sopi.BoucWenModel,
        [("d", EMPTY), ("alpha", EMPTY), ("beta", EMPTY), ("gamma", EMPTY), ("n", 1.0)],
    ),
    (sopi.fit, [("v", EMPTY), ("y", EMPTY), ("model", "play"), ("fs", None)]),
    (sopi.Limits, [("lo", EMPTY), ("hi", EMPTY), ("slew", None)]),
    (sopi.Fit.compensator, [("self", EMPTY), ("limits", "fitted"), ("slew", None)]),
    (
        sopi.Fit.compensate,
        [("self", EMPTY), ("y_desired", EMPTY), ("limits", "fitted"), ("slew", None)],
    ),
    (
        sopi.Fit.compensator_state,
        [("self", EMPTY), ("after", EMPTY), ("limits", "fitted"), ("slew", None)],
    ),
    (sopi.Fit.predict, [("self", EMPTY), ("v", EMPTY), ("state", None)]),
    (
        sopi.io.read,
        [
            ("path", EMPTY),
            ("v", None),
            ("y", None),
            ("t", None),
            ("fs", None),
            ("delimiter", None),
        ],
    ),
    (sopi.OnlineFit, [("thresholds", EMPTY), ("forgetting", 0.999)]),
    (sopi.OnlineFit.update, [("self", EMPTY), ("v", EMPTY), ("y", EMPTY)]),
    (sopi.OnlineFit.adaptive, [("self", EMPTY), ("refresh", 100)]),
    (sopi.SimulatedActuator, [("seed", 0)]),
    (sopi.SimulatedActuator.measure, [("self", EMPTY), ("v", EMPTY), ("fs", EMPTY)]),
    (sopi.SimulatedActuator.stream, [("self", EMPTY), ("fs", EMPTY)]),
    (sopi.envelopes.Tanh, [("a0", EMPTY), ("a1", EMPTY), ("a2", 0.0), ("a3", 0.0)]),
    (sopi.envelopes.Linear, [("k", 1.0), ("c", 0.0)]),
    (sopi.metrics.peak_error, [("y", EMPTY), ("ref", EMPTY)]),
    (sopi.metrics.peak_percent_error, [("y", EMPTY), ("ref", EMPTY)]),
    (sopi.metrics.norm_percent_error, [("y", EMPTY), ("ref", EMPTY)]),
    (sopi.metrics.loop_orientation, [("v", EMPTY), ("y", EMPTY)]),
]


@pytest.mark.parametrize(
    ("func", "expected"), SIGNATURES, ids=[f.__qualname__ for f, _ in SIGNATURES]
)
def test_documented_parameters_lead_in_order_with_their_defaults(func, expected):
    params = list(inspect.signature(func).parameters.values())
    got = [(p.name, p.default) for p in params[: len(expected)]]
    assert got == expected
    positional = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    assert all(p.kind in positional for p in params[: len(expected)])


def test_the_documented_names_are_exported():
    names = [
        "PlayModel",
        "StopModel",
        "series",
        "Bank",
        "Stream",
        "load",
        "fit",
        "fit_play",
        "fit_compensator",
        "relations",
        "compare",
        "GeneralizedPlayModel",
        "GeneralizedStopModel",
        "ModifiedPlayModel",
        "RateDependentPlayModel",
        "PreisachModel",
        "KPModel",
        "BoucWenModel",
        "Limits",
        "OnlineFit",
        "SimulatedActuator",
        "State",
        "NotInvertibleError",
        "NonFiniteError",
        "LengthMismatchError",
        "IdentificationError",
        "RangeWarning",
    ]
    missing = [n for n in names if not hasattr(sopi, n)]
    assert not missing
    for error in ("NotInvertibleError", "NonFiniteError", "LengthMismatchError"):
        assert issubclass(getattr(sopi, error), ValueError)
    assert issubclass(sopi.IdentificationError, ValueError)


def test_the_documented_calls_run_as_written():
    plant = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.650, 10)  # positional, as documented
    assert plant.n == 10 and plant.q == 0.650
    comp = sopi.StopModel.exponential(9.8722, 0.1683, 0.0058, 10)
    assert comp.n == 10 and comp.q == 0.0
    v = 40 * np.sin(2 * np.pi * np.arange(0, 1, 1e-3))
    y, state = plant.simulate(v[:500])
    y2, _ = plant.simulate(v[500:], state)
    np.testing.assert_array_equal(np.r_[y, y2], plant(v))
    np.testing.assert_allclose(sopi.series(plant.compensator(), plant)(v), v, atol=1e-12)
    np.testing.assert_array_equal(
        plant.simulate(v, plant.state_from_array(state.to_array()))[0], plant.simulate(v, state)[0]
    )
    out, after = plant.step(state, 1.0)
    assert isinstance(out, float) and isinstance(after, sopi.State)
    assert plant.operators(v).shape == (len(v), 10)
    assert sopi.metrics.loop_orientation(v, plant(v)) == "counterclockwise"
