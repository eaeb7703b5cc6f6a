"""The exact modes against independent brute-force minimisations of Eq. 7."""

import numpy as np
import pytest
import reference
import stiffarm
from stiffarm import paper
from stiffarm.paper import FIG3_STIFFNESS, TABLE1


def _local_tips(arm, stiffness, tendon, **modes):
    frames = arm.frames(stiffness, tendon, **modes)
    return [np.linalg.solve(frames[i], frames[i + 1])[:3, 3] for i in range(arm.n_segments)]


@pytest.mark.parametrize("seed", range(24))
def test_exact_workspace_is_the_minimum_on_the_collision_disc(seed, random_arm):
    rng = np.random.default_rng(7000 + seed)
    arm, stiffness, tendon = random_arm(rng, plate_factor=(2.0, 8.0))
    pose = arm.forward(stiffness, tendon, model=stiffarm.Model(lengths="paper", collisions="exact"))
    lengths, _ = reference.paper_lengths(stiffness, arm.rest_length, tendon)
    np.testing.assert_allclose(pose.segment_lengths, lengths, atol=1e-10)
    tips = _local_tips(
        arm, stiffness, tendon, model=stiffarm.Model(lengths="paper", collisions="exact")
    )
    for i in range(arm.n_segments):
        expected, on_boundary = reference.brute_force_disc(
            stiffness[i], arm.rest_length[i], arm.spring_radius[i], arm.plate_radius[i], lengths[i]
        )
        assert pose.at_limit[i] == on_boundary
        np.testing.assert_allclose(tips[i], expected, rtol=0, atol=1e-6)


def test_exact_workspace_beats_the_projection_where_the_limit_binds(fig3_arm):
    tendon = np.linspace(17.0, 11.0, 7)  # the Fig. 3 segment is on its limit here
    projected = fig3_arm.forward(FIG3_STIFFNESS, tendon, model=stiffarm.Model.paper())
    exact = fig3_arm.forward(
        FIG3_STIFFNESS, tendon, model=stiffarm.Model(lengths="paper", collisions="exact")
    )
    assert projected.at_limit.all() and exact.at_limit.all()
    assert np.all(exact.energy < projected.energy)
    # Both on the boundary circle, at different azimuths (A is anisotropic).
    np.testing.assert_allclose(
        np.hypot(*exact.position[:, :2].T), np.hypot(*projected.position[:, :2].T), rtol=1e-12
    )
    azimuth = lambda p: np.arctan2(p[:, 1], p[:, 0])  # noqa: E731
    assert np.all(np.abs(azimuth(exact.position) - azimuth(projected.position)) > 1e-3)


def test_exact_disc_optimality_conditions(fig3_arm):
    """On the boundary the energy's gradient in s is -mu s with mu >= 0 (it points out of the
    disc, so moving inwards costs energy); inside the disc it vanishes."""
    for tendon in [25.0, 13.0]:
        pose = fig3_arm.forward(
            FIG3_STIFFNESS, tendon, model=stiffarm.Model(lengths="paper", collisions="exact")
        )
        d = pose.segment_lengths[0]
        s = pose.position[:2] / d
        energy = lambda s_: reference.segment_energy(
            reference.tip_from_s(s_, d),
            FIG3_STIFFNESS,  # noqa: E731
            31.0,
            25.0,
        )
        h = 1e-6
        gradient = np.array([(energy(s + h * e) - energy(s - h * e)) / (2 * h) for e in np.eye(2)])
        scale = np.abs(gradient).max() + FIG3_STIFFNESS.sum() * 25.0 * (31.0 - d)
        if pose.at_limit[0]:
            mu = -gradient @ s / (s @ s)
            assert mu > 0
            np.testing.assert_allclose(gradient, -mu * s, atol=1e-6 * scale)
        else:
            assert np.abs(gradient).max() < 1e-6 * scale


@pytest.mark.parametrize("seed", range(16))
def test_exact_lengths_without_plates_are_the_brute_force_minimum(seed, random_arm):
    rng = np.random.default_rng(8000 + seed)
    for _draw in range(1000):  # bounded: fails, never hangs
        arm, stiffness, tendon = random_arm(rng, plate_factor=(1.0, 1.0))
        if arm.n_segments == 1:
            continue
        try:
            pose = arm.forward(
                stiffness, tendon, model=stiffarm.Model(lengths="exact", collisions="none")
            )
        except ValueError:
            continue  # no pose without plates for this draw
        if np.all(pose.segment_lengths > 0.05 * arm.rest_length):
            break
    else:
        raise AssertionError("no draw met the conditions in 1000 tries")
    position, lengths, energy = reference.brute_force_exact_lengths_free(
        stiffness,
        arm.rest_length,
        arm.spring_radius,
        tendon,
        reference.paper_lengths(stiffness, arm.rest_length, tendon)[0],
    )
    np.testing.assert_allclose(pose.segment_lengths, lengths, atol=1e-6)
    np.testing.assert_allclose(pose.position, position, atol=1e-6)
    assert pose.energy == pytest.approx(energy, rel=1e-9)
    # Optimality: one tendon force in every segment, K_eff (l0 - d) = F.
    a = arm.equilibrium_matrices(
        stiffness, tendon, model=stiffarm.Model(lengths="exact", collisions="none")
    ).A
    theta = arm.spring_angles  # (n_segments, n_springs)
    e = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    b = np.einsum("nv,nvi->ni", stiffness, e)
    k_eff = stiffness.sum(axis=1) - np.einsum(
        "ni,ni->n", b, np.linalg.solve(a, b[..., None])[..., 0]
    )
    np.testing.assert_allclose(
        k_eff * (arm.rest_length - pose.segment_lengths), pose.tendon_force, rtol=1e-9
    )
    # Never more energy than the paper's lengths.
    assert (
        pose.energy
        <= arm.forward(
            stiffness, tendon, model=stiffarm.Model(lengths="paper", collisions="none")
        ).energy
        + 1e-12
    )


@pytest.mark.parametrize("seed", range(12))
def test_exact_lengths_with_plates_against_slsqp(seed, random_arm):
    rng = np.random.default_rng(9000 + seed)
    arm, stiffness, tendon = random_arm(rng, plate_factor=(2.0, 6.0))
    pose = arm.forward(stiffness, tendon, model=stiffarm.Model.exact())
    _, lengths, energy = reference.brute_force_exact_with_plates(
        stiffness,
        arm.rest_length,
        arm.spring_radius,
        arm.plate_radius,
        tendon,
        pose.segment_lengths * 0.9 + 0.1 * tendon / arm.n_segments,
    )
    # A general solver stalls near 1e-5 mm on these flat minima: compare energies (SLSQP's
    # landed on the feasible set, see the reference).
    assert pose.energy <= energy * (1 + 1e-9)
    assert pose.energy == pytest.approx(energy, rel=1e-7)
    np.testing.assert_allclose(pose.segment_lengths.sum(), tendon, rtol=1e-9)
    # The same or lower energy than every other mode on the same input.
    assert pose.energy <= arm.forward(
        stiffness, tendon, model=stiffarm.Model(lengths="paper", collisions="exact")
    ).energy * (1 + 1e-9)


def test_exact_modes_on_the_design_worked_example(table1_arm):
    # Table I configuration II at l_t = 40 mm (exact lengths [5.127, 20.410, 14.463] mm
    # without plates) is the right energy minimum of the length model, but it needs segment
    # 1's spring 4 at about -3.1 mm, through its plate: no pose has it, and collisions="none"
    # says so.
    with pytest.raises(stiffarm.NoPoseError, match="segment 1 needs spring 4 at length -3.1"):
        table1_arm.forward(
            TABLE1["II"], 40.0, model=stiffarm.Model(lengths="exact", collisions="none")
        )
    # With the plates the true minimum exists; it lies at other lengths, since segment 1's
    # plates meet their limit.
    pose = table1_arm.forward(TABLE1["II"], 40.0, model=stiffarm.Model.exact())
    assert pose.at_limit[0] and np.all(pose.spring_lengths >= 0)
    assert pose.segment_lengths.sum() == pytest.approx(40.0, rel=1e-12)


@pytest.mark.parametrize(
    "modes",
    [
        dict(model=stiffarm.Model(lengths="exact", collisions="exact")),
        dict(model=stiffarm.Model(lengths="exact", collisions="none")),
        dict(model=stiffarm.Model(lengths="paper", collisions="exact")),
    ],
)
def test_slack_tendon_rests_straight_in_every_mode(table1_arm, modes):
    pose = table1_arm.forward(TABLE1["I"], [93.0, 120.0], **modes)
    np.testing.assert_allclose(pose.position, [[0, 0, 93.0]] * 2, atol=1e-12)
    assert np.all(pose.tendon_force == 0) and np.all(pose.energy == 0)


def test_exact_lengths_survive_tendons_too_short_for_eq18(table1_arm):
    """Eq. 18 needs a non-positive length below ~20.4 mm here; the exact program keeps every
    length non-negative instead."""
    with pytest.raises(ValueError, match="Eq. 18"):
        table1_arm.forward(TABLE1["II"], 15.0, model=stiffarm.Model.paper())
    pose = table1_arm.forward(TABLE1["II"], 15.0, model=stiffarm.Model.exact())
    assert np.all(pose.segment_lengths >= 0)
    assert pose.segment_lengths.sum() == pytest.approx(15.0, rel=1e-9)


def test_energy_landscape_is_eq13_and_its_minimum_is_the_closed_form(fig3_arm):
    d = 20.0
    x, y = np.meshgrid(np.linspace(-3, 3, 301), np.linspace(-3, 3, 301))
    landscape = fig3_arm.energy_landscape(FIG3_STIFFNESS, 0, d, x, y)
    assert landscape.shape == x.shape
    for j in [(0, 0), (150, 150), (37, 201)]:
        tip = reference.tip_from_xi(np.array([x[j], y[j]]), d)
        assert landscape[j] == pytest.approx(
            reference.segment_energy(tip, FIG3_STIFFNESS, 31.0, 25.0), rel=1e-12
        )
    free = fig3_arm.forward(
        FIG3_STIFFNESS, d, model=stiffarm.Model(lengths="paper", collisions="none")
    ).position[:2]
    best = np.unravel_index(np.argmin(landscape), landscape.shape)
    assert np.hypot(x[best] - free[0], y[best] - free[1]) <= 0.02 * np.sqrt(2) + 1e-12
    outside = fig3_arm.energy_landscape(FIG3_STIFFNESS, 0, d, 30.0, 0.0)
    assert np.isnan(outside)
    with pytest.raises(ValueError, match="segment"):
        fig3_arm.energy_landscape(FIG3_STIFFNESS, 1, d, x, y)
    assert (
        fig3_arm.energy(FIG3_STIFFNESS, d, model=stiffarm.Model.paper())
        == fig3_arm.forward(FIG3_STIFFNESS, d, model=stiffarm.Model.paper()).energy
    )


def test_whole_arm_program_shares_one_tendon_force(table1_arm):
    """Where plate limits bind (configuration II at 28 mm), every segment's energy, minimised
    over its bending on the collision disc (brute force), falls with its length at the same
    rate: the tendon force F."""
    modes = dict(model=stiffarm.Model(lengths="exact", collisions="exact"))
    pose = table1_arm.forward(TABLE1["II"], 28.0, **modes)
    assert pose.at_limit.sum() == 2
    for i in range(3):
        d = pose.segment_lengths[i]

        def reduced(length):
            tip, _ = reference.brute_force_disc(TABLE1["II"][i], 31.0, 25.0, 63.0, length)
            return reference.segment_energy(tip, TABLE1["II"][i], 31.0, 25.0)

        h = 1e-4 * d
        slope = (reduced(d + h) - reduced(d - h)) / (2 * h)
        assert -slope == pytest.approx(pose.tendon_force, rel=1e-5)


def test_exact_lengths_without_plates_never_return_an_impossible_pose():
    arm = stiffarm.Arm(2, 6, rest_length=31.0, spring_radius=10.0, plate_radius=10.0)
    k = np.array([[2, 0.3, 0.3, 0.3, 0.3, 2], [1, 1, 1, 1, 1, 1.0]])
    with pytest.raises(ValueError, match=r"\|xi\|/d|zero length"):
        arm.forward(k, 10.0, model=stiffarm.Model(lengths="exact", collisions="none"))
    with pytest.raises(ValueError, match=r"closes segment 1 to zero length"):
        paper.hardware_arm().forward(
            paper.TABLE1["II"], 15.0, model=stiffarm.Model(lengths="exact", collisions="none")
        )
    # With the plates the same tendon is fine: the segment closes, its plates flat.
    pose = paper.hardware_arm().forward(paper.TABLE1["II"], 15.0, model=stiffarm.Model.exact())
    assert pose.segment_lengths[0] == 0.0 and np.all(pose.spring_lengths >= 0)
