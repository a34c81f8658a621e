"""What `sopi.fit` knows of a model family: its registry entry. Each family module declares
one (`FAMILY`) beside its fit, and `sopi.select` collects them, so adding a family is one
declaration, not another branch in `fit`."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._arrays import as_count, as_vector


@dataclass(frozen=True)
class Family:
    """A model family as `sopi.fit(model=name)` runs it.

    fit: `fit(u, y, offset=, warmup=, **options) -> (model, output offset)` on the input
    as the model sees it (u = v - input_offset), or, with `measured=True`, a fit of the
    measured (v, y) that returns a `Fit` itself (the play model's `fit_play`). `fs=` is
    passed too when `needs_fs`. options: the keyword options the fit takes. unknowns: the
    number of parameters it determines for given options (a record must hold more
    samples). summary: one line for the documentation and `sopi fit --help`."""

    name: str
    fit: Callable[..., Any]
    options: frozenset[str]
    unknowns: Callable[[Mapping[str, Any]], int]
    summary: str
    needs_fs: bool = False
    measured: bool = False


def grid_unknowns(fewest_levels: int) -> Callable[[Mapping[str, Any]], int]:
    """Unknowns of a fit on a triangular grid: one weight per node, plus q, for the grid or
    level count given (else the fewest levels the fit chooses by itself)."""

    def count(options: Mapping[str, Any]) -> int:
        grid = options.get("grid")
        levels = len(grid) if grid is not None else options.get("levels") or fewest_levels
        return levels * (levels + 1) // 2 + bool(options.get("linear", True))

    return count


def operators_given(options: Mapping[str, Any], least: int = 1) -> int:
    """The operators a fit's options ask for: `thresholds` given (each, r = 0 included),
    else `n` (default 10), at least `least` (the family's own least: its message, before
    the record's length is judged by it)."""
    th = options.get("thresholds")
    if th is not None:
        return len(as_vector(th, "thresholds"))
    return as_count(options.get("n", 10), "n", minimum=least)


def operator_unknowns(
    extra: int, zones: bool = False, least: int = 1
) -> Callable[[Mapping[str, Any]], int]:
    """Unknowns of a fit with the operators its options ask for (`n` at least `least`)
    and `extra` more; with `zones`, a dead-zone weight each (`dead_zones` given, else
    `zones` on either side of 0 and the one at 0, option default 3)."""

    def count(options: Mapping[str, Any]) -> int:
        k = operators_given(options, least) + extra
        if zones:
            dz = options.get("dead_zones")
            if dz is not None:
                k += len(as_vector(dz, "dead_zones"))
            else:
                k += 2 * as_count(options.get("zones", 3), "zones", minimum=0) + 1
        return k

    return count


def unit_scales(u: np.ndarray, y: np.ndarray, warmup: int) -> tuple[float, float]:
    """The scales a nonlinear fit divides its data by, so that its starting points, bounds
    and floors hold in any units: the input's largest magnitude and the output's range past
    the warmup (each 1 where it is 0 or not finite)."""
    us, ys = float(np.max(np.abs(u))), float(np.ptp(y[warmup:]))
    return (
        us if np.isfinite(us) and us > 0 else 1.0,
        ys if np.isfinite(ys) and ys > 0 else 1.0,
    )
