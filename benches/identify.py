"""Identification speed: `python benches/identify.py [samples] [n]`.

Times the operator matrix (Rust) and the constrained free fit (scipy on the Gram
matrix) on a kHz-rate record of many periods, as a real stage measurement would be.
"""

import sys
import time

import numpy as np

import sopi


def best_of(f, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    samples = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 20
    plant = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    t = np.arange(samples) / 10_000.0  # 10 kHz
    v = 50 + 5 * np.sin(np.pi * t) + 35 * np.sin(2 * np.pi * t)
    rng = np.random.default_rng(0)
    y = 3 + plant(v - 50) + 0.005 * rng.standard_normal(samples)
    grid = sopi.PlayModel(np.linspace(1, 35, n), np.zeros(n))
    t_ops, _ = best_of(lambda: grid.operators(v - 50))
    t_free, fit = best_of(lambda: sopi.fit_play(v, y, n=n))
    t_exp, fit_e = best_of(
        lambda: sopi.fit_play(v[:20_000], y[:20_000], n=10, family="exponential")
    )
    print(f"{samples} samples, n = {n}")
    print(f"operator matrix      {t_ops * 1e3:8.1f} ms")
    print(f"fit_play free        {t_free * 1e3:8.1f} ms   {fit}")
    print(f"fit_play exponential {t_exp * 1e3:8.1f} ms   (20000 samples, n = 10) {fit_e}")


if __name__ == "__main__":
    main()
