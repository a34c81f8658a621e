"""Identification of a POPI plant from measured data: `sopi.fit_play` (3.1-3.3) and `Fit`.

Every expected number comes from the dissertation (Table 3.2) or from the equations; the
data are the outputs of known models, so the right answer is known exactly.
"""

import math
import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from reference import invertible_weights, piecewise_monotone, popi_ref, random_thresholds
from strategies import models, seeds
from zoo import steps_then_sine

import sopi

# Table 3.2: the POPI of the piezoceramic actuator
TABLE_3_2 = {"sigma": 3.548, "alpha": 0.097, "beta": 0.034, "q": 0.650}
N = 10
DT = 0.005
INPUT_OFFSET = 50.0  # V: a 0-100 V stage driven about its middle
SENSOR_OFFSET = 7.0  # um: the displacement sensor's own zero


def table_plant():
    return sopi.PlayModel.exponential(
        TABLE_3_2["sigma"], TABLE_3_2["alpha"], TABLE_3_2["beta"], TABLE_3_2["q"], N
    )


def times(duration=4.0):
    return np.arange(0.0, duration, DT)


def training_input(duration=4.0):
    """The identification input of section 3.2.2: 5 sin(pi t) + 35 sin(2 pi t)."""
    t = times(duration)
    return 5 * np.sin(np.pi * t) + 35 * np.sin(2 * np.pi * t)


def exponential_parameters(model):
    """(sigma, alpha, beta, q) of a model of the form (3.1, 3.2), read off its operators:
    sigma = r_1, beta from the log-ratio of neighbouring weights, alpha = p_1 exp(beta r_1).
    Also checks that the model really has that form."""
    r, p = model.thresholds, model.weights
    sigma = float(r[0])
    np.testing.assert_allclose(r, sigma * np.arange(1, model.n + 1), rtol=1e-12)
    assert np.all(p > 0), f"exponential weights must be positive: {p}"
    beta = float(np.log(p[0] / p[1]) / (r[1] - r[0]))
    alpha = float(p[0] * np.exp(beta * r[0]))
    np.testing.assert_allclose(p, alpha * np.exp(-beta * r), rtol=1e-9)
    return sigma, alpha, beta, float(model.q)


def assert_invertible(model):
    """The Krejci-Kuhnen condition (4.10-4.14): q > 0 and q + p_1 + ... + p_j > 0."""
    zero = model.thresholds == 0
    q = model.q + float(np.sum(model.weights[zero]))
    partial = q + np.cumsum(model.weights[~zero])
    assert q > 0, f"q = {q} <= 0"
    assert np.all(partial > 0), f"a partial sum q + p_1 + ... + p_j is <= 0: {partial}"
    inv = model.inverse()  # must not raise
    assert inv.n == int(np.sum(~zero))
    model.compensator()


def peak_percent(y, ref):
    """100 max|y - ref| / max|ref| (Tables 3.1, 3.4), written out here."""
    return 100.0 * float(np.max(np.abs(y - ref))) / float(np.max(np.abs(ref)))


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


# -- 1. a known POPI recovered from its own output --------------------------------------------
@pytest.mark.parametrize("duration", [4.0, 8.0])
def test_exponential_fit_recovers_table_3_2(duration):
    plant = table_plant()
    v = training_input(duration)
    y = plant(v)
    # the data come from the paper's model, not from the fitter: check against the reference
    r = TABLE_3_2["sigma"] * np.arange(1, N + 1)
    p = TABLE_3_2["alpha"] * np.exp(-TABLE_3_2["beta"] * r)
    np.testing.assert_allclose(y, popi_ref(v, r, p, TABLE_3_2["q"]), atol=1e-10)

    fit = sopi.fit_play(v, y, n=N, family="exponential", offset=False)
    assert isinstance(fit.model, sopi.PlayModel)
    assert fit.model.n == N
    sigma, alpha, beta, q = exponential_parameters(fit.model)
    print(f"\nT = {duration:g} s: sigma {sigma:.6g}, alpha {alpha:.6g}, beta {beta:.6g}, q {q:.6g}")
    assert sigma == pytest.approx(TABLE_3_2["sigma"], rel=0.01)
    assert alpha == pytest.approx(TABLE_3_2["alpha"], rel=0.01)
    assert beta == pytest.approx(TABLE_3_2["beta"], rel=0.01)
    assert q == pytest.approx(TABLE_3_2["q"], rel=0.01)
    assert fit.output_offset == 0.0
    assert fit.peak_percent_error < 0.01


@pytest.mark.parametrize(
    "params",
    [
        {"sigma": 2.0, "alpha": 0.2, "beta": 0.05, "q": 0.4, "n": 8},
        {"sigma": 1.0, "alpha": 0.05, "beta": 0.2, "q": 1.2, "n": 12},
    ],
)
def test_exponential_fit_recovers_other_parameters_with_offsets(params):
    plant = sopi.PlayModel.exponential(
        params["sigma"], params["alpha"], params["beta"], params["q"], params["n"]
    )
    u = training_input()
    v = INPUT_OFFSET + u
    y = SENSOR_OFFSET + plant(u)
    fit = sopi.fit_play(v, y, n=params["n"], family="exponential", offset=True)
    sigma, alpha, beta, q = exponential_parameters(fit.model)
    assert sigma == pytest.approx(params["sigma"], rel=0.01)
    assert alpha == pytest.approx(params["alpha"], rel=0.01)
    assert beta == pytest.approx(params["beta"], rel=0.01)
    assert q == pytest.approx(params["q"], rel=0.01)
    assert fit.input_offset == INPUT_OFFSET
    assert fit.output_offset == pytest.approx(SENSOR_OFFSET, abs=1e-3)


def unseen_inputs():
    t = times(4.0)
    rng = np.random.default_rng(20240613)
    # inside the training range (|v| < 38.6), starting anywhere, with plateaus
    walks = [piecewise_monotone(rng, n_samples=600, scale=37.0) for _ in range(3)]
    return [
        ("40 sin(2 pi t)", 40 * np.sin(2 * np.pi * t)),
        ("20 sin(pi t) + 20 sin(4 pi t)", 20 * np.sin(np.pi * t) + 20 * np.sin(4 * np.pi * t)),
        ("15 sin(pi t) + 25 sin(2 pi t)", 15 * np.sin(np.pi * t) + 25 * np.sin(2 * np.pi * t)),
    ] + [(f"random walk {i}", w) for i, w in enumerate(walks)]


@pytest.mark.parametrize("n", [10, 20])
def test_free_fit_predicts_unseen_inputs(n):
    plant = table_plant()
    v = training_input()
    fit = sopi.fit_play(v, plant(v), n=n, family="free", offset=False)
    assert fit.model.n == n
    assert_invertible(fit.model)
    assert fit.peak_percent_error < 0.5
    for name, w in unseen_inputs():
        assert np.max(np.abs(w)) < np.max(np.abs(v)) + 2.0
        err = sopi.metrics.peak_percent_error(fit.predict(w), plant(w))
        print(f"\nn = {n}, {name}: {err:.4f} %")
        assert err < 0.5, f"{name}: peak error {err:.3f} % on an unseen input"


# -- 2. noise, offsets, transients --------------------------------------------------------------
@pytest.mark.filterwarnings("ignore:the input turns:sopi.IdentificationWarning")  # a short record
@settings(max_examples=25)
@given(seed=seeds, noise=st.floats(min_value=0.0, max_value=0.5))
def test_noisy_offset_data_with_the_true_thresholds(seed, noise):
    """With the plant's own thresholds the true plant is a candidate, so the least-squares
    fit (3.3) can be no worse than it on the noisy data, and its error against the
    noise-free output is a projection of the noise (about sqrt(12/400) of it)."""
    rng = np.random.default_rng(seed)
    plant = table_plant()
    u = piecewise_monotone(rng, n_samples=400, scale=35.0, start=0.0)
    assume(np.ptp(u) > 1.0)
    clean = plant(u)
    e = noise * rng.standard_normal(len(u))
    v, y = INPUT_OFFSET + u, SENSOR_OFFSET + clean + e
    fit = sopi.fit_play(v, y, n=N, thresholds=plant.thresholds, offset=True)
    np.testing.assert_array_equal(fit.model.thresholds, plant.thresholds)
    assert fit.input_offset == INPUT_OFFSET
    assert_invertible(fit.model)
    sse_fit = float(np.sum((fit.prediction - y) ** 2))
    sse_true = float(np.sum(e**2))
    assert sse_fit <= sse_true * (1 + 1e-9) + 1e-16 * float(np.sum(y**2))
    err = fit.predict(v) - (SENSOR_OFFSET + clean)
    assert rms(err) <= 0.5 * noise + 1e-8 * np.ptp(clean)


@settings(max_examples=25)
@given(seed=seeds, noise=st.floats(min_value=0.0, max_value=0.3), neg=st.booleans())
def test_noisy_random_plants_with_automatic_thresholds(seed, noise, neg):
    """Any invertible plant (weights of either sign), random input, noise and offsets: the
    fit is invertible, and the noise moves it by no more than the noise itself. The free
    fit is a least-squares projection onto a closed convex set (slopes in a box, 3.3), so
    it is non-expansive: ||fit(y + e) - fit(y)|| <= ||e||. The thresholds depend on v only,
    so both fits share them."""
    rng = np.random.default_rng(seed)
    n_plant = int(rng.integers(1, 8))
    r = random_thresholds(rng, n_plant, r_max=20.0)
    q = float(rng.uniform(0.1, 2.0))
    p = invertible_weights(rng, n_plant, q, allow_negative=neg)
    plant = sopi.PlayModel(r, p, q)
    t = times(2.0)
    amp = rng.uniform(5.0, 25.0, size=2)
    u = amp[0] * np.sin(2 * np.pi * t) * np.linspace(1.0, 0.3, len(t))
    u = u + amp[1] * np.sin(2 * np.pi * rng.uniform(2.0, 5.0) * t)
    clean = SENSOR_OFFSET + plant(u)
    v = INPUT_OFFSET + u
    e = noise * rng.standard_normal(len(u))
    fit = sopi.fit_play(v, clean + e, n=N, offset=True)
    ref = sopi.fit_play(v, clean, n=N, offset=True)
    np.testing.assert_array_equal(fit.model.thresholds, ref.model.thresholds)
    assert_invertible(fit.model)
    assert_invertible(ref.model)
    assert np.all(np.isfinite(fit.prediction))
    # non-expansive (the slope floor 1e-6 * gain moves with the data: a tiny allowance)
    slack = 1e-5 * float(np.ptp(clean))
    assert rms(fit.prediction - ref.prediction) <= rms(e) * (1 + 1e-9) + slack
    # each is optimal for its own data, so neither beats the other there
    assert rms(fit.prediction - clean - e) <= rms(ref.prediction - clean - e) + slack
    assert rms(ref.prediction - clean) <= rms(fit.prediction - clean) + slack
    # hence against the clean output: the model mismatch plus at most the noise
    mismatch = rms(ref.prediction - clean)
    assert rms(fit.prediction - clean) <= mismatch + rms(e) + slack
    assert mismatch <= 0.05 * float(np.ptp(clean))  # sanity: even odd plants fit roughly


@pytest.mark.parametrize("noise", [0.05, 0.2, 0.5])
@pytest.mark.parametrize("family", ["exponential", "free"])
def test_noisy_training_data(family, noise):
    plant = table_plant()
    u = training_input()
    clean = plant(u)
    errs, offsets = [], []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        v = INPUT_OFFSET + u
        y = SENSOR_OFFSET + clean + noise * rng.standard_normal(len(u))
        fit = sopi.fit_play(v, y, n=N, family=family, offset=True)
        assert_invertible(fit.model)
        errs.append(rms(fit.predict(v) - SENSOR_OFFSET - clean))
        offsets.append(fit.output_offset)
        # the residual on the data is the noise, neither more nor (much) less
        assert 0.8 * noise <= rms(fit.prediction - y) <= 1.1 * noise
    assert max(errs) <= 0.3 * noise, errs
    np.testing.assert_allclose(offsets, SENSOR_OFFSET, atol=0.1)


@pytest.mark.parametrize("family", ["exponential", "free"])
def test_offsets(family):
    plant = table_plant()
    u = training_input()
    v = INPUT_OFFSET + u
    y = SENSOR_OFFSET + plant(u)
    fit = sopi.fit_play(v, y, n=N, family=family, offset=True)
    assert fit.input_offset == INPUT_OFFSET
    assert fit.output_offset == pytest.approx(SENSOR_OFFSET, abs=0.02)
    assert fit.peak_percent_error < 0.1
    # the model acts on deviations: the same fit as without the offsets
    bare = sopi.fit_play(u, plant(u), n=N, family=family, offset=False)
    np.testing.assert_allclose(fit.model.thresholds, bare.model.thresholds, rtol=1e-3)
    np.testing.assert_allclose(fit.model(u), bare.model(u), atol=0.05)
    if family == "exponential":
        got = exponential_parameters(fit.model)
        want = [TABLE_3_2[k] for k in ("sigma", "alpha", "beta", "q")]
        np.testing.assert_allclose(got, want, rtol=0.01)
    # ignoring the sensor offset costs: the offset-free fit is clearly worse
    no_c = sopi.fit_play(v, y, n=N, family=family, offset=False)
    assert no_c.output_offset == 0.0
    assert no_c.peak_percent_error > 10 * fit.peak_percent_error


@pytest.mark.parametrize("family", ["exponential", "free"])
def test_start_up_transient_excluded_with_warmup(family):
    plant = table_plant()
    u = training_input()
    clean = SENSOR_OFFSET + plant(u)
    k = np.arange(len(u))
    transient = np.where(k < 200, 5.0 * np.exp(-k / 30.0), 0.0)
    v, y = INPUT_OFFSET + u, clean + transient
    fit = sopi.fit_play(v, y, n=N, family=family, warmup=200)
    assert fit.warmup == 200
    assert_invertible(fit.model)
    late = fit.predict(v)[200:] - clean[200:]
    assert np.max(np.abs(late)) < 0.05  # um; the transient starts at 5 um
    assert fit.output_offset == pytest.approx(SENSOR_OFFSET, abs=0.01)
    if family == "exponential":
        got = exponential_parameters(fit.model)
        want = [TABLE_3_2[k] for k in ("sigma", "alpha", "beta", "q")]
        np.testing.assert_allclose(got, want, rtol=0.01)
    # the error figures ignore the warmup: computed here from their definitions
    pred, target = fit.prediction[200:], y[200:]
    assert fit.peak_percent_error == pytest.approx(peak_percent(pred, target), rel=1e-9)
    # without the warmup the transient spoils the fit
    spoiled = sopi.fit_play(v, y, n=N, family=family)
    late_spoiled = spoiled.predict(v)[200:] - clean[200:]
    assert np.max(np.abs(late_spoiled)) > 5 * np.max(np.abs(late))


def test_free_fit_of_a_one_sided_excitation():
    # An excitation that rises from its start (a 0-100 V stage from 0 V) needs automatic
    # thresholds up to max|v - v[0]|, not half the span.
    plant = table_plant()
    t = times(4.0)
    v = 20.0 - 20.0 * np.cos(2 * np.pi * t)  # from 0 V up to 40 V and back, repeatedly
    fit = sopi.fit_play(v, plant(v), n=N, offset=True)
    assert fit.peak_percent_error < 0.5


# -- 3. the Fit object -------------------------------------------------------------------------
def offset_fit(family="free", offset=True, warmup=0, n=N):
    plant = table_plant()
    u = training_input()
    v = INPUT_OFFSET + u
    y = SENSOR_OFFSET + plant(u)
    return plant, v, y, sopi.fit_play(v, y, n=n, family=family, offset=offset, warmup=warmup)


@pytest.mark.parametrize("family", ["free", "exponential"])
def test_fit_attributes(family):
    plant, v, y, fit = offset_fit(family, warmup=20)
    assert isinstance(fit, sopi.Fit)
    assert isinstance(fit.model, sopi.PlayModel)
    assert fit.input_offset == v[0] == INPUT_OFFSET
    assert isinstance(fit.output_offset, float)
    assert fit.prediction.shape == v.shape
    assert fit.prediction.dtype == np.float64
    scale = float(np.max(np.abs(y)))
    np.testing.assert_allclose(fit.prediction, fit.predict(v), rtol=0, atol=1e-12 * scale)
    # predict(v) = output_offset + model(v - input_offset)
    np.testing.assert_allclose(
        fit.predict(v), fit.output_offset + fit.model(v - fit.input_offset), atol=1e-12 * scale
    )
    # error figures: sopi.metrics and the definitions, past the warmup
    pred, target = fit.prediction[20:], y[20:]
    assert fit.peak_percent_error == pytest.approx(
        sopi.metrics.peak_percent_error(pred, target), rel=1e-12
    )
    assert fit.norm_percent_error == pytest.approx(
        sopi.metrics.norm_percent_error(pred, target), rel=1e-12
    )
    assert fit.peak_percent_error == pytest.approx(peak_percent(pred, target), rel=1e-9)
    norm = 100 * np.linalg.norm(pred - target) / np.linalg.norm(target)
    assert fit.norm_percent_error == pytest.approx(norm, rel=1e-9)
    assert 0 < fit.norm_percent_error <= fit.peak_percent_error * math.sqrt(len(pred))


def test_an_output_zero_far_beyond_its_span_keeps_the_free_fit():
    # 1e6 (um, say) with a span of 8e-7: the free fit's normal equations squared the
    # offset and lost the span (relative residual 0.66, every slope about 1e-15); about
    # the output's mean it fits as without the offset, to the data's own rounding
    plant = sopi.PlayModel.exponential(sigma=3.548, alpha=0.097, beta=0.034, q=0.65, n=10)
    t = np.arange(0, 4, 1 / 2000.0)
    v = 50 + 40 * np.sin(2 * np.pi * t) * (0.6 + 0.4 * np.sin(2 * np.pi * 0.25 * t))
    for offset in (0.0, 1e6):
        y = offset + 1e-9 * plant(v - 50)
        fit = sopi.fit(v, y, model="play")
        residual = np.sqrt(np.mean((fit.prediction - y) ** 2)) / np.std(y)
        assert residual < 2e-3, (offset, residual)
        assert fit.model.q == pytest.approx(0.65e-9, rel=1e-3)
        assert fit.output_offset == pytest.approx(offset, abs=1e-8)


def test_input_offset_default_and_explicit():
    plant = table_plant()
    u = training_input()
    # the input starts away from its offset: the first sample is the default
    v = INPUT_OFFSET + 3.0 + u
    y = SENSOR_OFFSET + plant(v - v[0])
    assert sopi.fit_play(v, y).input_offset == v[0]
    fit = sopi.fit_play(v, SENSOR_OFFSET + plant(v - INPUT_OFFSET), input_offset=INPUT_OFFSET)
    assert fit.input_offset == INPUT_OFFSET
    assert fit.peak_percent_error < 0.5


def test_output_offset_zero_without_offset_fit():
    _, _, _, fit = offset_fit(offset=False)
    assert fit.output_offset == 0.0
    _, _, _, fit = offset_fit(family="exponential", offset=False)
    assert fit.output_offset == 0.0


@pytest.mark.parametrize("family", ["free", "exponential"])
def test_compensate_through_the_true_plant(family):
    plant, v, y, fit = offset_fit(family)
    t = times(4.0)
    desired = SENSOR_OFFSET + 20 * np.sin(2 * np.pi * t) + 10 * np.sin(6 * np.pi * t)
    drive = fit.compensate(desired)
    assert drive.shape == desired.shape
    # drive the real stage (its own offsets) with the compensated voltage
    reached = SENSOR_OFFSET + plant(drive - INPUT_OFFSET)
    err = 100 * np.max(np.abs(reached - desired)) / np.ptp(desired)
    assert err < 0.1, f"compensated output {err:.3f} % off"
    # the fitted model itself is inverted exactly
    np.testing.assert_allclose(fit.predict(drive), desired, atol=1e-9)
    # without compensation the stage is far off (hysteresis, Table 3.1)
    raw = SENSOR_OFFSET + plant(desired - SENSOR_OFFSET)
    assert 100 * np.max(np.abs(raw - desired)) / np.ptp(desired) > 3.0


@pytest.mark.parametrize("family", ["free", "exponential"])
def test_save_and_load(tmp_path, family):
    plant, v, y, fit = offset_fit(family, warmup=10)
    path = tmp_path / "fit.json"
    fit.save(path)
    loaded = sopi.load(path)
    assert isinstance(loaded, sopi.LoadedFit)
    assert loaded.model == fit.model
    np.testing.assert_array_equal(loaded.model.thresholds, fit.model.thresholds)
    np.testing.assert_array_equal(loaded.model.weights, fit.model.weights)
    assert loaded.model.q == fit.model.q
    assert loaded.input_offset == fit.input_offset
    assert loaded.output_offset == fit.output_offset
    assert loaded.peak_percent_error == fit.peak_percent_error
    assert loaded.norm_percent_error == fit.norm_percent_error
    w = INPUT_OFFSET + 30 * np.sin(2 * np.pi * times(2.0))
    np.testing.assert_array_equal(loaded.predict(w), fit.predict(w))
    np.testing.assert_array_equal(loaded.predict(v), fit.prediction)
    np.testing.assert_array_equal(loaded.compensate(y), fit.compensate(y))
    # and once more through the loaded fit's own save
    again = tmp_path / "again.json"
    loaded.save(again)
    assert sopi.load(again).model == fit.model


# -- 6. the shape function ---------------------------------------------------------------------
def slope_changes(model, x_max=None):
    """Divided second differences of `initial_loading` at every grid point: the change of
    slope there. The grid holds the thresholds and the midpoints between them."""
    r = model.thresholds[model.thresholds > 0]
    top = float(r[-1]) if r.size else 1.0
    x_max = 1.5 * top + 1.0 if x_max is None else x_max
    knots = np.unique(np.concatenate([[0.0], r, [x_max]]))
    grid = np.unique(np.concatenate([knots, 0.5 * (knots[1:] + knots[:-1])]))
    y = model.initial_loading(grid)
    slope = np.diff(y) / np.diff(grid)
    return np.diff(slope), slope


def shape_from_slopes(d2, scale):
    tol = 1e-9 * scale
    if np.all(np.abs(d2) <= tol):
        return "linear"
    if np.all(d2 >= -tol):
        return "convex"
    if np.all(d2 <= tol):
        return "concave"
    return "neither"


def uniform_second_differences(model, x_max, m=2001):
    x = np.linspace(0.0, x_max, m)
    y = model.initial_loading(x)
    return y[2:] - 2 * y[1:-1] + y[:-2]


def test_fitted_popi_is_convex():
    plant = table_plant()
    v = training_input()
    for family in ("exponential", "free"):
        fit = sopi.fit_play(v, plant(v), n=N, family=family, offset=False)
        m = fit.model
        assert np.all(m.weights >= 0), f"{family}: {m.weights}"
        assert m.loading_shape() == "convex"
        d2 = uniform_second_differences(m, 40.0)
        assert np.all(d2 >= -1e-12)
        assert np.max(d2) > 1e-6  # strictly, not linear
        d2, _ = slope_changes(m)
        assert shape_from_slopes(d2, 1.0) == "convex"


def test_fitted_sopi_is_concave():
    plant = table_plant()
    v = training_input()
    comp = sopi.fit_compensator(plant, v, n=N, family="exponential").model
    assert np.all(comp.weights > 0)
    assert comp.loading_shape() == "concave"
    d2 = uniform_second_differences(comp, 120.0)
    assert np.all(d2 <= 1e-12)
    assert np.min(d2) < -1e-6
    # the paper's own SOPI (Table 4.1) too
    paper = sopi.StopModel.exponential(9.8722, 0.1683, 0.0058, 10)
    assert paper.loading_shape() == "concave"
    assert np.all(uniform_second_differences(paper, 120.0) <= 1e-12)


def test_mixed_kinks_are_neither():
    play = sopi.PlayModel([1.0, 2.0, 3.0], [0.5, -0.2, 0.1], 1.0)
    stop = sopi.StopModel([1.0, 2.0, 3.0], [0.5, -0.2, 0.1], 1.0)
    for m in (play, stop):
        assert m.loading_shape() == "neither"
        d2 = uniform_second_differences(m, 4.0, m=401)
        assert np.max(d2) > 1e-6 and np.min(d2) < -1e-6
    # the inverse of a convex plant has negative weights: concave, in play form
    inv = table_plant().inverse()
    assert np.all(inv.weights < 0)
    assert inv.loading_shape() == "concave"
    assert np.all(uniform_second_differences(inv, 40.0) <= 1e-12)
    # linear: no kinks at positive thresholds
    lin = sopi.PlayModel([0.0, 1.0], [0.7, 0.0], 0.5)
    assert lin.loading_shape() == "linear"
    np.testing.assert_allclose(uniform_second_differences(lin, 3.0), 0.0, atol=1e-12)


@given(model=models(n_max=6, zero_ok=True), kind=st.sampled_from(["play", "stop"]))
def test_loading_shape_matches_second_differences(model, kind):
    r, p, q = model
    if kind == "stop":
        r = r[r > 0]
        p = p[len(p) - len(r) :]
        assume(len(r) > 0)
        m = sopi.StopModel(r, p, q)
    else:
        m = sopi.PlayModel(r, p, q)
    pos = r[r > 0]
    # kinks well apart and either zero or clearly non-zero, so the numbers can tell them
    assume(len(pos) < 2 or np.min(np.diff(pos)) > 1e-3)
    assume(np.all((p == 0) | (np.abs(p) > 1e-6)))
    d2, slope = slope_changes(m)
    scale = 1.0 + abs(q) + float(np.sum(np.abs(p)))
    assert m.loading_shape() == shape_from_slopes(d2, scale)


@pytest.mark.filterwarnings("ignore:the input turns:sopi.IdentificationWarning")  # a short record
@settings(max_examples=20)
@given(seed=seeds)
def test_fitted_free_models_shape_is_consistent(seed):
    """Whatever the signs the free fit chose, the reported shape is the numerical one."""
    rng = np.random.default_rng(seed)
    u = piecewise_monotone(rng, n_samples=300, scale=30.0, start=0.0)
    assume(np.ptp(u) > 1.0)
    plant = table_plant()
    y = plant(u) + 0.3 * rng.standard_normal(len(u))
    m = sopi.fit_play(u, y, n=8).model
    d2, _ = slope_changes(m)
    assert m.loading_shape() == shape_from_slopes(d2, 1.0 + float(np.sum(np.abs(m.weights))))


# -- 7. bad data ---------------------------------------------------------------------------
def good_data():
    v = training_input()
    return v, table_plant()(v)


def test_length_mismatch():
    v, y = good_data()
    with pytest.raises(ValueError, match=r"(?i)length"):
        sopi.fit_play(v, y[:-1])
    with pytest.raises(ValueError, match=r"(?i)length"):
        sopi.fit_play(v[:-5], y, family="exponential")


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", ["v", "y"])
def test_non_finite_data(bad, where):
    v, y = good_data()
    v, y = v.copy(), y.copy()
    (v if where == "v" else y)[123] = bad
    with pytest.raises(ValueError, match=rf"(?i){where}.*finite"):
        sopi.fit_play(v, y)
    with pytest.raises(ValueError, match=r"(?i)finite"):
        sopi.fit_play(v, y, family="exponential", warmup=200)


def test_constant_input():
    v = np.full(500, 12.0)
    with pytest.raises(ValueError, match=r"(?i)constant"):
        sopi.fit_play(v, np.linspace(0, 1, 500))
    with pytest.raises(ValueError, match=r"(?i)constant"):
        sopi.fit_play(v, np.zeros(500), family="exponential")


def test_too_few_samples():
    v, y = good_data()
    with pytest.raises(ValueError, match=r"(?i)too few samples"):
        sopi.fit_play(v[:10], y[:10], n=10)
    with pytest.raises(ValueError, match=r"(?i)too few samples"):
        sopi.fit_play(v[:5], y[:5], family="exponential")
    # the warmup does not count
    with pytest.raises(ValueError, match=r"(?i)too few samples"):
        sopi.fit_play(v, y, n=10, warmup=len(v) - 5)
    # a warmup as long as the record or longer: said so, not as a negative count
    for warmup in (len(v), 4 * len(v)):
        with pytest.raises(ValueError, match=f"warmup of {warmup} samples leaves none of"):
            sopi.fit_play(v, y, n=10, warmup=warmup)
    with pytest.raises(ValueError, match=r"(?i)warmup"):
        sopi.fit_play(v, y, warmup=-1)
    with pytest.raises(ValueError, match=r"(?i)\bn\b"):
        sopi.fit_play(v, y, n=0)
    with pytest.raises(TypeError, match=r"(?i)\bn\b"):
        sopi.fit_play(v, y, n=2.5)


def test_too_few_samples_counts_the_thresholds_and_zones_given():
    # the operators a fit has are the thresholds given, not n (a fit of more unknowns
    # than samples took minutes); and the modified fit's dead zones count too
    v, y = good_data()
    many = np.linspace(0.1, 30.0, len(v))
    for fit in (
        lambda: sopi.fit_play(v, y, thresholds=many),
        lambda: sopi.fit(v, y, model="play", thresholds=many),
        lambda: sopi.fit(v, y, model="generalized", thresholds=many),
        lambda: sopi.fit(v, y, model="rate-dependent", thresholds=many, fs=1e3),
        lambda: sopi.fit(v, y, model="modified", n=3, dead_zones=np.linspace(-9, 9, len(v))),
        lambda: sopi.fit(v[:40], y[:40], model="modified", n=3, zones=20),
    ):
        with pytest.raises(ValueError, match=r"(?i)too few samples"):
            fit()
    with pytest.raises(sopi.ParameterError, match="zones = 100 per side"):
        sopi.fit(v, y, model="modified", n=3, zones=100)


def test_modified_fit_names_the_thresholds_as_given():
    # the fit scales its data to their ranges; its messages named the scaled values
    v, y = good_data()
    with pytest.raises(ValueError, match="element 0 is -1$"):
        sopi.fit(v, y, model="modified", thresholds=[-1.0, 2.0])
    with pytest.raises(ValueError, match=r"element 1 \(1\) does not exceed element 0 \(2\)"):
        sopi.fit(v, y, model="modified", thresholds=[2.0, 1.0])


def test_unknown_family():
    v, y = good_data()
    with pytest.raises(ValueError, match=r"(?i)family"):
        sopi.fit_play(v, y, family="gaussian")


def test_thresholds_with_exponential_family():
    v, y = good_data()
    with pytest.raises(ValueError, match=r"(?i)thresholds"):
        sopi.fit_play(v, y, family="exponential", thresholds=[1.0, 2.0, 3.0])


def test_bad_thresholds():
    v, y = good_data()
    with pytest.raises(ValueError, match=r"(?i)increasing|threshold"):
        sopi.fit_play(v, y, thresholds=[3.0, 2.0, 1.0])
    with pytest.raises(ValueError, match=r"(?i)finite|threshold"):
        sopi.fit_play(v, y, thresholds=[1.0, np.nan, 3.0])


def test_wrong_types():
    v, y = good_data()
    with pytest.raises(TypeError, match=r"(?i)\bv\b"):
        sopi.fit_play(["a", "b", "c"], y[:3])
    with pytest.raises(ValueError, match=r"(?i)\by\b.*1-D"):
        sopi.fit_play(v, np.stack([y, y]))


def test_loaded_fit_keeps_zero_error_figures(tmp_path):
    # 0.0 is a number, not a missing value: it must not come back as NaN
    comp = table_plant().compensator()
    sopi.LoadedFit(comp, 1.5, -2.0, "compensator", 0.0, 0.0).save(tmp_path / "c.json")
    back = sopi.load(tmp_path / "c.json")
    assert back.peak_percent_error == 0.0 and back.norm_percent_error == 0.0
    assert (back.input_offset, back.output_offset, back.kind) == (1.5, -2.0, "compensator")
    assert back.model == comp


@pytest.mark.parametrize("family", ["free", "exponential"])
@pytest.mark.parametrize(("v_scale", "y_scale"), [(1e-9, 1.0), (1.0, 1e-12), (1e9, 1e-6)])
def test_fits_do_not_depend_on_the_data_units(family, v_scale, y_scale):
    # kV or nV in, metres or picometres out: the same fit, its parameters scaled
    v, y = good_data()
    plain = sopi.fit_play(v, y, n=6, family=family)
    scaled = sopi.fit_play(v * v_scale, y * y_scale, n=6, family=family)
    assert scaled.norm_percent_error == pytest.approx(plain.norm_percent_error, rel=1e-3)
    gain = y_scale / v_scale
    np.testing.assert_allclose(scaled.model.thresholds, plain.model.thresholds * v_scale, rtol=1e-3)
    np.testing.assert_allclose(scaled.model.q, plain.model.q * gain, rtol=1e-3)


def test_fits_refuse_samples_whose_squares_overflow_and_bad_offsets():
    v, y = good_data()
    for args in ((v * 1e200, y), (v, y * 1e160), (v * 1e-200, y), (v * 1e-160, y * 1e-200)):
        with pytest.raises(sopi.ParameterError, match="rescale"):
            sopi.fit_play(*args)
        with pytest.raises(sopi.ParameterError, match="rescale"):
            sopi.fit(*args, model="kp", levels=5)
    with pytest.raises(sopi.ParameterError, match="input_offset"):
        sopi.fit_play(v, y, input_offset=1e308)
    for bad in (np.nan, np.inf):
        with pytest.raises(sopi.NonFiniteError, match="input_offset"):
            sopi.fit_play(v, y, input_offset=bad)
        with pytest.raises(sopi.NonFiniteError, match="input_offset"):
            sopi.fit(v, y, model="bouc-wen", input_offset=bad)
    # pure noise at any scale is refused, not fitted (the correlation must not overflow)
    noise = np.random.default_rng(3).standard_normal(len(v))
    for scale in (1e-140, 1e-100, 1e100):
        with pytest.raises(sopi.IdentificationError, match="does not follow"):
            sopi.fit_play(v * scale, noise * scale, n=5)


def test_non_finite_seconds_and_sample_rates_are_parameter_errors():
    v, y = good_data()
    for warmup_s, fs in ((np.inf, 500.0), (np.nan, 500.0), (-1.0, 500.0), (1e300, 500.0)):
        with pytest.raises(sopi.ParameterError, match="warmup_s"):
            sopi.fit_play(v, y, warmup_s=warmup_s, fs=fs)
    for fs in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(sopi.ParameterError, match="fs must be a positive, finite"):
            sopi.fit_play(v, y, warmup_s=0.1, fs=fs)
        with pytest.raises(sopi.ParameterError, match="fs must be a positive, finite"):
            sopi.fit(v, y, model="play", fs=fs, creep=2)
        with pytest.raises(sopi.ParameterError, match="fs must be a positive, finite"):
            sopi.fit(v, y, model="rate-dependent", fs=fs)


@pytest.mark.parametrize("warmup", ["infs", "nans", "1e400s", "infms"])
def test_the_cli_refuses_non_finite_warmups_in_one_line(tmp_path, capsys, warmup):
    from sopi.cli import main

    v, y = good_data()
    path = tmp_path / "m.csv"
    sopi.io.write(path, sopi.io.Measurement(v, y, fs=1000.0))
    for command in (["fit", str(path), "-o", str(tmp_path / "f.json")], ["plot", str(path)]):
        if command[0] == "plot":
            command += ["-o", str(tmp_path / "p.png")]
        assert main([*command, "--warmup", warmup]) == 1
        err = capsys.readouterr().err
        assert "--warmup" in err and "Traceback" not in err and "internal" not in err


def test_flags_are_true_or_false():
    # "no" is not False: a flag that is not a bool is a TypeError naming it
    v, y = good_data()
    for model, flag in (
        ("play", "offset"),
        ("kp", "offset"),
        ("kp", "linear"),
        ("preisach", "linear"),
        ("modified", "refine"),
    ):
        with pytest.raises(TypeError, match=f"{flag} must be True or False"):
            sopi.fit(v, y, model=model, **{flag: "no"})
    with pytest.raises(TypeError, match="offset must be True or False"):
        sopi.fit_play(v, y, offset=None)
    assert sopi.fit(v, y, model="kp", levels=5, linear=np.bool_(False)).model.q == 0.0


def test_thresholds_next_to_each_other_fit_without_linalg_errors():
    # collinear operator columns: a diagonal of the slope form's Gram matrix cancelled
    # below zero, and numpy's eigh failed on the NaN of its square root
    rng = np.random.default_rng(0)
    knots = rng.uniform(-3000, 3000, 22)
    v = np.interp(np.linspace(0, 21, 1000), np.arange(22), knots)
    y = sopi.PlayModel([500.0, 1000.0], [0.5, 1.0], 1.0)(v)
    close = [1.4554425309821815]
    for k in range(40):
        close.append(np.nextafter(close[-1], 3.0) if k % 2 else close[-1] + 4e-16)
    for r in ([1e-6, 1e3], [1.0, 1.0 + 1e-9, 2.0], close + [1e3]):
        f = sopi.fit_play(v, y, thresholds=r, input_offset=0.0)
        assert np.all(np.isfinite(f.model.weights))
        f.model.compensator()  # invertible, as every free fit


@pytest.mark.parametrize("creep", [False, True], ids=["play", "play-with-creep"])
def test_operators_still_past_the_warmup_get_weight_zero(creep):
    """After a warmup that alone moved them, operators held still are constants to the fit,
    as the offset is: their weights are not determined, so the fit leaves them at 0 (the
    creep fit had traded weights of 55 against an offset of -1974)."""
    fs = 1000.0
    v, _ = steps_then_sine(fs)
    y = sopi.SimulatedActuator(seed=1, creep=0.03).measure(v, fs)
    f = sopi.fit(v, y, fs=fs, warmup_s=1.0, creep=creep)
    h = f.model.hysteresis if creep else f.model
    still = np.ptp(h.operators(v - f.input_offset)[1000:], axis=0) == 0
    assert still.sum() >= 3  # the record's shape: thresholds above 40 move only at first
    assert np.all(h.weights[still] == 0.0) and np.count_nonzero(h.weights[~still]) >= 3
    assert abs(f.output_offset) < 5.0
    # thresholds no sample reaches are still everywhere: weight 0 as well
    g = sopi.fit_play(v, y, thresholds=[0.0, 10.0, 20.0, 500.0])
    assert g.model.thresholds[-1] == 500.0 and g.model.weights[-1] == 0.0
    assert np.all(g.model.weights[:-1] != 0.0)


@pytest.mark.parametrize("family", ["generalized", "modified"])
def test_other_families_give_still_operators_weight_zero(family):
    """The generalized and modified fits gave operators held still past the warmup weights
    of 7-24: the record fitted alike, but an unseen input that moved them was mispredicted
    by 27 um and compensated 30 times worse than by a gain (found by audit)."""
    fs = 1000.0
    t = np.arange(4000) / fs
    v, y = steps_then_sine(fs)
    f = sopi.fit(v, y, model=family, warmup_s=1.0, fs=fs)
    u = v - f.input_offset
    if family == "generalized":
        inner, x = f.model.inner, f.model.envelope_output(u)
    else:
        inner, x = f.model.plant, u
    still = np.ptp(inner.operators(x)[1000:], axis=0) == 0
    assert still.sum() >= 3
    assert np.all(inner.weights[still] == 0.0) and np.count_nonzero(inner.weights[~still]) >= 3
    # a sine over the record's range, which moves every operator: predicted as well as
    # the play fit does (it was 70 times worse)
    w = 40 + 39 * np.sin(2 * np.pi * 1.3 * t)
    truth = sopi.SimulatedActuator(seed=2).measure(w, fs)[1000:]
    play = sopi.fit(v, y, warmup_s=1.0, fs=fs)
    err = np.sqrt(np.mean((f.predict(w)[1000:] - truth) ** 2))
    assert err < 1.5 * np.sqrt(np.mean((play.predict(w)[1000:] - truth) ** 2)), err


def test_operators_the_record_barely_moves_get_weight_zero():
    """An operator of the spread thresholds that the scored record moved by 0.35 % of the
    input's span took weight -0.99 (q = 0.53): the record fitted alike, but compensated
    targets tracked 18 times worse than with a plain gain (found by audit). Operators
    moving by less than `MIN_MOVE` (5 %) are left at 0, as still ones (this one, below
    1 %, was the first case found); given thresholds are kept."""
    fs, t_end = 1000.0, 4.2486
    t = np.arange(0, t_end, 1 / fs)
    shape = 0.7 * np.sin(2 * np.pi * 5 * t) + 0.3 * np.sin(2 * np.pi * 11.5 * t + 5.01387103)
    v = 46.955 + 15.345 * (1 - 0.5 * t / t_end) * shape
    y = sopi.SimulatedActuator(seed=704, noise=0.03).measure(v, fs)
    f = sopi.fit(v, y, warmup=110, n=20)
    moved = np.ptp(f.model.operators(v - f.input_offset)[110:], axis=0) / np.ptp(v[110:])
    small = (moved > 0) & (moved < 0.01)
    assert small.sum() >= 1  # the record's shape
    assert np.all(f.model.weights[moved < 0.01] == 0.0)
    lo, hi = f.output_range
    mid, h = (lo + hi) / 2, (hi - lo) / 2.2
    yd = mid + 0.45 * h * np.sin(2 * np.pi * 7.47 * t + 1) * (
        0.6 + 0.4 * np.cos(2 * np.pi * 0.3 * t)
    )
    tracked = sopi.SimulatedActuator(seed=5, noise=0.03).measure(f.compensate(yd), fs)
    k, b = np.polyfit(v[110:], y[110:], 1)
    plain = sopi.SimulatedActuator(seed=5, noise=0.03).measure((yd - b) / k, fs)
    rms = lambda e: np.sqrt(np.mean(e[110:] ** 2))  # noqa: E731
    assert rms(tracked - yd) < rms(plain - yd)
    # the same thresholds given: every one that moves is fitted
    g = sopi.fit(v, y, warmup=110, thresholds=f.model.thresholds)
    assert np.all(g.model.weights[small] != 0.0)
    # with creep lags too, on either side (on the output it had kept -0.96; found by review)
    for side in ("input", "output"):
        with pytest.warns(sopi.IdentificationWarning, match="holds still nowhere"):
            c = sopi.fit(v, y, warmup=110, n=20, fs=fs, creep=3, creep_on=side)
        assert np.all(c.model.hysteresis.weights[moved < 0.01] == 0.0), side


def _one_way(F: np.ndarray) -> np.ndarray:
    """Which columns of F move one way only (never both up and down)."""
    steps = np.diff(F, axis=0)
    return ~(np.any(steps > 0, axis=0) & np.any(steps < 0, axis=0))


def test_operators_only_the_first_excursion_moves_get_weight_zero():
    """On a short, decaying record with a sensor lag (found by a random end-to-end audit)
    the modified fit's play operator that the scored samples moved one way only, by 1.3 %
    of the span, took 0.85 of q, and the compensator tracked 3.7 times worse than a plain
    gain. Operators that move one way only by less than `MIN_ONE_WAY` (10 %) are left at
    0: about a gain's error here."""
    from sopi.identify import MIN_MOVE, MIN_ONE_WAY

    fs, t_end, lag, warmup = 5000.0, 4.0113388117787085, 3, 2510
    t = np.arange(0, t_end, 1 / fs)
    shape = 0.7 * np.sin(2 * np.pi * t) + 0.3 * np.sin(2 * np.pi * 2.3 * t + 3.3763606)
    v = 57.80112965981649 + 19.916254378353493 * (1 - 0.5 * t / t_end) * shape

    def stage(u, seed):  # the simulated stage, read by a sensor `lag` samples late
        y = sopi.SimulatedActuator(seed=seed).measure(u, fs)
        return np.concatenate([np.full(lag, y[0]), y[:-lag]])

    y = stage(v, 477)
    f = sopi.fit(v, y, model="modified", warmup=warmup, lag=lag, n=10)
    play = f.model.plant
    F = play.operators(v - f.input_offset)[warmup:]
    moved = np.ptp(F, axis=0) / np.ptp(v[warmup:])
    one_way = _one_way(F) & (moved < MIN_ONE_WAY)
    assert np.any(one_way & (moved > MIN_MOVE))  # the record's shape
    assert np.all(np.asarray(play.weights)[one_way | (moved < MIN_MOVE)] == 0.0)
    lo, hi = f.output_range
    mid, h = (lo + hi) / 2, (hi - lo) / 2.2
    yd = mid + 0.45 * h * np.sin(2 * np.pi * 1.3 * t + 1) * (
        0.6 + 0.4 * np.cos(2 * np.pi * 0.3 * t)
    )
    k, b = np.polyfit(v[warmup:-lag], y[warmup + lag :], 1)
    gain = (yd - b) / k
    rms = lambda e: np.sqrt(np.mean(e[warmup:] ** 2))  # noqa: E731
    tracked = rms(stage(f.compensate(yd), 484) - yd)
    plain = rms(stage(np.concatenate([gain[lag:], np.full(lag, gain[-1])]), 484) - yd)
    assert tracked < 1.2 * plain, (tracked, plain)


def test_operators_every_cycle_moves_both_ways_keep_their_weights():
    """On a steady record the operators at its reach move by a few % of the span, but
    both ways, every cycle: the record determines them, and the fit keeps them (dropping
    every operator below 5 % had cost the shipped recording's fit without its sensor lag
    22 % of its accuracy)."""
    from sopi.identify import MIN_ONE_WAY

    fs = 2000.0
    t = np.arange(0, 6.0, 1 / fs)
    v = 50 + 40 * np.sin(2 * np.pi * t) * (1 - 0.05 * np.sin(2 * np.pi * 0.17 * t))
    y = sopi.SimulatedActuator(seed=3).measure(v, fs)
    f = sopi.fit(v, y, warmup=1000, n=20)
    F = f.model.operators(v - f.input_offset)[1000:]
    moved = np.ptp(F, axis=0) / np.ptp(v[1000:])
    few = (moved > 0.01) & (moved < MIN_ONE_WAY)
    assert np.any(few) and not np.any(_one_way(F) & few)  # the record's shape
    assert np.all(np.asarray(f.model.weights)[few] != 0.0)


def test_a_record_of_less_than_two_cycles_warns_every_family():
    """Fits on fewer than two cycles past the warmup compensated other trajectories worse
    than a plain gain in 8 of 36 random simulated records (9 of 144 on more): the fit
    says so, naming the count and pointing at the caller's line; two cycles or more
    fit without it."""
    fs = 1000.0
    t = np.arange(0, 3.0, 1 / fs)
    v = 50 + 30 * np.sin(2 * np.pi * 0.5 * t) * (1 - 0.2 * t / 3)  # 1.5 cycles: 3 turns
    y = sopi.SimulatedActuator(seed=4).measure(v, fs)
    for model in ("play", "modified", "preisach", "bouc-wen"):
        with pytest.warns(sopi.IdentificationWarning, match="turns 3 times") as caught:
            sopi.fit(v, y, model=model)
        assert caught[0].filename == __file__, model
    with pytest.warns(sopi.IdentificationWarning, match="turns 3 times"):
        sopi.fit_play(v, y, n=5)
    steady = 50 + 30 * np.sin(2 * np.pi * 1.0 * t)  # 3 cycles
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sopi.fit(steady, sopi.SimulatedActuator(seed=4).measure(steady, fs))


@pytest.mark.filterwarnings("ignore:the input turns:sopi.IdentificationWarning")  # a short record
def test_the_rate_dependent_fit_leaves_barely_moved_operators_at_zero():
    """Its operators, thresholds grown by the rate, move no more than the play model's:
    on this record (found by audit) the two last moved by 0.3 % and 0 % of the span past
    the warmup and took weights 1.4 and 2.3, and the compensator tracked 24 times worse
    than a gain."""
    fs, t_end = 10000.0, 3.82941090920103
    t = np.arange(0, t_end, 1 / fs)
    shape = 0.7 * np.sin(np.pi * t) + 0.3 * np.sin(2 * np.pi * 1.15 * t + 4.917027907058068)
    v = 51.3874029297819 + 30.31407993291924 * (1 - 0.5 * t / t_end) * shape
    y = sopi.SimulatedActuator(seed=730, noise=0.003).measure(v, fs)
    f = sopi.fit(v, y, model="rate-dependent", warmup=9573, n=5, fs=fs)
    play = sopi.fit(v, y, warmup=9573, n=5)
    assert np.array_equal(f.model.thresholds, play.model.thresholds)
    moved = np.ptp(play.model.operators(v - play.input_offset)[9573:], axis=0) / np.ptp(v[9573:])
    assert np.count_nonzero(moved < 0.01) == 2
    assert np.all(f.model.weights[moved < 0.01] == 0.0)
    assert np.all(f.model.weights <= 0.2)


def test_without_an_offset_a_still_operator_is_the_fits_constant():
    """With offset=False an operator still over the fitted samples is the only constant
    column, so its weight is determined: the fit keeps it and recovers the plant."""
    plant = sopi.PlayModel([1.0, 3.0], [0.3, 0.4], 1.0)
    k = np.arange(3000)
    u = np.concatenate([np.linspace(0, 10, 500), 8 + 2 * np.cos(2 * np.pi * k / 400)])
    f = sopi.fit_play(
        u, plant(u), thresholds=[1.0, 3.0], offset=False, warmup=500, input_offset=0.0
    )
    np.testing.assert_allclose(f.model.weights, [0.3, 0.4], rtol=1e-9)
    assert f.model.q == pytest.approx(1.0, rel=1e-9)
