"""What the families on a triangular grid of levels (Preisach, KP) share: checks of the
grid, the weights, signals and fit arguments, the automatic grid, and the non-negative
least squares of their fits. Weights are in `numpy.tril_indices` order: one per node
alpha = grid[i] >= beta = grid[j]."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from . import _core
from ._arrays import as_count, as_real, as_real_array, as_signals, as_vector, frozen
from .errors import LengthMismatchError, NonFiniteError, ParameterError

#: Design-matrix entries up to which NNLS runs on the matrix itself (else on its Gram matrix).
DIRECT_NNLS = 4_000_000

#: A ridge on the kernels' weights (the columns scaled to unit norm), none on the linear
#: term: where kernels and the linear term fit the record alike (the kernels of one
#: half-width on the default KP grid sum to a function linear in the input over all of
#: its range), it makes the solution unique, the one of least kernel weights (the linear
#: term takes what the non-negative weights let it). Without it, non-negative least
#: squares took whichever vertex rounding favoured: q = 0.30, 0 or 0.64 for the same
#: record in V, shifted by 1e-9 or in kV, models that agree in the record and part
#: beyond it.
TIE_BREAK = 1e-12


def finite_vector(x: Any, name: str) -> np.ndarray:
    """`x` as a 1-D float64 array, every element finite (NonFiniteError names the first bad one)."""
    a = as_vector(x, name)
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise NonFiniteError(f"{name} must be finite, but {name}[{bad[0]}] is {a[bad[0]]}")
    return a


def finite_real(x: Any, name: str) -> float:
    """`x` as a finite float."""
    f = as_real(x, name)
    if not math.isfinite(f):
        raise NonFiniteError(f"{name} must be finite, got {f}")
    return f


#: The most grid levels the core takes (as its check::MAX_LEVELS).
MAX_LEVELS = 4096


def check_grid(grid: Any) -> np.ndarray:
    """The levels x_0 < ... < x_K: finite, strictly increasing, at least one (read-only copy)."""
    x = finite_vector(grid, "grid")
    if len(x) == 0:
        raise ParameterError("grid must hold at least one switching level")
    if len(x) > MAX_LEVELS:  # before the weights' check, which wants (K+1)(K+2)/2 of them
        raise ParameterError(
            f"too large: the grid levels: {len(x)} exceeds the limit of {MAX_LEVELS}"
        )
    with np.errstate(over="ignore"):  # a step that overflows is still a step up
        bad = np.flatnonzero(np.diff(x) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise ParameterError(
            f"grid must be strictly increasing, but grid[{k}] = {x[k]} <= grid[{k - 1}] = "
            f"{x[k - 1]}"
        )
    return frozen(x.copy())


def _triangle_rows(weights: Any, levels: int) -> np.ndarray:
    """The lower triangle given row by row (row i of i + 1 values), flattened in node
    order; LengthMismatchError for rows of other lengths."""
    rows = [np.asarray(row) for row in weights]
    lengths = [row.size if row.ndim == 1 else -1 for row in rows]
    if lengths != list(range(1, levels + 1)):
        got = [row.size if row.ndim == 1 else f"shape {row.shape}" for row in rows]
        raise LengthMismatchError(
            f"weights given as rows must be the lower triangle of a grid of {levels} "
            f"levels, rows of 1, 2, ..., {levels} values; got rows of {got} values"
        )
    return np.concatenate(rows)


def check_weights(weights: Any, levels: int) -> np.ndarray:
    """The weights in node order (row by row, numpy.tril_indices): 1-D with
    (K+1)(K+2)/2 values, a (K+1) x (K+1) array whose upper triangle is 0, or the lower
    triangle's rows (row i holding its i + 1 values)."""
    count = levels * (levels + 1) // 2
    try:
        a = np.asarray(weights)
    except ValueError:  # rows of different lengths: the triangle's, or a mistake
        a = _triangle_rows(weights, levels)
    if a.ndim > 2:
        raise ValueError(
            f"weights must be 1-D (node order) or 2-D ({levels} x {levels}), got an array of "
            f"shape {a.shape}"
        )
    if a.ndim == 2:
        a = as_real_array(a, "weights")
        if a.shape != (levels, levels):
            raise LengthMismatchError(
                f"a 2-D weights array must be {levels} x {levels} (grid levels squared), "
                f"got shape {a.shape}"
            )
        if np.any(np.triu(a, 1) != 0):
            raise ParameterError("weights above the diagonal (alpha < beta) must be 0")
        a = a[np.tril_indices(levels)]
    w = finite_vector(a, "weights")
    if len(w) != count:
        raise LengthMismatchError(
            f"weights must hold (K+1)(K+2)/2 = {count} values for a grid of {levels} levels "
            f"(one per node alpha = grid[i] >= beta = grid[j]), got {len(w)}"
        )
    return frozen(w.copy())


def check_signal(v: Any, name: str = "v") -> np.ndarray:
    """A 1-D signal or a 2-D block (channels x samples), every sample finite."""
    a = as_signals(v, name)
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        where = tuple(int(i) for i in bad[0])
        at = where[0] if a.ndim == 1 else where
        raise NonFiniteError(f"{name} must be finite, but sample {at} is {a[where]}")
    return a


def density(grid: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The weights as a (K+1) x (K+1) lower-triangular array (read-only): [i, j] is the
    node alpha = grid[i], beta = grid[j]."""
    n = len(grid)
    d = np.zeros((n, n))
    d[np.tril_indices(n)] = weights
    return frozen(d)


def auto_grid(u: np.ndarray, levels: int) -> np.ndarray:
    """`levels` switching levels at the centres of equal cells spanning the input."""
    lo, hi = float(np.min(u)), float(np.max(u))
    if not hi > lo:
        raise ParameterError("the input is constant: it switches no relay")
    return lo + (np.arange(levels) + 0.5) * ((hi - lo) / levels)


def fit_arguments(u: Any, y: Any, warmup: Any) -> tuple[np.ndarray, np.ndarray, int]:
    """(u, y, warmup) of a fit, checked: finite, equally long, at least 2 fitted samples."""
    u, y = finite_vector(u, "u"), finite_vector(y, "y")
    if len(u) != len(y):
        raise LengthMismatchError(f"length mismatch: u has {len(u)} samples, y has {len(y)}")
    warmup = as_count(warmup, "warmup", minimum=0)
    if len(u) - warmup < 2:
        raise ParameterError(f"too few samples: {len(u)} with a warmup of {warmup}")
    return u, y, warmup


def fit_nonneg(
    design: Callable[[], Iterator[np.ndarray]],
    columns: int,
    u: np.ndarray,
    y: np.ndarray,
    warmup: int,
    offset: bool,
    linear: bool,
    min_range: float = 0.0,
    direct: int = DIRECT_NNLS,
) -> tuple[np.ndarray, float, float]:
    """min sum_{k >= warmup} (c + q u_k + D_k w - y_k)^2 over w >= 0, q >= 0 (if
    `linear`, else q = 0) and a free c (if `offset`, else c = 0), by non-negative least
    squares (scipy.optimize.nnls). `design()` yields the rows of D (all samples, in
    order) in blocks. The offset is eliminated by centring; columns constant over the
    fitted samples (relays that never switch) are left at 0, the offset takes them, and with
    an offset so are columns that move by `min_range` or less (kernels the data barely
    touch, whose weights it cannot tell from the offset's). Problems of up to `direct`
    matrix entries run on the matrix itself, larger ones on its Gram matrix. Returns (w, q, c)."""
    from scipy.optimize import nnls

    n_used = len(u) - warmup
    total = columns + int(linear)
    if n_used * total <= direct:
        D = np.vstack(list(design()))[warmup:] if columns else np.zeros((len(u), 0))[warmup:]
        A = np.column_stack([D, u[warmup:]]) if linear else D
        b = y[warmup:].copy()
        if offset:
            mean_a, mean_b = A.mean(axis=0), float(b.mean())
            A = A - mean_a
            b = b - mean_b
            keep = np.ptp(D, axis=0) > min_range if columns else np.zeros(0, dtype=bool)
            if linear:
                keep = np.append(keep, np.ptp(u[warmup:]) > 0)
        else:
            keep = np.any(A != 0, axis=0)
        x = np.zeros(total)
        if keep.any():
            Ak = A[:, keep]
            scale = np.linalg.norm(Ak, axis=0)
            # the kernels' tie-break (see TIE_BREAK): rows sqrt(l) e_j below the matrix
            tied = np.flatnonzero(keep[:columns]) if columns else np.zeros(0, dtype=int)
            rows = np.zeros((len(tied), Ak.shape[1]))
            rows[np.arange(len(tied)), np.arange(len(tied))] = np.sqrt(TIE_BREAK)
            sol, _ = nnls(
                np.vstack([Ak / scale, rows]),
                np.concatenate([b, np.zeros(len(tied))]),
                maxiter=50 * total + 100,
            )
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
            keep = col_max - col_min > np.append(np.full(columns, min_range), [0.0] * linear)
        else:
            keep = (col_max != 0) | (col_min != 0)
        tie = np.append(np.ones(columns, dtype=bool), [False] * linear)
        x, c = nnls_gram(S, s, m, sb, n_used, keep, offset, tie=tie)
    q = float(x[columns]) if linear else 0.0
    return x[:columns], q, float(c)


def nnls_gram(
    S: np.ndarray,
    s: np.ndarray,
    m: np.ndarray,
    sb: float,
    n_used: int,
    keep: np.ndarray,
    offset: bool,
    cholesky: bool = False,
    tie: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """min ||c + A x - b||^2 over x >= 0 (and a free c if `offset`) from the sums S = A^T A,
    s = A^T b, m = column sums of A, sb = sum b over n_used rows; the columns not in `keep`
    stay 0. NNLS runs on a square root of the (centred, scaled) Gram matrix: its
    eigendecomposition with the numerically null directions dropped, or (`cholesky`, a
    few times cheaper, in the core) its Cholesky factor with a ridge of 1e-12 of the unit
    diagonal, the eigendecomposition only if that fails. `tie`: columns that take the
    TIE_BREAK ridge (on the scaled Gram matrix). Returns (x, c)."""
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
        if tie is not None:
            Gs = Gs + TIE_BREAK * np.diag(tie[keep].astype(float))
        factor = None
        if cholesky:
            # ||L^T x - L^-1 r||^2 = x^T G x - 2 r^T x + const (in the core: a threaded
            # LAPACK is slow on a busy machine at these sizes)
            ridged = np.ascontiguousarray(Gs + 1e-12 * np.eye(len(Gs)))
            factor = _core.gram_factor(ridged, np.ascontiguousarray(r[keep] / d))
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
