"""Envelope functions of the generalized play operator (Al Janaideh, Rakheja, Su): strictly
increasing maps g with an exact inverse, used as the rising (g_l) and falling (g_r)
boundaries of the play band. They are evaluated in the core: `Tanh`, `Linear`, and
`Table`, a monotone piecewise-linear envelope into which a user's own function is sampled
(`Table.sample(f, lo, hi, n)`): a model never calls Python per sample."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import _core, _json
from ._arrays import as_count, as_real, as_real_array, as_vector, frozen
from .errors import ParameterError


def _values(kind: str, params: list[float], v: ArrayLike, inverse: bool) -> np.ndarray:
    a = as_real_array(v, "an envelope's input")
    return _core.envelope_values(kind, params, a.ravel(), inverse).reshape(a.shape)


class Envelope:
    """An increasing envelope evaluated in the core: `g(v)` and `g.inverse(w)`, both
    vectorised; NaN or infinite input raises NonFiniteError, a level outside the range
    NotInvertibleError."""

    __slots__ = ()

    def _spec(self) -> tuple[str, list[float]]:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, v: ArrayLike) -> np.ndarray:
        kind, params = self._spec()
        return _values(kind, params, v, False)

    def inverse(self, w: ArrayLike) -> np.ndarray:
        """g^{-1}(w); every level must lie inside the envelope's range."""
        kind, params = self._spec()
        return _values(kind, params, w, True)

    def to_dict(self) -> dict[str, Any]:
        raise ValueError(f"{type(self).__name__} envelopes cannot be saved")

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and self._spec() == other._spec()

    def __hash__(self) -> int:
        kind, params = self._spec()
        return hash((kind, tuple(params)))

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable")


def _check(kind: str, params: list[float]) -> None:
    _core.envelope_values(kind, params, np.zeros(0), False)  # validates the parameters


class Linear(Envelope):
    """g(v) = k v + c, k > 0."""

    __slots__ = ("k", "c")
    k: float
    c: float

    def __init__(self, k: float = 1.0, c: float = 0.0) -> None:
        object.__setattr__(self, "k", as_real(k, "k"))
        object.__setattr__(self, "c", as_real(c, "c"))
        _check(*self._spec())

    def _spec(self) -> tuple[str, list[float]]:
        return "linear", [self.k, self.c]

    def to_dict(self) -> dict[str, Any]:
        return {"type": "Linear", "k": self.k, "c": self.c}

    def __reduce__(self) -> tuple[Any, ...]:
        return (Linear, (self.k, self.c))

    def __repr__(self) -> str:
        return f"Linear(k={self.k!r}, c={self.c!r})"


class Tanh(Envelope):
    """g(v) = a0 tanh(a1 v + a2) + a3 with a0 > 0, a1 > 0: saturating, so asymmetric and
    bounded loops (magnetostrictive, SMA) can be described. Its inverse exists on
    |w - a3| < a0; a compensator asked for a level beyond it commands the nearest level
    the envelope reaches."""

    __slots__ = ("a0", "a1", "a2", "a3")
    a0: float
    a1: float
    a2: float
    a3: float

    def __init__(self, a0: float, a1: float, a2: float = 0.0, a3: float = 0.0) -> None:
        for name, x in (("a0", a0), ("a1", a1), ("a2", a2), ("a3", a3)):
            object.__setattr__(self, name, as_real(x, name))
        _check(*self._spec())

    def _spec(self) -> tuple[str, list[float]]:
        return "tanh", [self.a0, self.a1, self.a2, self.a3]

    def to_dict(self) -> dict[str, Any]:
        return {"type": "Tanh", "a0": self.a0, "a1": self.a1, "a2": self.a2, "a3": self.a3}

    def __reduce__(self) -> tuple[Any, ...]:
        return (Tanh, (self.a0, self.a1, self.a2, self.a3))

    def __repr__(self) -> str:
        return f"Tanh(a0={self.a0!r}, a1={self.a1!r}, a2={self.a2!r}, a3={self.a3!r})"


class Table(Envelope):
    """A monotone piecewise-linear envelope through the knots (x_i, y_i), x and y
    strictly increasing (at least two knots), continued beyond the ends with the end
    segments' slopes. Its inverse interpolates the other way."""

    __slots__ = ("x", "y")
    x: np.ndarray
    y: np.ndarray

    def __init__(self, x: ArrayLike, y: ArrayLike) -> None:
        object.__setattr__(self, "x", frozen(as_vector(x, "x").copy()))
        object.__setattr__(self, "y", frozen(as_vector(y, "y").copy()))
        _check(*self._spec())

    @classmethod
    def sample(
        cls, f: Callable[[np.ndarray], ArrayLike], lo: float, hi: float, n: int = 1025
    ) -> Table:
        """Your own increasing function `f` (vectorised: array in, array out) sampled at
        `n` evenly spaced points over [lo, hi], the working range of the input; between
        the samples the envelope is linear, beyond them it continues with the end slopes."""
        if not callable(f):
            raise TypeError("Table.sample takes a callable")
        lo, hi = as_real(lo, "lo"), as_real(hi, "hi")
        n = as_count(n, "n")
        if not hi > lo or not 2 <= n <= 10**7:
            raise ParameterError(
                f"Table.sample needs lo < hi and 2 <= n <= 10**7 points, got {lo}, {hi}, {n}"
            )
        x = np.linspace(lo, hi, int(n))
        y = as_real_array(f(x), "the sampled function's values")
        if y.shape != x.shape:
            raise ParameterError(f"the function returned shape {y.shape} for input {x.shape}")
        if np.all(np.isfinite(y)) and np.any(np.diff(y) <= 0):
            k = int(np.argmax(np.diff(y) <= 0))
            raise ParameterError(
                f"the sampled function is not increasing on [{lo}, {hi}]: f({x[k + 1]}) = "
                f"{y[k + 1]} does not exceed f({x[k]}) = {y[k]} (an envelope must be "
                "strictly increasing)"
            )
        return cls(x, y)

    def _spec(self) -> tuple[str, list[float]]:
        return "table", [*self.x.tolist(), *self.y.tolist()]

    def to_dict(self) -> dict[str, Any]:
        return {"type": "Table", "x": self.x.tolist(), "y": self.y.tolist()}

    def __reduce__(self) -> tuple[Any, ...]:
        return (Table, (np.array(self.x), np.array(self.y)))

    def __repr__(self) -> str:
        return f"Table(x={self.x.tolist()!r}, y={self.y.tolist()!r})"


class Custom:
    """A user-supplied increasing function, evaluated in Python. Models do not take it
    (they would call Python per sample): sample it with `Table.sample(f, lo, hi, n)`."""

    __slots__ = ("_f", "_inv")
    _f: Callable[[np.ndarray], ArrayLike]
    _inv: Callable[[np.ndarray], ArrayLike] | None

    def __init__(
        self,
        f: Callable[[np.ndarray], ArrayLike],
        inverse: Callable[[np.ndarray], ArrayLike] | None = None,
    ) -> None:
        if not callable(f) or (inverse is not None and not callable(inverse)):
            raise TypeError("Custom envelope takes a callable and optionally its inverse")
        object.__setattr__(self, "_f", f)
        object.__setattr__(self, "_inv", inverse)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Custom is immutable")

    def __call__(self, v: ArrayLike) -> np.ndarray:
        return np.asarray(self._f(as_real_array(v, "v")), dtype=float)

    def inverse(self, w: ArrayLike) -> np.ndarray:
        if self._inv is None:
            raise ValueError("this custom envelope has no inverse")
        return np.asarray(self._inv(as_real_array(w, "w")), dtype=float)

    def to_dict(self) -> dict[str, Any]:
        raise ValueError("Custom envelopes cannot be saved; sample it with Table.sample")

    def __repr__(self) -> str:
        return f"Custom({self._f!r})"


def as_envelope(g: object, name: str) -> Envelope:
    """`g` as a core envelope; a Python callable is refused with the fix named."""
    if isinstance(g, Envelope) and type(g)._spec is not Envelope._spec:
        return g
    if callable(g):
        raise TypeError(
            f"{name}: a custom envelope ({g!r}) would run in Python for every sample; sample "
            "it into the core with sopi.envelopes.Table.sample(f, lo, hi, n) over the "
            "input's working range"
        )
    raise TypeError(
        f"{name} must be an envelope (sopi.envelopes.Tanh, Linear, Table), got {type(g).__name__}"
    )


def from_spec(kind: str, params: list[float]) -> Envelope:
    """The envelope of the core's (kind, parameters) pair."""
    if kind == "tanh":
        return Tanh(*params)
    if kind == "linear":
        return Linear(*params)
    half = len(params) // 2
    return Table(params[:half], params[half:])


def from_dict(d: dict[str, Any]) -> Envelope:
    """An envelope from `to_dict()` output; TypeError or ValueError naming the field."""
    if not isinstance(d, dict):
        raise TypeError(f"an envelope must be an object, got {_json.describe(d)}")
    kind = d.get("type")
    try:
        if kind == "Linear":
            return Linear(_json.number(d, "k"), _json.number(d, "c"))
        if kind == "Tanh":
            return Tanh(*(_json.number(d, k) for k in ("a0", "a1", "a2", "a3")))
        if kind == "Table":
            return Table(_json.vector(d, "x"), _json.vector(d, "y"))
    except KeyError as e:
        raise ValueError(f"envelope of type {kind!r} lacks the field {e.args[0]!r}") from None
    raise ValueError(f"unknown envelope type {kind!r}")
