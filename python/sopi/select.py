"""Model selection on a user's own measurements: `sopi.fit(v, y, model=...)` for every
available family, and `compare`, which fits them all and tabulates training and
validation errors (the `sopi compare` command)."""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import bouc_wen, generalized, identify, kp, modified, preisach, rate_dependent
from . import creep as creep_module
from ._arrays import as_count, as_flag, as_rate, as_vector
from ._family import Family, operators_given
from .errors import (
    IdentificationWarning,
    LengthMismatchError,
    MissingSampleRateError,
    ParameterError,
)
from .identify import Fit, _input_offset, _lag, _measurement, _warmup, plant_fit
from .lag import delayed
from .models import Model

#: Scored blocks: None (all past the warmup), a count of equal blocks, or (start, stop)
#: sample ranges.
Segments = int | Sequence[tuple[int, int]] | None
#: A ranking: "rms" (None), "peak", or a callable(prediction, measured) -> float.
ScoreRule = str | Callable[[np.ndarray, np.ndarray], float] | None

#: The families `fit` knows, by name: each module declares its own entry.
FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        identify.FAMILY,
        generalized.FAMILY,
        modified.FAMILY,
        rate_dependent.FAMILY,
        preisach.FAMILY,
        kp.FAMILY,
        bouc_wen.FAMILY,
    )
}
AVAILABLE = tuple(FAMILIES)


def fit(
    v: ArrayLike,
    y: ArrayLike,
    model: str = "play",
    fs: float | None = None,
    offset: bool = True,
    warmup: int = 0,
    input_offset: float | None = None,
    lag: int | str = 0,
    warmup_s: float | None = None,
    creep: bool | int = False,
    **options: Any,
) -> Fit[Model]:
    """Identify a model of the given family from input v and output y, with the offsets
    and warmup of `fit_play`: the model acts on v - input_offset (default v[0]), an output
    offset is fitted with offset=True, the first `warmup` samples are left out of the
    error. Every family's fit searches only models that have a compensator, so
    `fit.compensate` works on what it returns.

    model (options): "play" (n, family, thresholds: `fit_play`); "generalized" (n,
    thresholds): one Tanh envelope for both sides; "modified" (n, thresholds, zones,
    dead_zones, iterations, refine): Kuhnen's modified PI; "rate-dependent" (n,
    thresholds; needs fs= in Hz): thresholds growing with the input rate, best fitted on
    data at several frequencies; "preisach", "kp" (grid, levels, linear; "kp" also a, the
    ramp width): relays or Krasnosel'skii-Pokrovskii kernels on a triangular grid by
    non-negative least squares; "bouc-wen": the rate-independent Bouc-Wen model by
    nonlinear least squares. `sopi.select.FAMILIES` lists them.

    creep=True | K (with fs=): the model plus K creep lags (True: 6) on the hysteresis
    output (options creep_on="output", the default, or "input", Kuhnen's form, with the
    families whose linear term is in the input: all but modified and generalized;
    time_constants; the family's own options), the lags' weights fitted where the input
    holds still (`sopi.creep.fit_creep` for the play model, `fit_creep_family` for the
    others): its compensator cancels most of the creep after a step, as far as the
    hysteresis model fits the stage (docs/api.md, `CreepModel` and `sopi.fit`). Given
    `time_constants`, their count is K (with creep=K it must be)."""
    offset = as_flag(offset, "offset")
    if fs is not None:
        fs = as_rate(fs)
    family = FAMILIES.get(model) if isinstance(model, str) else None
    if family is None:
        raise ValueError(f"unknown model family {model!r}; available: {', '.join(AVAILABLE)}")
    if isinstance(creep, np.bool_):
        creep = bool(creep)
    if creep is not None and not isinstance(creep, bool | int | np.integer):
        raise TypeError(f"creep must be True, False or a count of lags, got {creep!r}")
    if creep is not False and creep is not None and creep != 0:
        return _fit_with_creep(
            v, y, model, fs, offset, warmup, input_offset, lag, warmup_s, creep, options
        )
    unknown = set(options) - family.options
    if unknown:
        raise TypeError(f"unknown options for the {model} fit: {sorted(unknown)}")
    if family.measured:
        return family.fit(
            v,
            y,
            offset=offset,
            warmup=warmup,
            input_offset=input_offset,
            lag=lag,
            warmup_s=warmup_s,
            fs=fs,
            **options,
        )
    if family.needs_fs and fs is None:
        raise MissingSampleRateError(f"the {model} fit needs the sample rate: pass fs= (Hz)")
    warmup = _warmup(warmup, warmup_s, fs)
    v, y, warmup = _measurement(v, y, warmup, family.unknowns(options) + offset)
    lag = _lag(lag, v, y, warmup)
    x0 = _input_offset(input_offset, v)
    u = delayed(v - x0, lag)
    rate = {"fs": fs} if family.needs_fs else {}
    m, c = family.fit(u, y, offset=offset, warmup=warmup, **rate, **options)
    return plant_fit(m, c, x0, u, v, y, warmup, lag, rate.get("fs"))


def _fit_with_creep(
    v: ArrayLike,
    y: ArrayLike,
    model: str,
    fs: float | None,  # checked by fit
    offset: bool,
    warmup: int,
    input_offset: float | None,
    lag: int | str,
    warmup_s: float | None,
    creep: bool | int,
    options: dict[str, Any],
) -> Fit[Model]:
    """`sopi.fit(..., creep=True | K)`: a model of the family and K creep lags, fitted
    together (the play model's free weights and the lags in one fit, `fit_creep`; any
    other family in turn with lags on its output or input, `fit_creep_family`)."""
    if model == "play" and options.get("family", "free") != "free":
        # the lags are fitted as extra columns of the free PI fit, whose exact inverse the
        # creep compensator extends
        raise ParameterError(
            f"creep= with model='play' is fitted with the free weights, not "
            f"family={options['family']!r}: drop family= or fit without creep"
        )
    if fs is None:
        raise MissingSampleRateError("creep= needs the sample rate: pass fs= (Hz)")
    family = FAMILIES[model]
    creep_options = {"time_constants", "creep_on"}
    own = {"n", "family", "thresholds"} if model == "play" else set(family.options)
    unknown = set(options) - own - creep_options
    if unknown:
        raise TypeError(f"unknown options for the {model} fit with creep: {sorted(unknown)}")
    on = options.get("creep_on", "output")
    if on not in ("input", "output"):
        raise ParameterError(f"creep_on must be 'input' or 'output', got {on!r}")
    if model in ("modified", "generalized") and on != "output":
        raise ParameterError(
            f"creep_on={on!r}: lags of the input go with a family whose linear term is in "
            f"the input (play, bouc-wen, rate-dependent, kp, preisach); with "
            f"model={model!r} the lags follow the hysteresis output (creep_on='output', the "
            f"default)"
        )
    tau = options.get("time_constants")
    k = as_count(creep_module.DEFAULT_LAGS if creep is True else creep, "creep")
    if k > creep_module.MOST_LAGS:
        raise ParameterError(
            f"creep={k} lags: at most {creep_module.MOST_LAGS} (six cover a stage's creep "
            "from milliseconds to the record's length)"
        )
    if tau is not None:
        tau = creep_module.checked_time_constants(tau)
        given = len(tau)
        if creep is not True and given != k:
            raise LengthMismatchError(
                f"creep={k} lags, but {given} time_constants: give one per lag (or creep=True)"
            )
        k = given
    own_options = {o: x for o, x in options.items() if o not in creep_options}
    # the play fit with creep is fit_creep's (n, or thresholds given, and q); every other
    # family counts (and checks) its own options
    n = as_count(options.get("n", 10), "n") if model == "play" else 0
    unknowns = operators_given(options) + 1 if model == "play" else family.unknowns(own_options)
    warmup = _warmup(warmup, warmup_s, fs)
    v, y, warmup = _measurement(v, y, warmup, unknowns + k + offset)
    lag = _lag(lag, v, y, warmup)
    x0 = _input_offset(input_offset, v)
    u = delayed(v - x0, lag)
    if model == "play":
        m, c = creep_module.fit_creep(
            u,
            y,
            offset,
            warmup,
            fs,
            creep,
            n,
            options.get("thresholds"),
            tau,
            on,
        )
    else:
        times = creep_module.default_time_constants(k, len(u), fs) if tau is None else tau
        if family.needs_fs:
            own_options["fs"] = fs
        m, c = creep_module.fit_creep_family(
            family.fit, u, y, offset, warmup, fs, times, own_options, on=on
        )
    return plant_fit(m, c, x0, u, v, y, warmup, lag)


#: What `compare` fits: label, family, options.
CANDIDATES: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("PI, free weights, n = 20", "play", {"n": 20}),
    ("PI, exponential (paper), n = 10", "play", {"n": 10, "family": "exponential"}),
    ("generalized PI (tanh envelope), n = 10", "generalized", {"n": 10}),
    ("modified PI (dead zones), n = 10", "modified", {"n": 10}),
    ("Preisach, 20 levels", "preisach", {"levels": 20}),
    ("KP, 12 levels", "kp", {"levels": 12}),
    ("Bouc-Wen", "bouc-wen", {}),
)


def _segments(n: int, warmup: int, segments: Segments) -> list[tuple[int, int]]:
    """The scored blocks of a record of n samples: past the warmup in one block (None), in
    `segments` equal blocks (an int), or the given (start, stop) sample ranges."""
    if segments is None:
        return [(warmup, n)]
    if isinstance(segments, (bool, np.bool_)):
        raise TypeError("segments must be a count or (start, stop) sample pairs, got a bool")
    if isinstance(segments, (int, np.integer)):
        k = as_count(segments, "segments")
        if k > n - warmup:  # (10**9 took gigabytes of edges)
            raise ValueError(
                f"segments = {k} is more than the {n - warmup} samples scored past the warmup"
            )
        edges = np.linspace(warmup, n, k + 1).astype(int)
        return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]
    out = []
    for item in segments:
        try:
            a, b = (as_count(x, "segment bound", minimum=-(2**63)) for x in item)
        except (TypeError, ValueError):
            raise TypeError(
                f"segments must be a count or (start, stop) sample pairs, got {item!r}"
            ) from None
        if a < 0:
            raise ValueError(f"segment ({a}, {b}) starts before the record")
        if not a < b <= n:
            raise ValueError(f"segment ({a}, {b}) is not within the {n}-sample record")
        out.append((max(a, warmup), b) if b > warmup else (a, b))
    if not out:
        raise ValueError("segments is empty")
    return out


def _detrended(e: np.ndarray, detrend: str | None) -> np.ndarray:
    if detrend is None:
        return e
    if detrend == "mean":
        return e - np.mean(e)
    if detrend == "linear":
        k = np.arange(len(e), dtype=float)
        return e - np.polyval(np.polyfit(k, e, 1), k) if len(e) > 1 else e - np.mean(e)
    raise ValueError(f"detrend must be None, 'mean' or 'linear', got {detrend!r}")


@dataclass(frozen=True)
class Score:
    """Errors of a fit on one record, past the warmup: peak and RMS, in the output's
    units and in % of the output's peak and RMS deviation from the fitted offset, over
    the scored segments (each detrended as asked); `value`, what `compare` ranks by (the
    RMS, or the user's score)."""

    peak: float
    peak_percent: float
    rms: float
    rms_percent: float
    value: float

    @classmethod
    def of(
        cls,
        prediction: np.ndarray,
        y: np.ndarray,
        offset: float,
        warmup: int,
        segments: Segments = None,
        detrend: str | None = None,
        score: ScoreRule = None,
    ) -> Score:
        blocks = _segments(len(y), warmup, segments)
        e = np.concatenate([_detrended((prediction - y)[a:b], detrend) for a, b in blocks])
        dev = np.concatenate([(y - offset)[a:b] for a, b in blocks])
        peak, rms = float(np.max(np.abs(e))), float(np.sqrt(np.mean(e**2)))
        peak_ref = float(np.max(np.abs(dev))) or 1.0
        rms_ref = float(np.sqrt(np.mean(dev**2))) or 1.0
        if score is None or score == "rms":
            value = rms
        elif score == "peak":
            value = peak
        elif callable(score):
            got = score(
                np.concatenate([prediction[a:b] for a, b in blocks]),
                np.concatenate([y[a:b] for a, b in blocks]),
            )
            try:
                value = float(got)
            except (TypeError, ValueError):
                raise TypeError(
                    f"the score callable must return a number, got {type(got).__name__} {got!r}"
                ) from None
            if math.isnan(value):
                # min() over NaN scores picks whichever came first: a winner by accident
                raise ValueError("the score callable returned NaN: it must return a number")
        else:
            raise ValueError(f"score must be None, 'rms', 'peak' or a callable, got {score!r}")
        return cls(peak, 100 * peak / peak_ref, rms, 100 * rms / rms_ref, value)


def _speed(comp: Model, targets: np.ndarray) -> float:
    """The compensator's speed on (up to 20 000 of) the record's own outputs, in Msamples/s
    (one batch run: a rough figure, for choosing, not a benchmark)."""
    t = np.ascontiguousarray(targets[:20_000])
    if len(t) == 0:
        return float("nan")
    started = time.perf_counter()
    comp(t)
    return len(t) / max(time.perf_counter() - started, 1e-9) / 1e6


@dataclass(frozen=True)
class Comparison:
    """One row per family: its fit, its training score and (with a holdout) its
    validation score; `best` is the label of the winner among the families whose fit has
    a compensator (lowest validation score, or training score without a holdout; the
    score is the RMS error unless `compare` was given another)."""

    rows: tuple[tuple[str, Fit, Score, Score | None], ...]
    best: str
    units: str = "um"
    without_compensator: tuple[str, ...] = ()
    #: each family's compensator speed (Msamples/s, a rough figure)
    compensator_speed: dict[str, float] = field(default_factory=dict)

    def table(self, speed: bool = True) -> str:
        """The comparison as a Markdown table; `speed=False` leaves out the compensators'
        speed (a timing: it differs from run to run)."""
        u = self.units
        head = ["model", f"train peak ({u})", "train peak %", f"train RMS ({u})", "train RMS %"]
        holdout = self.rows[0][3] is not None
        if holdout:
            head += [
                f"holdout peak ({u})",
                "holdout peak %",
                f"holdout RMS ({u})",
                "holdout RMS %",
            ]
        if speed:
            head += ["compensator (Msamples/s)"]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for label, _, train, test in self.rows:
            mark = " (best)" if label == self.best else ""
            cells = [label + mark]
            for s in (train, test) if holdout else (train,):
                assert s is not None
                cells += [
                    f"{s.peak:.4g}",
                    f"{s.peak_percent:.3f}",
                    f"{s.rms:.4g}",
                    f"{s.rms_percent:.3f}",
                ]
            if speed:
                rate = self.compensator_speed.get(label)
                lacking = label in self.without_compensator or rate is None
                cells.append("none" if lacking else f"{rate:.3g}")
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)


def compare(
    v: ArrayLike,
    y: ArrayLike,
    holdout: tuple[ArrayLike, ArrayLike] | None = None,
    warmup: int = 0,
    lag: int | str | None = None,
    segments: Segments = None,
    detrend: str | None = None,
    score: ScoreRule = None,
    fs: float | None = None,
    *,
    candidates: Sequence[tuple[str, str, dict[str, Any]]] = CANDIDATES,
    warmup_s: float | None = None,
    units: str = "um",
    progress: Callable[[str], object] | None = None,
) -> Comparison:
    """Fit every candidate family to (v, y) and score each on the training data and,
    if given, on a holdout record (v2, y2) measured on the same device. With the sample
    rate fs (Hz) the rate-dependent family and the PI model with creep join in. `warmup`
    (samples) or `warmup_s` (seconds, with fs) leaves a start-up transient out of the fits
    and the scores; `lag` is the sensor delay in samples for every family (None: 0), or
    "auto", estimated once from the training record.

    Scores: `segments` splits the scored samples of each record into that many equal
    blocks, or takes (start, stop) sample ranges (of the training record; a holdout is
    split into as many equal blocks); `detrend="mean"` removes each block's mean error (a
    sensor whose zero wanders between blocks), "linear" its linear drift; `score` ranks by
    "rms" (default), "peak" or a callable(prediction, measured) -> float (lower is better)
    on the scored samples. `best` is a family whose fit has a compensator. `units` labels
    the table. `progress`: a callable taking one line of text, told which family is being
    fitted, how far along and how long it took (the CLI prints it)."""
    warmup = _warmup(warmup, warmup_s, fs)
    if lag is None:
        lag = 0
    elif lag == "auto":
        va, ya = np.asarray(v, dtype=float), np.asarray(y, dtype=float)
        lag = _lag(lag, va, ya, as_count(warmup, "warmup", minimum=0))
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a callable taking a line of text, got {progress!r}")
    if isinstance(candidates, (str, bytes)) or not isinstance(candidates, Sequence):
        raise TypeError(
            "candidates must be a sequence of (label, family, options) triples, got "
            f"{type(candidates).__name__}"
        )
    if not candidates and fs is None:
        raise ValueError("candidates is empty: give at least one (label, family, options)")
    if fs is not None:
        candidates = (
            *candidates,
            ("rate-dependent PI, n = 10", "rate-dependent", {"n": 10}),
            ("PI + creep (3 lags), n = 20", "play", {"n": 20, "creep": 3}),
        )
    held = None
    if holdout is not None:
        if isinstance(holdout, np.ndarray) or not (
            isinstance(holdout, Sequence) and len(holdout) == 2
        ):
            raise TypeError("holdout must be a pair (v2, y2) of a validation record")
        v2, y2 = as_vector(holdout[0], "holdout v"), as_vector(holdout[1], "holdout y")
        if len(v2) != len(y2):
            raise LengthMismatchError(f"length mismatch in the holdout: {len(v2)} and {len(y2)}")
        held = (v2, y2, min(as_count(warmup, "warmup", minimum=0), len(v2) // 2))
    held_segments = (
        segments if segments is None or isinstance(segments, (int, np.integer)) else len(segments)
    )
    rows: list[tuple[str, Fit, Score, Score | None]] = []
    lacking: list[str] = []
    speeds: dict[str, float] = {}
    for i, (label, family, options) in enumerate(candidates):
        started = time.perf_counter()
        if progress is not None:
            progress(f"[{i + 1}/{len(candidates)}] fitting {label} ...")
        with warnings.catch_warnings():
            # the holdout and the scores judge each fit; a hint about the record is for a
            # user's own fit
            warnings.simplefilter("ignore", IdentificationWarning)
            f = fit(v, y, model=family, warmup=warmup, fs=fs, lag=lag, **options)
        train = Score.of(
            f.prediction, f.target, f.output_offset, f.warmup, segments, detrend, score
        )
        test = None
        if held is not None:
            v2, y2, w2 = held
            test = Score.of(f.predict(v2), y2, f.output_offset, w2, held_segments, detrend, score)
        try:
            comp = f.model.compensator()
        except ValueError:
            lacking.append(label)
        else:
            speeds[label] = _speed(comp, f.target[f.warmup :] - f.output_offset)
        rows.append((label, f, train, test))
        if progress is not None:
            progress(
                f"[{i + 1}/{len(candidates)}] {label}: RMS {train.rms:.4g} {units}, "
                f"{time.perf_counter() - started:.1f} s"
            )
    usable = [r for r in rows if r[0] not in lacking] or rows
    key = (lambda r: r[3].value) if held is not None else (lambda r: r[2].value)
    best = min(usable, key=key)[0]
    return Comparison(tuple(rows), best, units, tuple(lacking), speeds)
