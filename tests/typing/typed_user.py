"""Code a typed user writes, checked by mypy in CI (`files` in pyproject.toml), not run:
every family's model is a `sopi.HysteresisModel`, a state passed in gives a state back,
one float in gives a float out, and what is not a model is refused."""

import numpy as np

import sopi

plant = sopi.PlayModel([1.0, 2.0], [0.5, 0.25], q=1.0)
models: list[sopi.HysteresisModel] = [
    plant,
    plant.compensator(),
    sopi.series(plant.compensator(), plant),
    sopi.BoucWenModel(1.0, 0.3, 0.02, 0.01),
    sopi.RateDependentPlayModel([1.0], [0.5], q=1.0, fs=1e3),
    sopi.PreisachModel([0.0, 1.0], [[0.1], [0.2, 0.1]], q=0.5),
    sopi.Limits(-1.0, 1.0),
]

state: sopi.State = plant.zero_state()
y, after = plant.simulate(np.zeros(3), state)
next_state: sopi.State = after  # one state in, one state out
value: float = plant.output(after, 1.0)
stepped: tuple[float, sopi.State] = plant.step(after, 1.0)
per_channel: tuple[sopi.State, ...] = plant.simulate(np.zeros((2, 3)), [state, state])[1]
fit = sopi.fit(np.linspace(0.0, 1.0, 50), np.linspace(0.0, 1.0, 50))
command: np.ndarray = fit.compensate(np.full(5, 0.5), limits=(-5.0, 5.0), slew=1.0)
history = np.linspace(0.0, 1.0, 50)
start: sopi.State = fit.compensator_state(history, limits=None, slew=0.5)
resumed: np.ndarray = fit.compensate(np.full(5, 0.5), (-5.0, 5.0), 1.0, after=history)

not_a_model: sopi.HysteresisModel = plant.stream()  # type: ignore[assignment]
