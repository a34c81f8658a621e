"""The dissertation's printed tables, copied from the seed text for the tests (kept apart
from sopi.paper on purpose, so that a typo in the library's copy is caught)."""

# Table 3.3: play operator thresholds r_j and densities p(r_j), as printed
TABLE_3_3_R = [
    3.5475,
    7.0950,
    10.6425,
    14.1900,
    17.7375,
    21.2850,
    24.8325,
    28.3800,
    31.9275,
    35.4750,
]
TABLE_3_3_P = [0.0860, 0.0762, 0.0674, 0.0597, 0.0529, 0.0468, 0.0414, 0.0367, 0.0325, 0.0287]

# Table 4.2: stop operator thresholds s_j and densities g(s_j), as printed
TABLE_4_2_S = [
    9.8722,
    19.7444,
    29.6166,
    39.4888,
    49.3610,
    59.2332,
    69.1054,
    78.9776,
    88.8498,
    98.7220,
]
TABLE_4_2_G = [0.1590, 0.1502, 0.1419, 0.1340, 0.1266, 0.1196, 0.1130, 0.1067, 0.1008, 0.0952]
