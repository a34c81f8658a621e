"""A simulated piezo stage that stands in for the P-753.31C of the dissertation's Chapter 3,
so the whole pipeline (excite, measure, identify, compensate, verify) runs anywhere.

Signal path, each stage with its physical meaning:

    v (command, V) -> amplifier: first-order bandwidth, gain, saturation at the rails
      -> piezo hysteresis: rate-independent Bouc-Wen, y_s = d u - h  (not a PI model),
         plus an optional electrostrictive (quadratic, asymmetric) part
      -> creep: slow relaxations of the static displacement
      -> mechanics: second-order resonance (2.9 kHz)
      -> capacitive sensor: offset and white noise -> y (um)

Each stage is a discrete state-space system (zero-order hold, as a DAC drives it) run in
the Rust core (`sopi-core`'s stage.rs), with an explicit state a stream can save and
restore. The stage starts at rest at 0 V with no hysteretic memory, every call. The first sample
of an excitation that starts away from 0 V is then a step, with its ringing and its
initial loading curve: the start-up transient that `fit_play(warmup=...)` leaves out.
"""

from __future__ import annotations

import operator
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from . import _core
from ._arrays import as_real, as_vector, frozen
from .errors import NonFiniteError


@runtime_checkable
class Stage(Protocol):
    """Anything that can be driven with voltage samples and returns displacement samples:
    the simulated actuator, or a user's wrapper around a real stage and its DAQ."""

    def measure(self, v: ArrayLike, fs: float) -> np.ndarray: ...


@dataclass(frozen=True)
class ActuatorOptions:
    """Physical parameters of the simulated stage. Defaults resemble the P-753.31C:
    about 1 um/V over 0-100 V, 12-16 % peak hysteresis error, resonance near 2.9 kHz,
    a few nm of sensor noise."""

    d: float = 1.06
    """Piezo coefficient, um/V: the small-signal slope without hysteresis."""
    alpha: float = 0.2
    """Bouc-Wen alpha: how strongly the hysteretic part h follows the voltage."""
    beta: float = 0.04
    """Bouc-Wen beta, 1/V: width of the loops (h saturates near alpha d / (beta + gamma))."""
    gamma: float = 0.02
    """Bouc-Wen gamma, 1/V: asymmetry between loading and unloading (|gamma| <= beta)."""
    resonance: float = 2900.0
    """Mechanical resonance frequency, Hz (the datasheet's 2.9 kHz)."""
    damping: float = 0.05
    """Damping ratio of the resonance."""
    noise: float = 0.003
    """Sensor noise, standard deviation in um (3 nm)."""
    sensor_offset: float = 0.0
    """Sensor zero, um: the reading at zero displacement."""
    amplifier_gain: float = 1.0
    """Voltage gain of the amplifier (the E-505 has 10 for a 0-10 V command)."""
    saturation: tuple[float, float] | None = (-20.0, 120.0)
    """Amplifier output rails, V; None for an unlimited amplifier."""
    bandwidth: float | None = None
    """Amplifier bandwidth, Hz, as a first-order lag: makes the loops widen with the
    input's rate (rate dependence). None: an ideal amplifier."""
    creep: float = 0.0
    """Creep as a fraction of the static displacement (0.01-0.05 is typical for piezo)."""
    quadratic: float = 0.0
    """Electrostrictive part, um per (100 V)^2: adds quadratic * (u / 100)^2 to the static
    displacement, as in PMN stages; it makes the loops asymmetric."""
    creep_times: tuple[float, ...] = field(default=(0.1, 1.0, 10.0))
    """Time constants of the creep relaxations, s (equal shares of `creep`)."""

    def __post_init__(self) -> None:
        # The sequences as tuples of floats, each named where it is not one: saturation="a"
        # had raised IndexError, 0.0 "'float' object is not subscriptable"; and a caller's
        # array kept as given made the options unhashable and changed with it.
        sat = self.saturation
        if sat is not None:
            items = _items(sat, "saturation", "(low, high) in V or None")
            if len(items) != 2:
                raise TypeError(f"saturation must be (low, high) in V or None, got {sat!r}")
            object.__setattr__(self, "saturation", tuple(as_real(x, "saturation") for x in items))
        times = _items(self.creep_times, "creep_times", "a tuple of time constants in s")
        object.__setattr__(self, "creep_times", tuple(as_real(t, "creep_times") for t in times))
        # and the numbers as floats (a 0-d array had been kept, unhashable and the caller's)
        for name in _NUMBERS:
            object.__setattr__(self, name, as_real(getattr(self, name), name))
        if self.bandwidth is not None:
            object.__setattr__(self, "bandwidth", as_real(self.bandwidth, "bandwidth"))

    def check(self) -> None:
        if self.bandwidth is not None:
            as_real(self.bandwidth, "bandwidth")
        as_real(self.creep, "creep")
        for name in ("d", "alpha", "beta", "gamma", "resonance", "damping", "noise", "quadratic"):
            value = as_real(getattr(self, name), name)
            if not np.isfinite(value):
                raise NonFiniteError(f"{name} must be finite, got {value}")
        for name in ("resonance", "damping"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.noise < 0 or self.creep < 0:
            raise ValueError("noise and creep must be >= 0")
        if self.bandwidth is not None and not self.bandwidth > 0:
            raise ValueError(f"bandwidth must be > 0 Hz or None, got {self.bandwidth}")
        if self.saturation is not None and not self.saturation[0] < self.saturation[1]:
            raise ValueError(f"saturation must be (low, high) with low < high: {self.saturation}")
        if any(not t > 0 for t in self.creep_times):
            raise ValueError(f"creep_times must be > 0 s: {self.creep_times}")


#: The options that are plain numbers.
_NUMBERS = (
    "d",
    "alpha",
    "beta",
    "gamma",
    "resonance",
    "damping",
    "noise",
    "sensor_offset",
    "amplifier_gain",
    "creep",
    "quadratic",
)


def _items(x: Any, name: str, what: str) -> list[Any]:
    """The elements of a sequence option (a tuple, a list, a 1-D array), else a TypeError
    naming it."""
    if isinstance(x, (str, bytes)) or (isinstance(x, np.ndarray) and x.ndim != 1):
        raise TypeError(f"{name} must be {what}, got {x!r}")
    try:
        return list(x)
    except TypeError:
        raise TypeError(f"{name} must be {what}, got {x!r}") from None


#: Ready-made stages for the demo: the default piezo stage, one with asymmetric loops
#: (electrostriction, PMN-like), one whose loops widen with the rate (a slow amplifier).
PRESETS: dict[str, dict[str, Any]] = {
    "piezo": {},
    "asymmetric": {"quadratic": 12.0, "d": 0.95},
    "rate-dependent": {"bandwidth": 30.0},
}


class SimulatedActuator:
    """A voltage-driven piezo stage (see the module docstring for its signal path).

    `SimulatedActuator(seed=0, **options)`: options are the fields of `ActuatorOptions`,
    each documented there. `measure(v, fs)` drives it with the voltage samples v taken at
    fs Hz (zero-order hold, as a DAC does) and returns the displacement in um; `stream(fs)`
    does the same one sample at a time, bit for bit. Both start from rest at 0 V.

    The seed (an integer, 0 <= seed < 2**64) seeds sopi's own noise generator, not
    numpy's: xoshiro256++ whose state is four splitmix64 outputs from the seed, and
    standard normals from it by Marsaglia's polar method; the sensor noise of sample k is
    `noise` times the k-th normal. So the same seed gives the same noise in `measure` and
    in a stream, whatever the other options (repeat measurements repeat it; use another
    seed for independent noise). The uniforms are exact integers; the normals use the
    platform's `log`, so another libm may change a last bit.
    """

    @classmethod
    def preset(cls, name: str, seed: int = 0, **options: Any) -> SimulatedActuator:
        """One of `PRESETS` ("piezo", "asymmetric", "rate-dependent"), options on top."""
        if name not in PRESETS:
            raise ValueError(f"unknown stage preset {name!r}; choose from {sorted(PRESETS)}")
        return cls(seed, **{**PRESETS[name], **options})

    def __init__(self, seed: int = 0, **options: Any) -> None:
        unknown = set(options) - set(ActuatorOptions.__dataclass_fields__)
        if unknown:
            raise TypeError(f"unknown SimulatedActuator options: {sorted(unknown)}")
        self.seed = _seed(seed)
        self.options = replace(ActuatorOptions(), **options)
        self.options.check()
        o = self.options
        sat = None
        if o.saturation is not None:
            low, high = o.saturation
            sat = (as_real(low, "saturation"), as_real(high, "saturation"))
        self._core = _core.Stage(
            o.d,
            o.alpha,
            o.beta,
            o.gamma,
            o.resonance,
            o.damping,
            o.noise,
            as_real(o.sensor_offset, "sensor_offset"),
            as_real(o.amplifier_gain, "amplifier_gain"),
            sat,
            None if o.bandwidth is None else as_real(o.bandwidth, "bandwidth"),
            as_real(o.creep, "creep"),
            o.quadratic,
            [as_real(t, "creep_times") for t in o.creep_times],
        )

    def __repr__(self) -> str:
        return f"SimulatedActuator(seed={self.seed}, {self.options})"

    def __reduce__(self) -> tuple[Any, ...]:
        # the core's stage is rebuilt from the options (pickle, copy.deepcopy)
        return (_rebuild, (self.seed, asdict(self.options)))

    def measure(self, v: ArrayLike, fs: float) -> np.ndarray:
        """Displacement (um) for the voltage samples v (V) at fs Hz, from rest."""
        return self._core.measure(as_vector(v, "v"), _fs(fs), self.seed)

    def stream(self, fs: float) -> ActuatorStream:
        """The same stage driven one sample at a time (a real-time loop)."""
        return ActuatorStream(self, fs)


def _rebuild(seed: int, options: dict[str, Any]) -> SimulatedActuator:
    return SimulatedActuator(seed, **options)


def _fs(fs: Any) -> float:
    fs = as_real(fs, "fs")
    if not (np.isfinite(fs) and fs > 0):
        raise ValueError(f"fs must be a positive sample rate in Hz, got {fs}")
    return fs


def _seed(seed: Any) -> int:
    if isinstance(seed, (bool, np.bool_)):
        raise TypeError("seed must be an integer, got bool")
    try:
        k = operator.index(seed)
    except TypeError:
        raise TypeError(f"seed must be an integer, got {type(seed).__name__}") from None
    if not 0 <= k < 2**64:
        raise ValueError(f"seed must be in [0, 2**64), got {k}")
    return k


class ActuatorStream:
    """Per-sample use of a `SimulatedActuator`: `step(v) -> y`, `process(block) -> y`,
    and `state`, which can be saved and assigned back to repeat a run from that point
    (noise included)."""

    __slots__ = ("_core", "_start", "fs")

    def __init__(self, actuator: SimulatedActuator, fs: float) -> None:
        self.fs = _fs(fs)
        self._core = actuator._core.stream(self.fs, actuator.seed)
        self._start = self._core.get_state()

    def step(self, v: float) -> float:
        """One voltage sample in, one displacement sample out. A NaN/inf sample raises
        NonFiniteError and leaves the state untouched."""
        return self._core.step(v)

    def process(self, block: ArrayLike) -> np.ndarray:
        """The displacement for a block of voltage samples, continuing the stream; the
        block is checked in full before any sample is applied."""
        return self._core.process(as_vector(block, "block"))

    @property
    def state(self) -> np.ndarray:
        """The stream's state as a read-only float vector (a copy): the lag, Bouc-Wen and
        resonance states, the creep branches and the noise generator (layout in
        sopi-core's stage.rs). Assign a saved one to continue from it; an invalid one
        raises ValueError and leaves the state as it was."""
        return frozen(self._core.get_state())

    @state.setter
    def state(self, state: ArrayLike) -> None:
        self._core.set_state(as_vector(state, "state"))

    def reset(self) -> None:
        """Return to rest, with the noise from its start."""
        self._core.set_state(self._start)
