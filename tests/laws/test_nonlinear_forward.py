"""Forward kinematics under a nonlinear spring law (no loads yet): the library's
exact-mode minimum against the independent SciPy reference of the total potential
(``reference_loaded``), the tension as ``-dE/dl_t``, the special cases, and what is refused."""

import pickle

import numpy as np
import pytest
import reference_loaded as loaded
import stiffarm
from stiffarm import SpringLaw

POLYNOMIAL = (0.03, 0.002)
TABLE = ([-3.0, 0.0, 2.0, 5.0, 9.0], [-2.5, 0.0, 2.4, 7.5, 19.0])


def _laws():
    return [
        (SpringLaw.polynomial(POLYNOMIAL), ("polynomial", list(POLYNOMIAL))),
        (SpringLaw.table(*TABLE), ("table", *TABLE)),
    ]


@pytest.mark.parametrize("seed", range(8))
def test_the_minimum_is_the_references_with_and_without_plate_limits(seed):
    rng = np.random.default_rng(1610 + seed)
    law, described = _laws()[seed % 2]
    n = 1 + seed % 3
    plate = 8.0 * rng.uniform(1.0, 2.5)
    arm = stiffarm.Arm(n, 6, 20.0, 8.0, plate, spring_law=law)
    stiffness = rng.uniform(0.1, 2.5, (n, 6))
    tendon = 20.0 * n * rng.uniform(0.5, 0.9)
    pose = arm.forward(stiffness, tendon, model=stiffarm.Model.exact())
    position, lengths, energy, _ = loaded.brute_force_loaded(
        stiffness, 20.0, 8.0, plate, tendon, law=described, start_lengths=pose.segment_lengths
    )
    # The library's minimum is never above the general solver's, and the same minimum.
    assert pose.energy <= energy * (1 + 1e-9)
    assert pose.energy == pytest.approx(energy, rel=1e-8)
    np.testing.assert_allclose(pose.segment_lengths, lengths, atol=1e-4)
    np.testing.assert_allclose(pose.position, position, atol=1e-3)
    assert pose.segment_lengths.sum() == pytest.approx(tendon, rel=1e-12)


def test_on_the_plate_limit_too_the_minimum_is_the_references():
    law = SpringLaw.polynomial(POLYNOMIAL)
    arm = stiffarm.Arm(2, 6, 20.0, 8.0, 8.5, spring_law=law)
    ring = np.array([[0.1, 0.2, 2.0, 2.5, 2.2, 0.3]] * 2)
    pose = arm.forward(ring, 18.0, model=stiffarm.Model.exact())
    assert pose.at_limit.all()
    _, _, energy, _ = loaded.brute_force_loaded(
        ring,
        20.0,
        8.0,
        8.5,
        18.0,
        law=("polynomial", list(POLYNOMIAL)),
        start_lengths=pose.segment_lengths,
    )
    assert pose.energy == pytest.approx(energy, rel=1e-8)


@pytest.mark.parametrize("which", range(2))
def test_the_tension_is_minus_the_energys_slope_in_the_tendon(which):
    law, _ = _laws()[which]
    arm = stiffarm.Arm(3, 6, 20.0, 8.0, 20.0, spring_law=law)
    stiffness = np.random.default_rng(which).uniform(0.3, 2.0, (3, 6))
    h = 1e-5

    def energy(t):
        return arm.forward(stiffness, t, model=stiffarm.Model.exact()).energy

    pose = arm.forward(stiffness, 40.0, model=stiffarm.Model.exact())
    slope = (energy(40.0 + h) - energy(40.0 - h)) / (2 * h)
    assert pose.tendon_force == pytest.approx(-slope, rel=1e-6)
    # Each spring's force is its law's: k f(l0 - l).
    compression = 20.0 - pose.spring_lengths
    np.testing.assert_allclose(
        pose.spring_forces, stiffness * law.force(compression), rtol=1e-12, atol=1e-12
    )


def test_laws_equal_to_the_linear_one_give_the_exact_modes():
    stiffness = np.random.default_rng(5).uniform(0.3, 2.0, (3, 6))
    plain = stiffarm.Arm(3, 6, 20.0, 8.0, 12.0)
    expected = plain.forward(stiffness, 38.0, model=stiffarm.Model.exact())
    for law in (
        SpringLaw.linear(),
        SpringLaw.polynomial([0.0, 0.0]),
        SpringLaw.table([-30.0, 0.0, 30.0], [-30.0, 0.0, 30.0]),
    ):
        arm = stiffarm.Arm(3, 6, 20.0, 8.0, 12.0, spring_law=law)
        pose = arm.forward(stiffness, 38.0, model=stiffarm.Model.exact())
        np.testing.assert_allclose(pose.position, expected.position, atol=1e-9)
        np.testing.assert_allclose(pose.segment_lengths, expected.segment_lengths, atol=1e-9)
        assert pose.energy == pytest.approx(expected.energy, rel=1e-9)
        assert pose.tendon_force == pytest.approx(expected.tendon_force, rel=1e-9)
    # The linear law is no law at all: the arm is the plain one.
    assert stiffarm.Arm(3, 6, 20.0, 8.0, 12.0, spring_law=SpringLaw.linear()) == plain


def test_a_stiffening_law_makes_the_arm_shorten_less_under_the_same_tendon_force():
    # The same tendon: the stiffer-in-compression springs carry more force at each length.
    stiffness = np.full((1, 6), 1.0)
    linear = stiffarm.Arm(1, 6, 20.0, 8.0, 20.0).forward(
        stiffness, 12.0, model=stiffarm.Model.exact()
    )
    cubic = stiffarm.Arm(1, 6, 20.0, 8.0, 20.0, spring_law=SpringLaw.polynomial([0.0, 0.01]))
    pose = cubic.forward(stiffness, 12.0, model=stiffarm.Model.exact())
    # Straight and 8 mm compressed: F = 6 k f(8) = 6 (8 + 0.01 * 8^3) N.
    assert pose.tendon_force == pytest.approx(6 * (8 + 0.01 * 512), rel=1e-9)
    assert linear.tendon_force == pytest.approx(48.0, rel=1e-9)


def test_what_a_nonlinear_law_cannot_do_yet_is_refused_by_name():
    arm = stiffarm.Arm(2, 6, 20.0, 8.0, 12.0, spring_law=SpringLaw.polynomial(POLYNOMIAL))
    k = np.ones((2, 6))
    with pytest.raises(stiffarm.InvalidOptionError, match="lengths='exact'"):
        arm.forward(k, 30.0, model=stiffarm.Model.paper())
    with pytest.raises(stiffarm.InvalidOptionError, match="collisions"):
        arm.forward(k, 30.0, model=stiffarm.Model(lengths="exact", collisions="project"))
    for call in (
        lambda: arm.control_matrix(k, 30.0, model=stiffarm.Model.exact()),
        lambda: arm.control_matrix_derivative(k, 30.0, model=stiffarm.Model.exact()),
        lambda: arm.equilibrium_matrices(k, 30.0, model=stiffarm.Model.exact()),
        lambda: arm.stability(k, 30.0, model=stiffarm.Model.exact()),
        lambda: stiffarm.StiffnessController(arm, 0.3, 3.0, model=stiffarm.Model.paper()),
    ):
        with pytest.raises(stiffarm.InvalidOptionError, match="spring_law") as info:
            call()
        assert info.value.argument == "spring_law"
    with pytest.raises(stiffarm.StiffarmError, match="spring_law"):
        stiffarm.Arm(2, 6, spring_law="cubic")
    with pytest.raises(stiffarm.StiffarmError, match="spring_law"):
        stiffarm.Arm(2, 6, spring_law=[SpringLaw.linear()] * 3)


def test_an_arm_with_laws_pickles_and_prints_them():
    laws = [SpringLaw.polynomial(POLYNOMIAL), SpringLaw.table(*TABLE)]
    arm = stiffarm.Arm(2, 6, 20.0, 8.0, 12.0, spring_law=laws)
    again = pickle.loads(pickle.dumps(arm))
    assert again == arm and again.spring_law == tuple(laws)
    assert "spring_law=[" in repr(arm)
    k = np.random.default_rng(1).uniform(0.5, 1.5, (2, 6))
    np.testing.assert_array_equal(
        again.forward(k, 30.0, model=stiffarm.Model.exact()).position,
        arm.forward(k, 30.0, model=stiffarm.Model.exact()).position,
    )
    assert arm != stiffarm.Arm(2, 6, 20.0, 8.0, 12.0)


def test_a_law_that_softens_where_a_pose_could_reach_is_refused_with_the_range():
    # f' = 1 - 0.1 delta softens beyond 10 mm of compression; a closed 20 mm segment reaches
    # 20 mm. (Solved anyway, the search found no length balance and failed.)
    soft = SpringLaw.polynomial([-0.05])
    arm = stiffarm.Arm(1, 6, 20.0, 8.0, 20.0, spring_law=soft)
    with pytest.raises(stiffarm.StiffarmError, match=r"segment 1, compression 20 mm.*-8\.\.20 mm"):
        arm.forward(np.ones(6), 15.0, model=stiffarm.Model.exact())
    # Without the plates the reachable range is -2R..l0 + 2R.
    with pytest.raises(stiffarm.StiffarmError, match=r"-16\.\.36 mm") as info:
        arm.forward(np.ones(6), 15.0, model=stiffarm.Model(lengths="exact", collisions="none"))
    assert info.value.argument == "spring_law"
