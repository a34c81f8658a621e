"""Error measures of the dissertation's tables, and the sense of a hysteresis loop."""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ._arrays import as_vector
from .errors import LengthMismatchError, NonFiniteError


def _pair(
    y: ArrayLike, ref: ArrayLike, names: tuple[str, str] = ("y", "ref")
) -> tuple[np.ndarray, np.ndarray]:
    a, b = as_vector(y, names[0]), as_vector(ref, names[1])
    if len(a) != len(b):
        raise LengthMismatchError(
            f"length mismatch: {names[0]} has {len(a)} samples, {names[1]} {len(b)}"
        )
    if len(a) == 0:
        raise ValueError(f"{names[0]} and {names[1]} are empty")
    for name, x in zip(names, (a, b), strict=True):
        if not np.all(np.isfinite(x)):
            raise NonFiniteError(f"{name} must be finite, but holds NaN or inf")
    return a, b


def peak_error(y: ArrayLike, ref: ArrayLike) -> float:
    """max |y - ref|: the peak error (Tables 3.1, 3.4, 4.3, in the signal's units)."""
    a, b = _pair(y, ref)
    return float(np.max(np.abs(a - b)))


def peak_percent_error(y: ArrayLike, ref: ArrayLike) -> float:
    """100 max |y - ref| / max |ref| (Tables 3.1, 3.4, 4.3)."""
    a, b = _pair(y, ref)
    if not np.any(b):
        raise ValueError("ref is identically zero, so a percent error is undefined")
    d, b = _difference(a, b)
    return float(100.0 * (np.max(np.abs(d)) / np.max(np.abs(b))))


def norm_percent_error(y: ArrayLike, ref: ArrayLike) -> float:
    """100 ||y - ref||_2 / ||ref||_2 (Table 3.4)."""
    a, b = _pair(y, ref)
    if not np.any(b):
        raise ValueError("ref is identically zero, so a percent error is undefined")
    d, b = _difference(a, b)
    (td, nd), (tb, nb) = _norm(d), _norm(b)
    return float(100.0 * (td / tb) * (nd / nb))


def _difference(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a - b, b), both halved where the difference overflows (a and b are finite, so
    only it can): a ratio of the two is the same."""
    with np.errstate(over="ignore"):
        d = a - b
    if np.all(np.isfinite(d)):
        return d, b
    return a / 2 - b / 2, b / 2


def _norm(x: np.ndarray) -> tuple[float, float]:
    """||x||_2 as (m, n) with ||x||_2 = m n, m the largest magnitude: no overflow or
    underflow of the squares (samples of 1e160 or 1e-160), nor of the norm itself."""
    top = float(np.max(np.abs(x)))
    return (0.0, 0.0) if top == 0 else (top, float(np.linalg.norm(x / top)))


def loop_area(v: ArrayLike, y: ArrayLike) -> float:
    """The signed area enclosed by the path (v, y), closed back to its start (shoelace
    formula): positive when the loops run counterclockwise in the (v, y) plane."""
    a, b = _pair(v, y, ("v", "y"))
    # in units of each one's largest sample, scaled back at the end (sums and products of
    # samples near 1e200 would overflow), and centred, which keeps the shoelace sum from
    # cancelling large offsets
    sa = float(np.max(np.abs(a))) or 1.0
    sb = float(np.max(np.abs(b))) or 1.0
    a, b = a / sa, b / sb
    a = a - a.mean()
    b = b - b.mean()
    return float(0.5 * (np.dot(a, np.roll(b, -1)) - np.dot(np.roll(a, -1), b)) * sa * sb)


def loop_orientation(v: ArrayLike, y: ArrayLike) -> Literal["counterclockwise", "clockwise"]:
    """The sense in which the (v, y) loops run, from the sign of their enclosed area:
    "counterclockwise" for a piezo stage and a POPI model (Figure 2.3), "clockwise" for a
    SOPI model (Figure 2.5). ValueError when the path encloses no area."""
    area = loop_area(v, y)
    a, b = as_vector(v, "v"), as_vector(y, "y")
    scale = float(np.ptp(a) * np.ptp(b))
    if scale == 0 or abs(area) <= 1e-12 * scale:
        raise ValueError("the (v, y) path encloses no area: there is no loop to orient")
    return "counterclockwise" if area > 0 else "clockwise"
