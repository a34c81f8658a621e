"""Invalid input raises ValueError / TypeError with a message naming the problem;
valid array-likes of every kind are accepted and give the float64 result."""

import math
from decimal import Decimal
from fractions import Fraction

import numpy as np
import pytest
from reference import piecewise_monotone
from zoo import MODELS

import sopi

FINITE = r"(?i)finite|nan|inf"
INCREASING = r"(?i)increas"
LENGTH = r"(?i)length|size|shape|mismatch"
NEGATIVE = r"(?i)negative|>= ?0|nonnegative|non-negative|positive|> ?0"
DIMENSION = r"(?i)1-?d|one-dimensional|dimension|ndim|shape"
INVERT = r"(?i)invert|inverse"

R = [0.5, 1.0, 2.0]
P = [1.0, -0.5, 0.25]


def all_models():
    play = sopi.PlayModel(R, P, 0.5)
    stop = sopi.StopModel(R, P, 0.5)
    return {"play": play, "stop": stop, "series": sopi.series(play, stop)}


MODEL_KINDS = ["play", "stop", "series"]
BAD_SAMPLES = [math.nan, math.inf, -math.inf]


# ----------------------------------------------------------------------------- model inputs


@pytest.mark.parametrize("kind", MODEL_KINDS)
@pytest.mark.parametrize("bad", BAD_SAMPLES)
@pytest.mark.parametrize("where", [0, 3, -1])
def test_non_finite_samples_rejected(kind, bad, where):
    m = all_models()[kind]
    v = np.linspace(-3, 3, 10)
    v[where] = bad
    with pytest.raises(ValueError, match=FINITE):
        m(v)
    with pytest.raises(ValueError, match=FINITE):
        m.simulate(v)
    with pytest.raises(ValueError, match=FINITE):
        m.stream().process(v)
    if kind != "series":
        with pytest.raises(ValueError, match=FINITE):
            m.operators(v)
        with pytest.raises(ValueError, match=FINITE):
            m.initial_loading(np.abs(v))


@pytest.mark.parametrize("kind", MODEL_KINDS)
@pytest.mark.parametrize("shape", [(3, 4), (1, 5), (5, 1), (2, 2, 2)])
def test_non_1d_input_rejected(kind, shape):
    # 2-D input to a model is a block of channels (tests/test_channels.py); a stream,
    # operators and 3-D input take signals only
    m = all_models()[kind]
    v = np.ones(shape)
    if len(shape) == 3:
        with pytest.raises(ValueError, match=DIMENSION):
            m(v)
        with pytest.raises(ValueError, match=DIMENSION):
            m.simulate(v)
    with pytest.raises(ValueError, match=DIMENSION):
        m.stream().process(v)
    if kind != "series":
        with pytest.raises(ValueError, match=DIMENSION):
            m.operators(v)


@pytest.mark.parametrize("kind", MODEL_KINDS)
@pytest.mark.parametrize(
    "bad",
    [["a", "b"], "abc", None, np.array([1 + 2j, 3j]), [1.0, 2j], [1.0, None]],
    ids=["str-list", "str", "None", "complex-array", "complex-list", "None-in-list"],
)
def test_non_numeric_input_is_type_error(kind, bad):
    m = all_models()[kind]
    with pytest.raises(TypeError):
        m(bad)
    with pytest.raises(TypeError):
        m.simulate(bad)
    with pytest.raises(TypeError):
        m.stream().process(bad)


@pytest.mark.parametrize("kind", MODEL_KINDS)
def test_array_likes_of_every_kind_are_accepted(kind):
    m = all_models()[kind]
    v = np.round(piecewise_monotone(np.random.default_rng(0), 200, scale=9.0))
    expected = m(np.ascontiguousarray(v, dtype=np.float64))
    variants = {
        "list": v.tolist(),
        "tuple": tuple(v.tolist()),
        "int64": v.astype(np.int64),
        "int32": v.astype(np.int32),
        "float32": v.astype(np.float32),  # integers: exact in float32
        "fortran": np.asfortranarray(v),
        "reversed view": v[::-1].copy()[::-1],
    }
    for name, x in variants.items():
        y = m(x)
        assert y.dtype == np.float64, name
        np.testing.assert_array_equal(y, expected, err_msg=name)
    # non-integer float32: converted to float64 first, exactly
    f32 = piecewise_monotone(np.random.default_rng(1), 200, scale=9.0).astype(np.float32)
    np.testing.assert_array_equal(m(f32), m(f32.astype(np.float64)))
    # strided views
    long = piecewise_monotone(np.random.default_rng(2), 400, scale=9.0)
    np.testing.assert_array_equal(m(long[::2]), m(long[::2].copy()))
    np.testing.assert_array_equal(m(long[::-3]), m(long[::-3].copy()))
    np.testing.assert_array_equal(m.stream().process(long[1::2]), m(long[1::2].copy()))
    np.testing.assert_array_equal(m.simulate(long[::2])[0], m(long[::2].copy()))


def test_operators_and_loading_accept_views():
    m = sopi.PlayModel(R, P, 0.5)
    long = piecewise_monotone(np.random.default_rng(3), 400, scale=9.0)
    np.testing.assert_array_equal(m.operators(long[::2]), m.operators(long[::2].copy()))
    x = np.abs(long)
    np.testing.assert_array_equal(m.initial_loading(x[::3]), m.initial_loading(x[::3].copy()))
    np.testing.assert_array_equal(
        m.initial_loading(x[::3].tolist()), m.initial_loading(x[::3].copy())
    )


# ----------------------------------------------------------------------------- construction

CLASSES = {"play": sopi.PlayModel, "stop": sopi.StopModel}


@pytest.mark.parametrize("cls", ["play", "stop"])
@pytest.mark.parametrize("r", [[1.0, 1.0, 2.0], [2.0, 1.0, 3.0], [1.0, 3.0, 2.0]])
def test_thresholds_not_strictly_increasing(cls, r):
    with pytest.raises(ValueError, match=INCREASING):
        CLASSES[cls](r, [1.0, 1.0, 1.0])


@pytest.mark.parametrize("cls", ["play", "stop"])
def test_negative_thresholds(cls):
    with pytest.raises(ValueError, match=NEGATIVE):
        CLASSES[cls]([-1.0, 1.0, 2.0], [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match=NEGATIVE):
        CLASSES[cls]([-2.0, -1.0], [1.0, 1.0])


def test_zero_threshold_rejected_for_stop_only():
    with pytest.raises(ValueError, match=NEGATIVE):
        sopi.StopModel([0.0, 1.0], [1.0, 1.0])
    assert sopi.PlayModel([0.0, 1.0], [1.0, 1.0]).n == 2


@pytest.mark.parametrize("cls", ["play", "stop"])
@pytest.mark.parametrize("bad", BAD_SAMPLES)
def test_non_finite_parameters(cls, bad):
    with pytest.raises(ValueError, match=FINITE):
        CLASSES[cls]([1.0, 2.0, bad], [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match=FINITE):
        CLASSES[cls]([1.0, 2.0, 3.0], [1.0, bad, 1.0])
    with pytest.raises(ValueError, match=FINITE):
        CLASSES[cls]([1.0, 2.0, 3.0], [1.0, 1.0, 1.0], q=bad)


@pytest.mark.parametrize("cls", ["play", "stop"])
@pytest.mark.parametrize("r, p", [([1.0, 2.0], [1.0]), ([1.0], [1.0, 2.0]), ([1.0, 2.0, 3.0], [])])
def test_length_mismatch(cls, r, p):
    with pytest.raises(ValueError, match=LENGTH):
        CLASSES[cls](r, p)


@pytest.mark.parametrize("cls", ["play", "stop"])
def test_non_1d_parameters(cls):
    with pytest.raises(ValueError, match=DIMENSION):
        CLASSES[cls]([[1.0, 2.0]], [[1.0, 1.0]])


@pytest.mark.parametrize("cls", ["play", "stop"])
@pytest.mark.parametrize("bad", [["a", "b"], None, [1j, 2j]], ids=["str", "None", "complex"])
def test_non_numeric_parameters_are_type_errors(cls, bad):
    with pytest.raises(TypeError):
        CLASSES[cls](bad, [1.0, 1.0])
    with pytest.raises(TypeError):
        CLASSES[cls]([1.0, 2.0], bad)


@pytest.mark.parametrize("cls", ["play", "stop"])
@pytest.mark.parametrize("bad", ["x", 1j, [1.0]], ids=["str", "complex", "list"])
def test_non_numeric_q_is_type_error(cls, bad):
    with pytest.raises(TypeError):
        CLASSES[cls]([1.0, 2.0], [1.0, 1.0], q=bad)


def test_constructor_accepts_array_likes():
    a = sopi.PlayModel((1, 2, 3), np.array([1, 2, 3], dtype=np.int32), q=1)
    b = sopi.PlayModel(np.array([1.0, 2.0, 3.0], dtype=np.float32), [1.0, 2.0, 3.0], q=1.0)
    assert a.thresholds.dtype == np.float64 and a.weights.dtype == np.float64
    assert isinstance(a.q, float) and isinstance(a.n, int)
    v = np.linspace(-5, 5, 50)
    np.testing.assert_array_equal(a(v), b(v))


def test_non_invertible_model():
    for plant in (
        sopi.PlayModel([1.0], [1.0], q=0.0),
        sopi.PlayModel([1.0, 2.0], [-2.0, 5.0], q=1.0),
    ):
        with pytest.raises(ValueError, match=INVERT):
            plant.inverse()
        with pytest.raises(ValueError, match=INVERT):
            plant.compensator()


# ----------------------------------------------------------------------------- states


def test_state_of_wrong_length_rejected():
    play = sopi.PlayModel(R, P)
    stop = sopi.StopModel(R, P)
    with pytest.raises(ValueError, match=LENGTH):
        play.simulate([1.0, 2.0], sopi.PlayState(np.zeros(2)))
    with pytest.raises(ValueError, match=LENGTH):
        stop.simulate([1.0, 2.0], sopi.StopState(np.zeros(4), 0.0))
    with pytest.raises(ValueError, match=LENGTH):
        play.stream(sopi.PlayState(np.zeros(5))).step(1.0)


def test_state_of_wrong_kind_rejected():
    play = sopi.PlayModel(R, P)
    stop = sopi.StopModel(R, P)
    with pytest.raises((TypeError, ValueError)):
        play.simulate([1.0, 2.0], sopi.StopState(np.zeros(3), 0.0))
    with pytest.raises((TypeError, ValueError)):
        stop.simulate([1.0, 2.0], sopi.PlayState(np.zeros(3)))
    with pytest.raises((TypeError, ValueError)):
        sopi.series(play, stop).simulate([1.0], play.simulate([1.0])[1])
    with pytest.raises((TypeError, ValueError)):
        play.simulate([1.0, 2.0], "state")


def test_state_with_non_finite_values_rejected():
    # rejected when built or, at the latest, when used
    play = sopi.PlayModel([1.0, 2.0], [1.0, 1.0])
    stop = sopi.StopModel([1.0, 2.0], [1.0, 1.0])
    with pytest.raises(ValueError, match=FINITE):
        play.simulate([1.0], sopi.PlayState(np.array([0.0, math.nan])))
    with pytest.raises(ValueError, match=FINITE):
        stop.simulate([1.0], sopi.StopState(np.array([0.0, 1.0]), math.inf))
    with pytest.raises(ValueError, match=FINITE):
        stop.simulate([1.0], sopi.StopState(np.array([math.nan, 1.0]), 0.0))


# ----------------------------------------------------------------------------- streams


@pytest.mark.parametrize("kind", MODEL_KINDS)
@pytest.mark.parametrize("bad", BAD_SAMPLES)
def test_stream_step_rejects_non_finite_and_keeps_state(kind, bad):
    m = all_models()[kind]
    v = piecewise_monotone(np.random.default_rng(4), 100, scale=5.0)
    stream = m.stream()
    head = stream.process(v[:50])
    before = stream.state
    with pytest.raises(ValueError, match=FINITE):
        stream.step(bad)
    assert stream.state == before
    tail = np.array([stream.step(x) for x in v[50:]])
    np.testing.assert_array_equal(np.r_[head, tail], m(v))


@pytest.mark.parametrize("kind", MODEL_KINDS)
def test_stream_process_rejects_bad_block_and_keeps_state(kind):
    m = all_models()[kind]
    v = piecewise_monotone(np.random.default_rng(5), 100, scale=5.0)
    stream = m.stream()
    head = stream.process(v[:50])
    before = stream.state
    bad = v[50:60].copy()
    bad[5] = math.nan
    with pytest.raises(ValueError, match=FINITE):
        stream.process(bad)
    assert stream.state == before
    np.testing.assert_array_equal(np.r_[head, stream.process(v[50:])], m(v))


@pytest.mark.parametrize("kind", MODEL_KINDS)
@pytest.mark.parametrize(
    "bad",
    ["a", None, 1j, [1.0, 2.0], True, np.bool_(False), np.complex128(3 + 4j), Decimal("1.5")],
    ids=["str", "None", "complex", "list", "bool", "numpy bool", "numpy complex", "Decimal"],
)
def test_stream_step_non_numeric_is_type_error(kind, bad):
    m = all_models()[kind]
    stream = m.stream()
    stream.step(1.0)
    before = stream.state
    with pytest.raises(TypeError, match=f"x must be a real number, got {type(bad).__name__}"):
        stream.step(bad)
    assert stream.state == before


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_family_names_x_in_step_and_output_errors(name):
    m = MODELS[name]()
    stream = m.stream()
    with pytest.raises(TypeError, match="x must be a real number, got list"):
        stream.step([1.0, 2.0])
    with pytest.raises(ValueError, match="x must be an array of real numbers"):
        m.output(None, [[1.0], [2.0, 3.0]])


def test_every_stream_takes_what_model_step_takes():
    # the streams of the models, the adaptive compensator and the simulated stage refuse
    # what Model.step refuses (they took bools, complex numbers and decimals before)
    of = sopi.OnlineFit([1.0, 2.0], input_offset=0.0)
    streams = [
        (sopi.PlayModel([0.0, 1.0], [1.0, 0.5]).stream(), "x"),
        (of.adaptive(refresh=10), "y_desired"),
        (sopi.SimulatedActuator(seed=0).stream(1000.0), "v"),
    ]
    for stream, name in streams:
        for bad in (True, np.complex128(1.0), Decimal("2"), "1.0"):
            with pytest.raises(TypeError, match=f"{name} must be a real number"):
                stream.step(bad)
        with pytest.raises(ValueError, match="too large"):
            stream.step(10**400)
        assert np.isfinite(stream.step(Fraction(1, 4))) and np.isfinite(stream.step(2))


@pytest.mark.parametrize("kind", MODEL_KINDS)
def test_stream_step_accepts_numbers(kind):
    m = all_models()[kind]
    seq = [1, np.float32(2.5), np.int64(-3), np.float64(0.25), 7]
    stream = m.stream()
    out = [stream.step(x) for x in seq]
    np.testing.assert_array_equal(out, m(np.array([float(x) for x in seq])))


def _has_compensator(name: str) -> bool:
    try:
        MODELS[name]().compensator()
    except sopi.NotInvertibleError:
        return False
    return True


@pytest.mark.parametrize("name", [n for n in sorted(MODELS) if _has_compensator(n)])
def test_every_compensator_checks_tol_and_max_iter(name):
    # the closed-form compensators need neither, but refuse nonsense alike
    m = MODELS[name]()
    for kwargs, err in (
        ({"tol": np.nan}, sopi.NonFiniteError),
        ({"tol": -1.0}, sopi.ParameterError),
        ({"tol": "abc"}, TypeError),
        ({"max_iter": -5}, ValueError),
        ({"max_iter": None}, TypeError),
        ({"max_iter": 2**40}, sopi.ParameterError),
    ):
        with pytest.raises(err, match=next(iter(kwargs))):
            m.compensator(**kwargs)
