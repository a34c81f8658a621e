"""The modified Prandtl-Ishlinskii model (Kuhnen 2003): a play model followed by a
superposition of one-sided dead-zone operators, for asymmetric loops.

    y = sum_i d_i S_{z_i}[x],   x = PI[v],
    S_z(x) = max(x - z, 0) for z > 0,  x for z = 0,  min(x - z, 0) for z < 0.

The dead-zone part is memoryless, piecewise linear and increasing when every slope (the
partial sums of d from z = 0 outwards, on each side) is positive; its inverse is again a
dead-zone superposition (thresholds at the images of the kinks, slopes the reciprocals),
so the compensator is exact. Both run in the Rust core (rust/sopi-core/src/modified.rs).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import _core, _json
from ._arrays import as_count, as_flag, as_real_array, as_vector, frozen
from ._family import Family, operator_unknowns, unit_scales
from ._state import PlayState, StopState
from .errors import LengthMismatchError, NonFiniteError, NotInvertibleError, ParameterError
from .identify import slope_design
from .models import CORE_KINDS, READERS, Model, PlayModel, StopModel, solver_options


class DeadZone:
    """sum_i d_i S_{z_i}(x) with thresholds z (strictly increasing, containing 0)."""

    __slots__ = ("z", "d")

    def __init__(self, thresholds: ArrayLike, weights: ArrayLike) -> None:
        z, d = (
            as_vector(thresholds, "dead-zone thresholds"),
            as_vector(weights, "dead-zone weights"),
        )
        if len(z) != len(d):
            raise LengthMismatchError(
                f"length mismatch: {len(z)} dead-zone thresholds, {len(d)} weights"
            )
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(d))):
            raise NonFiniteError("dead-zone thresholds and weights must be finite")
        if np.any(np.diff(z) <= 0):
            raise ParameterError("dead-zone thresholds must be strictly increasing")
        if not np.any(z == 0):
            raise ParameterError("dead-zone thresholds must contain 0 (the linear part)")
        self.z, self.d = frozen(z.copy()), frozen(d.copy())

    def slopes(self) -> tuple[np.ndarray, np.ndarray]:
        """Slopes outward from 0: on the right of z_i >= 0 and on the left of z_i <= 0."""
        s = _core.dead_zone_slopes(self.z, self.d)
        i0 = int(np.flatnonzero(self.z == 0)[0])
        return s[i0:], s[: i0 + 1][::-1]

    def check_increasing(self) -> None:
        """NotInvertibleError unless every slope is positive."""
        right, left = self.slopes()
        if np.any(right <= 0) or np.any(left <= 0):
            raise NotInvertibleError(
                "the dead-zone superposition is not increasing (a partial sum of its weights "
                "from z = 0 outwards is <= 0), so it has no inverse"
            )

    def __call__(self, x: ArrayLike) -> np.ndarray:
        """The value at every element of x (any shape)."""
        a = as_real_array(x, "x")
        return _core.dead_zone_eval(self.z, self.d, a.ravel()).reshape(a.shape)

    def inverse(self) -> DeadZone:
        """The inverse superposition: thresholds at the images of the kinks, weights the
        changes of the inverse slope (1/slope) outward from 0. NotInvertibleError when a
        slope is <= 0."""
        self.check_increasing()
        z, d, _ = _core.dead_zone_inverse(self.z, self.d)
        return DeadZone(z, d)

    def to_dict(self) -> dict[str, Any]:
        return {"thresholds": self.z.tolist(), "weights": self.d.tolist()}

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, DeadZone)
            and np.array_equal(self.z, other.z)
            and np.array_equal(self.d, other.d)
        )

    def __hash__(self) -> int:
        return hash((self.z.tobytes(), self.d.tobytes()))

    def __reduce__(self) -> tuple[Any, ...]:
        return (DeadZone, (np.array(self.z), np.array(self.d)))

    def __repr__(self) -> str:
        return f"DeadZone(thresholds={self.z.tolist()!r}, weights={self.d.tolist()!r})"


class ModifiedPlayModel(Model):
    """y = sum_i d_i S_{z_i}[plant(v)]: a PlayModel followed by one-sided dead zones
    (Kuhnen's modified PI). `thresholds` and `weights` are the dead zones'. Its state is
    the play model's (a `PlayState`)."""

    __slots__ = ("_plant", "_dz")
    _state_type = PlayState
    _plant: PlayModel
    _dz: DeadZone

    def __init__(self, plant: PlayModel, thresholds: ArrayLike, weights: ArrayLike) -> None:
        if not isinstance(plant, PlayModel):
            raise TypeError(f"plant must be a PlayModel, got {type(plant).__name__}")
        dz = DeadZone(thresholds, weights)
        self._set_core(_core.new_modified(plant._core, dz.z, dz.d))
        object.__setattr__(self, "_plant", plant)
        object.__setattr__(self, "_dz", dz)

    @classmethod
    def _wrap(cls, core: _core.Model) -> ModifiedPlayModel:
        plant, z, d = _core.modified_parts(core)
        obj = super()._wrap(core)
        object.__setattr__(obj, "_plant", PlayModel._wrap(plant))
        object.__setattr__(obj, "_dz", DeadZone(z, d))
        return obj

    @property
    def plant(self) -> PlayModel:
        """The play model acting first."""
        return self._plant

    @property
    def dead_zone(self) -> DeadZone:
        """The dead zones acting on the play model's output."""
        return self._dz

    def _state_from_flat(self, flat: np.ndarray) -> PlayState:
        return self._plant._state_from_flat(flat)

    def _encode(self, state: Any) -> np.ndarray:
        return self._plant._encode(state)

    def compensator(self, tol: float = 0.0, max_iter: int = 100) -> ModifiedCompensator:
        """The exact inverse: the inverse dead zones, then the play inverse (4.10-4.14).
        NotInvertibleError when either part has no inverse (closed form: `tol` and
        `max_iter` do not apply)."""
        solver_options(tol, max_iter)  # checked, though the closed form needs neither
        return ModifiedCompensator(self)

    def _params(self) -> dict[str, Any]:
        return {"type": "ModifiedPlayModel", "plant": self._plant._params(), **self._dz.to_dict()}

    def __reduce__(self) -> tuple[Any, ...]:
        return (ModifiedPlayModel, (self._plant, np.array(self._dz.z), np.array(self._dz.d)))

    def __repr__(self) -> str:
        return (
            f"ModifiedPlayModel({self._plant!r}, thresholds={self._dz.z.tolist()!r}, "
            f"weights={self._dz.d.tolist()!r})"
        )


class ModifiedCompensator(Model):
    """The exact inverse of a ModifiedPlayModel: x = DZ^{-1}(y_d), then v = PI^{-1}[x]
    (the play inverse in stop form). Its state is that stop model's (a `StopState`)."""

    __slots__ = ("_model", "_comp")
    _state_type = StopState
    _model: ModifiedPlayModel
    _comp: StopModel

    def __init__(self, model: ModifiedPlayModel) -> None:
        if not isinstance(model, ModifiedPlayModel):
            raise TypeError(
                f"ModifiedCompensator takes a ModifiedPlayModel, got {type(model).__name__}"
            )
        self._setup(model._core.compensator(), model)

    def _setup(self, core: _core.Model, model: ModifiedPlayModel) -> None:
        self._set_core(core)
        object.__setattr__(self, "_model", model)
        object.__setattr__(self, "_comp", model.plant.compensator())

    @classmethod
    def _wrap(cls, core: _core.Model) -> ModifiedCompensator:
        plant, z, d = _core.modified_parts(core)
        obj = cls.__new__(cls)
        obj._setup(core, ModifiedPlayModel(PlayModel._wrap(plant), z, d))
        return obj

    @property
    def plant(self) -> ModifiedPlayModel:
        """The model this compensator inverts."""
        return self._model

    @property
    def dead_zone(self) -> DeadZone:
        """The inverse dead zones, acting first."""
        return self._model.dead_zone.inverse()

    @property
    def stop(self) -> StopModel:
        """The play part's exact inverse in stop form, acting second."""
        return self._comp

    def _state_from_flat(self, flat: np.ndarray) -> StopState:
        return self._comp._state_from_flat(flat)

    def _encode(self, state: Any) -> np.ndarray:
        return self._comp._encode(state)

    def _params(self) -> dict[str, Any]:
        return {"type": "ModifiedCompensator", "model": self._model._params()}

    def __reduce__(self) -> tuple[Any, ...]:
        return (ModifiedCompensator, (self._model,))

    def __repr__(self) -> str:
        return f"ModifiedCompensator({self._model!r})"


def _read(d: dict[str, Any]) -> Model:
    if d["type"] == "ModifiedCompensator":
        model = _json.obj(d, "model", "ModifiedPlayModel")
        return _json.within("model", _read_plant, model).compensator()
    return _read_plant(d)


def _read_plant(d: dict[str, Any]) -> ModifiedPlayModel:
    plant = _json.within("plant", _read_play, _json.obj(d, "plant", "PlayModel"))
    return ModifiedPlayModel(plant, _json.vector(d, "thresholds"), _json.vector(d, "weights"))


def _read_play(d: dict[str, Any]) -> PlayModel:
    return PlayModel(
        _json.vector(d, "thresholds"), _json.vector(d, "weights"), _json.number(d, "q")
    )


CORE_KINDS.update(
    {"modified": ModifiedPlayModel._wrap, "modified-inverse": ModifiedCompensator._wrap}
)
READERS.update(ModifiedPlayModel=_read, ModifiedCompensator=_read)


# -- identification -----------------------------------------------------------------------
#: Slopes of both parts stay above this fraction of their scale, so a fitted model always
#: has a compensator (its inverse's slopes stay finite and representable).
_MARGIN = 1e-6


def _zones_for(x: np.ndarray, zones: int) -> np.ndarray:
    """`zones` thresholds on each side of 0, spread over the range of x on that side; a
    side that x reaches by less than 1e-3 of its reach (none, or a measured input's noise
    about its start) gets them over the reach instead: zones a noise's width apart took
    slopes of 1e12 and left the fit without an inverse."""
    reach = float(np.max(np.abs(x))) or 1.0
    hi = float(np.max(x)) if np.max(x) > 1e-3 * reach else reach
    lo = -float(np.min(x)) if -np.min(x) > 1e-3 * reach else reach
    k = np.arange(1, zones + 1) / (zones + 1)
    return np.concatenate([-lo * k[::-1], [0.0], hi * k])


def _segment(z: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The index of the dead-zone piece (as in `DeadZone` slopes) that holds each x."""
    j = np.searchsorted(z, x, side="right")
    return np.where(x >= 0, j - 1, j)


def _normal(
    blocks: list[np.ndarray], r: np.ndarray, column: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """J^T J and J^T r for J the blocks side by side and then `column` (the offset's),
    block by block: stacking a million rows into one matrix first costs more than the
    products."""
    G = np.block([[a.T @ b for b in blocks] for a in blocks])
    g = np.concatenate([b.T @ r for b in blocks])
    if column is not None:
        s = np.concatenate([column @ b for b in blocks])
        G = np.block([[G, s[:, None]], [s[None, :], np.array([[float(column @ column)]])]])
        g = np.append(g, column @ r)
    return G, g


def _lstsq(
    A: np.ndarray,
    y: np.ndarray,
    lower: np.ndarray,
    weights: np.ndarray | None = None,
    offset: bool = False,
) -> np.ndarray:
    """Bounded least squares for A x (+ an offset) ~ y, each row weighted by `weights`."""
    from .identify import _bounded_lstsq

    if weights is None:
        G, g = _normal([A], y, np.ones(len(y)) if offset else None)
    else:  # the offset column is weighted like the rest
        G, g = _normal([A * weights[:, None]], y * weights, weights if offset else None)
    return _bounded_lstsq(G, g, lower, np.full(len(g), np.inf))


#: The most dead zones per side that `fit_modified` spreads itself.
MAX_ZONES = 32


def fit_modified(
    u: np.ndarray,
    y: np.ndarray,
    n: int = 10,
    zones: int = 3,
    offset: bool = True,
    warmup: int = 0,
    iterations: int = 20,
    thresholds: ArrayLike | None = None,
    dead_zones: ArrayLike | None = None,
    refine: bool = True,
) -> tuple[ModifiedPlayModel, float]:
    """Alternating linear least squares, each step linear in its parameters: the dead-zone
    slopes on the core's design matrix of the dead zones at PI[u], then the play slopes on
    the play operator matrix (computed once), weighted by the dead zones' slope at their
    target DZ^{-1}(y - c); then (refine=True) a joint nonlinear least-squares refinement
    of both with the analytic Jacobian. Both parts are fitted in their slopes, bounded
    below by a margin, so the fitted model always has an exact compensator. Dead-zone
    thresholds: `dead_zones` (containing 0), or `zones` on each side of 0 spread over the
    range of PI[u]; play thresholds: `thresholds` or spread over the input's range. On a
    recording longer than twice 100 000 samples the alternating steps (and a first
    refinement) run on every stride-th sample, about 100 000 of them; the refinement
    then runs on all. The fit runs on u and y in units of their own ranges (its floors
    and starting points hold at any scale), its parameters scaled back."""
    refine = as_flag(refine, "refine")
    u = as_vector(u, "u")
    y = as_vector(y, "y")
    # checked as given, before the scaling below (its messages had named scaled values)
    if thresholds is not None:
        thresholds = as_vector(thresholds, "thresholds")
        PlayModel(thresholds, np.zeros(len(thresholds)))
    if dead_zones is not None:
        dead_zones = as_vector(dead_zones, "dead_zones")
        DeadZone(dead_zones, np.ones(len(dead_zones)))
    us, ys = unit_scales(u, y, warmup)
    m, c = _fit_modified_unit(
        u / us,
        y / ys,
        n,
        zones,
        offset,
        warmup,
        iterations,
        None if thresholds is None else as_vector(thresholds, "thresholds") / us,
        None if dead_zones is None else as_vector(dead_zones, "dead_zones") / ys,
        refine,
    )
    # PI(u) = ys PI_n(u / us), DZ(x) = ys DZ_n(x / ys): y = ys DZ_n(PI_n(u / us))
    pi, dz = m.plant, m.dead_zone
    g = ys / us
    plant = PlayModel(pi.thresholds * us, pi.weights * g, pi.q * g)
    return ModifiedPlayModel(plant, dz.z * ys, dz.d), c * ys


def _fit_modified_unit(
    u: np.ndarray,
    y: np.ndarray,
    n: int,
    zones: int,
    offset: bool,
    warmup: int,
    iterations: int,
    thresholds: np.ndarray | None,
    dead_zones: np.ndarray | None,
    refine: bool,
) -> tuple[ModifiedPlayModel, float]:
    from .identify import _SEARCH_ROWS, _auto_thresholds, _moving, _span, with_still_operators

    n = as_count(n, "n", minimum=0)
    if thresholds is None:
        r = _auto_thresholds(u, n) if n else np.zeros(0)
    else:
        r = as_vector(thresholds, "thresholds")
        r = r[r > 0] if r.size and r[0] == 0 else r  # r = 0 is the linear term already
    fixed = None
    if dead_zones is not None:
        fixed = DeadZone(dead_zones, np.ones(len(as_vector(dead_zones, "dead_zones")))).z
    else:
        zones = as_count(zones, "zones", minimum=0)
        if zones > MAX_ZONES:
            # each zone is a column of every refinement step: 64 took 17 s on 1500 samples
            raise ParameterError(
                f"zones = {zones} per side is more than the fit places ({MAX_ZONES}; beyond "
                "10 the error hardly changes): give fewer, or place them with dead_zones="
            )
    iterations = as_count(iterations, "iterations")
    # an operator held still over the scored samples gets weight 0, as in `fit_play`: its
    # constant is not determined by the record, and whatever the solver gave it (weights
    # of 7-24 on a decaying record) mispredicted every input that moves it
    full = r
    F = PlayModel(r, np.zeros(len(r))).operators(u)
    keep = _moving(F[warmup:], offset, _span(u, warmup) if thresholds is None else 0.0)
    r = r[keep]
    B = slope_design(u, r, F[:, keep])
    Bw, yw = B[warmup:], y[warmup:]
    # Long recordings: the alternating steps and a first refinement on every stride-th
    # sample, then the refinement on all of them from there (a few steps)
    stride = max(1, len(yw) // _SEARCH_ROWS)
    Bs, ys = (Bw, yw) if stride == 1 else (Bw[::stride], yw[::stride])
    gain = float(np.ptp(yw)) / (float(np.ptp(u)) or 1.0) or 1.0
    floor_a, floor_b = _MARGIN * gain, _MARGIN

    def lower(k: int, floor: float) -> np.ndarray:
        lo = np.full(k + bool(offset), floor)
        if offset:
            lo[-1] = -np.inf
        return lo

    # start: the dead zones as the identity, the play part fitted to y directly
    sol = _lstsq(Bs, ys, lower(B.shape[1], floor_a), offset=offset)
    a = np.maximum(sol[: B.shape[1]], floor_a)
    c = float(sol[-1]) if offset else 0.0
    best: tuple[float, np.ndarray, np.ndarray, np.ndarray, float] | None = None
    for _ in range(iterations):
        x = B @ a if stride == 1 else Bs @ a
        z = fixed if fixed is not None else _zones_for(x, zones)
        D = _core.dead_zone_design(z, np.ascontiguousarray(x[warmup:] if stride == 1 else x))
        sol = _lstsq(D, ys, lower(len(z), floor_b), offset=offset)
        b = np.maximum(sol[: len(z)], floor_b)
        c = float(sol[-1]) if offset else 0.0
        cost = float(np.sum((D @ b + c - ys) ** 2))
        if best is None or cost < best[0]:
            best = (cost, a.copy(), z, b, c)
        # the play part to what the dead zones need at their input, each sample weighted
        # by the dead zones' slope there (the error in y, to first order)
        inverse = DeadZone(z, _weights(z, b)).inverse()
        slope = b[_segment(inverse.z, ys - c)]  # the pieces keep their order under DZ
        a = _lstsq(Bs, inverse(ys - c), np.full(B.shape[1], floor_a), slope)
        a = np.maximum(a, floor_a)
    assert best is not None
    _, a, z, b, c = best
    if refine:
        if stride > 1:
            a, b, c = _refine(Bs, ys, z, a, b, c, offset, 0, floor_a, floor_b)
        a, b, c = _refine(B, y, z, a, b, c, offset, warmup, floor_a, floor_b)
    plant = with_still_operators(full, keep, PlayModel(r, np.diff(a), a[0]))
    return ModifiedPlayModel(plant, z, _weights(z, b)), c


def _weights(z: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dead-zone weights from the slopes outward from 0 (in threshold order)."""
    i0 = int(np.flatnonzero(z == 0)[0])
    d = np.empty(len(z))
    d[i0] = b[i0]
    d[i0 + 1 :] = np.diff(b[i0:])
    d[:i0] = b[:i0] - b[1 : i0 + 1]
    return d


def _refine(
    B: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    a0: np.ndarray,
    b0: np.ndarray,
    c0: float,
    offset: bool,
    warmup: int,
    floor_a: float,
    floor_b: float,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Joint nonlinear least squares from the alternating solution, in the slopes of both
    parts (bounded below: a box), with the analytic Jacobian dy/da = DZ'(x) B, dy/db =
    D(x) (the dead zones' design matrix): Levenberg-Marquardt on the normal equations, each
    step a bounded linear least-squares problem of the size of the parameters, so the cost
    per iteration is one pass over the samples."""
    from .identify import _bounded_lstsq

    Bw, yw = B[warmup:], y[warmup:]
    na, nb = B.shape[1], len(z)

    def unpack(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        return p[:na], p[na : na + nb], (float(p[-1]) if offset else 0.0)

    def evaluate(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a, b, c = unpack(p)
        x = np.ascontiguousarray(Bw @ a)
        D = _core.dead_zone_design(z, x)
        return x, D, D @ b + c - yw

    lo = np.concatenate(
        [np.full(na, floor_a), np.full(nb, floor_b)] + ([[-np.inf]] if offset else [])
    )
    p = np.maximum(np.concatenate([a0, b0] + ([[c0]] if offset else [])), lo)
    x, D, r = evaluate(p)
    cost = float(r @ r)
    lam = 1e-4
    column = np.ones(len(r)) if offset else None
    for _ in range(100):
        _, b, _ = unpack(p)
        G, g = _normal([b[_segment(z, x)][:, None] * Bw, D], r, column)
        scale = np.diag(G).copy()
        scale[scale == 0] = 1.0
        accepted = False
        while lam < 1e12:
            step = _bounded_lstsq(G + lam * np.diag(scale), -g, lo - p, np.full(len(p), np.inf))
            trial = np.maximum(p + step, lo)
            xt, Dt, rt = evaluate(trial)
            ct = float(rt @ rt)
            if ct < cost:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            break
        # done once a step gains less than 1e-10 of the cost (the rms error's tenth
        # digit): the ill-conditioned tail beyond gains nothing a model shows, and on
        # 10^6 samples took two thirds of the fit
        done = cost - ct <= 1e-10 * cost or np.all(np.abs(trial - p) <= 1e-15 * np.abs(p))
        p, x, D, r, cost = trial, xt, Dt, rt, ct
        lam = max(lam * 0.1, 1e-12)
        if done:
            break
    return unpack(p)


FAMILY = Family(
    "modified",
    fit_modified,
    frozenset({"n", "thresholds", "zones", "dead_zones", "iterations", "refine"}),
    operator_unknowns(2, zones=True, least=0),
    "Kuhnen's modified PI model: a PI model, then a dead-zone superposition",
)
