"""sopi.metrics against small hand-computed examples."""

import math

import numpy as np
import pytest

from sopi import metrics


def test_peak_error():
    assert metrics.peak_error([1.0, 2.0, 3.0], [1.0, 2.5, 2.0]) == pytest.approx(1.0, abs=1e-15)
    assert metrics.peak_error([0.0, -4.0], [0.0, 0.0]) == pytest.approx(4.0, abs=1e-15)
    assert metrics.peak_error(np.array([2.0, 2.0]), np.array([2.0, 2.0])) == 0.0


def test_peak_percent_error():
    # 100 * max|y - ref| / max|ref| = 100 * 1 / 4
    assert metrics.peak_percent_error([1.0, 2.0, 3.0], [1.0, 2.0, 4.0]) == pytest.approx(
        25.0, rel=1e-14
    )
    # max |ref| uses the absolute value: 100 * 0.5 / 10
    assert metrics.peak_percent_error([0.0, -9.5, 1.0], [0.0, -10.0, 1.0]) == pytest.approx(
        5.0, rel=1e-14
    )
    # argument order matters: the reference is the second argument
    assert metrics.peak_percent_error([1.0, 2.0, 4.0], [1.0, 2.0, 3.0]) == pytest.approx(
        100 / 3, rel=1e-14
    )


def test_norm_percent_error():
    # 100 * ||y - ref|| / ||ref|| = 100 * 1 / sqrt(1 + 4 + 16)
    got = metrics.norm_percent_error([1.0, 2.0, 3.0], [1.0, 2.0, 4.0])
    assert got == pytest.approx(100 / math.sqrt(21), rel=1e-14)
    # 100 * sqrt(3^2 + 4^2) / sqrt(6^2 + 8^2) = 50
    assert metrics.norm_percent_error([3.0, 4.0], [6.0, 8.0]) == pytest.approx(50.0, rel=1e-14)


def test_norm_percent_error_at_any_scale():
    # squares of 1e160 overflow, of 1e-160 underflow: the percent error must not care
    want = 100 / math.sqrt(21)
    for scale in (1e-300, 1e-170, 1e-160, 1.0, 1e160, 1e300):
        y, ref = np.array([1.0, 2.0, 3.0]) * scale, np.array([1.0, 2.0, 4.0]) * scale
        assert metrics.norm_percent_error(y, ref) == pytest.approx(want, rel=1e-13), scale
    # a difference beyond the float range (both finite): 200 %, not inf or nan
    big = 1.5e308
    assert metrics.norm_percent_error([big, -big], [-big, big]) == pytest.approx(200.0)
    assert metrics.norm_percent_error([1e200], [1.0]) == pytest.approx(1e202)
    # the peak error alike (it gave inf; found by audit)
    assert metrics.peak_percent_error([big, -big], [-big, big]) == 200.0
    assert metrics.peak_percent_error([1e308], [-1e308]) == 200.0


def test_metrics_accept_lists_and_arrays_alike():
    y = [0.5, 1.5, -2.0, 3.0]
    ref = [0.0, 2.0, -1.0, 4.0]
    for f in (metrics.peak_error, metrics.peak_percent_error, metrics.norm_percent_error):
        assert f(np.array(y), np.array(ref)) == pytest.approx(f(y, ref), rel=1e-15)
        assert isinstance(float(f(y, ref)), float)


def test_metrics_of_identical_signals_are_zero():
    v = np.sin(np.linspace(0, 6, 100))
    assert metrics.peak_error(v, v) == 0.0
    assert metrics.peak_percent_error(v, v) == 0.0
    assert metrics.norm_percent_error(v, v) == 0.0


def test_loop_orientation_of_a_square():
    # (0,0) -> (1,0) -> (1,1) -> (0,1): counterclockwise in the (v, y) plane
    v = [0.0, 1.0, 1.0, 0.0]
    y = [0.0, 0.0, 1.0, 1.0]
    assert metrics.loop_orientation(v, y) == "counterclockwise"
    assert metrics.loop_orientation(v[::-1], y[::-1]) == "clockwise"
    # mirroring y flips the sense
    assert metrics.loop_orientation(v, [-x for x in y]) == "clockwise"


def test_loop_orientation_of_ellipses():
    t = np.linspace(0.0, 4 * np.pi, 801)
    v = 3 * np.cos(t)
    assert metrics.loop_orientation(v, 2 * np.sin(t)) == "counterclockwise"
    assert metrics.loop_orientation(v, -2 * np.sin(t)) == "clockwise"
    # a lagging output (like the play model) runs counterclockwise, a leading one clockwise
    x = np.sin(t)
    assert metrics.loop_orientation(x, np.sin(t - 0.3)) == "counterclockwise"
    assert metrics.loop_orientation(x, np.sin(t + 0.3)) == "clockwise"


def test_loop_orientation_uses_enclosed_area_sign():
    # a figure eight whose counterclockwise lobe is larger: net area > 0
    t = np.linspace(0.0, 2 * np.pi, 2001)
    v = np.sin(t)
    y = np.sin(2 * t) * np.where(np.sin(t) > 0, 2.0, 1.0)
    area = 0.5 * np.sum(v * np.roll(y, -1) - np.roll(v, -1) * y)
    expected = "counterclockwise" if area > 0 else "clockwise"
    assert metrics.loop_orientation(v, y) == expected
    assert metrics.loop_orientation(v, -y) != expected


def test_loop_area_at_any_scale():
    # a counterclockwise unit square: area 1, times the scales of v and y
    v = np.array([0.0, 1.0, 1.0, 0.0])
    y = np.array([0.0, 0.0, 1.0, 1.0])
    for sv, sy in ((1.0, 1.0), (1e150, 1e150), (1e-160, 1e-140), (1e300, 1.0)):
        assert metrics.loop_area(v * sv + 5 * sv, y * sy) == pytest.approx(sv * sy, rel=1e-12)
        assert metrics.loop_orientation(v * sv, y * sy) == "counterclockwise"
