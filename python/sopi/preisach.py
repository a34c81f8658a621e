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
of relay outputs is accumulated in the core too. The helpers above the model (argument
checks, a Python model protocol, the bisection and NNLS helpers) also serve `sopi.kp`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from . import _core
from ._arrays import as_count, as_real, as_signals, as_vector, frozen
from ._state import _State
from .errors import ParameterError
from .models import CORE_KINDS, READERS, Model, _from_params

_CHUNK = 4096  # samples per block of relay/kernel matrices
_DIRECT_NNLS = 4_000_000  # design-matrix entries up to which NNLS runs on the matrix itself
_EPS = 2.0**-52


# -- argument checks shared with sopi.kp ------------------------------------------------
def _finite_vector(x: Any, name: str) -> np.ndarray:
    a = as_vector(x, name)
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise ValueError(f"{name} must be finite, but {name}[{bad[0]}] is {a[bad[0]]}")
    return a


def _finite_real(x: Any, name: str) -> float:
    f = as_real(x, name)
    if not math.isfinite(f):
        raise ValueError(f"{name} must be finite, got {f}")
    return f


def _check_grid(grid: Any) -> np.ndarray:
    x = _finite_vector(grid, "grid")
    if len(x) == 0:
        raise ValueError("grid must hold at least one switching level")
    bad = np.flatnonzero(np.diff(x) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise ValueError(
            f"grid must be strictly increasing, but grid[{k}] = {x[k]} <= grid[{k - 1}] = "
            f"{x[k - 1]}"
        )
    return frozen(x.copy())


def _check_weights(weights: Any, levels: int) -> np.ndarray:
    """The weights in node order (row by row, numpy.tril_indices): 1-D with
    (K+1)(K+2)/2 values, or a (K+1) x (K+1) array whose upper triangle is 0."""
    count = levels * (levels + 1) // 2
    a = np.asarray(weights)
    if a.ndim == 2:
        if a.dtype.kind not in "biuf":
            raise TypeError(f"weights must hold real numbers, got dtype {a.dtype}")
        if a.shape != (levels, levels):
            raise ValueError(
                f"a 2-D weights array must be {levels} x {levels} (grid levels squared), "
                f"got shape {a.shape}"
            )
        a = np.asarray(a, dtype=np.float64)
        if np.any(np.triu(a, 1) != 0):
            raise ValueError("weights above the diagonal (alpha < beta) must be 0")
        a = a[np.tril_indices(levels)]
    w = _finite_vector(a, "weights")
    if len(w) != count:
        raise ValueError(
            f"weights must hold (K+1)(K+2)/2 = {count} values for a grid of {levels} levels "
            f"(one per relay alpha = grid[i] >= beta = grid[j]), got {len(w)}"
        )
    return frozen(w.copy())


def _check_signal(v: Any, name: str = "v") -> np.ndarray:
    a = as_signals(v, name)
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        where = tuple(int(i) for i in bad[0])
        at = where[0] if a.ndim == 1 else where
        raise ValueError(f"{name} must be finite, but sample {at} is {a[where]}")
    return a


def _auto_grid(u: np.ndarray, levels: int) -> np.ndarray:
    """`levels` switching levels at the centres of equal cells spanning the input."""
    lo, hi = float(np.min(u)), float(np.max(u))
    if not hi > lo:
        raise ValueError("the input is constant: it switches no relay")
    return lo + (np.arange(levels) + 0.5) * ((hi - lo) / levels)


# -- shared model machinery -------------------------------------------------------------
class _PythonModel(Model):
    """The model protocol for families evaluated in Python: subclasses provide
    `_thaw(state) -> memory` (mutable), `_freeze(memory) -> state` and
    `_run(memory, v) -> y` (advancing the memory); `simulate`, `__call__` and `stream`
    are built on these, so the three agree exactly."""

    __slots__ = ()
    _state_type: type = object

    def __call__(self, v: Any) -> np.ndarray:
        """The output for the input samples `v` from the zero state (see the module).
        A 2-D `v` is a block of channels (channels x samples), each from its zero state."""
        return self.simulate(v)[0]

    def simulate(self, v: Any, state: Any = None) -> tuple[np.ndarray, Any]:
        """(y, final state) for `v` from `state` (default: the zero state).
        `simulate(v[:k])` then `simulate(v[k:], state)` gives exactly `m(v)`. For a 2-D `v`
        (channels x samples) `state` is one state per channel (or None) and a tuple of final
        states comes back."""
        a = _check_signal(v, self._input_name)
        if a.ndim == 2:
            states = (None,) * a.shape[0] if state is None else tuple(state)
            if len(states) != a.shape[0]:
                raise ValueError(f"length mismatch: {a.shape[0]} channels but {len(states)} states")
            runs = [self._simulate1(row, s) for row, s in zip(a, states, strict=True)]
            y = np.stack([r[0] for r in runs]) if runs else np.zeros(a.shape)
            return y, tuple(r[1] for r in runs)
        return self._simulate1(a, state)

    def _simulate1(self, v: np.ndarray, state: Any) -> tuple[np.ndarray, Any]:
        memory = self._thaw(self._checked(state))
        y = self._run(memory, v)
        return y, self._freeze(memory)

    def stream(self, state: Any = None) -> _Stream:  # type: ignore[override]
        """A per-sample stream from `state` (default: the zero state); it agrees with
        `m(v)` sample for sample."""
        return _Stream(self, self._checked(state))

    def _checked(self, state: Any) -> Any:
        if state is not None and not isinstance(state, self._state_type):
            raise TypeError(
                f"state must be a {self._state_type.__name__} for a {type(self).__name__}, "
                f"got {type(state).__name__}"
            )
        return state

    _input_name = "v"

    def _thaw(self, state: Any) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def _freeze(self, memory: Any) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def _run(self, memory: Any, v: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __reduce__(self) -> tuple[Any, ...]:
        return (_from_params, (self._params(),))


class _GridModel(_PythonModel):
    """Shared by the Preisach and KP models: weights on the triangular grid alpha = x_i >=
    beta = x_j of switching levels, and a linear term q."""

    __slots__ = ()

    @property
    def grid(self) -> np.ndarray:
        """The switching levels x_0 < ... < x_K (read-only)."""
        return self._grid  # type: ignore[attr-defined]

    @property
    def weights(self) -> np.ndarray:
        """The weights of the cells alpha = x_i >= beta = x_j, in `numpy.tril_indices`
        order (read-only)."""
        return self._weights  # type: ignore[attr-defined]

    @property
    def density(self) -> np.ndarray:
        """The weights as a (K+1) x (K+1) lower-triangular array: [i, j] is the cell
        alpha = grid[i], beta = grid[j]."""
        n = len(self.grid)
        d = np.zeros((n, n))
        d[np.tril_indices(n)] = self.weights
        return frozen(d)

    @property
    def q(self) -> float:
        """The linear term."""
        return self._q  # type: ignore[attr-defined]

    @property
    def n(self) -> int:
        """The number of cells (relays or kernels), (K+1)(K+2)/2."""
        return len(self.weights)


class _Stream:
    """A model with its own state, advanced sample by sample or block by block. Agrees
    with `model(v)` sample for sample. Get one from `model.stream()`."""

    __slots__ = ("_model", "_start", "_memory")

    def __init__(self, model: _PythonModel, state: Any = None) -> None:
        self._model = model
        self._start = state
        self._memory = model._thaw(state)

    def step(self, x: float) -> float:
        """One input sample in, one output sample out. A NaN/inf sample raises ValueError
        and leaves the state untouched."""
        f = as_real(x, "x")
        if not math.isfinite(f):
            raise ValueError(f"x must be finite, got {f}")
        return float(self._model._run(self._memory, np.array([f]))[0])

    def process(self, block: Any) -> np.ndarray:
        """A block of input samples; checked in full before any is applied."""
        b = _check_signal(as_vector(block, "block"), "block")
        return self._model._run(self._memory, b)

    @property
    def state(self) -> Any:
        """The current state (immutable), usable with `model.simulate(v, state)`."""
        return self._model._freeze(self._memory)

    @property
    def model(self) -> _PythonModel:
        return self._model

    def reset(self) -> None:
        """Return to the state the stream started from."""
        self._memory = self._model._thaw(self._start)


def _invert(
    output: Callable[[float], float],
    target: float,
    u: float,
    current: float,
    q: float,
    saturation: tuple[float, float],
    span: float,
) -> float:
    """The input v that brings the nondecreasing map `output` (the plant's output after
    moving from its current input u, where it gives `current`) closest to `target`: a
    bracket, then bisection down to the last bits of v. Where the map jumps over the
    target, the nearer side. Beyond the saturation levels the relay/kernel part is
    constant, so with q = 0 an unreachable target gives the saturation level."""
    if target == current:
        return u
    lo_sat, hi_sat = saturation
    if target > current:
        lo, g_lo = u, current
        hi = hi_sat if hi_sat > u else u + span
        g_hi = output(hi)
        if g_hi < target:
            if q <= 0.0:
                return hi
            step = max((target - g_hi) / q, span * _EPS)
            for _ in range(64):
                lo, g_lo = hi, g_hi
                hi = hi + step
                if not math.isfinite(hi):
                    raise ValueError(f"desired output {target} is out of reach")
                g_hi = output(hi)
                if g_hi >= target:
                    break
                step *= 2.0
            else:  # pragma: no cover - the linear part always gets there
                return hi
    else:
        hi, g_hi = u, current
        lo = lo_sat if lo_sat < u else u - span
        g_lo = output(lo)
        if g_lo > target:
            if q <= 0.0:
                return lo
            step = max((g_lo - target) / q, span * _EPS)
            for _ in range(64):
                hi, g_hi = lo, g_lo
                lo = lo - step
                if not math.isfinite(lo):
                    raise ValueError(f"desired output {target} is out of reach")
                g_lo = output(lo)
                if g_lo <= target:
                    break
                step *= 2.0
            else:  # pragma: no cover
                return lo
    # bisection: g_lo <= target <= g_hi
    tol = 4.0 * _EPS * max(span, abs(lo), abs(hi))
    while hi - lo > tol:
        mid = lo + 0.5 * (hi - lo)
        if not lo < mid < hi:
            break
        g = output(mid)
        if g < target:
            lo, g_lo = mid, g
        elif g > target:
            hi, g_hi = mid, g
        else:
            return mid
    return lo if target - g_lo <= g_hi - target else hi


def _fit_nonneg(
    design: Callable[[], Iterator[np.ndarray]],
    columns: int,
    u: np.ndarray,
    y: np.ndarray,
    warmup: int,
    offset: bool,
    linear: bool,
) -> tuple[np.ndarray, float, float]:
    """min sum_{k >= warmup} (c + q u_k + D_k w - y_k)^2 over w >= 0, q >= 0 (if
    `linear`, else q = 0) and a free c (if `offset`, else c = 0), by non-negative least
    squares (scipy.optimize.nnls). `design()` yields the rows of D (all samples, in
    order) in blocks. The offset is eliminated by centring; columns constant over the
    fitted samples (relays that never switch) are left at 0, the offset takes them. Small
    problems run on the matrix itself, long records on its Gram matrix."""
    from scipy.optimize import nnls

    n_used = len(u) - warmup
    total = columns + int(linear)
    if n_used * total <= _DIRECT_NNLS:
        D = np.vstack(list(design()))[warmup:] if columns else np.zeros((len(u), 0))[warmup:]
        A = np.column_stack([D, u[warmup:]]) if linear else D
        b = y[warmup:].copy()
        if offset:
            mean_a, mean_b = A.mean(axis=0), float(b.mean())
            A = A - mean_a
            b = b - mean_b
            keep = np.ptp(D, axis=0) > 0 if columns else np.zeros(0, dtype=bool)
            if linear:
                keep = np.append(keep, np.ptp(u[warmup:]) > 0)
        else:
            keep = np.any(A != 0, axis=0)
        x = np.zeros(total)
        if keep.any():
            Ak = A[:, keep]
            scale = np.linalg.norm(Ak, axis=0)
            sol, _ = nnls(Ak / scale, b, maxiter=50 * total + 100)
            x[keep] = sol / scale
        c = mean_b - float(mean_a @ x) if offset else 0.0
    else:
        S = np.zeros((total, total))
        s = np.zeros(total)
        m = np.zeros(total)
        sb = 0.0
        col_min = np.full(total, np.inf)
        col_max = np.full(total, -np.inf)
        start = 0
        for block in design():
            stop = start + len(block)
            lo = max(warmup - start, 0)
            if lo < len(block):
                B = block[lo:]
                if linear:
                    B = np.column_stack([B, u[start + lo : stop]])
                yb = y[start + lo : stop]
                S += B.T @ B
                s += B.T @ yb
                m += B.sum(axis=0)
                sb += float(yb.sum())
                col_min = np.minimum(col_min, B.min(axis=0))
                col_max = np.maximum(col_max, B.max(axis=0))
            start = stop
        if offset:
            keep = col_max > col_min
        else:
            keep = (col_max != 0) | (col_min != 0)
        x, c = _nnls_gram(S, s, m, sb, n_used, keep, offset)
    q = float(x[columns]) if linear else 0.0
    return x[:columns], q, float(c)


def _nnls_gram(
    S: np.ndarray,
    s: np.ndarray,
    m: np.ndarray,
    sb: float,
    n_used: int,
    keep: np.ndarray,
    offset: bool,
    cholesky: bool = False,
) -> tuple[np.ndarray, float]:
    """min ||c + A x - b||^2 over x >= 0 (and a free c if `offset`) from the sums S = A^T A,
    s = A^T b, m = column sums of A, sb = sum b over n_used rows; the columns not in `keep`
    stay 0. NNLS runs on a square root of the (centred, scaled) Gram matrix: its
    eigendecomposition with the numerically null directions dropped, or (`cholesky`, a
    few times cheaper, in the core) its Cholesky factor with a ridge of 1e-12 of the unit
    diagonal, the eigendecomposition only if that fails. Returns (x, c)."""
    from scipy.optimize import nnls

    total = len(s)
    if offset:
        G = S - np.outer(m, m) / n_used
        r = s - m * (sb / n_used)
    else:
        G, r = S, s
    x = np.zeros(total)
    if keep.any():
        Gk = G[np.ix_(keep, keep)]
        d = np.sqrt(np.maximum(np.diag(Gk), 0.0))
        d[d == 0] = 1.0
        Gs = Gk / np.outer(d, d)
        factor = None
        if cholesky:
            # ||L^T x - L^-1 r||^2 = x^T G x - 2 r^T x + const (in the core: a threaded
            # LAPACK is slow on a busy machine at these sizes)
            ridged = np.ascontiguousarray(Gs + 1e-12 * np.eye(len(Gs)))
            factor = _core.preisach_factor(ridged, np.ascontiguousarray(r[keep] / d))
        if factor is not None:
            A_small, b_small = factor
        else:
            ev, V = np.linalg.eigh(Gs)
            big = ev > ev.max() * 1e-13
            root = np.sqrt(ev[big])
            A_small = root[:, None] * V[:, big].T
            b_small = (V[:, big].T @ (r[keep] / d)) / root
        sol, _ = nnls(A_small, b_small, maxiter=50 * total + 100)
        x[keep] = sol / d
    c = (sb - float(m @ x)) / n_used if offset else 0.0
    return x, c


def _fit_arguments(u: Any, y: Any, warmup: Any) -> tuple[np.ndarray, np.ndarray, int]:
    u, y = _finite_vector(u, "u"), _finite_vector(y, "y")
    if len(u) != len(y):
        raise ValueError(f"length mismatch: u has {len(u)} samples, y has {len(y)}")
    warmup = as_count(warmup, "warmup", minimum=0)
    if len(u) - warmup < 2:
        raise ValueError(f"too few samples: {len(u)} with a warmup of {warmup}")
    return u, y, warmup


# -- the Preisach model (core-backed) -----------------------------------------------------
class PreisachState(_State):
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

    def __init__(self, extrema: Any) -> None:
        e = _finite_vector(extrema, "extrema")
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
        return type(other) is type(self) and np.array_equal(self._extrema, other._extrema)  # type: ignore[attr-defined]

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

    @classmethod
    def _wrap(cls, core: _core.Model) -> Any:
        obj = cls.__new__(cls)
        obj._set_core(core)
        return obj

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
    diagonal. Any sign for the model; the compensator needs mu >= 0 and q >= 0. q: a
    linear term.

    Ties, the zero state (demagnetised: relay +1 iff alpha + beta < 0, previous input 0)
    and the evaluation through the memory staircase (in the core) are described in the
    module docstring. A PI model (2.4, 2.5) is the special case of weight p_j h / 2 on
    the nodes of the line alpha - beta = 2 r_j of a grid with spacing h.
    """

    __slots__ = ()

    def __init__(self, grid: Any, weights: Any, q: Any = 0.0) -> None:
        x = _check_grid(grid)
        w = _check_weights(weights, len(x))
        self._set_core(_core.preisach_new(x, w, _finite_real(q, "q")))

    def operators(self, v: Any, state: PreisachState | None = None) -> np.ndarray:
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
        (the largest total weight of a row alpha = x_k or a column beta = x_k), or `tol`
        if larger, plus rounding. With q = 0 the reachable range is [-sum mu, +sum mu];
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
        self._set_core(
            plant._core.compensator(_finite_real(tol, "tol"), as_count(max_iter, "max_iter"))
        )

    @property
    def plant(self) -> PreisachModel:
        return PreisachModel._wrap(_core.preisach_new(self._grid, self._weights, self._q))

    @property
    def accuracy(self) -> float:
        """The bound on |plant(comp(y)) - y| for reachable y (to rounding): half the
        largest output jump (the largest total weight on one grid line), or the solver's
        tolerance if larger."""
        return self._core.accuracy

    def _params(self) -> dict[str, Any]:
        d: dict[str, Any] = {"type": "PreisachCompensator", "plant": self.plant._params()}
        tol, max_iter = _core.preisach_tolerance(self._core)
        if (tol, max_iter) != (0.0, 100):
            d.update(tol=tol, max_iter=max_iter)
        return d

    def __reduce__(self) -> tuple[Any, ...]:
        return (_read, (self._params(),))

    def __repr__(self) -> str:
        return f"PreisachCompensator({self.plant!r})"


def _read(d: dict[str, Any]) -> Model:
    if d["type"] == "PreisachCompensator":
        plant = _read(d["plant"])
        return plant.compensator(d.get("tol", 0.0), d.get("max_iter", 100))  # type: ignore[attr-defined]
    return PreisachModel(d["grid"], d["weights"], d["q"])


READERS.update(PreisachModel=_read, PreisachCompensator=_read)
CORE_KINDS.update({"preisach": PreisachModel._wrap, "preisach-inverse": PreisachCompensator._wrap})


def _default_levels(u: np.ndarray) -> int:
    """Grid levels for a fit on the fitted samples u: 24 (on a POPI plant the peak error
    on unseen inputs stops falling there, about 2 % of the output's range, while the
    cost grows with the relays, levels^2 / 2), fewer for a record too short to
    determine (K+1)(K+2)/2 relays with about four samples each, at least 6."""
    return int(np.clip(math.floor(math.sqrt(len(u) / 2.0)), 6, 24))


def fit_preisach(
    u: Any,
    y: Any,
    grid: Any = None,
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
    u, y, warmup = _fit_arguments(u, y, warmup)
    if grid is None:
        count = _default_levels(u[warmup:]) if levels is None else as_count(levels, "levels")
        x = _auto_grid(u, count)
    else:
        x = _check_grid(grid)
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
    w, c = _nnls_gram(S, s, m, float(yb.sum()), used, keep, offset, cholesky=True)
    q = float(w[n]) if linear else 0.0
    return PreisachModel(x, w[:n], q), float(c)
