"""The rate-independent Bouc-Wen model of a piezo actuator and its exact inverse.

    y = d u - h,   dh/dt = alpha d du/dt - beta |du/dt| h - gamma du/dt |h|   (n = 1)

Rate independent, so time drops out: the core integrates every input increment in closed
form (rust/sopi-core/src/bouc_wen.rs). It is monotone, and so invertible, when
alpha < (beta + gamma) / (2 beta); the compensator inverts each sample from the closed
form's series inverse, checked by the plant's own step (Newton steps, then the core's
generic Halley solver, where it misses), to rounding.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _core, _json
from ._arrays import as_real, as_vector, frozen
from ._family import Family, unit_scales
from ._state import _FlatState
from .models import CORE_KINDS, READERS, Model, solver_fields, solver_options


class _BoucWenValues(_FlatState):
    """The plant's values a Bouc-Wen state starts with: h, then the previous input."""

    __slots__ = ()

    @property
    def h(self) -> float:
        return float(self._flat_values[0])

    @property
    def u_prev(self) -> float:
        return float(self._flat_values[1])


class BoucWenState(_BoucWenValues):
    """State of a Bouc-Wen model: the hysteretic part `h` and the previous input
    `u_prev`. Zero initially."""

    __slots__ = ()

    def __init__(self, h: float = 0.0, u_prev: float = 0.0) -> None:
        values = np.array([as_real(h, "h"), as_real(u_prev, "u_prev")])
        object.__setattr__(self, "_flat_values", frozen(values))

    def __reduce__(self) -> tuple[Any, ...]:
        return (BoucWenState, (self.h, self.u_prev))

    def __repr__(self) -> str:
        return f"BoucWenState(h={self.h!r}, u_prev={self.u_prev!r})"


class BoucWenCompensatorState(_BoucWenValues):
    """State of a `BoucWenCompensator`: the plant's `h` and `u_prev` as the commands drive
    it, then `output`, the output at u_prev from which the next command's first guess
    starts (the last target less that guess's error of h; its check and any correction use
    the plant's state, so every value but NaN is a valid state, the plant's output there,
    d u_prev - h, the natural one). Zero initially."""

    __slots__ = ()

    def __init__(self, h: float = 0.0, u_prev: float = 0.0, output: float = 0.0) -> None:
        values = [as_real(h, "h"), as_real(u_prev, "u_prev"), as_real(output, "output")]
        object.__setattr__(self, "_flat_values", frozen(np.array(values)))

    @property
    def output(self) -> float:
        return float(self._flat_values[2])

    @property
    def plant(self) -> BoucWenState:
        """The plant's state: the one the commands so far leave a `BoucWenModel` in."""
        return BoucWenState(self.h, self.u_prev)

    def __reduce__(self) -> tuple[Any, ...]:
        return (BoucWenCompensatorState, (self.h, self.u_prev, self.output))

    def __repr__(self) -> str:
        return (
            f"BoucWenCompensatorState(h={self.h!r}, u_prev={self.u_prev!r}, output={self.output!r})"
        )


class _BoucWenBase(Model):
    __slots__ = ()

    @property
    def parameters(self) -> tuple[float, float, float, float]:
        """(d, alpha, beta, gamma)."""
        return self._core.bouc_wen_parameters()

    def __reduce__(self) -> tuple[Any, ...]:
        return (_read, (self._params(),))

    def __repr__(self) -> str:
        d, a, b, g = self.parameters
        return f"{type(self).__name__}(d={d!r}, alpha={a!r}, beta={b!r}, gamma={g!r})"


class BoucWenModel(_BoucWenBase):
    """The rate-independent Bouc-Wen model y = d u - h (n = 1), for piezo actuators.

    d > 0 is the piezo coefficient, alpha >= 0 how strongly h follows the input, beta >=
    |gamma| > -beta the loop width and asymmetry. ValueError outside the monotone range
    alpha < (beta + gamma) / (2 beta), where the model has no inverse, and ParameterError
    for values whose constants leave the float range: the bound of h, alpha d / (beta -
    gamma) and alpha d / (beta + gamma), at most 4.5e307 (so d = 1e308 is refused), beta
    + gamma finite, alpha d not underflowing to 0. A state's h must lie within alpha d /
    (beta + gamma), which the model's h never leaves."""

    __slots__ = ()
    _state_type = BoucWenState

    def _state_from_flat(self, flat: np.ndarray) -> BoucWenState:
        return BoucWenState(flat[0], flat[1])

    def __init__(self, d: float, alpha: float, beta: float, gamma: float, n: float = 1.0) -> None:
        if as_real(n, "n") != 1.0:
            raise ValueError(
                f"n = {n}: only the exponent n = 1 is implemented (its closed-form "
                "integration makes the model exactly rate independent)"
            )
        self._set_core(
            _core.Model.new_bouc_wen(
                as_real(d, "d"),
                as_real(alpha, "alpha"),
                as_real(beta, "beta"),
                as_real(gamma, "gamma"),
            )
        )

    def compensator(self, tol: float = 0.0, max_iter: int = 100) -> BoucWenCompensator:
        """The exact inverse: desired output in, input out, solved per sample on the
        closed-form one-step map (its series inverse, checked by the plant's step, Newton
        steps where it misses); fed to this model, it reproduces the desired output to
        rounding (to `tol` if given)."""
        comp = super().compensator(tol, max_iter)
        assert isinstance(comp, BoucWenCompensator)
        return comp

    def _params(self) -> dict[str, Any]:
        d, a, b, g = self.parameters
        return {"type": "BoucWenModel", "d": d, "alpha": a, "beta": b, "gamma": g}


class BoucWenCompensator(_BoucWenBase):
    """The exact inverse of a `BoucWenModel` (build it with `plant.compensator()`). Its
    state (`BoucWenCompensatorState`) is the plant's, as the commands drive it, and the
    output at u_prev where its next command's guess starts."""

    __slots__ = ()
    _state_type = BoucWenCompensatorState

    def _state_from_flat(self, flat: np.ndarray) -> BoucWenCompensatorState:
        return BoucWenCompensatorState(flat[0], flat[1], flat[2])

    @property
    def plant(self) -> BoucWenModel:
        return BoucWenModel(*self.parameters)

    @property
    def tolerance(self) -> tuple[float, int]:
        """(tol, max_iter): every command meets its target within tol (0: to rounding);
        max_iter bounds the generic solver's steps where the series and its Newton steps
        miss."""
        options = self._core.solver_tolerance()
        assert options is not None
        return options

    def _params(self) -> dict[str, Any]:
        d, a, b, g = self.parameters
        return {
            "type": "BoucWenCompensator",
            "d": d,
            "alpha": a,
            "beta": b,
            "gamma": g,
            **solver_fields(self._core),
        }


def _read(d: dict[str, Any]) -> Model:
    plant = BoucWenModel(*(_json.number(d, k) for k in ("d", "alpha", "beta", "gamma")))
    if d["type"] == "BoucWenModel":
        return plant
    return plant.compensator(
        *solver_options(_json.number(d, "tol", 0.0), _json.count(d, "max_iter", 100))
    )


CORE_KINDS.update({"bouc-wen": BoucWenModel._wrap, "bouc-wen-inverse": BoucWenCompensator._wrap})
READERS.update(BoucWenModel=_read, BoucWenCompensator=_read)


def fit_bouc_wen(u: np.ndarray, y: np.ndarray, offset: bool, warmup: int) -> tuple[Model, float]:
    """Nonlinear least squares for (d, alpha, beta, gamma) and an output offset, in a
    parametrisation whose box bounds are exactly the monotone range: gamma = t beta with
    -1 < t <= 1 and alpha = a (1 + t) / 2 with 0 <= a < 1."""
    from scipy.optimize import least_squares

    u, y = as_vector(u, "u"), as_vector(y, "y")
    # y in units of its own range: d and the offset scale with y, alpha, beta and gamma do
    # not, so the start and the bounds below hold for outputs in metres or nanometres alike
    span, ys = unit_scales(u, y, warmup)
    y = y / ys
    slope = float(np.polyfit(u[warmup:], y[warmup:], 1)[0])

    def build(x: np.ndarray, gain: float = 1.0) -> BoucWenModel:
        d, a, beta, t = x[:4]
        return BoucWenModel(gain * d, a * (1 + t) / 2, beta, t * beta)

    def residual(x: np.ndarray) -> np.ndarray:
        c = x[4] if offset else 0.0
        return (c + build(x)(u) - y)[warmup:]

    best = None
    for beta0 in np.array([1.0, 4.0, 16.0]) / span:
        for t0 in (0.0, 0.5):
            d0 = max(abs(slope), 1e-6 / span) * 1.1
            x0 = [d0, 0.4, beta0, t0] + ([float(y[0])] if offset else [])
            lo = [1e-12 / span, 0.0, 1e-12 / span, -0.999] + ([-np.inf] if offset else [])
            hi = [np.inf, 0.999, np.inf, 1.0] + ([np.inf] if offset else [])
            try:
                res = least_squares(residual, x0, bounds=(lo, hi), x_scale="jac")
            except ValueError:
                continue
            if best is None or res.cost < best.cost:
                best = res
    if best is None:
        raise ValueError("the Bouc-Wen fit found no valid parameters for this data")
    return build(best.x, ys), ys * float(best.x[4]) if offset else 0.0


FAMILY = Family(
    "bouc-wen",
    fit_bouc_wen,
    frozenset(),
    lambda options: 4,
    "the rate-independent Bouc-Wen model, nonlinear least squares",
)
