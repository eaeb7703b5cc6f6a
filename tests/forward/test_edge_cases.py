"""Numerical edge cases: the rest length, ill-conditioned rings, extreme length scales, many
springs, batches of one and of ten million."""

import numpy as np
import pytest
import stiffarm
from stiffarm import paper


def test_tendon_exactly_at_the_rest_length_has_no_bending_authority():
    arm = paper.hardware_arm()
    k = paper.TABLE1["II"]
    pose = arm.forward(k, 93.0, model=stiffarm.Model.paper())
    np.testing.assert_array_equal(pose.position, [0.0, 0.0, 93.0])
    assert pose.tendon_force == 0.0
    assert np.all(arm.control_matrix(k, 93.0, model=stiffarm.Model.paper()) == 0.0)
    jac = arm.jacobian(k, 93.0, model=stiffarm.Model.paper())
    assert np.all(jac.position_by_stiffness == 0.0) and np.all(
        np.isfinite(jac.position_by_tendon_length)
    )
    segment = paper.control_segment()
    ctrl = stiffarm.StiffnessController(segment, 0.05, 2.0, model=stiffarm.Model.paper())
    with pytest.raises(ValueError, match="no authority"):
        ctrl.rate(np.full(6, 0.5), [0.0, 0.0, 10.0])


@pytest.mark.parametrize("softness", [1e-3, 1e-6, 1e-9, 1e-12])
def test_one_spring_much_softer_keeps_the_closed_form_exact(softness):
    """Two opposite springs stiff, the others soft: cond(A) ~ 1/softness, up to 1e12."""
    arm = stiffarm.Arm(1, 4, rest_length=20.0, spring_radius=5.0, plate_radius=5.0)
    k = np.array([1.0, softness, 1.0, 2 * softness])
    matrices = arm.equilibrium_matrices(k, 15.0, model=stiffarm.Model.paper())
    a, b = matrices.A, matrices.B
    condition = np.linalg.cond(a[0])
    assert condition == pytest.approx(1 / (1.5 * softness), rel=1e-3)
    pose = arm.forward(k, 15.0, model=stiffarm.Model.paper())
    assert not pose.at_limit[0]
    xi = pose.position[:2]
    # The equilibrium condition of Eq. 14 holds to the precision the conditioning allows.
    residual = a[0] @ xi + b[0]
    assert np.abs(residual).max() <= 1e-12 * condition * (np.abs(b[0]).max() + 1e-300) + 1e-12
    assert np.all(np.isfinite(pose.position))


def test_a_numerically_singular_ring_is_refused():
    arm = stiffarm.Arm(1, 4, rest_length=20.0, spring_radius=5.0)
    with pytest.raises(ValueError, match="condition number"):
        arm.forward([1.0, 1e-15, 1.0, 1e-15], 15.0, model=stiffarm.Model.paper())


@pytest.mark.parametrize("scale", [1e-3, 1e-1, 1e1, 1e3])
def test_length_scales_scale_exactly(scale):
    """Geometry and tendon times s: positions times s, the force unchanged, energy times s^2
    (the spring force k (l0 - l) scales with s, the energy with s^2)."""
    k = paper.TABLE1["II"]
    base = stiffarm.Arm(3, 6, 31.0, 25.0, 63.0)
    scaled = stiffarm.Arm(3, 6, 31.0 * scale, 25.0 * scale, 63.0 * scale)
    tendon = np.linspace(90.0, 30.0, 7)
    for modes in (dict(), dict(model=stiffarm.Model(lengths="exact", collisions="exact"))):
        a = base.forward(k, tendon, **modes)
        b = scaled.forward(k, tendon * scale, **modes)
        np.testing.assert_allclose(
            b.position, a.position * scale, rtol=1e-12, atol=1e-12 * scale * 93
        )
        np.testing.assert_allclose(b.tendon_force, a.tendon_force * scale, rtol=1e-11)
        np.testing.assert_allclose(b.energy, a.energy * scale**2, rtol=1e-11)
        np.testing.assert_array_equal(a.at_limit, b.at_limit)


@pytest.mark.parametrize("n_springs", [3, 16, 32, 64])
def test_many_springs(n_springs):
    arm = stiffarm.Arm(2, n_springs, 20.0, 5.0, 9.0)
    rng = np.random.default_rng(n_springs)
    k = rng.uniform(0.5, 2.0, (2, n_springs))
    pose = arm.forward(k, 30.0, model=stiffarm.Model.paper())
    assert np.all(np.isfinite(pose.position))
    rolled = arm.forward(np.roll(k, 1, axis=-1), 30.0, model=stiffarm.Model.paper())
    angle = 2 * np.pi / n_springs
    turn = np.array(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    np.testing.assert_allclose(rolled.position, turn @ pose.position, atol=1e-10)
    jac = arm.jacobian(k, 30.0, model=stiffarm.Model.paper())
    assert jac.position_by_stiffness.shape == (3, 2, n_springs)
    np.testing.assert_allclose(
        np.einsum("rnv,nv->r", jac.position_by_stiffness, k), 0.0, atol=1e-10
    )


def test_a_batch_of_one():
    arm = paper.hardware_arm()
    pose = arm.forward(paper.TABLE1["I"][None], [50.0], model=stiffarm.Model.paper())
    assert pose.position.shape == (1, 3)
    np.testing.assert_array_equal(
        pose.position[0],
        arm.forward(paper.TABLE1["I"], 50.0, model=stiffarm.Model.paper()).position,
    )


@pytest.mark.slow
def test_a_batch_of_ten_million():
    arm = paper.hardware_segment()
    tendon = np.linspace(11.0, 31.0, 10_000_000)
    pose = arm.forward(paper.FIG3_STIFFNESS, tendon, model=stiffarm.Model.paper())
    assert pose.position.shape == (10_000_000, 3)
    for j in (0, 4_999_999, 9_999_999):
        np.testing.assert_array_equal(
            pose.position[j],
            arm.forward(paper.FIG3_STIFFNESS, tendon[j], model=stiffarm.Model.paper()).position,
        )
