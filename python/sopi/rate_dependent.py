"""The rate-dependent PI model (the dissertation's future work 3): play thresholds that
widen with the input's rate, for fast inputs,

    y = q v + sum_j p_j F_{r_j + c |dv/dt|}[v],   dv/dt ~ (v_k - v_{k-1}) fs,

with the rate gain c in threshold per (unit/s). Since every threshold moves by the same
amount the gaps never shrink, and the inverse is exact; the compensator solves it per
sample in the core (rust/sopi-core/src/rate.rs). Calls take the sample rate `fs` (Hz).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _core
from ._arrays import as_real, as_vector
from ._state import _State
from .generalized import _BlockStream
from .models import READERS, Model, PlayModel


class RateState(_State):
    """State of a rate-dependent model (or of its compensator): the play outputs `z` and
    the previous input `v_prev` of the plant."""

    __slots__ = ("_flat_values",)

    def __init__(self, z: Any, v_prev: Any = 0.0) -> None:
        flat = np.append(as_vector(z, "z"), as_real(v_prev, "v_prev"))
        flat.flags.writeable = False
        object.__setattr__(self, "_flat_values", flat)

    @property
    def z(self) -> np.ndarray:
        return self._flat_values[:-1]

    @property
    def v_prev(self) -> float:
        return float(self._flat_values[-1])

    def _flat(self) -> np.ndarray:
        return self._flat_values

    def __reduce__(self) -> tuple[Any, ...]:
        return (RateState, (np.array(self.z), self.v_prev))

    def __repr__(self) -> str:
        return f"RateState(z={self.z.tolist()!r}, v_prev={self.v_prev!r})"


def _fs(fs: Any) -> float:
    if fs is None:
        raise TypeError("a rate-dependent model needs the sample rate: pass fs= (Hz)")
    value = as_real(fs, "fs")
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"fs must be a positive sample rate in Hz, got {fs}")
    return value


class _RateBase(Model):
    __slots__ = ("_play", "_gain")

    def _setup(self, thresholds: Any, weights: Any, q: Any, rate_gain: Any) -> None:
        object.__setattr__(self, "_play", PlayModel(thresholds, weights, q))
        gain = as_real(rate_gain, "rate_gain")
        if not (np.isfinite(gain) and gain >= 0):
            raise ValueError(f"rate_gain must be finite and >= 0, got {rate_gain}")
        object.__setattr__(self, "_gain", gain)

    @property
    def thresholds(self) -> np.ndarray:
        return self._play.thresholds

    @property
    def weights(self) -> np.ndarray:
        return self._play.weights

    @property
    def q(self) -> float:
        return self._play.q

    @property
    def n(self) -> int:
        return self._play.n

    @property
    def rate_gain(self) -> float:
        return self._gain

    def _start(self, state: Any) -> np.ndarray:
        if state is None:
            return np.zeros(self.n + 1)
        if not isinstance(state, RateState):
            raise TypeError(f"state must be a RateState, got {type(state).__name__}")
        return np.array(state._flat())

    def __call__(self, v: Any, fs: Any = None) -> np.ndarray:
        return self.simulate(v, fs=fs)[0]

    def stream(self, state: Any = None, fs: Any = None) -> _BlockStream:
        return _BlockStream(self, state, fs=_fs(fs))

    def _params(self) -> dict[str, Any]:
        return {**self._play._params(), "type": type(self).__name__, "rate_gain": self._gain}

    def __reduce__(self) -> tuple[Any, ...]:
        return (_read, (self._params(),))

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(thresholds={self.thresholds.tolist()!r}, "
            f"weights={self.weights.tolist()!r}, q={self.q!r}, rate_gain={self._gain!r})"
        )


class RateDependentPlayModel(_RateBase):
    """y = q v + sum_j p_j F_{r_j + rate_gain |dv/dt|}[v]; `__call__`, `simulate` and
    `stream` take fs= (Hz). rate_gain = 0 is the classical PlayModel."""

    __slots__ = ()

    def __init__(self, thresholds: Any, weights: Any, q: Any = 0.0, rate_gain: Any = 0.0):
        self._setup(thresholds, weights, q, rate_gain)

    def simulate(self, v: Any, state: Any = None, fs: Any = None) -> tuple[np.ndarray, Any]:
        """(y, final state) for v sampled at fs Hz; chunked runs equal the whole run."""
        p = self._play
        y, st = _core.rate_simulate(
            p.thresholds, p.weights, p.q, self._gain, _fs(fs), as_vector(v, "v"), self._start(state)
        )
        return y, RateState(st[:-1], st[-1])

    def operators(self, v: Any, fs: Any = None, state: Any = None) -> np.ndarray:
        """Each rate-dependent play operator's output, shape (len(v), n)."""
        out, _ = _core.rate_operators(
            self._play.thresholds, self._gain, _fs(fs), as_vector(v, "v"), self._start(state)
        )
        return out

    def compensator(self) -> RateDependentCompensator:
        """The exact inverse, solved per sample from the plant's state (needs q > 0,
        weights >= 0 and rate_gain * fs < 1)."""
        return RateDependentCompensator(self.thresholds, self.weights, self.q, self._gain)


class RateDependentCompensator(_RateBase):
    """The exact inverse of a RateDependentPlayModel: desired output in, input out. Its
    state is the plant's, as driven by the commands."""

    __slots__ = ()

    def __init__(self, thresholds: Any, weights: Any, q: Any = 0.0, rate_gain: Any = 0.0):
        self._setup(thresholds, weights, q, rate_gain)

    def simulate(self, y: Any, state: Any = None, fs: Any = None) -> tuple[np.ndarray, Any]:
        p = self._play
        v, st = _core.rate_invert(
            p.thresholds, p.weights, p.q, self._gain, _fs(fs), as_vector(y, "y"), self._start(state)
        )
        return v, RateState(st[:-1], st[-1])


def _read(d: dict[str, Any]) -> Model:
    cls = (
        RateDependentPlayModel
        if d["type"] == "RateDependentPlayModel"
        else RateDependentCompensator
    )
    return cls(d["thresholds"], d["weights"], d["q"], d["rate_gain"])


READERS.update(RateDependentPlayModel=_read, RateDependentCompensator=_read)


def fit_rate_dependent(
    u: np.ndarray,
    y: np.ndarray,
    fs: float,
    n: int = 10,
    offset: bool = True,
    warmup: int = 0,
    thresholds: Any = None,
) -> tuple[RateDependentPlayModel, float]:
    """The rate gain outer (a bounded scalar search), the weights inner (the constrained
    linear fit of the free family on the rate-dependent operator matrix). Use data at
    several rates (frequencies), or the gain is not identifiable."""
    from scipy.optimize import minimize_scalar

    from .identify import _auto_thresholds, _bounded_lstsq

    fs = _fs(fs)
    r = _auto_thresholds(u, n) if thresholds is None else as_vector(thresholds, "thresholds")
    rate = float(np.max(np.abs(np.diff(u)))) * fs or 1.0
    reach = float(np.max(np.abs(u))) or 1.0

    def solve(gain: float) -> tuple[float, np.ndarray, float]:
        F = _core.rate_operators(r, gain, fs, u, np.zeros(len(r) + 1))[0][warmup:]
        uw, yw = u[warmup:], y[warmup:]
        cols = [uw - F[:, 0], *(F[:, j] - F[:, j + 1] for j in range(len(r) - 1)), F[:, -1]]
        B = np.column_stack(cols + ([np.ones(len(uw))] if offset else []))
        gain_y = np.ptp(y) / np.ptp(u)
        lower = np.full(B.shape[1], 1e-6 * gain_y if gain_y > 0 else 1e-12)
        upper = np.full(B.shape[1], np.inf)
        if offset:
            lower[-1] = -np.inf
        x = _bounded_lstsq(B.T @ B, B.T @ yw, lower, upper)
        return float(np.sum((B @ x - yw) ** 2)), x, (float(x[-1]) if offset else 0.0)

    # the gain at which thresholds grow by the input's reach at its fastest rate
    top = min(reach / rate, 0.999 / fs)
    res = minimize_scalar(
        lambda g: solve(g)[0], bounds=(0.0, top), method="bounded", options={"xatol": top * 1e-9}
    )
    gain = float(res.x) if solve(float(res.x))[0] <= solve(0.0)[0] else 0.0
    _, x, c = solve(gain)
    slopes = x[: len(r) + 1]
    return RateDependentPlayModel(r, np.diff(slopes), slopes[0], gain), c
