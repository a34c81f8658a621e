"""Hysteresis with creep: a hysteresis model plus first-order creep lags of the input
(on="input", with a play, rate-dependent, KP, Preisach or Bouc-Wen model) or of the
hysteresis output (on="output", h = H[v], with a model of any family):

    y_k = H[v]_k + sum_i c_i x_{i,k},   x_{i,k} = a_i x_{i,k-1} + (1 - a_i) v_k   (or h_k),

a_i = exp(-1 / (tau_i fs)), c_i >= 0. After a step of the input, a piezo stack's
displacement keeps drifting for seconds, by 1-5 % of the step: that is the lags' slow part.
The compensator inverts the lag filter in closed form per sample: it subtracts the lags'
memory from the target, then on the input runs the compensator of H + b v, b = sum c_i
(1 - a_i), a model of H's family (the linear term q + b; for Bouc-Wen d + b with h's
dynamics unchanged), for the play model the exact inverse (4.10-4.14) in stop form; on the
output it divides the rest by 1 + b and runs H's own compensator. Each is exact for the
play, modified, generalized and rate-dependent models, the core's solver to a tolerance for
Bouc-Wen, KP and Preisach (`.accuracy`: on the output (1 + b) times H's). The modified and
generalized models have no linear term in v (theirs acts after the dead zones or the
envelopes), so their lags follow the output. Both run in the Rust core
(rust/sopi-core/src/creep.rs).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import _core, _json
from ._arrays import as_rate, as_vector, frozen
from ._state import _FlatState
from .errors import IdentificationWarning, NonFiniteError, ParameterError
from .identify import _bounded_lstsq
from .models import (
    CORE_KINDS,
    READERS,
    Model,
    PlayModel,
    _core_of,
    _wrap_core,
    solver_fields,
    solver_options,
)


class CreepState(_FlatState):
    """State of a creep model or of its compensator: the hysteresis part's state values
    (`hysteresis`, in the core's layout) and the creep lags' outputs (`lags`)."""

    __slots__ = ("_k",)
    _k: int

    @classmethod
    def _from_flat(cls, flat: np.ndarray, k: int) -> CreepState:  # type: ignore[override]
        # k: how many creep lags end the flat values (the rest is the hysteresis part's)
        obj = super()._from_flat(flat)
        object.__setattr__(obj, "_k", k)
        return obj

    @property
    def hysteresis(self) -> np.ndarray:
        return self._flat_values[: len(self._flat_values) - self._k]

    @property
    def lags(self) -> np.ndarray:
        """x_i after the last sample."""
        return self._flat_values[len(self._flat_values) - self._k :]

    def __reduce__(self) -> tuple[Any, ...]:
        return (CreepState._from_flat, (self._flat_values.copy(), self._k))

    def __repr__(self) -> str:
        return f"CreepState(lags={self.lags.tolist()!r})"


class _CreepBase(Model):
    __slots__ = ()
    _state_type = CreepState

    def _parts(self) -> tuple[Model, np.ndarray, np.ndarray, float]:
        h, c, tau, fs = _core.creep_parts(self._core)
        return _wrap_core(h), frozen(c), frozen(tau), fs

    @property
    def on(self) -> str:
        """What the creep lags follow: "input" (v) or "output" (the hysteresis output)."""
        return "output" if _core.creep_on_output(self._core) else "input"

    @property
    def hysteresis(self) -> Model:
        """The hysteresis part H."""
        return self._parts()[0]

    @property
    def weights(self) -> np.ndarray:
        """The creep weights c_i (sum c_i is the creep's share of the static gain)."""
        return self._parts()[1]

    @property
    def time_constants(self) -> np.ndarray:
        """The creep lags' time constants tau_i, in seconds."""
        return self._parts()[2]

    @property
    def fs(self) -> float:
        """The sample rate (Hz) the lags run at."""
        return self._parts()[3]

    def _state_from_flat(self, flat: np.ndarray) -> CreepState:
        return CreepState._from_flat(flat, len(self.weights))

    def _params(self) -> dict[str, Any]:
        h, c, tau, fs = self._parts()
        return {
            "type": type(self).__name__,
            "hysteresis": h._params(),
            "weights": c.tolist(),
            "time_constants": tau.tolist(),
            "fs": fs,
            "on": self.on,
        }

    def __reduce__(self) -> tuple[Any, ...]:
        return (_read, (self._params(),))

    def __repr__(self) -> str:
        play, c, tau, fs = self._parts()
        return (
            f"{type(self).__name__}({play!r}, weights={c.tolist()!r}, "
            f"time_constants={tau.tolist()!r}, fs={fs!r}, on={self.on!r})"
        )


class CreepModel(_CreepBase):
    """A hysteresis model `hysteresis` plus creep: first-order lags with time constants
    `time_constants` (s) and weights `weights` >= 0, at the sample rate `fs` (Hz), of the
    input (`on="input"`, Kuhnen's form, with a play, Bouc-Wen, rate-dependent, KP or
    Preisach model: H + b v is then a model of its family) or of the hysteresis output
    (`on="output"`: a linear filter after the hysteresis, with a model of any family: also
    modified or generalized). A rate-dependent model without a sample rate runs at `fs`.
    The lags start at rest, at what they follow for input 0. Its compensator
    (`compensator()`) is exact where H's is, else within H's accuracy (on the output (1 + b)
    times it), b = sum c_i (1 - a_i)."""

    __slots__ = ()

    def __init__(
        self,
        hysteresis: Model,
        weights: ArrayLike,
        time_constants: ArrayLike,
        fs: float,
        on: str = "input",
    ) -> None:
        from .rate_dependent import RateDependentPlayModel

        if on not in ("input", "output"):
            raise ParameterError(f"on must be 'input' or 'output', got {on!r}")
        rate = as_rate(fs)
        if isinstance(hysteresis, RateDependentPlayModel):
            if hysteresis.fs is None:
                hysteresis = hysteresis.at(rate)
            elif hysteresis.fs != rate:
                raise ParameterError(
                    f"the rate-dependent model runs at {hysteresis.fs} Hz and the creep lags "
                    f"at fs = {rate} Hz: one model has one sample rate"
                )
        if not isinstance(hysteresis, Model):
            raise TypeError(
                f"hysteresis must be a sopi model of a hysteresis family (PlayModel, "
                f"BoucWenModel, ...), got {type(hysteresis).__name__}"
            )
        if on == "input" and isinstance(hysteresis, _families()[-2:]):
            raise ParameterError(
                f"creep lags of the input go with a model whose linear term is in the input "
                f"(play, Bouc-Wen, rate-dependent, KP, Preisach: H + b v is then a model of "
                f"its family); a {type(hysteresis).__name__} has none: pass on='output'"
            )
        self._set_core(
            _core.creep_new(
                _core_of(hysteresis, "CreepModel"),
                as_vector(weights, "weights"),
                as_vector(time_constants, "time_constants"),
                rate,
                on == "output",
            )
        )

    def compensator(self, tol: float = 0.0, max_iter: int = 100) -> CreepCompensator:
        """The compensator: the lag filter's exact inverse per sample, then (on the input)
        the compensator of H + b v (for the play model the exact inverse with linear term
        q + b), or (on the output) H's own compensator; `tol` and `max_iter` go to that one
        where it is the core's solver (Bouc-Wen, KP, Preisach; `.accuracy` states the
        result's), as in `H.compensator(tol, max_iter)`."""
        comp = super().compensator(tol, max_iter)
        assert isinstance(comp, CreepCompensator)
        return comp


class CreepCompensator(_CreepBase):
    """The compensator of a `CreepModel` (build it with `model.compensator()`)."""

    __slots__ = ()

    def __init__(self, *args: object, **kwargs: object) -> None:
        raise TypeError(
            "a CreepCompensator is built by its plant: CreepModel(...).compensator(tol, max_iter)"
        )

    @property
    def plant(self) -> CreepModel:
        h, c, tau, fs = self._parts()
        return CreepModel(h, c, tau, fs, self.on)

    def _params(self) -> dict[str, Any]:
        return {**super()._params(), **solver_fields(self._core)}


def _families() -> tuple[type, ...]:
    """The hysteresis families a creep model takes (the play model first; the last two
    have no linear term in the input, so their lags follow the output)."""
    from .bouc_wen import BoucWenModel
    from .generalized import GeneralizedPlayModel
    from .kp import KPModel
    from .modified import ModifiedPlayModel
    from .preisach import PreisachModel
    from .rate_dependent import RateDependentPlayModel

    return (
        PlayModel,
        BoucWenModel,
        RateDependentPlayModel,
        KPModel,
        PreisachModel,
        ModifiedPlayModel,
        GeneralizedPlayModel,
    )


def _read(d: dict[str, Any]) -> Model:
    from .models import _from_params

    h = _json.within("hysteresis", _from_params, _json.obj(d, "hysteresis"))
    on = _json.get(d, "on", "input")  # files written before "on" hold lags of the input
    if on not in ("input", "output"):
        raise ValueError(f"field 'on' must be 'input' or 'output', got {_json.describe(on)}")
    if "on" not in d and isinstance(h, _families()[-2:]):
        raise ValueError(
            f"a file without the field 'on' holds lags of the input, which a "
            f"{type(h).__name__} does not take: a file of lags after the hysteresis says "
            f'"on": "output"'
        )
    m = CreepModel(
        h,
        _json.vector(d, "weights"),
        _json.vector(d, "time_constants"),
        _json.number(d, "fs"),
        on,
    )
    if d["type"] == "CreepModel":
        return m
    return m.compensator(
        *solver_options(_json.number(d, "tol", 0.0), _json.count(d, "max_iter", 100))
    )


CORE_KINDS.update({"creep": CreepModel._wrap, "creep-inverse": CreepCompensator._wrap})
READERS.update(CreepModel=_read, CreepCompensator=_read)


#: The creep lags `creep=True` fits: with the play model 6 hold a step of the simulated
#: stage (creep 3 %, lags of 0.1, 1 and 10 s) within 0.2 % over 10 s also after a
#: reversal, where 3 leave up to 1.5 % (docs/api.md, `sopi.fit`; other families hold as well
#: as they fit the stage).
DEFAULT_LAGS = 6


#: The most creep lags a fit takes (each lag is a column of every design matrix).
MOST_LAGS = 32


def checked_time_constants(time_constants: ArrayLike) -> np.ndarray:
    """Time constants given to a creep fit: at least one, each finite and > 0 s."""
    tau = as_vector(time_constants, "time_constants")
    if tau.size == 0:
        raise ParameterError("time_constants must hold at least one time constant")
    if not np.all(np.isfinite(tau)):
        raise NonFiniteError(f"time_constants must be finite, got {tau.tolist()}")
    if np.any(tau <= 0):
        raise ParameterError(f"time_constants must be > 0 s, got {tau.tolist()}")
    if tau.size > MOST_LAGS:
        raise ParameterError(f"{tau.size} time_constants: at most {MOST_LAGS}")
    return tau


def default_time_constants(k: int, samples: int, fs: float) -> np.ndarray:
    """k creep time constants, spread logarithmically from 1/1000 of the record (at least
    20 samples) to a third of it: a record determines only the lags it lasts long enough
    to see settle, and a slower lag looks like a constant there."""
    duration = samples / fs
    lo = max(20.0 / fs, duration / 1000.0)
    hi = max(duration / 3.0, 2 * lo)
    return np.geomspace(lo, hi, k) if k > 1 else np.array([np.sqrt(lo * hi)])


def lag_design(u: np.ndarray, time_constants: np.ndarray, fs: float) -> np.ndarray:
    """The creep lags' outputs for the input u, one column per time constant (zero state)."""
    from scipy.signal import lfilter

    a = np.exp(-1.0 / (time_constants * fs))
    return np.column_stack([lfilter([1.0 - ai], [1.0, -ai], u) for ai in a])


#: A hold's input (smoothed over 5 ms) stays within `HOLD_WINDOW` of the record's span
#: over the 0.1 s before or after each of its samples, and within `HOLD_RANGE` over the
#: hold: a measured input's noise (up to about 1e-4 of the span) does not hide a hold,
#: while a ramp or the turn of a sine, which move the hysteresis, is none.
HOLD_WINDOW, HOLD_RANGE = 2.5e-4, 1e-3


def holds(u: np.ndarray, fs: float, warmup: int = 0) -> list[tuple[int, int]]:
    """The (start, stop) sample ranges where the input holds still: runs at least 0.1 s
    long over which u, smoothed over 5 ms (a measured input's noise), ranges over at most
    `HOLD_RANGE` of the record's span, each without its first 10 ms (the stage's ringing
    after the step) and without the warmup. Rate-independent hysteresis is (about)
    constant there, so whatever the output does within a hold is creep (and noise).

    A sample belongs to a run where the 0.1 s before it or the 0.1 s after it stay within
    `HOLD_WINDOW`: every sample of a hold does, and a ramp faster than that per 0.1 s (a
    full-span ramp shorter than 400 s) does not, so it is split from the hold beside it.
    A run that ranges farther than `HOLD_RANGE` (a slower ramp) is no hold."""
    from scipy.ndimage import maximum_filter1d, minimum_filter1d, uniform_filter1d

    x = np.asarray(u, dtype=np.float64)
    if len(x) == 0:
        return []
    skip = max(1, round(0.01 * fs))
    shortest = max(10, round(0.1 * fs))
    with np.errstate(all="ignore"):  # values near the float range's end: no hold, no error
        # halves, so that ranges of values near the float range's end do not overflow
        x = uniform_filter1d(0.5 * x, max(1, round(0.005 * fs)), mode="nearest")
        span = float(np.max(x)) - float(np.min(x))
        band = HOLD_RANGE * span

        def spread(origin: int) -> np.ndarray:
            hi = maximum_filter1d(x, shortest, origin=origin, mode="nearest")
            return hi - minimum_filter1d(x, shortest, origin=origin, mode="nearest")

        # the range over the 0.1 s ending at each sample, and over the 0.1 s starting there
        near = np.minimum(spread((shortest - 1) // 2), spread(-(shortest // 2)))
        still = np.concatenate([[False], near <= HOLD_WINDOW * span, [False]])
    starts = np.flatnonzero(still[1:] & ~still[:-1]).tolist()
    stops = np.flatnonzero(~still[1:] & still[:-1]).tolist()
    out = []
    for first, end in zip(starts, stops, strict=True):
        a = max(first + skip, warmup)
        if end - a >= shortest - skip and float(np.ptp(x[a:end])) <= band:
            out.append((a, end))
    return out


def _holds_for_fit(u: np.ndarray, fs: float, warmup: int) -> list[tuple[int, int]]:
    """`holds` for a creep fit, with a warning where there are none: the lags then come
    from the whole record, where they take up whatever slow linear dynamics it shows
    (creep, or an amplifier's lag, which they may model well) and part of the hysteresis
    model's error."""
    import warnings

    segs = holds(u, fs, warmup)
    if not segs:
        warnings.warn(
            "the input holds still nowhere for 0.1 s past the warmup: the creep lags are "
            "fitted over the whole record, where they take up any slow linear dynamics "
            "(creep, an amplifier's lag) and part of the hysteresis model's error (record "
            "steps held 0.1 s or more to fit creep itself)",
            IdentificationWarning,
            stacklevel=5,  # the caller of sopi.fit
        )
    return segs


def _within_holds(cols: np.ndarray, y: np.ndarray, segs: list[tuple[int, int]]) -> np.ndarray:
    """Weights >= 0 of `cols` that best explain y's changes within the holds: each hold's
    mean is removed from both, so a constant error of the hysteresis model there (it is
    constant while the input holds) cannot pass for creep."""
    A = np.vstack([cols[a:b] - cols[a:b].mean(axis=0) for a, b in segs])
    z = np.concatenate([y[a:b] - y[a:b].mean() for a, b in segs])
    k = cols.shape[1]
    w = _bounded_lstsq(A.T @ A, A.T @ z, np.zeros(k), np.full(k, np.inf))
    return np.maximum(w, 0.0)


def _lagged_gram(
    B: np.ndarray, y: np.ndarray, a: np.ndarray, warmup: int, chunk: int = 1 << 15
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Z^T Z, Z^T y and Z's column sums past the warmup, for Z = [B, L_1[B], ..., L_K[B]]
    (each lag applied to every column of B), built in blocks of rows so that Z itself is
    never held: a long record costs B's memory, not K + 1 times it."""
    from scipy.signal import lfilter

    m = B.shape[1]
    width = m * (len(a) + 1)
    M, Zy, Zs = np.zeros((width, width)), np.zeros(width), np.zeros(width)
    state = [np.zeros((1, m)) for _ in a]
    for start in range(0, len(B), chunk):
        b = B[start : start + chunk]
        parts = [b]
        for i, ai in enumerate(a):
            out, state[i] = lfilter([1.0 - ai], [1.0, -ai], b, axis=0, zi=state[i])
            parts.append(out)
        keep = max(warmup - start, 0)
        if keep >= len(b):
            continue
        Z = np.hstack(parts)[keep:]
        M += Z.T @ Z
        Zy += Z.T @ y[start + keep : start + len(b)]
        Zs += Z.sum(axis=0)
    return M, Zy, Zs


def _fit_output_side(
    u: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    offset: bool,
    warmup: int,
    tau: np.ndarray,
    fs: float,
    segs: list[tuple[int, int]],
    iterations: int = 30,
    spread: bool = False,
) -> tuple[PlayModel, float, np.ndarray]:
    """y = H[u] + sum_i c_i L_i[H[u]] (+ offset) by alternating linear least squares: the
    play model's slopes (> 0) with the lag filter fixed, then the creep weights (>= 0) with
    H fixed, from the holds when the record has them (they converge in a few rounds: the
    weights see H only through the lags' small share). Without holds the weights minimise
    the whole record's error with the slopes solved for each (`_profiled_weights`).

    With H[u] = B @ slopes (`slope_design`) the model is G @ slopes with
    G = B + sum_i c_i L_i[B] = Z W, W = [I; c_1 I; ...; c_K I], so the slopes' normal
    equations for any weights come from one Gram matrix of Z (`_lagged_gram`)."""
    from .identify import _moving, _span, slope_design, with_still_operators

    # With an offset fitted, y about its mean (the offset takes it back), as in the free
    # fit: the normal equations square y's size, and an output zero 1e12 times its span
    # left nothing of the span in them (relative residual 0.37)
    y_mean = float(np.mean(y[warmup:])) if offset and len(y) > warmup else 0.0
    y = y - y_mean
    a = np.exp(-1.0 / (tau * fs))
    full = r
    F = PlayModel(r, np.zeros(len(r))).operators(u)
    keep = _moving(F[warmup:], offset, _span(u, warmup) if spread else 0.0)
    r = r[keep]  # operators still (or, spread, barely moved) past the warmup: weight 0
    B = slope_design(u, r, F[:, keep])  # H[u] = B @ slopes
    m = B.shape[1]
    M, Zy, Zs = _lagged_gram(B, y, a, warmup)
    count = len(u) - warmup
    gain = np.ptp(y) / max(float(np.ptp(u)), 1e-300)
    floor = 1e-6 * gain if gain > 0 else 1e-12
    cols = m + bool(offset)
    lower = np.full(cols, floor)
    if offset:
        lower[-1] = -np.inf
    upper = np.full(cols, np.inf)

    def play_step(w: np.ndarray) -> tuple[np.ndarray, float]:
        W = np.vstack([np.eye(m)] + [wi * np.eye(m) for wi in w])
        gram = np.empty((cols, cols))
        rhs = np.empty(cols)
        gram[:m, :m] = W.T @ M @ W
        rhs[:m] = W.T @ Zy
        if offset:
            gram[m, :m] = gram[:m, m] = W.T @ Zs
            gram[m, m] = count
            rhs[m] = y[warmup:].sum()
        x = _bounded_lstsq(gram, rhs, lower, upper)
        return x[:m], float(x[-1]) if offset else 0.0

    w = np.zeros(len(tau))
    if not segs:
        w = _profiled_weights(y, B, play_step, tau, fs, warmup)
    for _ in range(iterations if segs else 0):
        slopes, _c0 = play_step(w)
        h = B @ slopes
        new = _within_holds(lag_design(h, tau, fs), y - h, segs)
        done = np.max(np.abs(new - w), initial=0.0) <= 1e-9 * max(1.0, float(np.sum(new)))
        w = new
        if done:
            break
    slopes, c0 = play_step(w)  # the slopes and offset that go with the final weights
    model = with_still_operators(full, keep, PlayModel(r, np.diff(slopes), slopes[0]))
    return model, c0 + y_mean, w


def _profiled_weights(
    y: np.ndarray,
    B: np.ndarray,
    play_step: Any,
    tau: np.ndarray,
    fs: float,
    warmup: int,
) -> np.ndarray:
    """Creep weights >= 0 that minimise the record's error over the weights alone, the
    play model's slopes and the offset solved exactly for each (variable projection):
    alternating the two fits zig-zags along the valley between creep and hysteresis for
    thousands of rounds when no hold separates them."""
    from scipy.optimize import least_squares

    def residual(w: np.ndarray) -> np.ndarray:
        slopes, c0 = play_step(w)
        h = B @ slopes
        return (h + lag_design(h, tau, fs) @ w + c0 - y)[warmup:]

    k = len(tau)
    start = np.full(k, 0.01 / k)
    res = least_squares(residual, start, bounds=(np.zeros(k), np.full(k, np.inf)), x_scale=0.01)
    return np.maximum(res.x, 0.0)


def fit_creep(
    u: np.ndarray,
    y: np.ndarray,
    offset: bool,
    warmup: int,
    fs: float,
    creep: bool | int = True,
    n: int = 10,
    thresholds: ArrayLike | None = None,
    time_constants: ArrayLike | None = None,
    on: str = "output",
) -> tuple[CreepModel, float]:
    """Hysteresis and creep identified together: the free PI fit's slope constraints
    (every slope > 0, so invertible) and creep weights >= 0; `creep` lags (True:
    `DEFAULT_LAGS`), at `time_constants` (default: `default_time_constants`), on the input
    or on the play model's output (`on`).

    Where the input holds still (`holds`) the creep weights are fitted to the output's
    changes within each hold: fitted over the whole record they would also absorb the
    hysteresis model's own error (a PI model does not fit a real stage's loops exactly),
    and a compensator built on them over- or under-corrects the drift of a held step. On
    the output the play model and the weights are then fitted in turn (`_fit_output_side`);
    on the input the weights come first and the play model is fitted to the rest. A record
    without holds falls back to one joint least squares over every sample.
    """
    from ._arrays import as_count
    from .identify import _auto_thresholds, _fit_free_with

    if on not in ("input", "output"):
        raise ParameterError(f"creep_on must be 'input' or 'output', got {on!r}")
    if time_constants is None:
        k = DEFAULT_LAGS if creep is True else as_count(creep, "creep")
        tau = default_time_constants(k, len(u), fs)
    else:
        tau = checked_time_constants(time_constants)
    segs = _holds_for_fit(u, fs, warmup)
    if on == "output":
        if thresholds is None:
            r = _auto_thresholds(u, n)
        else:
            r = as_vector(thresholds, "thresholds")
            r = r[r > 0] if r.size and r[0] == 0 else r
        play, c, weights = _fit_output_side(
            u, y, r, offset, warmup, tau, fs, segs, spread=thresholds is None
        )
        return CreepModel(play, weights, tau, fs, "output"), c
    L = lag_design(u, tau, fs)
    if not segs:
        play, c, weights = _fit_free_with(u, y, n, thresholds, offset, warmup, L)
        return CreepModel(play, weights, tau, fs), c
    weights = _within_holds(L, y, segs)  # H[u] is constant within a hold
    play, c, _ = _fit_free_with(u, y - L @ weights, n, thresholds, offset, warmup)
    return CreepModel(play, weights, tau, fs), c


def fit_creep_family(
    family_fit: Any,
    u: np.ndarray,
    y: np.ndarray,
    offset: bool,
    warmup: int,
    fs: float,
    tau: np.ndarray,
    options: dict[str, Any],
    rounds: int = 8,
    on: str = "output",
) -> tuple[CreepModel, float]:
    """A model of any family and creep lags on its output (or, `on="input"`, on its
    input), fitted in turn: `family_fit(u, y, offset=, warmup=, **options) -> (model,
    output offset)` is the family's own fit, so what it returns has a compensator, and so
    has the creep model.

    On the input the lags' outputs are known columns: where the record holds still the
    weights come from the holds alone (H is constant there), then the family is fitted to
    the output less the lags' part.

    On the output, where the record holds still, each round takes the creep weights from
    the hysteresis model of the round before (within the holds), turns the measured output
    into the hysteresis output those lags imply (the lag filter's exact inverse, `h =
    F^-1[y - c]`, its lags settled at the model's rest as the creep model's are), and fits
    the family to that. It stops when the weights settle; of the rounds' pairs it keeps the
    one with the smallest error on the measured output.

    Without holds, on either side, the weights minimise the whole record's error, where
    they also absorb some of the model's own error: two Gauss-Newton steps on the error of
    the family's fit (`_gauss_newton_weights`; fitting the two in turn had crept for
    dozens of rounds along what the record cannot tell apart)."""
    segs = _holds_for_fit(u, fs, warmup)
    k = len(tau)
    if on == "input":
        return _fit_input_side(family_fit, u, y, offset, warmup, fs, tau, options, segs)
    identity = PlayModel([], [], 1.0)  # the lag filter alone: H = v
    h_model, c = family_fit(u, y, offset=offset, warmup=warmup, **options)
    if not segs:
        start = (float(h_model(np.zeros(1))[0]), c)

        def output_residual(
            weights: np.ndarray, rest_c: tuple[float, float]
        ) -> tuple[np.ndarray, CreepModel, float]:
            # the hysteresis output these lags imply (from the rest and offset given),
            # the family fitted to it, and the creep model's error on the record
            rest, c0 = rest_c
            lags = CreepModel(identity, weights, tau, fs, "output").compensator()
            gain = 1.0 + float(np.sum(weights))
            fitted, d = family_fit(
                u, rest + lags(y - c0 - gain * rest), offset=offset, warmup=warmup, **options
            )
            m = CreepModel(fitted, weights, tau, fs, "output")
            c1 = c0 + gain * d
            return (m(u) + c1 - y)[warmup:], m, c1

        # a weight on the output has no unit (output per output)
        return _gauss_newton_weights(output_residual, start, k, 1e-3)
    w = np.zeros(k)
    best: tuple[float, CreepModel, float] | None = None
    for _ in range(rounds):
        h = h_model(u)
        # the lags start settled at H's output at rest (not 0 for every family)
        rest = float(h_model(np.zeros(1))[0])
        cols = rest + lag_design(h - rest, tau, fs)
        new = _within_holds(cols, y - h, segs)
        # they converge by a factor of about 30 a round; to 1e-4 of their sum is well
        # below what a fit of them can tell apart
        settled = np.max(np.abs(new - w), initial=0.0) <= 1e-4 * max(1e-3, float(np.sum(new)))
        w = new
        # the hysteresis output these lags imply, from the rest where the model starts
        lags = CreepModel(identity, w, tau, fs, "output").compensator()
        target = rest + lags(y - c - (1.0 + float(np.sum(w))) * rest)
        h_model, d = family_fit(u, target, offset=offset, warmup=warmup, **options)
        # a constant d inside the filter is (1 + sum w) d at its output, once settled
        c = c + (1.0 + float(np.sum(w))) * d
        m = CreepModel(h_model, w, tau, fs, "output")
        err = float(np.sqrt(np.mean((m(u) + c - y)[warmup:] ** 2)))
        if best is None or err < best[0]:
            best = (err, m, c)
        if settled:
            break
    assert best is not None
    return best[1], best[2]


def _fit_input_side(
    family_fit: Any,
    u: np.ndarray,
    y: np.ndarray,
    offset: bool,
    warmup: int,
    fs: float,
    tau: np.ndarray,
    options: dict[str, Any],
    segs: list[tuple[int, int]],
) -> tuple[CreepModel, float]:
    """`fit_creep_family` with the lags on the input: y = H[u] + L w (+ offset), L the
    lags' outputs for u (`lag_design`). Without holds: k + 1 family fits a step, two
    steps, and the final fit."""
    L = lag_design(u, tau, fs)
    k = len(tau)
    if segs:
        w = _within_holds(L, y, segs)  # H[u] is constant within a hold
        h_model, c = family_fit(u, y - L @ w, offset=offset, warmup=warmup, **options)
        return CreepModel(h_model, w, tau, fs, "input"), c

    def input_residual(weights: np.ndarray, _: object) -> tuple[np.ndarray, CreepModel, float]:
        fitted, c = family_fit(u, y - L @ weights, offset=offset, warmup=warmup, **options)
        m = CreepModel(fitted, weights, tau, fs, "input")
        return (m(u) + c - y)[warmup:], m, c

    # a weight here is output per input unit: nudged by a thousandth of the record's gain
    gain = np.ptp(y) / max(float(np.ptp(u)), 1e-300)
    return _gauss_newton_weights(input_residual, None, k, 1e-3 * (gain if gain > 0 else 1.0))


def _gauss_newton_weights(
    residual: Any, context: Any, k: int, nudge: float, steps: int = 2
) -> tuple[CreepModel, float]:
    """Creep weights for a record without holds, where H and the lags share what the
    record cannot tell apart (fitting the two in turn creeps along that direction for
    dozens of rounds): `residual(w, context) -> (error past the warmup, creep model,
    offset)` runs the family's fit for the lags w; its error is (nearly) linear in w, so
    its derivative along each lag comes from one fit with that weight nudged, and the
    weights from nonnegative least squares on it (a Gauss-Newton step; exact for a family
    fit linear in its own weights), each nudged by `nudge` (in the weights' own units).
    `steps` steps (k + 1 fits each), then one more fit;
    `context` (the output side's rest and offset) is refreshed from the latest model
    before each step. Returns the pair with the smallest error."""
    w = np.zeros(k)
    best: tuple[float, CreepModel, float] | None = None
    for step in range(steps + 1):
        r0, m, c = residual(w, context)
        err = float(np.sqrt(np.mean(r0**2)))
        if best is None or err < best[0]:
            best = (err, m, c)
        if step == steps:
            break
        J = np.empty((len(r0), k))
        for i in range(k):
            e = np.zeros(k)
            e[i] = nudge
            J[:, i] = (residual(w + e, context)[0] - r0) / nudge
        delta = _bounded_lstsq(J.T @ J, -(J.T @ r0), -w, np.full(k, np.inf))
        w = np.maximum(w + delta, 0.0)
        if context is not None:
            context = (float(m.hysteresis(np.zeros(1))[0]), c)
    assert best is not None
    return best[1], best[2]
