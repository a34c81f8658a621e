"""The Krasnosel'skii-Pokrovskii (KP) model (1.4-1.6) on a triangular grid.

    Psi[v] = q v + sum_{i >= j} rho_ij M_ij[v]

with one KP kernel M_ij per node alpha = x_i >= beta = x_j of the grid of the Preisach
model (`sopi.preisach`), and the ramp of width a > 0 of (1.4),

    delta(x) = -1 for x < 0,   -1 + 2 x / a for 0 <= x <= a,   +1 for x > a.

Reading of (1.5). The kernel's memory M follows max(M, delta(v - alpha)) while the input
rises and min(M, delta(v - beta)) while it falls. So the rising branch climbs from -1 at
v = alpha to +1 at v = alpha + a, the falling branch comes down from +1 at v = beta + a to
-1 at v = beta: for alpha > beta a counterclockwise loop of width alpha - beta with sloped
sides (Figure 1.5), for alpha = beta a single-valued ramp, and as a -> 0 the relay of (1.1).
The seed's delta is continuous and takes the difference v - alpha as its argument (its
"v(t)" is that argument), which is what makes M Lipschitz; it makes sense as written.
Since delta is nondecreasing, the maximum over a rise equals the value at its end, so (1.5)
applied to the samples is exact for the piecewise-linear input through them.

Evaluation. The kernel is the average of the relays gamma_{alpha + s, beta + s} over
0 <= s <= a, and with r = (alpha - beta) / 2, c = (alpha + beta) / 2 it is a ramp of a
play operator (2.1):

    M_ij[v] = delta(F_r[v] - c),

because M = delta(s*) with s* = max(v - alpha, min(v - beta, s*)) and s* + c is then the
play recurrence. So the memory is one play output per distinct half-width r (a `KPState`),
advanced by the core's play operators, and (1.5) itself serves as the independent check
(`KPModel._brute_force`). The zero state is the play zero state z = 0 (2.1), i.e. every
kernel at delta(-(alpha + beta) / 2): the average of the demagnetised relays of the
Preisach model (+1 iff alpha + beta < 0), with the previous input 0.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from ._arrays import as_count, as_vector, frozen
from ._state import PlayState, _State
from .models import READERS, Model, PlayModel
from .preisach import (
    _CHUNK,
    _auto_grid,
    _check_grid,
    _check_signal,
    _check_weights,
    _finite_real,
    _finite_vector,
    _fit_arguments,
    _fit_nonneg,
    _GridModel,
    _invert,
    _PythonModel,
)


class KPState(_State):
    """State of a KP model (or of its compensator): `z`, the play outputs F_r[v] for the
    model's `half_widths` r after the last sample, and `v_prev`, that sample. The zero
    state has z = 0 and v_prev = 0."""

    __slots__ = ("_z", "_v_prev")
    _z: np.ndarray
    _v_prev: float

    def __init__(self, z: Any, v_prev: Any = 0.0) -> None:
        object.__setattr__(self, "_z", frozen(_finite_vector(z, "z").copy()))
        object.__setattr__(self, "_v_prev", _finite_real(v_prev, "v_prev"))

    @property
    def z(self) -> np.ndarray:
        return self._z

    @property
    def v_prev(self) -> float:
        return self._v_prev

    def _flat(self) -> np.ndarray:
        return np.concatenate([self._z, [self._v_prev]])

    def __reduce__(self) -> tuple[Any, ...]:
        return (KPState, (self._z.copy(), self._v_prev))

    def __repr__(self) -> str:
        return f"KPState(z={self._z.tolist()!r}, v_prev={self._v_prev!r})"


class KPModel(_GridModel):
    """The Krasnosel'skii-Pokrovskii model (1.4-1.6) Psi = q v + sum rho_ij M_ij[v].

    grid: the levels x_0 < ... < x_K; kernel ij has alpha = x_i >= beta = x_j (i >= j).
    weights: the density rho, (K+1)(K+2)/2 values in `numpy.tril_indices` order (as for
    `PreisachModel`), or a lower-triangular (K+1) x (K+1) array. a > 0: the ramp width
    of (1.4). q: a linear term. Any sign of rho and q for the model; the compensator needs
    rho >= 0 and q >= 0. The reading of (1.5), the zero state and the evaluation are
    described in the module docstring.
    """

    __slots__ = (
        "_grid",
        "_weights",
        "_a",
        "_q",
        "_alpha",
        "_beta",
        "_r",
        "_index",
        "_centre",
        "_play",
    )
    _state_type = KPState
    _grid: np.ndarray
    _weights: np.ndarray
    _a: float
    _q: float
    _alpha: np.ndarray
    _beta: np.ndarray
    _r: np.ndarray
    _index: np.ndarray
    _centre: np.ndarray
    _play: PlayModel

    def __init__(self, grid: Any, weights: Any, a: Any, q: Any = 0.0) -> None:
        x = _check_grid(grid)
        w = _check_weights(weights, len(x))
        a = _finite_real(a, "a")
        if not a > 0:
            raise ValueError(f"the ramp width a must be > 0, got {a}")
        set_ = object.__setattr__
        set_(self, "_grid", x)
        set_(self, "_weights", w)
        set_(self, "_a", a)
        set_(self, "_q", _finite_real(q, "q"))
        rows, cols = np.tril_indices(len(x))
        alpha, beta = x[rows], x[cols]
        half = (alpha - beta) / 2
        r = np.unique(half)
        set_(self, "_alpha", alpha)
        set_(self, "_beta", beta)
        set_(self, "_r", frozen(r))
        set_(self, "_index", np.searchsorted(r, half))
        set_(self, "_centre", (alpha + beta) / 2)
        set_(self, "_play", PlayModel(r, np.ones(len(r))))

    @property
    def a(self) -> float:
        """The ramp width of (1.4)."""
        return self._a

    @property
    def half_widths(self) -> np.ndarray:
        """The distinct half-widths (alpha - beta) / 2 of the kernels, the play thresholds
        whose outputs a `KPState` holds."""
        return self._r

    @property
    def zero_state(self) -> KPState:
        return KPState(np.zeros(len(self._r)), 0.0)

    # -- evaluation ---------------------------------------------------------------------
    def _kernels(self, Z: np.ndarray) -> np.ndarray:
        """M = delta(F_r - c) (1.4) from play outputs Z (samples x half-widths)."""
        s = np.ascontiguousarray(Z[:, self._index]) - self._centre
        return np.clip(2.0 * s / self._a - 1.0, -1.0, 1.0)

    def _output(self, v: np.ndarray, Z: np.ndarray) -> np.ndarray:
        # row sums of a C-contiguous array: the same order for one sample as for many
        terms = np.ascontiguousarray(self._kernels(Z) * self._weights)
        return self._q * v + terms.sum(axis=1)

    def _thaw(self, state: KPState | None) -> list:
        if state is None:
            return [np.zeros(len(self._r)), 0.0]
        if len(state.z) != len(self._r):
            raise ValueError(
                f"length mismatch: the model has {len(self._r)} half-widths but the state "
                f"holds {len(state.z)} play outputs"
            )
        return [state.z.copy(), state.v_prev]

    def _freeze(self, memory: list) -> KPState:
        return KPState(memory[0], memory[1])

    def _play_blocks(self, v: np.ndarray, memory: list) -> Iterator[np.ndarray]:
        for start in range(0, len(v), _CHUNK):
            vb = v[start : start + _CHUNK]
            Z = self._play.operators(vb, PlayState(memory[0]))
            memory[0] = Z[-1].copy()
            memory[1] = float(vb[-1])
            yield Z

    def _run(self, memory: list, v: np.ndarray) -> np.ndarray:
        out = np.empty(len(v))
        start = 0
        for Z in self._play_blocks(v, memory):
            stop = start + len(Z)
            out[start:stop] = self._output(v[start:stop], Z)
            start = stop
        return out

    def _peek(self, memory: list, s: float) -> float:
        """The output after moving to s, leaving the memory as it is: the core's play
        update max(v - r, min(v + r, z)) in numpy (the same bits), then `_output`'s
        formula for one sample."""
        z = np.maximum(s - self._r, np.minimum(s + self._r, memory[0]))
        m = np.clip(2.0 * (z[self._index] - self._centre) / self._a - 1.0, -1.0, 1.0)
        return self._q * s + float((m * self._weights).sum())

    def operators(self, v: Any, state: KPState | None = None) -> np.ndarray:
        """Each kernel's output M_ij in [-1, 1], shape (len(v), n), columns in the order
        of `weights`, from `state` (default: zero)."""
        v = _check_signal(as_vector(v, "v"))
        memory = self._thaw(self._checked(state))
        blocks = [self._kernels(Z) for Z in self._play_blocks(v, memory)]
        return np.vstack(blocks) if blocks else np.zeros((0, self.n))

    def _brute_force(self, v: Any) -> np.ndarray:
        """(1.4)-(1.6) as written, kernel by kernel (vectorised over the kernels), from
        the zero state M = delta(-(alpha + beta) / 2), previous input 0; for tests."""
        v = _check_signal(as_vector(v, "v"))
        a, al, be = self._a, self._alpha, self._beta

        def delta(x: np.ndarray) -> np.ndarray:
            return np.where(x < 0, -1.0, np.where(x > a, 1.0, -1.0 + 2.0 * x / a))

        M = delta(-(al + be) / 2)
        prev = 0.0
        out = np.empty(len(v))
        for n, s in enumerate(v.tolist()):
            if s > prev:
                M = np.maximum(M, delta(s - al))
            elif s < prev:
                M = np.minimum(M, delta(s - be))
            out[n] = self._q * s + float(np.dot(self._weights, M))
            prev = s
        return out

    def compensator(self) -> KPCompensator:
        """A numerical inverse (per sample, bisection on the committed state): desired
        output in, input out. For rho >= 0 and q >= 0 the output is continuous and
        nondecreasing in the current input, so the bisection meets a reachable target to
        rounding: |plant(comp(y)) - y| <= (q + 2 sum rho / a) * 4 eps * max(|v|, grid
        span), about 1e-15 of the output range per unit of ramp steepness. With q = 0 the
        reachable range is [-sum rho, +sum rho]; beyond it the command saturates (x_0 or
        x_K + a). ValueError for negative weights or q < 0 (not monotone)."""
        return KPCompensator(self)

    def _params(self) -> dict[str, Any]:
        return {
            "type": "KPModel",
            "grid": [float(v) for v in self._grid],
            "weights": [float(v) for v in self._weights],
            "a": float(self._a),
            "q": float(self._q),
        }

    def __reduce__(self) -> tuple[Any, ...]:
        return (KPModel, (np.array(self._grid), np.array(self._weights), self._a, self._q))

    def __repr__(self) -> str:
        return (
            f"KPModel(grid={self._grid.tolist()!r}, weights={self._weights.tolist()!r}, "
            f"a={self._a!r}, q={self._q!r})"
        )


class KPCompensator(_PythonModel):
    """The numerical inverse of a `KPModel` (build it with `plant.compensator()`): desired
    output in, plant input out. Its state is the plant's (a `KPState`) as driven by the
    commands, so `comp.simulate(y)[1] == plant.simulate(comp(y))[1]`."""

    __slots__ = ("_plant",)
    _state_type = KPState
    _input_name = "y"
    _plant: KPModel

    def __init__(self, plant: KPModel) -> None:
        if not isinstance(plant, KPModel):
            raise TypeError(f"KPCompensator takes a KPModel, got {type(plant).__name__}")
        if np.any(plant.weights < 0) or plant.q < 0:
            raise ValueError(
                "the KP model is not monotone (negative weights or q < 0), so it has no inverse"
            )
        object.__setattr__(self, "_plant", plant)

    @property
    def plant(self) -> KPModel:
        return self._plant

    def _thaw(self, state: KPState | None) -> list:
        return self._plant._thaw(state)

    def _freeze(self, memory: list) -> KPState:
        return self._plant._freeze(memory)

    def _run(self, memory: list, target: np.ndarray) -> np.ndarray:
        plant = self._plant
        grid = plant.grid
        saturation = (float(grid[0]), float(grid[-1]) + plant.a)
        span = float(grid[-1] - grid[0]) + plant.a
        r = plant._r
        out = np.empty(len(target))
        for n, yd in enumerate(target.tolist()):
            u = memory[1]
            current = plant._peek(memory, u)
            v = _invert(lambda s: plant._peek(memory, s), yd, u, current, plant.q, saturation, span)
            memory[0] = np.maximum(v - r, np.minimum(v + r, memory[0]))
            memory[1] = v
            out[n] = v
        return out

    def _params(self) -> dict[str, Any]:
        return {"type": "KPCompensator", "plant": self._plant._params()}

    def __reduce__(self) -> tuple[Any, ...]:
        return (_read, (self._params(),))

    def __repr__(self) -> str:
        return f"KPCompensator({self._plant!r})"


def _read(d: dict[str, Any]) -> Model:
    if d["type"] == "KPCompensator":
        return _read(d["plant"]).compensator()  # type: ignore[attr-defined]
    return KPModel(d["grid"], d["weights"], d["a"], d["q"])


READERS.update(KPModel=_read, KPCompensator=_read)


def fit_kp(
    u: Any,
    y: Any,
    grid: Any = None,
    levels: int = 10,
    a: Any = None,
    offset: bool = True,
    warmup: int = 0,
    linear: bool = True,
) -> tuple[KPModel, float]:
    """Identify a KP model (1.6) y = c + q u + sum rho_ij M_ij[u] by non-negative least
    squares (rho >= 0, q >= 0, so the model keeps a compensator) on the matrix of kernel
    outputs (samples x kernels, `KPModel.operators`). `u` is the input as the model sees
    it (deviations from the demagnetised point, e.g. v - v[0]).

    grid: the levels; default `levels` levels at the centres of equal cells over the
    range of u. a: the ramp width (default two grid cells: twice the mean level spacing,
    or the input's range for a single level). offset=True fits the output offset c;
    linear=False leaves q at 0; the first `warmup` samples are left out of the error.
    Returns (model, c)."""
    u, y, warmup = _fit_arguments(u, y, warmup)
    x = _auto_grid(u, as_count(levels, "levels")) if grid is None else _check_grid(grid)
    if a is None:
        a = 2 * (x[-1] - x[0]) / (len(x) - 1) if len(x) > 1 else float(np.ptp(u)) or 1.0
    shape = KPModel(x, np.zeros(len(x) * (len(x) + 1) // 2), a)

    def design() -> Iterator[np.ndarray]:
        memory = shape._thaw(None)
        for Z in shape._play_blocks(u, memory):
            yield shape._kernels(Z)

    w, q, c = _fit_nonneg(design, shape.n, u, y, warmup, offset, linear)
    return KPModel(x, w, shape.a, q), c
