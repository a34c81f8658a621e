"""The discrete Preisach model (1.1-1.3): relays on a triangular grid of switching levels.

    y = q v + sum_{i >= j} mu_ij gamma_{x_i, x_j}[v]

The grid is a strictly increasing array of switching levels x_0 < ... < x_K; a relay
gamma_{alpha, beta} (1.1) with alpha = x_i >= beta = x_j sits on every node i >= j of the
triangle, (K + 1)(K + 2) / 2 relays in all. Its output is +1 once the input has reached
alpha, -1 once it has come down to beta, and unchanged in between; (1.3) becomes the
weighted sum above with the density mu of the nodes.

Conventions (the library's: the input before the first sample was 0):

* Ties. (1.1) sets a relay to +1 for v >= alpha and to -1 for v <= beta. For a relay on
  the diagonal (alpha = beta) both hold at v = alpha; such a relay takes the value of the
  direction of the last move: +1 if the input rose to alpha, -1 if it fell to it (and it
  keeps its value if the input stays there). Off the diagonal there is no conflict.
* Zero state: the demagnetised state, the one an input oscillating with decaying
  amplitude about 0 leaves behind: a relay is +1 iff alpha + beta < 0. The memory
  staircase is the anti-diagonal alpha = -beta (quantised to the grid), and the previous
  input is 0. With relays at alpha = -beta off, a symmetric density gives an output of
  about 0 at the start, as the play models' zero state does.

Evaluation runs on the memory staircase (wiping-out property): the state is the stack of
dominant input extrema e_1 > e_2 < e_3 > ... (each strictly between the two before it),
the last one the current input. Rising from the last minimum m to v switches on exactly the
relays of the triangle m <= beta <= alpha <= v, falling from the last maximum M to v
switches off the triangle v <= beta <= alpha <= M, and an input beyond an older extremum
wipes it out. With the triangle sums tabulated once (cumulative sums of the weights over
the grid cells), a sample costs two binary searches on the grid plus the extrema it
wipes out: O(stack + log K), not O(K^2). Extrema that no grid level separates are merged,
so the stack never holds more than 2 K + 4 entries.

The model and its compensator run in the core (rust/sopi-core/src/preisach.rs; the
compensator is the core's generic solver on the one-step map), so `sopi.series`,
`sopi.Bank`, 2-D inputs and streams work as for every core model. The fit's Gram matrix
of relay outputs is accumulated in the core too; the checks and the non-negative least
squares that Preisach and KP share live in `sopi._grid`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import _core, _json
from ._arrays import as_count, as_flag, as_vector, frozen
from ._family import Family, grid_unknowns
from ._grid import (
    auto_grid,
    check_grid,
    check_weights,
    finite_real,
    finite_vector,
    fit_arguments,
    nnls_gram,
)
from ._state import State
from .errors import ParameterError
from .models import CORE_KINDS, READERS, Model, solver_fields, solver_options


# -- the Preisach model (core-backed) -----------------------------------------------------
class PreisachState(State):
    """State of a Preisach model (or of its compensator): `extrema`, the dominant input
    extrema that make up the memory staircase, oldest first: a maximum, then alternately a
    minimum and a maximum, each strictly between the two before it; the last one is the
    current (previous) input, `v_prev`. The zero state is the model's `zero_state()` (the
    demagnetised staircase, ending at the input 0).

    `PreisachState(extrema)` builds a state by hand; a model converts it to its core
    layout (`to_array()`: depth, extrema, grid keys and relay sums, see
    rust/sopi-core/src/preisach.rs) by running the extrema, which merges extrema that no
    grid level separates; until then its `to_array()` is just the extrema. States are
    equal when their extrema are."""

    __slots__ = ("_extrema", "_full")
    _extrema: np.ndarray
    _full: np.ndarray | None

    def __init__(self, extrema: ArrayLike) -> None:
        e = finite_vector(extrema, "extrema")
        if len(e) == 0:
            raise ParameterError("extrema must hold at least the current input")
        full = np.concatenate([[-np.inf], e])
        for k in range(2, len(full)):
            a, b = sorted((full[k - 2], full[k - 1]))
            if not a < full[k] < b:
                raise ParameterError(
                    "extrema must alternate maximum, minimum, ... and contract (each strictly "
                    f"between the two before it), but extrema[{k - 1}] = {full[k]} is not "
                    f"between {a} and {b}"
                )
        object.__setattr__(self, "_extrema", frozen(e.copy()))
        object.__setattr__(self, "_full", None)

    @classmethod
    def _from_flat(cls, flat: np.ndarray) -> PreisachState:
        obj = cls.__new__(cls)
        full = frozen(np.array(flat, dtype=np.float64))
        object.__setattr__(obj, "_full", full)
        object.__setattr__(obj, "_extrema", full[1 : 1 + int(full[0])])
        return obj

    @property
    def extrema(self) -> np.ndarray:
        """The staircase's extrema, oldest first (read-only)."""
        return self._extrema

    @property
    def v_prev(self) -> float:
        """The last input."""
        return float(self._extrema[-1])

    def _flat(self) -> np.ndarray:
        # a state built by hand has no core layout until a model converts it
        return self._extrema if self._full is None else self._full

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and np.array_equal(self._extrema, other._extrema)

    def __hash__(self) -> int:
        return hash(("PreisachState", self._extrema.tobytes()))

    def __reduce__(self) -> tuple[Any, ...]:
        if self._full is None:
            return (PreisachState, (self._extrema.copy(),))
        return (PreisachState._from_flat, (self._full.copy(),))

    def __repr__(self) -> str:
        return f"PreisachState(extrema={self._extrema.tolist()!r})"


class _PreisachBase(Model):
    """Shared by the Preisach model and its compensator: the plant's grid, weights and q
    (read from the core), and its states."""

    __slots__ = ("_grid", "_weights", "_q")
    _state_type = PreisachState
    _grid: np.ndarray
    _weights: np.ndarray
    _q: float

    def _set_core(self, core: _core.Model) -> None:
        super()._set_core(core)
        grid, weights, q = _core.preisach_parameters(core)
        object.__setattr__(self, "_grid", frozen(grid))
        object.__setattr__(self, "_weights", frozen(weights))
        object.__setattr__(self, "_q", q)

    @property
    def grid(self) -> np.ndarray:
        """The switching levels x_0 < ... < x_K (read-only)."""
        return self._grid

    @property
    def weights(self) -> np.ndarray:
        """The weights of the relays alpha = x_i >= beta = x_j, in `numpy.tril_indices`
        order (read-only)."""
        return self._weights

    @property
    def density(self) -> np.ndarray:
        """The weights as a (K+1) x (K+1) lower-triangular array: [i, j] is the relay
        alpha = grid[i], beta = grid[j]."""
        n = len(self._grid)
        d = np.zeros((n, n))
        d[np.tril_indices(n)] = self._weights
        return frozen(d)

    @property
    def q(self) -> float:
        """The linear term."""
        return self._q

    @property
    def n(self) -> int:
        """The number of relays, (K+1)(K+2)/2."""
        return len(self._weights)

    def _state_from_flat(self, flat: np.ndarray) -> PreisachState:
        return PreisachState._from_flat(flat)

    def _encode(self, state: Any) -> np.ndarray:
        full = state._full
        if full is not None and len(full) == self._core.state_len:
            try:
                self._core.check_state(full)
                return full
            except ValueError:
                pass  # a state of another model: rebuilt from its extrema below
        return _core.preisach_state(self._core, state._extrema)


class PreisachModel(_PreisachBase):
    """The discrete Preisach model (1.1-1.3) y = q v + sum_{i >= j} mu_ij gamma_ij[v].

    grid: the switching levels x_0 < ... < x_K (finite, strictly increasing); the relay
    gamma_ij has alpha = x_i (switching up) and beta = x_j (switching down), i >= j.
    weights: the density mu, one value per relay, (K+1)(K+2)/2 in all, in the order of
    `numpy.tril_indices(K + 1)`: mu_00, mu_10, mu_11, mu_20, mu_21, mu_22, ... (row i =
    alpha index, column j = beta index); or a (K+1) x (K+1) array with zeros above the
    diagonal; or that lower triangle row by row ([[mu_00], [mu_10, mu_11], ...]). Any
    sign for the model; the compensator needs mu >= 0 and q >= 0. q: a
    linear term.

    Ties, the zero state (demagnetised: relay +1 iff alpha + beta < 0, previous input 0)
    and the evaluation through the memory staircase (in the core) are described in the
    module docstring. A PI model (2.4, 2.5) is the special case of weight p_j h / 2 on
    the nodes of the line alpha - beta = 2 r_j of a grid with spacing h.
    """

    __slots__ = ()

    def __init__(self, grid: ArrayLike, weights: ArrayLike, q: float = 0.0) -> None:
        x = check_grid(grid)
        w = check_weights(weights, len(x))
        self._set_core(_core.preisach_new(x, w, finite_real(q, "q")))

    def operators(self, v: ArrayLike, state: PreisachState | None = None) -> np.ndarray:
        """Each relay's output (+1/-1), shape (len(v), n), from `state` (default: zero),
        columns in the order of `weights`: `operators(v) @ weights + q v` equals `m(v)` to
        rounding."""
        out, _ = _core.preisach_relays(self._core, as_vector(v, "v"), self._flat_state(state))
        return out

    def compensator(self, tol: float = 0.0, max_iter: int = 100) -> PreisachCompensator:
        """A numerical inverse (the core's solver on the one-step map of the committed
        staircase): desired output in, input out. The output is nondecreasing in the
        current input when mu >= 0 and q >= 0, but it jumps where the input crosses a grid
        level (by up to twice the weight on that grid line), so an exact inverse does not
        exist: fed to this model, the compensator's output reproduces a reachable desired
        output to within `compensator().accuracy`, half the largest jump on a grid line
        (the largest total weight of a row alpha = x_k or a column beta = x_k; two levels
        that are neighbouring floats, with no input between them, count as one line), or
        `tol` if larger, plus rounding. With q = 0 the reachable range is [-sum mu, +sum mu];
        beyond it the command saturates at the outermost grid level. NotInvertibleError
        (a ValueError) for negative weights or q < 0 (not monotone)."""
        return PreisachCompensator(self, tol, max_iter)

    def _params(self) -> dict[str, Any]:
        return {
            "type": "PreisachModel",
            "grid": [float(v) for v in self._grid],
            "weights": [float(v) for v in self._weights],
            "q": float(self._q),
        }

    def __reduce__(self) -> tuple[Any, ...]:
        return (PreisachModel, (np.array(self._grid), np.array(self._weights), self._q))

    def __repr__(self) -> str:
        return (
            f"PreisachModel(grid={self._grid.tolist()!r}, weights={self._weights.tolist()!r}, "
            f"q={self._q!r})"
        )


class PreisachCompensator(_PreisachBase):
    """The numerical inverse of a `PreisachModel` (build it with `plant.compensator()`):
    desired output in, plant input out. Its state is the plant's (a `PreisachState`) as
    driven by the commands, so `comp.simulate(y)[1] == plant.simulate(comp(y))[1]`."""

    __slots__ = ()

    def __init__(self, plant: PreisachModel, tol: float = 0.0, max_iter: int = 100) -> None:
        if not isinstance(plant, PreisachModel):
            raise TypeError(
                f"PreisachCompensator takes a PreisachModel, got {type(plant).__name__}"
            )
        self._set_core(plant._core.compensator(*solver_options(tol, max_iter)))

    @property
    def plant(self) -> PreisachModel:
        return PreisachModel._wrap(_core.preisach_new(self._grid, self._weights, self._q))

    @property
    def accuracy(self) -> float:
        """The bound on |plant(comp(y)) - y| for reachable y (to rounding): half the
        largest output jump (the largest total weight on one grid line, two levels that
        are neighbouring floats counting as one), or the solver's tolerance if larger."""
        return self._core.accuracy

    def _params(self) -> dict[str, Any]:
        return {
            "type": "PreisachCompensator",
            "plant": self.plant._params(),
            **solver_fields(self._core),
        }

    def __reduce__(self) -> tuple[Any, ...]:
        return (_read, (self._params(),))

    def __repr__(self) -> str:
        return f"PreisachCompensator({self.plant!r})"


def _read(d: dict[str, Any]) -> Model:
    if d["type"] == "PreisachCompensator":
        plant = _json.within("plant", _read_plant, _json.obj(d, "plant", "PreisachModel"))
        return plant.compensator(_json.number(d, "tol", 0.0), _json.count(d, "max_iter", 100))
    return _read_plant(d)


def _read_plant(d: dict[str, Any]) -> PreisachModel:
    grid, weights = _json.vector(d, "grid"), _json.vector(d, "weights")
    return PreisachModel(grid, weights, _json.number(d, "q"))


READERS.update(PreisachModel=_read, PreisachCompensator=_read)
CORE_KINDS.update({"preisach": PreisachModel._wrap, "preisach-inverse": PreisachCompensator._wrap})


def _default_levels(u: np.ndarray) -> int:
    """Grid levels for a fit on the fitted samples u: 24 (on a POPI plant the peak error
    on unseen inputs stops falling there, about 2 % of the output's range, while the
    cost grows with the relays, levels^2 / 2), fewer for a record too short to
    determine (K+1)(K+2)/2 relays with about four samples each, at least 6."""
    return int(np.clip(math.floor(math.sqrt(len(u) / 2.0)), 6, 24))


def fit_preisach(
    u: ArrayLike,
    y: ArrayLike,
    grid: ArrayLike | None = None,
    levels: int | None = None,
    offset: bool = True,
    warmup: int = 0,
    linear: bool = True,
) -> tuple[PreisachModel, float]:
    """Identify a Preisach model (1.3) y = c + q u + sum mu_ij gamma_ij[u] by non-negative
    least squares (mu >= 0, q >= 0, so the model keeps a compensator) on the relay outputs
    (`PreisachModel.operators`), whose Gram matrix the core accumulates without forming
    them. `u` is the input as the model sees it (deviations from where the relays are
    demagnetised, e.g. v - v[0]).

    grid: the switching levels; default `levels` levels at the centres of equal cells over
    the range of u, and by default 24 levels (fewer, down to 6, for records under 1152
    fitted samples: about four samples per relay). offset=True fits the output offset c;
    linear=False leaves q at 0. The first `warmup` samples drive the relays but are left
    out of the error. Relays the data never switch get weight 0 (the offset absorbs
    them). Returns (model, c)."""
    linear = as_flag(linear, "linear")
    u, y, warmup = fit_arguments(u, y, warmup)
    if grid is None:
        count = _default_levels(u[warmup:]) if levels is None else as_count(levels, "levels")
        x = auto_grid(u, count)
    else:
        x = check_grid(grid)
    shape = PreisachModel(x, np.zeros(len(x) * (len(x) + 1) // 2))
    gg, gy, gu, g1, switched, used = _core.preisach_gram(shape._core, u, y, warmup)
    n = shape.n
    ub, yb = u[warmup:], y[warmup:]
    total = n + int(linear)
    S = np.zeros((total, total))
    S[:n, :n] = gg
    s = np.zeros(total)
    s[:n] = gy
    m = np.zeros(total)
    m[:n] = g1
    keep = np.ones(total, dtype=bool)
    if offset:
        keep[:n] = switched
    if linear:
        S[:n, n] = S[n, :n] = gu
        S[n, n] = float(ub @ ub)
        s[n] = float(ub @ yb)
        m[n] = float(ub.sum())
        keep[n] = np.ptp(ub) > 0 if offset else bool(np.any(ub != 0))
    w, c = nnls_gram(S, s, m, float(yb.sum()), used, keep, offset, cholesky=True)
    q = float(w[n]) if linear else 0.0
    return PreisachModel(x, w[:n], q), float(c)


FAMILY = Family(
    "preisach",
    fit_preisach,
    frozenset({"grid", "levels", "linear"}),
    grid_unknowns(6),
    "relays on a triangular grid (1.1-1.3), non-negative least squares",
)
