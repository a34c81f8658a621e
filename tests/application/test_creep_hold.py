"""Issue 12, item 4: on a creeping stage a creep-aware compensator holds a step. Fit on one
record of the simulated stage (creep 3 %, relaxations of 0.1, 1 and 10 s), then command
steps through the fitted compensator on the same stage with independent noise and hold
each 10 s: the output must drift by at most 0.2 % of the step, where the hysteresis-only
compensator drifts by the stage's creep."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import sopi

FS = 1000.0
CREEP = 0.03


def record() -> np.ndarray:
    """What a user records to see creep: steps held 4 s each, and a sine (30 s, from rest)."""
    n = lambda s: int(s * FS)  # noqa: E731
    t = np.arange(n(6)) / FS
    holds = [np.full(n(4), level) for level in (60.0, 20.0, 80.0, 40.0)]
    return np.concatenate(
        [np.zeros(n(0.5)), *holds, 50 + 40 * np.sin(2 * np.pi * 0.5 * t)]
        + [np.full(n(4), 10.0), np.full(n(3.5), 70.0)]
    )


def hold_drift(fit: sopi.Fit, steps: list[tuple[float, float]], hold: float = 10.0) -> float:
    """Drive the stage through `steps` ((target above the fitted zero, seconds held); the
    last one is held `hold` s instead) with the fit's compensator, and return the output's
    drift over the last hold in % of the last step: the mean over its last 0.5 s minus the
    mean over 0.5 s from 20 ms after the step (its ringing settled)."""
    parts = [np.zeros(int(0.2 * FS))]
    parts += [np.full(int(s * FS), level) for level, s in steps[:-1]]
    parts.append(np.full(int(hold * FS), steps[-1][0]))
    # levels above where the fitted model rests (its output offset and its zero state's output)
    rest = float(fit.predict(np.full(10, fit.input_offset))[-1])
    target = rest + np.concatenate(parts)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sopi.RangeWarning)
        command = fit.compensate(target)
    y = sopi.SimulatedActuator(seed=2, creep=CREEP).measure(command, FS)
    start = len(target) - int(hold * FS) + int(0.02 * FS)
    w = int(0.5 * FS)
    previous = steps[-2][0] if len(steps) > 1 else 0.0
    height = steps[-1][0] - previous
    return 100 * (y[-w:].mean() - y[start : start + w].mean()) / abs(height)


@pytest.fixture(scope="module")
def fits() -> dict[str, sopi.Fit]:
    v = record()
    y = sopi.SimulatedActuator(seed=1, creep=CREEP).measure(v, FS)
    return {
        "hysteresis": sopi.fit(v, y, fs=FS),
        "creep": sopi.fit(v, y, fs=FS, creep=True),
    }


def test_the_creep_compensator_holds_a_step_from_rest(fits):
    step = [(50.0, 0.0)]  # from rest straight to 50 um, held 10 s
    plain = hold_drift(fits["hysteresis"], step)
    held = hold_drift(fits["creep"], step)
    print(f"\n  drift over 10 s: hysteresis only {plain:+.3f} %, with creep {held:+.3f} %")
    # the hysteresis-only command is constant, so its output creeps: by ~1.5 % of the
    # stage's own step; the fitted gain already holds part of the creep, so of the target
    # step somewhat less
    assert plain > 1.2
    assert abs(held) <= 0.2
    assert fits["creep"].model.on == "output"


@pytest.mark.parametrize(
    "steps",
    [[(80.0, 3.0), (70.0, 0.0)], [(20.0, 3.0), (30.0, 0.0)], [(60.0, 10.0), (20.0, 0.0)]],
    ids=["down-after-3s", "up-after-3s", "down-40-after-10s"],
)
def test_the_creep_compensator_holds_a_step_after_another(fits, steps):
    """A step shortly after another: the first step's creep is still under way, and a
    small reversal moves the hysteresis output much less than the input."""
    plain = hold_drift(fits["hysteresis"], steps)
    held = hold_drift(fits["creep"], steps)
    print(f"\n  {steps}: hysteresis only {plain:+.3f} %, with creep {held:+.3f} %")
    assert abs(held) <= 0.2
    assert abs(held) < abs(plain) / 4


@pytest.mark.parametrize(
    "family", ["preisach", "modified", "generalized", "bouc-wen", "rate-dependent"]
)
def test_every_family_fitted_with_creep_holds_a_step(family):
    """Creep is fitted with every family, its lags on the hysteresis output: the same
    record, the family's own fit alternating with the lags' (`sopi.creep.fit_creep_family`).
    A step from rest and a step down after a 10 s hold, each held 10 s, drift by at most
    0.2 %, where the family's fit without creep drifts by the stage's creep (over 1 %)."""
    v = record()
    y = sopi.SimulatedActuator(seed=1, creep=CREEP).measure(v, FS)
    fit = sopi.fit(v, y, model=family, fs=FS, creep=True)
    assert isinstance(fit.model, sopi.CreepModel) and fit.model.on == "output"
    assert (
        type(fit.model.hysteresis).__name__
        == {
            "preisach": "PreisachModel",
            "modified": "ModifiedPlayModel",
            "generalized": "GeneralizedPlayModel",
            "bouc-wen": "BoucWenModel",
            "rate-dependent": "RateDependentPlayModel",
        }[family]
    )
    # the stage's creep is 3 % of the static gain: the lags' weights add up to about that
    assert 0.025 < float(np.sum(fit.model.weights)) < 0.04
    for steps in ([(50.0, 0.0)], [(60.0, 10.0), (20.0, 0.0)]):
        held = hold_drift(fit, steps)
        print(f"\n  {family} {steps}: with creep {held:+.3f} %")
        assert abs(held) <= 0.2
