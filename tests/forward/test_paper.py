"""The paper's own arms (Fig. 3, Table I) behave as the paper describes."""

import numpy as np
import pytest
from stiffarm import Model
from stiffarm.paper import FIG3_STIFFNESS, TABLE1, TABLE1_TENDON


def test_fig3_segment_bends_towards_soft_springs_and_reaches_the_limit(fig3_arm):
    tendon = np.linspace(31.0, 11.0, 81)
    pose = fig3_arm.forward(FIG3_STIFFNESS, tendon, model=Model.paper())
    theta = fig3_arm.spring_angles[0]
    stiff_direction = np.array(
        [np.sum(FIG3_STIFFNESS * np.cos(theta)), np.sum(FIG3_STIFFNESS * np.sin(theta))]
    )
    bent = pose.position[1:, :2]
    # Away from the stiff side: towards the soft springs, and to -x as the paper says ("lower
    # stiffnesses in the -x direction"): with spring 1 on +x the free bending direction is
    # -A^-1 b, azimuth ~190 deg, and the plate limit's projection keeps that azimuth.
    assert np.all(bent @ stiff_direction < 0)
    assert np.all(pose.position[1:, 0] < 0)
    azimuth = np.degrees(np.arctan2(bent[:, 1], bent[:, 0])) % 360
    np.testing.assert_allclose(azimuth, azimuth[0], atol=1e-9)  # one bending plane
    assert 185.0 < azimuth[0] < 195.0
    # Straight and free at the start; the collision limit becomes active as it contracts and
    # stays active to the end.
    assert not pose.at_limit[0, 0]
    np.testing.assert_allclose(pose.position[0], [0, 0, 31.0])
    first = int(np.argmax(pose.at_limit[:, 0]))
    assert 0 < first < len(tendon) - 1
    assert pose.at_limit[first:, 0].all() and not pose.at_limit[:first, 0].any()
    # On the limit the inclination is exactly asin(d / 2 R_o) (Eq. 3).
    d = pose.segment_lengths[first:, 0]
    inclination = np.arccos(pose.position[first:, 2] / d)
    np.testing.assert_allclose(inclination, np.arcsin(d / 126.0), atol=1e-12)
    # A single segment's length is the tendon length.
    np.testing.assert_allclose(pose.segment_lengths[:, 0], tendon)


@pytest.mark.parametrize("config", ["I", "II"])
def test_table1_arms_evaluate_over_their_tendon_ranges(table1_arm, config):
    tendon = np.linspace(93.0, TABLE1_TENDON[config][1], 121)
    pose = table1_arm.forward(TABLE1[config], tendon, model=Model.paper())
    for field in (pose[name] for name in pose.keys()):
        assert np.all(np.isfinite(field))
    np.testing.assert_allclose(pose.segment_lengths.sum(axis=1), tendon, rtol=1e-13)
    assert np.all(np.diff(pose.tendon_force) > 0)  # pulling harder all the way
    assert np.all(pose.segment_lengths > 0)
    # The arm bends away from the vertical as it contracts.
    horizontal = np.linalg.norm(pose.position[:, :2], axis=1)
    assert horizontal[0] == 0 and horizontal[-1] > 1.0


def test_design_worked_example_paper_lengths(table1_arm):
    # Table I configuration II at l_t = 40 mm, paper lengths [8.359, 19.097, 12.543].
    pose = table1_arm.forward(TABLE1["II"], 40.0, model=Model.paper())
    np.testing.assert_allclose(pose.segment_lengths, [8.359, 19.097, 12.543], atol=6e-4)
