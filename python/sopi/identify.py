"""Identification: a POPI plant from measured data (3.1-3.3), a SOPI compensator from a
known plant (4.4, 4.5), and the relations between the two (4.6-4.9).

The operator matrices and every model evaluation run in the Rust core; the solvers are
scipy's (`lsq_linear` for the constrained linear fits, `least_squares` for the nonlinear
ones).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Generic, Literal, TypeVar

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares, lsq_linear

from . import _json, metrics
from ._arrays import as_count, as_real, as_vector
from ._family import Family, operator_unknowns
from .errors import LengthMismatchError, NonFiniteError
from .models import SCHEMA_VERSION, Model, PlayModel, Series, StopModel, from_dict, series

FIT_SCHEMA = "sopi-fit"


# -- data checks ------------------------------------------------------------------------
def _finite(x: np.ndarray, name: str) -> None:
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise NonFiniteError(f"{name} must be finite, but sample {bad[0]} is {x[bad[0]]}")


def _measurement(v: Any, y: Any, warmup: Any, unknowns: int) -> tuple[np.ndarray, np.ndarray, int]:
    v, y = as_vector(v, "v"), as_vector(y, "y")
    if len(v) != len(y):
        raise LengthMismatchError(f"length mismatch: v has {len(v)} samples, y has {len(y)}")
    _finite(v, "v")
    _finite(y, "y")
    warmup = as_count(warmup, "warmup", minimum=0)
    used = len(v) - warmup
    if used < unknowns + 2:
        raise ValueError(
            f"too few samples: {used} after a warmup of {warmup}, but the fit has "
            f"{unknowns} unknowns (need at least {unknowns + 2})"
        )
    if np.ptp(v) == 0:
        raise ValueError("v is constant: a constant input excites no hysteresis")
    return v, y, warmup


# -- the result ---------------------------------------------------------------------------
# the model's type: any sopi model; fit_play gives a PlayModel, fit_compensator a StopModel
M = TypeVar("M", bound=Model, covariant=True)


class _OffsetModel(Generic[M]):
    """What a fitted model with offsets offers, whether fresh (`Fit`) or read back
    (`LoadedFit`): both carry `model`, `input_offset`, `output_offset`, `kind` and the
    error figures."""

    model: M
    input_offset: float
    output_offset: float
    kind: str
    if TYPE_CHECKING:
        # a Fit computes them, a LoadedFit stores them

        @property
        def peak_percent_error(self) -> float: ...
        @property
        def norm_percent_error(self) -> float: ...

    fs: float | None

    def _rate(self) -> dict[str, Any]:
        # rate-dependent models take the sample rate the fit was made at
        return {} if self.fs is None else {"fs": self.fs}

    def predict(self, v: ArrayLike) -> np.ndarray:
        """output_offset + model(v - input_offset), from the zero state."""
        u = as_vector(v, "v") - self.input_offset
        return self.output_offset + self.model(u, **self._rate())

    def compensate(self, y_desired: ArrayLike) -> np.ndarray:
        """The input that makes the fitted plant follow `y_desired`:
        input_offset + model.compensator()(y_desired - output_offset) (exact inverse)."""
        if self.kind != "plant":
            raise TypeError("compensate() needs a fitted plant (from fit_play or sopi.fit)")
        comp = self.model.compensator()
        target = as_vector(y_desired, "y_desired") - self.output_offset
        return self.input_offset + comp(target, **self._rate())

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: the model, the offsets and the error figures."""
        return {
            "schema": FIT_SCHEMA,
            "version": SCHEMA_VERSION,
            "kind": self.kind,
            "model": self.model.to_dict(),
            "input_offset": float(self.input_offset),
            "output_offset": float(self.output_offset),
            "fs": self.fs,
            "peak_percent_error": _json_number(self.peak_percent_error),
            "norm_percent_error": _json_number(self.norm_percent_error),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the fit as JSON (model and offsets; read back with `sopi.load`)."""
        with open(path, "w", encoding="utf-8") as f:
            json.dump(self.to_dict(), f, indent=1)
            f.write("\n")


@dataclass(frozen=True, eq=False)
class Fit(_OffsetModel[M]):
    """An identified model and how well it fits.

    `model` acts on deviations from `input_offset`, and its output is shifted by
    `output_offset`: `predict(v) = output_offset + model(v - input_offset)`. For a fitted
    compensator both offsets are 0 and `prediction` is `plant(comp(v))`.
    """

    model: M
    input_offset: float
    output_offset: float
    prediction: np.ndarray
    target: np.ndarray
    warmup: int = 0
    kind: Literal["plant", "compensator"] = "plant"
    cost: float = 0.0
    fs: float | None = None

    @property
    def peak_percent_error(self) -> float:
        """100 max|prediction - target| / max|target| past the warmup (Tables 3.4, 4.3)."""
        w = self.warmup
        return metrics.peak_percent_error(self.prediction[w:], self.target[w:])

    @property
    def norm_percent_error(self) -> float:
        """100 ||prediction - target|| / ||target|| past the warmup (Table 3.4)."""
        w = self.warmup
        return metrics.norm_percent_error(self.prediction[w:], self.target[w:])

    @property
    def peak_error(self) -> float:
        """max|prediction - target| past the warmup, in the output's units."""
        w = self.warmup
        return metrics.peak_error(self.prediction[w:], self.target[w:])

    def __repr__(self) -> str:
        return (
            f"Fit({self.kind}: {_describe(self.model)}, "
            f"input_offset={self.input_offset:g}, output_offset={self.output_offset:g}, "
            f"peak {self.peak_percent_error:.3g} %, norm {self.norm_percent_error:.3g} %)"
        )


def _describe(model: Any) -> str:
    """The model's class name, with its operator count where it has one."""
    n = getattr(model, "n", None)
    name = type(model).__name__
    return name if n is None else f"{name} n={n}"


def _json_number(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _number_or_nan(x: Any) -> float:
    return float("nan") if x is None else float(x)


class LoadedFit(_OffsetModel[Model]):
    """A fit read back from JSON (or assembled by hand): the model and its offsets,
    without the fitting data. `kind` is "plant" (predict = output_offset +
    model(v - input_offset)) or "compensator" (the same formula maps a desired output to
    a command)."""

    model: Model
    peak_percent_error: float
    norm_percent_error: float

    def __init__(
        self,
        model: Model,
        input_offset: float = 0.0,
        output_offset: float = 0.0,
        kind: str = "plant",
        peak_percent_error: float = float("nan"),
        norm_percent_error: float = float("nan"),
        fs: float | None = None,
    ) -> None:
        if kind not in ("plant", "compensator"):
            raise ValueError(f"kind must be 'plant' or 'compensator', got {kind!r}")
        self.model = model
        self.input_offset = as_real(input_offset, "input_offset")
        self.output_offset = as_real(output_offset, "output_offset")
        self.kind = kind
        self.peak_percent_error = float(peak_percent_error)
        self.norm_percent_error = float(norm_percent_error)
        self.fs = None if fs is None else as_real(fs, "fs")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LoadedFit:
        """Read `Fit.to_dict()` output; TypeError or ValueError naming the field for
        anything else."""
        if not isinstance(d, dict):
            raise TypeError(f"expected a dict, got {type(d).__name__}")
        if d.get("schema") != FIT_SCHEMA:
            raise ValueError(f"not a sopi fit: schema is {d.get('schema')!r}")
        version = d.get("version")
        if type(version) is not int or version != SCHEMA_VERSION:  # not true, which == 1
            raise ValueError(f"unsupported sopi fit version {version!r}")
        try:
            model = _json.within("model", from_dict, _json.obj(d, "model"))
            if isinstance(model, Series):
                raise ValueError("a fit holds a single model, not a series")
            kind = d.get("kind", "plant")
            if not isinstance(kind, str):
                raise TypeError(f"field 'kind' must be a string, got {_json.describe(kind)}")
            fs = _json.optional_number(d, "fs")
            if fs is not None and not (np.isfinite(fs) and fs > 0):
                raise ValueError(f"field 'fs' must be a positive sample rate, got {fs}")
            return cls(
                model,
                _json.number(d, "input_offset"),
                _json.number(d, "output_offset"),
                kind,
                _number_or_nan(_json.optional_number(d, "peak_percent_error")),
                _number_or_nan(_json.optional_number(d, "norm_percent_error")),
                fs,
            )
        except KeyError as e:
            raise ValueError(f"fit file lacks the field {e.args[0]!r}") from None

    def __repr__(self) -> str:
        return (
            f"LoadedFit({self.kind}: {_describe(self.model)}, "
            f"input_offset={self.input_offset:g}, output_offset={self.output_offset:g})"
        )


# -- linear least squares with slope bounds ------------------------------------------------
def _bounded_lstsq(
    gram: np.ndarray, rhs: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """argmin ||B x - y|| subject to lower <= x <= upper, given gram = B^T B, rhs = B^T y.

    Working on the Gram matrix keeps tall problems (10^6 samples) cheap: scipy solves an
    equivalent square system of the size of x. Columns are scaled to unit norm first, and
    directions the data do not excite are dropped, for conditioning.
    """
    scale = np.sqrt(np.diag(gram))
    scale[scale == 0] = 1.0
    gs = gram / np.outer(scale, scale)
    d, V = np.linalg.eigh(gs)
    keep = d > d.max() * 1e-14
    root = np.sqrt(d[keep])
    A_small = root[:, None] * V[:, keep].T
    b_small = (V[:, keep].T @ (rhs / scale)) / root
    res = lsq_linear(A_small, b_small, bounds=(lower * scale, upper * scale), method="bvls")
    return res.x / scale


# -- fitting a plant ------------------------------------------------------------------------
def _auto_thresholds(u: np.ndarray, n: int) -> np.ndarray:
    # A play operator started from the zero state at u = 0 moves only while
    # |u - z| > r, so no threshold beyond max |u| can ever move; spread them below it.
    # (For a sine about its start that is half the span, as in the paper's Table 3.3.)
    reach = float(np.max(np.abs(u)))
    return reach * np.arange(1, n + 1) / (n + 1)


def fit_play(
    v: ArrayLike,
    y: ArrayLike,
    n: int = 10,
    family: Literal["free", "exponential"] = "free",
    thresholds: ArrayLike | None = None,
    offset: bool = True,
    warmup: int = 0,
    input_offset: float | None = None,
) -> Fit[PlayModel]:
    """Identify a POPI model y = output_offset + q u + sum p_j F_{r_j}[u], u = v - input_offset,
    from measured input v and output y, minimising the squared error (3.3).

    family="free" (default): one weight per threshold (given, or spread over the input's
    range) plus the linear term q, by linear least squares under the constraint that
    keeps the model invertible: every slope q + p_1 + ... + p_j > 0. This is a box in the
    slopes, so the wider monotone set is searched, not just non-negative weights.
    family="exponential": the paper's four parameters (3.1, 3.2) sigma, alpha, beta, q by
    `scipy.optimize.least_squares` from several starting points.

    input_offset: where the operators start from the zero state (default: the first input
    sample). offset=True fits an output offset too. The first `warmup` samples drive the
    model but are left out of the error (a start-up transient).
    """
    n = as_count(n, "n")
    if family not in ("free", "exponential"):
        raise ValueError(f"family must be 'free' or 'exponential', got {family!r}")
    unknowns = (n + 1 if family == "free" else 4) + bool(offset)
    v, y, warmup = _measurement(v, y, warmup, unknowns)
    x0 = float(v[0]) if input_offset is None else as_real(input_offset, "input_offset")
    u = v - x0
    if family == "free":
        model, c = _fit_free(u, y, n, thresholds, offset, warmup)
    else:
        if thresholds is not None:
            raise ValueError("thresholds= applies to family='free' only")
        model, c = _fit_exponential(u, y, n, offset, warmup)
    prediction = c + model(u)
    cost = float(np.sum((prediction[warmup:] - y[warmup:]) ** 2))
    return Fit(model, x0, c, prediction, y, warmup, "plant", cost)


def slope_design(u: np.ndarray, r: np.ndarray) -> np.ndarray:
    """B with y = B a for a play model on the thresholds r in its slopes a_0 = q,
    a_j = q + p_1 + ... + p_j (the loading curve's, 2.26): y = a_0 (u - F_1) +
    a_1 (F_1 - F_2) + ... + a_n F_n, so invertibility (4.10-4.14) is the box a > 0. The
    play outputs F come from the core."""
    if len(r) == 0:
        return u[:, None].copy()
    F = PlayModel(r, np.zeros(len(r))).operators(u)
    B = np.empty((len(u), len(r) + 1))
    B[:, 0] = u - F[:, 0]
    B[:, 1:-1] = F[:, :-1] - F[:, 1:]
    B[:, -1] = F[:, -1]
    return B


def _fit_free(
    u: np.ndarray, y: np.ndarray, n: int, thresholds: Any, offset: bool, warmup: int
) -> tuple[PlayModel, float]:
    if thresholds is None:
        r = _auto_thresholds(u, n)
    else:
        r = as_vector(thresholds, "thresholds")
        r = r[r > 0] if r.size and r[0] == 0 else r  # r = 0 is the linear term already
    m = len(r)
    F = PlayModel(r, np.zeros(m)).operators(u)[warmup:]
    uw, yw = u[warmup:], y[warmup:]
    # The Gram matrix of X = [u, F_1..F_n, 1], built without copying the tall matrix.
    cols = m + 1 + bool(offset)
    gram = np.empty((cols, cols))
    gram[0, 0] = uw @ uw
    gram[1 : m + 1, 1 : m + 1] = F.T @ F
    gram[0, 1 : m + 1] = gram[1 : m + 1, 0] = uw @ F
    rhs = np.empty(cols)
    rhs[0], rhs[1 : m + 1] = uw @ yw, yw @ F
    if offset:
        gram[-1, :-1] = gram[:-1, -1] = np.concatenate([[uw.sum()], F.sum(axis=0)])
        gram[-1, -1] = len(uw)
        rhs[-1] = yw.sum()
    # In the slopes a_0 = q, a_j = q + p_1 + ... + p_j the model reads
    # a_0 (u - F_1) + a_1 (F_1 - F_2) + ... + a_n F_n (+ c), and invertibility is the box
    # a_j > 0. T maps the slopes to the coefficients of X.
    T = np.eye(cols)
    T[np.arange(1, m + 1), np.arange(m)] = -1.0
    gain = np.ptp(y) / np.ptp(u)
    floor = 1e-6 * gain if gain > 0 else 1e-12
    lower = np.full(cols, floor)
    upper = np.full(cols, np.inf)
    if offset:
        lower[-1] = -np.inf
    x = _bounded_lstsq(T.T @ gram @ T, T.T @ rhs, lower, upper)
    slopes = x[: len(r) + 1]
    c = float(x[-1]) if offset else 0.0
    return PlayModel(r, np.diff(slopes), slopes[0]), c


def _fit_exponential(
    u: np.ndarray, y: np.ndarray, n: int, offset: bool, warmup: int
) -> tuple[PlayModel, float]:
    j = np.arange(1, n + 1)
    span = float(np.max(np.abs(u)))
    yw = y[warmup:]

    def design(sigma: float) -> np.ndarray:
        return PlayModel(sigma * j, np.zeros(n)).operators(u)[warmup:]

    def unpack(x: np.ndarray) -> tuple[float, float, float, float, float]:
        sigma, alpha, beta, q = x[:4]
        return sigma, alpha, beta, q, (x[4] if offset else 0.0)

    def residual(x: np.ndarray) -> np.ndarray:
        sigma, alpha, beta, q, c = unpack(x)
        F = design(sigma)
        return c + q * u[warmup:] + F @ (alpha * np.exp(-beta * sigma * j)) - yw

    def jacobian(x: np.ndarray) -> np.ndarray:
        # analytic in alpha, beta, q, c; one forward difference in sigma
        sigma, alpha, beta, q, c = unpack(x)
        r = sigma * j
        e = np.exp(-beta * r)
        F = design(sigma)
        h = 1e-7 * sigma
        Fh = design(sigma + h)
        cols = [
            ((Fh @ (alpha * np.exp(-beta * (r + h * j)))) - F @ (alpha * e)) / h,
            F @ e,
            F @ (-alpha * r * e),
            u[warmup:],
        ]
        if offset:
            cols.append(np.ones(len(yw)))
        return np.column_stack(cols)

    best = None
    scale_beta = 1.0 / max(span, 1e-300)
    for sigma0 in span / (n + 1) * np.array([0.6, 1.0, 1.4]):
        for beta0 in scale_beta * np.array([0.3, 1.5, 4.0]):
            # alpha, q and c enter linearly: start them at their best values
            F = design(sigma0)
            cols = [F @ np.exp(-beta0 * sigma0 * j), u[warmup:]]
            if offset:
                cols.append(np.ones(len(yw)))
            lin = np.linalg.lstsq(np.column_stack(cols), yw, rcond=None)[0]
            alpha0, q0 = max(lin[0], 1e-6), max(lin[1], 1e-6)
            x0 = [sigma0, alpha0, beta0, q0] + ([lin[2]] if offset else [])
            lo = [1e-9 * span, 0.0, 0.0, 1e-12] + ([-np.inf] if offset else [])
            hi = [np.inf] * len(x0)
            res = least_squares(residual, x0, jac=jacobian, bounds=(lo, hi), x_scale="jac")
            if best is None or res.cost < best.cost:
                best = res
    assert best is not None
    sigma, alpha, beta, q, c = unpack(best.x)
    return PlayModel.exponential(sigma, alpha, beta, q, n), float(c)


# -- fitting a compensator ------------------------------------------------------------------
def fit_compensator(
    plant: PlayModel,
    v: ArrayLike,
    n: int = 10,
    family: Literal["exponential", "free"] = "exponential",
    linear: bool = False,
    thresholds: ArrayLike | None = None,
) -> Fit[StopModel]:
    """Identify a SOPI compensator for a known plant by minimising (4.4)

        sum_i (plant(comp(v))(i) - v(i))^2

    over the excitation v. family="exponential": the paper's (4.5) s_j = sigma j,
    g_j = alpha exp(-beta s_j), three parameters. family="free": one weight per threshold
    (given, or spread over the excitation's range). linear=True adds a linear term q.
    Even with fixed thresholds the composition is nonlinear in the weights, so both are
    solved by `scipy.optimize.least_squares`; every objective evaluation runs the series
    in the Rust core.

    When the plant is known exactly, `plant.compensator()` is exact and needs no fit; a
    fitted SOPI serves where that is not what you want: a compensator without a linear
    term, with fewer operators than the plant, or on the paper's parametrisation.
    """
    if not isinstance(plant, PlayModel):
        raise TypeError(f"plant must be a PlayModel, got {type(plant).__name__}")
    n = as_count(n, "n")
    if family not in ("free", "exponential"):
        raise ValueError(f"family must be 'free' or 'exponential', got {family!r}")
    v = as_vector(v, "v")
    _finite(v, "v")
    unknowns = (3 if family == "exponential" else n) + bool(linear)
    if len(v) < unknowns + 2:
        raise ValueError(f"too few samples: {len(v)} for {unknowns} unknowns")
    if np.ptp(v) == 0:
        raise ValueError("v is constant: a constant excitation cannot identify a compensator")
    if family == "exponential":
        if thresholds is not None:
            raise ValueError("thresholds= applies to family='free' only")
        comp, result = _fit_comp_exponential(plant, v, n, linear)
    else:
        comp, result = _fit_comp_free(plant, v, n, linear, thresholds)
    prediction = series(comp, plant)(v)
    return Fit(comp, 0.0, 0.0, prediction, v, 0, "compensator", float(2 * result.cost))


def _initial_slope_target(plant: PlayModel) -> float:
    # The exact inverse starts with slope 1/q; a start near it converges reliably.
    a0 = plant.q + float(np.sum(plant.weights[plant.thresholds == 0]))
    total = plant.q + float(np.sum(plant.weights))
    return 1.0 / a0 if a0 > 0 else 1.0 / total if total > 0 else 1.0


def _fit_comp_exponential(
    plant: PlayModel, v: np.ndarray, n: int, linear: bool
) -> tuple[StopModel, Any]:
    j = np.arange(1, n + 1)
    span = float(np.max(np.abs(v)))

    def build(x: np.ndarray) -> StopModel:
        return StopModel.exponential(x[0], x[1], x[2], n, x[3] if linear else 0.0)

    def residual(x: np.ndarray) -> np.ndarray:
        return series(build(x), plant)(v) - v

    slope = _initial_slope_target(plant)
    best = None
    for sigma0 in span / n * np.array([0.5, 1.0, 2.5]):
        for beta0 in np.array([0.1, 1.0, 3.0]) / span:
            alpha0 = slope / np.sum(np.exp(-beta0 * sigma0 * j))
            x0 = [sigma0, alpha0, beta0] + ([0.0] if linear else [])
            lo = [1e-9 * span, 0.0, 0.0] + ([-np.inf] if linear else [])
            hi = [np.inf] * len(x0)
            try:
                res = least_squares(residual, x0, bounds=(lo, hi), x_scale="jac")
            except ValueError:  # a start in a region where the model is invalid
                continue
            if best is None or res.cost < best.cost:
                best = res
    if best is None:
        raise ValueError("no starting point led to a valid compensator")
    return build(best.x), best


def _fit_comp_free(
    plant: PlayModel, v: np.ndarray, n: int, linear: bool, thresholds: Any
) -> tuple[StopModel, Any]:
    if thresholds is None:
        # Without a linear term the largest thresholds must carry the slope, so they
        # reach past the excitation's half span, as in the paper's Table 4.2.
        span = float(np.ptp(v)) if not linear else 0.5 * float(np.ptp(v))
        s = span * np.arange(1, n + 1) / (n + (0 if not linear else 1))
    else:
        s = as_vector(thresholds, "thresholds")
    E = StopModel(s, np.zeros(len(s))).operators(v)
    # Start from the linear least-squares fit to the exact inverse, when there is one.
    try:
        target = plant.compensator()(v)
    except ValueError:
        target = v * _initial_slope_target(plant)
    cols = np.column_stack([E, v]) if linear else E
    x0 = np.linalg.lstsq(cols, target, rcond=None)[0]

    def build(x: np.ndarray) -> StopModel:
        return StopModel(s, x[: len(s)], x[-1] if linear else 0.0)

    def residual(x: np.ndarray) -> np.ndarray:
        return series(build(x), plant)(v) - v

    res = least_squares(residual, x0, x_scale="jac")
    return build(res.x), res


# -- relations between plant and compensator --------------------------------------------------
@dataclass(frozen=True)
class Relations:
    """The relations of section 4.5.1 between a plant's and a compensator's parameters:
    s_j = ratio r_j (4.6, 4.7) and g_j ~ c2 p_j^2 + c1 p_j + c0 (4.8)."""

    ratio: float
    coefficients: tuple[float, float, float]
    r_squared: float

    def thresholds(self, r: Any) -> np.ndarray:
        """s = ratio r (4.6)."""
        return self.ratio * as_vector(r, "r")

    def density(self, p: Any) -> np.ndarray:
        """g = c2 p^2 + c1 p + c0 (4.8)."""
        return np.polyval(self.coefficients, as_vector(p, "p"))

    def apply(self, plant: PlayModel) -> StopModel:
        """The relation-based SOPI (4.9) for `plant`."""
        if not isinstance(plant, PlayModel):
            raise TypeError(f"plant must be a PlayModel, got {type(plant).__name__}")
        return StopModel(self.thresholds(plant.thresholds), self.density(plant.weights))


def relations(plant: PlayModel, comp: StopModel) -> Relations:
    """Fit the relations (4.6-4.8) between a plant and its compensator, operator by
    operator: the threshold ratio by least squares through the origin, and the quadratic
    of g against p. Both need the same number n >= 3 of operators."""
    if not isinstance(plant, PlayModel) or not isinstance(comp, StopModel):
        raise TypeError("relations(plant, comp) takes a PlayModel and a StopModel")
    if plant.n != comp.n:
        raise ValueError(f"operator counts differ: plant has {plant.n}, compensator {comp.n}")
    if plant.n < 3:
        raise ValueError(f"the quadratic fit (4.8) needs n >= 3 operators, got {plant.n}")
    r, s = plant.thresholds, comp.thresholds
    ratio = float(np.dot(s, r) / np.dot(r, r))
    p, g = plant.weights, comp.weights
    coef = np.polyfit(p, g, 2)
    resid = g - np.polyval(coef, p)
    total = float(np.sum((g - g.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / total if total > 0 else 1.0
    return Relations(ratio, (float(coef[0]), float(coef[1]), float(coef[2])), r2)


FAMILY = Family(
    "play",
    fit_play,
    frozenset({"n", "family", "thresholds"}),
    operator_unknowns(2),
    "the classical PI model (2.4, 2.5), free or exponential weights (3.1-3.3)",
    measured=True,
)
