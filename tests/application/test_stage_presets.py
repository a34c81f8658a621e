"""The simulated stage's presets for the demo: asymmetric and rate-dependent loops."""

import numpy as np
import pytest

import sopi

FS = 2000.0
T = np.arange(0, 3, 1 / FS)


def peak_error(stage, freq):
    v = 50 + 40 * np.sin(2 * np.pi * freq * T)
    y = stage.measure(v, FS)
    k = int(FS)
    return sopi.metrics.peak_percent_error(y[k:] - 50, v[k:] - 50)


def test_asymmetric_preset_adds_the_electrostrictive_term():
    base = sopi.SimulatedActuator(seed=0, noise=0.0)
    quad = sopi.SimulatedActuator(seed=0, noise=0.0, quadratic=12.0)
    v = np.linspace(0, 100, 400)
    # the quadratic part is a memoryless addition before the (linear) dynamics: at rest
    # (a slow ramp) the difference is 12 (u / 100)^2 up to the dynamics' lag
    diff = quad.measure(v, 10.0) - base.measure(v, 10.0)
    expected = 12.0 * (np.concatenate([[0.0], v[:-1]]) / 100) ** 2  # one-sample ZOH delay
    assert np.allclose(diff, expected, rtol=0, atol=1e-6)

    # loops about 50 V: the swing above differs from the swing below, far more than for
    # the default stage
    def asymmetry(stage):
        y = stage.measure(50 + 40 * np.sin(2 * np.pi * T), FS)[int(FS) :]
        up, down = y.max() - np.median(y), np.median(y) - y.min()
        return abs(up - down) / (up + down)

    asym = asymmetry(sopi.SimulatedActuator.preset("asymmetric", noise=0.0))
    assert asym > 0.03
    assert asym > 3 * asymmetry(sopi.SimulatedActuator.preset("piezo", noise=0.0))


def test_rate_dependent_preset_widens_the_loops_with_the_rate():
    stage = sopi.SimulatedActuator.preset("rate-dependent")
    assert peak_error(stage, 5.0) > 1.5 * peak_error(stage, 1.0)
    piezo = sopi.SimulatedActuator.preset("piezo")
    assert peak_error(piezo, 5.0) < 1.1 * peak_error(piezo, 1.0)


def test_unknown_preset():
    with pytest.raises(ValueError, match="preset"):
        sopi.SimulatedActuator.preset("magnetostrictive")


def test_generalized_pi_wins_on_the_asymmetric_stage():
    stage = sopi.SimulatedActuator.preset("asymmetric", seed=2)
    v = 50 + 5 * np.sin(np.pi * T) + 35 * np.sin(2 * np.pi * T)
    v2 = 50 + 40 * np.sin(2 * np.pi * T)
    c = sopi.compare(v, stage.measure(v, FS), holdout=(v2, stage.measure(v2, FS)), warmup=500)
    scores = {label: test.rms for label, _, _, test in c.rows}
    assert scores["generalized PI (tanh envelope), n = 10"] < scores["PI, free weights, n = 20"]
