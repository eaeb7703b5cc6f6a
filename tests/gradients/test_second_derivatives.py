"""Second derivatives (issue 20) against central differences of the quantities they
differentiate: ``dM/dK`` of :meth:`Arm.control_matrix`."""

import numpy as np
import pytest

MODES = [
    ("paper", "project"),
    ("paper", "exact"),
    ("paper", "none"),
    ("exact", "exact"),
    ("exact", "none"),
]


def _central_control_matrix_derivative(arm, stiffness, tendon, lengths, workspace):
    """``d M_i / d k_{i,w}`` by central differences of ``control_matrix``, ``(n, 2, m, m)``."""
    n, m = stiffness.shape
    out = np.empty((n, 2, m, m))
    for i in range(n):
        for w in range(m):
            h = 1e-6 * stiffness[i, w]
            up, down = stiffness.copy(), stiffness.copy()
            up[i, w] += h
            down[i, w] -= h
            hi = arm.control_matrix(up, tendon, lengths, workspace)[i]
            lo = arm.control_matrix(down, tendon, lengths, workspace)[i]
            out[i, :, :, w] = (hi - lo) / (2 * h)
    return out


def _state(arm, stiffness, tendon, lengths, workspace, rng):
    """Whether a plate limit holds a segment, and whether the pose is near the kink between
    free and limited (where the derivative jumps and central differences may straddle it):
    some nearby ring, 1e-4 away, switches a segment's limit on or off."""
    at_limit = arm.forward(stiffness, tendon, lengths, workspace).at_limit
    nearby = stiffness * (1.0 + 1e-4 * rng.choice([-1.0, 1.0], (8,) + stiffness.shape))
    switched = arm.forward(nearby, tendon, lengths, workspace).at_limit != at_limit
    return bool(at_limit.any()), bool(switched.any())


@pytest.mark.parametrize("lengths, workspace", MODES)
@pytest.mark.parametrize("seed", range(6))
def test_control_matrix_derivative_matches_central_differences(
    seed, lengths, workspace, random_arm
):
    rng = np.random.default_rng(7000 + seed)
    at_limit = seed % 2 == 1 and workspace != "none"
    for _ in range(200):
        arm, stiffness, tendon = random_arm(
            rng, 1 + seed % 3, None, plate_factor=(3.0, 8.0) if at_limit else (1.0, 1.0)
        )
        try:
            limited, on_kink = _state(arm, stiffness, tendon, lengths, workspace, rng)
        except ValueError:
            continue  # no pose in this mode (workspace="none" beyond the closed form)
        if limited == at_limit and not on_kink:
            break
    else:  # pragma: no cover
        pytest.fail("no suitable random arm")
    analytic = arm.control_matrix_derivative(stiffness, tendon, lengths, workspace)
    assert analytic.shape == stiffness.shape[:1] + (2,) + stiffness.shape[1:] * 2
    numeric = _central_control_matrix_derivative(arm, stiffness, tendon, lengths, workspace)
    scale = max(np.abs(numeric).max(), 1e-12)
    assert np.abs(analytic - numeric).max() <= 1e-6 * scale


def test_control_matrix_derivative_broadcasts_and_is_zero_when_slack(table1_arm):
    k = np.stack([np.ones((3, 6)), 1.0 + 0.5 * np.eye(3, 6)])
    both = table1_arm.control_matrix_derivative(k, [60.0, 50.0])
    assert both.shape == (2, 3, 2, 6, 6)
    np.testing.assert_array_equal(both[1], table1_arm.control_matrix_derivative(k[1], 50.0))
    # A slack tendon: the segments rest straight at l0 whatever the stiffness, M = 0 stays 0.
    slack = table1_arm.control_matrix_derivative(k[1], 100.0)
    np.testing.assert_array_equal(slack, np.zeros_like(slack))
