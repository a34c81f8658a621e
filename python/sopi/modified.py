"""The modified Prandtl-Ishlinskii model (Kuhnen 2003): a play model followed by a
superposition of one-sided dead-zone operators, for asymmetric loops.

    y = sum_i d_i S_{z_i}[x],   x = PI[v],
    S_z(x) = max(x - z, 0) for z > 0,  x for z = 0,  min(x - z, 0) for z < 0.

The dead-zone part is memoryless, piecewise linear and increasing when every slope (the
partial sums of d from z = 0 outwards, on each side) is positive; its inverse is again a
dead-zone superposition (thresholds at the images of the kinks, weights from the inverse
slopes, as the play inverse 4.12-4.13 on both sides), so the compensator is exact.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._arrays import as_vector
from ._state import PlayState
from .generalized import _BlockStream
from .models import READERS, Model, PlayModel


class DeadZone:
    """sum_i d_i S_{z_i}(x) with thresholds z (strictly increasing, containing 0)."""

    def __init__(self, thresholds: Any, weights: Any) -> None:
        z, d = (
            as_vector(thresholds, "dead-zone thresholds"),
            as_vector(weights, "dead-zone weights"),
        )
        if len(z) != len(d):
            raise ValueError(f"length mismatch: {len(z)} dead-zone thresholds, {len(d)} weights")
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(d))):
            raise ValueError("dead-zone thresholds and weights must be finite")
        if np.any(np.diff(z) <= 0):
            raise ValueError("dead-zone thresholds must be strictly increasing")
        if not np.any(z == 0):
            raise ValueError("dead-zone thresholds must contain 0 (the linear part)")
        self.z, self.d = z.copy(), d.copy()
        self.z.flags.writeable = self.d.flags.writeable = False

    def slopes(self) -> tuple[np.ndarray, np.ndarray]:
        """Slopes outward from 0: on the right of z_i >= 0 and on the left of z_i <= 0."""
        pos, neg = self.z >= 0, self.z <= 0
        return np.cumsum(self.d[pos]), np.cumsum(self.d[neg][::-1])

    def check_increasing(self) -> None:
        right, left = self.slopes()
        if np.any(right <= 0) or np.any(left <= 0):
            raise ValueError(
                "the dead-zone superposition is not increasing (a partial sum of its weights "
                "from z = 0 outwards is <= 0), so it has no inverse"
            )

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        out = np.zeros_like(x)
        for zi, di in zip(self.z, self.d, strict=True):
            if zi > 0:
                out += di * np.maximum(x - zi, 0.0)
            elif zi < 0:
                out += di * np.minimum(x - zi, 0.0)
            else:
                out += di * x
        return out

    def inverse(self) -> DeadZone:
        """The inverse superposition: thresholds at the images of the kinks, weights the
        changes of the inverse slope (1/slope) outward from 0."""
        self.check_increasing()
        right, left = self.slopes()
        zr, zl = self.z[self.z >= 0], self.z[self.z <= 0][::-1]
        inv_r, inv_l = 1.0 / right, 1.0 / left
        # images of the kinks: y(z) on each side; zr[0] = zl[0] = 0 maps to 0
        yr = self(zr)
        yl = self(zl)
        z_new = np.concatenate([yl[:0:-1], yr])
        w_r = np.concatenate([[inv_r[0]], np.diff(inv_r)])
        w_l = np.diff(inv_l)
        d_new = np.concatenate([w_l[::-1], w_r])
        return DeadZone(z_new, d_new)

    def to_dict(self) -> dict[str, Any]:
        return {"thresholds": self.z.tolist(), "weights": self.d.tolist()}


class ModifiedPlayModel(Model):
    """y = sum_i d_i S_{z_i}[plant(v)]: a PlayModel followed by one-sided dead zones
    (Kuhnen's modified PI). `thresholds` and `weights` are the dead zones'."""

    __slots__ = ("_plant", "_dz")

    def __init__(self, plant: PlayModel, thresholds: Any, weights: Any) -> None:
        if not isinstance(plant, PlayModel):
            raise TypeError(f"plant must be a PlayModel, got {type(plant).__name__}")
        object.__setattr__(self, "_plant", plant)
        object.__setattr__(self, "_dz", DeadZone(thresholds, weights))

    @property
    def plant(self) -> PlayModel:
        return self._plant

    @property
    def dead_zone(self) -> DeadZone:
        return self._dz

    def __call__(self, v: Any) -> np.ndarray:
        return self._dz(self._plant(v))

    def simulate(self, v: Any, state: PlayState | None = None) -> tuple[np.ndarray, Any]:
        x, st = self._plant.simulate(v, state)
        return self._dz(x), st

    def stream(self, state: PlayState | None = None) -> _BlockStream:
        return _BlockStream(self, state)

    def compensator(self) -> ModifiedCompensator:
        """The exact inverse: the inverse dead zones, then the play inverse (4.10-4.14)."""
        return ModifiedCompensator(self)

    def _params(self) -> dict[str, Any]:
        return {"type": "ModifiedPlayModel", "plant": self._plant._params(), **self._dz.to_dict()}

    def __reduce__(self) -> tuple[Any, ...]:
        return (ModifiedPlayModel, (self._plant, self._dz.z, self._dz.d))

    def __repr__(self) -> str:
        return (
            f"ModifiedPlayModel({self._plant!r}, thresholds={self._dz.z.tolist()!r}, "
            f"weights={self._dz.d.tolist()!r})"
        )


class ModifiedCompensator(Model):
    """The inverse of a ModifiedPlayModel: x = DZ^{-1}(y_d), then v = PI^{-1}[x]."""

    __slots__ = ("_model", "_dz_inv", "_comp")

    def __init__(self, model: ModifiedPlayModel) -> None:
        object.__setattr__(self, "_model", model)
        object.__setattr__(self, "_dz_inv", model.dead_zone.inverse())
        object.__setattr__(self, "_comp", model.plant.compensator())

    def __call__(self, y: Any) -> np.ndarray:
        return self._comp(self._dz_inv(as_vector(y, "y")))

    def simulate(self, y: Any, state: Any = None) -> tuple[np.ndarray, Any]:
        return self._comp.simulate(self._dz_inv(as_vector(y, "y")), state)

    def stream(self, state: Any = None) -> _BlockStream:
        return _BlockStream(self, state)

    def _params(self) -> dict[str, Any]:
        return {"type": "ModifiedCompensator", "model": self._model._params()}

    def __reduce__(self) -> tuple[Any, ...]:
        return (ModifiedCompensator, (self._model,))


def _read(d: dict[str, Any]) -> Model:
    if d["type"] == "ModifiedCompensator":
        return _read(d["model"]).compensator()
    p = d["plant"]
    return ModifiedPlayModel(
        PlayModel(p["thresholds"], p["weights"], p["q"]), d["thresholds"], d["weights"]
    )


READERS.update(ModifiedPlayModel=_read, ModifiedCompensator=_read)


def fit_modified(
    u: np.ndarray,
    y: np.ndarray,
    n: int = 10,
    zones: int = 3,
    offset: bool = True,
    warmup: int = 0,
    iterations: int = 20,
    thresholds: Any = None,
    dead_zones: Any = None,
) -> tuple[ModifiedPlayModel, float]:
    """Alternating linear least squares, each step linear in its parameters: fit the PI
    part to DZ^{-1}(y) (`fit_play`), then the dead-zone weights on S_{z_i}(PI[u]) under
    the constraint that keeps every slope positive (a box in the slopes, as for the play
    weights). Dead-zone thresholds: `dead_zones` (containing 0), or `zones` on each side
    of 0 spread over the range of PI[u]; play thresholds: `thresholds` or automatic."""
    from .identify import _bounded_lstsq, fit_play

    x_reach = float(np.max(np.abs(u))) or 1.0
    pi = fit_play(u, y, n=n, offset=offset, warmup=warmup, input_offset=0.0, thresholds=thresholds)
    plant, c = pi.model, pi.output_offset
    if dead_zones is not None:
        fixed = DeadZone(dead_zones, np.ones(len(as_vector(dead_zones, "dead_zones")))).z
        if np.sum(fixed < 0) != np.sum(fixed > 0):
            raise ValueError("dead_zones must have as many thresholds below 0 as above")
        zones = int(np.sum(fixed > 0))
    i0 = zones  # the index of z = 0
    # d = T a, with a the slopes outward from 0: a[i0] = d_0, a[i0 + k] = d_0 + ... + d_k
    # on the right, a[i0 - k] likewise on the left; positive slopes are a box in a
    T = np.eye(2 * zones + 1)
    for k in range(1, zones + 1):
        T[i0 + k, i0 + k - 1] = -1.0
        T[i0 - k, i0 - k + 1] = -1.0
    best = None
    for _ in range(iterations):
        x = plant(u)
        reach = max(float(np.max(np.abs(x))), 1e-12 * x_reach)
        zs = reach * np.arange(1, zones + 1) / (zones + 1)
        z = fixed if dead_zones is not None else np.concatenate([-zs[::-1], [0.0], zs])
        S = np.column_stack([DeadZone(z, e)(x) for e in np.eye(len(z))])
        B = S @ T
        if offset:
            B = np.column_stack([B, np.ones(len(x))])
        yw, Bw = y[warmup:], B[warmup:]
        lower = np.full(B.shape[1], 1e-9)
        upper = np.full(B.shape[1], np.inf)
        if offset:
            lower[-1] = -np.inf
        sol = _bounded_lstsq(Bw.T @ Bw, Bw.T @ yw, lower, upper)
        d = T @ sol[: len(z)]
        c = float(sol[-1]) if offset else 0.0
        dz = DeadZone(z, d)
        model = ModifiedPlayModel(plant, z, d)
        cost = float(np.sum((c + model(u) - y)[warmup:] ** 2))
        if best is None or cost < best[0]:
            best = (cost, model, c)
        # refit the play part to what the dead zones need at their input
        target = dz.inverse()(y - c)
        plant = fit_play(
            u, target, n=n, offset=False, warmup=warmup, input_offset=0.0, thresholds=thresholds
        ).model
    assert best is not None
    return _refine(u, y, best[1], best[2], offset, warmup)


def _refine(
    u: np.ndarray, y: np.ndarray, model: ModifiedPlayModel, c: float, offset: bool, warmup: int
) -> tuple[ModifiedPlayModel, float]:
    """Joint nonlinear least squares from the alternating solution, in the slopes of both
    parts (positive: a box), with the analytic Jacobian: dy/da = DZ'(x) B, dy/db = S(x) T."""
    from scipy.optimize import least_squares

    plant, dz = model.plant, model.dead_zone
    r, z = plant.thresholds, dz.z
    F = PlayModel(r, np.zeros(len(r))).operators(u)
    B = np.column_stack([u - F[:, 0], F[:, :-1] - F[:, 1:], F[:, -1]]) if len(r) else u[:, None]
    i0 = int(np.flatnonzero(z == 0)[0])
    T = np.eye(len(z))
    for k in range(1, len(z)):
        if i0 + k < len(z):
            T[i0 + k, i0 + k - 1] = -1.0
        if i0 - k >= 0:
            T[i0 - k, i0 - k + 1] = -1.0
    a0 = np.concatenate([[plant.q], plant.q + np.cumsum(plant.weights)])
    b0 = np.linalg.solve(T, dz.d)
    na = len(a0)

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        return x[:na], T @ x[na : na + len(z)], (x[-1] if offset else 0.0)

    def parts(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a, d, _ = unpack(x)
        xs = B @ a
        S = np.column_stack([DeadZone(z, e)(xs) for e in np.eye(len(z))])
        active = np.column_stack(
            [(xs > zi) if zi > 0 else (xs < zi) if zi < 0 else np.ones(len(xs), bool) for zi in z]
        )
        return xs, S, active @ d

    def residual(x: np.ndarray) -> np.ndarray:
        _, S, _ = parts(x)
        _, d, cc = unpack(x)
        return (cc + S @ d - y)[warmup:]

    def jacobian(x: np.ndarray) -> np.ndarray:
        _, S, slope = parts(x)
        cols = [slope[:, None] * B, S @ T] + ([np.ones((len(u), 1))] if offset else [])
        return np.hstack(cols)[warmup:]

    x0 = np.concatenate([a0, b0] + ([[c]] if offset else []))
    lo = np.concatenate([np.full(na + len(z), 1e-12), [-np.inf] if offset else []])
    hi = np.full(len(x0), np.inf)
    res = least_squares(
        residual,
        np.clip(x0, lo, None),
        jac=jacobian,
        bounds=(lo, hi),
        x_scale="jac",
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
        max_nfev=200,
    )
    a, d, cc = unpack(res.x)
    refined = ModifiedPlayModel(PlayModel(r, np.diff(a), a[0]), z, d)
    if res.cost * 2 <= float(np.sum(residual(x0) ** 2)):
        return refined, float(cc)
    return model, c
