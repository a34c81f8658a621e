"""Envelope functions of the generalized play operator (Al Janaideh, Rakheja, Su): strictly
increasing maps g with an inverse, used as the rising (g_l) and falling (g_r) boundaries
of the play band. A user-supplied callable works for the model; the compensator needs an
`inverse` method as well."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._arrays import as_real


class Envelope:
    """An increasing envelope: `g(v)` and `g.inverse(w)`, both vectorised."""

    def __call__(self, v: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def inverse(self, w: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        raise ValueError(f"{type(self).__name__} envelopes cannot be saved")

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and vars(self) == vars(other)

    def __hash__(self) -> int:
        return hash((type(self).__name__, tuple(sorted(vars(self).items()))))


class Linear(Envelope):
    """g(v) = k v + c, k > 0."""

    def __init__(self, k: Any = 1.0, c: Any = 0.0) -> None:
        self.k, self.c = as_real(k, "k"), as_real(c, "c")
        if not (np.isfinite(self.k) and self.k > 0 and np.isfinite(self.c)):
            raise ValueError(f"Linear envelope needs a finite k > 0 and finite c: {k}, {c}")

    def __call__(self, v: np.ndarray) -> np.ndarray:
        return self.k * np.asarray(v, dtype=float) + self.c

    def inverse(self, w: np.ndarray) -> np.ndarray:
        return (np.asarray(w, dtype=float) - self.c) / self.k

    def to_dict(self) -> dict[str, Any]:
        return {"type": "Linear", "k": self.k, "c": self.c}

    def __repr__(self) -> str:
        return f"Linear(k={self.k!r}, c={self.c!r})"


class Tanh(Envelope):
    """g(v) = a0 tanh(a1 v + a2) + a3 with a0 > 0, a1 > 0: saturating, so asymmetric and
    bounded loops (magnetostrictive, SMA) can be described. Its inverse exists on
    |w - a3| < a0."""

    def __init__(self, a0: Any, a1: Any, a2: Any = 0.0, a3: Any = 0.0) -> None:
        self.a0, self.a1 = as_real(a0, "a0"), as_real(a1, "a1")
        self.a2, self.a3 = as_real(a2, "a2"), as_real(a3, "a3")
        values = (self.a0, self.a1, self.a2, self.a3)
        if not (all(np.isfinite(values)) and self.a0 > 0 and self.a1 > 0):
            raise ValueError(f"Tanh envelope needs finite values and a0, a1 > 0: {values}")

    def __call__(self, v: np.ndarray) -> np.ndarray:
        return self.a0 * np.tanh(self.a1 * np.asarray(v, dtype=float) + self.a2) + self.a3

    def inverse(self, w: np.ndarray) -> np.ndarray:
        x = (np.asarray(w, dtype=float) - self.a3) / self.a0
        if np.any(np.abs(x) >= 1):
            raise ValueError(
                f"a desired value lies outside the Tanh envelope's range "
                f"({self.a3 - self.a0}, {self.a3 + self.a0}): it cannot be reached"
            )
        return (np.arctanh(x) - self.a2) / self.a1

    def to_dict(self) -> dict[str, Any]:
        return {"type": "Tanh", "a0": self.a0, "a1": self.a1, "a2": self.a2, "a3": self.a3}

    def __repr__(self) -> str:
        return f"Tanh(a0={self.a0!r}, a1={self.a1!r}, a2={self.a2!r}, a3={self.a3!r})"


class Custom(Envelope):
    """A user-supplied increasing function (and optionally its inverse)."""

    def __init__(self, f: Any, inverse: Any = None) -> None:
        if not callable(f) or (inverse is not None and not callable(inverse)):
            raise TypeError("Custom envelope takes a callable and optionally its inverse")
        self._f, self._inv = f, inverse

    def __call__(self, v: np.ndarray) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        out = np.asarray(self._f(v), dtype=float)
        if out.shape != v.shape:
            raise ValueError(f"the envelope returned shape {out.shape} for input {v.shape}")
        # an envelope must be increasing: check it where it is used
        order = np.argsort(v, kind="stable")
        if np.any(np.diff(out[order]) < 0):
            raise ValueError("the custom envelope is not increasing over the input's values")
        return out

    def inverse(self, w: np.ndarray) -> np.ndarray:
        if self._inv is None:
            raise ValueError("this custom envelope has no inverse, so no compensator")
        return np.asarray(self._inv(np.asarray(w, dtype=float)), dtype=float)

    def __repr__(self) -> str:
        return f"Custom({self._f!r})"


def as_envelope(g: Any, name: str) -> Envelope:
    if isinstance(g, Envelope):
        return g
    if callable(g):
        return Custom(g, getattr(g, "inverse", None))
    raise TypeError(f"{name} must be an envelope (sopi.envelopes.Tanh, Linear) or a callable")


def from_dict(d: dict[str, Any]) -> Envelope:
    kind = d.get("type")
    if kind == "Linear":
        return Linear(d["k"], d["c"])
    if kind == "Tanh":
        return Tanh(d["a0"], d["a1"], d["a2"], d["a3"])
    raise ValueError(f"unknown envelope type {kind!r}")
