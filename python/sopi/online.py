"""Online identification and adaptive compensation: a play model that follows a drifting
stage while the loop runs, and an exact compensator that follows the model.

    of = sopi.OnlineFit(thresholds, forgetting=0.999, input_offset=0.0)  # 0 V: at rest
    comp = of.adaptive(refresh=100, limits=(0.0, 100.0))
    for k in ...:                      # the control loop
        v = comp.step(y_desired[k])     # the command
        y = stage(v)                    # the measurement
        of.update(v, y)                 # the model follows the stage

The update is recursive least squares of the model's slopes in the core (information
form with stabilised forgetting, one Cholesky factorisation a sample), constrained to
invertible models; the compensator inverts the current model exactly from the plant's
own memory (the play outputs of the commands it sent), so a refresh changes the weights
and keeps the memory. See rust/sopi-core/src/online.rs and
adaptive.rs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, overload

import numpy as np
from numpy.typing import ArrayLike

from . import _core
from ._arrays import LARGEST_SAMPLE, as_count, as_flag, as_real, as_vector
from .models import PlayModel, StopModel

if TYPE_CHECKING:
    from .identify import Fit


def _too_large(v: np.ndarray, y: np.ndarray) -> None:
    """ParameterError naming the first finite sample beyond LARGEST_SAMPLE, the fit left as it
    was (NaN and inf are left to the core, which raises NonFiniteError)."""
    from .errors import ParameterError

    for name, a in (("v", v), ("y", y)):
        big = np.flatnonzero(np.isfinite(a) & (np.abs(a) > LARGEST_SAMPLE))
        if big.size:
            raise ParameterError(
                f"{name}[{big[0]}] = {a[big[0]]:.3g}: the online fit squares its data, which "
                f"overflows beyond {LARGEST_SAMPLE:.0e}; rescale it (to V, um, ...)"
            )


def _slopes(model: PlayModel) -> np.ndarray:
    """a_0 = q, a_j = q + p_1 + ... + p_j."""
    return model.q + np.concatenate([[0.0], np.cumsum(model.weights)])


class OnlineFit:
    """Recursive least squares of a play model y = output_offset + q u + sum p_j F_{r_j}[u],
    u = v - input_offset, on the thresholds `thresholds` (> 0, strictly increasing), with
    forgetting factor `forgetting` (1: none; 0.999 at 1 kHz forgets over about a second).

    `initial`: a PlayModel on the same thresholds to start from (default: unit gain, q = 1,
    p = 0), `covariance`: the initial covariance (large: little trust in the start),
    `min_slope`: every slope q + p_1 + ... + p_j is kept at least this (in the data's units:
    output per input), so `.model` always has an exact inverse; `input_offset`: where the
    operators start (default: the first input sample); `offset=True` fits an output offset.
    """

    def __init__(
        self,
        thresholds: ArrayLike,
        forgetting: float = 0.999,
        offset: bool = True,
        initial: PlayModel | None = None,
        covariance: float = 1e4,
        min_slope: float = 1e-6,
        input_offset: float | None = None,
        output_offset: float = 0.0,
    ) -> None:
        r = as_vector(thresholds, "thresholds")
        if initial is None:
            slopes = np.ones(len(r) + 1)
        else:
            if not isinstance(initial, PlayModel):
                raise TypeError(f"initial must be a PlayModel, got {type(initial).__name__}")
            if len(initial.thresholds) != len(r) or np.any(initial.thresholds != r):
                raise ValueError("initial must be a PlayModel on the same thresholds")
            slopes = _slopes(initial)
        self._core = _core.OnlineFit(
            r,
            as_real(forgetting, "forgetting"),
            as_flag(offset, "offset"),
            slopes,
            as_real(output_offset, "output_offset"),
            as_real(covariance, "covariance"),
            as_real(min_slope, "min_slope"),
            None if input_offset is None else as_real(input_offset, "input_offset"),
        )
        self._thresholds = r

    @classmethod
    def from_fit(
        cls, fit: Fit[Any], forgetting: float = 0.999, covariance: float = 1.0
    ) -> OnlineFit:
        """Start from an offline fit of a play model (`sopi.fit_play`): its thresholds,
        weights and offsets, with a small initial covariance (the fit is trusted)."""
        model = getattr(fit, "model", None)
        if not isinstance(model, PlayModel) or len(model.thresholds) == 0:
            raise TypeError("from_fit needs a fit of a PlayModel with thresholds")
        r = model.thresholds
        if r[0] == 0:
            raise ValueError("from_fit needs thresholds > 0 (r = 0 is the linear term)")
        return cls(
            r,
            forgetting,
            True,
            model,
            covariance,
            input_offset=fit.input_offset,
            output_offset=fit.output_offset,
        )

    @overload
    def update(self, v: float, y: float) -> float: ...
    @overload
    def update(self, v: ArrayLike, y: ArrayLike) -> float | np.ndarray: ...

    def update(self, v: ArrayLike, y: ArrayLike) -> float | np.ndarray:
        """Learn from measured input(s) v and output(s) y: one sample (floats) or a block
        (arrays). Returns the model's prediction error(s) before each update."""
        if np.ndim(v) == 0 and np.ndim(y) == 0:
            x, z = as_real(v, "v"), as_real(y, "y")
            if abs(x) > LARGEST_SAMPLE or abs(z) > LARGEST_SAMPLE:
                _too_large(np.array([x]), np.array([z]))
            self._check_offset(np.array([x]))
            return self._core.update(x, z)
        va, ya = as_vector(v, "v"), as_vector(y, "y")
        if len(va) != len(ya):
            from .errors import LengthMismatchError

            raise LengthMismatchError(f"length mismatch: v has {len(va)} samples, y has {len(ya)}")
        if np.any(np.abs(va) > LARGEST_SAMPLE) or np.any(np.abs(ya) > LARGEST_SAMPLE):
            _too_large(va, ya)
        self._check_offset(va)
        return self._core.update_block(va, ya)

    def _check_offset(self, v: np.ndarray) -> None:
        """ParameterError where v - input_offset (what the operators see) is beyond
        LARGEST_SAMPLE: an offset of 1e308 gave NaN errors and learnt nothing, silently."""
        x0 = self._core.input_offset
        if x0 is None or not len(v) or not np.all(np.isfinite(v)):
            return  # the first sample becomes the offset; NaN and inf: the core's error
        with np.errstate(over="ignore"):
            big = np.flatnonzero(~(np.abs(v - x0) <= LARGEST_SAMPLE))
        if big.size:
            from .errors import ParameterError

            raise ParameterError(
                f"v[{big[0]}] - input_offset = {v[big[0]]:.3g} - {x0:.3g} is beyond "
                f"{LARGEST_SAMPLE:.0e}, where the online fit's squares overflow: give an "
                "input_offset near the data (the command at rest)"
            )

    @property
    def model(self) -> PlayModel:
        """The current model (invertible): acts on v - input_offset."""
        return PlayModel._wrap(self._core.model())

    @property
    def thresholds(self) -> np.ndarray:
        return self._thresholds.copy()

    @property
    def input_offset(self) -> float | None:
        return self._core.input_offset

    @property
    def output_offset(self) -> float:
        return self._core.output_offset

    @property
    def samples(self) -> int:
        """Samples learnt from."""
        return self._core.samples

    def predict(self, v: ArrayLike) -> np.ndarray:
        """output_offset + model(v - input_offset), from the zero state."""
        x0 = self.input_offset or 0.0
        return self.output_offset + self.model(as_vector(v, "v") - x0)

    def compensator(self) -> StopModel:
        """The current model's exact inverse (4.10-4.14), a fixed compensator acting on
        y - output_offset, its output a deviation from input_offset."""
        return self.model.compensator()

    def adaptive(
        self, refresh: int = 100, limits: tuple[float, float] | None = None
    ) -> AdaptiveStream:
        """A compensator stream that follows this fit: every `refresh` samples it takes the
        fit's current model (and offsets), inverting it exactly from the commands' memory,
        which carries across refreshes. `limits`: rails (lo, hi) for the command."""
        return AdaptiveStream(self, refresh, limits)

    def __repr__(self) -> str:
        return (
            f"OnlineFit(n={len(self._thresholds)}, samples={self.samples}, "
            f"output_offset={self.output_offset:g})"
        )


class AdaptiveStream:
    """The adaptive exact compensator of an `OnlineFit` (build it with `of.adaptive()`):
    `.step(y_desired) -> command`, `.process(block) -> commands`; `.refreshes` counts the
    model refreshes, `.model` is the model it inverts now."""

    __slots__ = ("_fit", "_refresh", "_core", "_count", "_refreshes", "_model")

    def __init__(self, fit: OnlineFit, refresh: int, limits: tuple[float, float] | None) -> None:
        self._fit = fit
        self._refresh = as_count(refresh, "refresh")
        huge = float(np.finfo(np.float64).max)
        if limits is None:
            lo, hi = -huge, huge
        else:
            if isinstance(limits, (str, bytes)) or not (
                isinstance(limits, (tuple, list)) and len(limits) == 2
            ):
                raise TypeError(f"limits must be (lo, hi) or None, got {limits!r}")
            lo, hi = (as_real(x, "limits") for x in limits)
        self._model = fit.model
        x0 = fit.input_offset
        if x0 is None:
            raise ValueError(
                "the online fit has no input offset yet: give OnlineFit(input_offset=...) "
                "(the command at rest), or update it once before adaptive()"
            )
        self._core = _core.AdaptiveInverse(
            fit.thresholds, _slopes(self._model), x0, fit.output_offset, lo, hi
        )
        self._count = 0
        self._refreshes = 0

    def _pull(self) -> None:
        self._model = self._fit.model
        self._core.set_model(_slopes(self._model), self._fit.output_offset)
        self._refreshes += 1

    def step(self, y_desired: float) -> float:
        """The command for one desired output sample."""
        if type(y_desired) is not float:  # checked before it counts as a sample
            y_desired = as_real(y_desired, "y_desired")
        if self._count and self._count % self._refresh == 0:
            self._pull()
        self._count += 1
        return self._core.step(y_desired)

    def process(self, block: ArrayLike) -> np.ndarray:
        """The commands for a block of desired outputs, refreshing every `refresh` samples
        within it as `step` would."""
        t = as_vector(block, "block")
        out = np.empty(len(t))
        i = 0
        while i < len(t):
            if self._count and self._count % self._refresh == 0:
                self._pull()
            k = min(len(t) - i, self._refresh - self._count % self._refresh)
            out[i : i + k] = self._core.process(t[i : i + k])
            self._count += k
            i += k
        return out

    @property
    def refreshes(self) -> int:
        return self._refreshes

    @property
    def model(self) -> PlayModel:
        return self._model
