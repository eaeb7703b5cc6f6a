"""Lab data in: OptiTrack Motive CSV exports and pandas DataFrames into
``stiffarm.Measurements``. The tests write their own files in Motive's format."""

import warnings

import numpy as np
import pytest
import stiffarm
from experiment import write_motive as _write_motive
from stiffarm.io import read_motive_csv


def _random_track(rng, n):
    time = np.arange(n) / 120.0
    position_m = rng.normal(0.0, 0.05, (n, 3)) + [0.1, 0.3, -0.2]
    q = rng.normal(0.0, 1.0, (n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)  # [x, y, z, w]
    return time, position_m, q


@pytest.mark.parametrize("label_column", [0, 1])
def test_a_motive_rigid_body_export_round_trips(tmp_path, label_column):
    rng = np.random.default_rng(17)
    time, position_m, q_xyzw = _random_track(rng, 40)
    other = _random_track(rng, 40)
    path = tmp_path / "take.csv"
    _write_motive(
        path,
        {"tip": (time, position_m, list(q_xyzw)), "base": (other[0], other[1], list(other[2]))},
        label_column=label_column,
    )
    take = read_motive_csv(path, rigid_body="tip")
    np.testing.assert_array_equal(take.frame, np.arange(40))
    np.testing.assert_allclose(take.time, time, atol=1e-6)
    np.testing.assert_allclose(take.position, position_m * 1000.0, rtol=1e-15)  # metres -> mm
    np.testing.assert_allclose(take.quaternion, q_xyzw[:, [3, 0, 1, 2]], rtol=1e-15)  # -> wxyz
    assert take.rigid_body == "tip" and take.length_unit == "Meters"
    base = read_motive_csv(path, rigid_body="base")
    np.testing.assert_allclose(base.position, other[1] * 1000.0)
    with pytest.raises(stiffarm.StiffarmError, match="name one") as error:
        read_motive_csv(path)
    assert error.value.argument == "rigid_body"
    with pytest.raises(stiffarm.StiffarmError, match="no rigid body 'elbow'"):
        read_motive_csv(path, rigid_body="elbow")
    # Into Measurements with a tendon sweep from the encoder.
    data = stiffarm.Measurements(
        np.linspace(93, 33, 40), position=take.position, quaternion=take.quaternion
    )
    assert len(data) == 40 and "position, quaternion" in repr(data)


@pytest.mark.parametrize("units, scale", [("Millimeters", 1.0), ("Centimeters", 10.0)])
def test_length_units_convert_to_mm(tmp_path, units, scale):
    rng = np.random.default_rng(1)
    time, position, q = _random_track(rng, 5)
    path = tmp_path / "take.csv"
    _write_motive(path, {"tip": (time, position, list(q))}, units=units)
    np.testing.assert_allclose(read_motive_csv(path).position, position * scale)


def test_what_the_reader_rejects_it_names(tmp_path):
    rng = np.random.default_rng(2)
    time, position, q = _random_track(rng, 6)
    euler = tmp_path / "euler.csv"
    _write_motive(euler, {"tip": (time, position, list(q))}, rotation="XYZ")
    with pytest.raises(stiffarm.StiffarmError, match="Rotation Type is 'XYZ'"):
        read_motive_csv(euler)
    inches = tmp_path / "inches.csv"
    _write_motive(inches, {"tip": (time, position, list(q))}, units="Inches")
    with pytest.raises(stiffarm.StiffarmError, match="Length Units 'Inches'"):
        read_motive_csv(inches)
    gaps = tmp_path / "gaps.csv"
    rows = list(q)
    rows[2] = rows[4] = None
    _write_motive(gaps, {"tip": (time, position, rows)})
    with pytest.raises(stiffarm.StiffarmError, match="not tracked in 2 frames .*first: 2, 4"):
        read_motive_csv(gaps)
    kept = read_motive_csv(gaps, missing="drop")
    np.testing.assert_array_equal(kept.frame, [0, 1, 3, 5])
    np.testing.assert_allclose(kept.position, position[[0, 1, 3, 5]] * 1000.0)
    plain = tmp_path / "plain.csv"
    plain.write_text("x,y,z\n1,2,3\n")
    with pytest.raises(stiffarm.StiffarmError, match="not a Motive CSV"):
        read_motive_csv(plain)
    with pytest.raises(stiffarm.StiffarmError, match="missing"):
        read_motive_csv(gaps, missing="interpolate")


def test_measurements_validate_and_warn():
    sweep = np.linspace(90, 40, 6)
    with pytest.raises(stiffarm.StiffarmError, match=r"position: expected shape \(6, 3\)"):
        stiffarm.Measurements(sweep, position=np.zeros((5, 3)))
    with pytest.raises(stiffarm.StiffarmError, match="tendon_force: sample 1 is not finite"):
        stiffarm.Measurements(sweep, tendon_force=[1.0, np.nan, 1, 1, 1, 1])
    with pytest.warns(UserWarning, match="look like metres"):
        stiffarm.Measurements(sweep, position=np.random.default_rng(0).normal(0, 0.01, (6, 3)))
    identity_xyzw = np.tile([0.01, 0.02, 0.0, 0.9997], (6, 1))
    with pytest.warns(UserWarning, match=r"look like \[x, y, z, w\]"):
        stiffarm.Measurements(sweep, quaternion=identity_xyzw)
    with pytest.warns(UserWarning, match="not unit"):
        stiffarm.Measurements(sweep, quaternion=np.tile([2.0, 0, 0, 0], (6, 1)))
    with pytest.warns(UserWarning, match="most samples are negative"):
        stiffarm.Measurements(sweep, tendon_force=-np.ones(6))
    # A slack tendon's noisy load cell dips below 0: that is data, not an error.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        stiffarm.Measurements(sweep, tendon_force=[0.5, 0.3, 0.1, 0.02, -0.01, 0.0])
    data = stiffarm.Measurements(sweep, tendon_force=np.ones(6))
    assert not data.tendon_length.flags.writeable


def test_a_dataframe_round_trips():
    pandas = pytest.importorskip("pandas")
    rng = np.random.default_rng(3)
    q = rng.normal(size=(8, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    data = stiffarm.Measurements(
        np.linspace(90, 40, 8),
        position=rng.normal(50, 10, (8, 3)),
        quaternion=q,
        tendon_force=rng.uniform(1, 20, 8),
        tip_force=rng.normal(0, 1, (8, 3)),
    )
    frame = data.to_frame()
    assert isinstance(frame, pandas.DataFrame)
    assert list(frame.columns) == [
        "tendon_length", "x", "y", "z", "qw", "qx", "qy", "qz", "tendon_force", "fx", "fy", "fz",
    ]  # fmt: skip
    back = stiffarm.Measurements.from_frame(frame)
    for name in ("tendon_length", "position", "quaternion", "tendon_force", "tip_force"):
        np.testing.assert_array_equal(getattr(back, name), getattr(data, name))
    # A lab's own column names.
    renamed = frame.rename(columns={"tendon_length": "l_t", "x": "px", "y": "py", "z": "pz"})
    mine = stiffarm.Measurements.from_frame(
        renamed, columns={"tendon_length": "l_t", "position": ("px", "py", "pz")}
    )
    np.testing.assert_array_equal(mine.position, data.position)
    with pytest.raises(stiffarm.StiffarmError, match=r"position: columns \['pz'\] are missing"):
        stiffarm.Measurements.from_frame(
            renamed.drop(columns="pz"),
            columns={"tendon_length": "l_t", "position": ("px", "py", "pz")},
        )
    only_tendon = stiffarm.Measurements.from_frame({"tendon_length": [50.0, 60.0]})
    assert only_tendon.position is None
