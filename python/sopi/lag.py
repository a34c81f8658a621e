"""Sensor delay: a displacement sensor that reports a few samples late (a filter, a
conversion, a bus), and how to estimate the delay from a record.

Why not by the fit error: on a single-frequency record a delay looks like wider
hysteresis, so the error of a fit on the shifted input keeps falling as the assumed delay
grows past the true one. What tells a delay apart is where the output turns. A
rate-independent model's output turns exactly where its input turns; and near a turning
point, before any play operator engages, it moves as a straight line in the input, with
one slope on the way in and another on the way out. The estimate is the shift that makes
the output best fit that kinked line around every clean turning point of the input.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import as_count, as_vector
from .errors import IdentificationError, LengthMismatchError, NonFiniteError

#: The delays `estimate_lag` considers by default: 0 to this many samples.
MAX_LAG = 100
#: The window around a turning point: samples whose input is within this fraction of the
#: input's span from the turning value.
WINDOW = 0.02
#: Turning points: the input must move back by this fraction of its span to count one.
REVERSAL = 0.05


def delayed(u: np.ndarray, lag: int, fill: float = 0.0) -> np.ndarray:
    """u[k - lag], with `fill` before the first sample (a delay line that starts full of
    `fill`)."""
    if lag == 0:
        return u
    out = np.empty_like(u)
    out[:lag] = fill
    out[lag:] = u[: len(u) - lag] if lag < len(u) else u[:0]
    return out


def led(y: np.ndarray, lag: int) -> np.ndarray:
    """y[k + lag], holding the last sample past the end (the trajectory a command leads)."""
    if lag == 0:
        return y
    out = np.empty_like(y)
    if lag < len(y):
        out[: len(y) - lag] = y[lag:]
        out[len(y) - lag :] = y[-1]
    elif len(y):
        out[:] = y[-1]
    return out


def turning_points(v: np.ndarray, reversal: float = REVERSAL) -> list[int]:
    """Indices of the input's turning points: the extremes of a zigzag that counts a turn
    when the input moves back by `reversal` of its span."""
    if len(v) < 3:
        return []
    h = reversal * float(np.ptp(v))
    if h == 0:
        return []
    d = np.diff(v)
    # candidates: the samples where the direction changes (a plateau counts at both ends)
    cand = np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1])) + 1
    cand = np.concatenate([[0], cand, [len(v) - 1]])
    points: list[int] = []
    direction, ext, hi, lo = 0, 0, 0, 0  # 0: not known yet, then +1 rising, -1 falling
    for k in (int(c) for c in cand):
        x = v[k]
        if direction == 0:
            hi = k if x > v[hi] else hi
            lo = k if x < v[lo] else lo
            if x <= v[hi] - h:
                points.append(hi)
                direction, ext = -1, k
            elif x >= v[lo] + h:
                points.append(lo)
                direction, ext = 1, k
        elif direction * (x - v[ext]) > 0:
            ext = k  # further in the same direction
        elif direction * (v[ext] - x) >= h:
            points.append(ext)
            direction, ext = -direction, k
    return points


def estimate_lag(v: ArrayLike, y: ArrayLike, max_lag: int = MAX_LAG, warmup: int = 0) -> int:
    """The sensor delay, in samples from 0 to `max_lag` - 1, by which the output `y` follows
    the input `v`: the shift that best fits, around every clean turning point of the input
    past the warmup, the output as a line in the input with a kink where the input turns
    (see the module's docstring). IdentificationError when the record has no clean turning
    point (the input never reverses, or only through plateaus), or when the best shift is
    the end of the range (`max_lag`): no delay within it explains the turns."""
    v, y = as_vector(v, "v"), as_vector(y, "y")
    if len(v) != len(y):
        raise LengthMismatchError(f"length mismatch: v has {len(v)} samples, y has {len(y)}")
    if len(v) == 0:
        raise ValueError("v and y are empty")
    for name, x in (("v", v), ("y", y)):
        if not np.all(np.isfinite(x)):
            raise NonFiniteError(f"{name} must be finite, but holds NaN or inf")
    max_lag = as_count(max_lag, "max_lag", minimum=0)
    warmup = as_count(warmup, "warmup", minimum=0)
    if max_lag >= len(v):  # no turn can be followed that far (10**9 took gigabytes)
        raise ValueError(f"max_lag = {max_lag} is not below the record's {len(v)} samples")
    if warmup >= len(v):
        raise ValueError(f"warmup = {warmup} leaves none of the record's {len(v)} samples")
    span = float(np.ptp(v[warmup:]))
    cost = np.zeros(max_lag + 1)
    used = 0
    for i in turning_points(v[warmup:]):
        i += warmup
        if not (0 < i < len(v) - 1) or (v[i] - v[i - 1]) * (v[i] - v[i + 1]) <= 0:
            continue  # a plateau: the turn has no single sample
        a, b = i, i
        while a > warmup and abs(v[a - 1] - v[i]) <= WINDOW * span:
            a -= 1
        while b + 1 < len(v) and abs(v[b + 1] - v[i]) <= WINDOW * span:
            b += 1
        if i - a < 3 or b - i < 3 or b + max_lag >= len(v):
            continue
        j = np.arange(a, b + 1)
        dv = v[j] - v[i]
        design = np.column_stack(
            [np.ones(len(j)), np.where(j < i, dv, 0.0), np.where(j >= i, dv, 0.0)]
        )
        # the residual of the kinked line, for every shift at once
        shifted = np.stack([y[j + lag] for lag in range(max_lag + 1)], axis=1)
        coef, *_ = np.linalg.lstsq(design, shifted, rcond=None)
        cost += np.sum((shifted - design @ coef) ** 2, axis=0)
        used += 1
    if used == 0:
        raise IdentificationError(
            "lag='auto' found no clean turning point of the input (it must reverse, not "
            "through a plateau, with a few samples on each side): give the lag in samples"
        )
    best = int(np.argmin(cost))
    if best == max_lag and max_lag > 0:
        raise IdentificationError(
            f"lag='auto': the output turns {max_lag} or more samples after the input, the end "
            "of the range searched: more than a sensor delay (slow dynamics?); give the lag "
            "in samples, or a larger max_lag"
        )
    return best
