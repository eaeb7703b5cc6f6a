"""The hardware geometry: spring angles, ring offsets and plate thickness."""

import numpy as np
import pytest
import reference
import stiffarm
from stiffarm.paper import FIG3_STIFFNESS, TABLE1


def _rz(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_explicit_default_angles_reproduce_the_default_bit_for_bit(table1_arm):
    explicit = stiffarm.Arm(3, 6, 31.0, 25.0, 63.0, spring_angles=2 * np.pi * np.arange(6) / 6)
    tendon = np.linspace(93.0, 33.0, 7)
    default = table1_arm.forward(TABLE1["I"], tendon, model=stiffarm.Model.paper())
    given = explicit.forward(TABLE1["I"], tendon, model=stiffarm.Model.paper())
    for name in default.keys():
        np.testing.assert_array_equal(default[name], given[name])
    assert explicit == table1_arm


def test_the_papers_printed_formula_is_the_default_ring_turned_by_one_spring(fig3_arm):
    # theta_v = 2 pi v / N_v (v = 1..N_v, as printed) is the default ring turned by 2 pi / N_v.
    printed = stiffarm.Arm(1, 6, 31.0, 25.0, 63.0, spring_angles=2 * np.pi * np.arange(1, 7) / 6)
    turned = stiffarm.Arm(1, 6, 31.0, 25.0, 63.0, ring_offset=2 * np.pi / 6)
    a = printed.forward(FIG3_STIFFNESS, 20.0, model=stiffarm.Model.paper())
    b = turned.forward(FIG3_STIFFNESS, 20.0, model=stiffarm.Model.paper())
    np.testing.assert_allclose(a.position, b.position, atol=1e-12)
    # ... and puts the Fig. 3 tip at ~250 deg (mostly -y), which the paper's text contradicts.
    azimuth = np.degrees(np.arctan2(a.position[1], a.position[0])) % 360
    assert 245 < azimuth < 255


@pytest.mark.parametrize("seed", range(10))
def test_turning_every_ring_turns_the_arm_about_base_z(seed, random_arm):
    # Generalises np.roll: with arbitrary (uneven) rings, adding one angle phi to every ring
    # turns the whole arm by phi about the base z axis (plates and all).
    rng = np.random.default_rng(300 + seed)
    arm, stiffness, tendon = random_arm(rng, layout=True)
    phi = rng.uniform(-np.pi, np.pi)
    turned = stiffarm.Arm(
        arm.n_segments,
        arm.n_springs,
        arm.rest_length,
        arm.spring_radius,
        arm.plate_radius,
        spring_angles=arm.spring_angles + phi,
        plate_thickness=arm.plate_thickness,
    )
    for mode in ({}, dict(model=stiffarm.Model(lengths="exact", collisions="exact"))):
        pose, other = (
            arm.forward(stiffness, tendon, **mode),
            turned.forward(stiffness, tendon, **mode),
        )
        np.testing.assert_allclose(other.position, _rz(phi) @ pose.position, atol=1e-9)
        np.testing.assert_allclose(other.segment_tips, pose.segment_tips @ _rz(phi).T, atol=1e-9)
        np.testing.assert_allclose(other.segment_lengths, pose.segment_lengths, atol=1e-10)
        assert other.tendon_force == pytest.approx(pose.tendon_force, rel=1e-9)
        np.testing.assert_array_equal(other.at_limit, pose.at_limit)


def test_a_five_spring_ring_with_one_spring_removed_against_the_reference():
    # A six-spring ring with spring 4 taken out: angles 0, 60, 120, 240, 300 degrees.
    angles = np.radians([0.0, 60.0, 120.0, 240.0, 300.0])
    arm = stiffarm.Arm(
        2,
        5,
        [31.0, 28.0],
        25.0,
        63.0,
        spring_angles=angles,
        ring_offset=[0.0, 0.4],
        plate_thickness=[4.0, 3.0],
    )
    stiffness = np.array([[1.2, 0.8, 1.5, 0.7, 1.0], [0.9, 1.4, 1.1, 0.6, 1.3]])
    for tendon in (55.0, 48.0, 42.0):
        pose = arm.forward(
            stiffness, tendon, model=stiffarm.Model(lengths="paper", collisions="none")
        )
        position, frames, lengths, _ = reference.brute_force_arm(
            stiffness,
            arm.rest_length,
            arm.spring_radius,
            tendon,
            arm.spring_angles,
            arm.plate_thickness,
        )
        np.testing.assert_allclose(pose.segment_lengths, lengths, atol=1e-10)
        np.testing.assert_allclose(pose.position, position, atol=1e-6)
        ours = arm.frames(
            stiffness, tendon, model=stiffarm.Model(lengths="paper", collisions="none")
        )
        for mine, theirs in zip(ours, frames):
            np.testing.assert_allclose(mine, theirs, atol=1e-6)
    # Missing spring 4 (at 180 deg): the soft side is -x, where the ring has no spring.
    assert pose.position[0] < 0


@pytest.mark.parametrize("seed", range(6))
def test_plate_thickness_is_a_rigid_offset_along_each_plate_normal(seed, random_arm):
    rng = np.random.default_rng(500 + seed)
    arm, stiffness, tendon = random_arm(rng, layout=True)
    thin = stiffarm.Arm(
        arm.n_segments,
        arm.n_springs,
        arm.rest_length,
        arm.spring_radius,
        arm.plate_radius,
        spring_angles=arm.spring_angles,
    )
    thick_frames = arm.frames(stiffness, tendon, model=stiffarm.Model.paper())
    thin_frames = thin.frames(stiffness, tendon, model=stiffarm.Model.paper())
    # The same chords (the energy does not see rigid plates), composed with the plates.
    local = [np.linalg.solve(thin_frames[i], thin_frames[i + 1]) for i in range(arm.n_segments)]
    expected = [np.eye(4)]
    for i, transform in enumerate(local):
        plate = np.eye(4)
        plate[2, 3] = arm.plate_thickness[i]
        expected.append(expected[-1] @ transform @ plate)
    np.testing.assert_allclose(thick_frames, np.array(expected), atol=1e-9)
    pose, thin_pose = (
        arm.forward(stiffness, tendon, model=stiffarm.Model.paper()),
        thin.forward(stiffness, tendon, model=stiffarm.Model.paper()),
    )
    np.testing.assert_allclose(pose.position, expected[-1][:3, 3], atol=1e-9)
    np.testing.assert_allclose(pose.segment_lengths, thin_pose.segment_lengths)
    assert pose.energy == thin_pose.energy and pose.tendon_force == thin_pose.tendon_force
    # tendon_length is the sum of the spring gaps whatever the plates.
    assert pose.segment_lengths.sum() == pytest.approx(tendon, rel=1e-13)


def test_paper_plates_move_the_tip_by_millimetres(fig3_arm, table1_arm):
    # The paper's 58 g acrylic plates, ~4 mm thick. One segment: the face sits 4 mm along the
    # top plate's normal, which turns by twice the inclination (no shear, Sec. II-A), so the
    # tip moves sideways by 4 sin(2 alpha) at the same chord.
    thick = stiffarm.Arm(1, 6, 31.0, 25.0, 63.0, plate_thickness=4.0)
    thin_pose = fig3_arm.forward(FIG3_STIFFNESS, 11.0, model=stiffarm.Model.paper())
    shift = (
        thick.forward(FIG3_STIFFNESS, 11.0, model=stiffarm.Model.paper()).position
        - thin_pose.position
    )
    alpha = np.arccos(thin_pose.position[2] / 11.0)
    assert np.hypot(*shift[:2]) == pytest.approx(4.0 * np.sin(2 * alpha), rel=1e-12)
    assert shift[2] == pytest.approx(4.0 * np.cos(2 * alpha), rel=1e-12)
    # Three segments (Table I, configuration II at its final 28 mm): the inner plates tilt the
    # segments above them as well, a sideways error of the size of the paper's RMSEs.
    arm = stiffarm.Arm(3, 6, 31.0, 25.0, 63.0, plate_thickness=4.0)
    moved = (
        arm.forward(TABLE1["II"], 28.0, model=stiffarm.Model.paper()).position
        - table1_arm.forward(TABLE1["II"], 28.0, model=stiffarm.Model.paper()).position
    )
    assert 0.5 < np.hypot(*moved[:2]) < 3.0


MODES = [
    dict(model=stiffarm.Model(lengths="paper", collisions="project")),
    dict(model=stiffarm.Model(lengths="paper", collisions="exact")),
    dict(model=stiffarm.Model(lengths="paper", collisions="none")),
    dict(model=stiffarm.Model(lengths="exact", collisions="exact")),
    dict(model=stiffarm.Model(lengths="exact", collisions="none")),
]


@pytest.mark.parametrize("mode", MODES, ids=lambda m: repr(m["model"]))
@pytest.mark.parametrize("seed", range(6))
def test_tendon_force_is_minus_the_energy_derivative_in_every_mode(mode, seed, random_arm):
    rng = np.random.default_rng(700 + seed)
    checked = 0
    for _ in range(50):
        arm, stiffness, tendon = random_arm(rng, plate_factor=(1.0, 2.0), layout=seed % 2 == 1)
        h = 1e-5 * tendon
        try:
            poses = arm.forward(stiffness, [tendon - h, tendon, tendon + h], **mode)
        except ValueError:
            continue  # no pose without plates
        if poses.at_limit[0].tolist() != poses.at_limit[2].tolist():
            continue  # a limit switching inside the difference: a kink
        tension = -(poses.energy[2] - poses.energy[0]) / (2 * h)
        assert poses.tendon_force[1] == pytest.approx(tension, rel=1e-6, abs=1e-9)
        # In the exact modes every segment balances it: springs' axial forces at the limit
        # share it with the plates, so check the energy balance only.
        checked += 1
        if checked == 3:
            break
    assert checked == 3


def test_spring_forces_are_compression_times_stiffness(table1_arm):
    pose = table1_arm.forward(TABLE1["II"], 40.0, model=stiffarm.Model.paper())
    np.testing.assert_allclose(
        pose.spring_forces, TABLE1["II"] * (31.0 - pose.spring_lengths), rtol=1e-14
    )
    assert np.all(pose.spring_forces > 0)  # every spring compressed by the tendon


def test_beyond_two_plate_radii_a_segment_may_fold_flat():
    # Eq. 3 is undefined for d > 2 R_o; the library then bounds sin(inclination) by 1 only.
    arm = stiffarm.Arm(1, 3, rest_length=100.0, spring_radius=1.0, plate_radius=1.0)
    ring = [1.0, 1.0, 1e-3]
    pose = arm.forward(ring, 60.0, model=stiffarm.Model.paper())  # d = 60 > 2 R_o = 2
    inclination = np.arcsin(np.hypot(*pose.position[:2]) / 60.0)
    # asin(1 - e) = pi/2 - sqrt(2 e): rounding of 1e-16 in |s| shows as 1.5e-8 rad here.
    assert pose.at_limit[0] and inclination == pytest.approx(np.pi / 2, abs=1e-7)
    assert abs(pose.position[2]) < 1e-6  # the plate turned over, z = 0
    with pytest.raises(ValueError, match="folded flat"):
        arm.jacobian(ring, 60.0, model=stiffarm.Model.paper())
    # Below 2 R_o, Eq. 3 holds as printed.
    short = stiffarm.Arm(1, 3, rest_length=100.0, spring_radius=1.0, plate_radius=40.0)
    pose = short.forward(ring, 60.0, model=stiffarm.Model.paper())
    assert np.arcsin(np.hypot(*pose.position[:2]) / 60.0) == pytest.approx(
        np.arcsin(60.0 / 80.0), abs=1e-12
    )


def test_random_layout_is_used(table1_arm, random_layout):
    layout = random_layout(np.random.default_rng(0), 3, 6)
    arm = stiffarm.Arm(3, 6, 31.0, 25.0, 63.0, **layout)
    assert arm != table1_arm
    # Offsets are applied modulo 2 pi: the same directions.
    turned = layout["spring_angles"] + layout["ring_offset"][:, None]
    np.testing.assert_allclose(np.exp(1j * arm.spring_angles), np.exp(1j * turned), atol=1e-12)
    again = __import__("pickle").loads(__import__("pickle").dumps(arm))
    assert again == arm and hash(again) == hash(arm)
    assert "plate_thickness" in repr(arm) and "spring_angles" in repr(arm)
