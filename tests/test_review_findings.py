"""Regression tests for the defects an independent review found (each failed before its fix)."""

import numpy as np
import pytest

import stiffarm
from stiffarm import paper


def test_exact_lengths_without_plates_never_return_an_impossible_pose():
    arm = stiffarm.Arm(2, 6, rest_length=31.0, spring_radius=10.0, plate_radius=10.0)
    k = np.array([[2, .3, .3, .3, .3, 2], [1, 1, 1, 1, 1, 1.0]])
    with pytest.raises(ValueError, match=r"\|xi\|/d|zero length"):
        arm.forward(k, 10.0, lengths="exact", workspace="none")
    with pytest.raises(ValueError, match=r"closes segment 1 to zero length"):
        paper.hardware_arm().forward(paper.TABLE1["II"], 15.0, lengths="exact", workspace="none")
    # With the plates the same tendon is fine: the segment closes, its plates flat.
    pose = paper.hardware_arm().forward(paper.TABLE1["II"], 15.0, lengths="exact",
                                        workspace="exact")
    assert pose.segment_lengths[0] == 0.0 and np.all(pose.spring_lengths >= 0)


def test_reachable_validates_the_tendon_and_knows_a_slack_one():
    segment = paper.control_segment()
    for bad in (-3.0, 0.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="tendon_length"):
            stiffarm.reachable(segment, 0.05, 2.0, bad)
    slack = stiffarm.reachable(segment, 0.05, 2.0, 20.0)
    np.testing.assert_array_equal(slack.radius, 0.0)
    assert slack.contains([0.0, 0.0, 10.0]) and not slack.contains([1.0, 0.0, 0.5])
    region = stiffarm.reachable(segment, 0.05, 2.0, 6.0, n_directions=36)
    assert not region.contains([0.1, 0.1, 100.0]) and not region.contains([0.1, 0.1, -6.0])


def test_a_straight_start_of_several_segments_is_controllable():
    arm = paper.hardware_arm()
    for method in ("qp", "pinv"):
        ctrl = stiffarm.StiffnessController(arm, 0.5, 2.5, method=method)
        goal = arm.forward(np.array([[1.6] + [1.5] * 5, [1.5] * 6, [1.5] * 6]), 60.0).position
        run = stiffarm.simulate(ctrl, np.full((3, 6), 1.5), goal, tendon_length=60.0)
        assert run.status != "unreachable", run.reason
        assert run.converged


def test_absurd_counts_are_value_errors_not_aborts():
    with pytest.raises(ValueError, match="n_springs: got 1000000000000, allowed"):
        stiffarm.Arm(n_segments=1, n_springs=10 ** 12)
    with pytest.raises(ValueError, match="n_segments"):
        stiffarm.Arm(n_segments=10 ** 12)
    with pytest.raises(TypeError):
        stiffarm.Arm(n_segments=True)


def test_solver_arguments_are_validated():
    arm = paper.hardware_arm()
    goal = arm.forward(paper.TABLE1["I"], 60.0).position
    for tol in (np.nan, -1.0, 0.0):
        with pytest.raises(ValueError, match="tol"):
            stiffarm.solve_stiffness(arm, goal, 0.5, 2.5, tol=tol)
    with pytest.raises(ValueError, match="reference"):
        stiffarm.solve_stiffness(paper.control_segment(), [0.9, 0.3, 4.5], 0.05, 2.0,
                                 reference=[np.nan] * 6)
    with pytest.raises(ValueError, match="segment: got -1"):
        paper.hardware_segment().energy_landscape(paper.FIG3_STIFFNESS, -1, 20.0, 0.0, 0.0)


def test_messages_blame_the_right_argument_and_stay_readable():
    ctrl = stiffarm.StiffnessController(paper.control_segment(), 0.05, 2.0)
    with pytest.raises(ValueError, match="^target"):
        ctrl.rate(np.full(6, 0.5), [1e300, 0.0, 1e300])
    with pytest.raises(ValueError) as info:
        paper.hardware_arm().forward(paper.TABLE1["I"], 1e-300)
    assert "1e-300" in str(info.value) and len(str(info.value)) < 200


def test_fit_validates_its_data():
    arm = paper.hardware_segment()
    sweep = np.linspace(30, 12, 5)
    positions = arm.forward(paper.FIG3_STIFFNESS, sweep).position
    with pytest.raises(ValueError, match="tendon_forces"):
        stiffarm.fit_stiffness(arm, sweep, positions, 0.1, 5.0, tendon_forces=np.full(5, np.nan))
    with pytest.raises(ValueError, match="at least one pose"):
        stiffarm.fit_stiffness(arm, [], np.zeros((0, 3)), 0.1, 5.0)


def test_a_target_at_the_rest_pose_is_already_reached():
    ctrl = stiffarm.StiffnessController(paper.control_segment(), 0.05, 2.0)
    run = stiffarm.simulate(ctrl, np.full(6, 0.5), [0.0, 0.0, 10.0])
    assert run.converged and run.time == 0.0
