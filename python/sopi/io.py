"""Measurement files: delimited text (.csv, .txt, .dat, .tsv), NPZ and MATLAB .mat.

`read` finds the input v, the output y and the sample times t by their names (or takes
the columns or arrays it is told), and the sample rate fs from the t column, from the
file (a `# fs = ...` line or an array `fs`) or from the caller. Units are volts for v,
micrometres for y and seconds for t unless a file says otherwise; a t column in ms, us,
ns, min or h (its header says so: `time [ms]`) is converted to seconds.

Text is read in blocks, so memory grows with the samples kept (8 bytes per value of a
used column), not with the file's text; NPZ and MAT files are read only for the arrays
used. Every error is a ValueError or TypeError naming the file.
"""

from __future__ import annotations

import codecs
import csv
import dataclasses
import io
import math
import numbers
import os
import re
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._arrays import as_real, as_vector
from ._json import prefixed
from .errors import LengthMismatchError, NonFiniteError

DEFAULT_UNITS = {"v": "V", "y": "um", "t": "s"}

#: Column names recognised (case-insensitively, units in brackets stripped) when the
#: caller does not name the columns.
NAMES = {
    "v": ("v", "u", "voltage", "input"),
    "y": ("y", "x", "displacement", "position", "output"),
    "t": ("t", "time"),
}
TEXT_SUFFIXES = (".csv", ".txt", ".dat", ".tsv")
SUFFIXES = (*TEXT_SUFFIXES, ".npz", ".mat")
#: A t column is uniform when every sample lies within this fraction of a sample period
#: of the straight line through its first and last samples: rounding of printed times
#: passes, a dropped or repeated sample (half a period or more) does not.
UNIFORM_TOLERANCE = 0.25
#: A sample rate given with a t column agrees with it to this relative tolerance.
FS_TOLERANCE = 1e-3

# Seconds per unit of a t column, as (multiplier, divisor) so that ms, us and ns divide
# exactly once (correctly rounded) instead of multiplying by an inexact 1e-3.
_TIME_UNITS = {
    "s": (1, 1),
    "sec": (1, 1),
    "second": (1, 1),
    "seconds": (1, 1),
    "ms": (1, 1_000),
    "msec": (1, 1_000),
    "us": (1, 1_000_000),
    "\u00b5s": (1, 1_000_000),  # micro sign
    "\u03bcs": (1, 1_000_000),  # Greek mu
    "usec": (1, 1_000_000),
    "ns": (1, 1_000_000_000),
    "min": (60, 1),
    "h": (3600, 1),
}
_DELIMITERS = {
    ",": ",",
    ";": ";",
    "\t": "\t",
    "\\t": "\t",
    "tab": "\t",
    " ": None,
    "space": None,
    "whitespace": None,
}
_MAX_LINE = 1 << 20  # characters; no measurement row is longer, a hostile one may be
_BLOCK = 1 << 20  # characters of text parsed at once
_MAT_NUMERIC = {
    "double",
    "single",
    "int8",
    "uint8",
    "int16",
    "uint16",
    "int32",
    "uint32",
    "int64",
    "uint64",
}

#: A column choice: a name, a 0-based index, None to find it by name, False to leave it out.
Column = int | str | bool | None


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
        # 1-D float64 columns whatever came in (lists, ints), so that write() and the fits
        # take them as they are; complex, bool or 2-D columns are refused here
        for name in ("v", "y", "t"):
            a = getattr(self, name)
            if a is not None:
                object.__setattr__(self, name, as_vector(a, name))
        if self.fs is not None:
            object.__setattr__(self, "fs", as_real(self.fs, "fs"))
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
        if self.fs is not None and self.t is not None and len(self.t) > 1:
            # both given: they must tell the same rate (as `read` has it for a file, by
            # the clock through the first and last samples)
            t_rate = float((len(self.t) - 1) / (self.t[-1] - self.t[0]))
            if abs(self.fs - t_rate) > FS_TOLERANCE * self.fs:
                raise ValueError(
                    f"the sample rate fs = {self.fs:g} Hz disagrees with the t column, "
                    f"sampled at {t_rate:.9g} Hz"
                )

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
            if name not in ("v", "y", "t"):
                raise ValueError(f"a measurement's columns are 'v', 'y' and 't', not {name!r}")
            if getattr(self, name) is None:
                raise ValueError(f"the measurement has no column {name!r}")


# -- the reader ----------------------------------------------------------------------------
def read(
    path: str | os.PathLike[str],
    v: Column = None,
    y: Column = None,
    t: Column = None,
    fs: float | None = None,
    delimiter: str | None = None,
) -> Measurement:
    """Read a measurement from a text, .npz or .mat file (by the file's suffix).

    `v`, `y`, `t` pick the input, output and time columns: a header name (matched
    case-insensitively, units in brackets or parentheses ignored) or a 0-based column
    index (text files); an array name (NPZ, MAT); False to leave the column out. None
    (the default) finds a column by its name: v, u, voltage, input for v; y, x,
    displacement, position, output for y; t, time for t (see `NAMES`). A text file
    without a header needs its columns by index.

    The delimiter of a text file (comma, semicolon, tab or whitespace) is detected from
    its first row unless given (",", ";", "\\t" or "whitespace"). Lines starting with
    "#" are comments; `# fs = 1000` gives the sample rate.

    `fs` (Hz) overrides the file's sample rate; with a t column, t must be uniform (see
    `UNIFORM_TOLERANCE`) and fs, if given, agree with it (`FS_TOLERANCE`); fs is then
    the given rate or, if none, the t column's. ValueError (or TypeError for an
    argument of the wrong type) naming the file for anything unreadable or
    inconsistent.
    """
    p = Path(path)
    columns = {name: _column_arg(p, name, c) for name, c in (("v", v), ("y", y), ("t", t))}
    rate = None if fs is None else _rate_arg(p, fs)
    sep = _delimiter_arg(p, delimiter)
    if not p.is_file():
        if p.exists():  # (it said "no such file" of a directory or a FIFO)
            raise ValueError(f"{p}: not a regular file (a directory, FIFO or device)")
        raise ValueError(f"{p}: no such file")
    suffix = p.suffix.lower()
    if suffix in TEXT_SUFFIXES:
        data, file_rate, units = _read_text(p, columns, sep)
    elif suffix in (".npz", ".mat"):
        if delimiter is not None:
            raise ValueError(f"{p}: a delimiter applies to text files, not {suffix}")
        for name, c in columns.items():
            if isinstance(c, int) and not isinstance(c, bool):
                raise ValueError(
                    f"{p}: {name}={c} is a column index, but the arrays of a {suffix} file "
                    "are chosen by name"
                )
        data, file_rate = _read_npz(p, columns) if suffix == ".npz" else _read_mat(p, columns)
        units = dict(DEFAULT_UNITS)
    else:
        raise ValueError(
            f"{p}: unknown file type {suffix!r} (use {', '.join(SUFFIXES[:-1])} or .mat)"
        )
    return _measurement(p, data, file_rate if rate is None else rate, units)


def _measurement(
    path: Path, data: dict[str, np.ndarray], fs: float | None, units: dict[str, str]
) -> Measurement:
    try:
        m = Measurement(data.get("v"), data.get("y"), None, data.get("t"), units)
    except ValueError as e:
        raise prefixed(e, f"{path}: ") from None
    if len(m) == 0:
        raise ValueError(f"{path}: the file holds no samples")
    if m.t is not None and len(m.t) > 1:
        t_rate = _uniform_rate(path, m.t)
        if fs is None:
            fs = t_rate
        elif abs(fs - t_rate) > FS_TOLERANCE * fs:
            raise ValueError(
                f"{path}: the sample rate fs = {fs:g} Hz disagrees with the t column, "
                f"sampled at {t_rate:.9g} Hz"
            )
    return dataclasses.replace(m, fs=fs) if fs is not None else m


def _uniform_rate(path: Path, t: np.ndarray) -> float:
    """The rate of a uniform clock through t's first and last samples; ValueError when
    a sample lies further than UNIFORM_TOLERANCE periods from it."""
    n = len(t)
    with np.errstate(all="ignore"):  # spans beyond a float's range are refused below
        step = (t[-1] - t[0]) / (n - 1)
        rate = (n - 1) / (t[-1] - t[0])
        worst, where = 0.0, 0
        for start in range(0, n, 1 << 18):  # bounded temporaries for long records
            k = np.arange(start, min(n, start + (1 << 18)), dtype=float)
            off = np.abs(t[start : start + len(k)] - (t[0] + k * step))
            i = int(np.argmax(off))
            if off[i] > worst:
                worst, where = float(off[i]), start + i
    if not (np.isfinite(step) and np.isfinite(rate) and rate > 0):
        raise ValueError(
            f"{path}: the sample times (column 't') from {t[0]:g} to {t[-1]:g} s give no "
            "representable sample rate"
        )
    if not worst <= UNIFORM_TOLERANCE * step:
        raise ValueError(
            f"{path}: the sample times (column 't') are not uniform: sample {where} (t = "
            f"{t[where]:g} s) is {worst / step:.3g} sample periods off a uniform clock "
            f"(tolerance {UNIFORM_TOLERANCE}); sopi's models need a fixed sample rate: "
            "resample the record, or leave out the t column and give fs"
        )
    return float(rate)


def _column_arg(path: Path, name: str, c: Any) -> Column:
    if c is None or c is False or isinstance(c, str):
        return c
    if isinstance(c, (bool, np.bool_)) or not isinstance(c, numbers.Integral):
        raise TypeError(
            f"{path}: {name} must be a column name, a 0-based column index, None (find it "
            f"by name) or False (leave it out), got {c!r}"
        )
    if c < 0:
        raise ValueError(f"{path}: column index {name}={c} must be >= 0")
    return int(c)


def _rate_arg(path: Path, fs: Any) -> float:
    if isinstance(fs, (bool, np.bool_)) or not isinstance(fs, numbers.Real):
        raise TypeError(f"{path}: fs must be a sample rate in Hz, got {fs!r}")
    try:
        value = float(fs)
    except OverflowError:
        raise ValueError(f"{path}: fs is too large for a float") from None
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{path}: fs must be a positive, finite sample rate in Hz, got {value}")
    return value


def _delimiter_arg(path: Path, delimiter: Any) -> str | None:
    """The delimiter character; None for whitespace, "" to detect it from the file."""
    if delimiter is None:
        return ""
    if not isinstance(delimiter, str):
        raise TypeError(f"{path}: delimiter must be a string, got {delimiter!r}")
    key = delimiter if delimiter.strip() == "" else delimiter.strip().lower()
    if key not in _DELIMITERS:
        raise ValueError(
            f"{path}: delimiter must be ',', ';', '\\t' (tab) or 'whitespace', got {delimiter!r}"
        )
    return _DELIMITERS[key]


# -- choosing columns ------------------------------------------------------------------------
_UNIT = re.compile(r"^(.*?)\s*[\[(]\s*([^\])]*?)\s*[\])]\s*$")


def _name_and_unit(header: str) -> tuple[str, str | None]:
    """("voltage", "V") for "Voltage [V]"; the name lower-cased, the unit as written."""
    text = header.strip()
    m = _UNIT.match(text)
    if m:
        return m.group(1).strip().lower(), m.group(2)
    return text.lower(), None


def _choose(path: Path, names: list[str], columns: dict[str, Column], what: str) -> dict[str, int]:
    """The index of each of v, y, t among `names` (lower-cased, units stripped): the
    caller's name or index, else the one recognised name (`NAMES`)."""
    chosen: dict[str, int] = {}
    for role, c in columns.items():
        if isinstance(c, int) and not isinstance(c, bool):
            if c >= len(names):
                raise ValueError(
                    f"{path}: column index {role}={c} is out of range: the file has "
                    f"{len(names)} columns"
                )
            chosen[role] = c
        elif isinstance(c, str):
            key, _ = _name_and_unit(c)
            hits = [i for i, n in enumerate(names) if n == key]
            if not hits:
                raise ValueError(f"{path}: no {what} named {c!r} for {role} (found {names})")
            if len(hits) > 1:
                raise ValueError(f"{path}: the file names {what} {c!r} twice")
            chosen[role] = hits[0]
    for role, c in columns.items():
        if c is not None:
            continue
        hits = [i for i, n in enumerate(names) if n in NAMES[role] and i not in chosen.values()]
        if len(hits) > 1:
            found = [names[i] for i in hits]
            if len(set(found)) == 1:
                raise ValueError(f"{path}: the file names {what} {found[0]!r} twice")
            raise ValueError(
                f"{path}: {what}s {found} could each be {role}; pick one with {role}=NAME "
                f"(--{role} NAME)"
            )
        if hits:
            chosen[role] = hits[0]
    taken = list(chosen.values())
    for i in set(taken):
        if taken.count(i) > 1:
            roles = [r for r, j in chosen.items() if j == i]
            raise ValueError(
                f"{path}: {what} {names[i]!r} is chosen for both {' and '.join(roles)}"
            )
    if "v" not in chosen and "y" not in chosen:
        where = "the header must name a column" if what == "column" else "no array named"
        raise ValueError(
            f"{path}: no input or output {what}: {where} 'v' or 'y' (or "
            f"{', '.join(NAMES['v'][1:])}; {', '.join(NAMES['y'][1:])}), found {names}; "
            "pick them with v=, y= (--v, --y)"
        )
    return chosen


# -- text ------------------------------------------------------------------------------------
def _encoding(path: Path) -> str:
    """UTF-8 (with or without a byte-order mark), UTF-16 with a byte-order mark, else
    Latin-1 (text from Windows tools, e.g. a header "Position [\u00b5m]")."""
    with open(path, "rb") as f:
        head = f.read(1 << 16)
    if head.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return "utf-16"
    try:
        codecs.getincrementaldecoder("utf-8")().decode(head, final=False)
    except UnicodeDecodeError:
        return "latin-1"
    return "utf-8-sig"


def _splitter(sep: str | None) -> Callable[[str], list[str]]:
    if sep is None:
        return str.split

    def split(line: str) -> list[str]:
        return next(csv.reader([line], delimiter=sep))

    return split


def _detect(line: str) -> str | None:
    """The delimiter of a row: semicolon (decimal-comma locales), tab, comma or
    whitespace, in that order of precedence."""
    for sep in (";", "\t", ","):
        if sep in line:
            return sep
    return None


def _number(cell: str) -> float | None:
    """The value of a cell, or None. Stricter than float(): no digit group separators
    ("1_000") or non-ASCII digits, as numpy's parser of the blocks."""
    if not cell.isascii() or "_" in cell:
        return None
    try:
        return float(cell)
    except ValueError:
        return None


def _merge_units(cells: list[str]) -> list[str]:
    """A whitespace-separated header "time (s) voltage [V]": units back on their names."""
    out: list[str] = []
    for c in cells:
        if out and c[:1] in "[(" and not _name_and_unit(out[-1])[1]:
            out[-1] = f"{out[-1]} {c}"
        else:
            out.append(c)
    return out


class _TextReader:
    """One pass over a text file: comments, the header, then blocks of rows."""

    def __init__(self, path: Path, columns: dict[str, Column], sep: str | None) -> None:
        self.path = path
        self.columns = columns
        self.sep: str | None = sep
        self.fs: float | None = None
        self.lineno = 0
        self.names: list[str] = []
        self.units: dict[str, str] = dict(DEFAULT_UNITS)
        self.raw_units: dict[str, str | None] = {}
        self.chosen: dict[str, int] = {}
        self.blocks: dict[str, list[np.ndarray]] = {}

    def error(self, lineno: int, message: str) -> ValueError:
        return ValueError(f"{self.path}: line {lineno}: {message}")

    def lines(self, f: Any) -> Any:
        """(line number, text) of each line that is not blank or a comment."""
        while True:
            line = f.readline(_MAX_LINE)
            if not line:
                return
            self.lineno += 1
            if len(line) >= _MAX_LINE and not line.endswith("\n"):
                raise self.error(self.lineno, f"longer than {_MAX_LINE} characters")
            s = line.strip()
            if not s:
                continue
            if s[0] == "#":
                self.comment(s)
                continue
            yield self.lineno, line

    def comment(self, s: str) -> None:
        key, eq, value = s.lstrip("# \t").partition("=")
        if not eq or key.strip().lower() != "fs":
            return
        m = re.fullmatch(r"(.*?)\s*([kM]?)(?:hz|Hz|HZ)", value.strip())
        number, prefix = (m.group(1), m.group(2)) if m else (value.strip(), "")
        rate = _number(number)
        if rate is not None and prefix:
            rate *= {"k": 1e3, "M": 1e6}[prefix]
        if rate is None or not (math.isfinite(rate) and rate > 0):
            raise self.error(self.lineno, f"bad sample rate line {s!r} (fs must be > 0 Hz)")
        if self.fs is not None and rate != self.fs:
            raise self.error(self.lineno, f"a second sample rate {rate:g} Hz (was {self.fs:g})")
        self.fs = rate

    def header(self, lineno: int, line: str) -> list[str] | None:
        """Take the first row; the row itself when it holds only numbers (no header),
        blank cells aside (an unnamed index column left empty)."""
        if self.sep == "":
            self.sep = _detect(line)
        try:
            cells = _splitter(self.sep)(line.rstrip("\r\n"))
        except csv.Error as e:
            raise self.error(lineno, str(e)) from None
        numbers = [_number(c) is not None for c in cells]
        blank = [not c.strip() for c in cells]
        if any(numbers) and all(n or b for n, b in zip(numbers, blank, strict=True)):
            self.names = [str(i) for i in range(len(cells))]
            given = self.columns.values()
            if any(isinstance(c, str) for c in given) or not any(
                isinstance(c, int) and not isinstance(c, bool) for c in given
            ):
                raise ValueError(
                    f"{self.path}: the file has no header naming its columns; give them by "
                    "0-based index, e.g. sopi.io.read(path, v=0, y=1) or --v 0 --y 1"
                )
            self.chosen = _choose(self.path, self.names, self.columns, "column")
            return [line]
        if self.sep is None:
            cells = _merge_units(cells)
        parsed = [_name_and_unit(c) for c in cells]
        self.names = [n for n, _ in parsed]
        self.chosen = _choose(self.path, self.names, self.columns, "column")
        for role, i in self.chosen.items():
            unit = parsed[i][1]
            self.raw_units[role] = unit
            if unit is not None:
                self.units[role] = unit
        return None

    def parse(self, text: str | list[str], first: int) -> None:
        """Append the values of the chosen columns in a block of rows (a text block from
        line `first` on, or a list of lines): numpy's parser, or the row by row path that
        names the bad cell when it fails."""
        source = io.StringIO(text) if isinstance(text, str) else text
        try:
            a = np.loadtxt(source, delimiter=self.sep, comments=None, dtype=np.float64, ndmin=2)
        except ValueError:
            a = None
        if a is None or a.shape[1] != len(self.names):
            a = self.parse_rows(text, first)
        for role, i in self.chosen.items():
            self.blocks.setdefault(role, []).append(a[:, i].copy())

    def parse_rows(self, text: str | list[str], first: int) -> np.ndarray:
        width = len(self.names)
        split = _splitter(self.sep)
        rows = text.split("\n") if isinstance(text, str) else text
        numbered = [(k, line) for k, line in enumerate(rows, first) if line.strip()]
        out = np.zeros((len(numbered), width))
        for r, (k, line) in enumerate(numbered):
            try:
                row = split(line.rstrip("\r\n"))
            except csv.Error as e:
                raise self.error(k, str(e)) from None
            if len(row) > width:
                # e.g. decimal commas: "1,5,2,25" would otherwise be read as v = 1, y = 5
                raise ValueError(
                    f"{self.path}: line {k} has {len(row)} cells but the first row has "
                    f"{width} (decimal commas? use '.' for decimals)"
                )
            for role, i in self.chosen.items():
                cell = row[i] if i < len(row) else ""
                x = _number(cell)
                if x is None:
                    shown = cell if len(cell) <= 40 else cell[:40] + "..."
                    hint = " (decimal comma? use '.')" if "," in cell else ""
                    raise self.error(k, f"column {role!r}: {shown!r} is not a number{hint}")
                out[r, i] = x
        return out

    def run(self, f: Any) -> None:
        for k, line in self.lines(f):
            if self.header(k, line) is not None:  # no header: the row is data
                self.parse([line], k)
            break
        if not self.names:
            raise ValueError(f"{self.path}: empty file")
        # the rest in blocks of text, each cut after its last line break
        start, tail = self.lineno + 1, ""
        while True:
            chunk = f.read(_BLOCK)
            text = tail + chunk
            cut = text.rfind("\n") + 1 if chunk else len(text)
            block, tail = text[:cut], text[cut:]
            # only the first line can be longer than a block: it began in the last tail
            first = text.find("\n")
            if (first if first >= 0 else len(text)) > _MAX_LINE:
                raise self.error(start, f"longer than {_MAX_LINE} characters")
            if block.strip():
                self.block(block, start)
            start += block.count("\n")
            self.lineno = start
            if not chunk:
                break
        if not self.blocks:
            raise ValueError(f"{self.path}: the file has a header but no data rows")

    def block(self, text: str, first: int) -> None:
        if "#" not in text:
            self.parse(text, first)
            return
        # comment lines among the rows (rare): taken out line by line
        lines: list[str] = []
        row_start = first
        for k, line in enumerate(text.split("\n"), first):
            s = line.strip()
            if s.startswith("#"):
                self.lineno = k
                self.comment(s)
                if any(line.strip() for line in lines):
                    self.parse(lines, row_start)
                lines = []
                row_start = k + 1
            else:
                lines.append(line)
        if any(line.strip() for line in lines):
            self.parse(lines, row_start)

    def columns_read(self) -> dict[str, np.ndarray]:
        data = {}
        for role in list(self.blocks):
            parts = self.blocks.pop(role)  # freed as they are joined
            data[role] = np.concatenate(parts) if len(parts) > 1 else parts[0]
            del parts
        unit = self.raw_units.get("t")
        if "t" in data and unit is not None:
            scale = _TIME_UNITS.get(unit.strip().lower().replace(" ", ""))
            if scale is None:
                raise ValueError(
                    f"{self.path}: the t column's unit {unit!r} is not a time unit sopi "
                    f"knows ({', '.join(sorted(_TIME_UNITS))})"
                )
            mul, div = scale
            with np.errstate(over="ignore"):  # an overflow is refused as non-finite
                if div != 1:
                    data["t"] = data["t"] / div
                elif mul != 1:
                    data["t"] = data["t"] * mul
            self.units["t"] = "s"
        return data


def _read_text(
    path: Path, columns: dict[str, Column], sep: str | None
) -> tuple[dict[str, np.ndarray], float | None, dict[str, str]]:
    reader = _TextReader(path, columns, sep)
    try:
        with open(path, encoding=_encoding(path)) as f:
            reader.run(f)
    except UnicodeError as e:
        raise ValueError(
            f"{path}: not readable as text near line {reader.lineno + 1} ({e})"
        ) from None
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e})") from None
    return reader.columns_read(), reader.fs, reader.units


# -- arrays: NPZ and MAT ------------------------------------------------------------------------
def _choose_arrays(path: Path, keys: list[str], columns: dict[str, Column]) -> dict[str, str]:
    chosen = _choose(path, [k.lower() for k in keys], columns, "array")
    return {role: keys[i] for role, i in chosen.items()}


def _check_array(path: Path, key: str, shape: tuple[int, ...], dtype: np.dtype) -> None:
    """Refuse before reading: anything but real numbers, and shapes that are not a vector
    (MATLAB stores vectors as 1 x N or N x 1)."""
    if dtype.kind == "c":
        raise ValueError(f"{path}: array {key!r} is complex; sopi reads real samples")
    if dtype.kind not in "iuf" or dtype.hasobject:
        raise ValueError(f"{path}: array {key!r} is not numeric (dtype {dtype})")
    if len(shape) > 1 and sorted(shape)[-2] > 1:
        raise ValueError(f"{path}: {key!r} must be a vector, got shape {shape}")


def _vector(a: np.ndarray, key: str, path: Path) -> np.ndarray:
    _check_array(path, key, a.shape, a.dtype)
    return as_vector(np.asarray(a, dtype=np.float64).ravel(), key)


def _scalar_rate(a: np.ndarray, key: str, path: Path) -> float:
    if a.size != 1:
        raise ValueError(f"{path}: {key!r} must hold one sample rate, got shape {a.shape}")
    if a.dtype.kind == "c" or a.dtype.kind not in "iuf" or a.dtype.hasobject:
        raise ValueError(f"{path}: {key!r} must be a real sample rate, got dtype {a.dtype}")
    value = float(a.ravel()[0])
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{path}: {key!r} must be a positive sample rate, got {value}")
    return value


def _npz_member(zf: zipfile.ZipFile, member: str, key: str, path: Path) -> np.ndarray:
    fmt = np.lib.format
    try:
        with zf.open(member) as f:
            version = fmt.read_magic(f)
            read_header = (
                fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
            )
            shape, _, dtype = read_header(f)
            header = f.tell()
    except Exception as e:  # numpy and zipfile raise several types for corrupt members
        raise ValueError(f"{path}: not a readable NPZ file (array {key!r}: {e})") from None
    _check_array(path, key, shape, dtype)
    # the header's shape must fit in the member: a forged one would allocate it
    if math.prod(shape) * dtype.itemsize > zf.getinfo(member).file_size - header:
        raise ValueError(f"{path}: array {key!r} is truncated or corrupt")
    try:
        with zf.open(member) as f:
            return fmt.read_array(f, allow_pickle=False)
    except Exception as e:
        raise ValueError(f"{path}: not a readable NPZ file (array {key!r}: {e})") from None


def _read_npz(path: Path, columns: dict[str, Column]) -> tuple[dict[str, np.ndarray], float | None]:
    try:
        zf = zipfile.ZipFile(path)
    except Exception as e:  # not a zip, or a corrupt directory
        raise ValueError(f"{path}: not a readable NPZ file ({e})") from None
    with zf:
        members = {n[:-4]: n for n in zf.namelist() if n.endswith(".npy")}
        chosen = _choose_arrays(path, list(members), columns)
        data = {
            role: _vector(_npz_member(zf, members[key], key, path), key, path)
            for role, key in chosen.items()
        }
        rate_keys = [k for k in members if k.lower() == "fs"]
        rate = None
        if len(rate_keys) > 1:
            raise ValueError(f"{path}: more than one sample rate array ({rate_keys})")
        if rate_keys:
            key = rate_keys[0]
            rate = _scalar_rate(_npz_member(zf, members[key], key, path), key, path)
    return data, rate


def _read_mat(path: Path, columns: dict[str, Column]) -> tuple[dict[str, np.ndarray], float | None]:
    from scipy.io import loadmat, whosmat

    try:
        info = {name: (tuple(shape), kind) for name, shape, kind in whosmat(path)}
    except Exception as e:  # scipy raises several types for corrupt files
        raise ValueError(f"{path}: not a readable MATLAB file ({e})") from None
    chosen = _choose_arrays(path, [k for k in info if not k.startswith("__")], columns)
    rate_keys = [k for k in info if k.lower() == "fs"]
    if len(rate_keys) > 1:
        raise ValueError(f"{path}: more than one sample rate variable ({rate_keys})")
    wanted = [*chosen.values(), *rate_keys]
    for key in wanted:
        shape, kind = info[key]
        if kind not in _MAT_NUMERIC:
            raise ValueError(f"{path}: variable {key!r} is not numeric (MATLAB class {kind})")
        if key in rate_keys and math.prod(shape) != 1:
            raise ValueError(f"{path}: {key!r} must hold one sample rate, got shape {shape}")
        if len(shape) > 1 and sorted(shape)[-2] > 1:
            raise ValueError(f"{path}: {key!r} must be a vector, got shape {shape}")
    try:
        arrays = loadmat(path, variable_names=wanted)
    except Exception as e:
        raise ValueError(f"{path}: not a readable MATLAB file ({e})") from None
    missing = [k for k in wanted if k not in arrays]
    if missing:
        raise ValueError(f"{path}: not a readable MATLAB file (variables {missing} unreadable)")
    data = {role: _vector(np.asarray(arrays[key]), key, path) for role, key in chosen.items()}
    rate = _scalar_rate(np.asarray(arrays[rate_keys[0]]), rate_keys[0], path) if rate_keys else None
    return data, rate


# -- the writer --------------------------------------------------------------------------------
def write(path: str | os.PathLike[str], m: Measurement) -> None:
    """Write a measurement as delimited text with a header t, v, y (and `# fs = ...` when
    known): .csv and .txt comma-separated, .tsv tab-separated, .dat space-separated;
    or .npz, .mat. `read` reads every one back exactly."""
    if not isinstance(m, Measurement):
        raise TypeError(
            f"write takes a sopi.io.Measurement, e.g. Measurement(v, y, fs=...), got "
            f"{type(m).__name__}"
        )
    p = Path(path)
    cols = {k: getattr(m, k) for k in ("t", "v", "y") if getattr(m, k) is not None}
    suffix = p.suffix.lower()
    if suffix == ".npz":
        extra: dict[str, Any] = {"fs": m.fs} if m.fs is not None else {}
        np.savez(p, **cols, **extra)
    elif suffix == ".mat":
        from scipy.io import savemat

        savemat(p, {**cols, **({"fs": m.fs} if m.fs is not None else {})})
    elif suffix in TEXT_SUFFIXES:
        sep = {".tsv": "\t", ".dat": " "}.get(suffix, ",")
        with open(p, "w", newline="", encoding="utf-8") as f:
            if m.fs is not None:
                f.write(f"# fs = {m.fs!r}\n")
            f.write(sep.join(cols) + "\n")
            block = 1 << 14
            values = list(cols.values())
            for start in range(0, len(m), block):
                rows = zip(*(a[start : start + block].tolist() for a in values), strict=True)
                f.writelines(sep.join(repr(x) for x in row) + "\n" for row in rows)
    else:
        raise ValueError(
            f"{p}: unknown file type {suffix!r} (use {', '.join(SUFFIXES[:-1])} or .mat)"
        )
