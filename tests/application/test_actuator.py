"""The simulated piezo stage (`sopi.SimulatedActuator`) and the issue's end-to-end demand:
identify a POPI on the stage and cancel its hysteresis with the exact inverse.

Expected values come from the issue (12-16 % uncompensated peak error, about 1 um/V,
2.9 kHz resonance, 3 nm noise), from second-order-system and first-order-lag formulas
written out here, or from comparing two sopi paths that must agree (measure vs stream).
"""

import math
import warnings

import numpy as np
import pytest
from reference import shoelace_area

import sopi
from sopi.metrics import loop_orientation

OFFSET = 50.0  # V: the middle of a 0-100 V stage (and um, at 1 um/V)
FS = 10_000.0

CHAPTER_3 = {
    "40 sin(2 pi t)": lambda t: 40.0 * np.sin(2 * np.pi * t),
    "40 sin(10 pi t)": lambda t: 40.0 * np.sin(10 * np.pi * t),
    "5 sin(pi t) + 35 sin(2 pi t)": lambda t: (
        5.0 * np.sin(np.pi * t) + 35.0 * np.sin(2 * np.pi * t)
    ),
}


def times(duration, fs=FS):
    return np.arange(int(round(duration * fs))) / fs


def peak_percent(y, s):
    """100 max|(y - 50) - s| / max|s|, computed here (not by sopi.metrics)."""
    return 100.0 * np.max(np.abs((y - OFFSET) - s)) / np.max(np.abs(s))


def sine_loop(freq, fs=FS, periods=3, **options):
    """The stage under 50 + 40 sin(2 pi f t) (noise 0): (s, y, slice of the last period)."""
    stage = sopi.SimulatedActuator(noise=0.0, **options)
    n = int(round(periods * fs / freq))
    s = 40.0 * np.sin(2 * np.pi * freq * np.arange(n) / fs)
    y = stage.measure(OFFSET + s, fs)
    return s, y, slice(n - int(round(fs / freq)), n)


# -- measure and stream agree -----------------------------------------------------------
ALL_PATHS = {"sensor_offset": 3.0, "amplifier_gain": 1.1, "bandwidth": 300.0, "creep": 0.02}


@pytest.mark.parametrize("options", [{}, ALL_PATHS], ids=["default", "all-filters"])
def test_measure_equals_stream_step_sample_by_sample(options):
    stage = sopi.SimulatedActuator(seed=3, **options)
    t = times(0.3)
    v = OFFSET + 40.0 * np.sin(2 * np.pi * 5 * t)
    expected = stage.measure(v, FS)
    stream = stage.stream(FS)
    got = []
    for x in v:
        y = stream.step(x)
        assert isinstance(y, float)
        got.append(y)
    assert np.array_equal(np.array(got), expected)


@pytest.mark.parametrize("block_seed", [0, 1, 2])
@pytest.mark.parametrize("options", [{}, ALL_PATHS], ids=["default", "all-filters"])
def test_measure_equals_stream_process_in_random_blocks(options, block_seed):
    stage = sopi.SimulatedActuator(seed=5, **options)
    t = times(1.0)
    v = OFFSET + 5.0 * np.sin(np.pi * t) + 35.0 * np.sin(2 * np.pi * t)
    expected = stage.measure(v, FS)
    rng = np.random.default_rng(block_seed)
    cuts = np.sort(rng.integers(0, len(v), size=25))  # repeated cuts give empty blocks
    stream = stage.stream(FS)
    got = np.concatenate([stream.process(block) for block in np.split(v, cuts)])
    assert np.array_equal(got, expected)


def test_stream_mixes_step_and_process():
    stage = sopi.SimulatedActuator(seed=1)
    v = OFFSET + 30.0 * np.sin(2 * np.pi * 3 * times(0.2))
    stream = stage.stream(FS)
    head = stream.process(v[:700])
    middle = np.array([stream.step(x) for x in v[700:750]])
    tail = stream.process(v[750:])
    assert np.array_equal(np.concatenate([head, middle, tail]), stage.measure(v, FS))


def test_stream_starts_from_rest_each_time():
    stage = sopi.SimulatedActuator(seed=2)
    v = OFFSET + 20.0 * np.sin(2 * np.pi * times(0.1))
    first = stage.stream(FS).process(v)
    second = stage.stream(FS).process(v)
    assert np.array_equal(first, second)


# -- noise --------------------------------------------------------------------------------
def test_same_seed_reproduces_and_another_seed_changes_the_noise():
    t = times(2.0)
    v = OFFSET + 40.0 * np.sin(2 * np.pi * t)
    y0 = sopi.SimulatedActuator(seed=7).measure(v, FS)
    assert np.array_equal(sopi.SimulatedActuator(seed=7).measure(v, FS), y0)
    stage = sopi.SimulatedActuator(seed=7)
    assert np.array_equal(stage.measure(v, FS), stage.measure(v, FS))  # repeatable
    y1 = sopi.SimulatedActuator(seed=8).measure(v, FS)
    assert not np.array_equal(y1, y0)
    clean = sopi.SimulatedActuator(noise=0.0).measure(v, FS)
    n0, n1 = y0 - clean, y1 - clean
    # independent noise: uncorrelated, but both of the same size
    assert abs(np.corrcoef(n0, n1)[0, 1]) < 0.05
    assert np.std(n1) == pytest.approx(np.std(n0), rel=0.1)


def test_noise_free_output_is_deterministic():
    t = times(1.0)
    v = OFFSET + 40.0 * np.sin(2 * np.pi * t)
    a = sopi.SimulatedActuator(seed=1, noise=0.0).measure(v, FS)
    b = sopi.SimulatedActuator(seed=99, noise=0.0).measure(v, FS)
    assert np.array_equal(a, b)
    assert np.array_equal(a, sopi.SimulatedActuator(seed=1, noise=0.0).measure(v, FS))


@pytest.mark.parametrize("noise", [None, 0.02])
def test_noise_std_matches_the_option(noise):
    options = {} if noise is None else {"noise": noise}
    stage = sopi.SimulatedActuator(seed=4, **options)
    expected = 0.003 if noise is None else noise
    assert stage.options.noise == expected  # the default: 3 nm, as documented
    t = times(3.0)
    v = OFFSET + 40.0 * np.sin(2 * np.pi * t)
    clean = sopi.SimulatedActuator(seed=4, noise=0.0).measure(v, FS)
    diff = stage.measure(v, FS) - clean
    assert np.std(diff) == pytest.approx(expected, rel=0.1)
    assert abs(np.mean(diff)) < 5 * expected / math.sqrt(len(diff))  # white, zero mean
    # white: neighbouring samples uncorrelated
    assert abs(np.corrcoef(diff[:-1], diff[1:])[0, 1]) < 0.05


# -- the P-753.31C-like behaviour -----------------------------------------------------------
@pytest.mark.parametrize("name", list(CHAPTER_3))
def test_uncompensated_peak_error_is_12_to_16_percent(name):
    t = times(3.0)
    s = CHAPTER_3[name](t)
    y = sopi.SimulatedActuator().measure(OFFSET + s, FS)
    k = t >= 1.0
    error = peak_percent(y[k], s[k])
    assert 12.0 <= error <= 16.0, f"{name}: {error:.2f} %"


def test_loops_are_counterclockwise_at_about_one_micrometre_per_volt():
    t = times(3.0)
    s = 40.0 * np.sin(2 * np.pi * t)
    v = OFFSET + s
    y = sopi.SimulatedActuator().measure(v, FS)
    k = t >= 1.0
    assert loop_orientation(v[k], y[k]) == "counterclockwise"
    last = t >= 2.0  # exactly one period: a closed loop
    area = shoelace_area(v[last] - OFFSET, y[last] - y[last].mean())
    assert area > 0.0
    # the loop encloses a real area: 12-16 % peak error of a 40 V sine is ~5 um wide
    assert area > 100.0
    slope, _ = np.polyfit(v[k], y[k], 1)
    assert 0.9 <= slope <= 1.1, slope
    # and the stage really moves about 1 um per volt over the stroke
    assert np.ptp(y[k]) == pytest.approx(np.ptp(v[k]), rel=0.1)


def test_hysteresis_is_rate_independent_at_low_rate():
    s1, y1, l1 = sine_loop(0.5)
    s2, y2, l2 = sine_loop(1.0)
    e1 = peak_percent(y1[l1], s1[l1])
    e2 = peak_percent(y2[l2], s2[l2])
    assert 12.0 <= e1 <= 16.0
    assert e1 == pytest.approx(e2, abs=0.1)
    # the same voltage samples at half the rate and half the sample rate: the same loop
    s3, y3, l3 = sine_loop(0.5, fs=FS / 2)
    assert np.array_equal(s3, s2)
    assert np.max(np.abs(y3[l3] - y2[l2])) < 0.01


def test_step_response_rings_at_the_resonance():
    fs = 200_000.0
    stage = sopi.SimulatedActuator(noise=0.0)
    o = stage.options
    assert o.resonance == 2900.0
    y = stage.measure(np.full(int(0.03 * fs), 10.0), fs)
    final = y[-1]
    e = y - final
    k = np.flatnonzero(np.sign(e[:-1]) != np.sign(e[1:]))
    assert len(k) >= 20
    crossings = (k + e[k] / (e[k] - e[k + 1])) / fs  # linear interpolation
    half_periods = np.diff(crossings[:21])
    f_ring = 1.0 / (2.0 * np.mean(half_periods))
    assert f_ring == pytest.approx(2900.0, rel=0.05)
    damped = o.resonance * math.sqrt(1 - o.damping**2)
    assert f_ring == pytest.approx(damped, rel=0.01)
    # overshoot of a second-order system with damping ratio zeta
    zeta = o.damping
    overshoot = (np.max(y) - final) / final
    assert overshoot == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=0.02)


def test_resonance_option_moves_the_ringing():
    fs = 200_000.0
    y = sopi.SimulatedActuator(noise=0.0, resonance=1500.0).measure(np.full(6000, 10.0), fs)
    e = y - y[-1]
    k = np.flatnonzero(np.sign(e[:-1]) != np.sign(e[1:]))
    crossings = (k + e[k] / (e[k] - e[k + 1])) / fs
    f_ring = 1.0 / (2.0 * np.mean(np.diff(crossings[:11])))
    assert f_ring == pytest.approx(1500.0, rel=0.05)


def test_bandwidth_makes_the_loops_widen_with_rate():
    def width(freq, bandwidth):
        s, y, last = sine_loop(freq, bandwidth=bandwidth)
        return shoelace_area(s[last], y[last] - y[last].mean())

    ideal_slow, ideal_fast = width(1.0, None), width(20.0, None)
    lag_slow, lag_fast = width(1.0, 100.0), width(20.0, 100.0)
    assert ideal_fast / ideal_slow < 1.2  # nearly rate-independent without it
    assert lag_fast / lag_slow > 2.0  # rate-dependent with it
    assert lag_fast > 2.0 * ideal_fast
    assert lag_slow == pytest.approx(ideal_slow, rel=0.25)


def test_creep_keeps_the_output_rising_after_a_step():
    fs = 1000.0
    c, taus = 0.03, (0.1, 1.0, 10.0)
    v = np.full(int(5 * fs) + 1, 50.0)
    y = sopi.SimulatedActuator(noise=0.0, creep=c, creep_times=taus).measure(v, fs)
    y_half, y_five = y[int(0.5 * fs)], y[int(5 * fs)]
    assert y_five > y_half + 0.1
    assert np.all(np.diff(y[int(0.1 * fs) :]) > 0)  # monotone rise once the ringing is gone

    def relaxed(t):  # 1 + sum of equal shares c/3 of first-order relaxations
        return 1 + sum(c / len(taus) * (1 - math.exp(-t / tau)) for tau in taus)

    assert y_five / y_half == pytest.approx(relaxed(5.0) / relaxed(0.5), rel=1e-4)
    flat = sopi.SimulatedActuator(noise=0.0).measure(v, fs)
    assert flat[int(5 * fs)] == pytest.approx(flat[int(0.5 * fs)], abs=1e-9)


def test_saturation_clips_the_command():
    t = times(0.5)
    ramp = 200.0 * np.sin(np.pi * t) ** 2
    stage = sopi.SimulatedActuator(noise=0.0)
    assert stage.options.saturation == (-20.0, 120.0)
    assert np.array_equal(
        stage.measure(np.full(100, 200.0), FS), stage.measure(np.full(100, 120.0), FS)
    )
    assert np.array_equal(stage.measure(ramp, FS), stage.measure(np.minimum(ramp, 120.0), FS))
    assert np.array_equal(stage.measure(-ramp, FS), stage.measure(np.maximum(-ramp, -20.0), FS))
    free = sopi.SimulatedActuator(noise=0.0, saturation=None)
    assert free.measure(np.full(100, 200.0), FS)[-1] > free.measure(np.full(100, 120.0), FS)[-1]


# -- bad options and inputs --------------------------------------------------------------
def test_unknown_option_is_a_type_error():
    with pytest.raises(TypeError, match="nosie"):
        sopi.SimulatedActuator(nosie=0.01)


@pytest.mark.parametrize(
    "options, name",
    [
        ({"saturation": "a"}, "saturation"),  # had raised IndexError
        ({"saturation": 0.0}, "saturation"),  # "'float' object is not subscriptable"
        ({"saturation": (0.0, "x")}, "saturation"),
        ({"creep_times": 1.0}, "creep_times"),
        ({"creep_times": (1.0, "a")}, "creep_times"),
        ({"bandwidth": [1.0, 2.0]}, "bandwidth"),
        ({"creep": "big"}, "creep"),
        ({"saturation": [1.0, [2.0, 3.0]]}, "saturation"),  # ragged: numpy's ValueError
        ({"creep_times": ((0.1,), (1.0, 2.0))}, "creep_times"),
    ],
)
def test_options_of_the_wrong_type_are_type_errors_naming_them(options, name):
    with pytest.raises(TypeError, match=name):
        sopi.SimulatedActuator(**options)


def test_array_options_are_taken_as_sequences():
    v = 50 + 40 * np.sin(np.linspace(0, 6, 300))
    plain = sopi.SimulatedActuator(saturation=(-20.0, 120.0), creep=0.02, creep_times=(0.1, 1.0))
    arrays = sopi.SimulatedActuator(
        saturation=np.array([-20.0, 120.0]), creep=0.02, creep_times=np.array([0.1, 1.0])
    )
    assert np.array_equal(plain.measure(v, 100.0), arrays.measure(v, 100.0))
    # kept as tuples of floats: equal, hashable, not the caller's array
    assert arrays.options == plain.options and hash(arrays.options) == hash(plain.options)
    assert arrays.options.saturation == (-20.0, 120.0)
    # the numbers as floats too (a 0-d array had been kept)
    zero_d = sopi.SimulatedActuator(d=np.array(1.06), bandwidth=np.float32(500.0))
    assert type(zero_d.options.d) is float and type(zero_d.options.bandwidth) is float
    hash(zero_d.options)
    with pytest.raises(TypeError, match="d must be a real number"):
        sopi.ActuatorOptions(d="x")


@pytest.mark.parametrize(
    "options",
    [
        {"noise": -0.001},
        {"noise": math.nan},
        {"damping": 0.0},
        {"damping": -0.1},
        {"resonance": 0.0},
        {"saturation": (120.0, -20.0)},
        {"saturation": (50.0, 50.0)},
        {"bandwidth": 0.0},
        {"bandwidth": -10.0},
        {"creep": -0.01},
        {"creep_times": (1.0, 0.0)},
        {"d": math.inf},
    ],
)
def test_bad_option_values_are_value_errors(options):
    with pytest.raises(ValueError):
        sopi.SimulatedActuator(**options)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_voltage_is_a_value_error(bad):
    stage = sopi.SimulatedActuator()
    v = np.linspace(0.0, 10.0, 50)
    v[20] = bad
    with pytest.raises(ValueError, match="finite"):
        stage.measure(v, FS)
    with pytest.raises(ValueError, match="finite"):
        stage.stream(FS).process(v)
    with pytest.raises(ValueError, match="finite"):
        stage.stream(FS).step(bad)


@pytest.mark.parametrize("fs", [0.0, -1000.0, math.nan, math.inf])
def test_bad_sample_rate_is_a_value_error(fs):
    stage = sopi.SimulatedActuator()
    with pytest.raises(ValueError, match="fs"):
        stage.measure(np.ones(10), fs)
    with pytest.raises(ValueError, match="fs"):
        stage.stream(fs)


def test_two_dimensional_voltage_is_rejected():
    with pytest.raises(ValueError):
        sopi.SimulatedActuator().measure(np.ones((10, 2)), FS)


def test_the_actuator_is_a_stage():
    assert isinstance(sopi.SimulatedActuator(), sopi.Stage)

    class Wrapper:  # a user's real stage: anything with measure(v, fs)
        def measure(self, v, fs):
            return np.asarray(v, dtype=float)

    assert isinstance(Wrapper(), sopi.Stage)
    assert not isinstance(object(), sopi.Stage)
    assert sopi.SimulatedActuator().measure([0.0, 1.0, 2.0], FS).shape == (3,)


# -- the hysteresis is not a Prandtl-Ishlinskii model -------------------------------------
def test_a_free_pi_fit_leaves_a_small_but_nonzero_error():
    fs = 5000.0
    t = times(3.0, fs)
    v = OFFSET + CHAPTER_3["5 sin(pi t) + 35 sin(2 pi t)"](t)
    y = sopi.SimulatedActuator(noise=0.0).measure(v, fs)
    warmup = int(0.5 * fs)
    fit = sopi.fit_play(v, y, n=20, warmup=warmup)
    error = 100 * np.max(np.abs(fit.prediction[warmup:] - y[warmup:])) / np.max(np.abs(y[warmup:]))
    assert error == pytest.approx(fit.peak_percent_error, rel=1e-9)
    assert 0.01 < error < 2.0, error


def test_minor_loops_are_not_congruent():
    """A PI model's minor loops between the same two input values have the same shape
    whatever the history (the play operators' congruency property); a Bouc-Wen stage's do
    not. The PI model on the same input is the control."""
    fs = 1000.0

    def ramp(a, b, duration):
        n = int(duration * fs)
        return a + (b - a) * np.arange(1, n + 1) / n

    cycle = [ramp(50, 60, 0.5), ramp(60, 40, 1.0), ramp(40, 50, 0.5)]
    minor = np.concatenate(cycle * 3)
    from_above = np.concatenate([ramp(0, 95, 2.0), ramp(95, 50, 1.0), minor])
    from_below = np.concatenate([ramp(0, 5, 2.0), ramp(5, 50, 1.0), minor])
    last = slice(len(from_above) - int(2 * fs), len(from_above))

    def shape_difference(model):
        a, b = model(from_above)[last], model(from_below)[last]
        return np.max(np.abs((a - a.mean()) - (b - b.mean()))), np.ptp(a)

    stage = sopi.SimulatedActuator(noise=0.0)
    diff, size = shape_difference(lambda v: stage.measure(v, fs))
    pi = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    pi_diff, pi_size = shape_difference(pi)
    assert pi_size > 5.0 and pi_diff < 1e-9  # the control: congruent
    assert size > 5.0
    assert diff > 2e-3 * size, (diff, size)


# -- the issue: identify on the stage, compensate exactly --------------------------------
@pytest.fixture(scope="module")
def identified():
    fs, duration = 5000.0, 3.0
    t = times(duration, fs)
    stage = sopi.SimulatedActuator(seed=11)
    warmup = int(0.5 * fs)
    v = OFFSET + CHAPTER_3["5 sin(pi t) + 35 sin(2 pi t)"](t)
    fit = sopi.fit_play(v, stage.measure(v, fs), n=20, warmup=warmup)
    return stage, fit, t, fs, warmup


@pytest.mark.parametrize("name", list(CHAPTER_3))
def test_exact_compensation_cuts_the_peak_error_at_least_four_times(identified, name):
    stage, fit, t, fs, warmup = identified
    s = CHAPTER_3[name](t)
    desired = OFFSET + s
    plain = stage.measure(desired, fs)
    # the sine at 40 leaves the range the fit saw: take the inverse beyond it, unclamped
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sopi.RangeWarning)
        command = fit.compensate(desired, limits=None)
    assert np.all(np.isfinite(command))
    compensated = stage.measure(command, fs)
    before = peak_percent(plain[warmup:], s[warmup:])
    after = peak_percent(compensated[warmup:], s[warmup:])
    assert 12.0 <= before <= 16.0
    assert after * 4 <= before, f"{name}: {before:.2f} % -> {after:.2f} %"
