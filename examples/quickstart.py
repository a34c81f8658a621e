"""Quick start: the dissertation's Chapter 4 case in a few lines.

The piezo stage of Chapter 3 is described by the POPI model of Table 3.2. We drive it
with v = 40 sin(2 pi t) three ways: uncompensated, through the paper's fitted SOPI
compensator (Table 4.1), and through sopi's exact compensator (the Krejci-Kuhnen inverse
in stop form), and print the peak errors as in Table 4.3.
"""

import numpy as np

import sopi
from sopi.metrics import loop_orientation, norm_percent_error, peak_percent_error

plant = sopi.PlayModel.exponential(sigma=3.548, alpha=0.097, beta=0.034, q=0.650, n=10)
paper_sopi = sopi.StopModel.exponential(sigma=9.8722, alpha=0.1683, beta=0.0058, n=10)
exact = plant.compensator()

t = np.arange(0.0, 2.0, 1e-3)
v = 40.0 * np.sin(2 * np.pi * t)  # the desired displacement, um

rows = [
    ("uncompensated stage", plant(v)),
    ("paper's SOPI (Table 4.1)", sopi.series(paper_sopi, plant)(v)),
    ("exact compensator", sopi.series(exact, plant)(v)),
]
print(f"plant: {plant.n} play operators, loops run {loop_orientation(v, plant(v))}")
print(
    f"exact compensator: {exact.n} stop operators + linear term {exact.q:.4f}, "
    f"loops run {loop_orientation(v, exact(v))}"
)
print()
print(f"{'v = 40 sin(2 pi t)':28s} {'peak error %':>14s} {'norm error %':>14s}")
for name, y in rows:
    print(f"{name:28s} {peak_percent_error(y, v):14.3g} {norm_percent_error(y, v):14.3g}")

# The same compensator, one sample at a time, as in a real-time loop.
stream = sopi.series(exact, plant).stream()
y_stream = np.array([stream.step(x) for x in v])
print()
print(f"per-sample stream agrees with the batch run: {np.array_equal(y_stream, rows[2][1])}")
