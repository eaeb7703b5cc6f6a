"""Inverse problems: the direct stiffness solve and the reachable workspace (identification from
measurements is in ``tests/calibration``)."""

import numpy as np
import pytest
import stiffarm
from stiffarm import paper

LOW, HIGH = 0.3, 1.2


@pytest.fixture(scope="module")
def segment():
    return paper.control_segment()


@pytest.mark.parametrize("seed", range(20))
def test_one_segment_round_trip(segment, seed):
    rng = np.random.default_rng(seed)
    tendon = rng.uniform(4.0, 9.5)
    goal = segment.forward(rng.uniform(LOW, HIGH, 6), tendon, model=stiffarm.Model.paper()).position
    for prefer in ("uniform", "soft", "stiff"):
        solution = stiffarm.solve_stiffness(
            segment, goal, LOW, HIGH, prefer=prefer, model=stiffarm.Model.paper(), seed=0
        )
        ring, length = solution.stiffness, solution.tendon_length
        assert solution.success and solution.residual < 1e-6 and solution["iterations"] == 0
        assert length == pytest.approx(tendon, rel=1e-12)
        assert ring.shape == (1, 6) and ring.min() >= LOW and ring.max() <= HIGH
        np.testing.assert_allclose(
            segment.forward(ring, length, model=stiffarm.Model.paper()).position, goal, atol=1e-6
        )


def test_reference_is_the_closest_solution(segment):
    goal = segment.forward(
        [0.5, 0.7, 0.9, 1.1, 0.8, 0.6], 7.0, model=stiffarm.Model.paper()
    ).position
    reference = np.array([0.6, 0.6, 1.0, 1.0, 0.7, 0.7])
    ring = stiffarm.solve_stiffness(
        segment, goal, LOW, HIGH, reference=reference, model=stiffarm.Model.paper(), seed=0
    ).stiffness[0]
    # Any other ring holding the tip (here: a perturbation within M(xi) K = 0 and the box) is
    # no closer to the reference.
    m = segment.control_matrix(ring, 7.0, model=stiffarm.Model.paper())[0]
    null = np.linalg.svd(m)[2][2:]
    rng = np.random.default_rng(0)
    for _ in range(200):
        other = ring + 0.05 * rng.normal(size=4) @ null
        if other.min() >= LOW and other.max() <= HIGH:
            assert np.linalg.norm(other - reference) >= np.linalg.norm(ring - reference) - 1e-9


def test_unreachable_targets_raise_with_the_distance(segment):
    d = 6.0
    region = stiffarm.reachable(segment, LOW, HIGH, d, model=stiffarm.Model.paper(), seed=0)
    reach = np.interp(0.0, region.angles, region.radius)
    far = np.array([reach + 0.5, 0.0, np.sqrt(d * d - (reach + 0.5) ** 2)])
    with pytest.raises(stiffarm.UnreachableError) as info:
        stiffarm.solve_stiffness(segment, far, LOW, HIGH, model=stiffarm.Model.paper(), seed=0)
    assert isinstance(info.value, ValueError)
    assert info.value.distance == pytest.approx(0.5, abs=0.02)
    with pytest.raises(stiffarm.UnreachableError, match="rest length"):
        stiffarm.solve_stiffness(
            segment, [0.5, 0.0, 10.0], LOW, HIGH, model=stiffarm.Model.paper(), seed=0
        )
    with pytest.raises(stiffarm.UnreachableError, match="tendon length"):
        stiffarm.solve_stiffness(
            segment,
            [0.5, 0.0, 5.0],
            LOW,
            HIGH,
            tendon_length=7.0,
            model=stiffarm.Model.paper(),
            seed=0,
        )
    # The bounds are checked in the core, which names the bound at fault.
    with pytest.raises(stiffarm.StiffarmError, match=r"k_max at segment 1, spring 1: got 0.5"):
        stiffarm.solve_stiffness(
            segment, [0.5, 0.0, 5.0], 1.0, 0.5, model=stiffarm.Model.paper(), seed=0
        )
    with pytest.raises(ValueError, match="prefer"):
        stiffarm.solve_stiffness(
            segment,
            [0.5, 0.0, 5.0],
            LOW,
            HIGH,
            prefer="random",
            model=stiffarm.Model.paper(),
            seed=0,
        )


@pytest.mark.slow
def test_reachable_boundary_agrees_with_brute_force(segment):
    d = 6.0
    region = stiffarm.reachable(
        segment, LOW, HIGH, d, n_directions=90, model=stiffarm.Model.paper(), seed=0
    )
    np.testing.assert_allclose(np.linalg.norm(region.boundary, axis=1), d, rtol=1e-12)
    rng = np.random.default_rng(1)
    # Random rings within the bounds: every tip lies inside the boundary (up to its 1e-9 d
    # resolution and the linear interpolation between directions).
    tips = segment.forward(
        rng.uniform(LOW, HIGH, (4000, 6)), d, model=stiffarm.Model.paper()
    ).position
    ratio = np.hypot(tips[:, 0], tips[:, 1]) / np.interp(
        np.mod(np.arctan2(tips[:, 1], tips[:, 0]), 2 * np.pi),
        np.append(region.angles, 2 * np.pi),
        np.append(region.radius, region.radius[0]),
    )
    assert ratio.max() <= 1.002
    assert ratio.max() > 0.9  # and the sample comes close to it
    # Points just inside are hit by solve_stiffness; points clearly outside raise.
    for angle, radius in list(zip(region.angles, region.radius))[::9]:
        for factor, reachable in ((0.98, True), (1.05, False)):
            rho = factor * radius
            point = np.array([rho * np.cos(angle), rho * np.sin(angle), np.sqrt(d * d - rho * rho)])
            assert bool(region.contains(point)) == reachable
            if reachable:
                ring = stiffarm.solve_stiffness(
                    segment, point, LOW, HIGH, model=stiffarm.Model.paper(), seed=0
                ).stiffness
                np.testing.assert_allclose(
                    segment.forward(ring, d, model=stiffarm.Model.paper()).position,
                    point,
                    atol=1e-6,
                )
            else:
                with pytest.raises(stiffarm.UnreachableError):
                    stiffarm.solve_stiffness(
                        segment, point, LOW, HIGH, model=stiffarm.Model.paper(), seed=0
                    )


def test_reachable_samples_several_segments():
    arm = paper.hardware_arm()
    region = stiffarm.reachable(
        arm, 0.3, 3.0, 60.0, n_samples=2000, seed=3, model=stiffarm.Model.paper()
    )
    # Reachable is split by what it holds: several segments give a sample only.
    assert isinstance(region, stiffarm.ReachableSample) and isinstance(region, stiffarm.Reachable)
    assert region.samples.shape == (2000, 3)
    assert not hasattr(region, "boundary") and not hasattr(region, "contains")


@pytest.mark.parametrize("seed", range(10))
def test_three_segment_round_trip(seed):
    arm = paper.hardware_arm()
    rng = np.random.default_rng(100 + seed)
    goal = arm.forward(
        rng.uniform(0.3, 3.0, (3, 6)), rng.uniform(45, 85), model=stiffarm.Model.paper()
    ).position
    solution = stiffarm.solve_stiffness(arm, goal, 0.3, 3.0, model=stiffarm.Model.paper(), seed=0)
    stiffness, tendon = solution.stiffness, solution.tendon_length
    assert solution.success and solution.residual <= 1e-9 and solution.iterations >= 1
    assert stiffness.min() >= 0.3 and stiffness.max() <= 3.0
    np.testing.assert_allclose(
        arm.forward(stiffness, tendon, model=stiffarm.Model.paper()).position, goal, atol=1e-6
    )
    fixed = stiffarm.solve_stiffness(
        arm, goal, 0.3, 3.0, tendon_length=tendon, model=stiffarm.Model.paper(), seed=0
    ).stiffness
    np.testing.assert_allclose(
        arm.forward(fixed, tendon, model=stiffarm.Model.paper()).position, goal, atol=1e-6
    )


def test_three_segment_unreachable_reports_a_distance():
    arm = paper.hardware_arm()
    with pytest.raises(stiffarm.UnreachableError) as info:
        stiffarm.solve_stiffness(
            arm, [40.0, 0.0, 40.0], 0.9, 1.1, model=stiffarm.Model.paper(), seed=0
        )
    assert info.value.distance > 1.0


def test_one_segment_inverse_with_a_thick_top_plate():
    # The target is the top plate's outer face: solve_stiffness and reachable map it to the
    # chord (closed form, DESIGN: face + t z is parallel to the chord) and back.
    arm = stiffarm.Arm(1, 6, 31.0, 25.0, 63.0, plate_thickness=4.0)
    ring = np.array([1.2, 0.9, 0.7, 0.6, 0.8, 1.1])
    pose = arm.forward(ring, 20.0, model=stiffarm.Model.paper())
    solution = stiffarm.solve_stiffness(
        arm, pose.position, 0.3, 3.0, model=stiffarm.Model.paper(), seed=0
    )
    k, tendon = solution.stiffness, solution.tendon_length
    assert tendon == pytest.approx(20.0, rel=1e-12)
    np.testing.assert_allclose(
        arm.forward(k, tendon, model=stiffarm.Model.paper()).position, pose.position, atol=1e-9
    )
    region = stiffarm.reachable(
        arm, 0.3, 3.0, 20.0, n_directions=36, model=stiffarm.Model.paper(), seed=0
    )
    assert region.contains(pose.position)
    lean = region.boundary[0]
    assert not region.contains(lean * [1.05, 1.05, 1.0])


def test_reachable_validates_the_tendon_and_knows_a_slack_one():
    segment = paper.control_segment()
    for bad in (-3.0, 0.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="tendon_length"):
            stiffarm.reachable(segment, 0.05, 2.0, bad, model=stiffarm.Model.paper(), seed=0)
    slack = stiffarm.reachable(segment, 0.05, 2.0, 20.0, model=stiffarm.Model.paper(), seed=0)
    np.testing.assert_array_equal(slack.radius, 0.0)
    assert slack.contains([0.0, 0.0, 10.0]) and not slack.contains([1.0, 0.0, 0.5])
    region = stiffarm.reachable(
        segment, 0.05, 2.0, 6.0, n_directions=36, model=stiffarm.Model.paper(), seed=0
    )
    assert not region.contains([0.1, 0.1, 100.0]) and not region.contains([0.1, 0.1, -6.0])


def test_solver_arguments_are_validated():
    arm = paper.hardware_arm()
    goal = arm.forward(paper.TABLE1["I"], 60.0, model=stiffarm.Model.paper()).position
    for tol in (np.nan, -1.0, 0.0):
        with pytest.raises(ValueError, match="tol"):
            stiffarm.solve_stiffness(
                arm, goal, 0.5, 2.5, tol=tol, model=stiffarm.Model.paper(), seed=0
            )
    with pytest.raises(ValueError, match="reference"):
        stiffarm.solve_stiffness(
            paper.control_segment(),
            [0.9, 0.3, 4.5],
            0.05,
            2.0,
            reference=[np.nan] * 6,
            model=stiffarm.Model.paper(),
            seed=0,
        )
    with pytest.raises(ValueError, match="segment: got -1"):
        paper.hardware_segment().energy_landscape(paper.FIG3_STIFFNESS, -1, 20.0, 0.0, 0.0)


# Hostile probes of the inverse problems.


def test_equal_bounds_give_a_distance_not_nan():
    segment = paper.control_segment()
    with pytest.raises(stiffarm.UnreachableError) as info:
        stiffarm.solve_stiffness(
            segment, [2.0, 0.0, 5.0], 0.5, 0.5, model=stiffarm.Model.paper(), seed=0
        )
    assert np.isfinite(info.value.distance) and info.value.distance > 0


def test_reachable_leaves_out_samples_without_a_pose():
    # Several segments at a short tendon: some random stiffnesses have no Eq. 18 lengths
    # there; they used to fail the whole call with "batch index (0,)".
    arm = paper.hardware_arm()
    region = stiffarm.reachable(
        arm, 0.3, 3.0, 22.0, n_samples=300, seed=1, model=stiffarm.Model.paper()
    )
    assert 0 < region.samples.shape[0] < 300


@pytest.mark.parametrize("bad", [0, 2, 1.5, True])
def test_reachable_validates_its_counts(bad):
    with pytest.raises(stiffarm.StiffarmError, match="n_directions"):
        stiffarm.reachable(
            paper.control_segment(),
            0.05,
            2.0,
            5.0,
            n_directions=bad,
            model=stiffarm.Model.paper(),
            seed=0,
        )


def test_contains_refuses_complex_points():
    region = stiffarm.reachable(
        paper.control_segment(),
        0.05,
        2.0,
        5.0,
        n_directions=12,
        model=stiffarm.Model.paper(),
        seed=0,
    )
    with pytest.raises(stiffarm.StiffarmError, match="complex"):
        region.contains(np.array([0.1, 0.0, 5.0]) + 1j)


def test_prefer_is_checked_even_with_a_reference():
    with pytest.raises(stiffarm.StiffarmError, match="prefer"):
        stiffarm.solve_stiffness(
            paper.control_segment(),
            paper.FIG5_GOAL,
            0.05,
            2.0,
            reference=np.ones(6),
            prefer="unifrom",
            model=stiffarm.Model.paper(),
            seed=0,
        )


@pytest.mark.parametrize("height", [15.0, 200.0])
def test_a_target_on_the_axis_beyond_the_rest_length_is_unreachable(segment, height):
    # The tendon only pulls: a one-segment tip is at most l0 = 10 mm from its base. This
    # returned success=True with a residual of height - 10 mm.
    with pytest.raises(stiffarm.UnreachableError, match="beyond the rest length") as info:
        stiffarm.solve_stiffness(
            segment, [0.0, 0.0, height], 0.05, 2.0, model=stiffarm.Model.paper(), seed=0
        )
    assert info.value.distance == pytest.approx(height - 10.0)


def test_a_target_beyond_the_plate_limit_is_unreachable(segment):
    # Eq. 3 with R_o = 8 mm: at |p| = 3.573 mm the inclination is at most asin(3.573 / 16) =
    # 12.9 degrees; this target is inclined 27.9 degrees. The QP's ring held it in the free
    # closed form, which the projection onto the limit then moved by 0.94 mm.
    target = np.array([1.035, 1.316, 3.156])
    d = np.linalg.norm(target)
    excess = np.arcsin(np.hypot(*target[:2]) / d) - np.arcsin(d / 16.0)
    with pytest.raises(stiffarm.UnreachableError, match="plate-collision limit") as info:
        stiffarm.solve_stiffness(segment, target, 0.05, 2.0, model=stiffarm.Model.paper(), seed=0)
    assert info.value.distance == pytest.approx(2 * d * np.sin(excess / 2))


@pytest.mark.slow
def test_every_returned_one_segment_solution_holds_its_target(segment):
    # Over targets filling a box around the workspace, each solution re-solved with forward
    # lies within tol of its target, or the solve raised UnreachableError: never a success
    # with a residual (before, 1 in 5 of the reachable-looking targets was off by up to 1 mm).
    rng = np.random.default_rng(7)
    solved = 0
    for target in np.column_stack(
        [rng.uniform(-1.5, 1.5, 400), rng.uniform(-1.5, 1.5, 400), rng.uniform(3.0, 11.0, 400)]
    ):
        try:
            solution = stiffarm.solve_stiffness(
                segment, target, 0.05, 2.0, model=stiffarm.Model.paper(), seed=0
            )
        except stiffarm.UnreachableError:
            continue
        pose = segment.forward(
            solution.stiffness, solution.tendon_length, model=stiffarm.Model.paper()
        )
        assert np.linalg.norm(pose.position - target) <= 1e-9, target
        assert solution.success
        solved += 1
    assert solved > 100
