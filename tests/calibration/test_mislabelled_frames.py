"""Motive's Mean Marker Error and marker columns, read and used: a Motive 2.x export written
here (a rigid body with its Mean Marker Error, its Rigid Body Marker and Marker columns and an
unlabelled marker), read back, and a calibration from a take with mislabelled frames (a large
marker error and a wrong pose) against the same take without the error column."""

import csv
import warnings

import numpy as np
import pytest
import stiffarm
from experiment import bent_truth, observe, sweep
from scipy.spatial.transform import Rotation

SIGMA = {"position": 0.5, "orientation": np.deg2rad(0.5)}
FREE = ("stiffness", "registration", "marker_offset")
#: The rigid body's markers in its own frame, mm.
MARKERS = np.array([[20.0, 0.0, 5.0], [-10.0, 17.0, 5.0], [-10.0, -17.0, 8.0]])


def write_take(path, time, position_mm, quaternion_wxyz, marker_error_mm):
    """A Motive 2.x export in metres: the body ``tip`` (Rotation X Y Z W, Position X Y Z,
    Mean Marker Error), its three Rigid Body Markers (Position, Marker Quality), its three
    labelled Markers (the third hidden in frame 1) and an unlabelled marker."""
    turn = Rotation.from_quat(quaternion_wxyz[:, [1, 2, 3, 0]])
    types, names, quantities, axes = (
        ["", "Type"],
        ["", "Name"],
        ["", ""],
        ["Frame", "Time (Seconds)"],
    )

    def add(kind, name, quantity, axis):
        types.append(kind)
        names.append(name)
        quantities.append(quantity)
        axes.append(axis)

    for axis in "XYZW":
        add("Rigid Body", "tip", "Rotation", axis)
    for axis in "XYZ":
        add("Rigid Body", "tip", "Position", axis)
    add("Rigid Body", "tip", "Mean Marker Error", "")
    for j in range(3):
        for axis in "XYZ":
            add("Rigid Body Marker", f"tip:Marker{j + 1}", "Position", axis)
        add("Rigid Body Marker", f"tip:Marker{j + 1}", "Marker Quality", "")
    for j in range(3):
        for axis in "XYZ":
            add("Marker", f"tip:Marker{j + 1}", "Position", axis)
    for axis in "XYZ":
        add("Marker", "Unlabeled 2001", "Position", axis)
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            ["Format Version", "1.23", "Take Name", "sweep", "Rotation Type", "Quaternion"]
            + ["Length Units", "Meters", "Coordinate Space", "Global"]
        )
        writer.writerow([])
        for row in (types, names, ["", "ID"] + ["1"] * (len(types) - 2), quantities, axes):
            writer.writerow(row)
        for i, t in enumerate(time):
            solved = turn[i].apply(MARKERS) + position_mm[i]
            row = [str(i), f"{t:.6f}"]
            row += [repr(float(v)) for v in turn[i].as_quat()]
            row += [repr(float(v) / 1000) for v in position_mm[i]]
            row.append(repr(float(marker_error_mm[i]) / 1000))
            for j in range(3):
                row += [repr(float(v) / 1000) for v in solved[j]] + ["0.97"]
            for j in range(3):
                seen = solved[j] + [marker_error_mm[i], 0.0, 0.0]
                row += [""] * 3 if (i == 1 and j == 2) else [repr(float(v) / 1000) for v in seen]
            row += ["0.5", "0.5", "0.5"]
            writer.writerow(row)


def test_the_marker_error_and_the_markers_are_read(tmp_path):
    n = 6
    position = np.column_stack([np.arange(n), np.full(n, 20.0), np.full(n, -5.0)])
    quaternion = Rotation.from_rotvec(np.outer(np.arange(n), [0.0, 0.1, 0.0])).as_quat()
    error = np.array([0.2, 0.25, 4.0, 0.22, 0.18, 0.3])
    path = tmp_path / "take.csv"
    write_take(path, np.arange(n) / 120, position, quaternion[:, [3, 0, 1, 2]], error)
    take = stiffarm.io.read_motive_csv(path)
    np.testing.assert_allclose(take.marker_error, error, rtol=1e-12)  # metres -> mm
    np.testing.assert_allclose(take.position, position, rtol=1e-12, atol=1e-12)
    assert sorted(take.markers) == ["tip:Marker1", "tip:Marker2", "tip:Marker3"]  # no unlabelled
    assert sorted(take.body_markers) == sorted(take.markers)
    expected = Rotation.from_quat(quaternion).apply(MARKERS[0]) + position
    np.testing.assert_allclose(take.body_markers["tip:Marker1"], expected, atol=1e-9)
    np.testing.assert_allclose(take.markers["tip:Marker1"][:, 0], expected[:, 0] + error)
    assert np.isnan(take.markers["tip:Marker3"][1]).all()  # hidden: NaN, the frame kept
    assert not np.isnan(take.markers["tip:Marker3"][[0, 2]]).any()
    np.testing.assert_array_equal(take.marker_quality["tip:Marker2"], np.full(n, 0.97))
    assert list(take.to_dataframe()["marker_error"]) == pytest.approx(list(error))
    # Into Measurements, where the mislabelled frame is flagged.
    data = stiffarm.Measurements(
        np.linspace(90, 40, n), position=take.position, marker_error=take.marker_error
    )
    np.testing.assert_array_equal(data.flagged_frames(), error > 1.0)
    # An empty error cell in a tracked frame is NaN, which Measurements refuses by name.
    rows = path.read_text().splitlines()
    cells = rows[7 + 3].split(",")
    cells[9] = ""  # the Mean Marker Error of frame 3
    rows[7 + 3] = ",".join(cells)
    path.write_text("\n".join(rows) + "\n")
    take = stiffarm.io.read_motive_csv(path)
    assert np.isnan(take.marker_error[3]) and len(take.frame) == n
    with pytest.raises(stiffarm.StiffarmError, match="marker_error: sample 3 is not finite"):
        stiffarm.Measurements(np.linspace(90, 40, n), marker_error=take.marker_error)


def test_a_marker_error_that_is_no_distance_is_refused_or_warned():
    with pytest.raises(stiffarm.StiffarmError, match=r"marker_error: sample 1 is -0.2 mm, allowed"):
        stiffarm.Measurements([50.0, 40.0], marker_error=[0.2, -0.2])
    with pytest.warns(UserWarning, match="marker_error: .*looks like metres"):
        stiffarm.Measurements([50.0, 40.0, 30.0], marker_error=[2e-4, 3e-4, 2e-4])


def _mislabelled_take(truth, readings, rng, bad):
    """A take of the truth with the ``bad`` frames mislabelled: each pose moved by 15 mm
    and turned by 20 deg, its mean marker error 10-25x the good frames'."""
    data = observe(truth, readings, rng)
    position, quaternion = data.position.copy(), data.quaternion.copy()
    shift = rng.normal(size=(bad.size, 3))
    position[bad] += 15.0 * shift / np.linalg.norm(shift, axis=1, keepdims=True)
    axis = rng.normal(size=(bad.size, 3))
    turn = Rotation.from_rotvec(np.deg2rad(20.0) * axis / np.linalg.norm(axis, axis=1)[:, None])
    moved = turn * Rotation.from_quat(quaternion[bad][:, [1, 2, 3, 0]])
    quaternion[bad] = moved.as_quat()[:, [3, 0, 1, 2]]
    error = rng.uniform(0.15, 0.3, readings.size)
    error[bad] *= rng.uniform(10.0, 25.0, bad.size)
    return position, quaternion, error


def _prediction_error(truth, readings, fit):
    """The RMS distance (mm) of the fit's tracked point from the noise-free truth over the
    sweep: what the calibration is for, and identifiable whatever trades against what."""
    exact = observe(truth, readings, np.random.default_rng(0), 0.0, 0.0)
    return float(
        np.sqrt(np.mean(np.sum((fit.predict(readings).position - exact.position) ** 2, 1)))
    )


@pytest.mark.parametrize("seed", range(5))
def test_frames_flagged_by_their_marker_error_leave_the_fit_closer_to_the_truth(tmp_path, seed):
    truth = bent_truth()
    readings = sweep(shortest=35.0)
    rng = np.random.default_rng(100 + seed)
    bad = np.sort(rng.choice(readings.size, 8, replace=False))
    position, quaternion, error = _mislabelled_take(truth, readings, rng, bad)
    path = tmp_path / "take.csv"
    write_take(path, np.arange(readings.size) / 120, position, quaternion, error)
    take = stiffarm.io.read_motive_csv(path)
    flagged = stiffarm.Measurements(
        readings, position=take.position, quaternion=take.quaternion, marker_error=take.marker_error
    )
    plain = stiffarm.Measurements(readings, position=take.position, quaternion=take.quaternion)
    np.testing.assert_array_equal(np.flatnonzero(flagged.flagged_frames()), bad)
    # A start near the truth: what is compared is the pull of the mislabelled frames, not
    # which local minimum a start 20% off reaches.
    nominal = truth.stiffness * (1 + 0.05 * rng.standard_normal(truth.stiffness.shape))
    options = dict(free=FREE, sigma=SIGMA, initial=nominal, n_starts=1)
    with pytest.warns(UserWarning, match=rf"data: {bad.size} of {readings.size} frames left out"):
        kept = stiffarm.calibrate(truth.arm, flagged, 0.2, 4.0, **options)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        everything = stiffarm.calibrate(truth.arm, plain, 0.2, 4.0, **options)
    assert kept.residuals["position_mm"].shape == (readings.size - bad.size, 3)
    # Measured: 0.10-0.16 mm with the flagged frames left out, 0.43-0.66 mm with them kept.
    kept_error = _prediction_error(truth, readings, kept)
    assert kept_error < 0.5 * _prediction_error(truth, readings, everything)
    # The mislabelled frames dominate the linear fit's residuals: the warning says what to do.
    advice = [str(w.message) for w in caught if "loss='soft_l1'" in str(w.message)]
    assert advice and "8 of 135 samples" in advice[0], [str(w.message) for w in caught]


def test_clean_data_draw_no_outlier_advice():
    truth = bent_truth()
    readings = sweep(shortest=35.0)
    for seed in range(3):
        data = observe(truth, readings, np.random.default_rng(200 + seed))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            stiffarm.calibrate(
                truth.arm, data, 0.2, 4.0, free=FREE, sigma=SIGMA, initial=truth.stiffness,
                n_starts=1,
            )  # fmt: skip
        assert not [w for w in caught if "soft_l1" in str(w.message)]
