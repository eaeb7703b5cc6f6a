"""The core's measurement model (``stiffarm._core.tracker_view``, what a calibration's fit
evaluates): its predictions against the tracker's view composed here from ``Arm.forward``
with SciPy's ``Rotation``, and its Jacobian against central differences of its own
predictions in every parameter, the geometry's by arms rebuilt here. A three-segment arm
with thick, heavy plates and a polynomial law, under tip forces and gravity, several seeds."""

import numpy as np
import pytest
import stiffarm
from scipy.spatial.transform import Rotation

GEOMETRY = ("rest_length", "spring_radius", "plate_thickness", "ring_offset")
LAW = np.array([0.01, -1e-4])
GRAVITY = [0.0, 0.0, -9.81]
EXACT = stiffarm.Model.exact()


def _arm(**changes):
    values = dict(
        rest_length=np.full(3, 31.0),
        spring_radius=np.full(3, 25.0),
        plate_thickness=np.array([2.0, 1.0, 3.0]),
        ring_offset=np.array([0.0, 0.1, -0.2]),
        spring_law=LAW,
    )
    values.update(changes)
    return stiffarm.Arm(
        3, 6, rest_length=values["rest_length"], spring_radius=values["spring_radius"],
        plate_radius=63.0, plate_thickness=values["plate_thickness"],
        ring_offset=values["ring_offset"],
        spring_law=stiffarm.SpringLaw.polynomial(values["spring_law"]), plate_mass=0.05,
    )  # fmt: skip


def _tracker(rng):
    def unit():
        return Rotation.from_rotvec(rng.uniform(-1.5, 1.5, 3)).as_quat()[[3, 0, 1, 2]]

    return dict(
        registration_reference=unit(),
        registration=np.concatenate([rng.uniform(-0.3, 0.3, 3), rng.uniform(-200, 200, 3)]),
        marker_offset=rng.uniform(-12.0, 12.0, 3),
        marker_reference=unit(),
        marker_rotation=rng.uniform(-0.3, 0.3, 3),
        tendon_offset=float(rng.uniform(-2.0, 2.0)),
    )


def _view(arm, stiffness, readings, forces, tracker, derivatives=False, columns=None):
    options = {name: np.asarray(value).tolist() for name, value in tracker.items()}
    options["tendon_offset"] = tracker["tendon_offset"]
    if columns is not None:
        options.update(columns)
    return stiffarm._core.tracker_view(
        arm._core, stiffness, readings, model=EXACT, tip_force=forces, gravity=GRAVITY,
        derivatives=derivatives, **options,
    )  # fmt: skip


def _composed(arm, stiffness, readings, forces, tracker):
    """The tracker's view written from its definition: the base frame turned by
    ``exp(omega) q_reg0`` and shifted, the marker on the top plate turned by
    ``exp(omega_m) q_m0``, the tip force felt in the base frame."""
    scalar_last = [1, 2, 3, 0]
    omega, shift = tracker["registration"][:3], tracker["registration"][3:]
    registration = Rotation.from_rotvec(omega) * Rotation.from_quat(
        tracker["registration_reference"][scalar_last]
    )
    axes = Rotation.from_rotvec(tracker["marker_rotation"]) * Rotation.from_quat(
        tracker["marker_reference"][scalar_last]
    )
    pose = arm.forward(
        stiffness, readings + tracker["tendon_offset"], model=EXACT,
        tip_force=registration.inv().apply(forces), gravity=GRAVITY,
    )  # fmt: skip
    plate = Rotation.from_quat(np.asarray(pose.quaternion)[:, scalar_last])
    point = registration.apply(pose.position + plate.apply(tracker["marker_offset"])) + shift
    quaternion = (registration * plate * axes).as_quat()[:, [3, 0, 1, 2]]
    return point, quaternion, np.asarray(pose.tendon_force)


def _sample(seed, n=6):
    rng = np.random.default_rng(seed)
    stiffness = stiffarm.paper.TABLE1["II"] * rng.uniform(0.8, 1.2, (3, 6))
    readings = rng.uniform(60.0, 85.0, n)
    forces = rng.normal(0.0, 0.4, (n, 3))
    return stiffness, readings, forces, _tracker(rng)


def _same_sign(reference, quaternion):
    """``quaternion`` with the sign of ``reference`` (a rotation is +q and -q)."""
    sign = np.sign(np.einsum("ni,ni->n", reference, quaternion))[:, None]
    return quaternion * sign


@pytest.mark.parametrize("seed", range(4))
def test_the_predictions_are_the_tracker_view_composed_from_forward(seed):
    arm = _arm()
    stiffness, readings, forces, tracker = _sample(seed)
    point, quaternion, force = _composed(arm, stiffness, readings, forces, tracker)
    seen = _view(arm, stiffness, readings, forces, tracker)
    np.testing.assert_allclose(seen["position"], point, rtol=0, atol=1e-10)
    np.testing.assert_allclose(
        seen["quaternion"], _same_sign(seen["quaternion"], quaternion), rtol=0, atol=1e-13
    )
    np.testing.assert_allclose(seen["tendon_force"], force, rtol=1e-13, atol=1e-13)
    # With the Jacobian, the same predictions (at the pose the loaded Jacobian solves).
    full = _view(arm, stiffness, readings, forces, tracker, derivatives=True)
    for name in ("position", "quaternion", "tendon_force"):
        np.testing.assert_allclose(full[name], seen[name], rtol=1e-12, atol=1e-10)


def _all_geometry_columns(arm):
    """Every geometry entry and both law coefficients, central, with the fit's steps."""
    columns = dict(geometry=[], geometry_index=[], geometry_step=[], geometry_central=[])
    entries = [(name, i, 1e-7 if name == "ring_offset" else 1e-5) for name in GEOMETRY
               for i in range(3)] + [("spring_law", j, 1e-8) for j in range(LAW.size)]  # fmt: skip
    for name, index, step in entries:
        columns["geometry"].append(name)
        columns["geometry_index"].append(index)
        columns["geometry_step"].append(step)
        columns["geometry_central"].append(True)
    columns["spring_law"] = LAW.tolist()
    return columns, entries


def _stacked(seen):
    return np.concatenate(
        [seen["position"], seen["quaternion"], np.asarray(seen["tendon_force"])[:, None]], 1
    )


@pytest.mark.parametrize("seed", range(3))
def test_every_jacobian_column_is_the_central_difference_of_the_predictions(seed):
    arm = _arm()
    stiffness, readings, forces, tracker = _sample(10 + seed, n=4)
    columns, entries = _all_geometry_columns(arm)
    full = _view(arm, stiffness, readings, forces, tracker, True, columns)
    jacobian = np.concatenate(
        [full["position_jacobian"], full["quaternion_jacobian"],
         full["tendon_force_jacobian"][:, None, :]], 1,
    )  # fmt: skip
    n_stiffness = stiffness.size
    assert jacobian.shape == (readings.size, 8, n_stiffness + 13 + len(entries))

    def predictions(stiffness=stiffness, tracker=tracker, arm=arm):
        return _stacked(_view(arm, stiffness, readings, forces, tracker))

    h = 1e-6
    expected = []
    for k in range(n_stiffness):
        step = np.zeros(n_stiffness)
        step[k] = h
        up = predictions(stiffness=stiffness + step.reshape(3, 6))
        down = predictions(stiffness=stiffness - step.reshape(3, 6))
        expected.append((up - down) / (2 * h))
    for name, size in (("registration", 6), ("marker_offset", 3), ("marker_rotation", 3),
                       ("tendon_offset", 1)):  # fmt: skip
        for a in range(size):
            up, down = dict(tracker), dict(tracker)
            if size == 1:
                up[name], down[name] = tracker[name] + h, tracker[name] - h
            else:
                up[name], down[name] = tracker[name].copy(), tracker[name].copy()
                up[name][a] += h
                down[name][a] -= h
            expected.append((predictions(tracker=up) - predictions(tracker=down)) / (2 * h))
    # The geometry: arms built here with the value stepped, by a larger step than the core's.
    nominal = dict(
        rest_length=np.full(3, 31.0), spring_radius=np.full(3, 25.0),
        plate_thickness=np.array([2.0, 1.0, 3.0]), ring_offset=np.array([0.0, 0.1, -0.2]),
        spring_law=LAW,
    )  # fmt: skip
    for name, index, _ in entries:
        g = 1e-6 if name == "spring_law" else 1e-4
        up, down = nominal[name].copy(), nominal[name].copy()
        up[index] += g
        down[index] -= g
        expected.append(
            (predictions(arm=_arm(**{name: up})) - predictions(arm=_arm(**{name: down})))
            / (up[index] - down[index])
        )
    expected = np.stack(expected, -1)
    scale = np.abs(expected).max(axis=(0, 1))
    error = np.abs(jacobian - expected).max(axis=(0, 1))
    assert np.all(scale > 0), "every column moves some prediction"
    np.testing.assert_array_less(error, 2e-5 * scale + 1e-8)


def test_a_step_beyond_the_arm_is_a_zero_column_and_bad_columns_are_named():
    # A spring radius already at the plate's: stepped up it has no arm, its column is 0.
    arm = stiffarm.Arm(3, 6, rest_length=31.0, spring_radius=[25.0, 25.0, 63.0],
                       plate_radius=63.0)  # fmt: skip
    stiffness, readings, forces, tracker = _sample(3, n=3)
    columns = dict(geometry=["spring_radius", "rest_length"], geometry_index=[2, 0],
                   geometry_step=[1e-5, 1e-5], geometry_central=[True, True])  # fmt: skip
    full = _view(arm, stiffness, readings, forces, tracker, True, columns)
    last = full["position_jacobian"].shape[-1]
    assert np.all(full["position_jacobian"][:, :, last - 2] == 0.0)
    assert np.all(full["position_jacobian"][:, 2, last - 1] != 0.0)
    for bad, argument in (
        (dict(columns, geometry_index=[3, 0]), "geometry_index"),
        (dict(columns, geometry_step=[0.0, 1e-5]), "geometry_step"),
        (dict(columns, geometry=["spring_radius", "length"]), "geometry"),
        (dict(columns, geometry_central=[True]), "geometry_central"),
        (dict(columns, geometry=["spring_law", "rest_length"]), "geometry_index"),
    ):
        with pytest.raises(stiffarm.StiffarmError) as raised:
            _view(arm, stiffness, readings, forces, tracker, True, bad)
        assert raised.value.argument == argument, raised.value
    with pytest.raises(stiffarm.StiffarmError) as raised:
        _view(arm, stiffness, readings, forces, dict(tracker, marker_offset=[np.nan, 0, 0]))
    assert raised.value.argument == "marker_offset"
