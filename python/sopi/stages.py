"""The simple stages of a command path or a measured plant around a hysteresis model:
command limits, offsets and a sensor delay.

A compensator's output goes to an amplifier and a stage. `Limits` is the last stage of
such a path: it clamps every command to the rails [lo, hi] and, optionally, limits its
change per sample, so that no target and no model can drive the stage outside its range.
`Offset` shifts a signal by a constant (a stage's input offset, a sensor's zero), `Delay`
holds it back a number of samples (a sensor that reports late). All are core models: they
stream, save and go into `sopi.series` like every model.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _core, _json
from ._arrays import as_count, as_real, frozen
from ._state import State, _FlatState
from .models import CORE_KINDS, READERS, Model


class LimitsState(_FlatState):
    """State of `Limits`: the previous command (`previous`, None before the first sample)
    and the number of samples clipped so far (`clipped`)."""

    __slots__ = ("_flat_values",)
    _flat_values: np.ndarray

    @property
    def previous(self) -> float | None:
        """The last command, None before the first sample."""
        return float(self._flat_values[0]) if self._flat_values[1] else None

    @property
    def clipped(self) -> int:
        return int(self._flat_values[2])

    def __repr__(self) -> str:
        return f"LimitsState(previous={self.previous!r}, clipped={self.clipped})"


class OffsetState(State):
    """State of `Offset`: empty (the shift has no memory)."""

    __slots__ = ()

    def __init__(self) -> None:
        pass  # nothing to hold

    def _flat(self) -> np.ndarray:
        return np.zeros(0)

    def __reduce__(self) -> tuple[Any, ...]:
        return (OffsetState, ())

    def __repr__(self) -> str:
        return "OffsetState()"


class Limits(Model):
    """Rails and a slew limit on a command: y = clamp(x, lo, hi), and with `slew` the change
    from the previous command is at most `slew` (in input units per sample).

    Before the first sample there is no previous command, so the first sample is only
    clamped to the rails; `state_at(command)` gives a state that ramps from a known
    command. The stream's `.clipped` (and a state's) counts the samples the limits changed.
    Limits have no compensator (a clamped command cannot be recovered)."""

    __slots__ = ()
    _state_type = LimitsState

    def __init__(self, lo: float, hi: float, slew: float | None = None) -> None:
        slew = None if slew is None else as_real(slew, "slew")
        self._set_core(_core.limits_new(as_real(lo, "lo"), as_real(hi, "hi"), slew))

    @property
    def lo(self) -> float:
        return _core.limits_parameters(self._core)[0]

    @property
    def hi(self) -> float:
        return _core.limits_parameters(self._core)[1]

    @property
    def slew(self) -> float | None:
        """The largest change per sample, None when unlimited."""
        return _core.limits_parameters(self._core)[2]

    def state_at(self, command: float) -> LimitsState:
        """A state whose previous command is `command` (clamped to the rails): the next
        samples move from it at most `slew` per sample."""
        return LimitsState._from_flat(
            _core.limits_state_at(self._core, as_real(command, "command"))
        )

    def _state_from_flat(self, flat: np.ndarray) -> LimitsState:
        return LimitsState._from_flat(flat)

    def _params(self) -> dict[str, Any]:
        return {"type": "Limits", "lo": self.lo, "hi": self.hi, "slew": self.slew}

    def __reduce__(self) -> tuple[Any, ...]:
        return (Limits, (self.lo, self.hi, self.slew))

    def __repr__(self) -> str:
        slew = "" if self.slew is None else f", slew={self.slew!r}"
        return f"Limits({self.lo!r}, {self.hi!r}{slew})"


class Offset(Model):
    """A constant shift y = x + c (an input offset, a sensor's zero), as a model for
    command paths; its compensator is `Offset(-c)`."""

    __slots__ = ()
    _state_type = OffsetState

    def __init__(self, c: float) -> None:
        self._set_core(_core.offset_new(as_real(c, "c")))

    @property
    def c(self) -> float:
        return _core.offset_value(self._core)

    def _state_from_flat(self, flat: np.ndarray) -> OffsetState:
        return OffsetState()

    def _params(self) -> dict[str, Any]:
        return {"type": "Offset", "c": self.c}

    def __reduce__(self) -> tuple[Any, ...]:
        return (Offset, (self.c,))

    def __repr__(self) -> str:
        return f"Offset({self.c!r})"


class DelayState(_FlatState):
    """State of `Delay`: the last `k` inputs, oldest first (`line`; zeros initially)."""

    __slots__ = ("_flat_values",)
    _flat_values: np.ndarray

    @property
    def line(self) -> np.ndarray:
        """The inputs still to come out, the next output first."""
        ring, head = self._flat_values[:-1], int(self._flat_values[-1])
        return frozen(np.concatenate([ring[head:], ring[:head]]))

    def __repr__(self) -> str:
        return f"DelayState(line={self.line.tolist()!r})"


class Delay(Model):
    """y[n] = x[n - k]: a sensor that reports the displacement k samples late. The delay
    line starts with zeros. No causal compensator undoes a delay (k > 0): lead the
    trajectory by k samples instead (`fit.compensate` does this for a fit with a lag)."""

    __slots__ = ()
    _state_type = DelayState

    def __init__(self, k: int) -> None:
        self._set_core(_core.delay_new(as_count(k, "k", minimum=0)))

    @property
    def k(self) -> int:
        """The delay in samples."""
        return _core.delay_samples(self._core)

    def _state_from_flat(self, flat: np.ndarray) -> DelayState:
        return DelayState._from_flat(flat)

    def _params(self) -> dict[str, Any]:
        return {"type": "Delay", "k": self.k}

    def __reduce__(self) -> tuple[Any, ...]:
        return (Delay, (self.k,))

    def __repr__(self) -> str:
        return f"Delay({self.k})"


CORE_KINDS.update(limits=Limits._wrap, offset=Offset._wrap, delay=Delay._wrap)
READERS.update(
    Limits=lambda d: Limits(
        _json.number(d, "lo"), _json.number(d, "hi"), _json.optional_number(d, "slew")
    ),
    Offset=lambda d: Offset(_json.number(d, "c")),
    Delay=lambda d: Delay(_json.count(d, "k", 0) if "k" in d else _json.get(d, "k")),
)
