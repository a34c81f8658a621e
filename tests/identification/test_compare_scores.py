"""`sopi.compare` on real-world records: segments, per-segment detrending, a user's score,
units in the table, and figures that zoom on the scored samples."""

from __future__ import annotations

import numpy as np
import pytest
from reference import piecewise_monotone

import sopi
from sopi import plot
from sopi.select import Score

PLANT = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
PI_ONLY = (("PI", "play", {"thresholds": PLANT.thresholds}),)


def record(seed=0, n=8000):
    u = piecewise_monotone(np.random.default_rng(seed), n_samples=n, scale=40.0, start=0.0)
    return 50 + u, 7 + PLANT(u)


def test_detrending_each_segment_removes_a_wandering_sensor_zero():
    v, y = record(3)
    drift = np.repeat([0.0, 0.3, -0.2, 0.5], len(y) // 4)  # the zero jumps between blocks

    def holdout_rms(extra, **options):
        c = sopi.compare(v, y, holdout=(v, y + extra), candidates=PI_ONLY, **options)
        return c.rows[0][3].rms

    assert holdout_rms(drift) > 0.2
    assert holdout_rms(drift, segments=4, detrend="mean") < 1e-6
    assert holdout_rms(np.linspace(0, 1.0, len(y)), segments=2, detrend="linear") < 1e-6
    # training segments as (start, stop) pairs; the holdout is split into as many blocks
    quarter = len(y) // 4
    pairs = [(i * quarter, (i + 1) * quarter) for i in range(4)]
    assert holdout_rms(drift, segments=pairs, detrend="mean") < 1e-6
    # more segments than samples: refused at once (10**9 took gigabytes of edges)
    with pytest.raises(ValueError, match="segments = 1000000000 is more than"):
        sopi.compare(v, y, candidates=PI_ONLY, segments=10**9)


def test_scores_by_peak_or_a_users_function_rank_the_families():
    v, y = record(1)
    y = y + 0.01 * np.random.default_rng(2).standard_normal(len(y))
    cands = (*PI_ONLY, ("KP", "kp", {"levels": 6}))
    by_peak = sopi.compare(v, y, candidates=cands, score="peak")
    for _label, _f, s, _ in by_peak.rows:
        assert s.value == s.peak
    mine = sopi.compare(
        v, y, candidates=cands, score=lambda p, m: float(np.percentile(np.abs(p - m), 99))
    )
    values = {label: s.value for label, _, s, _ in mine.rows}
    assert mine.best == min(values, key=values.get)
    for _label, f, s, _ in mine.rows:
        assert s.value == pytest.approx(np.percentile(np.abs(f.prediction - f.target), 99))


def test_holdout_segments_and_units_in_the_table():
    v, y = record(3)
    v2, y2 = v, y  # the same excitation: the fit is exact on it
    c = sopi.compare(
        v, y, holdout=(v2, y2 + 0.4), candidates=PI_ONLY, segments=2, detrend="mean", units="nm"
    )
    assert c.rows[0][3].rms < 1e-6  # the holdout's offset is detrended away
    table = c.table()
    assert "train RMS (nm)" in table and "holdout peak (nm)" in table


def test_bad_score_options():
    v, y = record()
    with pytest.raises(ValueError, match="detrend"):
        sopi.compare(v, y, candidates=PI_ONLY, detrend="quadratic")
    with pytest.raises(ValueError, match="score"):
        sopi.compare(v, y, candidates=PI_ONLY, score="median")
    with pytest.raises(ValueError, match="not within"):
        sopi.compare(v, y, candidates=PI_ONLY, segments=[(0, 10**9)])
    with pytest.raises(TypeError, match="segments"):
        sopi.compare(v, y, candidates=PI_ONLY, segments=["a"])
    s = Score.of(np.zeros(10), np.ones(10), 0.0, 0)
    assert s.rms == 1.0 and s.value == 1.0


def test_error_figure_zooms_on_the_scored_samples():
    pytest.importorskip("matplotlib")
    t = np.arange(1000) / 1000.0
    e = 0.01 * np.sin(20 * t)
    e[:50] = 40.0  # a start-up spike
    fig = plot.errors([("record", t, [("model", e)])], None, "error (um)", scored_from=[0.1])
    lo, hi = fig.axes[0].get_ylim()
    assert -0.02 < lo < -0.009 and 0.009 < hi < 0.02
    assert fig.axes[0].get_ylabel() == "error (um)"
    fig = plot.measurement(t, e, None, None, t, "title", 0.1)
    assert fig.axes[1].get_ylim()[1] < 1.0
