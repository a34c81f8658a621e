"""Plain numpy reference for the discrete Preisach model (1.1-1.3), relay by relay.

Relays in numpy.tril_indices order (alpha = grid[i] >= beta = grid[j]); ties as the
library documents them (a diagonal relay at v = alpha takes the direction of the move);
the zero state is the demagnetised one (+1 iff alpha + beta < 0, previous input 0).
"""

from __future__ import annotations

import math

import numpy as np


def _nodes(model):
    rows, cols = np.tril_indices(len(model.grid))
    return model.grid[rows], model.grid[cols]


def relays_through(model, v, g, prev):
    """(1.1) relay by relay for each sample of v, vectorised over the relays; g (the relay
    outputs) is updated in place; returns the relay sums."""
    a, b = _nodes(model)
    w = np.asarray(model.weights)
    out = np.empty(len(v))
    for n, s in enumerate(np.asarray(v, dtype=float).tolist()):
        up, down = a <= s, b >= s
        if s > prev:
            g[down] = -1.0
            g[up] = 1.0
        elif s < prev:
            g[up] = 1.0
            g[down] = -1.0
        else:
            g[up & ~down] = 1.0
            g[down & ~up] = -1.0
        out[n] = float(np.dot(w, g))
        prev = s
    return out


def pattern(model, state=None):
    """(relay outputs, previous input) of a state: the zero state by its definition, any
    other by running its extrema from all relays at -1."""
    a, b = _nodes(model)
    if state is None:
        return np.where(a + b < 0, 1.0, -1.0), 0.0
    g = -np.ones(len(a))
    relays_through(model, state.extrema, g, -math.inf)
    return g, float(state.extrema[-1])


def brute_force(model, v, state=None):
    """The output of a Preisach model, relay by relay: O(K^2) per sample."""
    v = np.asarray(v, dtype=float)
    g, prev = pattern(model, state)
    return model.q * v + relays_through(model, v, g, prev)
