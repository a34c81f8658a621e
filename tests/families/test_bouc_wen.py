"""The rate-independent Bouc-Wen model (n = 1) and its exact inverse."""

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import piecewise_monotone

import sopi


def euler(v, d, alpha, beta, gamma, substeps=400):
    """Fine explicit integration of dh = alpha d du - beta |du| h - gamma du |h|."""
    h, prev, out = 0.0, 0.0, []
    for x in v:
        du = (x - prev) / substeps
        for _ in range(substeps):
            h += alpha * d * du - beta * abs(du) * h - gamma * du * abs(h)
        prev = x
        out.append(d * x - h)
    return np.array(out)


def test_matches_the_differential_equation():
    params = (1.06, 0.2, 0.04, 0.02)
    v = piecewise_monotone(np.random.default_rng(0), n_samples=300, scale=40.0)
    y = sopi.BoucWenModel(*params)(v)
    assert np.max(np.abs(y - euler(v, *params))) < 2e-3 * np.max(np.abs(y))


def test_counterclockwise_and_rate_independent():
    m = sopi.BoucWenModel(1.06, 0.2, 0.04, 0.02)
    t = np.linspace(0, 2, 2001)
    v = 40 * np.sin(2 * np.pi * t)
    assert sopi.metrics.loop_orientation(v[500:], m(v)[500:]) == "counterclockwise"
    # the same path sampled ten times finer gives the same outputs at the common samples
    fine = np.interp(np.linspace(0, 2000, 20001), np.arange(2001), v)
    assert np.allclose(m(fine)[::10], m(v), rtol=0, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    d=st.floats(0.2, 3.0),
    a=st.floats(0.0, 0.99),
    beta=st.floats(0.005, 0.5),
    t=st.floats(-0.95, 1.0),
)
def test_compensator_is_exact(seed, d, a, beta, t):
    gamma = t * beta
    alpha = a * (beta + gamma) / (2 * beta)  # inside the monotone range
    if alpha > 0 and alpha * d == 0:
        # a subnormal alpha whose product with d underflows: refused by name, by design
        with pytest.raises(sopi.ParameterError, match="underflows"):
            sopi.BoucWenModel(d, alpha, beta, gamma)
        return
    plant = sopi.BoucWenModel(d, alpha, beta, gamma)
    y_d = piecewise_monotone(np.random.default_rng(seed), n_samples=2000, scale=30.0)
    out = sopi.series(plant.compensator(), plant)(y_d)
    assert np.max(np.abs(out - y_d)) <= 1e-9 * (1 + np.max(np.abs(y_d)))


def test_states_chunks_streams_and_files(tmp_path):
    m = sopi.BoucWenModel(1.2, 0.3, 0.05, 0.01)
    comp = m.compensator()
    v = piecewise_monotone(np.random.default_rng(4), n_samples=900, scale=20.0)
    for model in (m, comp):
        whole = model(v)
        y1, s1 = model.simulate(v[:333])
        y2, _ = model.simulate(v[333:], pickle.loads(pickle.dumps(s1)))
        assert np.array_equal(np.concatenate([y1, y2]), whole)
        stream = model.stream()
        assert np.array_equal([stream.step(x) for x in v], whole)
        model.save(tmp_path / "m.json")
        back = sopi.load(tmp_path / "m.json")
        assert type(back) is type(model) and np.array_equal(back(v), whole)
    _, s_plant = m.simulate(v[:333])
    assert isinstance(s_plant, sopi.BoucWenState) and s_plant.u_prev == v[332]
    # the compensator's state is the plant's as driven by the commands, and the output
    # there that the next guess starts from (any value but NaN: it only seeds the guess)
    commands, s_comp = comp.simulate(v[:333])
    assert isinstance(s_comp, sopi.BoucWenCompensatorState)
    assert s_comp.u_prev == commands[-1] and s_comp.plant == m.simulate(commands)[1]
    assert abs(s_comp.output - v[332]) < 1e-13
    for output in (s_comp.output, 0.0, -1e6, 1e308, -np.inf):
        s = sopi.BoucWenCompensatorState(s_comp.h, s_comp.u_prev, output)
        y, _ = comp.simulate(v[333:], s)
        assert np.max(np.abs(m.simulate(y, s_comp.plant)[0] - v[333:])) < 1e-12
    with pytest.raises(TypeError, match="BoucWenCompensatorState"):
        comp.simulate(v, s_plant)
    with pytest.raises(sopi.ParameterError, match="element 2 is NaN"):
        comp.state_from_array([0.0, 0.0, np.nan])


@pytest.mark.parametrize(
    ("params", "needle"),
    [
        ((1e308, 0.35, 0.02, 0.006), r"alpha d / \(beta \+ gamma\).*overflows"),
        ((1.0, 0.35, 1e-310, 0.0), r"alpha d / \(beta \+ gamma\).*overflows"),
        ((1.0, 0.3, 1.7e308, 1.7e308), "finite"),
        ((1e-300, 1e-30, 0.02, 0.0), "underflows"),
    ],
)
def test_extreme_parameters_are_refused_naming_the_limit(params, needle):
    with pytest.raises(sopi.ParameterError, match=needle):
        sopi.BoucWenModel(*params)


def test_extreme_but_representable_parameters_give_finite_exact_results():
    """d = 1e300 and beta = 1e300 stay in the float range: finite outputs, an exact inverse;
    beta + gamma = 1.1e-300 makes h' = alpha d all but exactly, so y = (d - alpha d) u (the
    zero crossings once came out wrong there: 1 + a tiny ratio lost its digits in a log)."""
    v = piecewise_monotone(np.random.default_rng(7), n_samples=1500, scale=1e3)
    for params in [(1e300, 0.35, 0.02, 0.006), (1.0, 0.35, 1e300, 1e299)]:
        m = sopi.BoucWenModel(*params)
        y = m(v)
        assert np.all(np.isfinite(y))
        out = sopi.series(m.compensator(), m)(y)
        assert np.max(np.abs(out - y)) <= 1e-12 * np.max(np.abs(y))
    narrow = sopi.BoucWenModel(1.0, 0.35, 1e-300, 1e-301)
    assert np.allclose(narrow(v), 0.65 * v, rtol=1e-13, atol=1e-12)


def test_states_beyond_the_bound_of_h_are_refused():
    m = sopi.BoucWenModel(1.0, 0.3, 0.02, 0.005)  # |h| <= 0.3 / 0.025 = 12
    with pytest.raises(ValueError, match="beyond the bound"):
        m.simulate([1.0, 2.0], sopi.BoucWenState(h=1e300, u_prev=0.0))


def test_bad_parameters():
    with pytest.raises(ValueError, match="monotone"):
        sopi.BoucWenModel(1.0, 0.75, 0.04, 0.02)  # alpha = (beta + gamma) / (2 beta)
    with pytest.raises(ValueError, match="bounded"):
        sopi.BoucWenModel(1.0, 0.1, 0.01, 0.02)  # gamma > beta
    with pytest.raises(ValueError, match="d"):
        sopi.BoucWenModel(0.0, 0.1, 0.04, 0.0)
    with pytest.raises(ValueError, match="finite"):
        sopi.BoucWenModel(1.0, float("nan"), 0.04, 0.0)
    with pytest.raises(ValueError, match="n = 1"):
        sopi.BoucWenModel(1.0, 0.1, 0.04, 0.0, n=2.0)
    with pytest.raises(ValueError, match="finite"):
        sopi.BoucWenModel(1.0, 0.1, 0.04, 0.0)([0.0, np.inf])


@pytest.mark.parametrize(
    ("v_scale", "y_scale"), [(1.0, 1e-6), (1.0, 1e-12), (1e-3, 1e-6), (1e3, 1e6)]
)
def test_the_fit_does_not_depend_on_the_data_units(v_scale, y_scale):
    # volts or kilovolts in, micrometres, metres or picometres out: the same fit, scaled
    truth = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    t = np.arange(0, 2, 1e-3)
    v = 50 + 40 * np.sin(2 * np.pi * t) + 5 * np.sin(7 * t)
    y = 3 + truth(v - v[0])
    plain = sopi.fit(v, y, model="bouc-wen")
    scaled = sopi.fit(v * v_scale, y * y_scale, model="bouc-wen")
    assert scaled.norm_percent_error == pytest.approx(plain.norm_percent_error, rel=1e-3)
    assert scaled.output_offset == pytest.approx(plain.output_offset * y_scale, rel=1e-3)
    (d, alpha, beta, gamma), (d0, alpha0, beta0, gamma0) = (
        scaled.model.parameters,
        plain.model.parameters,
    )
    assert d == pytest.approx(d0 * y_scale / v_scale, rel=1e-3)
    assert alpha == pytest.approx(alpha0, rel=1e-3)
    assert (beta, gamma) == pytest.approx((beta0 / v_scale, gamma0 / v_scale), rel=1e-3)


def test_a_compensators_tolerance_survives_files_and_pickles(tmp_path):
    """tol and max_iter go into the file (the C library reads them) and the pickle: they
    had been dropped, and the reloaded compensator met its targets more closely than the
    one saved, the C library's other commands than Python's."""
    m = sopi.BoucWenModel(1.2, 0.3, 0.05, 0.01)
    c = m.compensator(tol=1e-3, max_iter=3)
    target = m(piecewise_monotone(np.random.default_rng(7), n_samples=2000, scale=20.0))
    c.save(tmp_path / "c.json")
    for back in (
        sopi.from_dict(c.to_dict()),
        pickle.loads(pickle.dumps(c)),
        sopi.load(tmp_path / "c.json"),
    ):
        assert back.tolerance == (1e-3, 3) and back.accuracy == c.accuracy == 1e-3
        assert np.array_equal(back(target), c(target))
    assert not np.array_equal(c(target), m.compensator()(target))
    assert "tol" not in m.compensator().to_dict() and m.compensator().tolerance == (0.0, 100)


def test_targets_after_a_jump_across_the_float_range_are_met():
    """A jump of 1e300 takes h to its bound, where the map is linear: the command for
    -1e-5 after 1e300 had come out as -7.4e270."""
    m = sopi.BoucWenModel(1.0, 0.35, 0.02, 0.006)
    targets = np.array([1e300, -1e-5, 3.0, 1e308, 3.0, -1e300, 1e-300])
    out = m(m.compensator()(targets))
    np.testing.assert_allclose(out, targets, rtol=4e-16, atol=1e-14)
