"""What a lab gets wrong about orientations, caught: a sigma in degrees, quaternions in
``[x, y, z, w]`` order from a rigid body turned on its plate (its axes not the plate's), and
the tracked body's predicted pose with its uncertainty checked against many noise seeds."""

import warnings

import numpy as np
import pytest
import stiffarm
from experiment import bent_truth, observe, sweep
from scipy.spatial.transform import Rotation

SIGMA = {"position": 0.5, "orientation": np.deg2rad(0.5)}
ORDER = "fit the arm far better"


def _fit(truth, data, start, **options):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = stiffarm.calibrate(truth.arm, data, 0.2, 4.0, initial=start, n_starts=1, **options)
    return fit, [str(w.message) for w in caught]


def test_an_orientation_sigma_in_degrees_is_warned_about():
    truth = bent_truth()
    readings = sweep(cycles=1, shortest=35.0)
    data = observe(truth, readings, np.random.default_rng(3))
    options = dict(free=("stiffness", "registration", "marker_offset"))
    meant = {"position": 0.5, "orientation": 0.5}  # 0.5 deg typed as rad
    with pytest.warns(UserWarning, match=r"sigma: orientation 0.5 rad is 28.6 deg.*np.deg2rad"):
        stiffarm.calibrate(truth.arm, data, 0.2, 4.0, sigma=meant, initial=truth.stiffness,
                           n_starts=1, **options)  # fmt: skip
    # Not at a tracker's noise in rad, nor at the limit's edge (5 deg).
    for value in (np.deg2rad(0.5), np.deg2rad(4.9)):
        _, caught = _fit(truth, data, truth.stiffness, sigma={**SIGMA, "orientation": value},
                         **options)  # fmt: skip
        assert not [m for m in caught if "sigma: orientation" in m], caught


@pytest.mark.parametrize("seed", range(4))
def test_xyzw_quaternions_of_a_turned_body_are_detected_and_the_right_order_is_not(seed):
    truth = bent_truth()
    readings = sweep(shortest=35.0)
    rng = np.random.default_rng(300 + seed)
    data = observe(truth, readings, rng)
    turn = Rotation.random(random_state=400 + seed)  # the body's axes on its plate
    assert turn.magnitude() > np.deg2rad(20)
    body = Rotation.from_quat(data.quaternion[:, [1, 2, 3, 0]]) * turn
    xyzw = body.as_quat()
    free = ("stiffness", "registration", "marker_offset", "marker_rotation")
    start = truth.stiffness * (1 + 0.2 * rng.standard_normal(truth.stiffness.shape))
    right = stiffarm.Measurements(
        readings, position=data.position, quaternion=xyzw[:, [3, 0, 1, 2]]
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the construction-time hint may fire on either
        wrong = stiffarm.Measurements(readings, position=data.position, quaternion=xyzw)
    # (One of these fits, seed 3, stops in a local minimum at 1.9 deg RMS from its start
    # 20% off: the check must not read that as a wrong order either.)
    _, caught = _fit(truth, right, start, free=free, sigma=SIGMA)
    assert not [m for m in caught if "x, y, z, w" in m], caught
    _, caught = _fit(truth, wrong, start, free=free, sigma=SIGMA)
    named = [m for m in caught if ORDER in m]
    assert named and "quaternion=q[:, [3, 0, 1, 2]]" in named[0], caught


def test_the_tracked_body_s_pose_and_its_uncertainty_match_the_seeds_spread():
    truth = bent_truth()
    readings = sweep(shortest=35.0)
    probe = np.array([40.0, 60.0, 90.0])
    exact = observe(truth, probe, np.random.default_rng(0), 0.0, 0.0)
    true_body = Rotation.from_quat(exact.quaternion[:, [1, 2, 3, 0]])
    z_turn, z_point = [], []
    for seed in range(16):
        rng = np.random.default_rng(500 + seed)
        data = observe(truth, readings, rng)
        start = truth.stiffness * (1 + 0.2 * rng.standard_normal(truth.stiffness.shape))
        fit, _ = _fit(truth, data, start, free=("stiffness", "registration", "marker_offset"),
                      sigma=SIGMA)  # fmt: skip
        seen = fit.predict(probe)
        assert seen.pose.shape == (3, 4, 4)
        np.testing.assert_allclose(seen.pose[:, :3, 3], seen.position)
        np.testing.assert_allclose(
            seen.pose[:, :3, :3],
            Rotation.from_quat(seen.quaternion[:, [1, 2, 3, 0]]).as_matrix(), atol=1e-12,
        )  # fmt: skip
        # The turn from the predicted orientation to the truth, in the tracker's frame.
        turn = (true_body * Rotation.from_quat(seen.quaternion[:, [1, 2, 3, 0]]).inv()).as_rotvec()
        assert np.all(np.isfinite(seen.orientation_stderr))
        z_turn.append(turn / seen.orientation_stderr)
        z_point.append((seen.position - exact.position) / seen.position_stderr)
    z_turn, z_point = np.array(z_turn), np.array(z_point)
    # 144 normalised errors each: their spread is 1 if the standard errors are right.
    assert 0.7 < np.sqrt(np.mean(z_turn**2)) < 1.4, np.sqrt(np.mean(z_turn**2, axis=0))
    assert 0.7 < np.sqrt(np.mean(z_point**2)) < 1.4
