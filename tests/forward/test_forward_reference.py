"""The closed form against an independent brute-force minimisation of Eq. 7."""

import numpy as np
import pytest
import reference
from stiffarm import Model


def _local_tips(frames, thickness=None):
    """Each segment's chord tip (where its springs end) in its own bottom frame, from global
    plate frames (outer faces): the top plate's thickness back along its own z axis."""
    thickness = np.zeros(len(frames) - 1) if thickness is None else thickness
    tips = []
    for i in range(len(frames) - 1):
        local = np.linalg.solve(frames[i], frames[i + 1])
        tips.append(local[:3, 3] - local[:3, 2] * thickness[i])
    return tips


def _reference_energy(arm, stiffness, tendon):
    """Eq. 7 of the whole arm at the brute-force pose of the paper's model (Eq. 18 lengths)."""
    _, frames, lengths, _ = reference.brute_force_arm(
        stiffness, arm.rest_length, arm.spring_radius, tendon, arm.spring_angles
    )
    return sum(
        reference.segment_energy(
            tip, stiffness[i], arm.rest_length[i], arm.spring_radius[i], arm.spring_angles[i]
        )
        for i, tip in enumerate(_local_tips(frames))
    )


@pytest.mark.parametrize("seed", range(40))
def test_closed_form_equals_brute_force_minimum_of_eq7(seed, random_arm):
    # Odd seeds: uneven rings turned by random offsets and thick plates, which the
    # reference builds from Eq. 2 with the arm's angles and rigid plate transforms.
    rng = np.random.default_rng(seed)
    for _draw in range(
        1000
    ):  # draw until no plate limit binds: Eq. 7's free minimum is then the answer
        arm, stiffness, tendon = random_arm(rng, plate_factor=(1.0, 1.0), layout=seed % 2 == 1)
        pose = arm.forward(stiffness, tendon, model=Model.paper())
        if not pose.at_limit.any():
            break
    else:
        raise AssertionError("no draw met the conditions in 1000 tries")
    position, frames, lengths, series_force = reference.brute_force_arm(
        stiffness,
        arm.rest_length,
        arm.spring_radius,
        tendon,
        arm.spring_angles,
        arm.plate_thickness,
    )
    np.testing.assert_allclose(pose.segment_lengths, lengths, rtol=0, atol=1e-10)
    # The tendon force is the tension of the pose, -dE/dl_t along the paper's path (not Eq.
    # 18's springs-in-series value, which overstates it wherever a segment bends).
    h = 1e-4 * tendon
    tension = -(
        _reference_energy(arm, stiffness, tendon + h)
        - _reference_energy(arm, stiffness, tendon - h)
    ) / (2 * h)
    assert pose.tendon_force == pytest.approx(tension, rel=1e-6)
    assert pose.tendon_force <= series_force * (1 + 1e-12)
    np.testing.assert_allclose(pose.position, position, rtol=0, atol=1e-6)
    ours = arm.frames(stiffness, tendon, model=Model.paper())
    for i, frame in enumerate(frames):
        np.testing.assert_allclose(ours[i][:3, 3], frame[:3, 3], rtol=0, atol=1e-6)
        np.testing.assert_allclose(ours[i][:3, :3], frame[:3, :3], rtol=0, atol=1e-7)
    q = reference.rotation_to_quaternion(frames[-1][:3, :3])
    ours_q = pose.quaternion if pose.quaternion[0] >= 0 else -pose.quaternion
    np.testing.assert_allclose(ours_q, q, rtol=0, atol=1e-7)
    # The energy is Eq. 7 with true spring lengths at the closed-form pose.
    tips = _local_tips(ours, arm.plate_thickness)
    energy = sum(
        reference.segment_energy(
            tips[i], stiffness[i], arm.rest_length[i], arm.spring_radius[i], arm.spring_angles[i]
        )
        for i in range(arm.n_segments)
    )
    assert pose.energy == pytest.approx(energy, rel=1e-10)
    # Spring lengths (Eq. 35) against Eq. 2's vectors, and their forces, compression positive.
    for i in range(arm.n_segments):
        vectors = reference.spring_vectors(tips[i], arm.spring_angles[i], arm.spring_radius[i])
        np.testing.assert_allclose(
            pose.spring_lengths[i], np.linalg.norm(vectors, axis=1), rtol=0, atol=1e-9
        )
        np.testing.assert_allclose(
            pose.spring_forces[i],
            stiffness[i] * (arm.rest_length[i] - np.linalg.norm(vectors, axis=1)),
            atol=1e-8,
        )


@pytest.mark.parametrize("seed", range(10))
def test_equilibrium_matrices_are_eq15_16(seed, random_arm):
    rng = np.random.default_rng(100 + seed)
    arm, stiffness, tendon = random_arm(rng)
    matrices = arm.equilibrium_matrices(stiffness, tendon, model=Model.paper())
    a, b = matrices.A, matrices.B
    lengths, _ = reference.paper_lengths(stiffness, arm.rest_length, tendon)
    theta = reference.spring_angles(arm.n_springs)
    c, s = np.cos(theta), np.sin(theta)
    for i in range(arm.n_segments):
        k = stiffness[i]
        expected_a = np.array(
            [[np.sum(k * c * c), np.sum(k * c * s)], [np.sum(k * c * s), np.sum(k * s * s)]]
        )
        d, l0, radius = lengths[i], arm.rest_length[i], arm.spring_radius[i]
        expected_b = d * (l0 - d) / (2 * radius) * np.array([np.sum(k * c), np.sum(k * s)])
        np.testing.assert_allclose(a[i], expected_a, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(b[i], expected_b, rtol=1e-12, atol=1e-12)


def test_projection_is_the_papers_rule_against_brute_force(random_arm):
    """At an active limit the tip is the brute-force free minimum moved radially onto Eq. 3."""
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(60):
        arm, stiffness, tendon = random_arm(rng, n_segments=1, plate_factor=(3.0, 8.0))
        pose = arm.forward(stiffness, tendon, model=Model.paper())
        if not pose.at_limit[0]:
            continue
        d = pose.segment_lengths[0]
        free = reference.brute_force_segment(
            stiffness[0], arm.rest_length[0], arm.spring_radius[0], d
        )
        if np.hypot(*free[:2]) >= 0.999 * d:
            continue  # no free pose exists; the azimuth is still checked in test_invariants
        limit = d / (2 * arm.plate_radius[0])
        direction = free[:2] / np.hypot(*free[:2])
        expected_xi = d * limit * direction
        np.testing.assert_allclose(pose.position[:2], expected_xi, rtol=0, atol=1e-6)
        # Eq. 3 at equality, in its own form.
        assert np.arccos(pose.position[2] / d) == pytest.approx(np.arcsin(limit), abs=1e-9)
        checked += 1
    assert checked >= 10
