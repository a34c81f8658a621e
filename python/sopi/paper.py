"""The dissertation's printed numbers, for `sopi reproduce`, the demo and the tests.

Al Janaideh, "A Stop Operator-Based Prandtl-Ishlinskii Model for Compensation of Smart
Actuator Hysteresis Effects". Values are as printed, including their rounding.
"""

from __future__ import annotations

import numpy as np

from .models import PlayModel, StopModel

#: Table 3.2: the POPI identified on the P-753.31C stage.
TABLE_3_2 = {"sigma": 3.548, "alpha": 0.097, "beta": 0.034, "q": 0.650, "n": 10}

#: Table 3.3: its thresholds r_j and densities p(r_j) (printed with sigma = 3.5475).
TABLE_3_3_R = 3.5475 * np.arange(1, 11)
TABLE_3_3_P = np.array(
    [0.0860, 0.0762, 0.0674, 0.0597, 0.0529, 0.0468, 0.0414, 0.0367, 0.0325, 0.0287]
)

#: Table 4.1: the SOPI compensator fitted by (4.4) to the Table 3.2 POPI.
TABLE_4_1 = {"sigma": 9.8722, "alpha": 0.1683, "beta": 0.0058, "n": 10}

#: Table 4.2: its thresholds s_j and densities g(s_j).
TABLE_4_2_S = np.array(
    [9.8722, 19.7444, 29.6166, 39.4888, 49.3610, 59.2332, 69.1054, 78.9776, 88.8498, 98.7220]
)
TABLE_4_2_G = np.array(
    [0.1590, 0.1502, 0.1419, 0.1340, 0.1266, 0.1196, 0.1130, 0.1067, 0.1008, 0.0952]
)

#: Relations (4.7, 4.8): threshold ratio and the quadratic of g against p.
RATIO_4_7 = 2.782
QUADRATIC_4_8 = (-5.458, 1.728, 0.05)

#: Table 4.4: the relation-based SOPI (4.9), columns s-bar and g-bar.
TABLE_4_4_S = np.array(
    [9.8727, 19.7454, 29.6181, 39.4908, 49.3635, 59.2362, 69.1088, 78.9815, 88.8542, 98.7269]
)
TABLE_4_4_G = np.array(
    [0.1582, 0.1500, 0.1417, 0.1337, 0.1261, 0.1189, 0.1122, 0.1061, 0.1004, 0.0951]
)

#: The Chapter 3 excitations (V), as functions of t (s).
SIGNALS = {
    "40 sin(2 pi t)": lambda t: 40.0 * np.sin(2 * np.pi * t),
    "40 sin(10 pi t)": lambda t: 40.0 * np.sin(10 * np.pi * t),
    "5 sin(pi t) + 35 sin(2 pi t)": lambda t: (
        5.0 * np.sin(np.pi * t) + 35.0 * np.sin(2 * np.pi * t)
    ),
}

#: Table 3.1: peak error of the uncompensated stage, % and um.
TABLE_3_1 = {
    "40 sin(2 pi t)": (14.65, 5.86),
    "40 sin(10 pi t)": (15.44, 6.17),
    "5 sin(pi t) + 35 sin(2 pi t)": (16.18, 6.47),
}

#: Table 3.4: POPI model error on the stage: (max um, peak %, norm %).
TABLE_3_4 = {
    "40 sin(2 pi t)": (1.44, 3.60, 2.35),
    "40 sin(10 pi t)": (1.40, 3.51, 2.86),
    "5 sin(pi t) + 35 sin(2 pi t)": (1.96, 4.90, 3.43),
}

#: Table 4.3: peak error with the SOPI compensator, (um, %): experiment and simulation.
TABLE_4_3_EXPERIMENT = {
    "40 sin(2 pi t)": (2.05, 5.12),
    "40 sin(10 pi t)": (1.57, 3.94),
    "5 sin(pi t) + 35 sin(2 pi t)": (2.68, 6.7),
}
TABLE_4_3_SIMULATION = {
    "40 sin(2 pi t)": (0.90, 2.26),
    "40 sin(10 pi t)": (0.90, 2.26),
    "5 sin(pi t) + 35 sin(2 pi t)": (1.18, 2.95),
}

#: Figure 4.14: peak difference between the SOPI and the exact inverse, % of peak output.
FIGURE_4_14_PEAK_PERCENT = 3.0


def popi() -> PlayModel:
    """The Table 3.2 POPI."""
    t = TABLE_3_2
    return PlayModel.exponential(t["sigma"], t["alpha"], t["beta"], q=t["q"], n=int(t["n"]))


def sopi_table_4_1() -> StopModel:
    """The Table 4.1 SOPI."""
    t = TABLE_4_1
    return StopModel.exponential(t["sigma"], t["alpha"], t["beta"], n=int(t["n"]))
