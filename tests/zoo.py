"""One instance of every model family and of its compensator, for the tests that every
model must pass (state protocol, series, banks, streams, files)."""

from __future__ import annotations

import numpy as np

import sopi


def noisy_input(samples: int, seed: int = 0, amplitude: float = 30.0) -> np.ndarray:
    """A slow random wave with small noisy reversals, starting away from 0."""
    rng = np.random.default_rng(seed)
    knots = amplitude * rng.uniform(-1, 1, samples // 40 + 2)
    t = np.linspace(0, len(knots) - 1, samples)
    v = np.interp(t, np.arange(len(knots)), knots)
    return v + 0.01 * amplitude * rng.standard_normal(samples)


def steps_then_sine(fs: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
    """4 s of a stage's record: steps 40, 80, 20 V held 0.8-1 s each, then a clipped sine
    over 0-80 V; (input, the simulated stage's output at fs Hz). Operators whose
    thresholds only the first steps reach hold still after them."""
    t = np.arange(int(4 * fs)) / fs
    v = np.zeros(len(t))
    k = int(fs)
    v[k // 5 : k], v[k : 2 * k], v[2 * k : 3 * k] = 40.0, 80.0, 20.0
    v[3 * k :] = np.clip(40 + 40 * np.sin(2 * np.pi * 2 * t[3 * k :]), 0, 80)
    return v, sopi.SimulatedActuator(seed=1).measure(v, fs)


def _play() -> sopi.PlayModel:
    return sopi.PlayModel.exponential(sigma=3.548, alpha=0.097, beta=0.034, q=0.65, n=10)


def _play_stack() -> sopi.PlayModel:
    # 80 operators: the memory-stack kernel, whose stack travels in the state
    return sopi.PlayModel.exponential(sigma=0.5, alpha=0.01, beta=0.02, q=0.5, n=80)


def _bouc_wen() -> sopi.BoucWenModel:
    return sopi.BoucWenModel(1.0, 0.3, 0.02, 0.005)


def _rate() -> sopi.RateDependentPlayModel:
    p = _play()
    return sopi.RateDependentPlayModel(p.thresholds, p.weights, q=p.q, rate_gain=2e-5, fs=1e4)


def _generalized() -> sopi.GeneralizedPlayModel:
    p = _play()
    rising = sopi.envelopes.Tanh(40.0, 1 / 25, 0.0, 0.0)
    falling = sopi.envelopes.Tanh(40.0, 1 / 25, 0.1, 1.0)
    return sopi.GeneralizedPlayModel(p.thresholds / 2, p.weights, rising, falling, q=p.q)


def _modified() -> sopi.ModifiedPlayModel:
    return sopi.ModifiedPlayModel(_play(), [-20, -8, 0, 8, 20], [0.1, 0.05, 1.0, -0.2, 0.3])


def _grid_weights(levels: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    grid = np.linspace(-32.0, 32.0, levels)
    return grid, rng.uniform(0.0, 1.0, levels * (levels + 1) // 2) / levels


def _preisach() -> sopi.PreisachModel:
    grid, w = _grid_weights(12, 1)
    return sopi.PreisachModel(grid, w, 0.3)


def _kp() -> sopi.KPModel:
    grid, w = _grid_weights(8, 2)
    return sopi.KPModel(grid, w, 64.0 / 7, 0.2)


def _creep() -> sopi.CreepModel:
    return sopi.CreepModel(_play(), [0.02, 0.03, 0.01], [0.01, 0.2, 1.0], 1e3)


def _creep_output() -> sopi.CreepModel:
    return sopi.CreepModel(_play(), [0.02, 0.03, 0.01], [0.01, 0.2, 1.0], 1e3, on="output")


def _creep_kp() -> sopi.CreepModel:
    # a KP model rests at a nonzero output (its lags start settled there)
    return sopi.CreepModel(_kp(), [0.02, 0.03, 0.01], [0.01, 0.5, 2.0], 1e3, on="output")


def _creep_rate() -> sopi.CreepModel:
    return sopi.CreepModel(_rate(), [0.04], [0.05], 1e4, on="output")


def _creep_bouc_wen() -> sopi.CreepModel:
    # Kuhnen's form (lags of the input) with another family: H + b v is a Bouc-Wen model
    return sopi.CreepModel(_bouc_wen(), [0.02, 0.03, 0.01], [0.01, 0.5, 2.0], 1e3)


def _creep_stack() -> sopi.CreepModel:
    return sopi.CreepModel(_play_stack(), [0.05], [0.05], 1e3)


#: name -> a factory of a model; each family's compensator is its own entry.
MODELS = {
    "play": _play,
    "play-stack": _play_stack,
    "stop": lambda: _play().compensator(),
    "stop-stack": lambda: _play_stack().compensator(),
    "series": lambda: sopi.series(_play().compensator(), _play()),
    "bouc-wen": _bouc_wen,
    "bouc-wen-compensator": lambda: _bouc_wen().compensator(),
    # a tolerance (and so commands) of its own, which files and the C library must keep
    "bouc-wen-compensator-tol": lambda: _bouc_wen().compensator(tol=1e-3, max_iter=3),
    "rate-dependent": _rate,
    "rate-dependent-compensator": lambda: _rate().compensator(),
    "generalized": _generalized,
    "generalized-stop": lambda: _generalized().as_stop(),
    "generalized-compensator": lambda: _generalized().compensator(),
    "modified": _modified,
    "modified-compensator": lambda: _modified().compensator(),
    "preisach": _preisach,
    "preisach-compensator": lambda: _preisach().compensator(),
    "kp": _kp,
    "kp-compensator": lambda: _kp().compensator(),
    "creep": _creep,
    "creep-stack": _creep_stack,
    "creep-compensator": lambda: _creep().compensator(),
    "creep-output": _creep_output,
    "creep-output-compensator": lambda: _creep_output().compensator(),
    "creep-kp": _creep_kp,
    "creep-kp-compensator": lambda: _creep_kp().compensator(),
    "creep-rate": _creep_rate,
    "creep-rate-compensator": lambda: _creep_rate().compensator(),
    "creep-bouc-wen": _creep_bouc_wen,
    "creep-bouc-wen-compensator": lambda: _creep_bouc_wen().compensator(),
    "limits": lambda: sopi.Limits(-25.0, 20.0, slew=0.5),
    "offset": lambda: sopi.Offset(3.25),
    "delay": lambda: sopi.Delay(3),
    "command path": lambda: sopi.series(
        sopi.Offset(-1.0), _play().compensator(), sopi.Offset(50.0), sopi.Limits(20.0, 80.0, 2.0)
    ),
}

#: name -> a factory of a plant with a compensator (`plant.compensator()`).
PLANTS = {
    "play": _play,
    "play-stack": _play_stack,
    "series": lambda: sopi.series(_play(), _bouc_wen()),
    "bouc-wen": _bouc_wen,
    "rate-dependent": _rate,
    "generalized": _generalized,
    "modified": _modified,
    "preisach": _preisach,
    "kp": _kp,
    "creep": _creep,
    "creep-stack": _creep_stack,
    "creep-output": _creep_output,
    "creep-kp": _creep_kp,
    "creep-rate": _creep_rate,
    "creep-bouc-wen": _creep_bouc_wen,
    "offset": lambda: sopi.Offset(-2.0),
    "everything": lambda: sopi.series(_modified(), _bouc_wen(), _kp()),
}
