"""Measurement files: CSV (a header naming the columns `v`, `y` and optionally `t`), NPZ
(arrays `v`, `y`, optionally `t` or `fs`) and MATLAB .mat (the same variables, through
scipy). Units are volts for v, micrometres for y and seconds for t unless a file says
otherwise."""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._arrays import as_vector
from .errors import LengthMismatchError, NonFiniteError

DEFAULT_UNITS = {"v": "V", "y": "um", "t": "s"}


@dataclass(frozen=True, eq=False)
class Measurement:
    """Input samples v and output samples y of a stage, with either a sample rate fs (Hz)
    or sample times t (s). Either of v and y may be absent (a desired trajectory has
    only y, an excitation only v)."""

    v: np.ndarray | None
    y: np.ndarray | None
    fs: float | None = None
    t: np.ndarray | None = None
    units: dict[str, str] = field(default_factory=lambda: dict(DEFAULT_UNITS))

    def __post_init__(self) -> None:
        lengths = {
            k: len(a) for k, a in (("v", self.v), ("y", self.y), ("t", self.t)) if a is not None
        }
        if not lengths:
            raise ValueError("a measurement needs at least one of v, y")
        if len(set(lengths.values())) > 1:
            raise LengthMismatchError(f"length mismatch between columns: {lengths}")
        for name in ("v", "y", "t"):
            a = getattr(self, name)
            if a is not None:
                bad = np.flatnonzero(~np.isfinite(a))
                if bad.size:
                    raise NonFiniteError(
                        f"column {name!r} must be finite, but sample {bad[0]} is {a[bad[0]]}"
                    )
        if self.fs is not None and not (np.isfinite(self.fs) and self.fs > 0):
            raise ValueError(f"fs must be a positive sample rate, got {self.fs}")
        if self.t is not None and len(self.t) > 1 and np.any(np.diff(self.t) <= 0):
            raise ValueError("column 't' must be strictly increasing")

    def __len__(self) -> int:
        for a in (self.v, self.y, self.t):
            if a is not None:
                return len(a)
        return 0  # pragma: no cover - __post_init__ forbids it

    @property
    def sample_rate(self) -> float | None:
        """fs, or the rate implied by t (its median spacing), or None."""
        if self.fs is not None:
            return self.fs
        if self.t is not None and len(self.t) > 1:
            return float(1.0 / np.median(np.diff(self.t)))
        return None

    @property
    def time(self) -> np.ndarray:
        """t, or k / fs, or the sample index."""
        if self.t is not None:
            return self.t
        rate = self.sample_rate
        k = np.arange(len(self), dtype=float)
        return k / rate if rate else k

    def require(self, *names: str) -> None:
        """ValueError naming the first missing column."""
        for name in names:
            if getattr(self, name) is None:
                raise ValueError(f"the measurement has no column {name!r}")


def _vector(a: Any, name: str, path: str | os.PathLike[str]) -> np.ndarray:
    try:
        x = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{os.fspath(path)}: column {name!r} is not numeric ({e})") from None
    # MATLAB stores vectors as 1 x N or N x 1; anything with two real axes is not a signal
    if x.ndim > 1 and sorted(x.shape)[-2] > 1:
        raise ValueError(f"{os.fspath(path)}: {name!r} must be a vector, got shape {x.shape}")
    return as_vector(x.ravel(), name)


def read(path: str | os.PathLike[str]) -> Measurement:
    """Read a measurement from .csv, .npz or .mat (by the file's suffix)."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no such file")
    suffix = p.suffix.lower()
    if suffix == ".npz":
        try:
            with np.load(p) as z:
                data = {k: z[k] for k in z.files}
        except Exception as e:  # numpy raises several types for corrupt archives
            raise ValueError(f"{p}: not a readable NPZ file ({e})") from None
    elif suffix == ".mat":
        from scipy.io import loadmat

        try:
            data = {k: a for k, a in loadmat(p).items() if not k.startswith("__")}
        except Exception as e:  # scipy raises several types for corrupt files
            raise ValueError(f"{p}: not a readable MATLAB file ({e})") from None
    elif suffix in (".csv", ".txt"):
        return _read_csv(p)
    else:
        raise ValueError(f"{p}: unknown file type {suffix!r} (use .csv, .npz or .mat)")
    return _from_arrays(data, p)


def _from_arrays(data: dict[str, Any], path: Path) -> Measurement:
    if "v" not in data and "y" not in data:
        raise ValueError(f"{path}: no array named 'v' or 'y' (found {sorted(data)})")
    cols = {k: _vector(data[k], k, path) for k in ("v", "y", "t") if k in data}
    fs = float(np.asarray(data["fs"]).ravel()[0]) if "fs" in data else None
    try:
        return Measurement(cols.get("v"), cols.get("y"), fs, cols.get("t"))
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def _read_csv(path: Path) -> Measurement:
    fs = None
    try:
        # utf-8-sig: a byte-order mark (Excel's "CSV UTF-8") must not hide column v
        with open(path, newline="", encoding="utf-8-sig") as f:
            lines = [line for line in f if line.strip()]
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read ({e})") from None
    body = []
    for line in lines:
        if line.lstrip().startswith("#"):
            key, _, value = line.lstrip("# ").partition("=")
            if key.strip() == "fs":
                try:
                    fs = float(value)
                except ValueError:
                    raise ValueError(f"{path}: bad sample rate line {line.strip()!r}") from None
        else:
            body.append(line)
    if not body:
        raise ValueError(f"{path}: empty file")
    rows = list(csv.reader(body))
    header = [h.strip().lower() for h in rows[0]]
    names = [h.split("[")[0].split("(")[0].strip() for h in header]
    if "v" not in names and "y" not in names:
        raise ValueError(f"{path}: the header must name a column 'v' or 'y' (found {rows[0]})")
    for name in ("v", "y", "t"):
        if names.count(name) > 1:
            raise ValueError(f"{path}: the header names column {name!r} twice")
    if len(rows) < 2:
        raise ValueError(f"{path}: the file has a header but no data rows")
    for k, row in enumerate(rows[1:], start=2):
        if len(row) > len(header):
            # e.g. decimal commas: "1,5,2,25" would otherwise be read as v = 1, y = 5
            raise ValueError(
                f"{path}: line {k} has {len(row)} cells but the header names {len(header)} "
                "columns (decimal commas? use '.' for decimals)"
            )
    data = {}
    for name in ("v", "y", "t"):
        if name in names:
            i = names.index(name)
            values = []
            for k, row in enumerate(rows[1:], start=2):
                try:
                    values.append(float(row[i]))
                except (IndexError, ValueError):
                    cell = row[i] if i < len(row) else ""
                    raise ValueError(
                        f"{path}: line {k}, column {name!r}: {cell!r} is not a number"
                    ) from None
            data[name] = np.array(values)
    return _from_arrays(data, path) if fs is None else _from_arrays({**data, "fs": fs}, path)


def write(path: str | os.PathLike[str], m: Measurement) -> None:
    """Write a measurement as .csv (with `# fs = ...` when known), .npz or .mat."""
    p = Path(path)
    cols = {k: getattr(m, k) for k in ("t", "v", "y") if getattr(m, k) is not None}
    suffix = p.suffix.lower()
    if suffix == ".npz":
        extra: dict[str, Any] = {"fs": m.fs} if m.fs is not None else {}
        np.savez(p, **cols, **extra)
    elif suffix == ".mat":
        from scipy.io import savemat

        savemat(p, {**cols, **({"fs": m.fs} if m.fs is not None else {})})
    elif suffix in (".csv", ".txt"):
        with open(p, "w", newline="", encoding="utf-8") as f:
            if m.fs is not None:
                f.write(f"# fs = {m.fs!r}\n")
            w = csv.writer(f)
            w.writerow(list(cols))
            for row in zip(*cols.values(), strict=True):
                w.writerow([repr(float(x)) for x in row])
    else:
        raise ValueError(f"{p}: unknown file type {suffix!r} (use .csv, .npz or .mat)")
