"""The public API names its types: no parameter of a public function or method of what
`sopi` exports is annotated `Any` (arrays are `ArrayLike`, numbers `float`/`int`, states
`sopi.State`), and every family's state class derives from `sopi.State`."""

from __future__ import annotations

import inspect
import typing

import pytest
from zoo import MODELS, noisy_input

import sopi

# Parameters that take arbitrary keyword options of a family (its registry declares them).
OPEN_ENDED = {
    ("fit", "options"),
    ("SimulatedActuator.preset", "options"),
    ("SimulatedActuator.__init__", "options"),  # the fields of ActuatorOptions
}


def _public_names():
    for name in sopi.__all__:
        obj = getattr(sopi, name)
        if inspect.ismodule(obj):  # sopi.envelopes, sopi.io, sopi.metrics, ...: what they define
            for sub, member in vars(obj).items():
                if not sub.startswith("_") and getattr(member, "__module__", "") == obj.__name__:
                    yield f"{name}.{sub}", member
        else:
            yield name, obj


def _public_callables():
    for name, obj in _public_names():
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if attr.startswith("_") and attr != "__init__":
                    continue
                func = (
                    member.__func__ if isinstance(member, (classmethod, staticmethod)) else member
                )
                if inspect.isfunction(func):
                    yield f"{name}.{attr}", func
        elif inspect.isfunction(obj):
            yield name, obj


def _annotated_any(func) -> list[str]:
    # the annotations as written (the package postpones them: strings), so that names
    # imported only for type checkers need not resolve
    return [
        p.name
        for p in inspect.signature(func).parameters.values()
        if p.annotation in ("Any", typing.Any)
    ]


def test_the_walk_over_the_public_api_finds_the_models_and_their_methods():
    names = {name for name, _ in _public_callables()}
    assert {"PlayModel.exponential", "Model.step", "Model.simulate", "fit"} <= names
    assert {"envelopes.Tanh.__init__", "io.read", "metrics.peak_error"} <= names


def test_no_public_parameter_is_annotated_any():
    offenders = []
    for name, func in _public_callables():
        for param in _annotated_any(func):
            if (name, param) not in OPEN_ENDED:
                offenders.append(f"{name}({param})")
    assert not offenders, "annotated Any: " + ", ".join(offenders)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_state_is_a_sopi_state(name):
    m = MODELS[name]()
    for state in (m.zero_state(), m.simulate(noisy_input(50))[1], m.step(None, 0.5)[1]):
        assert isinstance(state, sopi.State)
        assert m.state_from_array(state.to_array()) == state
