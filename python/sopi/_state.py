"""Immutable, picklable model states.

A state is what a model remembers between samples; passing the final state of one
`simulate` call to the next continues the signal exactly (like `zi`/`zf` of
`scipy.signal.lfilter`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import _core
from ._arrays import as_real, as_vector, frozen
from .errors import NonFiniteError


class State:
    """The base of every model's state (`PlayState`, `StopState`, ...): what a model
    remembers between samples, immutable and picklable, with `to_array()` for tools that
    keep state as vectors. Annotate with it where any model's state will do."""

    # A state a model builds from the core (step, simulate, a stream's state) holds the
    # core's flat layout as immutable bytes (`_raw`) and that model (`_src`), set in
    # Rust (rust/sopi-py/src/state.rs); its family's attributes are built from them on
    # first use (`__getattr__`), so a step from Python builds no numpy arrays.
    __slots__ = ("_raw", "_src")

    def __init__(self, *args: object, **kwargs: object) -> None:
        # a state without its values would fail on first use: only classes with values
        # to give (PlayState(z), ...) take them directly
        raise TypeError(
            f"a {type(self).__name__} comes from its model: m.zero_state(), m.step(...), "
            "m.simulate(...) or m.state_from_array(a)"
        )

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable")

    def __getattr__(self, name: str) -> Any:
        # only reached for a slot not yet filled: unpack a core-built state, once
        if name in ("_raw", "_src") or name.startswith("__"):
            raise AttributeError(name)
        try:
            raw, src = self._raw, self._src
        except AttributeError:
            raise AttributeError(
                f"{type(self).__name__!r} object has no attribute {name!r}"
            ) from None
        if not _unpack(self, raw, src):
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return object.__getattribute__(self, name)

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable")

    def _flat(self) -> np.ndarray:  # the core's layout
        raise NotImplementedError

    @property
    def clipped(self) -> int:
        """Samples clipped so far by the command limits (`sopi.Limits`) in the model this
        state belongs to; 0 for models without limits."""
        return 0

    def to_array(self) -> np.ndarray:
        """The state as a flat float64 vector in the core's layout (a new, writable copy);
        `model.state_from_array(a)` gives the state back bit for bit."""
        return np.array(self._flat(), dtype=np.float64)

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and np.array_equal(
            self._flat(),
            other._flat(),
        )

    def __hash__(self) -> int:
        return hash((type(self).__name__, self._flat().tobytes()))


class PlayState(State):
    """State of a play model: `z`, each play operator's output after the last sample
    (2.1). The zero state, before any sample, has z = 0."""

    __slots__ = ("_z", "_memory")
    _z: np.ndarray
    _memory: np.ndarray | None

    def __init__(self, z: ArrayLike) -> None:
        object.__setattr__(self, "_z", frozen(as_vector(z, "z").copy()))
        object.__setattr__(self, "_memory", None)

    @property
    def z(self) -> np.ndarray:
        return self._z

    def _flat(self) -> np.ndarray:
        return self._z if self._memory is None else np.concatenate([self._z, self._memory])

    @classmethod
    def _from_flat(cls, flat: np.ndarray, n: int | None = None) -> PlayState:
        # Models with many operators append their memory stack after z (see
        # rust/sopi-core/src/stack/); it makes continued runs bit-identical.
        n = len(flat) if n is None else n
        obj = cls.__new__(cls)
        object.__setattr__(obj, "_z", frozen(flat[:n].copy()))
        object.__setattr__(obj, "_memory", frozen(flat[n:].copy()) if len(flat) > n else None)
        return obj

    def __reduce__(self) -> tuple[Any, ...]:
        return (PlayState._from_flat, (self._flat().copy(), len(self._z)))

    def __repr__(self) -> str:
        return f"PlayState(z={self._z.tolist()!r})"


class StopState(State):
    """State of a stop model: `w`, each stop operator's output after the last sample, and
    `v_prev`, that sample (2.7). The zero state has w = 0 and v_prev = 0.

    Internally the state keeps the companion play outputs z = v_prev - w (2.15): the core
    evaluates the stop operator as E_s = v - F_s, which does not drift over long streams.
    """

    __slots__ = ("_z", "_v_prev", "_memory")
    _z: np.ndarray
    _v_prev: float
    _memory: np.ndarray | None

    def __init__(self, w: ArrayLike, v_prev: float = 0.0) -> None:
        w = as_vector(w, "w")
        v_prev = as_real(v_prev, "v_prev")
        object.__setattr__(self, "_z", frozen(v_prev - w))
        object.__setattr__(self, "_v_prev", v_prev)
        object.__setattr__(self, "_memory", None)

    @property
    def w(self) -> np.ndarray:
        return frozen(self._v_prev - self._z)

    @property
    def v_prev(self) -> float:
        return self._v_prev

    def _flat(self) -> np.ndarray:
        parts = [self._z, np.array([self._v_prev])]
        return np.concatenate(parts if self._memory is None else [*parts, self._memory])

    @classmethod
    def _from_flat(cls, flat: np.ndarray, n: int | None = None) -> StopState:
        n = len(flat) - 1 if n is None else n
        obj = cls.__new__(cls)
        object.__setattr__(obj, "_z", frozen(flat[:n].copy()))
        object.__setattr__(obj, "_v_prev", float(flat[n]))
        memory = frozen(flat[n + 1 :].copy()) if len(flat) > n + 1 else None
        object.__setattr__(obj, "_memory", memory)
        return obj

    def __reduce__(self) -> tuple[Any, ...]:
        return (StopState._from_flat, (self._flat().copy(), len(self._z)))

    def __repr__(self) -> str:
        return f"StopState(w={self.w.tolist()!r}, v_prev={self._v_prev!r})"


class SeriesState(State):
    """State of a series: `states`, one state per model, first-acting first."""

    __slots__ = ("_states",)
    _states: tuple[State, ...]

    def __init__(self, states: Iterable[State]) -> None:
        states = tuple(states)
        for s in states:
            if not isinstance(s, State):
                raise TypeError(f"a SeriesState holds model states, got {type(s).__name__}")
        object.__setattr__(self, "_states", states)

    @property
    def states(self) -> tuple[State, ...]:
        return self._states

    @property
    def clipped(self) -> int:
        return sum(s.clipped for s in self._states)

    def _flat(self) -> np.ndarray:
        if not self._states:
            return np.zeros(0)
        return np.concatenate([s._flat() for s in self._states])

    def __reduce__(self) -> tuple[Any, ...]:
        return (SeriesState, (self._states,))

    def __repr__(self) -> str:
        return f"SeriesState(states={self._states!r})"


class _FlatState(State):
    """A state that keeps the core's flat values themselves (read-only); its family's
    attributes are views of them or numbers read from them."""

    __slots__ = ("_flat_values",)
    _flat_values: np.ndarray

    @classmethod
    def _from_flat(cls, flat: np.ndarray) -> Any:
        obj = cls.__new__(cls)
        object.__setattr__(obj, "_flat_values", frozen(np.array(flat, dtype=np.float64)))
        return obj

    def _flat(self) -> np.ndarray:
        return self._flat_values

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self)._from_flat, (self._flat_values.copy(),))


class _PlayMemoryState(_FlatState):
    """A state of play outputs `z` and the previous input `v_prev`, laid out by the core as
    [z..., v_prev] (the KP and rate-dependent families)."""

    __slots__ = ()

    def __init__(self, z: ArrayLike, v_prev: float = 0.0) -> None:
        z = as_vector(z, "z")
        flat = np.append(z, as_real(v_prev, "v_prev"))
        bad = np.flatnonzero(~np.isfinite(flat))
        if bad.size:
            what = "v_prev" if bad[0] == len(z) else f"z[{bad[0]}]"
            raise NonFiniteError(f"{what} must be finite, got {flat[bad[0]]}")
        object.__setattr__(self, "_flat_values", frozen(flat))

    @property
    def z(self) -> np.ndarray:
        """The play outputs after the last sample (a read-only view)."""
        return self._flat_values[:-1]

    @property
    def v_prev(self) -> float:
        """The last input."""
        return float(self._flat_values[-1])

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.z.copy(), self.v_prev))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(z={self.z.tolist()!r}, v_prev={self.v_prev!r})"


_SLOTS: dict[type, tuple[str, ...]] = {}


def _slots(cls: type) -> tuple[str, ...]:
    """The slots of a state class below `State` (its family's attributes)."""
    names = _SLOTS.get(cls)
    if names is None:
        found: list[str] = []
        for c in cls.__mro__:
            if c is State:
                break
            slots = c.__dict__.get("__slots__", ())
            found.extend((slots,) if isinstance(slots, str) else slots)
        names = _SLOTS[cls] = tuple(found)
    return names


def _unpack(state: State, raw: bytes, src: Any) -> bool:
    """Fill the family's attributes of a core-built state from its bytes, through the
    family's own constructor; False when they were filled already."""
    names = _slots(type(state))
    missing = False
    for name in names:
        try:
            object.__getattribute__(state, name)
        except AttributeError:
            missing = True
            break
    if not missing:
        return False
    full = src._state_from_flat(np.frombuffer(raw).copy())
    if type(full) is not type(state):  # pragma: no cover - a family's wiring error
        raise TypeError(
            f"{type(src).__name__} builds {type(full).__name__} states, not {type(state).__name__}"
        )
    for name in names:
        try:
            value = object.__getattribute__(full, name)
        except AttributeError:
            continue
        object.__setattr__(state, name, value)
    return True


_core.register_state_base(State)
