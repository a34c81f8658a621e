"""Targets beyond a plant's reachable output, held: bounded, steady commands (issue 11).

A raw KP or Preisach model (q = 0) saturates; its compensator, fed a target it cannot
reach for many samples, returned commands that grew every sample (114, 186, 258, ...).
Each family's compensator must instead hold the command of the nearest reachable output,
and meet reachable targets again afterwards.
"""

from __future__ import annotations

import numpy as np
import pytest

import sopi

R = np.array([0.0, 1.0, 2.5, 4.0])
P = np.array([0.6, 0.3, 0.2, 0.1])
GRID = np.linspace(-5.0, 5.0, 6)
WEIGHTS = np.linspace(0.1, 0.4, 21)  # one per cell of the 6-level grid: 6 * 7 / 2

PLANTS = {
    "play": lambda: sopi.PlayModel(R, P, 0.2),
    "generalized (linear)": lambda: sopi.GeneralizedPlayModel(
        R, P, sopi.envelopes.Linear(1.2, -0.1), sopi.envelopes.Linear(1.2, 0.1), 0.2
    ),
    # bounded envelopes: S_0 saturates, so the PI part's targets beyond it are unreachable
    "generalized (tanh)": lambda: sopi.GeneralizedPlayModel(
        R, P, sopi.envelopes.Tanh(10, 0.1, 0, -0.5), sopi.envelopes.Tanh(10, 0.1, 0, 0.5), 0.0
    ),
    "generalized (tanh), q > 0": lambda: sopi.GeneralizedPlayModel(
        R, P, sopi.envelopes.Tanh(10, 0.1, 0, 0.0), sopi.envelopes.Tanh(10, 0.1, 0, 0.0), 0.3
    ),
    "rate-dependent": lambda: sopi.RateDependentPlayModel(R, P, 0.2, 2e-5, 1e4),
    "preisach, q = 0": lambda: sopi.PreisachModel(GRID, WEIGHTS, 0.0),
    "kp, q = 0": lambda: sopi.KPModel(GRID, WEIGHTS, 0.8, 0.0),
    "kp, q > 0": lambda: sopi.KPModel(GRID, WEIGHTS, 0.8, 0.05),
    "bouc-wen": lambda: sopi.BoucWenModel(1.0, 0.35, 0.02, 0.006),
}


@pytest.mark.parametrize("name", list(PLANTS))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_held_unreachable_target_gives_steady_commands_then_targets_are_met(
    name: str, sign: float
) -> None:
    plant = PLANTS[name]()
    comp = plant.compensator()
    t = np.arange(600) / 600
    v = 6 * np.sin(2 * np.pi * 3 * t) * (1 - t)  # within and beyond the grid, back to 0
    reach = float(np.max(np.abs(plant(v))))
    far = np.full(1000, sign * 1e6 * (1 + reach))
    u = comp(far)
    assert np.all(np.isfinite(u))
    # not growing: the second half within the first half's range, and settled
    bound = float(np.max(np.abs(u[:500])))
    assert np.max(np.abs(u[500:])) <= bound * (1 + 1e-9)
    assert np.ptp(u[-10:]) <= 1e-9 * (1 + bound)
    # targets reachable from there: the plant's outputs for v after those commands
    targets = np.concatenate([far, plant(np.concatenate([u, v]))[1000:]])
    cmd = comp(targets)
    assert np.array_equal(cmd[:1000], u)
    out = plant(cmd)[1000:]
    err = float(np.max(np.abs(out - targets[1000:])))
    accuracy = getattr(comp, "accuracy", 0.0)
    assert err <= accuracy + 1e-9 * (1 + reach + bound), (err, accuracy)


@pytest.mark.parametrize("name", ["preisach, q = 0", "kp, q = 0"])
def test_saturating_command_is_the_grid_edge(name: str) -> None:
    # q = 0: beyond the grid's top (KP: plus a) every operator is saturated, so the
    # nearest reachable output's command lies there, not ever farther on
    plant = PLANTS[name]()
    u = plant.compensator()(np.full(1000, 1e9))
    top = GRID[-1] + (0.8 if name.startswith("kp") else 0.0)
    assert np.all(u[1:] == u[0])
    assert top <= u[0] <= top + 1e-9 * (1 + top)
    assert plant(u)[-1] == pytest.approx(plant(np.array([top + 100.0]))[-1], abs=1e-12)


def test_a_saturating_kp_command_reaches_the_full_output_on_a_steep_ramp() -> None:
    # a ramp of 1.4e-13 on levels near 0.1: at x_K + a itself the kernels' rounded ends
    # left the output an ulp's share of the ramp (5e-5) short of the full sum; the
    # saturation edges now sit a few ulps farther out
    plant = sopi.KPModel(
        [0.012523985447417849, 0.09919346617836049],
        [0.632593993356869, 0.5196662199260424, 0.46265764374302243],
        a=1.4096239365579845e-13,
    )
    total = float(np.sum(plant.weights))
    y = plant(plant.compensator()(np.array([-total, 1.5 * total, -1.5 * total])))
    assert y.tolist() == [-total, total, -total]


@pytest.mark.parametrize("name", ["generalized (tanh)", "generalized (tanh), q > 0"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_partial_reversal_after_unreachable_targets_is_met(name: str, sign: float) -> None:
    # after a held unreachable target the first reachable ones reverse only part of the
    # way (a full reversal wipes the PI memory and hid the bug): the compensator's PI
    # inverse must remember the output the plant reached, not the unreachable target
    plant = PLANTS[name]()
    comp = plant.compensator()
    ramp = np.linspace(0.0, 5.0, 50)
    back = np.concatenate([np.linspace(5.0, -5.0, 100), np.linspace(-5.0, 3.0, 100)])
    targets = sign * np.concatenate([ramp, np.full(1000, 1e3), back])
    cmd, _ = comp.simulate(targets)
    assert np.all(np.isfinite(cmd))
    out, _ = plant.simulate(cmd)
    reachable = np.abs(targets) <= 5.0
    assert np.max(np.abs(out - targets)[reachable]) <= 1e-9
    # sample by sample, the same commands
    state = comp.zero_state()
    stepped = []
    for t in targets:
        u, state = comp.simulate(np.array([t]), state)
        stepped.append(u[0])
    assert np.array_equal(np.array(stepped), cmd)


@pytest.mark.parametrize("name", ["bouc-wen", "kp", "preisach"])
def test_targets_a_float_range_apart_keep_their_sign(name):
    """From 1e308 to -1e308 the distance overflows: the bracket now reaches the farthest
    float (once, the Bouc-Wen command for -1e308 came out at +9.6e307; KP and Preisach,
    with q > 0, stopped at commands of 1e20 instead of the reachable bound)."""
    from zoo import PLANTS

    plant = PLANTS[name]()
    out = plant(plant.compensator()(np.array([0.0, 1e308, -1e308])))
    assert out[1] > 3e307 and out[2] < -3e307
    if name == "bouc-wen":  # unbounded: reached, to the solver's iterations
        np.testing.assert_allclose(out[1:], [1e308, -1e308], rtol=1e-8)
    else:  # the reachable bound: q times the largest float, plus the bounded part
        assert out[1] == -out[2]
