"""Long recordings: the fits that search nonlinear parameters (the rate gain, the modified
model's alternating steps) search them on every stride-th sample and solve the rest on
all; the answer must be the one a search over every sample gives, to the data's noise."""

import numpy as np
import pytest

import sopi
import sopi.identify

FS = 1000.0
SAMPLES = 240_000  # a stride of 2 over the default 100 000 search rows


def wave(samples, seed, freqs=(1.0, 7.0, 23.0)):
    """Tones at several rates (so a rate gain is identifiable) with a little noise."""
    t = np.arange(samples) / FS
    v = sum(25 / (k + 1) * np.sin(2 * np.pi * f * t + k) for k, f in enumerate(freqs))
    return v + 0.05 * np.random.default_rng(seed).standard_normal(samples)


def rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


@pytest.fixture
def full_search(monkeypatch):
    """Run a fit with its search over every sample."""

    def run(*args, **kwargs):
        with monkeypatch.context() as m:
            m.setattr(sopi.identify, "_SEARCH_ROWS", 10**9)
            return sopi.fit(*args, **kwargs)

    return run


def test_rate_gain_searched_on_a_stride_is_the_full_searchs(full_search):
    r = 30 * np.arange(1, 9) / 9
    plant = sopi.RateDependentPlayModel(r, 0.08 * np.exp(-0.03 * r), 0.6, 2e-4, fs=FS)
    v = wave(SAMPLES, 1)
    y = plant(v) + 0.01 * np.random.default_rng(2).standard_normal(SAMPLES)
    # the plant's thresholds: the family holds the plant, so both searches find its gain
    strided = sopi.fit(v, y, model="rate-dependent", thresholds=r, fs=FS)
    full = full_search(v, y, model="rate-dependent", thresholds=r, fs=FS)
    g_strided, g_full = strided.model.rate_gain, full.model.rate_gain
    assert abs(g_full - 2e-4) <= 0.05 * 2e-4, g_full
    assert abs(g_strided - g_full) <= 0.02 * g_full, (g_strided, g_full)
    e_strided = rms(strided.predict(v) - y)
    e_full = rms(full.predict(v) - y)
    assert e_strided <= 1.01 * e_full, (e_strided, e_full)
    strided.compensate(y[:1000])  # and it has its compensator


def test_modified_fit_on_a_stride_then_all_samples_is_the_full_fits(full_search):
    plant = sopi.BoucWenModel(1.0, 0.35, 0.02, 0.006)
    v = wave(SAMPLES, 3)
    y = plant(v)
    strided = sopi.fit(v, y, model="modified", n=8)
    full = full_search(v, y, model="modified", n=8)
    e_strided = rms(strided.predict(v) - y)
    e_full = rms(full.predict(v) - y)
    assert e_strided <= 1.02 * e_full, (e_strided, e_full)
    assert rms(strided.predict(v) - full.predict(v)) <= 0.05 * e_full
    strided.compensate(y[:1000])
