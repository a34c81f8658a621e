"""What a user would write instead of sopi, as the benchmarks' yardsticks: the POPI
y = q v + sum_j p_j F_{r_j}[v] (2.1, 2.4) from the zero state, once as a per-sample numpy
loop and once as a numba-compiled scalar loop (None when numba is not installed).

The numba kernel uses the scalar min/max form of the play step, which numba compiles to
branch-free code; a form with if/else branches runs at about half its speed, so it would
be a weaker yardstick.
"""

from __future__ import annotations

import numpy as np


def popi_numpy(v: np.ndarray, r: np.ndarray, p: np.ndarray, q: float) -> np.ndarray:
    z = np.zeros_like(r)
    y = np.empty(len(v))
    for k, x in enumerate(v):
        z = np.maximum(x - r, np.minimum(x + r, z))
        y[k] = q * x + p @ z
    return y


def _numba_kernel():
    try:
        import numba
    except ImportError:
        return None

    @numba.njit(cache=False)
    def popi(v, r, p, q):
        n = r.shape[0]
        z = np.zeros(n)
        y = np.empty(v.shape[0])
        for k in range(v.shape[0]):
            x = v[k]
            acc = q * x
            for j in range(n):
                zj = max(x - r[j], min(x + r[j], z[j]))
                z[j] = zj
                acc += p[j] * zj
            y[k] = acc
        return y

    return popi


popi_numba = _numba_kernel()
