"""Plain numpy reference for the Prandtl-Ishlinskii models, written from the equations.

Everything here is deliberately naive: per-sample Python loops that follow the
dissertation's equations literally.  Equation numbers refer to Al Janaideh's dissertation
(see the README).

* play operator (2.1, 2.2):   z_k = max(v_k - r, min(v_k + r, z_{k-1})),  z_{-1} = 0
* stop operator (2.7, 2.14):  w_k = e_s(v_k - v_{k-1} + w_{k-1}),  w_{-1} = 0, v_{-1} = 0
                              e_s(x) = min(max(-s, x), s)
* POPI (2.4, 2.5):            y = q v + sum_j p_j F_{r_j}[v]
* SOPI (2.10, 2.11):          y = q v + sum_j g_j E_{s_j}[v]
* inverse (4.10 - 4.14):      q' = 1/q, h_j = q r_j + sum_{i<j} p_i (r_j - r_i),
                              p'_j = -p_j / ((q + S_j)(q + S_{j-1})),  S_j = p_1 + ... + p_j
* initial loading (2.25):     play: q x + sum_j p_j max(x - r_j, 0)
                              stop: q x + sum_j g_j min(x, s_j)
"""

from __future__ import annotations

import math

import numpy as np


def play_scalar(v: float, r: float, z: float) -> float:
    """f_r(v, z) = max(v - r, min(v + r, z))  (2.2)."""
    return max(v - r, min(v + r, z))


def stop_scalar(x: float, s: float) -> float:
    """e_s(x) = min(max(-s, x), s)  (2.14)."""
    return min(max(-s, x), s)


def play_ref(v, r, z0=None):
    """Outputs of the play operators with thresholds r under input v.

    Returns (Y, z) where Y has shape (len(v), len(r)) and z is the final state.
    """
    v = [float(x) for x in np.asarray(v, dtype=float).ravel()]
    r = [float(x) for x in np.asarray(r, dtype=float).ravel()]
    n = len(r)
    z = [0.0] * n if z0 is None else [float(x) for x in np.asarray(z0, dtype=float)]
    out = np.zeros((len(v), n))
    for k, vk in enumerate(v):
        for j in range(n):
            z[j] = play_scalar(vk, r[j], z[j])
            out[k, j] = z[j]
    return out, np.array(z)


def stop_ref(v, s, w0=None, v_prev=0.0):
    """Outputs of the stop operators with thresholds s under input v (recurrence 2.7).

    Returns (W, w) where W has shape (len(v), len(s)) and w is the final state.
    """
    v = [float(x) for x in np.asarray(v, dtype=float).ravel()]
    s = [float(x) for x in np.asarray(s, dtype=float).ravel()]
    n = len(s)
    w = [0.0] * n if w0 is None else [float(x) for x in np.asarray(w0, dtype=float)]
    prev = float(v_prev)
    out = np.zeros((len(v), n))
    for k, vk in enumerate(v):
        for j in range(n):
            w[j] = stop_scalar(vk - prev + w[j], s[j])
            out[k, j] = w[j]
        prev = vk
    return out, np.array(w)


def _combine(v, ops, weights, q):
    v = np.asarray(v, dtype=float).ravel()
    y = np.zeros(len(v))
    for k in range(len(v)):
        acc = q * v[k]
        for j, wj in enumerate(weights):
            acc += wj * ops[k, j]
        y[k] = acc
    return y


def popi_ref(v, r, p, q=0.0, z0=None):
    """POPI output y = q v + sum_j p_j F_{r_j}[v]  (2.4, 2.5)."""
    ops, _ = play_ref(v, r, z0)
    return _combine(v, ops, [float(x) for x in np.asarray(p, dtype=float)], float(q))


def sopi_ref(v, s, g, q=0.0, w0=None, v_prev=0.0):
    """SOPI output y = q v + sum_j g_j E_{s_j}[v]  (2.10, 2.11), plus a linear term."""
    ops, _ = stop_ref(v, s, w0, v_prev)
    return _combine(v, ops, [float(x) for x in np.asarray(g, dtype=float)], float(q))


def inverse_ref(r, p, q):
    """Krejci-Kuhnen inverse of a POPI model (4.11 - 4.13).

    A zero threshold is a linear term: it is merged into q first.
    Returns (h, p_inv, q_inv).  Raises ValueError when not invertible.
    """
    r = [float(x) for x in np.asarray(r, dtype=float)]
    p = [float(x) for x in np.asarray(p, dtype=float)]
    q = float(q)
    while r and r[0] == 0.0:
        q += p[0]
        r = r[1:]
        p = p[1:]
    if q <= 0:
        raise ValueError("not invertible")
    h, pinv = [], []
    partial_prev = q  # q + S_{j-1}
    for j in range(len(r)):
        hj = q * r[j]
        for i in range(j):
            hj += p[i] * (r[j] - r[i])
        partial = partial_prev + p[j]  # q + S_j
        if partial <= 0:
            raise ValueError("not invertible")
        h.append(hj)
        pinv.append(-p[j] / (partial * partial_prev))
        partial_prev = partial
    return np.array(h), np.array(pinv), 1.0 / q


def compensator_ref(r, p, q):
    """Stop form of the inverse: (thresholds h, stop weights -p', linear 1/(q + sum p))."""
    h, pinv, _ = inverse_ref(r, p, q)
    qq = float(q) + float(np.sum(np.asarray(p, dtype=float)))
    return h, -pinv, 1.0 / qq


def initial_loading_play_ref(x, r, p, q=0.0):
    """Discretised (2.25): q x + sum_j p_j max(x - r_j, 0), odd extension for x < 0."""
    x = np.asarray(x, dtype=float).ravel()
    y = np.zeros(len(x))
    for k, xk in enumerate(x):
        a = abs(xk)
        acc = q * a
        for rj, pj in zip(r, p, strict=True):
            acc += pj * max(a - rj, 0.0)
        y[k] = acc if xk >= 0 else -acc
    return y


def initial_loading_stop_ref(x, s, g, q=0.0):
    """Stop initial loading: q x + sum_j g_j min(x, s_j), odd extension for x < 0."""
    x = np.asarray(x, dtype=float).ravel()
    y = np.zeros(len(x))
    for k, xk in enumerate(x):
        a = abs(xk)
        acc = q * a
        for sj, gj in zip(s, g, strict=True):
            acc += gj * min(a, sj)
        y[k] = acc if xk >= 0 else -acc
    return y


def exponential_ref(sigma, alpha, beta, n):
    """Thresholds sigma*j and densities alpha*exp(-beta*r_j), j = 1..n  (3.1, 3.2, 4.5)."""
    r = np.array([sigma * j for j in range(1, n + 1)])
    return r, np.array([alpha * math.exp(-beta * rj) for rj in r])


# ----------------------------------------------------------------------------- inputs


def piecewise_monotone(rng, n_samples=500, scale=10.0, n_turns=None, plateaus=True, start=None):
    """A random piecewise-monotone input with plateaus that need not start at 0.

    Turning points are drawn uniformly in [-scale, scale]; the segments between them
    are sampled with random lengths and random (monotone) spacing; plateaus (runs of
    repeated values) are inserted at random places.
    """
    if n_turns is None:
        n_turns = int(rng.integers(2, 12))
    first = rng.uniform(-scale, scale) if start is None else float(start)
    turns = [first] + list(rng.uniform(-scale, scale, size=n_turns))
    weights = rng.uniform(0.2, 1.0, size=n_turns)
    lengths = np.maximum(2, (weights / weights.sum() * n_samples).astype(int))
    parts = [np.array([first])]
    for a, b, m in zip(turns[:-1], turns[1:], lengths, strict=True):
        # monotone, irregular spacing from a to b (excluding a, including b)
        steps = rng.uniform(0.0, 1.0, size=m)
        frac = np.cumsum(steps) / steps.sum()
        seg = a + (b - a) * frac
        seg[-1] = b
        parts.append(seg)
    v = np.concatenate(parts)
    if plateaus:
        for _ in range(int(rng.integers(1, 5))):
            k = int(rng.integers(0, len(v)))
            rep = int(rng.integers(1, 20))
            v = np.concatenate([v[:k], np.full(rep, v[k]), v[k:]])
    return v[:n_samples] if len(v) > n_samples else v


def random_thresholds(rng, n, r_max=10.0, allow_zero=False):
    """Strictly increasing thresholds in (0, r_max] (first one 0 when allow_zero)."""
    while True:
        r = np.sort(rng.uniform(0.0, r_max, size=n))
        if allow_zero:
            r[0] = 0.0
        if np.all(np.diff(r) > 1e-3 * r_max) and r[-1] > 0 and (allow_zero or r[0] > 1e-3):
            return r


def invertible_weights(rng, n, q, allow_negative=True):
    """Weights such that q + p_1 + ... + p_j stays > 0 for every j (q > 0)."""
    p = rng.uniform(0.01, 1.0, size=n)
    if allow_negative:
        partial = q
        for j in range(n):
            if rng.random() < 0.3:
                # negative, but keep at least 20 % of the current partial sum
                p[j] = -rng.uniform(0.0, 0.8) * partial
            partial += p[j]
    return p


def shoelace_area(x, y):
    """Signed area enclosed by the closed polygon (x, y): > 0 for counterclockwise."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def random_grid(rng, levels, positive=True, q=None, lo=-5.0, hi=5.0):
    """(grid, weights, q) for a model on a triangular grid of `levels` switching levels
    (Preisach, KP): levels at least 1e-3 of the range apart, one weight per cell."""
    while True:
        grid = np.sort(rng.uniform(lo, hi, levels))
        if levels == 1 or np.min(np.diff(grid)) > 1e-3 * (hi - lo):
            break
    n = levels * (levels + 1) // 2
    w = rng.uniform(0.0, 1.0, n) if positive else rng.uniform(-1.0, 1.0, n)
    return grid, w, rng.uniform(0.0, 1.0) if q is None else q


def kp_reference(grid, weights, a, q, v):
    """The KP model (1.4)-(1.6) as written, kernel by kernel (vectorised over the
    kernels, numpy.tril_indices order), from the zero state M = delta(-(alpha + beta) / 2)
    with previous input 0: the memory follows max(M, delta(v - alpha)) while the input
    rises and min(M, delta(v - beta)) while it falls."""
    grid = np.asarray(grid, dtype=float)
    rows, cols = np.tril_indices(len(grid))
    al, be = grid[rows], grid[cols]
    w = np.asarray(weights, dtype=float)

    def delta(x):  # (1.4)
        return np.where(x < 0, -1.0, np.where(x > a, 1.0, -1.0 + 2.0 * x / a))

    M = delta(-(al + be) / 2)
    prev = 0.0
    out = np.empty(len(v))
    for n, s in enumerate(np.asarray(v, dtype=float).tolist()):
        if s > prev:
            M = np.maximum(M, delta(s - al))
        elif s < prev:
            M = np.minimum(M, delta(s - be))
        out[n] = q * s + float(np.dot(w, M))
        prev = s
    return out


# ----------------------------------------------------------------------------- dead zones


def dead_zone_ref(x, z, d):
    """Kuhnen's dead-zone superposition sum_i d_i S_{z_i}(x), term by term:
    S_z(x) = max(x - z, 0) for z > 0, x for z = 0, min(x - z, 0) for z < 0."""
    out = []
    for xk in np.asarray(x, dtype=float).ravel():
        acc = 0.0
        for zi, di in zip(z, d, strict=True):
            if zi > 0:
                acc += di * max(xk - zi, 0.0)
            elif zi < 0:
                acc += di * min(xk - zi, 0.0)
            else:
                acc += di * xk
        out.append(acc)
    return np.array(out)
