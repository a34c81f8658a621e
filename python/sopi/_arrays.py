"""Conversion of user input to the contiguous float64 arrays the core reads.

Only types and shapes are checked here; finiteness and ordering are checked once, in
the Rust core, whose messages name the offending element.
"""

from __future__ import annotations

import math
import numbers
import operator
from typing import Any

import numpy as np

# booleans are not numbers here: q=True would be read as 1
_REAL_KINDS = "iuf"
#: The largest count (operators, samples, iterations) the core takes: the limit of exact
#: integers in a float, far beyond any memory.
MAX_COUNT = 2**53


def _not_masked(x: Any, name: str) -> None:
    # numpy would hand over the masked samples' values as if they were measured
    if isinstance(x, np.ma.MaskedArray):
        raise TypeError(
            f"{name} is a masked array: fill its masked samples ({name}.filled(value)) or "
            f"drop them ({name}.compressed()) first"
        )


def as_vector(x: Any, name: str) -> np.ndarray:
    """`x` as a 1-D C-contiguous float64 array (no copy when it already is one)."""
    _not_masked(x, name)
    if isinstance(x, np.ndarray) and x.dtype == np.float64 and x.ndim == 1 and x.flags.c_contiguous:
        return x
    try:
        a = np.asarray(x)
    except (ValueError, TypeError) as e:
        raise ValueError(f"{name} must be a 1-D array of real numbers: {e}") from None
    if a.dtype.kind not in _REAL_KINDS:
        raise TypeError(f"{name} must hold real numbers, got dtype {a.dtype}")
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got an array of shape {a.shape}")
    return np.ascontiguousarray(a, dtype=np.float64)


def as_signals(x: Any, name: str) -> np.ndarray:
    """`x` as a 1-D signal or a 2-D block of signals (channels x samples, channels first),
    C-contiguous float64 (no copy when it already is)."""
    _not_masked(x, name)
    if isinstance(x, np.ndarray) and x.ndim == 2:
        if x.dtype.kind not in _REAL_KINDS:
            raise TypeError(f"{name} must hold real numbers, got dtype {x.dtype}")
        return np.ascontiguousarray(x, dtype=np.float64)
    try:
        a = np.asarray(x)
    except (ValueError, TypeError) as e:
        raise ValueError(f"{name} must be an array of real numbers: {e}") from None
    if a.ndim == 2:
        return as_signals(a, name)
    if a.ndim > 2:
        raise ValueError(
            f"{name} must be 1-D (one signal) or 2-D (channels x samples), got an array of "
            f"shape {a.shape}"
        )
    return as_vector(a, name)


def as_real(x: Any, name: str) -> float:
    """`x` as a float; TypeError for anything that is not a real number."""
    if isinstance(x, np.ndarray) and x.ndim == 0 and x.dtype.kind in _REAL_KINDS:
        return float(x)
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(x).__name__}")
    try:
        return float(x)
    except OverflowError:
        raise ValueError(f"{name} is an integer too large for a float") from None


#: The largest sample magnitude the fits (offline and online) take: least squares
#: squares its data, and squares of samples beyond this overflow.
LARGEST_SAMPLE = 1e150


def as_real_array(x: Any, name: str) -> np.ndarray:
    """`x` (any shape) as a C-contiguous float64 array; TypeError for bools, complex
    numbers, text and objects, as for the input of a model."""
    _not_masked(x, name)
    try:
        a = np.asarray(x)
    except (ValueError, TypeError) as e:  # ragged nested lists
        raise ValueError(f"{name} must be an array of real numbers: {e}") from None
    if a.dtype.kind not in _REAL_KINDS:
        raise TypeError(f"{name} must hold real numbers, got dtype {a.dtype}")
    return np.ascontiguousarray(a, dtype=np.float64)


def as_flag(x: Any, name: str) -> bool:
    """`x` as a bool: True or False (numpy's too), else a TypeError naming it ("no" is
    not False)."""
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    raise TypeError(f"{name} must be True or False, got {x!r}")


def as_rate(fs: Any, name: str = "fs") -> float:
    """A sample rate in Hz: a finite float > 0, else a ParameterError naming it."""
    from .errors import ParameterError

    value = as_real(fs, name)
    if not (math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} must be a positive, finite sample rate in Hz, got {fs}")
    return value


def as_count(n: Any, name: str, minimum: int = 1) -> int:
    """`n` as an int >= minimum; TypeError for non-integers."""
    if isinstance(n, (bool, np.bool_)):
        raise TypeError(f"{name} must be an integer, got bool")
    try:
        k = operator.index(n)
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {type(n).__name__}") from None
    if k < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {k}")
    if k > MAX_COUNT:
        raise ValueError(f"{name} = {k} is too large (at most 2**53)")
    return k


def frozen(a: np.ndarray) -> np.ndarray:
    """A read-only copy of `a` in storage that numpy cannot unlock (an immutable bytes
    buffer: `flags.writeable = True` raises), so parameters and states cannot be changed
    behind the core's back."""
    a = np.ascontiguousarray(a)
    out = np.frombuffer(a.tobytes(), dtype=a.dtype).reshape(a.shape)
    return out
