"""The shipped recording of a real piezo stack (data/piezo_150V: +-150 V, 1 Hz, 5 kHz),
read as it comes (a headerless CSV, columns by index) and taken through the pipeline:
start-up left out in seconds, sensor delay estimated, fit, safe compensation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import sopi

DATA = Path(__file__).resolve().parents[2] / "data" / "piezo_150V" / "hysteresis_v_150_1hz.csv"


@pytest.fixture(scope="module")
def record():
    # columns: (empty), time in s, displacement in um, voltage in V; no header: the first
    # row (its first cell empty) is data
    return sopi.io.read(DATA, t=1, y=2, v=3)


def test_the_recording_reads_by_column_index(record):
    assert len(record.v) == 50_001 and record.fs == pytest.approx(5000.0, rel=1e-6)
    assert np.ptp(record.v) == pytest.approx(300.0, rel=0.01)
    assert 35.0 < np.ptp(record.y) < 42.0


def test_fit_with_start_up_left_out_and_the_delay_estimated(record):
    # 0 V until 3.26 s, then the sine with a switch-on transient
    f = sopi.fit_play(record.v, record.y, n=20, warmup_s=3.5, fs=record.fs, lag="auto")
    # the output turns about 54 samples (11 ms) after the input
    assert 40 <= f.lag <= 70
    assert f.peak_percent_error < 2.0
    plain = sopi.fit_play(record.v, record.y, n=20, warmup_s=3.5, fs=record.fs)
    assert f.norm_percent_error < plain.norm_percent_error
    # the whole record: after 3.3 s at rest, the switch-on transient dominates, and the fit
    # says so, suggesting a warmup that ends after the switch-on
    rough = sopi.fit_play(record.v, record.y, n=20)
    assert rough.peak_percent_error > 20.0
    k = rough.suggested_warmup()
    assert k is not None and 16_285 < k < 25_000
    # compensating the measured trajectory gives commands inside the rails that were used
    with_offset = record.y[f.warmup :]
    command = f.compensate(with_offset)
    assert np.all(np.abs(command) <= 150.0 * 1.05 + 1e-9)
    achieved = f.predict(command)[f.lag : -f.lag]
    assert np.max(np.abs(achieved - with_offset[f.lag : -f.lag])) < 1e-6
