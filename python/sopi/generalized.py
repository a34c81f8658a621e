"""The generalized Prandtl-Ishlinskii model for asymmetric and saturating hysteresis
(Al Janaideh, Rakheja, Su; the dissertation's [40]) and its generalized stop form (the
dissertation's future work 2).

The generalized play operator of threshold r follows the band
w_k = max(g_l(v_k) - r, min(g_r(v_k) + r, w_{k-1})) between increasing envelopes
g_l <= g_r. It equals the classical play F_r applied to S_0[v], the generalized play of
threshold 0, so the model is a classical PI model of S_0[v] and reuses the core kernels:

    y = q S_0[v] + sum_j p_j F_{r_j}[S_0[v]]        (GeneralizedPlayModel)
    y = q S_0[v] + sum_j g_j E_{s_j}[S_0[v]]        (GeneralizedStopModel)

Its compensator inverts the PI part exactly (4.10-4.14) and then the envelopes: where
the target of S_0 rises, v = g_l^{-1}; where it falls, v = g_r^{-1}; where it stays, v
holds.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _core
from ._arrays import as_real, as_vector
from ._state import PlayState, StopState, _State
from .envelopes import Envelope, Tanh, as_envelope
from .envelopes import from_dict as envelope_from_dict
from .models import READERS, Model, PlayModel, StopModel


class GeneralizedState(_State):
    """State of a generalized model: `w`, the output of S_0 after the last sample, and
    `inner`, the state of the classical PI model acting on S_0[v]. For a compensator,
    `w` is the S_0 output it has steered the plant to, `v_prev` the last command."""

    __slots__ = ("_w", "_v_prev", "_inner")

    def __init__(self, w: Any, inner: PlayState | StopState, v_prev: Any = 0.0) -> None:
        if not isinstance(inner, (PlayState, StopState)):
            raise TypeError("inner must be a PlayState or a StopState")
        object.__setattr__(self, "_w", as_real(w, "w"))
        object.__setattr__(self, "_v_prev", as_real(v_prev, "v_prev"))
        object.__setattr__(self, "_inner", inner)

    @property
    def w(self) -> float:
        return self._w

    @property
    def v_prev(self) -> float:
        return self._v_prev

    @property
    def inner(self) -> PlayState | StopState:
        return self._inner

    def _flat(self) -> np.ndarray:
        return np.concatenate([[self._w, self._v_prev], self._inner._flat()])

    def __reduce__(self) -> tuple[Any, ...]:
        return (GeneralizedState, (self._w, self._inner, self._v_prev))

    def __repr__(self) -> str:
        return f"GeneralizedState(w={self._w!r}, inner={self._inner!r}, v_prev={self._v_prev!r})"


def _band(rising: Envelope, falling: Envelope, v: np.ndarray, w: float) -> tuple[np.ndarray, float]:
    """S_0[v] from the band output w: the core's band recurrence on the envelopes."""
    lo = np.ascontiguousarray(rising(v), dtype=np.float64)
    hi = np.ascontiguousarray(falling(v), dtype=np.float64)
    return _core.band(lo, hi, float(w))


class _GeneralizedBase(Model):
    __slots__ = ("_inner", "_rising", "_falling")

    def _setup(self, inner: PlayModel | StopModel, rising: Any, falling: Any) -> None:
        object.__setattr__(self, "_inner", inner)
        object.__setattr__(self, "_rising", as_envelope(rising, "rising"))
        object.__setattr__(self, "_falling", as_envelope(falling, "falling"))

    @property
    def inner(self) -> PlayModel | StopModel:
        """The classical PI model acting on S_0[v]."""
        return self._inner

    @property
    def rising(self) -> Envelope:
        return self._rising

    @property
    def falling(self) -> Envelope:
        return self._falling

    @property
    def thresholds(self) -> np.ndarray:
        return self._inner.thresholds

    @property
    def weights(self) -> np.ndarray:
        return self._inner.weights

    @property
    def q(self) -> float:
        return self._inner.q

    @property
    def n(self) -> int:
        return self._inner.n

    def envelope_output(self, v: Any) -> np.ndarray:
        """S_0[v] from the zero state: the generalized play of threshold 0."""
        return _band(self._rising, self._falling, as_vector(v, "v"), 0.0)[0]

    def __call__(self, v: Any) -> np.ndarray:
        """The output from the zero state (S_0 output 0, the PI part at rest)."""
        return self._inner(self.envelope_output(v))

    def simulate(self, v: Any, state: GeneralizedState | None = None) -> tuple[np.ndarray, Any]:
        """(y, final state) from `state`; chunked runs equal the whole run exactly."""
        v = as_vector(v, "v")
        if state is not None and not isinstance(state, GeneralizedState):
            raise TypeError(f"state must be a GeneralizedState, got {type(state).__name__}")
        w0, inner_state = (0.0, None) if state is None else (state.w, state.inner)
        s, w = _band(self._rising, self._falling, v, w0)
        y, inner_out = self._inner.simulate(s, inner_state)
        return y, GeneralizedState(w, inner_out, v[-1] if len(v) else 0.0)

    def stream(self, state: GeneralizedState | None = None) -> _BlockStream:
        return _BlockStream(self, state)

    def _params(self) -> dict[str, Any]:
        return {
            "type": type(self).__name__,
            "inner": self._inner._params(),
            "rising": self._rising.to_dict(),
            "falling": self._falling.to_dict(),
        }

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.thresholds, self.weights, self._rising, self._falling, self.q))

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(thresholds={self.thresholds.tolist()!r}, "
            f"weights={self.weights.tolist()!r}, rising={self._rising!r}, "
            f"falling={self._falling!r}, q={self.q!r})"
        )


class GeneralizedPlayModel(_GeneralizedBase):
    """y = q S_0[v] + sum_j p_j F_{r_j}[S_0[v]]: asymmetric PI with envelope functions
    `rising` (g_l) and `falling` (g_r), g_l <= g_r increasing (`sopi.envelopes.Tanh`,
    `Linear`, or callables). With g_l = g_r = identity it is the classical PlayModel."""

    __slots__ = ()

    def __init__(self, thresholds: Any, weights: Any, rising: Any, falling: Any, q: Any = 0.0):
        self._setup(PlayModel(thresholds, weights, q), rising, falling)

    def compensator(self) -> GeneralizedCompensator:
        """The inverse: the exact PI inverse in stop form, then the envelope inverses."""
        return GeneralizedCompensator(self)

    def as_stop(self) -> GeneralizedStopModel:
        """The same map with the PI part as a stop model (2.17)."""
        stop = self._inner.as_stop()
        return GeneralizedStopModel(
            stop.thresholds, stop.weights, self._rising, self._falling, stop.q
        )


class GeneralizedStopModel(_GeneralizedBase):
    """y = q S_0[v] + sum_j g_j E_{s_j}[S_0[v]]: the generalized stop operator model, a
    classical stop model of the envelope output S_0[v]."""

    __slots__ = ()

    def __init__(self, thresholds: Any, weights: Any, rising: Any, falling: Any, q: Any = 0.0):
        self._setup(StopModel(thresholds, weights, q), rising, falling)

    def as_play(self) -> GeneralizedPlayModel:
        play = self._inner.as_play()
        return GeneralizedPlayModel(
            play.thresholds, play.weights, self._rising, self._falling, play.q
        )


class GeneralizedCompensator(Model):
    """The inverse of a GeneralizedPlayModel: u = PI^{-1}[y_d] (exact, stop form), then
    v = g_l^{-1}(u) where u rises, g_r^{-1}(u) where it falls, the last v where it stays."""

    __slots__ = ("_plant", "_comp")

    def __init__(self, plant: GeneralizedPlayModel) -> None:
        if not isinstance(plant, GeneralizedPlayModel):
            raise TypeError("GeneralizedCompensator takes a GeneralizedPlayModel")
        object.__setattr__(self, "_plant", plant)
        object.__setattr__(self, "_comp", plant.inner.compensator())

    @property
    def plant(self) -> GeneralizedPlayModel:
        return self._plant

    def __call__(self, y: Any) -> np.ndarray:
        return self.simulate(y)[0]

    def simulate(self, y: Any, state: GeneralizedState | None = None) -> tuple[np.ndarray, Any]:
        y = as_vector(y, "y")
        if state is not None and not isinstance(state, GeneralizedState):
            raise TypeError(f"state must be a GeneralizedState, got {type(state).__name__}")
        w0, v0, inner = (0.0, 0.0, None) if state is None else (state.w, state.v_prev, state.inner)
        u, inner_out = self._comp.simulate(y, inner)
        step = np.diff(np.concatenate([[w0], u]))
        v = np.full(len(u), np.nan)
        up, down = step > 0, step < 0
        if up.any():
            v[up] = self._plant.rising.inverse(u[up])
        if down.any():
            v[down] = self._plant.falling.inverse(u[down])
        # where the target holds, the command holds (forward fill from v0)
        held = np.isnan(v)
        if held.any():
            idx = np.where(held, 0, np.arange(1, len(v) + 1))
            np.maximum.accumulate(idx, out=idx)
            v = np.where(held, np.concatenate([[v0], v])[idx], v)
        w_end = float(u[-1]) if len(u) else w0
        v_end = float(v[-1]) if len(v) else v0
        return v, GeneralizedState(w_end, inner_out, v_end)

    def stream(self, state: GeneralizedState | None = None) -> _BlockStream:
        return _BlockStream(self, state)

    def _params(self) -> dict[str, Any]:
        return {"type": "GeneralizedCompensator", "plant": self._plant._params()}

    def __reduce__(self) -> tuple[Any, ...]:
        return (GeneralizedCompensator, (self._plant,))

    def __repr__(self) -> str:
        return f"GeneralizedCompensator({self._plant!r})"


class _BlockStream:
    """Per-sample use of a model whose batch `simulate` carries its state exactly;
    `options` (such as fs) go to every `simulate` call."""

    def __init__(self, model: Any, state: Any = None, **options: Any) -> None:
        self._model, self._start, self._state = model, state, state
        self._options = options

    def step(self, x: float) -> float:
        y, self._state = self._model.simulate(
            np.array([as_real(x, "x")]), self._state, **self._options
        )
        return float(y[0])

    def process(self, block: Any) -> np.ndarray:
        y, self._state = self._model.simulate(block, self._state, **self._options)
        return y

    @property
    def state(self) -> Any:
        return self._state

    def reset(self) -> None:
        self._state = self._start


def _read(d: dict[str, Any]) -> Model:
    if d["type"] == "GeneralizedCompensator":
        return GeneralizedPlayModel(*_parts(d["plant"])).compensator()
    cls = GeneralizedPlayModel if d["type"] == "GeneralizedPlayModel" else GeneralizedStopModel
    return cls(*_parts(d))


def _parts(d: dict[str, Any]) -> tuple[Any, ...]:
    inner = d["inner"]
    return (
        inner["thresholds"],
        inner["weights"],
        envelope_from_dict(d["rising"]),
        envelope_from_dict(d["falling"]),
        inner["q"],
    )


READERS.update(GeneralizedPlayModel=_read, GeneralizedStopModel=_read, GeneralizedCompensator=_read)


def fit_generalized(
    u: np.ndarray,
    y: np.ndarray,
    n: int = 10,
    offset: bool = True,
    warmup: int = 0,
    thresholds: Any = None,
) -> tuple[GeneralizedPlayModel, float]:
    """Envelope outer, weights inner: one Tanh envelope g(u) = A tanh((u - c)/s) +
    A tanh(c/s) for both sides (g(0) = 0, A the input's reach), its softness s and centre
    c found by scipy, and for each the constrained linear fit of `fit_play` on g(u)."""
    from scipy.optimize import minimize

    from .identify import fit_play

    reach = float(np.max(np.abs(u))) or 1.0

    def envelope(x: np.ndarray) -> Tanh:
        s, c = reach * np.exp(x[0]), reach * x[1]
        return Tanh(reach, 1.0 / s, -c / s, reach * np.tanh(c / s))

    def inner(x: np.ndarray) -> Any:
        g = envelope(x)
        return fit_play(
            g(u), y, n=n, offset=offset, warmup=warmup, input_offset=0.0, thresholds=thresholds
        )

    def cost(x: np.ndarray) -> float:
        try:
            return inner(x).cost
        except ValueError:
            return np.inf

    best = None
    for x0 in ([0.5, 0.0], [0.0, 0.3], [0.0, -0.3], [1.5, 0.0]):
        res = minimize(cost, x0, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-12})
        if best is None or res.fun < best.fun:
            best = res
    assert best is not None
    g = envelope(best.x)
    f = inner(best.x)
    m = f.model
    return GeneralizedPlayModel(m.thresholds, m.weights, g, g, m.q), f.output_offset
