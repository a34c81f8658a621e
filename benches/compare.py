"""sopi against what a user would write instead, side by side in one run.

    python benches/compare.py [--quick] [--yardstick PATH] [--markdown] [--input KIND]

Yardsticks (benches/yardsticks.py): a per-sample numpy loop and a numba-jitted scalar
loop (skipped when numba is not installed); plus sopi's own portable Rust kernel without
run-time AVX2 dispatch or the memory stack, in a build with the binding's `bench`
feature (`pip install . --config-settings=build-args="--features bench"`; "n/a"
otherwise). Every path runs the same POPI
y = q v + sum p_j F_{r_j}[v] on the same input from the zero state, the outputs are
checked equal (to 1e-12 relative), and one table of samples/s and ratios is printed.
Absolute numbers on shared machines are noisy; the ratios are what to read.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import sopi
from sopi import _core


def load_yardstick(path: Path):
    """(popi_numpy, popi_numba or None) from a yardstick file (default: yardsticks.py)."""
    if not path.is_file():
        raise SystemExit(f"no yardstick file at {path}")
    spec = importlib.util.spec_from_file_location("yardstick", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.popi_numpy, getattr(module, "popi_numba", None)


def best_time(f, budget: float, min_repeat: int = 3) -> float:
    """The best of several runs (at least `min_repeat`, up to `budget` seconds)."""
    best, spent, k = float("inf"), 0.0, 0
    while k < min_repeat or (spent < budget and k < 50):
        t0 = time.perf_counter()
        f()
        dt = time.perf_counter() - t0
        best, spent, k = min(best, dt), spent + dt, k + 1
    return best


def signal(samples: int, kind: str = "noisy") -> np.ndarray:
    """The complex harmonic of Chapter 3 at 10 kHz: with sensor noise (reversals on most
    samples), without, or white noise over the same range (the stack kernel's worst case)."""
    t = np.arange(samples) / 10_000.0
    rng = np.random.default_rng(0)
    if kind == "white":
        return rng.uniform(-40.0, 40.0, samples)
    wave = 5 * np.sin(np.pi * t) + 35 * np.sin(2 * np.pi * t)
    return wave if kind == "smooth" else wave + rng.normal(0, 0.05, samples)


def plant(n: int) -> sopi.PlayModel:
    # thresholds spread over the signal's reach, density decaying as in (3.1)
    return sopi.PlayModel.exponential(40.0 / n, 0.97 / n, 0.034, 0.65, n)


def measure(n, v, samples, numpy_samples, budget, popi_numpy, popi_numba):
    """One row of the table: rates of every path at n operators, and series ratios."""
    m = plant(n)
    r, p, q = np.array(m.thresholds), np.array(m.weights), m.q
    # the slow paths get a shorter prefix of the same input; rates are per sample
    vs = v if n <= 1000 else v[: samples // 5]
    vn = v[: max(numpy_samples // max(n // 100, 1), 200)]
    y = m(vs)
    scale = 1.0 + np.abs(p).sum() * np.max(np.abs(v)) + q * np.max(np.abs(v))
    checks = {"numpy": popi_numpy(vn, r, p, q) - y[: len(vn)]}
    rate = {
        "sopi": len(vs) / best_time(lambda: m(vs), budget),
        "numpy": len(vn) / best_time(lambda: popi_numpy(vn, r, p, q), budget, 1),
    }
    portable = getattr(_core, "simulate_portable", None)  # only in a `bench` build
    if portable is not None:
        checks["portable"] = portable(r, p, q, vs) - y
        rate["portable"] = len(vs) / best_time(lambda: portable(r, p, q, vs), budget)
    if popi_numba is not None:
        popi_numba(vn[:10], r, p, q)  # compile outside the timing
        vb = vs if n <= 1000 else vs[: len(vs) // 5]
        checks["numba"] = popi_numba(vb, r, p, q) - y[: len(vb)]
        rate["numba"] = len(vb) / best_time(lambda: popi_numba(vb, r, p, q), budget)
    worst = 0.0
    for name, d in checks.items():
        err = float(np.max(np.abs(d))) / scale
        worst = max(worst, err)
        if err > 1e-12:
            print(f"n = {n}: sopi and the {name} path differ by {err:.2e} (relative)")
            return None, err
    comp = m.compensator()
    chain = sopi.series(comp, m)
    # the three timed in turns, so that a slow spell of a shared machine hits all alike
    t_model = t_comp = t_series = float("inf")
    for _ in range(5):
        t_model = min(t_model, best_time(lambda: m(vs), budget / 5))
        t_comp = min(t_comp, best_time(lambda: comp(vs), budget / 5))
        t_series = min(t_series, best_time(lambda: chain(vs), budget / 5))
    return (n, rate, t_series / t_model, t_series / t_comp), worst


def main() -> int:
    here = Path(__file__).resolve().parent
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    ap.add_argument("--yardstick", type=Path, default=here / "yardsticks.py")
    ap.add_argument("--markdown", action="store_true", help="print a Markdown table")
    ap.add_argument(
        "--input",
        choices=["noisy", "smooth", "white"],
        default="noisy",
        help="the input signal (default: the harmonic with sensor noise)",
    )
    args = ap.parse_args()

    popi_numpy, popi_numba = load_yardstick(args.yardstick)
    sizes = [10, 100] if args.quick else [10, 100, 1000, 10_000]
    samples = 20_000 if args.quick else 1_000_000
    numpy_samples = 500 if args.quick else 20_000
    budget = 0.05 if args.quick else 1.0
    v = signal(samples, args.input)
    rows = []
    worst = 0.0
    for n in sizes:
        row, err = measure(n, v, samples, numpy_samples, budget, popi_numpy, popi_numba)
        if row is None:
            return 1
        rows.append(row)
        worst = max(worst, err)

    stream = plant(10).stream()
    k = 20_000 if not args.quick else 2_000
    t_step = best_time(lambda: [stream.step(1.0) for _ in range(k)], budget) / k

    head = [
        "n",
        "sopi Ms/s",
        "sopi Mop-samples/s",
        "portable Rust",
        "numba",
        "numpy loop",
        "sopi/numba",
        "sopi/numpy",
        "series/plant",
        "series/compensator",
    ]
    lines = []
    for n, rate, s_p, s_c in rows:
        numba = rate.get("numba")
        lines.append(
            [
                f"{n}",
                f"{rate['sopi'] / 1e6:.1f}",
                f"{rate['sopi'] * n / 1e6:.0f}",
                f"{rate['portable'] / 1e6:.1f}" if "portable" in rate else "n/a",
                f"{numba / 1e6:.2f}" if numba else "n/a",
                f"{rate['numpy'] / 1e6:.3f}",
                f"{rate['sopi'] / numba:.1f}x" if numba else "n/a",
                f"{rate['sopi'] / rate['numpy']:.0f}x",
                f"{s_p:.2f}x",
                f"{s_c:.2f}x",
            ]
        )
    if args.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for line in lines:
            print("| " + " | ".join(line) + " |")
    else:
        widths = [max(len(h), *(len(line[i]) for line in lines)) for i, h in enumerate(head)]
        print("  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True)))
        for line in lines:
            print("  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True)))
    print(f"\ninput: {args.input}")
    print(f"Stream.step from Python: {t_step * 1e6:.2f} us per call (n = 10)")
    print(
        f"all paths agree to {worst:.1e} (relative); machine: {platform.machine()}, "
        f"{os.cpu_count()} cores, {platform.processor() or platform.platform()}, "
        f"Python {sys.version.split()[0]}, numba {'yes' if popi_numba else 'not installed'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
