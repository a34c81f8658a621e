"""`sopi export --c`: the generated C header compiled with the system C compiler and a tiny
driver, its outputs compared with Python's on the same model and signal: bit for bit
(compiled with -ffp-contract=off), and to rounding (1e-12 of the output's scale) for models
with 64 or more operators, which the core runs on its memory-stack kernel.

Skipped without a C compiler unless SOPI_REQUIRE_C_TESTS is set (as in CI).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from zoo import MODELS, noisy_input

import sopi
from sopi.cli import main as cli_main
from sopi.envelopes import Linear, Table, Tanh
from sopi.export import STACK_OPERATORS, ExportError, c_header

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "model.h"

int main(void) {
    NAME_state s;
    double x;
    NAME_reset(&s);
    while (scanf("%lf", &x) == 1) printf("%.17g\n", NAME_step(&s, x));
    printf("clipped %.17g\n", NAME_clipped(&s));
    /* a reset state starts over */
    NAME_reset(&s);
    return 0;
}
"""

CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", "-ffp-contract=off"]


@pytest.fixture(scope="module")
def cc() -> str:
    found = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if found is None:
        if os.environ.get("SOPI_REQUIRE_C_TESTS"):
            pytest.fail("SOPI_REQUIRE_C_TESTS is set, but there is no C compiler (cc)")
        pytest.skip("no C compiler (cc)")
    return found


def run_c(cc: str, header: str, x: np.ndarray, tmp: Path, name: str = "sopi_model") -> tuple:
    """(outputs, clip count) of the header's step over x, compiled and run."""
    (tmp / "model.h").write_text(header)
    (tmp / "driver.c").write_text(DRIVER.replace("NAME", name))
    exe = tmp / "driver"
    res = subprocess.run(
        [cc, *CFLAGS, f"-I{tmp}", str(tmp / "driver.c"), "-o", str(exe)],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    out = subprocess.run(
        [str(exe)], input="\n".join(repr(float(v)) for v in x), capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split()
    assert lines[-2] == "clipped"
    return np.array([float(t) for t in lines[:-2]]), float(lines[-1])


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.array_equal(a, b))


def _uses_stack(m: sopi.Model) -> bool:
    inner = [m, *getattr(m, "models", ())]
    inner += [getattr(s, "hysteresis", None) or getattr(s, "inverse", None) for s in inner]
    return any(getattr(s, "n", 0) >= STACK_OPERATORS for s in inner)


EXPORTABLE = [
    "play",
    "play-stack",
    "stop",
    "stop-stack",
    "series",
    "generalized",
    "generalized-stop",
    "generalized-compensator",
    "modified",
    "modified-compensator",
    "creep",
    "creep-stack",
    "creep-compensator",
    "creep-output",
    "creep-output-compensator",
]


@pytest.mark.parametrize("name", EXPORTABLE)
def test_the_header_steps_like_python(cc: str, tmp_path: Path, name: str) -> None:
    m = MODELS[name]()
    x = noisy_input(4000, seed=11, amplitude=25.0)
    got, clipped = run_c(cc, c_header(m), x, tmp_path)
    want = m(x)
    if _uses_stack(m):
        # the memory-stack kernel rounds differently; agree to rounding
        scale = 1.0 + np.max(np.abs(want))
        assert np.max(np.abs(got - want)) <= 1e-12 * scale
    else:
        assert same_bits(got, want), f"{name}: max diff {np.max(np.abs(got - want))}"
    assert clipped == 0.0


def test_a_compensator_path_with_limits_and_offsets(cc: str, tmp_path: Path) -> None:
    plant = MODELS["play"]()
    path = sopi.series(
        sopi.Offset(-1.5), plant.compensator(), sopi.Offset(2.25), sopi.Limits(-20.0, 26.0, 0.75)
    )
    x = noisy_input(3000, seed=12, amplitude=30.0)
    got, clipped = run_c(cc, c_header(path, "path"), x, tmp_path, "path")
    want, state = path.simulate(x)
    assert same_bits(got, want)
    assert clipped == state.clipped > 0
    # without a slew limit, and the rails only
    rails = sopi.series(plant, sopi.Limits(-5.0, 5.0))
    got, clipped = run_c(cc, c_header(rails), x, tmp_path)
    want, state = rails.simulate(x)
    assert same_bits(got, want) and clipped == state.clipped > 0


def test_the_headers_slew_limit_holds_exactly_as_pythons(cc: str, tmp_path: Path) -> None:
    # the band's ends c +- slew rounded past it: 508 of these 1500 steps had exceeded 0.1
    rails = sopi.Limits(0.0, 150.0, 0.1)
    x = np.concatenate([[0.0], np.full(1510, 150.0), np.zeros(1510)])
    got, clipped = run_c(cc, c_header(rails), x, tmp_path)
    want, state = rails.simulate(x)
    assert np.array_equal(got, want) and clipped == state.clipped
    steps = [abs(Fraction(b) - Fraction(a)) for a, b in zip(got, got[1:], strict=False)]
    assert max(steps) <= Fraction(0.1)


def test_generalized_models_with_linear_and_shared_envelopes(cc: str, tmp_path: Path) -> None:
    p = MODELS["play"]()
    x = noisy_input(3000, seed=13, amplitude=25.0)
    for rising, falling in [
        (Linear(1.2, -0.5), Linear(1.2, 0.75)),
        (Tanh(40.0, 0.04, 0.0, 0.0), Tanh(40.0, 0.04, 0.0, 0.0)),
        (Linear(0.8, 0.0), Linear(0.8, 0.0)),
    ]:
        g = sopi.GeneralizedPlayModel(p.thresholds, p.weights, rising, falling, q=p.q)
        # the compensator driven by what the plant can reach
        for m, target in ((g, x), (g.as_stop(), x), (g.compensator(), g(x))):
            got, _ = run_c(cc, c_header(m), target, tmp_path)
            assert same_bits(got, m(target)), f"{m!r}"


def test_a_generalized_compensator_whose_band_at_rest_excludes_zero(
    cc: str, tmp_path: Path
) -> None:
    # g_l(v) = v - 2, g_r(v) = v - 1: the zero state's S_0 = 0 is held by commands in [1, 2]
    p = MODELS["play"]()
    g = sopi.GeneralizedPlayModel(
        p.thresholds, p.weights, Linear(1.0, -2.0), Linear(1.0, -1.0), q=p.q
    )
    comp = g.compensator()
    target = np.concatenate([np.zeros(5), g(noisy_input(500, seed=3, amplitude=20.0) + 1.5)])
    got, _ = run_c(cc, c_header(comp), target, tmp_path)
    assert same_bits(got, comp(target))
    np.testing.assert_allclose(g(got), target, rtol=0, atol=1e-9)


def test_fits_and_sopi_compensate_export(cc: str, tmp_path: Path) -> None:
    truth = MODELS["play"]()
    v = 5.0 + noisy_input(4000, seed=8, amplitude=30.0)
    fit = sopi.fit(v, -2.0 + truth(v - 5.0), model="play", n=8)
    fit.save(tmp_path / "fit.json")
    # the plant: what the fit predicts
    assert cli_main(["export", str(tmp_path / "fit.json"), "--c", "-o", str(tmp_path / "p.h")]) == 0
    got, _ = run_c(cc, (tmp_path / "p.h").read_text(), v, tmp_path)
    assert same_bits(got, fit.predict(v))
    # the command path of `sopi compensate`, limits included
    comp = tmp_path / "comp.json"
    assert cli_main(["compensate", str(tmp_path / "fit.json"), "-o", str(comp)]) == 0
    out = tmp_path / "comp.h"
    assert cli_main(["export", str(comp), "--c", "-o", str(out), "--name", "stage_x"]) == 0
    path = sopi.load(comp)
    assert isinstance(path, sopi.LoadedFit)
    target = fit.output_offset + noisy_input(3000, seed=9, amplitude=40.0)
    got, clipped = run_c(cc, out.read_text(), target, tmp_path, "stage_x")
    want, state = path.model.simulate(target)
    assert same_bits(got, want)
    assert clipped == state.clipped > 0


def test_a_fit_with_a_lag_exports_its_delay(cc: str, tmp_path: Path) -> None:
    # the sensor's delay is part of what the fit predicts: the header must step it too
    truth = MODELS["play"]()
    v = 5.0 + noisy_input(4000, seed=21, amplitude=30.0)
    y = -2.0 + np.concatenate([np.zeros(5), truth(v - 5.0)[:-5]])
    fit = sopi.fit(v, y, model="play", n=8, lag=5)
    assert fit.lag == 5
    fit.save(tmp_path / "fit.json")
    assert cli_main(["export", str(tmp_path / "fit.json"), "--c", "-o", str(tmp_path / "p.h")]) == 0
    got, _ = run_c(cc, (tmp_path / "p.h").read_text(), v, tmp_path)
    assert same_bits(got, fit.predict(v))
    # and a Delay inside a series, of one sample and of several
    for k in (1, 3):
        m = sopi.series(sopi.Offset(1.0), sopi.Delay(k), truth, sopi.Delay(2 * k))
        got, _ = run_c(cc, c_header(m), v, tmp_path)
        assert same_bits(got, m(v)), k
    # stages without state (a zero delay, an offset) compile without warnings too
    for m in (sopi.Delay(0), sopi.Offset(0.5)):
        got, _ = run_c(cc, c_header(m), v, tmp_path)
        assert same_bits(got, m(v)), m


def test_two_headers_in_one_program(cc: str, tmp_path: Path) -> None:
    plant = MODELS["play"]()
    (tmp_path / "a.h").write_text(c_header(plant, "plant"))
    # names that differ in case only: their include guards had been one (found by audit)
    (tmp_path / "b.h").write_text(c_header(plant.compensator(), "PLANT"))
    src = tmp_path / "both.c"
    src.write_text(
        '#include <stdio.h>\n#include "a.h"\n#include "b.h"\n'
        "int main(void) { plant_state p; PLANT_state c; double x; plant_reset(&p); "
        'PLANT_reset(&c); while (scanf("%lf", &x) == 1) '
        'printf("%.17g\\n", plant_step(&p, PLANT_step(&c, x))); return 0; }\n'
    )
    exe = tmp_path / "both"
    res = subprocess.run(
        [cc, *CFLAGS, f"-I{tmp_path}", str(src), "-o", str(exe)], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    x = noisy_input(2000, seed=14, amplitude=20.0)
    out = subprocess.run(
        [str(exe)], input=" ".join(repr(float(v)) for v in x), capture_output=True, text=True
    )
    got = np.array([float(t) for t in out.stdout.split()])
    assert same_bits(got, sopi.series(plant.compensator(), plant)(x))


@pytest.mark.parametrize("name", ["generalized", "modified"])
def test_creep_models_of_other_exportable_families(cc: str, tmp_path: Path, name: str) -> None:
    """Creep lags on the output of a generalized or modified PI model (which rests at its
    output for input 0): model and compensator step like Python."""
    m = sopi.CreepModel(MODELS[name](), [0.02, 0.03, 0.01], [0.01, 0.2, 1.0], 1e3, on="output")
    x = noisy_input(4000, seed=12, amplitude=25.0)
    for model in (m, m.compensator()):
        got, _ = run_c(cc, c_header(model), x, tmp_path)
        assert same_bits(got, model(x)), f"{name}: max diff {np.max(np.abs(got - model(x)))}"


@pytest.mark.parametrize(
    "name",
    [
        "bouc-wen",
        "rate-dependent",
        "preisach",
        "kp-compensator",
        "preisach-compensator",
        "creep-kp",
        "creep-rate-compensator",
    ],
)
def test_families_without_a_c_form_are_refused_by_name(name: str) -> None:
    m = MODELS[name]()
    # a creep model is refused by the name of its hysteresis part's family
    kind = type(getattr(m, "hysteresis", m)).__name__
    with pytest.raises(ExportError, match=kind):
        c_header(m)
    with pytest.raises(ExportError, match=kind):
        c_header(sopi.series(MODELS["play"](), m))


def test_bad_names_and_table_envelopes_are_refused(tmp_path: Path) -> None:
    for bad in ["", "1x", "a-b", "int", "__x", "_Q", "x y"]:
        with pytest.raises(ExportError, match="name"):
            c_header(MODELS["play"](), bad)
    p = MODELS["play"]()
    table = Table([-50.0, 50.0], [-50.0, 50.0])
    g = sopi.GeneralizedPlayModel(p.thresholds, p.weights, table, table, q=p.q)
    with pytest.raises(ExportError, match="Table"):
        c_header(g)
    # the command line says so in one line
    g.save(tmp_path / "g.json")
    assert cli_main(["export", str(tmp_path / "g.json"), "--c", "-o", str(tmp_path / "g.h")]) == 1
    assert not (tmp_path / "g.h").exists()


def test_the_cli_says_where_a_header_departs_from_sopi(tmp_path: Path, capsys) -> None:
    """A creep compensator of a tanh generalized model: the header's lags follow the
    output asked for, sopi's the one reached; the CLI prints the header's note."""
    from sopi.cli import main

    m = sopi.CreepModel(MODELS["generalized"](), [0.02], [0.1], 1e3, on="output")
    m.compensator().save(tmp_path / "c.json")
    out = tmp_path / "c.h"
    assert main(["export", str(tmp_path / "c.json"), "--c", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "note: " in err and "creep lags follow the output asked" in err
    assert "creep lags follow the output asked" in out.read_text()


def test_a_play_model_steps_bit_for_bit_also_where_its_weights_cancel(
    cc: str, tmp_path: Path
) -> None:
    """The header summed q x + sum p_j F_j, the core its stop form (q + sum p_j) x -
    sum p_j (x - F_j): for weights that cancel (q + sum p_j = 0, a saturating model) at
    inputs 10^6 times the thresholds they parted by 5e-10 of the output (found by audit).
    Now the header runs the stop form too: the same bits (dense kernel)."""
    rng = np.random.default_rng(3)
    r = np.sort(rng.uniform(0.1, 5.0, 12))
    p = rng.uniform(-1.0, 1.0, 12)
    for q in (0.7, -float(np.sum(p))):
        m = sopi.PlayModel(r, p, q)
        for scale in (25.0, 1e6):
            x = noisy_input(3000, seed=4, amplitude=scale)
            got, _ = run_c(cc, c_header(m), x, tmp_path)
            assert np.array_equal(got, m(x)), (q, scale)
