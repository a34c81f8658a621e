"""No crash, no hang and no silent wrong answer: absurd sizes and exhausted memory are
errors, a forked process keeps working, every non-finite sample and every overflowing
output is an error naming its index, and an input changed by another thread while the GIL
is released cannot slip unchecked values into a run."""

from __future__ import annotations

import multiprocessing
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest
from zoo import MODELS, noisy_input

import sopi

# ------------------------------------------------------------------------------ sizes


def run_limited(code: str, memory_gb: int = 4) -> subprocess.CompletedProcess[str]:
    """`code` in a fresh interpreter whose address space is capped, so that a request
    the allocator would grant lazily fails at once, and an abort fails the test instead
    of the test run."""
    prelude = textwrap.dedent(
        f"""
        import resource
        limit = {memory_gb} << 30
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        import numpy as np
        import sopi
        """
    )
    return subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_absurd_operator_counts_and_grids_are_refused_before_allocating():
    # 10^9 operators aborted the process ("memory allocation of ... failed")
    for make in (
        lambda: sopi.PlayModel.exponential(1.0, 1e-9, 0.0, 0.5, 10**9),
        lambda: sopi.StopModel.exponential(1.0, 1e-9, 0.0, 10**9),
    ):
        with pytest.raises(sopi.ParameterError, match=r"operator count.*1000000000.*limit"):
            make()
    grid = np.linspace(-1.0, 1.0, 4097)
    weights = np.zeros(4097 * 4098 // 2)  # (zero pages: nothing is written)
    for family in (sopi.PreisachModel, lambda g, w: sopi.KPModel(g, w, 0.1)):
        with pytest.raises(sopi.ParameterError, match=r"grid levels.*4097.*limit"):
            family(grid, weights)
        # whatever the weights (their count had been checked first; found by audit)
        with pytest.raises(sopi.ParameterError, match=r"grid levels.*4097.*limit"):
            family(grid, np.zeros(3))


def test_huge_operator_count_in_a_small_address_space_is_an_error():
    # the same refusal where memory is short: an exception, exit code 0, no abort
    result = run_limited(
        """
        try:
            sopi.PlayModel.exponential(1.0, 1e-9, 0.0, 0.5, 10**9)
        except sopi.ParameterError as e:
            print("refused:", e)
        """
    )
    assert result.returncode == 0, result.stderr
    assert "refused: too large" in result.stdout


def test_matrices_beyond_memory_raise_memory_error():
    result = run_limited(
        """
        # operator outputs: 2^17 samples x 2^16 operators = 64 GB
        m = sopi.PlayModel(np.arange(1.0, 2.0**16 + 1), np.full(2**16, 1e-5), 0.5)
        try:
            m.operators(np.zeros(2**17))
        except MemoryError as e:
            print("operators: MemoryError")
        # the Gram matrix of a fit on 700 levels: (245350 relays)^2 = 480 GB
        grid = np.linspace(-1.0, 1.0, 700)
        p = sopi.PreisachModel(grid, np.zeros(700 * 701 // 2))
        try:
            sopi._core.preisach_gram(p._core, np.zeros(10), np.zeros(10), 0)
        except MemoryError as e:
            print("gram: MemoryError")
        """
    )
    assert result.returncode == 0, result.stderr
    assert "operators: MemoryError" in result.stdout
    assert "gram: MemoryError" in result.stdout


# ------------------------------------------------------------------------------ fork


def _child_run(queue: multiprocessing.Queue[float]) -> None:
    model = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    v = np.tile(np.linspace(0.0, 50.0, 50_000), (4, 1))
    bank = sopi.Bank([model, model.compensator(), model, model])
    queue.put(float(model(v).sum() + bank(v).sum()))


def test_a_process_forked_after_a_multichannel_call_runs_channels():
    # The threads of a persistent pool do not survive fork(): the child's first
    # multi-channel call waited for them forever.
    model = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    v = np.tile(np.linspace(0.0, 50.0, 50_000), (4, 1))
    bank = sopi.Bank([model, model.compensator(), model, model])
    expected = float(model(v).sum() + bank(v).sum())  # the parent uses threads first
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_child_run, args=(queue,))
    child.start()
    child.join(60)
    if child.is_alive():
        child.kill()
        child.join()
        pytest.fail("the forked child hung on its first multi-channel call")
    assert child.exitcode == 0
    assert queue.get(timeout=10) == expected


# ------------------------------------------------------------------------------ non-finite


@pytest.mark.parametrize("name", list(MODELS))
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_every_family_names_the_non_finite_sample(name, bad):
    model = MODELS[name]()
    v = noisy_input(300, 3)
    v[123] = bad
    calls = [
        (lambda: model(v), 123),
        (lambda: model.simulate(v, model.zero_state()), 123),
        (lambda: model(np.vstack([noisy_input(300, 4), v])), 300 + 123),
        (lambda: sopi.Bank([model, model])(np.vstack([noisy_input(300, 4), v])), 423),
    ]
    for call, index in calls:
        with pytest.raises(sopi.NonFiniteError, match=rf"element {index} is"):
            call()
    with pytest.raises(sopi.NonFiniteError):
        model.step(model.zero_state(), bad)


# the families whose kernels live here; the solver's compensators (Bouc-Wen, KP,
# rate-dependent) share its NaN rule
OWN = [n for n in MODELS if not n.startswith(("bouc-wen", "kp", "rate-dependent"))] + [
    "bouc-wen-compensator",
    "kp-compensator",
    "rate-dependent-compensator",
]


@pytest.mark.parametrize("name", OWN)
def test_a_nan_from_an_earlier_stage_reaches_the_output(name):
    # The first stage overflows at sample 150 (1e300 * 1e10), the second turns the inf
    # into NaN; a stage must not absorb it (the generalized compensator held its last
    # command, the solver returned a finite one, Tanh gave +-1): the series then raises.
    big = sopi.PlayModel([1.0], [1.0], 1e300)
    nan_maker = sopi.PlayModel([1.0], [1.0], 1.0)
    v = noisy_input(300, 1) * 1e-300  # the later stages see about +-30
    v[150] = 1e10
    chain = sopi.series(big, nan_maker, MODELS[name]())
    # (a delay, alone or in a command path, hands it on a few samples later)
    with pytest.raises(sopi.NonFiniteError, match=r"element 15\d is"):
        chain(v)


def test_an_overflowing_output_is_an_error_on_every_path():
    for model in (
        sopi.PlayModel([1.0], [1.0], 1e300),
        sopi.PlayModel.exponential(0.5, 1e296, 0.02, 1e300, 80),  # the stack kernel
        sopi.StopModel([1.0], [1.0], 1e300),
    ):
        v = np.array([0.0, 1.0, 1e10, 2.0])
        with pytest.raises(sopi.NonFiniteError, match="overflows: element 2 is inf"):
            model(v)
        with pytest.raises(sopi.NonFiniteError, match="overflows: element 6 is inf"):
            model(np.vstack([np.zeros(4), v]))
        with pytest.raises(sopi.NonFiniteError, match="overflows"):
            model.step(model.zero_state(), 1e10)
        # streams too (they returned inf)
        with pytest.raises(sopi.NonFiniteError, match="overflows: element 2 is inf"):
            model.stream().process(v)
        stream = model.stream()
        assert stream.step(0.0) == model(v[:1])[0]
        with pytest.raises(sopi.NonFiniteError, match="overflows"):
            stream.step(1e10)
        # the exact output is representable up to there
        assert np.all(np.isfinite(model(np.array([1e7, -1e7]))))


def test_a_stream_whose_earlier_stage_overflows_raises():
    """Two offsets of 1e308 take the input to inf, the play stage then holds inf - inf =
    NaN: the call raised, the stream returned NaN for that sample and every one after
    (found by audit)."""
    chain = sopi.series(sopi.Offset(1e308), sopi.Offset(1e308), sopi.PlayModel([1.0], [-0.5], 1.0))
    with pytest.raises(sopi.NonFiniteError, match="overflows: element 0 is NaN"):
        chain.stream().process(np.array([1e308, 0.0]))
    stream = chain.stream()
    for x in (1e308, 0.5):  # the state holds inf now: set or reset it to go on
        with pytest.raises(sopi.NonFiniteError, match="overflows"):
            stream.step(x)
    stream.state = chain.zero_state()
    assert stream.step(-1e308) == chain(np.array([-1e308]))[0]


# ------------------------------------------------------------------------------ parameters

E = sopi.envelopes
V = noisy_input(1200, 5, amplitude=50.0)


def finite_or_overflow(model, v):
    """The outputs, all finite, or None after the overflow error; never inf or NaN."""
    try:
        y = model(v)
    except sopi.NonFiniteError as e:
        assert "overflows" in str(e)
        return None
    assert np.all(np.isfinite(y))
    return y


EXTREME = {
    "play, weights 1e299": lambda: sopi.PlayModel([1.0, 2.0], [1e299, -5e298], 1.0),
    "play, thresholds 1e300": lambda: sopi.PlayModel([1e299, 1e300], [1e-3, 1e-3], 1.0),
    "play, q 1e300": lambda: sopi.PlayModel([1.0, 2.0], [0.5, 0.5], 1e300),
    "play stack, weights 1e298": lambda: sopi.PlayModel(
        np.linspace(0.1, 10.0, 80), np.full(80, 1e297), -1e298
    ),
    "stop, weights 1e299": lambda: sopi.StopModel([1.0, 2.0], [1e299, -5e298], 1.0),
    "stop stack, weights 1e298": lambda: sopi.StopModel(
        np.linspace(0.1, 10.0, 80), np.full(80, 1e297), 1.0
    ),
    "generalized, Linear(1e300, 0)": lambda: sopi.GeneralizedPlayModel(
        [1.0, 2.0], [0.5, 0.25], E.Linear(1e300, 0.0), E.Linear(1e300, 0.0), q=1.0
    ),
    "generalized, Tanh(1e300, ...)": lambda: sopi.GeneralizedPlayModel(
        [1.0, 2.0], [0.5, 0.25], E.Tanh(1e300, 0.1, 0.0, 0.0), E.Tanh(1e300, 0.1, 0.0, 0.0)
    ),
    "generalized, Tanh(1, 1e300, ...)": lambda: sopi.GeneralizedPlayModel(
        [1.0, 2.0], [0.5, 0.25], E.Tanh(1.0, 1e300, 0.0, 0.0), E.Tanh(1.0, 1e300, 0.0, 0.0)
    ),
    "modified, dead zones 1e300": lambda: sopi.ModifiedPlayModel(
        sopi.PlayModel([1.0, 2.0], [0.5, 0.25], 1.0), [-1e300, 0.0, 1e300], [1.0, 1.0, 1.0]
    ),
    "modified, weights 1e300": lambda: sopi.ModifiedPlayModel(
        sopi.PlayModel([1.0, 2.0], [0.5, 0.25], 1.0), [-1.0, 0.0, 1.0], [1e300, 1.0, 1e300]
    ),
    "preisach, grid 1e300": lambda: sopi.PreisachModel(np.linspace(-1e300, 1e300, 5), np.ones(15)),
    "preisach, weights 1e300": lambda: sopi.PreisachModel(
        np.linspace(-1.0, 1.0, 5), np.full(15, 1e300), 1.0
    ),
}


@pytest.mark.parametrize("name", list(EXTREME))
def test_extreme_parameters_give_finite_outputs_or_an_overflow_error(name):
    model = EXTREME[name]()
    # |v| <= 50: the exact outputs are representable, so they must come out finite
    assert finite_or_overflow(model, V) is not None, name
    for scale in (1e10, 1e300):
        finite_or_overflow(model, V * scale)
    if name.startswith("play, weights"):
        return  # (a loading curve that falls: no compensator)
    try:
        comp = model.compensator()
    except sopi.NotInvertibleError:
        return
    finite_or_overflow(comp, model(V))


def test_parameters_whose_sums_overflow_are_refused_naming_the_limit():
    for make in (
        lambda: sopi.PlayModel([1e300, 2e300], [1e300, 1.0]),
        lambda: sopi.StopModel([1.0, 2.0], [1.7e308, 1.7e308]),
        lambda: sopi.PlayModel.exponential(1e150, 1e150, 0.0, 1.0, 10),
    ):
        with pytest.raises(sopi.ParameterError, match=r"sum_j \|w_j\| r_j = .* exceeds 1e300"):
            make()
    with pytest.raises(sopi.ParameterError, match=r"q \+ sum_j p_j = inf overflows"):
        sopi.PlayModel([0.0, 1e-10], [1.7e308, 1.7e308], 0.0)


# ------------------------------------------------------------------------------ threads


def test_an_input_written_during_a_gil_free_run_cannot_give_unchecked_outputs():
    # Another thread writes NaN into the input while the run has the GIL released: the
    # run must raise NonFiniteError or give finite outputs, never NaN without an error
    # (it checked the array once and read it again: 2 million NaN outputs).
    model = sopi.PlayModel.exponential(3.548, 0.097, 0.034, 0.65, 10)
    v = np.cumsum(np.random.default_rng(0).standard_normal(2_000_000))
    block = np.vstack([v[:1_000_000], v[1_000_000:]])
    stop = threading.Event()

    def writer() -> None:
        saved = v[-10:].copy()
        while not stop.is_set():
            v[-10:] = np.nan  # what the run reads last
            block[:, -10:] = np.nan
            v[-10:] = saved
            block[:, -10:] = 1.0

    thread = threading.Thread(target=writer)
    thread.start()
    outcomes = {"raised": 0, "finite": 0}
    try:
        for _ in range(12):
            for run in (lambda: model(v), lambda: model(block)):
                try:
                    y = run()
                except sopi.NonFiniteError:
                    outcomes["raised"] += 1
                    continue
                assert np.all(np.isfinite(y)), "NaN outputs without an error"
                outcomes["finite"] += 1
    finally:
        stop.set()
        thread.join()
    assert sum(outcomes.values()) == 24
