"""The Prandtl-Ishlinskii models: play (POPI), stop (SOPI) and their series composition.

The classes here hold a compiled core model and convert arguments; every recurrence
and formula runs in the Rust core (`sopi._core`).
"""

from __future__ import annotations

import json
import math
import operator
import os
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any, Protocol, Self, overload, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from . import _core, _json
from ._arrays import as_count, as_real, as_real_array, as_signals, as_vector, frozen
from ._core import Model as _CoreModel
from ._state import PlayState, SeriesState, State, StopState
from .errors import LengthMismatchError, NonFiniteError, ParameterError

SCHEMA = "sopi-model"
SCHEMA_VERSION = 1

#: What `simulate` hands back as its final state: one state, or one per channel for a
#: 2-D input.
States = State | tuple[State, ...]


@runtime_checkable
class HysteresisModel(Protocol):
    """What every sopi model offers, as a protocol for type checkers and for code that
    accepts any model (`isinstance(m, sopi.HysteresisModel)`). `Model` is its one
    implementation: every family's class derives from it and runs in the core."""

    def __call__(self, v: ArrayLike) -> np.ndarray: ...

    @overload
    def simulate(self, v: ArrayLike, state: State) -> tuple[np.ndarray, State]: ...
    @overload
    def simulate(
        self, v: ArrayLike, state: Sequence[State]
    ) -> tuple[np.ndarray, tuple[State, ...]]: ...
    @overload
    def simulate(self, v: ArrayLike, state: None = None) -> tuple[np.ndarray, States]: ...

    def stream(self, state: State | None = None) -> Stream: ...

    def step(self, state: State | None, x: float) -> tuple[float, State]: ...

    @overload
    def output(self, state: State | None, x: float) -> float: ...
    @overload
    def output(self, state: State | None, x: ArrayLike) -> float | np.ndarray: ...

    def zero_state(self) -> State: ...

    def state_from_array(self, a: ArrayLike) -> State: ...

    def compensator(self, tol: float = 0.0, max_iter: int = 100) -> Model: ...

    def to_dict(self) -> dict[str, Any]: ...

    def save(self, path: str | os.PathLike[str]) -> None: ...


def _model_list(models: Iterable[Model], what: str) -> tuple[Model, ...]:
    """The models of a Series or Bank, given as one iterable (a list or tuple)."""
    if isinstance(models, Model) or not isinstance(models, Iterable):
        raise TypeError(
            f"{what} takes a list of models, e.g. {what}([a, b]), got {type(models).__name__}"
            + (" (or sopi.series(a, b) for models as arguments)" if what == "Series" else "")
        )
    return tuple(models)


def solver_fields(core: Any) -> dict[str, Any]:
    """A file's "tol" and "max_iter" for a compensator whose core (or whose creep
    lags' hysteresis part) is the solver, where they are not the defaults; else none."""
    options = core.solver_tolerance()
    if options is None or options == (0.0, 100):
        return {}
    return {"tol": options[0], "max_iter": options[1]}


def solver_options(tol: Any, max_iter: Any) -> tuple[float, int]:
    """A compensator's `tol` (a finite float >= 0) and `max_iter` (1 to 2**31 - 1),
    checked for every family, the closed-form ones too (which need neither)."""
    t = as_real(tol, "tol")
    if not math.isfinite(t):
        raise NonFiniteError(f"tol must be finite, got {t}")
    if t < 0:
        raise ParameterError(f"tol must be >= 0, got {t}")
    iterations = as_count(max_iter, "max_iter")
    if iterations > 2**31 - 1:
        raise ParameterError(f"max_iter = {iterations} is too large (at most 2**31 - 1)")
    return t, iterations


class Model:
    """What every model offers: evaluation, explicit state, streaming and JSON I/O."""

    __slots__ = ("_core",)
    _state_type: type = object
    if TYPE_CHECKING:
        # read-only: set once by _set_core (a rate-dependent model computes it)
        @property
        def _core(self) -> _CoreModel: ...

    def __init__(self) -> None:  # pragma: no cover - abstract
        raise TypeError("use PlayModel, StopModel or sopi.series")

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable")

    def _set_core(self, core: _CoreModel) -> None:
        object.__setattr__(self, "_core", core)

    @classmethod
    def _wrap(cls, core: _CoreModel) -> Self:
        """An instance of `cls` around the core model `core`, without `__init__`'s checks
        (the core built and checked it)."""
        obj = cls.__new__(cls)
        obj._set_core(core)
        return obj

    # -- evaluation -------------------------------------------------------------------
    def __call__(self, v: ArrayLike) -> np.ndarray:
        """The output for the input samples `v` from the zero state (every operator
        output 0 and the previous input 0 before the first sample, as in 2.1 and 2.7).

        A 2-D `v` is a block of channels (channels x samples, channels first, e.g. the
        axes of a multi-axis stage): each channel runs from its own zero state, the
        channels in parallel threads without the GIL."""
        a = as_signals(v, "v")
        if a.ndim == 2:
            return self._core.simulate_channels(a)[0]
        y, _ = self._core.simulate(a)
        return y

    @overload
    def simulate(self, v: ArrayLike, state: State) -> tuple[np.ndarray, State]: ...
    @overload
    def simulate(
        self, v: ArrayLike, state: Sequence[State]
    ) -> tuple[np.ndarray, tuple[State, ...]]: ...
    @overload
    def simulate(self, v: ArrayLike, state: None = None) -> tuple[np.ndarray, States]: ...

    def simulate(
        self, v: ArrayLike, state: State | Sequence[State] | None = None
    ) -> tuple[np.ndarray, States]:
        """(y, final state) for the input `v` from `state` (default: the zero state).

        `simulate(v[:k])` followed by `simulate(v[k:], state)` gives exactly `m(v)`.
        For a 2-D `v` (channels x samples) `state` is one state per channel (or None)
        and a tuple of final states comes back.
        """
        a = as_signals(v, "v")
        if a.ndim == 2:
            return self._simulate_channels(a, state)
        y, flat = self._core.simulate(a, self._flat_state(state))
        return y, self._from_raw(flat.tobytes())

    def _simulate_channels(
        self, a: np.ndarray, states: State | Sequence[State] | None
    ) -> tuple[np.ndarray, tuple[State, ...]]:
        flat = None
        if isinstance(states, State):
            raise TypeError(
                f"a 2-D input ({a.shape[0]} channels) takes one state per channel: "
                "state=[s1, s2, ...] (or None)"
            )
        if states is not None:
            states = tuple(states)
            if len(states) != a.shape[0]:
                raise LengthMismatchError(
                    f"length mismatch: {a.shape[0]} channels but {len(states)} states"
                )
            flat = np.stack([self._checked_flat(s) for s in states]) if states else None
        y, out = self._core.simulate_channels(a, flat)
        return y, tuple(self._from_raw(row.tobytes()) for row in out)

    def compensator(self, tol: float = 0.0, max_iter: int = 100) -> Model:
        """A model whose output, fed to this one, reproduces the desired output: the
        family's closed-form inverse where it has one, else the core's solver on the
        one-step map (bracket, then safeguarded regula falsi), refined until the output
        is within `tol` of the target or after `max_iter` steps (`.accuracy` states the
        bound). A series is inverted stage by stage in reverse order. NotInvertibleError
        when the model has none."""
        return _wrap_core(self._core.compensator(*solver_options(tol, max_iter)))

    @property
    def accuracy(self) -> float:
        """As a compensator: the bound on |plant(command) - target| for reachable targets,
        plus rounding (0: exact to rounding)."""
        return float(self._core.accuracy)

    def stream(self, state: State | None = None) -> Stream:
        """A per-sample stream starting from `state` (default: the zero state)."""
        return Stream(self, self._flat_state(state))

    # -- states as values and as vectors ---------------------------------------------
    def zero_state(self) -> State:
        """The state before the first sample (as in 2.1 and 2.7), the one `m(v)` starts from."""
        return self._from_raw(self._core.zero_state().tobytes())

    def state_from_array(self, a: ArrayLike) -> State:
        """The state whose `to_array()` is `a` (a flat float64 vector in the core's layout,
        memory stack included), checked in full: `m.state_from_array(s.to_array())` equals
        `s` bit for bit. For tools that keep state as vectors (python-control, scipy, a
        Kalman filter)."""
        flat = as_vector(a, "state array").copy()
        if len(flat) != self._core.state_len:
            raise LengthMismatchError(
                f"length mismatch: a {type(self).__name__} state has {self._core.state_len} "
                f"values, got {len(flat)}"
            )
        return self._core.state_object(flat.tobytes(), self._lazy_class(), self)

    def step(self, state: State | None, x: float) -> tuple[float, State]:
        """(y, next state) for one input sample `x` from `state` (None: the zero state),
        without side effects: `state` is left as it is. About as cheap as a call into
        the core: the next state is built there, its attributes on first use, and a
        state this model built is not converted again (the core checks it in full)."""
        if type(x) is not float:
            x = as_real(x, "x")
        if getattr(state, "_src", None) is self:  # built by this model: in its layout
            # (never None: None has no _src; no further test on this hot path)
            return self._core.step_state(state._raw, x, type(state), self)  # type: ignore[union-attr]
        cls = _LAZY.get(type(self)) or self._lazy_class()
        return self._core.step_state(self._state_bytes(state), x, cls, self)

    @overload
    def output(self, state: State | None, x: float) -> float: ...
    @overload
    def output(self, state: State | None, x: ArrayLike) -> float | np.ndarray: ...

    def output(self, state: State | None, x: ArrayLike) -> float | np.ndarray:
        """The output for the next input sample `x` from `state` (None: the zero state),
        without advancing: `step(state, x)[0]`, `state` left as it is. An array `x`
        gives an array of outputs of that shape, each from `state` (the one-step map a
        solver or an optimiser evaluates)."""
        own = getattr(state, "_src", None) is self  # (then not None)
        raw = state._raw if own else self._state_bytes(state)  # type: ignore[union-attr]
        if type(x) is float:
            return self._core.output_state(raw, x)
        try:
            a = np.asarray(x)
        except (ValueError, TypeError) as e:
            raise ValueError(f"x must be an array of real numbers: {e}") from None
        if a.ndim == 0:
            return self._core.output_state(raw, as_real(x, "x"))
        a = as_real_array(a, "x")
        return self._core.outputs_state(raw, a.ravel()).reshape(a.shape)

    def _state_bytes(self, state: State | None) -> bytes | None:
        """The core's flat state of `state` as bytes (None for None: the zero state)."""
        return None if state is None else self._checked_flat(state).tobytes()

    def _from_raw(self, raw: bytes) -> State:
        """A state of this model from the bytes of its flat core state (unchecked: the
        core made them)."""
        return _core.lazy_state(_LAZY.get(type(self)) or self._lazy_class(), raw, self)

    def _lazy_class(self) -> type:
        """The state class this model's `_state_from_flat` builds (cached per model class),
        which core-built states are instances of."""
        cls = type(self._state_from_flat(self._core.zero_state()))
        if not issubclass(cls, State):
            raise TypeError(f"{type(self).__name__} states must derive from sopi's State")
        _LAZY[type(self)] = cls
        return cls

    # -- state conversion -------------------------------------------------------------
    def _flat_state(self, state: object) -> np.ndarray | None:
        return None if state is None else self._checked_flat(state)

    def _checked_flat(self, state: object) -> np.ndarray:
        """The core's flat array of a state of this model (TypeError for anything else)."""
        if not isinstance(state, self._state_type):
            raise TypeError(
                f"state must be a {self._state_type.__name__} for a {type(self).__name__}, "
                f"got {type(state).__name__}"
            )
        return self._encode(state)

    def _encode(self, state: Any) -> np.ndarray:
        """The core's flat state."""
        return state._flat()

    def _state_from_flat(self, flat: np.ndarray) -> State:
        raise NotImplementedError

    # -- serialisation ----------------------------------------------------------------
    def _params(self) -> dict[str, Any]:
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict with a versioned schema; `sopi.from_dict` reads it back."""
        return {"schema": SCHEMA, "version": SCHEMA_VERSION, **self._params()}

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model as JSON; floats are written so they read back bit for bit."""
        with open(path, "w", encoding="utf-8") as f:
            json.dump(self.to_dict(), f, indent=1)
            f.write("\n")

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and self._params() == other._params()

    def __hash__(self) -> int:
        return hash(json.dumps(self._params()))


#: The state class of each model class (`Model._lazy_class`).
_LAZY: dict[type, type] = {}


class _OperatorModel(Model):
    """Shared by the play and stop models: thresholds, weights and a linear term q."""

    __slots__ = ("_thresholds", "_weights", "_q")
    _thresholds: np.ndarray
    _weights: np.ndarray
    _q: float

    def _set_core(self, core: _CoreModel) -> None:
        super()._set_core(core)
        object.__setattr__(self, "_thresholds", frozen(core.thresholds()))
        object.__setattr__(self, "_weights", frozen(core.weights()))
        object.__setattr__(self, "_q", core.q())

    @property
    def thresholds(self) -> np.ndarray:
        """The operator thresholds (read-only)."""
        return self._thresholds

    @property
    def weights(self) -> np.ndarray:
        """The operator weights, the density at each threshold (read-only)."""
        return self._weights

    @property
    def q(self) -> float:
        """The linear term."""
        return self._q

    @property
    def n(self) -> int:
        """The number of operators."""
        return len(self._thresholds)

    def _encode(self, state: Any) -> np.ndarray:
        # A state without the memory stack that models with many operators keep (one
        # built by hand) gets an empty stack, rebuilt from z on first use.
        flat = state._flat()
        if state._memory is None and len(state._z) == self.n:
            missing = self._core.state_len - len(flat)
            if missing > 0:
                flat = np.concatenate([flat, np.zeros(missing)])
        return flat

    def operators(self, v: ArrayLike, state: State | None = None) -> np.ndarray:
        """Each operator's output, shape (len(v), n), from `state` (default: zero)."""
        out, _ = self._core.operators(as_vector(v, "v"), self._flat_state(state))
        return out

    def initial_loading(self, x: ArrayLike) -> np.ndarray:
        """The initial loading curve (shape function, 2.18-2.25): the output when the
        input rises monotonically from 0 to x >= 0 from the zero state. Odd in x, so a
        negative x gives the curve of an input falling from 0."""
        a = as_real_array(x, "x")
        return self._core.initial_loading(a.ravel()).reshape(a.shape)

    def loading_shape(self) -> str:
        """The shape of the initial loading curve (2.18-2.27): "convex", "concave",
        "linear" or "neither". Its slope changes by p_j at r_j for a play model (2.26) and
        by -g_j at s_j for a stop model (2.22): a POPI with a positive density is convex
        (counterclockwise loops), a SOPI with a positive density concave (clockwise)."""
        kinks = self._weights if isinstance(self, PlayModel) else -self._weights
        kinks = kinks[self._thresholds > 0]
        if np.all(kinks == 0):
            return "linear"
        if np.all(kinks >= 0):
            return "convex"
        if np.all(kinks <= 0):
            return "concave"
        return "neither"

    def _params(self) -> dict[str, Any]:
        return {
            "type": type(self).__name__,
            "thresholds": [float(x) for x in self._thresholds],
            "weights": [float(x) for x in self._weights],
            "q": float(self._q),
        }

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (np.array(self._thresholds), np.array(self._weights), self._q))

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(thresholds={self._thresholds.tolist()!r}, "
            f"weights={self._weights.tolist()!r}, q={self._q!r})"
        )


class PlayModel(_OperatorModel):
    """The play operator-based Prandtl-Ishlinskii (POPI) model (2.4, 2.5)

        y = q v + sum_j p_j F_{r_j}[v],

    the usual description of a piezo stage: counterclockwise loops, convex initial
    loading. Thresholds r_j: finite, strictly increasing, >= 0 (r = 0 is a linear
    term). Weights p_j: finite, any sign (inverses have negative weights).
    """

    __slots__ = ()
    _state_type = PlayState

    def __init__(self, thresholds: ArrayLike, weights: ArrayLike, q: float = 0.0) -> None:
        core = _core.Model.new_play(
            as_vector(thresholds, "thresholds"), as_vector(weights, "weights"), as_real(q, "q")
        )
        self._set_core(core)

    @classmethod
    def exponential(cls, sigma: float, alpha: float, beta: float, q: float, n: int) -> PlayModel:
        """The paper's parametrisation (3.1, 3.2): r_j = sigma j, p_j = alpha exp(-beta r_j),
        j = 1..n, with linear term q (Table 3.2: sigma 3.548, alpha 0.097, beta 0.034,
        q 0.650, n 10)."""
        core = _core.Model.play_exponential(
            as_real(sigma, "sigma"),
            as_real(alpha, "alpha"),
            as_real(beta, "beta"),
            as_real(q, "q"),
            as_count(n, "n"),
        )
        return cls._wrap(core)

    def _state_from_flat(self, flat: np.ndarray) -> PlayState:
        return PlayState._from_flat(flat, self.n)

    def inverse(self) -> PlayModel:
        """The exact inverse (Krejci-Kuhnen, 4.10-4.14), itself a play model with
        thresholds h_j = q r_j + sum_{i<j} p_i (r_j - r_i), weights
        p'_j = -p_j / ((q + sum_{i<=j} p_i)(q + sum_{i<j} p_i)) and linear term 1/q.

        Raises ValueError when no inverse exists: q <= 0 or a partial sum
        q + p_1 + ... + p_j <= 0 (an operator with r = 0 counts as part of q)."""
        return PlayModel._wrap(self._core.inverse())

    def compensator(self, tol: float = 0.0, max_iter: int = 100) -> StopModel:
        """The exact inverse in stop form: a linear term 1/(q + sum_j p_j) plus stop
        operators with thresholds h_j and weights -p'_j (4.10-4.14 with F = v - E, 2.17).
        `sopi.series(plant.compensator(), plant)(v)` equals v to rounding (closed form:
        `tol` and `max_iter` do not apply)."""
        solver_options(tol, max_iter)  # checked, though the closed form needs neither
        return StopModel._wrap(self._core.compensator())

    def as_stop(self) -> StopModel:
        """The same input-output map as a stop model, through F_r = v - E_r (2.17)."""
        return StopModel._wrap(self._core.as_stop())


class StopModel(_OperatorModel):
    """The stop operator-based Prandtl-Ishlinskii (SOPI) model (2.10, 2.11)

        y = q v + sum_j g_j E_{s_j}[v],

    clockwise loops and concave initial loading: a feedforward compensator for a POPI
    plant. Thresholds s_j: finite, strictly increasing, > 0. Weights: finite, any sign.
    """

    __slots__ = ()
    _state_type = StopState

    def __init__(self, thresholds: ArrayLike, weights: ArrayLike, q: float = 0.0) -> None:
        core = _core.Model.new_stop(
            as_vector(thresholds, "thresholds"), as_vector(weights, "weights"), as_real(q, "q")
        )
        self._set_core(core)

    @classmethod
    def exponential(
        cls, sigma: float, alpha: float, beta: float, n: int, q: float = 0.0
    ) -> StopModel:
        """The paper's SOPI parametrisation (4.5): s_j = sigma j, g_j = alpha exp(-beta s_j),
        j = 1..n, plus an optional linear term q (Table 4.1: sigma 9.8722, alpha 0.1683,
        beta 0.0058, n 10)."""
        core = _core.Model.stop_exponential(
            as_real(sigma, "sigma"),
            as_real(alpha, "alpha"),
            as_real(beta, "beta"),
            as_count(n, "n"),
            as_real(q, "q"),
        )
        return cls._wrap(core)

    def _state_from_flat(self, flat: np.ndarray) -> StopState:
        return StopState._from_flat(flat, self.n)

    def as_play(self) -> PlayModel:
        """The same input-output map as a play model, through E_s = v - F_s (2.17)."""
        return PlayModel._wrap(self._core.as_play())


class Series(Model):
    """Models in series: the first acts first, its output drives the next (like
    `control.series`). Runs sample-interleaved in the core, storing no intermediate
    signal. Nested series are flattened. Build one with `sopi.series(first, second, ...)`.
    """

    __slots__ = ("_models",)
    _state_type = SeriesState
    _models: tuple[Model, ...]

    def __init__(self, models: Iterable[Model]) -> None:
        models = _model_list(models, "Series")
        if not models:
            raise ValueError("a series needs at least one model")
        self._set_core(_core.Model.new_series([_core_of(m, "series") for m in models]))
        stages = tuple(_wrap_core(c) for c in self._core.stages())
        object.__setattr__(self, "_models", stages)

    @property
    def models(self) -> tuple[Model, ...]:
        """The models of the series, first-acting first (nested series flattened)."""
        return self._models

    def _encode(self, state: SeriesState) -> np.ndarray:
        if len(state.states) != len(self._models):
            raise LengthMismatchError(
                f"length mismatch: the series has {len(self._models)} models but the state "
                f"holds {len(state.states)} states"
            )
        parts = [m._checked_flat(s) for m, s in zip(self._models, state.states, strict=True)]
        return np.concatenate(parts) if parts else np.zeros(0)

    def _state_from_flat(self, flat: np.ndarray) -> SeriesState:
        states = []
        start = 0
        for m in self._models:
            stop = start + m._core.state_len
            states.append(m._state_from_flat(flat[start:stop].copy()))
            start = stop
        return SeriesState(states)

    @classmethod
    def _wrap(cls, core: _CoreModel) -> Self:
        obj = super()._wrap(core)
        object.__setattr__(obj, "_models", tuple(_wrap_core(c) for c in core.stages()))
        return obj

    def _params(self) -> dict[str, Any]:
        return {"type": "Series", "models": [m._params() for m in self._models]}

    def __reduce__(self) -> tuple[Any, ...]:
        return (Series, (self._models,))

    def __repr__(self) -> str:
        return f"series({', '.join(repr(m) for m in self._models)})"


class Bank:
    """Models, one per channel: `bank(v)` runs `models[c]` on row c of `v` (channels x
    samples, channels first), in parallel threads without the GIL. For the same model on
    every channel, call the model itself with a 2-D input."""

    __slots__ = ("_models", "_core")

    def __init__(self, models: Iterable[Model]) -> None:
        models = _model_list(models, "Bank")
        if not models:
            raise ValueError("a bank needs at least one model")
        self._models = models
        self._core = _core.Bank([_core_of(m, "a bank") for m in models])

    @property
    def models(self) -> tuple[Model, ...]:
        return self._models

    def __len__(self) -> int:
        return len(self._models)

    def __call__(self, v: ArrayLike) -> np.ndarray:
        """Outputs (channels x samples) from the zero states."""
        return self.simulate(v)[0]

    def simulate(
        self, v: ArrayLike, states: Sequence[State] | None = None
    ) -> tuple[np.ndarray, tuple[State, ...]]:
        """(outputs, final states) from `states` (one per model; default: zero)."""
        a = as_signals(v, "v")
        if a.ndim != 2 or a.shape[0] != len(self._models):
            raise ValueError(
                f"v must be {len(self._models)} x samples (one row per model), got shape {a.shape}"
            )
        if states is None:
            flat = self._core.zero_states()
        else:
            states = tuple(states)
            if len(states) != len(self._models):
                raise LengthMismatchError(
                    f"length mismatch: {len(self._models)} models but {len(states)} states"
                )
            flat = [m._checked_flat(s) for m, s in zip(self._models, states, strict=True)]
        y, out = self._core.simulate(a, flat)
        return y, tuple(m._state_from_flat(f) for m, f in zip(self._models, out, strict=True))


def _core_of(m: object, what: str) -> _CoreModel:
    """The core model behind `m`; TypeError for anything that is not a sopi model (every
    family runs in the core, so a model without one is a subclass that never built it)."""
    core = getattr(m, "_core", None) if isinstance(m, Model) else None
    if core is None:
        raise TypeError(
            f"{what} takes sopi models (every family, and their compensators), got "
            f"{type(m).__name__}: a subclass of sopi.Model must build its core model"
        )
    return core


# Python classes of the core's model kinds, and readers of `to_dict` output by type
# name; model families in their own modules register here.
CORE_KINDS: dict[str, Any] = {}
READERS: dict[str, Any] = {}


def _wrap_core(core: _CoreModel) -> Any:
    return CORE_KINDS[core.kind](core)


def series(*models: Model) -> Series:
    """The series composition of `models`, the first acting first:
    `series(comp, plant)(v) == plant(comp(v))`."""
    return Series(models)


class Stream:
    """A model with its own state, advanced sample by sample (real-time loops) or block by
    block. Agrees with `model(v)` sample for sample. Get one from `model.stream()`."""

    __slots__ = ("_model", "_core", "_start")

    def __init__(self, model: Model, state: np.ndarray | None = None) -> None:
        self._model = model
        self._core = model._core.stream(state)
        self._core.bind(_LAZY.get(type(model)) or model._lazy_class(), model)
        self._start = self._core.get_state()

    def step(self, x: float) -> float:
        """One input sample in, one output sample out. A NaN/inf sample raises
        NonFiniteError and leaves the state untouched; an output that overflows (its exact
        value beyond the doubles) raises NonFiniteError with the state advanced."""
        return self._core.step(x)  # (the core checks x as Model.step does, naming it)

    def process(self, block: ArrayLike) -> np.ndarray:
        """A block of input samples; checked in full before any is applied. An output that
        overflows raises NonFiniteError naming the first such sample, with the state
        advanced over the whole block."""
        return self._core.process(as_vector(block, "block"))

    def _set_state(self, state: State) -> None:
        if getattr(state, "_src", None) is self._model:
            self._core.set_state_bytes(state._raw)
        else:
            self._core.set_state(self._model._checked_flat(state))

    # The getter is the core's, with no Python frame: it builds the state object there.
    state = property(
        operator.attrgetter("_core.current"),
        _set_state,
        doc="""The current state (immutable), usable with `model.simulate(v, state)`;
        assign a state of the stream's model to continue from it (checked in full: a
        state of another model, of the wrong length or inconsistent is refused).""",
    )

    @property
    def clipped(self) -> int:
        """Samples clipped so far by the command limits (`sopi.Limits`) in the stream's
        model (0 for a model without limits); `reset()` and setting the state restore the
        count with the state."""
        return self._core.clipped

    @property
    def model(self) -> Model:
        return self._model

    def reset(self) -> None:
        """Return to the state the stream started from."""
        self._core.set_state(self._start)


def from_dict(d: dict[str, Any]) -> Model:
    """A model from `Model.to_dict()` output (schema "sopi-model", version 1). TypeError
    or ValueError naming the field for anything else (a boolean or a string where a
    number belongs, a number too large for a float, a missing field)."""
    if not isinstance(d, dict):
        raise TypeError(f"expected a dict, got {type(d).__name__}")
    if d.get("schema") != SCHEMA:
        raise ValueError(f"not a sopi model: schema is {d.get('schema')!r}, expected {SCHEMA!r}")
    version = d.get("version")
    if type(version) is not int or version != SCHEMA_VERSION:  # not true, which == 1
        raise ValueError(
            f"unsupported sopi model version {version!r} (this sopi reads version {SCHEMA_VERSION})"
        )
    try:
        return _from_params(d)
    except RecursionError:
        raise ValueError("the model is nested too deeply") from None


def _from_params(d: Any) -> Model:
    if not isinstance(d, dict):
        raise TypeError(f"a model must be an object, got {_json.describe(d)}")
    kind = d.get("type")
    reader = READERS.get(kind) if isinstance(kind, str) else None
    if reader is None:
        raise ValueError(f"unknown model type {kind!r}")
    try:
        return reader(d)
    except KeyError as e:
        raise ValueError(f"model dict of type {kind!r} lacks the field {e.args[0]!r}") from None


def _read_operators(d: dict[str, Any]) -> Model:
    cls = PlayModel if d["type"] == "PlayModel" else StopModel
    return cls(_json.vector(d, "thresholds"), _json.vector(d, "weights"), _json.number(d, "q"))


def _read_series(d: dict[str, Any]) -> Model:
    models = _json.items(d, "models")
    return Series([_json.within(f"models[{i}]", _from_params, m) for i, m in enumerate(models)])


CORE_KINDS.update(play=PlayModel._wrap, stop=StopModel._wrap, series=Series._wrap)
READERS.update(PlayModel=_read_operators, StopModel=_read_operators, Series=_read_series)
