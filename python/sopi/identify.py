"""Identification: a POPI plant from measured data (3.1-3.3), a SOPI compensator from a
known plant (4.4, 4.5), and the relations between the two (4.6-4.9).

The operator matrices and every model evaluation run in the Rust core; the solvers are
scipy's (`lsq_linear` for the constrained linear fits, `least_squares` for the nonlinear
ones).
"""

from __future__ import annotations

import json
import math
import os
import sys
import warnings
from dataclasses import dataclass
from types import FrameType
from typing import TYPE_CHECKING, Any, Generic, Literal, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from . import _json, metrics
from ._arrays import LARGEST_SAMPLE, MAX_COUNT, as_count, as_flag, as_rate, as_real, as_vector
from ._family import Family, operator_unknowns, unit_scales
from ._state import SeriesState, State
from .errors import (
    IdentificationError,
    IdentificationWarning,
    LengthMismatchError,
    MissingSampleRateError,
    NonFiniteError,
    ParameterError,
    RangeWarning,
)
from .lag import MAX_LAG, delayed, estimate_lag, led, turning_points
from .models import SCHEMA_VERSION, Model, PlayModel, Series, StopModel, from_dict, series
from .stages import Delay, Limits, Offset

#: The command limits of `Fit.compensator`: "fitted" (the fitted input range, widened),
#: rails (lo, hi), or None.
Rails = Literal["fitted"] | tuple[float, float] | None

FIT_SCHEMA = "sopi-fit"
#: The fitted ranges are widened by this fraction of their span for the default command
#: limits and the range warning.
RANGE_MARGIN = 0.05
# rails of a slew-only limit: the largest finite doubles
_HUGE = float(np.finfo(np.float64).max)


# -- data checks ------------------------------------------------------------------------
def _finite(x: np.ndarray, name: str) -> None:
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise NonFiniteError(f"{name} must be finite, but sample {bad[0]} is {x[bad[0]]}")


def _measurement(v: Any, y: Any, warmup: Any, unknowns: int) -> tuple[np.ndarray, np.ndarray, int]:
    v, y = as_vector(v, "v"), as_vector(y, "y")
    if len(v) != len(y):
        raise LengthMismatchError(f"length mismatch: v has {len(v)} samples, y has {len(y)}")
    _finite(v, "v")
    _finite(y, "y")
    warmup = as_count(warmup, "warmup", minimum=0)
    used = len(v) - warmup
    if warmup >= len(v):
        raise ValueError(
            f"the warmup of {warmup} samples leaves none of the {len(v)} to fit: it must be "
            f"shorter than the record (by at least {unknowns + 2} samples for this fit)"
        )
    if used < unknowns + 2:
        raise ValueError(
            f"too few samples: {used} after a warmup of {warmup}, but the fit has "
            f"{unknowns} unknowns (need at least {unknowns + 2})"
        )
    if np.ptp(v) == 0:
        raise IdentificationError("v is constant: a constant input excites no hysteresis")
    for name, x in (("v", v), ("y", y)):
        _within_range(x, name)
    _determinable(v[warmup:], y[warmup:])
    return v, y, warmup


#: The least largest sample magnitude the fits take (LARGEST_SAMPLE the largest): squares
#: of samples below it underflow.
SMALLEST_SCALE = 1e-150


def _within_range(x: np.ndarray, name: str) -> None:
    top = float(np.max(np.abs(x), initial=0.0))
    if top > LARGEST_SAMPLE:
        raise ParameterError(
            f"{name} holds samples of {top:.3g}: the fits square their data, which overflows "
            f"beyond {LARGEST_SAMPLE:.0e}; rescale it (to V, um, ...)"
        )
    if 0 < top < SMALLEST_SCALE:
        raise ParameterError(
            f"{name} is at most {top:.3g} in magnitude: the fits square their data, which "
            f"underflows below {SMALLEST_SCALE:.0e}; rescale it (to V, um, ...)"
        )


def _input_offset(input_offset: Any, v: np.ndarray) -> float:
    """Where the operators start: `input_offset` (finite), default the first sample; the
    input relative to it must stay within the fits' range too."""
    if input_offset is None:
        return float(v[0])
    x0 = as_real(input_offset, "input_offset")
    if not np.isfinite(x0):
        raise NonFiniteError(f"input_offset must be finite, got {x0}")
    with np.errstate(over="ignore"):
        _within_range(v - x0, "v - input_offset")
    return x0


#: Below this correlation between input and output, the output does not follow the input.
MIN_CORRELATION = 0.3
#: An input whose span is below this fraction of its size barely moves.
MIN_RELATIVE_SPAN = 1e-6


def _determinable(v: np.ndarray, y: np.ndarray) -> None:
    """IdentificationError when the measurement cannot determine a hysteresis model: a
    constant output (a stuck sensor), an input that barely moves, an output that does not
    follow the input (a sensor reading only noise) or falls as it rises (sign-inverted
    wiring). Every hysteresis model sopi fits is monotone, rising with its input, so its
    output correlates strongly and positively with the input: a piezo loop's about 0.99."""
    span_v, span_y = float(np.ptp(v)), float(np.ptp(y))
    if span_y == 0:
        raise IdentificationError(
            f"y is constant ({y[0]:g}) while v moves: a stuck or disconnected sensor?"
        )
    if span_v <= MIN_RELATIVE_SPAN * float(np.max(np.abs(v))):
        raise IdentificationError(
            f"v barely moves (span {span_v:.3g} at a level of {float(np.max(np.abs(v))):.3g}): "
            "the data cannot determine a model over the range it will be used on"
        )
    # each over its largest deviation first: squares of samples near 1e200 (or 1e-200)
    # overflow (or underflow), and a NaN correlation would pass both tests below
    dv, dy = v - np.mean(v), y - np.mean(y)
    dv, dy = dv / np.max(np.abs(dv)), dy / np.max(np.abs(dy))
    corr = float(np.dot(dv, dy) / (np.linalg.norm(dv) * np.linalg.norm(dy)))
    if not np.isfinite(corr):
        raise IdentificationError(f"the correlation of y with v cannot be computed ({corr})")
    if corr <= -MIN_CORRELATION:
        raise IdentificationError(
            f"y falls as v rises (correlation {corr:.2f}): sign-inverted wiring or sensor? "
            "The models rise with their input; negate y (or v) to fit"
        )
    if corr < MIN_CORRELATION:
        raise IdentificationError(
            f"y does not follow v (correlation {corr:.2f}, below {MIN_CORRELATION}): a sensor "
            "reading only noise, or the wrong columns?"
        )


def _warmup(warmup: Any, warmup_s: Any, fs: Any) -> Any:
    """The warmup in samples, from `warmup` (samples) or `warmup_s` (seconds, needs fs)."""
    if warmup_s is None:
        return warmup
    if warmup:
        raise ValueError("give the warmup in samples (warmup=) or in seconds (warmup_s=), not both")
    if fs is None:
        raise MissingSampleRateError("warmup_s= needs the sample rate: pass fs= (Hz)")
    seconds, rate = as_real(warmup_s, "warmup_s"), as_rate(fs)
    if not (math.isfinite(seconds) and seconds >= 0):
        raise ParameterError(f"warmup_s must be a finite number of seconds >= 0, got {warmup_s}")
    samples = seconds * rate
    if samples > MAX_COUNT:
        raise ParameterError(f"warmup_s = {warmup_s} s at {fs} Hz is more samples than a record")
    return int(round(samples))


def _lag(lag: Any, v: np.ndarray, y: np.ndarray, warmup: int) -> int:
    """The lag in samples: given, or estimated from the record ("auto", see `sopi.lag`)."""
    if isinstance(lag, str):
        if lag != "auto":
            raise ValueError(f"lag must be a number of samples or 'auto', got {lag!r}")
        # a short record: lags below half of it, as a given lag must be
        return estimate_lag(v, y, max_lag=min(MAX_LAG, len(v) // 2), warmup=warmup)
    k = as_count(lag, "lag", minimum=0)
    if k >= len(v) // 2:
        raise ValueError(f"lag = {k} samples leaves too little of a {len(v)}-sample record")
    return k


def _seen_range(x: np.ndarray) -> tuple[float, float]:
    return float(np.min(x)), float(np.max(x))


# -- the result ---------------------------------------------------------------------------
# the model's type: any sopi model; fit_play gives a PlayModel, fit_compensator a StopModel
M = TypeVar("M", bound=Model, covariant=True)


class _OffsetModel(Generic[M]):
    """What a fitted model with offsets offers, whether fresh (`Fit`) or read back
    (`LoadedFit`): both carry `model`, `input_offset`, `output_offset`, `kind` and the
    error figures."""

    model: M
    input_offset: float
    output_offset: float
    kind: str
    if TYPE_CHECKING:
        # a Fit computes them, a LoadedFit stores them

        @property
        def peak_percent_error(self) -> float: ...
        @property
        def norm_percent_error(self) -> float: ...

    fs: float | None
    input_range: tuple[float, float] | None
    output_range: tuple[float, float] | None
    lag: int

    def _rate(self) -> dict[str, Any]:
        # rate-dependent models take the sample rate the fit was made at
        return {} if self.fs is None else {"fs": self.fs}

    def predict(self, v: ArrayLike, state: State | None = None) -> np.ndarray:
        """output_offset + model(v - input_offset), the input delayed by `lag` samples, from
        the zero state or from `state`, a state of `plant()` (`plant().simulate(v, state)`
        also returns the final state): `predict(v)[k]` predicts the measured y[k]."""
        return self.plant().simulate(as_vector(v, "v"), state)[0]

    def plant(self) -> Series:
        """The fitted plant as one streamable model, measured units in and out:
        `series(Offset(-input_offset), Delay(lag), model, Offset(output_offset))` (stages
        that do nothing left out). Simulate it, stream it per sample, save it, or put it
        after `compensator()` in `sopi.series` to simulate the compensated stage."""
        stages: list[Model] = []
        if self.input_offset != 0.0:
            stages.append(Offset(-self.input_offset))
        if self.lag:
            stages.append(Delay(self.lag))
        stages.append(self._plant_model())
        if self.output_offset != 0.0:
            stages.append(Offset(self.output_offset))
        return series(*stages)

    def _plant_model(self) -> Model:
        # a rate-dependent model fitted at fs runs at fs inside a command path
        if self.fs is not None and getattr(self.model, "fs", 0.0) is None:
            return self.model.at(self.fs)  # type: ignore[attr-defined]
        return self.model

    def _warn_outside(
        self, target: np.ndarray, stacklevel: int = 2, which: Literal["output", "input"] = "output"
    ) -> None:
        """`RangeWarning` when targets leave the output range the fit saw (widened by
        `RANGE_MARGIN` of its span: beyond it the model is extrapolated), or with
        which="input" when an input history (`after`) leaves the input range; nothing when
        the fit does not know that range. `stacklevel` as the caller's own (2: its
        caller)."""
        seen = self.output_range if which == "output" else self.input_range
        if seen is None or not len(target):
            return
        lo, hi = self._fitted(which)
        outside = int(np.sum(target < lo)) + int(np.sum(target > hi))
        if outside:
            what = "targets" if which == "output" else "samples of the history `after`"
            extrapolated = "the model is" if which == "output" else "its state is"
            warnings.warn(
                f"{outside} of {len(target)} {what} leave the {which} range the fit saw, "
                f"[{lo:.6g}, {hi:.6g}] (with a 5 % margin): {extrapolated} extrapolated there",
                RangeWarning,
                stacklevel=stacklevel + 1,
            )

    def _fitted(self, which: str) -> tuple[float, float]:
        seen = self.input_range if which == "input" else self.output_range
        if seen is None:
            raise ValueError(
                f"this fit does not know the {which} range it was fitted on (a file written "
                "by an older sopi, or a fit assembled by hand): pass limits=(lo, hi), or "
                "limits=None for none"
            )
        lo, hi = seen
        pad = RANGE_MARGIN * (hi - lo)
        return lo - pad, hi + pad

    def limits(self, limits: Rails = "fitted", slew: float | None = None) -> Limits | None:
        """The command limits of `compensator()`: the fitted input range widened by
        `RANGE_MARGIN` (5 %) of its span on each side ("fitted"), given rails (lo, hi), or
        None; `slew` the largest change of the command per sample (None: unlimited)."""
        if isinstance(limits, str):
            if limits != "fitted":
                raise ValueError(f"limits must be 'fitted', (lo, hi) or None, got {limits!r}")
            lo, hi = self._fitted("input")
        elif limits is None:
            if slew is None:
                return None
            lo, hi = -_HUGE, _HUGE
        else:
            try:
                lo, hi = limits
            except (TypeError, ValueError):
                raise TypeError(
                    f"limits must be 'fitted', (lo, hi) or None, got {limits!r}"
                ) from None
        return Limits(lo, hi, slew)

    def compensator(self, limits: Rails = "fitted", slew: float | None = None) -> Series:
        """The whole command path of a fitted plant as one streamable model: desired output
        in, command out. It subtracts `output_offset`, inverts the model (its exact inverse
        where the family has one), adds `input_offset` and clamps the command to `limits`
        (see `limits()`): by default the range of inputs the fit saw, widened by 5 % of its
        span, so that no target, reachable or not, commands the stage outside what was
        measured. Save it, stream it (`.stream().step(y_desired)`, `.clipped`) or put it in
        `sopi.series`."""
        if self.kind != "plant":
            raise TypeError("compensator() needs a fitted plant (from fit_play or sopi.fit)")
        rails = self.limits(limits, slew)
        stages: list[Model] = []
        if self.output_offset != 0.0:
            stages.append(Offset(-self.output_offset))
        stages.append(self._plant_model().compensator())
        if self.input_offset != 0.0:
            stages.append(Offset(self.input_offset))
        if rails is not None:
            stages.append(rails)
        return series(*stages)

    def compensator_state(
        self, after: ArrayLike, limits: Rails = "fitted", slew: float | None = None
    ) -> State:
        """The state of `compensator(limits, slew)` in which it stands where the input
        history `after` (the plant inputs, in measured units: the record's `v`, followed by
        any commands sent since) has left the stage, for `compensate(..., after=after)` or a
        stream (`compensator(limits, slew).stream(state)`) to continue from.

        The compensator is run on the outputs the fitted model gives for `after`,
        output_offset + model(after - input_offset), without the sensor lag (a delay of
        the measurement: the stage's hysteresis has seen all of `after`), and its final
        state is kept: the inverse then holds the memory the stage's loops hold (to
        rounding for the exact inverses, to the stated accuracy for the numerical ones).
        The limits' stage starts from the last sample of `after` as the previous command
        (a slew limit ramps from it; from the nearer rail where `after` ends outside the
        rails) with no clipped samples counted; the history is not clipped to the limits
        (it has happened). An empty `after` is no history: the zero state, the stage at
        rest at `input_offset` (where the fit's record started).

        Warns with `sopi.RangeWarning` when `after` leaves the input range the fit saw
        (widened by 5 % of its span: beyond it the state is extrapolated) and when, with a
        slew limit, it ends outside the rails (the first command then steps by more than
        the slew). Raises `ValueError` or `TypeError` for an `after` that is not a 1-D
        array of real numbers, `NonFiniteError` for NaN or inf in it or where the model's
        output for it overflows, and `TypeError` for a fitted compensator."""
        return self._state_after(self.compensator(limits, slew), after)

    def _state_after(self, path: Series, after: ArrayLike) -> State:
        """`compensator_state` of the command path `path` (its caller's caller warns)."""
        history = as_vector(after, "after")
        if not len(history):
            return path.zero_state()
        _finite(history, "after")
        self._warn_outside(history, stacklevel=3, which="input")
        # the outputs the stage gave for `after`: the model itself, no sensor delay
        model = self._plant_model()
        try:
            y = model.simulate(history - self.input_offset)[0]
        except NonFiniteError as e:
            raise NonFiniteError(
                f"after: the fitted model's output for it is not finite ({e})"
            ) from None
        _, state = path.simulate(self.output_offset + y)
        assert isinstance(state, SeriesState)  # one signal, one state per stage
        rails = path.models[-1]
        if not isinstance(rails, Limits):
            return state
        last = float(history[-1])
        if rails.slew is not None and not rails.lo <= last <= rails.hi:
            # the rails hold: the first command steps inside them, by more than the slew
            warnings.warn(
                f"the history `after` ends at {last:.6g}, outside the limits [{rails.lo:.6g}, "
                f"{rails.hi:.6g}]: the first command steps to the nearer limit, by more than "
                f"the slew limit {rails.slew:.6g} per sample",
                RangeWarning,
                stacklevel=3,
            )
        # the stage's last command was the history's last sample (clamped to the rails),
        # none of it clipped
        return SeriesState((*state.states[:-1], rails.state_at(last)))

    def compensate(
        self,
        y_desired: ArrayLike,
        limits: Rails = "fitted",
        slew: float | None = None,
        *,
        after: ArrayLike | None = None,
    ) -> np.ndarray:
        """The command that makes the fitted plant follow `y_desired`: `compensator(limits,
        slew)` run on it from the zero state, i.e. input_offset +
        model.compensator()(y_desired - output_offset), clamped to the limits. The zero
        state takes the stage to be where the fit's record started, at rest at
        `input_offset`; with `after` (an input history in measured units, e.g. the
        record's `v`) the path starts from `compensator_state(after, limits, slew)`
        instead, where that history left the stage's loops. With a lag the command leads
        the trajectory by `lag` samples (command[k] aims at y_desired[k + lag], the last
        samples hold the final target), so the measured output follows `y_desired`
        itself; a stream of `compensator()` cannot look ahead: feed it the target `lag`
        samples early.

        Warns with `sopi.RangeWarning` when `y_desired` leaves the output range the fit saw
        (widened by 5 % of its span: beyond it the model is extrapolated), when commands
        were clipped to the limits (those for `y_desired`: the history is not clipped), and
        as `compensator_state` does for `after`."""
        path = self.compensator(limits, slew)
        target = as_vector(y_desired, "y_desired")
        start = None if after is None else self._state_after(path, after)
        self._warn_outside(target)
        # with a lag the output follows the command `lag` samples late: lead the trajectory
        command, state = path.simulate(led(target, self.lag), start)
        assert isinstance(state, State)  # one signal, one state
        if state.clipped:
            rails = path.models[-1]
            assert isinstance(rails, Limits)
            warnings.warn(
                f"{state.clipped} of {len(target)} commands were clipped to the limits "
                f"[{rails.lo:.6g}, {rails.hi:.6g}]",
                RangeWarning,
                stacklevel=2,
            )
        return command

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: the model, the offsets and the error figures."""
        return {
            "schema": FIT_SCHEMA,
            "version": SCHEMA_VERSION,
            "kind": self.kind,
            "model": self.model.to_dict(),
            "input_offset": float(self.input_offset),
            "output_offset": float(self.output_offset),
            "fs": self.fs,
            "input_range": None if self.input_range is None else list(self.input_range),
            "output_range": None if self.output_range is None else list(self.output_range),
            "lag": int(self.lag),
            "peak_percent_error": _json_number(self.peak_percent_error),
            "norm_percent_error": _json_number(self.norm_percent_error),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the fit as JSON (model and offsets; read back with `sopi.load`)."""
        with open(path, "w", encoding="utf-8") as f:
            json.dump(self.to_dict(), f, indent=1)
            f.write("\n")


@dataclass(frozen=True, eq=False)
class Fit(_OffsetModel[M]):
    """An identified model and how well it fits.

    `model` acts on deviations from `input_offset`, and its output is shifted by
    `output_offset`: `predict(v) = output_offset + model(v - input_offset)`. For a fitted
    compensator both offsets are 0 and `prediction` is `plant(comp(v))`.
    """

    model: M
    input_offset: float
    output_offset: float
    prediction: np.ndarray
    target: np.ndarray
    warmup: int = 0
    kind: Literal["plant", "compensator"] = "plant"
    cost: float = 0.0
    fs: float | None = None
    input_range: tuple[float, float] | None = None
    output_range: tuple[float, float] | None = None
    lag: int = 0

    @property
    def peak_percent_error(self) -> float:
        """100 max|prediction - target| / max|target| past the warmup (Tables 3.4, 4.3)."""
        w = self.warmup
        return metrics.peak_percent_error(self.prediction[w:], self.target[w:])

    @property
    def norm_percent_error(self) -> float:
        """100 ||prediction - target|| / ||target|| past the warmup (Table 3.4)."""
        w = self.warmup
        return metrics.norm_percent_error(self.prediction[w:], self.target[w:])

    @property
    def peak_error(self) -> float:
        """max|prediction - target| past the warmup, in the output's units."""
        w = self.warmup
        return metrics.peak_error(self.prediction[w:], self.target[w:])

    def suggested_warmup(self) -> int | None:
        """A warmup (in samples) to try when a start-up transient dominates the error, else
        None. The start is where the record starts moving (a record may begin at rest: the
        model's output stays within 1 % of its span until then); when the first tenth of the
        samples from there holds an error over three times the largest of the rest, the
        suggestion is the samples up to the last one whose error exceeds 1.5 times that
        largest (a stage settling, an amplifier switching on, a sensor zeroing)."""
        p = self.prediction[self.warmup :]
        e = np.abs(p - self.target[self.warmup :])
        span = float(np.ptp(p))
        moving = np.flatnonzero(np.abs(p - p[0]) > 0.01 * span) if span > 0 else np.zeros(0, int)
        start = int(moving[0]) if len(moving) else 0
        head = start + (len(e) - start) // 10
        if head <= start or head >= len(e):
            return None
        rest = float(np.max(e[head:]))
        if not float(np.max(e[:head])) > 3.0 * rest:
            return None
        last = int(np.flatnonzero(e[:head] > 1.5 * rest)[-1])
        return self.warmup + last + 1

    def transient_note(self) -> str | None:
        """One line naming the start-up transient and the warmup to try, or None."""
        k = self.suggested_warmup()
        if k is None:
            return None
        e = np.abs(self.prediction - self.target)
        seconds = f" ({k / self.fs:.3g} s)" if self.fs else ""
        return (
            f"the largest errors are in the first samples ({float(np.max(e[self.warmup : k])):.4g} "
            f"against {float(np.max(e[k:])):.4g} after sample {k}): a start-up transient? "
            f"Leave it out with warmup={k}{seconds}"
        )

    def __repr__(self) -> str:
        return (
            f"Fit({self.kind}: {_describe(self.model)}, "
            f"input_offset={self.input_offset:g}, output_offset={self.output_offset:g}, "
            + (f"lag={self.lag}, " if self.lag else "")
            + f"peak {self.peak_percent_error:.3g} %, norm {self.norm_percent_error:.3g} %)"
        )


def _describe(model: Any) -> str:
    """The model's class name, with its operator count where it has one."""
    n = getattr(model, "n", None)
    name = type(model).__name__
    return name if n is None else f"{name} n={n}"


def _range(r: Any, name: str) -> tuple[float, float] | None:
    """(lo, hi) with lo <= hi, finite, or None."""
    if r is None:
        return None
    a = as_vector(r, name)
    if len(a) != 2 or not np.all(np.isfinite(a)) or a[0] > a[1]:
        raise ValueError(f"{name} must be two finite numbers lo <= hi, got {r!r}")
    return float(a[0]), float(a[1])


def _json_number(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _number_or_nan(x: Any) -> float:
    return float("nan") if x is None else float(x)


class LoadedFit(_OffsetModel[Model]):
    """A fit read back from JSON (or assembled by hand): the model and its offsets,
    without the fitting data. `kind` is "plant" (predict = output_offset +
    model(v - input_offset)) or "compensator" (the same formula maps a desired output to
    a command)."""

    model: Model
    peak_percent_error: float
    norm_percent_error: float

    def __init__(
        self,
        model: Model,
        input_offset: float = 0.0,
        output_offset: float = 0.0,
        kind: str = "plant",
        peak_percent_error: float = float("nan"),
        norm_percent_error: float = float("nan"),
        fs: float | None = None,
        input_range: tuple[float, float] | None = None,
        output_range: tuple[float, float] | None = None,
        lag: int = 0,
    ) -> None:
        if kind not in ("plant", "compensator"):
            raise ValueError(f"kind must be 'plant' or 'compensator', got {kind!r}")
        self.model = model
        self.input_offset = as_real(input_offset, "input_offset")
        self.output_offset = as_real(output_offset, "output_offset")
        self.kind = kind
        self.peak_percent_error = float(peak_percent_error)
        self.norm_percent_error = float(norm_percent_error)
        self.fs = None if fs is None else as_real(fs, "fs")
        if self.fs is not None and not (np.isfinite(self.fs) and self.fs > 0):
            raise ParameterError(f"fs must be a positive sample rate in Hz, got {fs}")
        self.input_range = _range(input_range, "input_range")
        self.output_range = _range(output_range, "output_range")
        self.lag = as_count(lag, "lag", minimum=0)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LoadedFit:
        """Read `Fit.to_dict()` output; TypeError or ValueError naming the field for
        anything else."""
        if not isinstance(d, dict):
            raise TypeError(f"expected a dict, got {type(d).__name__}")
        if d.get("schema") != FIT_SCHEMA:
            raise ValueError(f"not a sopi fit: schema is {d.get('schema')!r}")
        version = d.get("version")
        if type(version) is not int or version != SCHEMA_VERSION:  # not true, which == 1
            raise ValueError(f"unsupported sopi fit version {version!r}")
        try:
            model = _json.within("model", from_dict, _json.obj(d, "model"))
            kind = d.get("kind", "plant")
            if not isinstance(kind, str):
                raise TypeError(f"field 'kind' must be a string, got {_json.describe(kind)}")
            if isinstance(model, Series) and kind == "plant":
                raise ValueError("a fitted plant is a single model, not a series")
            fs = _json.optional_number(d, "fs")
            if fs is not None and not (np.isfinite(fs) and fs > 0):
                raise ValueError(f"field 'fs' must be a positive sample rate, got {fs}")
            lag = d.get("lag", 0)
            if type(lag) is not int:
                raise TypeError(f"field 'lag' must be an integer, got {_json.describe(lag)}")
            return cls(
                model,
                _json.number(d, "input_offset"),
                _json.number(d, "output_offset"),
                kind,
                _number_or_nan(_json.optional_number(d, "peak_percent_error")),
                _number_or_nan(_json.optional_number(d, "norm_percent_error")),
                fs,
                d.get("input_range"),
                d.get("output_range"),
                lag,
            )
        except KeyError as e:
            raise ValueError(f"fit file lacks the field {e.args[0]!r}") from None

    def __repr__(self) -> str:
        return (
            f"LoadedFit({self.kind}: {_describe(self.model)}, "
            f"input_offset={self.input_offset:g}, output_offset={self.output_offset:g})"
        )


#: Long recordings: searches over a fit's nonlinear parameters (the rate gain, the
#: modified model's alternating steps) run on about this many samples, every stride-th,
#: before the final solve on all of them.
_SEARCH_ROWS = 100_000


# -- linear least squares with slope bounds ------------------------------------------------
def _bounded_lstsq(
    gram: np.ndarray, rhs: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """argmin ||B x - y|| subject to lower <= x <= upper, given gram = B^T B, rhs = B^T y.

    Working on the Gram matrix keeps tall problems (10^6 samples) cheap: scipy solves an
    equivalent square system of the size of x. Columns are scaled to unit norm first, and
    directions the data do not excite are dropped, for conditioning.
    """
    # a Gram matrix formed from another's (T' G T) can hold diagonal entries that
    # cancelled below zero for collinear columns (thresholds a few ulps apart): zero norm
    diag = np.diag(gram)
    scale = np.sqrt(np.where(diag > 0, diag, 0.0))
    scale[scale == 0] = 1.0
    gs = gram / np.outer(scale, scale)
    if not np.all(np.isfinite(gs)):
        raise IdentificationError("the fit's normal equations are not finite: rescale the data")
    d, V = np.linalg.eigh(gs)
    keep = d > d.max() * 1e-14
    root = np.sqrt(d[keep])
    A_small = root[:, None] * V[:, keep].T
    b_small = (V[:, keep].T @ (rhs / scale)) / root
    from scipy.optimize import lsq_linear  # here: scipy.optimize takes a second to import

    res = lsq_linear(A_small, b_small, bounds=(lower * scale, upper * scale), method="bvls")
    return res.x / scale


# -- fitting a plant ------------------------------------------------------------------------
def _auto_thresholds(u: np.ndarray, n: int) -> np.ndarray:
    # A play operator started from the zero state at u = 0 moves only while
    # |u - z| > r, so no threshold beyond max |u| can ever move; spread them below it.
    # (For a sine about its start that is half the span, as in the paper's Table 3.3.)
    reach = float(np.max(np.abs(u)))
    return reach * np.arange(1, n + 1) / (n + 1)


def fit_play(
    v: ArrayLike,
    y: ArrayLike,
    n: int = 10,
    family: Literal["free", "exponential"] = "free",
    thresholds: ArrayLike | None = None,
    offset: bool = True,
    warmup: int = 0,
    input_offset: float | None = None,
    lag: int | str = 0,
    warmup_s: float | None = None,
    fs: float | None = None,
) -> Fit[PlayModel]:
    """Identify a POPI model y = output_offset + q u + sum p_j F_{r_j}[u], u = v - input_offset,
    from measured input v and output y, minimising the squared error (3.3).

    family="free" (default): one weight per threshold (given, or spread over the input's
    range) plus the linear term q, by linear least squares under the constraint that
    keeps the model invertible: every slope q + p_1 + ... + p_j > 0. This is a box in the
    slopes, so the wider monotone set is searched, not just non-negative weights.
    family="exponential": the paper's four parameters (3.1, 3.2) sigma, alpha, beta, q by
    `scipy.optimize.least_squares` from several starting points.

    input_offset: where the operators start from the zero state (default: the first input
    sample). offset=True fits an output offset too. The first `warmup` samples drive the
    model but are left out of the error (a start-up transient); `warmup_s` gives it in
    seconds instead (with fs=, Hz).

    lag: the sensor delay in samples (the measured y[k] responds to v[k - lag]), or "auto"
    to estimate it from the turning points of the record (`sopi.lag.estimate_lag`, 0 to 99
    samples); the fit then predicts the measured y, and `compensate` leads the command.
    """
    n = as_count(n, "n")
    offset = as_flag(offset, "offset")
    if fs is not None:
        fs = as_rate(fs)
    if family not in ("free", "exponential"):
        raise ValueError(f"family must be 'free' or 'exponential', got {family!r}")
    free = (len(as_vector(thresholds, "thresholds")) if thresholds is not None else n) + 1
    unknowns = (free if family == "free" else 4) + bool(offset)
    v, y, warmup = _measurement(v, y, _warmup(warmup, warmup_s, fs), unknowns)
    lag = _lag(lag, v, y, warmup)
    x0 = _input_offset(input_offset, v)
    u = delayed(v - x0, lag)
    if family == "free":
        model, c = _fit_free(u, y, n, thresholds, offset, warmup)
    else:
        if thresholds is not None:
            raise ValueError("thresholds= applies to family='free' only")
        model, c = _fit_exponential(u, y, n, offset, warmup)
    return plant_fit(model, c, x0, u, v, y, warmup, lag)


def plant_fit(
    model: Any,
    c: float,
    x0: float,
    u: np.ndarray,
    v: np.ndarray,
    y: np.ndarray,
    warmup: int,
    lag: int,
    fs: float | None = None,
) -> Fit[Any]:
    """The `Fit` of a plant model fitted to (v, y): its prediction on the model's input u
    (v - x0, delayed by the lag), cost past the warmup, and the ranges seen."""
    rate = {} if fs is None else {"fs": fs}
    prediction = c + model(u, **rate)
    cost = float(np.sum((prediction[warmup:] - y[warmup:]) ** 2))
    _warn_few_turns(u[warmup:])
    return Fit(
        model,
        x0,
        c,
        prediction,
        y,
        warmup,
        "plant",
        cost,
        fs,
        _seen_range(v),
        _seen_range(y[warmup:]),
        lag,
    )


#: A fit warns when its input turns fewer times than this over the fitted samples (two
#: cycles).
MIN_TURNS = 4


def _warn_few_turns(u: np.ndarray) -> None:
    """`IdentificationWarning` when the fitted input `u` turns fewer than MIN_TURNS times
    (reversals by 5 % of its span, `sopi.lag.turning_points`): on 180 random simulated
    records the fits on less than two cycles compensated other trajectories worse than a
    plain gain in 8 of 36, those on more in 9 of 144. Counted on at most about 20 000 of
    the samples (every k-th): a count, not a timing, and the turns are the input's slow
    part."""
    sub = u[:: max(1, len(u) // 20_000)]
    # the zigzag's first extreme is the first sample where the record starts moving away
    turns = sum(1 for k in turning_points(sub) if 0 < k < len(sub) - 1)
    if turns < MIN_TURNS:
        warnings.warn(
            f"the input turns {turns} times over the fitted samples (reversals by 5 % of its "
            "span or more): fewer than two cycles leave the model's loops poorly "
            "determined, so that its compensator can track other trajectories worse than a "
            "plain gain; record two or more cycles over the range to be used",
            IdentificationWarning,
            stacklevel=_user_stacklevel(),
        )


def _user_stacklevel() -> int:
    """The `warnings.warn` stacklevel of the first caller outside this package (its
    functions reach a fit by several paths)."""
    package = os.path.dirname(os.path.abspath(__file__))
    frame: FrameType | None = sys._getframe(1)
    level = 1
    while (
        frame is not None and os.path.dirname(os.path.abspath(frame.f_code.co_filename)) == package
    ):
        frame, level = frame.f_back, level + 1
    return level


def slope_design(u: np.ndarray, r: np.ndarray, F: np.ndarray | None = None) -> np.ndarray:
    """B with y = B a for a play model on the thresholds r in its slopes a_0 = q,
    a_j = q + p_1 + ... + p_j (the loading curve's, 2.26): y = a_0 (u - F_1) +
    a_1 (F_1 - F_2) + ... + a_n F_n, so invertibility (4.10-4.14) is the box a > 0. The
    play outputs F come from the core (or are given, one column per threshold)."""
    if len(r) == 0:
        return u[:, None].copy()
    if F is None:
        F = PlayModel(r, np.zeros(len(r))).operators(u)
    B = np.empty((len(u), len(r) + 1))
    B[:, 0] = u - F[:, 0]
    B[:, 1:-1] = F[:, :-1] - F[:, 1:]
    B[:, -1] = F[:, -1]
    return B


def _fit_free(
    u: np.ndarray, y: np.ndarray, n: int, thresholds: Any, offset: bool, warmup: int
) -> tuple[PlayModel, float]:
    model, c, _ = _fit_free_with(u, y, n, thresholds, offset, warmup)
    return model, c


def _fit_free_with(
    u: np.ndarray,
    y: np.ndarray,
    n: int,
    thresholds: Any,
    offset: bool,
    warmup: int,
    extra: np.ndarray | None = None,
) -> tuple[PlayModel, float, np.ndarray]:
    """The free PI fit, with optional `extra` columns (weights >= 0, e.g. creep lags)."""
    if thresholds is None:
        r = _auto_thresholds(u, n)
    else:
        r = as_vector(thresholds, "thresholds")
        r = r[r > 0] if r.size and r[0] == 0 else r  # r = 0 is the linear term already
    full = r
    F = PlayModel(r, np.zeros(len(r))).operators(u)[warmup:]
    keep = _moving(F, offset, _span(u, warmup) if thresholds is None else 0.0)
    r, F = r[keep], F[:, keep]
    m = len(r)
    if extra is not None:
        F = np.hstack([F, extra[warmup:]])
    k = 0 if extra is None else extra.shape[1]
    uw, yw = u[warmup:], y[warmup:]
    # With an offset fitted, y about its mean (the offset takes the mean back): the
    # normal equations below square y's size, so an output zero 1e12 times its span
    # (1e6 um with a span of 1e-6) had left nothing of the span in them
    y_mean = float(np.mean(yw)) if offset and len(yw) else 0.0
    yw = yw - y_mean
    # The Gram matrix of X = [u, F_1..F_n, E_1..E_k, 1], without copying the tall matrix.
    mk = m + k
    cols = mk + 1 + bool(offset)
    gram = np.empty((cols, cols))
    gram[0, 0] = uw @ uw
    gram[1 : mk + 1, 1 : mk + 1] = F.T @ F
    gram[0, 1 : mk + 1] = gram[1 : mk + 1, 0] = uw @ F
    rhs = np.empty(cols)
    rhs[0], rhs[1 : mk + 1] = uw @ yw, yw @ F
    if offset:
        gram[-1, :-1] = gram[:-1, -1] = np.concatenate([[uw.sum()], F.sum(axis=0)])
        gram[-1, -1] = len(uw)
        rhs[-1] = yw.sum()
    # In the slopes a_0 = q, a_j = q + p_1 + ... + p_j the model reads
    # a_0 (u - F_1) + a_1 (F_1 - F_2) + ... + a_n F_n (+ c), and invertibility is the box
    # a_j > 0. T maps the slopes to the coefficients of X.
    T = np.eye(cols)
    T[np.arange(1, m + 1), np.arange(m)] = -1.0
    gain = np.ptp(y) / np.ptp(u)
    floor = 1e-6 * gain if gain > 0 else 1e-12
    lower = np.full(cols, floor)
    lower[m + 1 : mk + 1] = 0.0
    upper = np.full(cols, np.inf)
    if offset:
        lower[-1] = -np.inf
    x = _bounded_lstsq(T.T @ gram @ T, T.T @ rhs, lower, upper)
    slopes = x[: m + 1]
    c = float(x[-1]) + y_mean if offset else 0.0
    model = with_still_operators(full, keep, PlayModel(r, np.diff(slopes), slopes[0]))
    return model, c, np.maximum(x[m + 1 : mk + 1], 0.0)


#: The most operators a model takes (the core's check::MAX_OPERATORS).
MAX_OPERATORS = 2**24

#: With an offset fitted, play operators of the fit's own thresholds that move by less
#: than this fraction of their input's span over the fitted samples get weight 0, and so
#: do those that move one way only by less than MIN_ONE_WAY of it (`_moving`).
MIN_MOVE = 0.01
MIN_ONE_WAY = 0.10


def _span(u: np.ndarray, warmup: int) -> float:
    """The span of the operators' input over the fitted samples."""
    return float(np.ptp(u[warmup:])) if len(u) > warmup else 0.0


def _moving(F: np.ndarray, offset: bool, span: float = 0.0) -> np.ndarray:
    """Which play operators (columns of F, their outputs over the fitted samples) the fit
    keeps. One held still is a constant there: with an offset fitted, or beside another
    still one, its weight is not determined (every value fits alike), so the fit leaves
    it at 0 rather than at whatever the solver's last step gave it (weights of 50 traded
    against an offset of -2000 after a warmup that alone moved the operator). Without an
    offset the first still one that is not 0 stays: it is the fit's only constant.

    With an offset, so are operators that move by less than MIN_MOVE of `span` (the
    operators' input's span there; the fits pass it for the thresholds they spread
    themselves, not for thresholds given), and those that move one way only (dragged up,
    or down, never both) by less than MIN_ONE_WAY of it: the record barely determines
    their weights, and these thresholds lie at its reach, so what they add is
    extrapolation. One that moved by 0.35 % of the span took -0.99 against q = 0.53 and
    mispredicted every input that moved it more; on short or decaying records (one or two
    cycles, the first larger than the rest) the operators that only the first excursion
    reaches move one way by a few %: one that moved 1.3 % took 0.85 of q, and the
    compensator tracked 3.7 times worse than a plain gain. On 180 random simulated records
    (short, decaying, noisy, lagged; every family) the fits that compensate worse than a
    gain went from 28 to 17 with this rule (28 of them compensate better, 5 worse, by up to
    a third); dropping every operator below 5 % instead left 19, and cost the shipped
    recording's fit without its sensor lag 22 % of its accuracy (there its operators at
    5 % move both ways, every cycle: this rule leaves that fit as it was)."""
    if F.shape[0] == 0:
        return np.ones(F.shape[1], dtype=bool)
    moved = np.ptp(F, axis=0)
    if not offset or span == 0.0:
        keep = moved > 0.0
    else:
        keep = moved > MIN_MOVE * span
        # column by column: a copy of the whole difference matrix would double the fit's
        # largest array
        for j in np.flatnonzero(keep & (moved <= MIN_ONE_WAY * span)):
            steps = np.diff(F[:, j])
            keep[j] = bool(np.any(steps > 0) and np.any(steps < 0))
    if not offset:
        constant = np.flatnonzero(~keep & np.any(F != 0, axis=0))
        if constant.size:
            keep[constant[0]] = True
    return keep


def with_still_operators(r: np.ndarray, keep: np.ndarray, model: PlayModel) -> PlayModel:
    """`model` (on the thresholds r[keep]) on all of r, weight 0 where keep is False."""
    if np.all(keep):
        return model
    p = np.zeros(len(r))
    p[keep] = model.weights
    return PlayModel(r, p, model.q)


def _fit_exponential(
    u: np.ndarray, y: np.ndarray, n: int, offset: bool, warmup: int
) -> tuple[PlayModel, float]:
    """The exponential fit (3.1, 3.2) on the data in units of their own ranges, its
    parameters scaled back: its starting points and bounds then hold for inputs in kV or
    outputs in metres alike (sigma scales with u, beta with 1 / u, alpha and q with y / u,
    the offset with y)."""
    us, ys = unit_scales(u, y, warmup)
    (sigma, alpha, beta, q), c = _fit_exponential_unit(u / us, y / ys, n, offset, warmup)
    g = ys / us
    return PlayModel.exponential(sigma * us, alpha * g, beta / us, q * g, n), c * ys


def _fit_exponential_unit(
    u: np.ndarray, y: np.ndarray, n: int, offset: bool, warmup: int
) -> tuple[tuple[float, float, float, float], float]:
    from scipy.optimize import least_squares

    j = np.arange(1, n + 1)
    span = float(np.max(np.abs(u)))
    yw = y[warmup:]

    def design(sigma: float) -> np.ndarray:
        return PlayModel(sigma * j, np.zeros(n)).operators(u)[warmup:]

    def unpack(x: np.ndarray) -> tuple[float, float, float, float, float]:
        sigma, alpha, beta, q = x[:4]
        return sigma, alpha, beta, q, (x[4] if offset else 0.0)

    def residual(x: np.ndarray) -> np.ndarray:
        sigma, alpha, beta, q, c = unpack(x)
        F = design(sigma)
        return c + q * u[warmup:] + F @ (alpha * np.exp(-beta * sigma * j)) - yw

    def jacobian(x: np.ndarray) -> np.ndarray:
        # analytic in alpha, beta, q, c; one forward difference in sigma
        sigma, alpha, beta, q, c = unpack(x)
        r = sigma * j
        e = np.exp(-beta * r)
        F = design(sigma)
        h = 1e-7 * sigma
        Fh = design(sigma + h)
        cols = [
            ((Fh @ (alpha * np.exp(-beta * (r + h * j)))) - F @ (alpha * e)) / h,
            F @ e,
            F @ (-alpha * r * e),
            u[warmup:],
        ]
        if offset:
            cols.append(np.ones(len(yw)))
        return np.column_stack(cols)

    best = None
    scale_beta = 1.0 / max(span, 1e-300)
    for sigma0 in span / (n + 1) * np.array([0.6, 1.0, 1.4]):
        for beta0 in scale_beta * np.array([0.3, 1.5, 4.0]):
            # alpha, q and c enter linearly: start them at their best values
            F = design(sigma0)
            cols = [F @ np.exp(-beta0 * sigma0 * j), u[warmup:]]
            if offset:
                cols.append(np.ones(len(yw)))
            lin = np.linalg.lstsq(np.column_stack(cols), yw, rcond=None)[0]
            alpha0, q0 = max(lin[0], 1e-6), max(lin[1], 1e-6)
            x0 = [sigma0, alpha0, beta0, q0] + ([lin[2]] if offset else [])
            lo = [1e-9 * span, 0.0, 0.0, 1e-12] + ([-np.inf] if offset else [])
            hi = [np.inf] * len(x0)
            res = least_squares(residual, x0, jac=jacobian, bounds=(lo, hi), x_scale="jac")
            if best is None or res.cost < best.cost:
                best = res
    assert best is not None
    sigma, alpha, beta, q, c = unpack(best.x)
    return (float(sigma), float(alpha), float(beta), float(q)), float(c)


# -- fitting a compensator ------------------------------------------------------------------
def fit_compensator(
    plant: PlayModel,
    v: ArrayLike,
    n: int = 10,
    family: Literal["exponential", "free"] = "exponential",
    linear: bool = False,
    thresholds: ArrayLike | None = None,
) -> Fit[StopModel]:
    """Identify a SOPI compensator for a known plant by minimising (4.4)

        sum_i (plant(comp(v))(i) - v(i))^2

    over the excitation v. family="exponential": the paper's (4.5) s_j = sigma j,
    g_j = alpha exp(-beta s_j), three parameters. family="free": one weight per threshold
    (given, or spread over the excitation's range). linear=True adds a linear term q.
    Even with fixed thresholds the composition is nonlinear in the weights, so both are
    solved by `scipy.optimize.least_squares`; every objective evaluation runs the series
    in the Rust core.

    When the plant is known exactly, `plant.compensator()` is exact and needs no fit; a
    fitted SOPI serves where that is not what you want: a compensator without a linear
    term, with fewer operators than the plant, or on the paper's parametrisation.
    """
    if not isinstance(plant, PlayModel):
        raise TypeError(f"plant must be a PlayModel, got {type(plant).__name__}")
    n = as_count(n, "n")
    linear = as_flag(linear, "linear")
    if family not in ("free", "exponential"):
        raise ValueError(f"family must be 'free' or 'exponential', got {family!r}")
    v = as_vector(v, "v")
    _finite(v, "v")
    if n > MAX_OPERATORS:  # the core's limit, before the fit sizes arrays by n (10**9: 15 GB)
        raise ParameterError(
            f"too large: the operator count: {n} exceeds the limit of {MAX_OPERATORS}"
        )
    unknowns = (3 if family == "exponential" else n) + bool(linear)
    if len(v) < unknowns + 2:
        raise ValueError(f"too few samples: {len(v)} for {unknowns} unknowns")
    if np.ptp(v) == 0:
        raise IdentificationError(
            "v is constant: a constant excitation cannot identify a compensator"
        )
    if family == "exponential":
        if thresholds is not None:
            raise ValueError("thresholds= applies to family='free' only")
        comp, result = _fit_comp_exponential(plant, v, n, linear)
    else:
        comp, result = _fit_comp_free(plant, v, n, linear, thresholds)
    prediction = series(comp, plant)(v)
    return Fit(comp, 0.0, 0.0, prediction, v, 0, "compensator", float(2 * result.cost))


def _initial_slope_target(plant: PlayModel) -> float:
    # The exact inverse starts with slope 1/q; a start near it converges reliably.
    a0 = plant.q + float(np.sum(plant.weights[plant.thresholds == 0]))
    total = plant.q + float(np.sum(plant.weights))
    return 1.0 / a0 if a0 > 0 else 1.0 / total if total > 0 else 1.0


def _fit_comp_exponential(
    plant: PlayModel, v: np.ndarray, n: int, linear: bool
) -> tuple[StopModel, Any]:
    from scipy.optimize import least_squares

    j = np.arange(1, n + 1)
    span = float(np.max(np.abs(v)))

    def build(x: np.ndarray) -> StopModel:
        return StopModel.exponential(x[0], x[1], x[2], n, x[3] if linear else 0.0)

    def residual(x: np.ndarray) -> np.ndarray:
        return series(build(x), plant)(v) - v

    slope = _initial_slope_target(plant)
    best = None
    for sigma0 in span / n * np.array([0.5, 1.0, 2.5]):
        for beta0 in np.array([0.1, 1.0, 3.0]) / span:
            alpha0 = slope / np.sum(np.exp(-beta0 * sigma0 * j))
            x0 = [sigma0, alpha0, beta0] + ([0.0] if linear else [])
            lo = [1e-9 * span, 0.0, 0.0] + ([-np.inf] if linear else [])
            hi = [np.inf] * len(x0)
            try:
                res = least_squares(residual, x0, bounds=(lo, hi), x_scale="jac")
            except ValueError:  # a start in a region where the model is invalid
                continue
            if best is None or res.cost < best.cost:
                best = res
    if best is None:
        raise ValueError("no starting point led to a valid compensator")
    return build(best.x), best


def _fit_comp_free(
    plant: PlayModel, v: np.ndarray, n: int, linear: bool, thresholds: Any
) -> tuple[StopModel, Any]:
    from scipy.optimize import least_squares

    if thresholds is None:
        # Without a linear term the largest thresholds must carry the slope, so they
        # reach past the excitation's half span, as in the paper's Table 4.2.
        span = float(np.ptp(v)) if not linear else 0.5 * float(np.ptp(v))
        s = span * np.arange(1, n + 1) / (n + (0 if not linear else 1))
    else:
        s = as_vector(thresholds, "thresholds")
    E = StopModel(s, np.zeros(len(s))).operators(v)
    # Start from the linear least-squares fit to the exact inverse, when there is one.
    try:
        target = plant.compensator()(v)
    except ValueError:
        target = v * _initial_slope_target(plant)
    cols = np.column_stack([E, v]) if linear else E
    x0 = np.linalg.lstsq(cols, target, rcond=None)[0]

    def build(x: np.ndarray) -> StopModel:
        return StopModel(s, x[: len(s)], x[-1] if linear else 0.0)

    def residual(x: np.ndarray) -> np.ndarray:
        return series(build(x), plant)(v) - v

    res = least_squares(residual, x0, x_scale="jac")
    return build(res.x), res


# -- relations between plant and compensator --------------------------------------------------
@dataclass(frozen=True)
class Relations:
    """The relations of section 4.5.1 between a plant's and a compensator's parameters:
    s_j = ratio r_j (4.6, 4.7) and g_j ~ c2 p_j^2 + c1 p_j + c0 (4.8)."""

    ratio: float
    coefficients: tuple[float, float, float]
    r_squared: float

    def thresholds(self, r: ArrayLike) -> np.ndarray:
        """s = ratio r (4.6)."""
        return self.ratio * as_vector(r, "r")

    def density(self, p: ArrayLike) -> np.ndarray:
        """g = c2 p^2 + c1 p + c0 (4.8)."""
        return np.polyval(self.coefficients, as_vector(p, "p"))

    def apply(self, plant: PlayModel) -> StopModel:
        """The relation-based SOPI (4.9) for `plant`."""
        if not isinstance(plant, PlayModel):
            raise TypeError(f"plant must be a PlayModel, got {type(plant).__name__}")
        return StopModel(self.thresholds(plant.thresholds), self.density(plant.weights))


def relations(plant: PlayModel, comp: StopModel) -> Relations:
    """Fit the relations (4.6-4.8) between a plant and its compensator, operator by
    operator: the threshold ratio by least squares through the origin, and the quadratic
    of g against p. Both need the same number n >= 3 of operators."""
    if not isinstance(plant, PlayModel) or not isinstance(comp, StopModel):
        raise TypeError("relations(plant, comp) takes a PlayModel and a StopModel")
    if plant.n != comp.n:
        raise ValueError(f"operator counts differ: plant has {plant.n}, compensator {comp.n}")
    if plant.n < 3:
        raise ValueError(f"the quadratic fit (4.8) needs n >= 3 operators, got {plant.n}")
    r, s = plant.thresholds, comp.thresholds
    ratio = float(np.dot(s, r) / np.dot(r, r))
    p, g = plant.weights, comp.weights
    if len(np.unique(p)) < 3:
        # a quadratic through fewer distinct points is not determined (numpy's SVD fails)
        raise ValueError(
            "the quadratic fit (4.8) of g against p needs at least 3 distinct plant "
            f"weights, got {np.unique(p).tolist()}"
        )
    coef = np.polyfit(p, g, 2)
    resid = g - np.polyval(coef, p)
    total = float(np.sum((g - g.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / total if total > 0 else 1.0
    return Relations(ratio, (float(coef[0]), float(coef[1]), float(coef[2])), r2)


FAMILY = Family(
    "play",
    fit_play,
    frozenset({"n", "family", "thresholds"}),
    operator_unknowns(2),
    "the classical PI model (2.4, 2.5), free or exponential weights (3.1-3.3)",
    measured=True,
)
