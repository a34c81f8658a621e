"""The dissertation's printed tables and chapter 4 simulation results."""

import numpy as np
import pytest
from paper_tables import TABLE_3_3_P, TABLE_3_3_R, TABLE_4_2_G, TABLE_4_2_S
from reference import exponential_ref, popi_ref, shoelace_area, sopi_ref

import sopi

# Table 3.2 (POPI) and Table 4.1 (SOPI) parameters
SIGMA_R, ALPHA_1, BETA_1, Q = 3.548, 0.097, 0.034, 0.650
SIGMA_S, ALPHA_2, BETA_2 = 9.8722, 0.1683, 0.0058

# The printed densities were computed from unrounded alpha, beta: they differ from the
# rounded parameters' values by up to 3.4e-4 (Table 3.3, j = 10) and 2.8e-4 (Table 4.2).
PRINTED_DENSITY_TOL = 4e-4


def chapter4_input():
    t = np.arange(0.0, 2.0, 0.001)
    return 40 * np.sin(2 * np.pi * t)


def table_3_2_plant():
    return sopi.PlayModel.exponential(SIGMA_R, ALPHA_1, BETA_1, Q, 10)


def table_4_1_compensator():
    return sopi.StopModel.exponential(SIGMA_S, ALPHA_2, BETA_2, 10)


def test_table_3_3():
    m = sopi.PlayModel.exponential(3.5475, 0.097, 0.034, 0.65, 10)
    assert m.n == 10
    assert m.q == 0.65
    np.testing.assert_allclose(m.thresholds, TABLE_3_3_R, rtol=0, atol=1e-10)
    np.testing.assert_allclose(m.weights, TABLE_3_3_P, rtol=0, atol=PRINTED_DENSITY_TOL)
    # the density decreases with the threshold (Figure 3.5 b)
    assert np.all(np.diff(m.weights) < 0)


def test_table_4_2():
    m = sopi.StopModel.exponential(9.8722, 0.1683, 0.0058, 10)
    assert m.n == 10
    assert m.q == 0.0
    np.testing.assert_allclose(m.thresholds, TABLE_4_2_S, rtol=0, atol=1e-10)
    np.testing.assert_allclose(m.weights, TABLE_4_2_G, rtol=0, atol=PRINTED_DENSITY_TOL)
    assert np.all(np.diff(m.weights) < 0)


def test_table_4_4_threshold_ratio():
    # (4.6), (4.7): s_j = (sigma_s / sigma_r) r_j = 2.782 r_j
    plant = table_3_2_plant()
    comp = table_4_1_compensator()
    ratio = comp.thresholds / plant.thresholds
    np.testing.assert_allclose(ratio, 2.782, atol=1e-3)


def test_chapter4_popi_matches_reference():
    v = chapter4_input()
    r, p = exponential_ref(SIGMA_R, ALPHA_1, BETA_1, 10)
    np.testing.assert_allclose(table_3_2_plant()(v), popi_ref(v, r, p, Q), rtol=0, atol=1e-11)
    s, g = exponential_ref(SIGMA_S, ALPHA_2, BETA_2, 10)
    np.testing.assert_allclose(table_4_1_compensator()(v), sopi_ref(v, s, g), rtol=0, atol=1e-9)


def test_chapter4_sopi_compensation_error():
    # Table 4.3, simulation, 40 sin(2 pi t): 0.90 um (2.26 %)
    v = chapter4_input()
    out = sopi.series(table_4_1_compensator(), table_3_2_plant())(v)
    err = sopi.metrics.peak_percent_error(out, v)
    assert 1.5 < err < 3.0
    # Table 3.1: without the compensator the plant is about 14.65 % off
    assert 12.0 < sopi.metrics.peak_percent_error(table_3_2_plant()(v), v) < 17.0
    # independently from the reference: 2.11 %
    r, p = exponential_ref(SIGMA_R, ALPHA_1, BETA_1, 10)
    s, g = exponential_ref(SIGMA_S, ALPHA_2, BETA_2, 10)
    ref_out = popi_ref(sopi_ref(v, s, g), r, p, Q)
    assert err == pytest.approx(100 * np.max(np.abs(ref_out - v)) / 40.0, rel=1e-6)
    # the peak error in um is of the order of the paper's 0.90
    assert 0.6 < sopi.metrics.peak_error(out, v) < 1.2


def test_chapter4_exact_compensator():
    v = chapter4_input()
    plant = table_3_2_plant()
    out = sopi.series(plant.compensator(), plant)(v)
    assert sopi.metrics.peak_percent_error(out, v) < 1e-9
    out = sopi.series(plant.inverse(), plant)(v)
    assert sopi.metrics.peak_percent_error(out, v) < 1e-9


def test_chapter4_sopi_close_to_inverse():
    # Figure 4.14: the SOPI and the inverse outputs differ by a few percent of the peak output
    v = chapter4_input()
    inv_out = table_3_2_plant().inverse()(v)
    sopi_out = table_4_1_compensator()(v)
    err = sopi.metrics.peak_percent_error(sopi_out, inv_out)
    assert 1.0 < err < 6.0  # reference: 3.08 %, "in the order of 3%"


def test_orientation_popi_counterclockwise_sopi_clockwise():
    v = chapter4_input()
    y_popi = table_3_2_plant()(v)
    y_sopi = table_4_1_compensator()(v)
    # own shoelace computation, over the second (steady) period and over the whole record
    second = slice(1000, 2000)
    assert shoelace_area(v[second], y_popi[second]) > 0
    assert shoelace_area(v[second], y_sopi[second]) < 0
    assert shoelace_area(v, y_popi) > 0
    assert shoelace_area(v, y_sopi) < 0
    assert sopi.metrics.loop_orientation(v, y_popi) == "counterclockwise"
    assert sopi.metrics.loop_orientation(v, y_sopi) == "clockwise"
    assert sopi.metrics.loop_orientation(v[second], y_popi[second]) == "counterclockwise"
    assert sopi.metrics.loop_orientation(v[second], y_sopi[second]) == "clockwise"


def test_chapter4_compensation_of_the_other_inputs():
    # section 4.3.2: the SOPI compensator mitigates the hysteresis for every input considered
    plant, comp = table_3_2_plant(), table_4_1_compensator()
    inputs = [
        lambda t: 40 * np.sin(10 * np.pi * t),
        lambda t: 15 * np.sin(np.pi * t) + 25 * np.sin(2 * np.pi * t),
        lambda t: 5 * np.sin(np.pi * t) + 35 * np.sin(2 * np.pi * t),
        lambda t: 20 * np.sin(np.pi * t) + 20 * np.sin(4 * np.pi * t),
    ]
    for make in inputs:
        t = np.arange(0.0, 4.0, 0.0005)
        v = make(t)
        without = sopi.metrics.peak_percent_error(plant(v), v)
        with_comp = sopi.metrics.peak_percent_error(sopi.series(comp, plant)(v), v)
        assert 12.0 < without < 17.0  # Table 3.1: 14.65-16.18 % measured without compensation
        assert with_comp < 6.0  # reference: 2.1-4.8 %
        assert with_comp < without / 2
