"""The closed form against an independent brute-force minimisation of Eq. 7."""

import numpy as np
import pytest

import reference
from conftest import random_arm


def _local_tips(frames):
    """Each segment's tip in its own (bottom-plate) frame, from global frames."""
    return [np.linalg.solve(frames[i], frames[i + 1])[:3, 3] for i in range(len(frames) - 1)]


@pytest.mark.parametrize("seed", range(40))
def test_closed_form_equals_brute_force_minimum_of_eq7(seed):
    rng = np.random.default_rng(seed)
    while True:  # draw until no plate limit binds: Eq. 7's free minimum is then the answer
        arm, stiffness, tendon = random_arm(rng, plate_factor=(1.0, 1.0))
        pose = arm.forward(stiffness, tendon)
        if not pose.at_limit.any():
            break
    position, frames, lengths, force = reference.brute_force_arm(
        stiffness, arm.rest_length, arm.spring_radius, tendon)
    np.testing.assert_allclose(pose.segment_lengths, lengths, rtol=0, atol=1e-10)
    assert pose.tendon_force == pytest.approx(force, rel=1e-12)
    np.testing.assert_allclose(pose.position, position, rtol=0, atol=1e-6)
    ours = arm.frames(stiffness, tendon)
    for i, frame in enumerate(frames):
        np.testing.assert_allclose(ours[i][:3, 3], frame[:3, 3], rtol=0, atol=1e-6)
        np.testing.assert_allclose(ours[i][:3, :3], frame[:3, :3], rtol=0, atol=1e-7)
    q = reference.rotation_to_quaternion(frames[-1][:3, :3])
    ours_q = pose.quaternion if pose.quaternion[0] >= 0 else -pose.quaternion
    np.testing.assert_allclose(ours_q, q, rtol=0, atol=1e-7)
    # The energy is Eq. 7 with true spring lengths at the closed-form pose.
    tips = _local_tips(ours)
    energy = sum(reference.segment_energy(tips[i], stiffness[i], arm.rest_length[i],
                                          arm.spring_radius[i]) for i in range(arm.n_segments))
    assert pose.energy == pytest.approx(energy, rel=1e-10)
    # Spring lengths (Eq. 35) against Eq. 2's vectors.
    for i in range(arm.n_segments):
        vectors = reference.spring_vectors(tips[i], arm.n_springs, arm.spring_radius[i])
        np.testing.assert_allclose(pose.spring_lengths[i], np.linalg.norm(vectors, axis=1),
                                   rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(10))
def test_equilibrium_matrices_are_eq15_16(seed):
    rng = np.random.default_rng(100 + seed)
    arm, stiffness, tendon = random_arm(rng)
    a, b = arm.equilibrium_matrices(stiffness, tendon)
    lengths, _ = reference.paper_lengths(stiffness, arm.rest_length, tendon)
    theta = reference.spring_angles(arm.n_springs)
    c, s = np.cos(theta), np.sin(theta)
    for i in range(arm.n_segments):
        k = stiffness[i]
        expected_a = np.array([[np.sum(k * c * c), np.sum(k * c * s)],
                               [np.sum(k * c * s), np.sum(k * s * s)]])
        d, l0, radius = lengths[i], arm.rest_length[i], arm.spring_radius[i]
        expected_b = d * (l0 - d) / (2 * radius) * np.array([np.sum(k * c), np.sum(k * s)])
        np.testing.assert_allclose(a[i], expected_a, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(b[i], expected_b, rtol=1e-12, atol=1e-12)


def test_projection_is_the_papers_rule_against_brute_force():
    """At an active limit the tip is the brute-force free minimum moved radially onto Eq. 3."""
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(60):
        arm, stiffness, tendon = random_arm(rng, n_segments=1, plate_factor=(3.0, 8.0))
        pose = arm.forward(stiffness, tendon)
        if not pose.at_limit[0]:
            continue
        d = pose.segment_lengths[0]
        free = reference.brute_force_segment(stiffness[0], arm.rest_length[0],
                                             arm.spring_radius[0], d)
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
