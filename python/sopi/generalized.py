"""The generalized Prandtl-Ishlinskii model for asymmetric and saturating hysteresis
(Al Janaideh, Rakheja, Su; the dissertation's [40]) and its generalized stop form (the
dissertation's future work 2), run in the core (rust/sopi-core/src/generalized.rs).

The generalized play operator of threshold r follows the band
w_k = max(g_l(v_k) - r, min(g_r(v_k) + r, w_{k-1})) between increasing envelopes
g_l <= g_r. It equals the classical play F_r applied to S_0[v], the generalized play of
threshold 0, so the model is a classical PI model of S_0[v]:

    y = q S_0[v] + sum_j p_j F_{r_j}[S_0[v]]        (GeneralizedPlayModel)
    y = q S_0[v] + sum_j g_j E_{s_j}[S_0[v]]        (GeneralizedStopModel)

Its compensator inverts the PI part exactly (4.10-4.14) and then the envelopes: where
the target of S_0 rises, v = g_l^{-1}; where it falls, v = g_r^{-1}; where it stays, v
holds. A target beyond a Tanh envelope's saturation gets the command of the nearest level
the envelope reaches.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import _core, _json
from ._arrays import as_real, as_vector
from ._family import Family, operator_unknowns
from ._state import PlayState, State, StopState
from .envelopes import Envelope, Tanh, as_envelope, from_spec
from .envelopes import from_dict as envelope_from_dict
from .models import CORE_KINDS, READERS, Model, PlayModel, StopModel, solver_options


class GeneralizedState(State):
    """State of a generalized model: `w`, the output of S_0 after the last sample, and
    `inner`, the state of the classical PI model acting on S_0[v]; `v_prev` is the last
    input. For a compensator, `w` is the S_0 output it has steered the plant to, `v_prev`
    the last command and `inner` the state of its stop model (the PI inverse). Layout of
    `to_array()`: [w, v_prev, inner...]."""

    __slots__ = ("_w", "_v_prev", "_inner")
    _w: float
    _v_prev: float
    _inner: PlayState | StopState

    def __init__(self, w: float, inner: PlayState | StopState, v_prev: float = 0.0) -> None:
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


class _GeneralizedBase(Model):
    """Shared by the models and the compensator: the core model, the wrapper of the PI
    model whose state sits after [w, v_prev], and the plant's envelopes."""

    __slots__ = ("_inner", "_rising", "_falling", "_state_model")
    _state_type = GeneralizedState
    _inner: PlayModel | StopModel
    _rising: Envelope
    _falling: Envelope
    _state_model: PlayModel | StopModel

    def _set_core(self, core: _core.Model) -> None:
        super()._set_core(core)
        inner, rising, falling, comp = _core.generalized_parts(core)
        wrap = PlayModel._wrap if inner.kind == "play" else StopModel._wrap
        object.__setattr__(self, "_inner", wrap(inner))
        object.__setattr__(self, "_rising", from_spec(*rising))
        object.__setattr__(self, "_falling", from_spec(*falling))
        state_model = self._inner if comp is None else StopModel._wrap(comp)
        object.__setattr__(self, "_state_model", state_model)

    def _encode(self, state: Any) -> np.ndarray:
        inner_type = self._state_model._state_type
        if not isinstance(state.inner, inner_type):
            raise TypeError(
                f"the inner state of a {type(self).__name__} must be a {inner_type.__name__}, "
                f"got {type(state.inner).__name__}"
            )
        inner = self._state_model._encode(state.inner)
        return np.concatenate([[state.w, state.v_prev], inner])

    def _state_from_flat(self, flat: np.ndarray) -> GeneralizedState:
        inner = self._state_model._state_from_flat(np.array(flat[2:]))
        return GeneralizedState(float(flat[0]), inner, float(flat[1]))

    @property
    def rising(self) -> Envelope:
        """g_l, the envelope S_0 follows while the input rises (the plant's)."""
        return self._rising

    @property
    def falling(self) -> Envelope:
        """g_r, the envelope S_0 follows while the input falls (the plant's)."""
        return self._falling


def _new(cls: type[_GeneralizedBase], stop: bool, args: tuple[Any, ...]) -> Any:
    thresholds, weights, rising, falling, q = args
    core = _core.generalized_new(
        as_vector(thresholds, "thresholds"),
        as_vector(weights, "weights"),
        as_real(q, "q"),
        as_envelope(rising, "rising")._spec(),
        as_envelope(falling, "falling")._spec(),
        stop,
    )
    return cls._wrap(core)


class _GeneralizedModel(_GeneralizedBase):
    __slots__ = ()

    _stop: bool  # a stop model inside (GeneralizedStopModel), else a play model

    def __init__(
        self,
        thresholds: ArrayLike,
        weights: ArrayLike,
        rising: Envelope,
        falling: Envelope,
        q: float = 0.0,
    ) -> None:
        args = (thresholds, weights, rising, falling, q)
        self._set_core(_new(type(self), self._stop, args)._core)

    @property
    def inner(self) -> PlayModel | StopModel:
        """The classical PI model acting on S_0[v]."""
        return self._inner

    @property
    def thresholds(self) -> np.ndarray:
        """The PI part's thresholds (read-only)."""
        return self._inner.thresholds

    @property
    def weights(self) -> np.ndarray:
        """The PI part's weights (read-only)."""
        return self._inner.weights

    @property
    def q(self) -> float:
        """The PI part's linear term (the weight of S_0 itself)."""
        return self._inner.q

    @property
    def n(self) -> int:
        """The number of operators of the PI part."""
        return self._inner.n

    def envelope_output(self, v: ArrayLike) -> np.ndarray:
        """S_0[v] from the zero state: the generalized play of threshold 0."""
        return _core.generalized_band(self._core, as_vector(v, "v"), 0.0)[0]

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


class GeneralizedPlayModel(_GeneralizedModel):
    """y = q S_0[v] + sum_j p_j F_{r_j}[S_0[v]]: asymmetric PI with envelope functions
    `rising` (g_l) and `falling` (g_r), g_l <= g_r increasing (`sopi.envelopes.Tanh`,
    `Linear`, `Table`; sample your own function with `Table.sample`). With g_l = g_r =
    identity it is the classical PlayModel. ParameterError when the envelopes cross."""

    __slots__ = ()
    _inner: PlayModel
    _stop = False

    def compensator(self, tol: float = 0.0, max_iter: int = 100) -> GeneralizedCompensator:
        """The exact inverse: the exact PI inverse in stop form, then the envelope inverses.
        NotInvertibleError when the PI part has no inverse (closed form: `tol` and
        `max_iter` do not apply)."""
        solver_options(tol, max_iter)  # checked, though the closed form needs neither
        return GeneralizedCompensator._wrap(self._core.compensator())

    def as_stop(self) -> GeneralizedStopModel:
        """The same map with the PI part as a stop model (2.17)."""
        stop = self._inner.as_stop()
        return GeneralizedStopModel(
            stop.thresholds, stop.weights, self._rising, self._falling, stop.q
        )


class GeneralizedStopModel(_GeneralizedModel):
    """y = q S_0[v] + sum_j g_j E_{s_j}[S_0[v]]: the generalized stop operator model, a
    classical stop model of the envelope output S_0[v]."""

    __slots__ = ()
    _inner: StopModel
    _stop = True

    def as_play(self) -> GeneralizedPlayModel:
        """The same map with the PI part as a play model (2.17)."""
        play = self._inner.as_play()
        return GeneralizedPlayModel(
            play.thresholds, play.weights, self._rising, self._falling, play.q
        )

    def compensator(self, tol: float = 0.0, max_iter: int = 100) -> GeneralizedCompensator:
        """The exact inverse of the same map (through its play form; closed form: `tol`
        and `max_iter` do not apply)."""
        solver_options(tol, max_iter)  # checked, though the closed form needs neither
        return GeneralizedCompensator._wrap(self._core.compensator())


class GeneralizedCompensator(_GeneralizedBase):
    """The inverse of a GeneralizedPlayModel: u = PI^{-1}[y_d] (exact, stop form), then
    v = g_l^{-1}(u) where u rises, g_r^{-1}(u) where it falls, the last v where it stays.
    Exact to rounding (`accuracy` 0) for reachable targets; a target beyond a Tanh
    envelope's saturation gets the command of the nearest level it reaches."""

    __slots__ = ()

    def __init__(self, plant: GeneralizedPlayModel) -> None:
        if not isinstance(plant, GeneralizedPlayModel):
            raise TypeError("GeneralizedCompensator takes a GeneralizedPlayModel")
        self._set_core(plant._core.compensator())

    @property
    def plant(self) -> GeneralizedPlayModel:
        """The model this compensator inverts."""
        return GeneralizedPlayModel._wrap(self._core.compensator())

    @property
    def accuracy(self) -> float:
        """|plant(command) - target| is at most this plus rounding: 0, exact."""
        return float(self._core.accuracy)

    def _params(self) -> dict[str, Any]:
        return {"type": "GeneralizedCompensator", "plant": self.plant._params()}

    def __reduce__(self) -> tuple[Any, ...]:
        return (GeneralizedCompensator, (self.plant,))

    def __repr__(self) -> str:
        return f"GeneralizedCompensator({self.plant!r})"


def _read(d: dict[str, Any]) -> Model:
    if d["type"] == "GeneralizedCompensator":
        plant = _json.obj(d, "plant", "GeneralizedPlayModel")
        return _json.within("plant", lambda: GeneralizedPlayModel(*_parts(plant))).compensator()
    cls = GeneralizedPlayModel if d["type"] == "GeneralizedPlayModel" else GeneralizedStopModel
    return cls(*_parts(d))


def _operators(d: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, float]:
    return _json.vector(d, "thresholds"), _json.vector(d, "weights"), _json.number(d, "q")


def _parts(d: dict[str, Any]) -> tuple[Any, ...]:
    inner = "StopModel" if d.get("type") == "GeneralizedStopModel" else "PlayModel"
    r, p, q = _json.within("inner", _operators, _json.obj(d, "inner", inner))
    rising = _json.within("rising", envelope_from_dict, _json.obj(d, "rising"))
    falling = _json.within("falling", envelope_from_dict, _json.obj(d, "falling"))
    return r, p, rising, falling, q


CORE_KINDS.update(
    {
        "generalized": GeneralizedPlayModel._wrap,
        "generalized-stop": GeneralizedStopModel._wrap,
        "generalized-inverse": GeneralizedCompensator._wrap,
    }
)
READERS.update(GeneralizedPlayModel=_read, GeneralizedStopModel=_read, GeneralizedCompensator=_read)


def _slope_solve(
    gram: np.ndarray, rhs: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """argmin ||B x - y|| over lower <= x <= upper from gram = B^T B, rhs = B^T y: the
    unconstrained solution when it lies in the box (the usual case, cheap), else the
    bounded solver."""
    from .identify import _bounded_lstsq

    scale = np.sqrt(np.diag(gram))
    scale[scale == 0] = 1.0
    gs = gram / np.outer(scale, scale)
    x = np.linalg.lstsq(gs, rhs / scale, rcond=1e-13)[0] / scale
    if np.all(x >= lower) and np.all(x <= upper):
        return x
    return _bounded_lstsq(gram, rhs, lower, upper)


#: The envelope search fits at most this many operators per trial (spread over the
#: thresholds); the final weights use all of them. A trial costs O(samples x n^2) for
#: the Gram matrix, so at n = 500 the search took minutes; the envelope it finds with 16
#: differs little (on a simulated stage the final residual at n = 30 and 100 was within
#: 0.2 % of the full search's).
_SEARCH_OPERATORS = 16


def fit_generalized(
    u: np.ndarray,
    y: np.ndarray,
    n: int = 10,
    offset: bool = True,
    warmup: int = 0,
    thresholds: ArrayLike | None = None,
) -> tuple[GeneralizedPlayModel, float]:
    """Envelope outer, weights inner: one Tanh envelope g(u) = A tanh((u - c)/s) +
    A tanh(c/s) for both sides (g(0) = 0, A the input's reach); its softness s and centre
    c by a coarse grid and then Nelder-Mead, and for each the constrained linear fit of
    the PI weights on S_0 = g(u) (as `fit_play`: every slope q + p_1 + ... + p_j at least
    1e-6 of the data's gain, so every model searched has a compensator). The operators
    come from the core; each trial costs one pass over the data and a small solve on
    the Gram matrix. The trials use at most 16 of the operators (`_SEARCH_OPERATORS`),
    the final weights all n."""
    from scipy.optimize import minimize

    from ._arrays import as_count
    from .identify import _auto_thresholds, _moving, _span, slope_design, with_still_operators

    n = as_count(n, "n")
    u, y = as_vector(u, "u"), as_vector(y, "y")
    reach = float(np.max(np.abs(u))) or 1.0
    yw = y[warmup:]
    yy = float(yw @ yw)
    gain = float(np.ptp(y) / np.ptp(u)) if np.ptp(u) > 0 else 0.0
    floor = 1e-6 * gain if gain > 0 else 1e-12
    given = None
    if thresholds is not None:
        given = as_vector(thresholds, "thresholds")
        given = given[given > 0] if given.size and given[0] == 0 else given

    def envelope(x: np.ndarray) -> Tanh:
        # softness within e^-3..e^3 of the reach and a centre within two softnesses of 0
        # keep the envelope's gain at 0 within a factor of about 300 of 1: unbounded, a
        # nearly linear envelope of tiny gain took PI weights of 1e8, whose compensator
        # missed by 1e-5 and whose slopes were lost to rounding
        s = reach * np.exp(np.clip(x[0], -3.0, 3.0))
        c = s * np.clip(x[1] * reach / s, -2.0, 2.0)
        return Tanh(reach, 1.0 / s, -c / s, reach * np.tanh(c / s))

    def solve(
        x: np.ndarray, search: bool = False
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, Tanh]:
        """The cost, the thresholds r, which of them are kept, the solution (slopes of
        the operators kept, the offset) and the envelope."""
        g = envelope(x)
        s0 = g(u)  # S_0 = g(u): one envelope for both sides
        if given is None:
            r = _auto_thresholds(s0, min(n, _SEARCH_OPERATORS) if search else n)
        elif search and len(given) > _SEARCH_OPERATORS:
            # a spread subset of the given thresholds for the search
            r = given[np.linspace(0, len(given) - 1, _SEARCH_OPERATORS).round().astype(int)]
        else:
            r = given
        # the PI part of S_0 in its slopes (every model searched is invertible); an
        # operator held still over the scored samples gets weight 0, as in `fit_play`
        F = PlayModel(r, np.zeros(len(r))).operators(s0)
        if search:
            # (the trials keep every operator: one held still is a constant, which the
            # offset's column spans already, and the ranges cost a third of a trial)
            keep = np.ones(len(r), dtype=bool)
        else:
            keep = _moving(F[warmup:], offset, _span(s0, warmup) if given is None else 0.0)
        B = slope_design(s0, r[keep], F if keep.all() else F[:, keep])[warmup:]
        if offset:
            B = np.column_stack([B, np.ones(len(B))])
        gram, rhs = B.T @ B, B.T @ yw
        lower = np.full(B.shape[1], floor)
        if offset:
            lower[-1] = -np.inf
        a = _slope_solve(gram, rhs, lower, np.full(B.shape[1], np.inf))
        # the residual itself, not yy - 2 a.rhs + a.G.a: with nearly collinear columns
        # (an envelope that saturates over most of the record) that expansion cancels to
        # noise, even below 0, and the search took such a model for the best one
        e = B @ a - yw
        return float(e @ e), r, keep, a, g

    def cost(x: np.ndarray) -> float:
        try:
            return solve(x, search=True)[0]
        except ValueError:
            return np.inf

    # a coarse grid over softness and centre, then Nelder-Mead from the best point
    grid = [(ls, c) for ls in (-0.5, 0.0, 0.5, 1.0, 1.5) for c in (-0.4, -0.2, 0.0, 0.2, 0.4)]
    x0 = np.array(min(grid, key=lambda x: cost(np.array(x))))
    res = minimize(
        cost,
        x0,
        method="Nelder-Mead",
        options={"xatol": 1e-4, "fatol": 1e-12 * (yy or 1.0), "maxfev": 200},
    )
    x = res.x if res.fun <= cost(x0) else x0
    _, r, keep, a, g = solve(x)
    slopes = a[: int(keep.sum()) + 1]
    c = float(a[-1]) if offset else 0.0
    pi = with_still_operators(r, keep, PlayModel(r[keep], np.diff(slopes), slopes[0]))
    return GeneralizedPlayModel(r, pi.weights, g, g, pi.q), c


FAMILY = Family(
    "generalized",
    fit_generalized,
    frozenset({"n", "thresholds"}),
    operator_unknowns(3),
    "the generalized PI model with one Tanh envelope for both sides",
)
