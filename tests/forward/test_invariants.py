"""Physical invariants of the paper's model."""

import numpy as np
import pytest
import stiffarm


def _rz(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


@pytest.mark.parametrize("n_segments", [1, 2, 4])
def test_uniform_stiffness_is_straight(n_segments):
    arm = stiffarm.Arm(n_segments, 6, rest_length=20.0, spring_radius=5.0, plate_radius=8.0)
    stiffness = np.full((n_segments, 6), 0.7)
    pose = arm.forward(stiffness, 0.6 * 20.0 * n_segments, model=stiffarm.Model.paper())
    np.testing.assert_allclose(pose.position, [0, 0, 12.0 * n_segments], atol=1e-12)
    np.testing.assert_allclose(pose.quaternion, [1, 0, 0, 0], atol=1e-15)
    assert not pose.at_limit.any()
    np.testing.assert_allclose(pose.spring_lengths, 12.0, atol=1e-12)


@pytest.mark.parametrize("seed", range(12))
def test_rolling_the_rings_rotates_the_arm_about_base_z(seed, random_arm):
    rng = np.random.default_rng(seed)
    arm, stiffness, tendon = random_arm(rng)
    pose = arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
    rolled = arm.forward(np.roll(stiffness, 1, axis=-1), tendon, model=stiffarm.Model.paper())
    angle = 2 * np.pi / arm.n_springs
    np.testing.assert_allclose(rolled.position, _rz(angle) @ pose.position, atol=1e-10)
    np.testing.assert_allclose(rolled.segment_tips, pose.segment_tips @ _rz(angle).T, atol=1e-10)
    half = np.array([np.cos(angle / 2), 0, 0, np.sin(angle / 2)])
    conj = half * [1, -1, -1, -1]
    np.testing.assert_allclose(
        rolled.quaternion, _qmul(_qmul(half, pose.quaternion), conj), atol=1e-12
    )
    np.testing.assert_array_equal(rolled.at_limit, pose.at_limit)


@pytest.mark.parametrize("seed", range(8))
def test_scaling_one_segment_keeps_its_bending_at_its_length(seed, random_arm):
    rng = np.random.default_rng(20 + seed)
    arm, stiffness, tendon = random_arm(rng, n_segments=3)
    scaled = stiffness.copy()
    scaled[1] *= 3.7
    frames = arm.frames(scaled, tendon, model=stiffarm.Model.paper())
    local = np.linalg.solve(frames[1], frames[2])[:3, 3]  # segment 2's tip in its own frame
    d = np.linalg.norm(local)
    # One segment of the same geometry with the unscaled ring, at that same length.
    single = stiffarm.Arm(
        1, arm.n_springs, arm.rest_length[1], arm.spring_radius[1], arm.plate_radius[1]
    )
    np.testing.assert_allclose(
        single.forward(stiffness[1], d, model=stiffarm.Model.paper()).position, local, atol=1e-10
    )


@pytest.mark.parametrize("seed", range(8))
def test_one_segment_pose_ignores_the_stiffness_scale(seed, random_arm):
    rng = np.random.default_rng(40 + seed)
    arm, stiffness, tendon = random_arm(rng, n_segments=1)
    pose = arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
    scaled = arm.forward(stiffness * 5.0, tendon, model=stiffarm.Model.paper())
    np.testing.assert_allclose(scaled.position, pose.position, atol=1e-12)


@pytest.mark.parametrize("seed", range(8))
def test_scaling_every_stiffness_keeps_the_pose_and_scales_the_force(seed, random_arm):
    rng = np.random.default_rng(60 + seed)
    arm, stiffness, tendon = random_arm(rng)
    pose = arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
    scaled = arm.forward(2.5 * stiffness, tendon, model=stiffarm.Model.paper())
    np.testing.assert_allclose(scaled.position, pose.position, atol=1e-11)
    np.testing.assert_allclose(scaled.segment_lengths, pose.segment_lengths, atol=1e-12)
    assert scaled.tendon_force == pytest.approx(2.5 * pose.tendon_force, rel=1e-12)
    assert scaled.energy == pytest.approx(2.5 * pose.energy, rel=1e-12)


@pytest.mark.parametrize("seed", range(12))
def test_projected_tip_is_on_the_boundary_at_the_same_azimuth(seed, random_arm):
    rng = np.random.default_rng(80 + seed)
    arm, stiffness, tendon = random_arm(rng, n_segments=1, plate_factor=(3.0, 8.0))
    matrices = arm.equilibrium_matrices(stiffness, tendon, model=stiffarm.Model.paper())
    a, b = matrices.A, matrices.B
    free_xi = -np.linalg.solve(a[0], b[0])  # Eq. 14, computed here from A and B
    pose = arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
    d = pose.segment_lengths[0]
    limit = d * d / (2 * arm.plate_radius[0])  # |xi| at the boundary of Eq. 3
    xi = pose.position[:2]
    if np.linalg.norm(free_xi) > limit:
        assert pose.at_limit[0]
        assert np.linalg.norm(xi) == pytest.approx(limit, rel=1e-12)
        assert np.arctan2(xi[1], xi[0]) == pytest.approx(
            np.arctan2(free_xi[1], free_xi[0]), abs=1e-12
        )
    else:
        assert not pose.at_limit[0]
        np.testing.assert_allclose(xi, free_xi, atol=1e-12)
    assert np.linalg.norm(pose.position) == pytest.approx(d, rel=1e-13)


@pytest.mark.parametrize("seed", range(8))
def test_segment_lengths_sum_to_a_taut_tendon(seed, random_arm):
    rng = np.random.default_rng(100 + seed)
    arm, stiffness, tendon = random_arm(rng)
    pose = arm.forward(stiffness, tendon, model=stiffarm.Model.paper())
    assert pose.segment_lengths.sum() == pytest.approx(tendon, rel=1e-13)
    assert pose.tendon_force > 0
    # Eq. 17-18: one springs-in-series force K_eq (l0 - d) shared by every segment.
    k_eq = stiffness.sum(axis=1)
    series = k_eq * (arm.rest_length - pose.segment_lengths)
    np.testing.assert_allclose(series, series[0], rtol=1e-10)
    # The reported force is the tension of the pose, -dE/dl_t along the paper's path; bending
    # relaxes a segment axially, so it never exceeds the springs-in-series value.
    h = 1e-5 * tendon
    tension = -(
        arm.energy(stiffness, tendon + h, model=stiffarm.Model.paper())
        - arm.energy(stiffness, tendon - h, model=stiffarm.Model.paper())
    ) / (2 * h)
    assert pose.tendon_force == pytest.approx(tension, rel=1e-6)
    assert pose.tendon_force <= series[0] * (1 + 1e-12)


def test_slack_tendon_rests_straight(table1_arm):
    from stiffarm.paper import TABLE1

    for tendon in [93.0, 100.0, 1e6]:
        pose = table1_arm.forward(TABLE1["II"], tendon, model=stiffarm.Model.paper())
        np.testing.assert_allclose(pose.position, [0, 0, 93.0], atol=1e-12)
        assert pose.tendon_force == 0.0 and pose.energy == 0.0
        np.testing.assert_allclose(pose.segment_lengths, 31.0)


def test_frames_are_rigid_and_end_at_the_pose(table1_arm):
    from stiffarm.paper import TABLE1

    tendon = np.linspace(93, 28, 7)
    frames = table1_arm.frames(TABLE1["II"], tendon, model=stiffarm.Model.paper())
    pose = table1_arm.forward(TABLE1["II"], tendon, model=stiffarm.Model.paper())
    assert frames.shape == (7, 4, 4, 4)
    np.testing.assert_allclose(frames[:, 0], np.broadcast_to(np.eye(4), (7, 4, 4)))
    rot = frames[..., :3, :3]
    np.testing.assert_allclose(
        rot @ np.swapaxes(rot, -1, -2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-13
    )
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-13)
    np.testing.assert_allclose(frames[:, -1, :3, 3], pose.position, atol=1e-12)
    np.testing.assert_allclose(frames[:, 1:, :3, 3], pose.segment_tips, atol=1e-12)
    np.testing.assert_array_equal(frames[..., 3, :], np.broadcast_to([0, 0, 0, 1.0], (7, 4, 4)))
