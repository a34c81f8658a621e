"""`sopi demo`: the dissertation's experiment, end to end, on the simulated stage.

Excite the stage with the three Chapter 3 signals (around a 50 V offset), tabulate the
uncompensated error (as Table 3.1), identify a POPI on the complex harmonic input and
validate it (as Table 3.4), build compensators three ways (the paper's fitted SOPI (4.4),
the relation-based SOPI (4.9), the exact inverse in stop form), drive the stage through
each in open loop and tabulate the errors (as Table 4.3). Figures and a Markdown report
go into the output folder.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import paper
from .actuator import SimulatedActuator
from .errors import IdentificationWarning
from .identify import Fit, fit_compensator, fit_play, relations
from .metrics import norm_percent_error, peak_error, peak_percent_error
from .models import StopModel

OFFSET = 50.0  # V and um: the operating point of a 0-100 V stage at 1 um/V


@dataclass
class DemoResult:
    """The demo's tables (Markdown), figures and report, and the numbers behind them."""

    out: Path
    stage: str = "piezo"
    tables: dict[str, str] = field(default_factory=dict)
    figures: list[Path] = field(default_factory=list)
    report: Path | None = None
    uncompensated: dict[str, float] = field(default_factory=dict)
    compensated: dict[str, dict[str, float]] = field(default_factory=dict)


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def run_demo(
    out: str | os.PathLike[str] = "sopi-demo",
    *,
    fs: float = 10_000.0,
    duration: float = 4.0,
    seed: int = 0,
    plots: bool = True,
    progress: Callable[[str], None] = print,
    stage: str = "piezo",
    compare_models: bool = True,
) -> DemoResult:
    """Run the pipeline on the simulated stage preset `stage` ("piezo", "asymmetric",
    "rate-dependent"); `fs` (Hz) and `duration` (s) set the length of every record.
    The first second (a quarter of the record when shorter) is the start-up transient
    and is left out of every error."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = DemoResult(out, stage)
    actuator = SimulatedActuator.preset(stage, seed=seed)
    t = np.arange(0.0, duration, 1.0 / fs)
    warmup = int(min(1.0, duration / 4) * fs)
    desired = {name: f(t) for name, f in paper.SIGNALS.items()}
    names = list(desired)

    def score(y: np.ndarray, s: np.ndarray) -> tuple[float, float, float]:
        e_y, e_s = y[warmup:] - OFFSET, s[warmup:]
        return (peak_error(e_y, e_s), peak_percent_error(e_y, e_s), norm_percent_error(e_y, e_s))

    # 1. Excite the stage (commands at 1 um/V, so v = desired displacement).
    progress(f"[1/5] exciting the simulated stage: 3 signals, {len(t)} samples at {fs:g} Hz")
    measured = {n: actuator.measure(OFFSET + s, fs) for n, s in desired.items()}
    rows = []
    for n in names:
        um, pct, _ = score(measured[n], desired[n])
        result.uncompensated[n] = pct
        paper_pct, paper_um = paper.TABLE_3_1[n]
        rows.append([n, f"{pct:.2f}", f"{um:.2f}", f"{paper_pct:.2f}", f"{paper_um:.2f}"])
    result.tables["Table 3.1: uncompensated stage"] = _table(
        ["input", "peak error %", "peak error um", "paper %", "paper um"], rows
    )

    # 2. Identify on the complex harmonic input, validate on all three.
    progress("[2/5] identifying POPI models on the complex harmonic input")
    train = names[2]
    v_train = OFFSET + desired[train]
    with warnings.catch_warnings():
        # --quick's 2 s hold 1.5 cycles past the warmup, as asked: not the user's record
        warnings.filterwarnings("ignore", "the input turns", IdentificationWarning)
        fits: dict[str, Fit] = {
            "exponential, n = 10 (paper)": fit_play(
                v_train, measured[train], n=10, family="exponential", warmup=warmup
            ),
            "free, n = 20 (sopi)": fit_play(v_train, measured[train], n=20, warmup=warmup),
        }
    rows = []
    for label, fit in fits.items():
        for n in names:
            y = measured[n]
            p = fit.predict(OFFSET + desired[n])
            e_p, e_y = p[warmup:] - fit.output_offset, y[warmup:] - fit.output_offset
            rows.append(
                [
                    label,
                    n,
                    f"{peak_error(e_p, e_y):.3f}",
                    f"{peak_percent_error(e_p, e_y):.2f}",
                    f"{norm_percent_error(e_p, e_y):.2f}",
                ]
            )
    result.tables["Table 3.4: model validation"] = _table(
        ["model", "input", "max error um", "peak error %", "norm error %"], rows
    )

    # 3. Compensators.
    progress("[3/5] building compensators: fitted SOPI (4.4), relation SOPI (4.9), exact inverse")
    plant = fits["exponential, n = 10 (paper)"]
    free = fits["free, n = 20 (sopi)"]
    excitation = desired[train]
    comps: dict[str, tuple[Fit, StopModel]] = {
        "fitted SOPI (4.4)": (plant, fit_compensator(plant.model, excitation, n=10).model),
        "relation SOPI (4.9)": (
            plant,
            relations(paper.popi(), paper.sopi_table_4_1()).apply(plant.model),
        ),
        "exact inverse (paper model)": (plant, plant.model.compensator()),
        "exact inverse (free model)": (free, free.model.compensator()),
    }

    # 4. Drive the stage through each compensator in open loop.
    progress("[4/5] driving the stage through each compensator")
    runs: dict[str, dict[str, np.ndarray]] = {}
    rows = []
    for label, (fit, comp) in comps.items():
        runs[label] = {}
        cells = [label]
        result.compensated[label] = {}
        for n in names:
            y_d = OFFSET + desired[n]
            command = fit.input_offset + comp(y_d - fit.output_offset)
            y = actuator.measure(command, fs)
            runs[label][n] = y
            um, pct, _ = score(y, desired[n])
            result.compensated[label][n] = pct
            cells.append(f"{um:.2f} ({pct:.2f} %)")
        rows.append(cells)
    rows.insert(
        0,
        ["none"]
        + [
            f"{score(measured[n], desired[n])[0]:.2f} ({result.uncompensated[n]:.2f} %)"
            for n in names
        ],
    )
    rows.append(
        ["paper, experiment (SOPI)"]
        + [
            f"{paper.TABLE_4_3_EXPERIMENT[n][0]:.2f} ({paper.TABLE_4_3_EXPERIMENT[n][1]:.2f} %)"
            for n in names
        ]
    )
    result.tables["Table 4.3: peak error with compensation, um (%)"] = _table(
        ["compensator"] + names, rows
    )
    if compare_models:
        from .select import compare

        progress(
            "      comparing model families (sopi compare): train on the complex input, "
            "validate on 40 sin(2 pi t)"
        )
        holdout = names[0]
        comparison = compare(
            v_train,
            measured[train],
            holdout=(OFFSET + desired[holdout], measured[holdout]),
            warmup=warmup,
            fs=fs,
        )
        result.tables[f"Model comparison (sopi compare), best: {comparison.best}"] = (
            comparison.table(speed=False)
        )

    # 5. Figures and report.
    if plots:
        progress("[5/5] writing figures and the report")
        result.figures = _figures(out, t, warmup, desired, measured, runs, fits, comps)
    result.report = _report(out, result, fs, len(t), warmup)
    progress(f"done: report {result.report}" + (f", figures in {out}" if plots else ""))
    return result


def _figures(out, t, warmup, desired, measured, runs, fits, comps) -> list[Path]:
    from . import plot

    names = list(desired)
    k = slice(warmup, None)
    best = "exact inverse (free model)"
    panels = []
    for n in names:
        y_d = OFFSET + desired[n][k]
        panels.append(
            (
                n,
                [
                    ("uncompensated", y_d, measured[n][k]),
                    ("fitted SOPI", y_d, runs["fitted SOPI (4.4)"][n][k]),
                    (best, y_d, runs[best][n][k]),
                ],
            )
        )
    paths = [
        out / "loops.png",
        out / "errors.png",
        out / "densities.png",
        out / "identification.png",
    ]
    plot.loops(panels, paths[0], xlabel="desired displacement (um)")
    err_panels = []
    for n in names:
        scale = np.max(np.abs(desired[n][k]))
        curves = [("uncompensated", 100 * (measured[n][k] - OFFSET - desired[n][k]) / scale)]
        for label in ("fitted SOPI (4.4)", best):
            curves.append((label, 100 * (runs[label][n][k] - OFFSET - desired[n][k]) / scale))
        err_panels.append((n, t[k], curves))
    plot.errors(err_panels, paths[1])
    plot.densities(
        [("plant (exponential fit)", fits["exponential, n = 10 (paper)"].model)]
        + [(label, comp) for label, (_, comp) in comps.items() if "free" not in label],
        paths[2],
    )
    train = names[2]
    fit = fits["free, n = 20 (sopi)"]
    plot.measurement(
        OFFSET + desired[train], measured[train], fit.predict(OFFSET + desired[train]), paths[3], t
    )
    return paths


def _report(out: Path, result: DemoResult, fs: float, samples: int, warmup: int) -> Path:
    lines = [
        "# sopi demo: hysteresis compensation of a simulated piezo stage",
        "",
        f"Simulated stage (`sopi.SimulatedActuator.preset({result.stage!r})`, Bouc-Wen "
        f"hysteresis, 2.9 kHz resonance, 3 nm sensor noise), {samples} samples at {fs:g} Hz "
        f"per signal around a {OFFSET:g} V "
        f"offset; the first {warmup} samples (start-up transient) are left out of every "
        "error. Errors are in um and in % of the signal's amplitude, as in the dissertation.",
        "",
    ]
    for title, table in result.tables.items():
        lines += [f"## {title}", "", table, ""]
    lines += [
        "The relation-based SOPI applies the paper's relations (4.7, 4.8), found for the "
        "Table 3.2 plant, to the plant identified here. They encode that plant's linear "
        "term and density, so on another plant they need not hold: compare its row with "
        "the fitted SOPI, which solves (4.4) for this plant, and with the exact inverse, "
        "which needs no fit at all.",
        "",
    ]
    for fig in result.figures:
        lines += [f"![{fig.stem}]({fig.name})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
