"""Spring laws: each law against an independent NumPy/SciPy evaluation.

The force per unit tunable stiffness ``f(delta)``, its slope and its energy
``W = integral_0^delta f`` (delta = compression, mm). Polynomials against
``numpy.polynomial``; tables against ``scipy.interpolate.PchipInterpolator``.
"""

import pickle

import numpy as np
import pytest
import stiffarm
from numpy.polynomial import Polynomial
from scipy.interpolate import PchipInterpolator
from stiffarm import SpringLaw

DELTA = np.linspace(-4.0, 6.0, 401)


def test_the_linear_law_is_hookes():
    law = SpringLaw.linear()
    np.testing.assert_array_equal(law.force(DELTA), DELTA)
    np.testing.assert_array_equal(law.stiffness(DELTA), np.ones_like(DELTA))
    np.testing.assert_allclose(law.energy(DELTA), 0.5 * DELTA**2, rtol=1e-15)


@pytest.mark.parametrize("seed", range(5))
def test_polynomials_match_numpy(seed):
    c = np.random.default_rng(seed).uniform(-0.05, 0.05, 1 + seed % 4)
    law = SpringLaw.polynomial(c)
    f = Polynomial(np.concatenate([[0.0, 1.0], c]))  # delta + c0 delta^2 + ...
    w = f.integ(lbnd=0.0)
    np.testing.assert_allclose(law.force(DELTA), f(DELTA), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(law.stiffness(DELTA), f.deriv()(DELTA), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(law.energy(DELTA), w(DELTA), rtol=1e-13, atol=1e-13)


def test_tables_match_scipy_pchip_inside_and_extend_linearly_outside():
    compression = np.array([-1.5, 0.0, 0.7, 1.6, 3.0, 4.2])
    force = np.array([-1.2, 0.0, 0.8, 2.1, 5.3, 9.9])  # a stiffening TPU-like curve
    law = SpringLaw.table(compression, force)
    reference = PchipInterpolator(compression, force)
    antiderivative = reference.antiderivative()
    inside = DELTA[(DELTA >= compression[0]) & (DELTA <= compression[-1])]
    np.testing.assert_allclose(law.force(inside), reference(inside), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        law.stiffness(inside), reference.derivative()(inside), rtol=1e-11, atol=1e-12
    )
    np.testing.assert_allclose(
        law.energy(inside), antiderivative(inside) - antiderivative(0.0), rtol=1e-12, atol=1e-12
    )
    # Beyond the data: the end value plus the end slope, times the distance (C1).
    beyond = np.array([4.2, 5.0, 6.0])
    end_slope = reference.derivative()(4.2)
    np.testing.assert_allclose(law.force(beyond), 9.9 + end_slope * (beyond - 4.2), rtol=1e-12)
    np.testing.assert_allclose(law.stiffness(beyond), np.full(3, end_slope), rtol=1e-12)
    below = np.array([-3.0])
    start_slope = reference.derivative()(-1.5)
    np.testing.assert_allclose(law.force(below), -1.2 + start_slope * (-1.5), rtol=1e-12)
    # The energy keeps being the force's integral out there too.
    h = 1e-5
    for d in (-3.0, 5.5):
        assert (law.energy(d + h) - law.energy(d - h)) / (2 * h) == pytest.approx(
            float(law.force(d)), rel=1e-8
        )


def test_special_cases_equal_the_linear_law():
    linear = SpringLaw.linear()
    for same in (
        SpringLaw.polynomial([0.0, 0.0]),
        SpringLaw.polynomial([]),
        SpringLaw.table([-2.0, 0.0, 1.0, 3.0], [-2.0, 0.0, 1.0, 3.0]),
    ):
        np.testing.assert_allclose(same.force(DELTA), linear.force(DELTA), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(same.energy(DELTA), linear.energy(DELTA), rtol=1e-13, atol=1e-13)
    assert SpringLaw.polynomial([0.0, 0.0]) == linear and SpringLaw.polynomial([0.1]) != linear


def test_stiffening_is_checked_where_the_pose_would_use_the_law():
    softening = SpringLaw.polynomial([-0.3])  # f' = 1 - 0.6 delta: 0 at 5/3 mm
    softening.check_stiffening(-1.0, 1.6)
    with pytest.raises(stiffarm.StiffarmError, match="compression 2 mm") as info:
        softening.check_stiffening(-1.0, 2.0)
    assert info.value.argument == "spring_law"
    SpringLaw.table([0.0, 1.0, 2.0], [0.0, 1.0, 3.0]).check_stiffening(-5.0, 5.0)


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda: SpringLaw.table([0.0, 1.0, 1.0], [0.0, 1.0, 2.0]), "compression.*increasing"),
        (lambda: SpringLaw.table([0.0, 1.0, 2.0], [0.0, 1.0, 0.5]), "force.*stiffens"),
        (lambda: SpringLaw.table([0.5, 1.0], [0.0, 1.0]), "must contain 0"),
        (lambda: SpringLaw.table([0.0, 1.0], [0.2, 1.0]), "unloaded"),
        (lambda: SpringLaw.table([0.0, 1.0], [0.0]), "one force per compression"),
        (lambda: SpringLaw.table([0.0], [0.0]), "at least 2"),
        (lambda: SpringLaw.table([[0.0, 1.0]], [[0.0, 1.0]]), "1-D"),
        (lambda: SpringLaw.polynomial([np.nan]), "coefficients"),
        (lambda: SpringLaw.polynomial(None), "coefficients"),
        (lambda: SpringLaw.table(None, [0.0]), "compression"),
    ],
)
def test_bad_laws_are_refused_with_the_argument_named(make, needle):
    with pytest.raises(stiffarm.StiffarmError, match=needle):
        make()


def test_laws_evaluate_any_shape_and_pickle():
    law = SpringLaw.table([-1.0, 0.0, 2.0], [-0.5, 0.0, 3.0])
    grid = np.linspace(-1.0, 2.0, 24).reshape(2, 3, 4)
    assert law.force(grid).shape == (2, 3, 4) and law.energy(0.5).shape == ()
    again = pickle.loads(pickle.dumps(law))
    assert again == law and hash(again) == hash(law)
    np.testing.assert_array_equal(again.force(grid), law.force(grid))
    assert (
        "3 points" in repr(law)
        and repr(SpringLaw.polynomial([0.1])) == "SpringLaw.polynomial([0.1])"
    )
    with pytest.raises(TypeError):
        SpringLaw()
    with pytest.raises(stiffarm.StiffarmError, match="delta"):
        law.force(None)


def test_long_and_overflowing_polynomials_are_refused_when_made():
    # 100,000 coefficients once asked for an 80 GB companion matrix in every configuration
    # (SIGABRT); 32 are allowed, and a law that overflows within 1000 mm is no law.
    with pytest.raises(stiffarm.StiffarmError, match=r"coefficients: has 100000 values"):
        SpringLaw.polynomial(np.full(100_000, 1e-12))
    assert len(SpringLaw.polynomial(np.full(32, 1e-12)).coefficients) == 32
    with pytest.raises(stiffarm.StiffarmError, match=r"coefficients: .*overflows float64"):
        SpringLaw.polynomial([1e300])


def test_a_long_polynomial_arm_costs_what_a_short_one_does():
    # The stiffening test runs once, when the arm is built, not in every configuration: a
    # batch's answers equal the one-by-one answers and the law is checked before any pose.
    law = SpringLaw.polynomial(np.full(32, 1e-40))
    arm = stiffarm.Arm(3, 6, 31.0, 25.0, 63.0, spring_law=law)
    k = np.random.default_rng(0).uniform(0.5, 2.0, (50, 3, 6))
    batch = arm.forward(k, 60.0, model=stiffarm.Model.exact()).position
    one = np.array(
        [arm.forward(ring, 60.0, model=stiffarm.Model.exact()).position for ring in k[:5]]
    )
    np.testing.assert_array_equal(batch[:5], one)
    softening = SpringLaw.polynomial([-0.2])  # f' = 1 - 0.4 delta < 0 beyond 2.5 mm
    with pytest.raises(stiffarm.StiffarmError, match="spring_law"):
        stiffarm.Arm(3, 6, 31.0, 25.0, 63.0, spring_law=softening).forward(
            k[0], 60.0, model=stiffarm.Model.exact()
        )


@pytest.mark.parametrize("delta", [np.nan, np.inf, -np.inf, 1e300])
def test_a_law_evaluated_where_it_has_no_finite_value_is_an_error(delta):
    law = SpringLaw.polynomial([0.01, 0.001])
    for method in (law.force, law.stiffness, law.energy):
        with pytest.raises(stiffarm.StiffarmError, match=r"delta at batch index \(1,\)"):
            method([1.0, delta])


@pytest.mark.parametrize("low", ["a", None, True, [1.0, 2.0], np.nan])
def test_check_stiffening_names_its_bounds(low):
    with pytest.raises(stiffarm.StiffarmError, match="low: "):
        SpringLaw.linear().check_stiffening(low, 1.0)


@pytest.mark.parametrize(
    "compression, force, argument",
    [
        ([0.0, 1.0, 2.0], [0.0, 1e308, 1.7e308], "force"),  # slopes overflow
        ([-1.0, 0.0, 1.0], [-1e-200, 0.0, 1e-200], "force"),  # slopes underflow to 0
        ([-1e170, 0.0, 1e170], [-1.0, 0.0, 1.0], "compression"),  # its energy cancelled to 0
    ],
)
def test_tables_beyond_float64_are_refused_when_made(compression, force, argument):
    # Each was accepted, then failed in every evaluation (or returned an energy of 0).
    with pytest.raises(stiffarm.StiffarmError) as info:
        SpringLaw.table(compression, force)
    assert info.value.argument == argument
