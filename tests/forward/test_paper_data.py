"""stiffarm.paper transcribes the paper correctly and cannot be mutated by accident."""

import numpy as np
import pytest
from stiffarm import paper


def test_paper_values():
    assert (
        paper.HARDWARE.rest_length,
        paper.HARDWARE.spring_radius,
        paper.HARDWARE.plate_radius,
        paper.HARDWARE.n_springs,
    ) == (31.0, 25.0, 63.0, 6)
    assert (paper.CONTROL_SEGMENT.rest_length, paper.CONTROL_SEGMENT.spring_radius) == (10.0, 8.0)
    assert paper.TABLE1["II"][0, 3] == 0.58 and paper.TABLE1["I"][1, 3] == 2.35
    assert paper.TABLE1_TENDON == {"I": (93.0, 33.0), "II": (93.0, 28.0)}
    assert paper.REPORTED.fig3_rmse_mm == 0.7705
    assert paper.REPORTED.table1_rmse_mm == (1.1942, 2.2918)
    assert (paper.REPORTED.random_trials, paper.REPORTED.goal_trials) == (40, 20)
    np.testing.assert_array_equal(paper.FIG5_GOAL, [0.9, 0.3, 4.5])
    arm = paper.hardware_arm()
    assert arm.n_segments == 3 and np.all(arm.plate_radius == 63.0)
    # Relaxed height 93 mm (Sec. V-A).
    assert arm.rest_length.sum() == 93.0


def test_paper_arrays_are_read_only():
    with pytest.raises(ValueError):
        paper.FIG3_STIFFNESS[0] = 1.0
    with pytest.raises(ValueError):
        paper.TABLE1["I"][0, 0] = 1.0
