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
and the kernels sharing a half-width sum to one piecewise-linear function of its play
output, tabulated once in the core (rust/sopi-core/src/kp.rs): a sample costs one play
update and one table look-up per half-width. The tests check it against (1.5) itself,
kernel by kernel. The zero state is the play zero state z = 0 (2.1), i.e. every
kernel at delta(-(alpha + beta) / 2): the average of the demagnetised relays of the
Preisach model (+1 iff alpha + beta < 0), with the previous input 0.
"""

from __future__ import annotations

from collections.abc import Iterator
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
    density,
    finite_real,
    fit_arguments,
    fit_nonneg,
)
from ._state import _PlayMemoryState
from .errors import NotInvertibleError, ParameterError
from .models import CORE_KINDS, READERS, Model, solver_options

_CHUNK = 8192  # samples per block of the kernel matrix in a fit
_MIN_RANGE = 0.02  # kernels that a fit's data move by less are left out (weight 0)
_DIRECT = 200_000  # kernel-matrix entries up to which NNLS runs on the matrix (else Gram)


class KPState(_PlayMemoryState):
    """State of a KP model (or of its compensator): `z`, the play outputs F_r[v] for the
    model's `half_widths` r after the last sample, and `v_prev`, that sample. The zero
    state has z = 0 and v_prev = 0. The core's layout (`to_array`) is [z..., v_prev]."""

    __slots__ = ()


class _KPBase(Model):
    """Shared by the KP model and its compensator: the plant's parameters."""

    __slots__ = ("_grid", "_weights", "_a", "_q", "_r")
    _state_type = KPState
    _grid: np.ndarray
    _weights: np.ndarray
    _a: float
    _q: float
    _r: np.ndarray

    def _set_core(self, core: _core.Model) -> None:
        super()._set_core(core)
        grid, weights, a, q, r = _core.kp_parameters(core)
        set_ = object.__setattr__
        set_(self, "_grid", frozen(grid))
        set_(self, "_weights", frozen(weights))
        set_(self, "_a", a)
        set_(self, "_q", q)
        set_(self, "_r", frozen(r))

    def _state_from_flat(self, flat: np.ndarray) -> KPState:
        return KPState._from_flat(flat)

    @property
    def grid(self) -> np.ndarray:
        """The levels x_0 < ... < x_K (read-only)."""
        return self._grid

    @property
    def weights(self) -> np.ndarray:
        """The density rho of the kernels alpha = x_i >= beta = x_j, in
        `numpy.tril_indices` order (read-only)."""
        return self._weights

    @property
    def density(self) -> np.ndarray:
        """The weights as a (K+1) x (K+1) lower-triangular array: [i, j] is the kernel
        alpha = grid[i], beta = grid[j]."""
        return density(self._grid, self._weights)

    @property
    def a(self) -> float:
        """The ramp width of (1.4)."""
        return self._a

    @property
    def q(self) -> float:
        """The linear term."""
        return self._q

    @property
    def n(self) -> int:
        """The number of kernels, (K+1)(K+2)/2."""
        return len(self._weights)

    @property
    def half_widths(self) -> np.ndarray:
        """The distinct half-widths (alpha - beta) / 2 of the kernels, increasing: the play
        thresholds whose outputs a `KPState` holds."""
        return self._r

    def _plant_params(self) -> dict[str, Any]:
        return {
            "type": "KPModel",
            "grid": [float(v) for v in self._grid],
            "weights": [float(v) for v in self._weights],
            "a": float(self._a),
            "q": float(self._q),
        }

    def __reduce__(self) -> tuple[Any, ...]:
        return (_read, (self._params(),))


class KPModel(_KPBase):
    """The Krasnosel'skii-Pokrovskii model (1.4-1.6) Psi = q v + sum rho_ij M_ij[v].

    grid: the levels x_0 < ... < x_K; kernel ij has alpha = x_i >= beta = x_j (i >= j).
    weights: the density rho, (K+1)(K+2)/2 values in `numpy.tril_indices` order (as for
    `PreisachModel`), a lower-triangular (K+1) x (K+1) array, or its rows. a > 0: the
    ramp width of (1.4), at least 64 ulps of the largest |level| (a narrower ramp is lost
    to the levels' rounding: ParameterError; for relays use `PreisachModel`). q: a
    linear term. Any sign of rho and q for the model; the compensator needs rho >= 0 and
    q >= 0. The reading of (1.5), the zero state and the evaluation are described in
    the module docstring.
    """

    __slots__ = ()

    def __init__(self, grid: ArrayLike, weights: ArrayLike, a: float, q: float = 0.0) -> None:
        x = check_grid(grid)
        w = check_weights(weights, len(x))
        a = finite_real(a, "a")
        if not a > 0:
            raise ParameterError(f"the ramp width a must be > 0, got {a}")
        self._set_core(_core.kp_new(x.copy(), w.copy(), a, finite_real(q, "q")))

    def operators(self, v: ArrayLike, state: KPState | None = None) -> np.ndarray:
        """Each kernel's output M_ij in [-1, 1], shape (len(v), n), columns in the order
        of `weights`, from `state` (default: zero): `operators(v) @ weights + q v` is
        `m(v)` to rounding."""
        out, _ = _core.kp_operators(self._core, as_vector(v, "v"), self._flat_state(state))
        return out

    def compensator(self, tol: float = 0.0, max_iter: int = 100) -> KPCompensator:
        """The numerical inverse: desired output in, input out, by the core's solver on
        the one-step map from the committed state (continuous and piecewise linear in the
        input, nondecreasing for rho >= 0 and q >= 0). With tol = 0 it meets a reachable
        target to rounding (`accuracy` 0), else to within tol, in at most `max_iter`
        refinement steps a sample. With q = 0 the reachable range is [-sum rho, +sum rho];
        beyond it the command saturates (x_0 or x_K + a). NotInvertibleError (a
        ValueError) for negative weights or q < 0 (not monotone)."""
        return KPCompensator(self, tol, max_iter)

    def _params(self) -> dict[str, Any]:
        return self._plant_params()

    def __repr__(self) -> str:
        return (
            f"KPModel(grid={self._grid.tolist()!r}, weights={self._weights.tolist()!r}, "
            f"a={self._a!r}, q={self._q!r})"
        )


class KPCompensator(_KPBase):
    """The numerical inverse of a `KPModel` (build it with `plant.compensator()`): desired
    output in, plant input out. Its state is the plant's (a `KPState`) as driven by the
    commands, so `comp.simulate(y)[1] == plant.simulate(comp(y))[1]`."""

    __slots__ = ()

    def __init__(self, plant: KPModel, tol: float = 0.0, max_iter: int = 100) -> None:
        if not isinstance(plant, KPModel):
            raise TypeError(f"KPCompensator takes a KPModel, got {type(plant).__name__}")
        if np.any(plant.weights < 0) or plant.q < 0:
            raise NotInvertibleError(
                "the KP model is not monotone (negative weights or q < 0), so it has no inverse"
            )
        self._set_core(plant._core.compensator(*solver_options(tol, max_iter)))

    @property
    def plant(self) -> KPModel:
        """The KP model this compensator inverts."""
        return KPModel._wrap(_core.kp_new(self._grid, self._weights, self._a, self._q))

    @property
    def accuracy(self) -> float:
        """The bound on |plant(comp(y)) - y| for reachable y, to rounding: the solver's
        tolerance (0: to rounding; the one-step map is continuous)."""
        return self._core.accuracy

    @property
    def tolerance(self) -> tuple[float, int]:
        """(tol, max_iter) of the solver."""
        options = self._core.solver_tolerance()
        assert options is not None
        return options

    def _params(self) -> dict[str, Any]:
        tol, max_iter = self.tolerance
        return {
            "type": "KPCompensator",
            "plant": self._plant_params(),
            "tol": tol,
            "max_iter": max_iter,
        }

    def __repr__(self) -> str:
        return f"KPCompensator({self.plant!r})"


def _read(d: dict[str, Any]) -> Model:
    if d["type"] == "KPCompensator":
        plant = _json.within("plant", _read_plant, _json.obj(d, "plant", "KPModel"))
        return plant.compensator(_json.number(d, "tol", 0.0), _json.count(d, "max_iter", 100))
    return _read_plant(d)


def _read_plant(d: dict[str, Any]) -> KPModel:
    grid, weights = _json.vector(d, "grid"), _json.vector(d, "weights")
    return KPModel(grid, weights, _json.number(d, "a"), _json.number(d, "q"))


CORE_KINDS.update({"kp": KPModel._wrap, "kp-inverse": KPCompensator._wrap})
READERS.update(KPModel=_read, KPCompensator=_read)


def _design(shape: KPModel, u: np.ndarray) -> Iterator[np.ndarray]:
    """The kernel matrix of u from the zero state, in blocks of rows."""
    state = None
    for start in range(0, len(u), _CHUNK):
        block, state = _core.kp_operators(shape._core, u[start : start + _CHUNK], state)
        yield block


def fit_kp(
    u: ArrayLike,
    y: ArrayLike,
    grid: ArrayLike | None = None,
    levels: int | None = None,
    a: float | None = None,
    offset: bool = True,
    warmup: int = 0,
    linear: bool = True,
) -> tuple[KPModel, float]:
    """Identify a KP model (1.6) y = c + q u + sum rho_ij M_ij[u] by non-negative least
    squares (rho >= 0, q >= 0, so the model keeps a compensator) on the matrix of kernel
    outputs (samples x kernels, built in the core). `u` is the input as the model sees
    it (deviations from the demagnetised point, e.g. v - v[0]).

    grid: the levels. levels: their number when the grid is not given; default from the
    data, as many as the record supports (about one kernel per 50 fitted samples), 4 to
    20. a: the ramp width. By default the levels sit at the bottoms of `levels` equal
    cells over the range of u and the ramps are one cell wide: the kernels of one
    half-width then sum to a function linear in their play output over all of its range,
    so the fit represents play operators of the grid's half-widths exactly and others
    closely (the paper's POPI to about 0.2 % on unseen inputs). With a given `a` and no
    grid, the levels span [min u, max u - a]. Kernels that the data move by less than 1 %
    of their swing get weight 0. offset=True fits the output offset c; linear=False
    leaves q at 0; the first `warmup` samples are left out of the error.
    Returns (model, c)."""
    linear = as_flag(linear, "linear")
    u, y, warmup = fit_arguments(u, y, warmup)
    if grid is None:
        if levels is None:
            levels = _auto_levels(len(u) - warmup)
        levels = as_count(levels, "levels")
        lo, hi = float(np.min(u)), float(np.max(u))
        if not hi > lo:
            raise ParameterError("the input is constant: it moves no kernel")
        if a is None:
            # levels at the bottoms of `levels` equal cells, ramps one cell wide: the
            # ramps of each half-width cover the range of its play output
            a = (hi - lo) / levels
            x = lo + a * np.arange(levels)
        else:
            a = finite_real(a, "a")
            x = np.linspace(lo, hi - a, levels) if hi - a > lo else np.linspace(lo, hi, levels)
            x = auto_grid(u, 1) if levels == 1 else x
    else:
        x = check_grid(grid)
    if a is None:
        a = (x[-1] - x[0]) / (len(x) - 1) if len(x) > 1 else float(np.ptp(u)) or 1.0
    shape = KPModel(x, np.zeros(len(x) * (len(x) + 1) // 2), a)
    w, q, c = fit_nonneg(
        lambda: _design(shape, u),
        shape.n,
        u,
        y,
        warmup,
        offset,
        linear,
        min_range=_MIN_RANGE,
        direct=_DIRECT,
    )
    return KPModel(x, w, shape.a, q), c


def _auto_levels(samples: int) -> int:
    """The default grid size for `samples` fitted samples: (K+1)(K+2)/2 kernels at about
    one per 50 samples, 4 to 20 levels."""
    levels = int((np.sqrt(1 + 8 * samples / 50) - 1) / 2)
    return min(max(levels, 4), 20)


FAMILY = Family(
    "kp",
    fit_kp,
    frozenset({"grid", "levels", "linear", "a"}),
    grid_unknowns(4),
    "Krasnosel'skii-Pokrovskii ramp kernels on a triangular grid (1.4-1.6)",
)
