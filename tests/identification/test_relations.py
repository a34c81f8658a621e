"""A SOPI compensator identified from a known plant (4.4, 4.5, section 4.3.2) and the
relations between the two models (4.6-4.9, Table 4.4).

Run with `pytest -s` to see the parameter sets and objectives next to the paper's.
"""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from paper_tables import TABLE_3_3_P, TABLE_3_3_R, TABLE_4_2_G, TABLE_4_2_S
from reference import compensator_ref, exponential_ref, piecewise_monotone
from strategies import invertible_plants, seeds

import sopi

# Table 3.2 (POPI) and Table 4.1 (SOPI)
SIGMA_R, ALPHA_1, BETA_1, Q = 3.548, 0.097, 0.034, 0.650
SIGMA_S, ALPHA_2, BETA_2 = 9.8722, 0.1683, 0.0058
N = 10


# Table 4.4: s-bar_j and g-bar(s-bar_j) of the relation-based SOPI (4.9)
TABLE_4_4_S_BAR = [
    9.8727,
    19.7454,
    29.6181,
    39.4908,
    49.3635,
    59.2362,
    69.1088,
    78.9815,
    88.8542,
    98.7269,
]
TABLE_4_4_G_BAR = [0.1582, 0.1500, 0.1417, 0.1337, 0.1261, 0.1189, 0.1122, 0.1061, 0.1004, 0.0951]

# (4.7), (4.8), as printed
RATIO = 2.782
COEFFICIENTS = (-5.458, 1.728, 0.05)


def plant_3_2():
    return sopi.PlayModel.exponential(SIGMA_R, ALPHA_1, BETA_1, Q, N)


def sopi_4_1():
    return sopi.StopModel.exponential(SIGMA_S, ALPHA_2, BETA_2, N)


def excitation():
    """Section 4.3.2: v = 5 sin(pi t) + 35 sin(2 pi t), T = 4 s, dt = 0.005 s."""
    t = np.arange(0.0, 4.0, 0.005)
    return 5 * np.sin(np.pi * t) + 35 * np.sin(2 * np.pi * t)


def objective(plant, comp, v):
    """(4.4): sum_i (plant(comp(v))(i) - v(i))^2, composed by hand."""
    return float(np.sum((plant(comp(v)) - v) ** 2))


def stop_exponential_parameters(model):
    r, g = model.thresholds, model.weights
    sigma = float(r[0])
    np.testing.assert_allclose(r, sigma * np.arange(1, model.n + 1), rtol=1e-12)
    beta = float(np.log(g[0] / g[1]) / (r[1] - r[0]))
    alpha = float(g[0] * np.exp(beta * r[0]))
    np.testing.assert_allclose(g, alpha * np.exp(-beta * r), rtol=1e-9)
    return sigma, alpha, beta


@pytest.fixture(scope="module")
def stage():
    """The plant, the excitation and the compensators fitted to them (fitted once)."""
    plant, v = plant_3_2(), excitation()
    fits = {
        (family, linear): sopi.fit_compensator(plant, v, n=N, family=family, linear=linear)
        for family in ("exponential", "free")
        for linear in (False, True)
    }
    return plant, v, fits


# -- 4. section 4.3.2: the SOPI of the Chapter 3 stage -----------------------------------------
def test_excitation_is_the_papers():
    v = excitation()
    assert len(v) == 800  # "A total of 800 data points"


def test_exponential_compensator_no_worse_than_table_4_1(stage):
    plant, v, fits = stage
    fit = fits[("exponential", False)]
    comp = fit.model
    assert isinstance(comp, sopi.StopModel)
    assert comp.n == N
    assert comp.q == 0.0
    sigma, alpha, beta = stop_exponential_parameters(comp)
    ours = objective(plant, comp, v)
    paper = objective(plant, sopi_4_1(), v)
    print(
        f"\n(4.4) on 800 samples of 5 sin(pi t) + 35 sin(2 pi t):"
        f"\n  Table 4.1: sigma_s {SIGMA_S}, alpha_2 {ALPHA_2}, beta_2 {BETA_2}: {paper:.4f}"
        f"\n  fitted:    sigma_s {sigma:.5g}, alpha_2 {alpha:.5g}, beta_2 {beta:.5g}: {ours:.4f}"
    )
    assert alpha > 0 and beta >= 0 and sigma > 0  # the constraints of section 4.3.2
    assert ours <= paper * (1 + 1e-9)
    # the fit's own figures describe plant(comp(v)) against v
    np.testing.assert_allclose(fit.prediction, plant(comp(v)), rtol=0, atol=1e-12)
    err = 100 * np.max(np.abs(fit.prediction - v)) / np.max(np.abs(v))
    assert fit.peak_percent_error == pytest.approx(err, rel=1e-9)
    # same order of magnitude as the paper's compensator: Table 4.3 gives 2.95 % here
    assert fit.peak_percent_error < 4.0


def test_richer_compensators_are_at_least_as_good(stage):
    plant, v, fits = stage
    base = objective(plant, fits[("exponential", False)].model, v)
    print()
    for (family, linear), fit in fits.items():
        m = fit.model
        obj = objective(plant, m, v)
        print(
            f"  {family:11s} linear={linear!s:5s}: (4.4) = {obj:10.4f}, "
            f"peak {fit.peak_percent_error:.3f} %, q = {m.q:.4f}"
        )
        assert obj <= base * (1 + 1e-9), (family, linear, obj, base)
        if not linear:
            assert m.q == 0.0
    # the exact inverse is a stop model plus a linear term (4.10-4.14): free weights with a
    # linear term come far closer than the three-parameter family
    best = objective(plant, fits[("free", True)].model, v)
    assert best < 0.01 * base
    assert best < objective(plant, fits[("free", False)].model, v)
    assert best < objective(plant, fits[("exponential", True)].model, v)


def test_free_compensator_on_the_exact_thresholds_is_the_inverse():
    plant, v = plant_3_2(), excitation()
    h, g, q = compensator_ref(*exponential_ref(SIGMA_R, ALPHA_1, BETA_1, N), Q)
    fit = sopi.fit_compensator(plant, v, n=N, family="free", linear=True, thresholds=h)
    np.testing.assert_allclose(fit.model.thresholds, h, rtol=1e-12)
    assert objective(plant, fit.model, v) < 1e-12 * float(np.sum(v**2))
    np.testing.assert_allclose(fit.model.weights, g, rtol=1e-6, atol=1e-9)
    assert fit.model.q == pytest.approx(q, rel=1e-6)


def test_compensator_fit_attributes(stage):
    plant, v, fits = stage
    for fit in fits.values():
        assert isinstance(fit, sopi.Fit)
        assert fit.input_offset == 0.0
        assert fit.output_offset == 0.0
        np.testing.assert_allclose(fit.prediction, plant(fit.model(v)), rtol=0, atol=1e-12)
        np.testing.assert_allclose(fit.predict(v), fit.model(v), rtol=0, atol=0)
        assert fit.norm_percent_error == pytest.approx(
            100 * np.linalg.norm(fit.prediction - v) / np.linalg.norm(v), rel=1e-9
        )
        with pytest.raises(TypeError, match=r"(?i)plant"):
            fit.compensate(v)


def test_compensator_generalises_to_the_other_inputs(stage):
    # section 4.3.2: the identified SOPI works for the other inputs considered as well
    plant, _, fits = stage
    comp = fits[("exponential", False)].model
    t = np.arange(0.0, 4.0, 0.001)
    for v in (
        40 * np.sin(2 * np.pi * t),
        15 * np.sin(np.pi * t) + 25 * np.sin(2 * np.pi * t),
        20 * np.sin(np.pi * t) + 20 * np.sin(4 * np.pi * t),
    ):
        without = sopi.metrics.peak_percent_error(plant(v), v)
        with_comp = sopi.metrics.peak_percent_error(plant(comp(v)), v)
        assert with_comp < 6.0
        assert with_comp < without / 2


@settings(max_examples=10)
@given(plant=invertible_plants(n_min=2, n_max=6, allow_negative=False), seed=seeds)
def test_free_linear_compensator_of_random_plants(plant, seed):
    """For any positive plant the free SOPI with a linear term does at least as well as
    its own family's simplest member: no operators, only the final slope 1 / (q + sum p)."""
    r, p, q = plant
    model = sopi.PlayModel(r, p, q)
    rng = np.random.default_rng(seed)
    v = piecewise_monotone(rng, n_samples=200, scale=float(r[-1]) + 1.0, plateaus=False)
    assume(np.ptp(v) > 0)
    fit = sopi.fit_compensator(model, v, n=6, family="free", linear=True)
    obj = objective(model, fit.model, v)
    # the identity (no compensator) scaled by 1 / (q + sum p) is a candidate of this family
    assert obj <= objective(model, sopi.StopModel([1e-9], [0.0], 1.0 / (q + np.sum(p))), v) + 1e-9


# -- 5. relations (4.6-4.9) --------------------------------------------------------------------
def test_relations_of_tables_3_2_and_4_1():
    rel = sopi.relations(plant_3_2(), sopi_4_1())
    assert isinstance(rel, sopi.Relations)
    c2, c1, c0 = rel.coefficients
    print(
        f"\nrelations of the Table 3.2 / 4.1 models: ratio {rel.ratio:.6f} (paper {RATIO}), "
        f"g = {c2:.4f} p^2 + {c1:.4f} p + {c0:.5f} (paper {COEFFICIENTS}), R^2 {rel.r_squared:.6f}"
    )
    # (4.6): the ratio is sigma_s / sigma_r, printed as 2.782 (4.7)
    assert rel.ratio == pytest.approx(SIGMA_S / SIGMA_R, rel=1e-9)
    assert rel.ratio == pytest.approx(RATIO, abs=1e-3)
    # (4.8), to the paper's rounding
    assert c2 == pytest.approx(COEFFICIENTS[0], rel=0.05)
    assert c1 == pytest.approx(COEFFICIENTS[1], rel=0.02)
    assert c0 == pytest.approx(COEFFICIENTS[2], abs=0.01)
    assert rel.r_squared >= 0.999  # "R^2 = 0.999"
    assert rel.r_squared <= 1.0


def test_relations_of_the_printed_tables_reproduce_4_8():
    """Fitted to the printed Tables 3.3 and 4.2 (4-decimal densities), the quadratic comes
    out as printed in (4.8) to the last digit: that is how the paper got it."""
    plant = sopi.PlayModel(TABLE_3_3_R, TABLE_3_3_P, Q)
    comp = sopi.StopModel(TABLE_4_2_S, TABLE_4_2_G)
    rel = sopi.relations(plant, comp)
    c2, c1, c0 = rel.coefficients
    assert c2 == pytest.approx(COEFFICIENTS[0], abs=5e-4)
    assert c1 == pytest.approx(COEFFICIENTS[1], abs=5e-4)
    assert c0 == pytest.approx(COEFFICIENTS[2], abs=5e-3)
    assert rel.ratio == pytest.approx(9.8722 / 3.5475, rel=1e-9)
    assert rel.ratio == pytest.approx(RATIO, abs=1e-3)
    # and (4.8) at the printed p reproduces the printed g-bar column of Table 4.4
    np.testing.assert_allclose(
        np.polyval(COEFFICIENTS, TABLE_3_3_P), TABLE_4_4_G_BAR, rtol=0, atol=6e-5
    )
    # the unrounded quadratic (constant 0.0504, printed 0.05) stays within that rounding
    np.testing.assert_allclose(rel.density(TABLE_3_3_P), TABLE_4_4_G_BAR, rtol=0, atol=1e-3)


def test_relation_helpers_follow_4_6_and_4_8():
    rel = sopi.relations(plant_3_2(), sopi_4_1())
    r = np.array([1.0, 2.5, 10.0])
    np.testing.assert_allclose(rel.thresholds(r), rel.ratio * r, rtol=1e-15)
    p = np.array([0.0, 0.03, 0.09])
    c2, c1, c0 = rel.coefficients
    np.testing.assert_allclose(rel.density(p), c2 * p**2 + c1 * p + c0, rtol=1e-13)


def test_apply_builds_table_4_4():
    plant = plant_3_2()
    rel = sopi.relations(plant, sopi_4_1())
    bar = rel.apply(plant)
    assert isinstance(bar, sopi.StopModel)
    assert bar.n == N
    assert bar.q == 0.0  # (4.9) has no linear term
    print(f"\n  s-bar: {np.round(bar.thresholds, 4)}\n  g-bar: {np.round(bar.weights, 4)}")
    # s-bar: Table 4.4 was computed with an unrounded ratio (9.8727 / 3.548 = 2.78261),
    # (4.6) gives sigma_s / sigma_r = 2.78247: 5e-5 apart
    np.testing.assert_allclose(bar.thresholds, TABLE_4_4_S_BAR, rtol=1e-4)
    # g-bar: Table 4.4 evaluates the rounded (4.8); the unrounded quadratic is within 5e-4
    np.testing.assert_allclose(bar.weights, TABLE_4_4_G_BAR, rtol=0, atol=5e-4)
    # and close to Gamma_c's own (Table 4.4, column g): the paper's two columns differ by up
    # to 8e-4 (j = 7: 0.1122 against 0.1130)
    np.testing.assert_allclose(bar.weights, TABLE_4_2_G, rtol=0, atol=1e-3)
    # built from (4.6) and (4.8), operator by operator
    np.testing.assert_allclose(bar.thresholds, rel.ratio * plant.thresholds, rtol=1e-14)
    np.testing.assert_allclose(bar.weights, np.polyval(rel.coefficients, plant.weights), rtol=1e-13)


def test_relation_based_sopi_compensates_like_table_4_1():
    # Figures 4.11, 4.12: Gamma-bar and Gamma_c compensate the POPI alike under 40 sin(2 pi t)
    plant = plant_3_2()
    bar = sopi.relations(plant, sopi_4_1()).apply(plant)
    t = np.arange(0.0, 2.0, 0.001)
    v = 40 * np.sin(2 * np.pi * t)
    e_bar = sopi.metrics.peak_percent_error(plant(bar(v)), v)
    e_c = sopi.metrics.peak_percent_error(plant(sopi_4_1()(v)), v)
    e_none = sopi.metrics.peak_percent_error(plant(v), v)
    print(f"\n  40 sin(2 pi t): Gamma-bar {e_bar:.3f} %, Gamma_c {e_c:.3f} %, none {e_none:.2f} %")
    assert e_bar <= 1.1 * e_c
    assert e_bar < 3.0 and e_c < 3.0  # Table 4.3, simulation: 2.26 %
    assert e_bar < e_none / 5
    # sample by sample the two compensated outputs nearly coincide
    diff = np.max(np.abs(plant(bar(v)) - plant(sopi_4_1()(v))))
    assert diff < 0.01 * 40


def test_relations_recover_a_proportional_quadratic_pair():
    """A constructed pair with s = 2 r exactly and g = 3 p^2 - p + 0.2 exactly."""
    r = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    p = np.array([0.5, 0.4, 0.3, 0.25, 0.1])
    plant = sopi.PlayModel(r, p, 0.5)
    comp = sopi.StopModel(2 * r, 3 * p**2 - p + 0.2)
    rel = sopi.relations(plant, comp)
    assert rel.ratio == pytest.approx(2.0, rel=1e-14)
    np.testing.assert_allclose(rel.coefficients, (3.0, -1.0, 0.2), rtol=1e-9, atol=1e-12)
    assert rel.r_squared == pytest.approx(1.0, abs=1e-12)
    back = rel.apply(plant)
    np.testing.assert_allclose(back.thresholds, comp.thresholds, rtol=1e-14)
    np.testing.assert_allclose(back.weights, comp.weights, rtol=1e-9)


# -- 7. bad input ------------------------------------------------------------------------------
def test_fit_compensator_needs_a_play_model():
    v = excitation()
    with pytest.raises(TypeError, match=r"PlayModel"):
        sopi.fit_compensator(sopi_4_1(), v)
    with pytest.raises(TypeError, match=r"PlayModel"):
        sopi.fit_compensator(sopi.series(plant_3_2(), plant_3_2()), v)
    with pytest.raises(TypeError, match=r"PlayModel"):
        sopi.fit_compensator([3.548, 0.097, 0.034], v)


def test_fit_compensator_bad_excitation():
    plant = plant_3_2()
    v = excitation()
    bad = v.copy()
    bad[17] = np.nan
    with pytest.raises(ValueError, match=r"(?i)finite"):
        sopi.fit_compensator(plant, bad)
    bad[17] = np.inf
    with pytest.raises(ValueError, match=r"(?i)finite"):
        sopi.fit_compensator(plant, bad, family="free")
    with pytest.raises(ValueError, match=r"(?i)constant"):
        sopi.fit_compensator(plant, np.full(100, 3.0))
    with pytest.raises(ValueError, match=r"(?i)too few samples"):
        sopi.fit_compensator(plant, v[:4])
    with pytest.raises(ValueError, match=r"(?i)too few samples"):
        sopi.fit_compensator(plant, v[:11], n=10, family="free")
    for bad in ("no", 1, None):  # "no" had added a linear term
        with pytest.raises(TypeError, match="linear must be True or False"):
            sopi.fit_compensator(plant, v, linear=bad)
    # the exponential family's operators: the core's limit, checked first (10**9 took
    # 15 GB); a record needs samples for its three unknowns only
    with pytest.raises(sopi.ParameterError, match=r"operator count: 1000000000 exceeds"):
        sopi.fit_compensator(plant, v, n=10**9)
    assert sopi.fit_compensator(plant, v[:8], n=10).model.n == 10
    with pytest.raises(ValueError, match=r"(?i)family"):
        sopi.fit_compensator(plant, v, family="polynomial")
    with pytest.raises(ValueError, match=r"(?i)thresholds"):
        sopi.fit_compensator(plant, v, family="exponential", thresholds=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"(?i)\bn\b"):
        sopi.fit_compensator(plant, v, n=0)


def test_relations_bad_input():
    plant, comp = plant_3_2(), sopi_4_1()
    with pytest.raises(ValueError, match=r"(?i)differ"):
        sopi.relations(plant, sopi.StopModel.exponential(SIGMA_S, ALPHA_2, BETA_2, 9))
    with pytest.raises(ValueError, match=r"(?i)n >= 3"):
        sopi.relations(
            sopi.PlayModel([1.0, 2.0], [0.1, 0.05], 0.6), sopi.StopModel([3.0, 6.0], [0.2, 0.1])
        )
    with pytest.raises(TypeError, match=r"PlayModel"):
        sopi.relations(comp, plant)
    with pytest.raises(TypeError, match=r"PlayModel"):
        sopi.relations(plant, plant)
    rel = sopi.relations(plant, comp)
    with pytest.raises(TypeError, match=r"PlayModel"):
        rel.apply(comp)
