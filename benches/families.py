"""Every model family against the play model, side by side in one run.

    python benches/families.py [--quick] [--markdown] [--long]

Each family is fitted with `sopi.fit` to 20 000 samples of a Bouc-Wen plant (timed: the
fit), then its model, its compensator, `Stream.step` from Python and the series
compensator + model run on the same noisy 400 000-sample command (a multi-tone wave plus
white noise of 0.2 % of its range), in turns, so the ratios see the same machine state.
The play model (n = 10) is the reference row. `--long` also times the linear-in-weights
fits on 10^6 samples (the best of two; not the creep rows, whose fits alternate).
Absolute numbers on a shared machine vary; the ratios to the play model are what to read.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import warnings

import numpy as np

import sopi

FS = 10_000.0

#: label, family, fit options; rate-dependent and creep get fs.
FAMILIES = (
    ("play (PI), n = 10", "play", {"n": 10}),
    ("generalized PI, n = 10", "generalized", {"n": 10}),
    ("modified PI, n = 10", "modified", {"n": 10}),
    ("rate-dependent PI, n = 10", "rate-dependent", {"n": 10}),
    ("rate-dependent PI, n = 10, gain x fs = 0.02", "rate-dependent", {"n": 10}),
    ("Bouc-Wen", "bouc-wen", {}),
    ("Preisach, 40 levels", "preisach", {"levels": 40}),
    ("KP, 20 levels", "kp", {"levels": 20}),
    ("play + 3 creep lags (output), n = 10", "play", {"n": 10, "creep": 3}),
    ("Preisach, 40 levels + 3 creep lags", "preisach", {"levels": 40, "creep": 3}),
)
#: The linear-in-weights families, timed on 10^6 samples with `--long` (the modified and
#: rate-dependent fits with their dead zones and gain searched as well, not given).
LINEAR = ("play", "modified", "rate-dependent", "preisach", "kp")
#: Rows that time the fitted model with a rate gain set afterwards (gain x fs): the plant
#: is rate independent, so the fit's own gain is 0 and its compensator skips the rate terms.
GAINED = {"rate-dependent PI, n = 10, gain x fs = 0.02": 0.02}


def wave(samples: int, seed: int, noise: float = 0.002) -> np.ndarray:
    """A multi-tone command between about -40 and 40 with white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(samples) / FS
    v = (
        25 * np.sin(2 * np.pi * 3 * t)
        + 10 * np.sin(2 * np.pi * 17 * t + 1)
        + 5 * np.sin(2 * np.pi * 0.7 * t)
    )
    return v + noise * 80 * rng.standard_normal(samples)


def best(f, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def step_time(model, x: np.ndarray, repeats: int = 3) -> float:
    """Seconds per `Stream.step` over the samples `x`, the best of `repeats` passes (one
    pass is 50 000 steps: a neighbour's burst on the shared machine can double it)."""
    xs = x.tolist()
    times = []
    for _ in range(repeats):
        step = model.stream().step
        t0 = time.perf_counter()
        for value in xs:
            step(value)
        times.append((time.perf_counter() - t0) / len(xs))
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short inputs, one repeat (CI smoke)")
    ap.add_argument("--markdown", action="store_true", help="print a Markdown table")
    ap.add_argument("--long", action="store_true", help="also fit 10^6 samples (linear fits)")
    args = ap.parse_args()
    # a hint about the record is not a timing
    warnings.simplefilter("ignore", sopi.IdentificationWarning)
    samples, repeats, train = (20_000, 1, 4_000) if args.quick else (400_000, 5, 20_000)

    plant = sopi.BoucWenModel(1.0, 0.35, 0.02, 0.006)
    v_train = wave(train, 1, noise=0.0)
    y_train = plant(v_train)
    held = int(0.2 * FS)
    v_hold = np.concatenate([np.repeat([0.0, 30.0, -20.0, 35.0, -35.0], held), v_train])
    y_hold = plant(v_hold)
    v = wave(samples, 2)
    steps = v[: min(50_000, samples)]

    rows = []
    for label, family, options in FAMILIES:
        extra = {"fs": FS} if family == "rate-dependent" or "creep" in options else {}
        # creep needs holds to be told from hysteresis: the creep rows train on steps,
        # each held 0.2 s, then the same wave
        v_fit, y_fit = (v_hold, y_hold) if "creep" in options else (v_train, y_train)
        t0 = time.perf_counter()
        fit = sopi.fit(v_fit, y_fit, model=family, **extra, **options)
        t_fit = time.perf_counter() - t0
        model = fit.model
        u = v - fit.input_offset
        y_target = fit.predict(v) - fit.output_offset
        if label in GAINED:
            gain = GAINED[label] / FS
            model = sopi.RateDependentPlayModel(
                model.thresholds, model.weights, q=model.q, rate_gain=gain, fs=FS
            )
            assert fit.lag == 0
            y_target = model(u)
            t_fit = None
        comp = model.compensator()
        pair = sopi.series(comp, model)
        times = {"model": [], "compensator": [], "series": []}
        for _ in range(repeats):  # in turns: the three see the same machine state
            times["model"].append(best(lambda m=model, x=u: m(x), 1))
            times["compensator"].append(best(lambda m=comp, x=y_target: m(x), 1))
            times["series"].append(best(lambda m=pair, x=y_target: m(x), 1))
        err = float(np.max(np.abs(pair(y_target) - y_target)))
        t_long = None
        if args.long and family in LINEAR and label not in GAINED and "creep" not in options:
            v_long = wave(1_000_000, 3, noise=0.0)
            y_long = plant(v_long)
            # the best of two: a process's first fit of that size pays one-time costs
            # (up to 2 s more for the play fit here)
            kw = {"model": family, **extra, **options}
            t_long = best(lambda v=v_long, y=y_long, kw=kw: sopi.fit(v, y, **kw), 2)
        rows.append(
            (
                label,
                samples / min(times["model"]) / 1e6,
                samples / min(times["compensator"]) / 1e6,
                min(times["series"]) / min(times["model"]),
                step_time(model, steps) * 1e6,
                step_time(pair, steps) * 1e6,
                t_fit,
                t_long,
                err,
                getattr(comp, "accuracy", 0.0),
            )
        )

    head = (
        "family",
        "model Ms/s",
        "compensator Ms/s",
        "series / model",
        "step us",
        "series step us",
        f"fit {train} s",
        "fit 1e6 s",
        "max |m(c(y)) - y|",
        "stated accuracy",
    )
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    print(f"# {samples} samples, noisy multi-tone command; {machine}; sopi {sopi.__version__}")
    if args.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
    else:
        print("  ".join(f"{h:>14}" for h in head))
    for r in rows:
        cells = [
            r[0],
            f"{r[1]:.1f}",
            f"{r[2]:.2f}",
            f"{r[3]:.2f}",
            f"{r[4]:.3f}",
            f"{r[5]:.3f}",
            "-" if r[6] is None else f"{r[6]:.2f}",
            "-" if r[7] is None else f"{r[7]:.2f}",
            f"{r[8]:.2g}",
            f"{r[9]:.2g}",
        ]
        if args.markdown:
            print("| " + " | ".join(cells) + " |")
        else:
            print("  ".join(f"{c:>14}" for c in cells))


if __name__ == "__main__":
    main()
