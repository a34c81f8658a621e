"""Numbers that are not numbers: booleans, integers too large for a float or a count."""

from __future__ import annotations

import numpy as np
import pytest

import sopi


def test_booleans_are_not_numbers():
    with pytest.raises(TypeError, match="q must be a real number"):
        sopi.PlayModel([1.0], [0.5], q=True)
    with pytest.raises(TypeError, match="real numbers"):
        sopi.PlayModel(np.array([True]), [0.5])
    with pytest.raises(TypeError, match="integer"):
        sopi.PlayModel.exponential(1.0, 0.1, 0.0, 0.5, True)


def test_huge_integers_raise_value_errors_naming_them():
    with pytest.raises(ValueError, match="q is an integer too large"):
        sopi.PlayModel([1.0], [0.5], q=10**400)
    with pytest.raises(ValueError, match="too large"):
        sopi.PlayModel.exponential(1.0, 0.1, 0.0, 0.5, 2**70)
    m = sopi.PlayModel([1.0], [0.5], 1.0)
    with pytest.raises(ValueError, match="too large"):
        sopi.BoucWenModel(1.0, 0.3, 0.02, 0.005).compensator(max_iter=2**40)
    with pytest.raises(ValueError, match="x is an integer too large"):
        m.step(None, 10**400)


def test_a_loaded_fit_needs_a_positive_sample_rate():
    with pytest.raises(sopi.ParameterError, match="fs"):
        sopi.LoadedFit(sopi.PlayModel([1.0], [0.5], 1.0), fs=-1)
    with pytest.raises(sopi.ParameterError, match="10\\*\\*7"):
        sopi.envelopes.Table.sample(np.tanh, -1.0, 1.0, n=10**12)


def test_masked_arrays_are_refused_naming_the_fix():
    """numpy hands a masked array's hidden samples over as data: a model used the masked
    1e6, io.Measurement kept the masked array, a fit failed inside numpy (found by
    audit)."""
    m = sopi.PlayModel([0.0, 1.0], [0.5, 0.2], q=0.6)
    v = np.ma.array([1.0, 1e6, 2.0], mask=[0, 1, 0])
    for call in (
        lambda: m(v),
        lambda: m(np.ma.vstack([v, v])),
        lambda: m.simulate(v),
        lambda: m.stream().process(v),
        lambda: sopi.io.Measurement(v=v, y=[1.0, 2.0, 3.0]),
        lambda: sopi.fit(np.ma.array(np.sin(np.arange(200.0) / 9)), np.sin(np.arange(200.0) / 9)),
    ):
        with pytest.raises(TypeError, match=r"masked array: fill .*filled\(value\)"):
            call()


def test_a_two_dimensional_input_takes_a_state_per_channel():
    m = sopi.PlayModel([1.0], [0.5], 1.0)
    v = np.vstack([np.linspace(0, 3, 5), np.linspace(0, -3, 5)])
    with pytest.raises(TypeError, match=r"2 channels\) takes one state per channel"):
        m.simulate(v, m.zero_state())  # "'PlayState' object is not iterable"
    y, states = m.simulate(v, [m.zero_state(), m.zero_state()])
    assert np.array_equal(y, m(v)) and len(states) == 2
