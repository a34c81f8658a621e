"""The rate-dependent PI model (the dissertation's future work 3): play thresholds that
widen with the input's rate, for fast inputs,

    y = q v + sum_j p_j F_{r_j + c |dv/dt|}[v],   dv/dt ~ (v_k - v_{k-1}) fs,

with the rate gain c in threshold per (unit/s) and fs the sample rate (Hz). Every
threshold moves by the same amount, so the gaps never shrink; for q > 0, weights >= 0
and c fs < 1 the next output rises with the next input (slope >= q), and the
compensator is the core's generic solver on that one-step map: exact to rounding
(rust/sopi-core/src/rate.rs).

The sample rate belongs to the model (`fs=` when building it, or `m.at(fs)`), which is
what `sopi.series`, `sopi.Bank` and `Stream` need; calls may also pass `fs=` to run the
same model at another rate.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Self, overload

import numpy as np
from numpy.typing import ArrayLike

from . import _core, _json
from ._arrays import as_count, as_rate, as_real, as_vector, frozen
from ._family import Family, operator_unknowns
from ._state import State, _PlayMemoryState
from .errors import LengthMismatchError, MissingSampleRateError
from .models import CORE_KINDS, READERS, Model, States, Stream, solver_options


class RateState(_PlayMemoryState):
    """State of a rate-dependent model (or of its compensator): the play outputs `z` and
    the previous input `v_prev` of the plant, laid out as [z..., v_prev]. Zero initially."""

    __slots__ = ()


class _RateBase(Model):
    __slots__ = ("_thresholds", "_weights", "_q", "_gain", "_fs", "_at")
    _state_type = RateState
    _thresholds: np.ndarray
    _weights: np.ndarray
    _q: float
    _gain: float
    _fs: float | None
    _at: _core.Model | None

    def __init__(
        self,
        thresholds: ArrayLike,
        weights: ArrayLike,
        q: float = 0.0,
        rate_gain: float = 0.0,
        fs: float | None = None,
    ) -> None:
        self._setup(thresholds, weights, q, rate_gain, fs)

    def _setup(self, thresholds: Any, weights: Any, q: Any, rate_gain: Any, fs: Any) -> None:
        rate = None if fs is None else as_rate(fs)
        # built at 1 Hz when the model has no rate yet: that validates the parameters
        plant = _core.rate_model(
            as_vector(thresholds, "thresholds"),
            as_vector(weights, "weights"),
            as_real(q, "q"),
            as_real(rate_gain, "rate_gain"),
            1.0 if rate is None else rate,
        )
        self._adopt(plant, rate)

    def _adopt(self, core: _core.Model, rate: float | None) -> None:
        r, p, q, gain, fs = _core.rate_parameters(core)
        object.__setattr__(self, "_thresholds", frozen(r))
        object.__setattr__(self, "_weights", frozen(p))
        object.__setattr__(self, "_q", q)
        object.__setattr__(self, "_gain", gain)
        object.__setattr__(self, "_fs", None if rate is None else fs)
        at = None if rate is None else self._from_plant(core)
        object.__setattr__(self, "_at", at)

    def _from_plant(self, plant: _core.Model) -> _core.Model:
        return plant

    @classmethod
    def _wrap(cls, core: _core.Model) -> Any:
        obj = cls.__new__(cls)
        obj._adopt(core, _core.rate_parameters(core)[4])
        return obj

    @property
    def _core(self) -> _core.Model:
        core = self._at
        if core is None:
            raise MissingSampleRateError(
                f"this {type(self).__name__} has no sample rate: pass fs= (Hz) to the call, "
                "or give the model one (fs= when building it, or m.at(fs))"
            )
        return core

    # -- parameters -------------------------------------------------------------------
    @property
    def thresholds(self) -> np.ndarray:
        """The play thresholds r_j at rate 0 (read-only)."""
        return self._thresholds

    @property
    def weights(self) -> np.ndarray:
        """The operator weights p_j (read-only)."""
        return self._weights

    @property
    def q(self) -> float:
        """The linear term."""
        return self._q

    @property
    def n(self) -> int:
        """The number of play operators."""
        return len(self._thresholds)

    @property
    def rate_gain(self) -> float:
        """c: threshold added per unit/s of input rate."""
        return self._gain

    @property
    def fs(self) -> float | None:
        """The model's sample rate (Hz), or None when every call passes fs=."""
        return self._fs

    def at(self, fs: float) -> Self:
        """The same model at sample rate `fs` (Hz): what `sopi.series`, `sopi.Bank` and
        `stream()` without fs= need."""
        return type(self)(self._thresholds, self._weights, self._q, self._gain, fs=fs)

    def _with(self, fs: float | None) -> Self:
        if fs is None:
            return self
        rate = as_rate(fs)
        return self if rate == self._fs else self.at(rate)

    # -- evaluation: fs= per call, else the model's -------------------------------------
    def __call__(self, v: ArrayLike, fs: float | None = None) -> np.ndarray:
        """The output for `v` (1-D, or channels x samples) sampled at `fs` Hz (default:
        the model's), from the zero state."""
        return Model.__call__(self._with(fs), v)

    @overload
    def simulate(
        self, v: ArrayLike, state: State, fs: float | None = None
    ) -> tuple[np.ndarray, State]: ...
    @overload
    def simulate(
        self, v: ArrayLike, state: Sequence[State], fs: float | None = None
    ) -> tuple[np.ndarray, tuple[State, ...]]: ...
    @overload
    def simulate(
        self, v: ArrayLike, state: None = None, fs: float | None = None
    ) -> tuple[np.ndarray, States]: ...

    def simulate(
        self,
        v: ArrayLike,
        state: State | Sequence[State] | None = None,
        fs: float | None = None,
    ) -> tuple[np.ndarray, States]:
        """(output, final state) for `v` sampled at `fs` Hz (default: the model's), from
        `state` (default: zero); chunked runs equal the whole run bit for bit."""
        return Model.simulate(self._with(fs), v, state)

    def stream(self, state: State | None = None, fs: float | None = None) -> Stream:
        """A per-sample stream at `fs` Hz (default: the model's) from `state`."""
        return Model.stream(self._with(fs), state)

    def step(self, state: State | None, x: float, fs: float | None = None) -> tuple[float, State]:
        """(y, next state) for one sample `x` at `fs` Hz (default: the model's), without
        side effects."""
        return Model.step(self._with(fs), state, x)

    # -- states ---------------------------------------------------------------------------
    def zero_state(self) -> RateState:
        """The state before the first sample: every operator output 0, v_prev = 0."""
        return RateState(np.zeros(self.n), 0.0)

    def state_from_array(self, a: ArrayLike) -> RateState:
        """The state whose `to_array()` is `a` ([z_1, ..., z_n, v_prev]), checked."""
        flat = as_vector(a, "state array").copy()
        if len(flat) != self.n + 1:
            raise LengthMismatchError(
                f"length mismatch: a {type(self).__name__} state has {self.n + 1} values, "
                f"got {len(flat)}"
            )
        r, p, q, gain, fs = self._thresholds, self._weights, self._q, self._gain, self._fs
        _core.rate_model(r, p, q, gain, fs or 1.0).check_state(flat)
        return self._state_from_flat(flat)

    def _state_from_flat(self, flat: np.ndarray) -> RateState:
        return RateState(flat[:-1], flat[-1])

    # -- serialisation --------------------------------------------------------------------
    def _params(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "type": type(self).__name__,
            "thresholds": [float(x) for x in self._thresholds],
            "weights": [float(x) for x in self._weights],
            "q": float(self._q),
            "rate_gain": float(self._gain),
        }
        if self._fs is not None:
            d["fs"] = float(self._fs)
        return d

    def __reduce__(self) -> tuple[Any, ...]:
        return (_read, (self._params(),))

    def __repr__(self) -> str:
        fs = "" if self._fs is None else f", fs={self._fs!r}"
        return (
            f"{type(self).__name__}(thresholds={self._thresholds.tolist()!r}, "
            f"weights={self._weights.tolist()!r}, q={self._q!r}, rate_gain={self._gain!r}{fs})"
        )


class RateDependentPlayModel(_RateBase):
    """y = q v + sum_j p_j F_{r_j + rate_gain |dv/dt|}[v] at sample rate fs (Hz).

    Thresholds: finite, strictly increasing, >= 0; weights finite; rate_gain >= 0
    (threshold per unit/s). `fs` is optional: without it every call passes fs=.
    rate_gain = 0 is the classical `PlayModel`."""

    __slots__ = ()

    def operators(
        self, v: ArrayLike, fs: float | None = None, state: State | None = None
    ) -> np.ndarray:
        """Each rate-dependent play operator's output, shape (len(v), n), at `fs` Hz
        (default: the model's) from `state` (default: zero)."""
        m = self._with(fs)
        out, _ = _core.rate_operators(m._core, as_vector(v, "v"), m._flat_state(state))
        return out

    def compensator(self, tol: float = 0.0, max_iter: int = 100) -> RateDependentCompensator:
        """The exact inverse, the plant's one-step map solved piece by piece (needs q > 0,
        weights >= 0 and rate_gain * fs < 1, else NotInvertibleError, at once when the
        model has an fs, else when called at one). Every target that some finite command
        reaches is met to rounding. A target beyond every finite command's output (only
        near the float range, |y| ~ 1e308, since q > 0) saturates at the reachable bound:
        the command of the nearest output a finite command reaches, finite and with a
        finite output, never a silent 0. Limits of a real amplifier (a 100 V supply) are
        not part of the model: clip the commands to them. (`tol` and `max_iter` do not
        apply.)"""
        solver_options(tol, max_iter)  # checked, though the closed form needs neither
        return RateDependentCompensator(
            self._thresholds, self._weights, self._q, self._gain, fs=self._fs
        )


class RateDependentCompensator(_RateBase):
    """The exact inverse of a `RateDependentPlayModel` (build it with
    `plant.compensator()`): desired output in, input out. Its state is the plant's, as
    driven by the commands."""

    __slots__ = ()

    @overload
    def simulate(
        self, y: ArrayLike, state: State, fs: float | None = None
    ) -> tuple[np.ndarray, State]: ...
    @overload
    def simulate(
        self, y: ArrayLike, state: Sequence[State], fs: float | None = None
    ) -> tuple[np.ndarray, tuple[State, ...]]: ...
    @overload
    def simulate(
        self, y: ArrayLike, state: None = None, fs: float | None = None
    ) -> tuple[np.ndarray, States]: ...

    def simulate(
        self,
        y: ArrayLike,
        state: State | Sequence[State] | None = None,
        fs: float | None = None,
    ) -> tuple[np.ndarray, States]:
        """(commands, final state) for the desired outputs `y` sampled at `fs` Hz (default:
        the compensator's), from `state` (the plant's; default: zero)."""
        return Model.simulate(self._with(fs), y, state)

    def _from_plant(self, plant: _core.Model) -> _core.Model:
        if plant.kind == "rate-dependent-inverse":
            return plant
        return plant.compensator()

    @property
    def plant(self) -> RateDependentPlayModel:
        """The plant this compensator inverts."""
        return RateDependentPlayModel(
            self._thresholds, self._weights, self._q, self._gain, fs=self._fs
        )

    @property
    def accuracy(self) -> float:
        """The stated accuracy: 0 (targets are met to rounding)."""
        return 0.0


def _read(d: dict[str, Any]) -> Model:
    cls = (
        RateDependentPlayModel
        if d["type"] == "RateDependentPlayModel"
        else RateDependentCompensator
    )
    # files written before the model carried its sample rate have no "fs"
    return cls(
        _json.vector(d, "thresholds"),
        _json.vector(d, "weights"),
        _json.number(d, "q"),
        _json.number(d, "rate_gain"),
        fs=_json.optional_number(d, "fs"),
    )


CORE_KINDS.update(
    {
        "rate-dependent": RateDependentPlayModel._wrap,
        "rate-dependent-inverse": RateDependentCompensator._wrap,
    }
)
READERS.update(RateDependentPlayModel=_read, RateDependentCompensator=_read)


def fit_rate_dependent(
    u: np.ndarray,
    y: np.ndarray,
    fs: float,
    n: int = 10,
    offset: bool = True,
    warmup: int = 0,
    thresholds: ArrayLike | None = None,
) -> tuple[RateDependentPlayModel, float]:
    """(model at `fs`, output offset): the rate gain outer (a bounded scalar search), the
    weights inner (linear least squares on the rate-dependent operator matrix).

    Only invertible models with a margin are searched, so the fit always has a
    compensator: rate_gain * fs <= 0.9 and within 0.9 of 1/2 + q / (2 sum p), where its
    inverse stays stable, weights >= 0 and q >= 1e-3 times the data's overall slope. Use
    data at several rates (frequencies), or the gain is not
    identifiable (data from a rate-independent plant give a small or zero gain). On a
    recording longer than twice 100 000 samples the gain is searched on every stride-th
    sample (the operators still run over all), the weights then solved on all."""
    from scipy.optimize import minimize_scalar

    from .identify import _SEARCH_ROWS, _auto_thresholds, _bounded_lstsq, _moving

    fs = as_rate(fs)
    n = as_count(n, "n", minimum=0)
    u, y = as_vector(u, "u"), as_vector(y, "y")
    r = _auto_thresholds(u, n) if thresholds is None else as_vector(thresholds, "thresholds")
    zeros = np.zeros(len(r))
    uw, yw = u[warmup:], y[warmup:]
    span = float(np.ptp(uw))
    slope = abs(float(np.ptp(yw))) / span if span > 0 else 0.0
    q_min = 1e-3 * slope if slope > 0 else 1e-12
    lower_parts: list[ArrayLike] = [[q_min], zeros]
    if offset:
        lower_parts.append([-np.inf])
    lower = np.concatenate(lower_parts)
    upper = np.full(len(lower), np.inf)
    ones = [np.ones(len(uw))] if offset else []

    def solve(gain: float, stride: int = 1, search: bool = False) -> tuple[float, np.ndarray]:
        """(cost, parameters) at `gain`, on every stride-th sample; operators held still
        or barely moved past the warmup get weight 0, as in `fit_play` (`_moving`), but in
        the gain search's trials (the ranges over 10^6 samples had doubled that fit)."""
        F, _ = _core.rate_operators(_core.rate_model(r, zeros, 0.0, gain, fs), u)
        if search:
            keep = np.ones(len(r), dtype=bool)
        else:
            keep = _moving(F[warmup:], offset, span if thresholds is None else 0.0)
        used = np.concatenate([[True], keep, [True] * len(ones)])
        rows = slice(None, None, stride)
        yr = yw[rows]
        Fw = F[warmup:][rows]
        B = np.column_stack([uw[rows], Fw if keep.all() else Fw[:, keep], *(o[rows] for o in ones)])
        gram, rhs = B.T @ B, B.T @ yr
        x = np.zeros(len(used))
        x[used] = _bounded_lstsq(gram, rhs, lower[used], upper[used])
        return float(np.sum((B @ x[used] - yr) ** 2)), x

    rate = float(np.max(np.abs(np.diff(u)))) * fs if len(u) > 1 else 0.0
    reach = float(np.max(np.abs(u))) or 1.0
    # the gain at which thresholds grow by the input's reach at its fastest rate, within
    # the invertible range with a margin
    top = 0.9 / fs if rate == 0 else min(reach / rate, 0.9 / fs)
    # a long recording's gain searched on every stride-th sample (the operators still run
    # over all of them), the weights then solved on all
    stride = max(1, len(yw) // _SEARCH_ROWS)
    res = minimize_scalar(
        lambda g: solve(g, stride, search=True)[0],
        bounds=(0.0, top),
        method="bounded",
        options={"xatol": top * 1e-9},
    )
    gain = min(max(float(res.x), 0.0), top)
    cost, x = solve(gain)
    cost0, x0 = solve(0.0)
    if cost0 <= cost:
        gain, x = 0.0, x0
    # The inverse amplifies a command's rounding from sample to sample once
    # rate_gain * fs > 1/2 + q / (2 sum p) (property tests found errors growing 7.7 times a
    # sample): keep the gain within 0.9 of that bound too, refitting the weights.
    for _ in range(3):
        q = max(float(x[0]), q_min)
        total = float(np.sum(np.maximum(x[1 : len(r) + 1], 0.0)))
        stable = 0.9 * (0.5 + q / (2 * total)) / fs if total > 0 else top
        if gain <= stable:
            break
        gain = stable
        cost, x = solve(gain)
    else:
        # the weights moved the bound again: 0.45 is within 0.9 of it whatever they are
        if gain > 0.45 / fs:
            gain = 0.45 / fs
            cost, x = solve(gain)
    q = max(float(x[0]), q_min)
    p = np.maximum(x[1 : len(r) + 1], 0.0)
    c = float(x[-1]) if offset else 0.0
    return RateDependentPlayModel(r, p, q, gain, fs=fs), c


FAMILY = Family(
    "rate-dependent",
    fit_rate_dependent,
    frozenset({"n", "thresholds"}),
    operator_unknowns(3, least=0),
    "PI thresholds growing with the input rate (needs fs); fit it on several frequencies",
    needs_fs=True,
)
