"""Calibration: ``stiffarm.calibrate`` and ``expected_uncertainty`` on synthetic
experiments made by the independent generator in ``tests/experiment.py``: a three-segment arm
seen by a tracker whose frame is rotated and shifted from the base, through a marker off the
top plate's centre, with noise."""

import warnings

import numpy as np
import pytest
import stiffarm
from experiment import (
    EXACT,
    TRUE_BENDING,
    TRUE_LEVELS,
    Truth,
    bending_vectors,
    bent_truth,
    observe,
    rings,
    sweep,
    write_motive,
)
from scipy.spatial.transform import Rotation
from stiffarm import paper

SIGMA = {"position": 0.5, "orientation": np.deg2rad(0.5)}
FREE = ("stiffness", "registration", "marker_offset")
BENDING = [f"bending_vector[{i}].{axis}" for i in range(3) for axis in "xy"]


def _true_values(truth):
    """The combinations the fit reports, computed here from the truth."""
    u = bending_vectors(truth.arm, truth.stiffness)
    return {name: u[int(name[15]), "xy".index(name[-1])] for name in BENDING}


def _normalised_errors(truth, calibration):
    """(fitted - true) / stderr for the bending vectors, the registration (as the small turn
    from the fitted rotation to the true one, and the translation) and the marker offset."""
    values = _true_values(truth)
    z = [
        (calibration.uncertainty.combination(name).value - values[name])
        / calibration.uncertainty.combination(name).stderr
        for name in BENDING
    ]
    fitted = Rotation.from_matrix(calibration.registration[:3, :3])
    turn = (truth.rotation * fitted.inv()).as_rotvec()  # R_true = exp(turn) R_fit
    se = calibration.stderr["registration"]
    z += list((0.0 - turn) / se[:3])
    z += list((calibration.registration[:3, 3] - truth.shift) / se[3:])
    z += list((calibration.marker_offset - truth.marker) / calibration.stderr["marker_offset"])
    return np.array(z)


@pytest.fixture(scope="module")
def study():
    """Twenty noise seeds of one experiment (three pull-release cycles to 35 mm, 135 poses),
    each calibrated from a nominal stiffness 20% off the truth (what the experimenter set)."""
    truth = bent_truth()
    readings = sweep(shortest=35.0)
    fits = []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        data = observe(truth, readings, rng)
        nominal = truth.stiffness * (1 + 0.2 * rng.standard_normal(truth.stiffness.shape))
        fits.append(
            stiffarm.calibrate(
                truth.arm, data, 0.2, 4.0, free=FREE, sigma=SIGMA, initial=nominal, n_starts=1
            )
        )
    return truth, readings, fits


def test_positions_and_orientations_give_the_bending_vectors_from_a_blind_start():
    # No nominal stiffness, no registration given (it is guessed from the data): uniform
    # mid-bound rings and the default
    # multi-start search (a ring bent the wrong way is a local minimum about two thirds of
    # the starts fall into).
    truth = bent_truth()
    readings = sweep(shortest=35.0)
    data = observe(truth, readings, np.random.default_rng(100))
    fit = stiffarm.calibrate(truth.arm, data, 0.2, 4.0, free=FREE, sigma=SIGMA, seed=1)
    assert fit.success
    values = _true_values(truth)
    for name in BENDING:
        combination = fit.uncertainty.combination(name)
        assert abs(combination.value - values[name]) < 3 * combination.stderr, combination
        if abs(values[name]) > 3 * combination.stderr:
            assert np.sign(combination.value) == np.sign(values[name]), combination
    # The predicted orientation (and position) is as close to the measurements as the true
    # model is: the remaining error is the noise.
    clean = observe(truth, readings, np.random.default_rng(0), 0.0, 0.0)
    truth_angle = np.degrees(
        (Rotation.from_quat(clean.quaternion[:, [1, 2, 3, 0]]).inv()
         * Rotation.from_quat(data.quaternion[:, [1, 2, 3, 0]])).magnitude()
    )  # fmt: skip
    assert fit.rms["orientation_deg"] <= np.sqrt(np.mean(truth_angle**2))
    predicted = fit.predict(readings)
    error = (
        Rotation.from_quat(predicted.quaternion[:, [1, 2, 3, 0]]).inv()
        * Rotation.from_quat(clean.quaternion[:, [1, 2, 3, 0]])
    ).magnitude()
    assert np.degrees(error).mean() < 0.25  # the noise per sample is 0.5 deg per axis
    assert np.sqrt(np.mean(np.sum((predicted.position - clean.position) ** 2, 1))) < 0.4
    assert np.all(np.isfinite(predicted.position_stderr))
    assert np.all(predicted.position_stderr < 0.5)


def test_the_standard_errors_are_calibrated_over_twenty_seeds(study):
    truth, _, fits = study
    z = np.array([_normalised_errors(truth, fit) for fit in fits])
    assert 0.7 <= z.std() <= 1.4, z.std(axis=0)
    assert np.abs(z).max() < 5.0
    # Each combination on its own (20 samples: a loose band).
    assert np.all((z.std(axis=0) > 0.5) & (z.std(axis=0) < 1.6)), z.std(axis=0)


def test_expected_uncertainty_predicts_the_spread_of_the_seeds(study):
    truth, readings, fits = study
    planned = stiffarm.expected_uncertainty(
        truth.arm,
        truth.stiffness,
        {"tendon_length": readings, "measure": ("position", "orientation")},
        SIGMA,
        free=FREE,
        registration=truth.transform(),
        marker_offset=truth.marker,
    )
    assert planned.rank == fits[0].rank
    ratios = []
    for name in BENDING:
        spread = np.std([fit.uncertainty.combination(name).value for fit in fits], ddof=1)
        ratios.append(spread / planned.combination(name).stderr)
    translations = np.array([fit.registration[:3, 3] for fit in fits])
    predicted = [planned.combination(f"registration.translation_{a}").stderr for a in "xyz"]
    ratios += list(translations.std(axis=0, ddof=1) / predicted)
    ratios = np.array(ratios)
    # Pooled over the combinations the prediction is within 30% of what the seeds show.
    assert 0.7 <= np.sqrt(np.mean(ratios**2)) <= 1.3, ratios


def test_rank_follows_the_angular_harmonics():
    # Linear springs enter the energy only through each ring's sum k, b and A (harmonics
    # 0-2: five numbers for five or more springs, n_springs for fewer). A sweep without
    # loads sees the bending vectors (2 per ring) and the axial ratios (n_segments - 1):
    # 3 n_segments - 1; tendon forces add the scale; known tip loads reveal all harmonics.
    rng = np.random.default_rng(0)
    readings = sweep(cycles=1, shortest=60.0)
    for n_springs, harmonics in ((6, 5), (8, 5), (4, 4)):
        arm = stiffarm.Arm(3, n_springs, rest_length=31.0, spring_radius=25.0, plate_radius=63.0)
        stiffness = rings(arm, TRUE_LEVELS, TRUE_BENDING)
        assert not arm.forward(stiffness, readings, **EXACT).at_limit.any()
        sigma = {"position": 0.5, "orientation": 0.01, "force": 0.02}

        def rank(measure, tip_force=None):
            plan = {"tendon_length": readings, "measure": measure, "tip_force": tip_force}
            return stiffarm.expected_uncertainty(arm, stiffness, plan, sigma).rank

        assert rank(("position",)) == 8
        assert rank(("position", "orientation")) == 8
        assert rank(("position", "force")) == 9
        loads = rng.normal(0.0, 1.0, (readings.size, 3))
        assert rank(("position",), loads) == 3 * harmonics


def test_a_calibration_under_tip_loads_sees_what_the_harmonics_allow():
    truth = bent_truth()
    readings = sweep(cycles=2, shortest=60.0, points=45)
    rng = np.random.default_rng(3)
    loads = rng.normal(0.0, 2.0, (readings.size, 3))
    data = observe(truth, readings, rng, tip_force=loads)
    fit = stiffarm.calibrate(
        truth.arm, data, 0.2, 4.0, free=FREE, sigma=SIGMA, initial=truth.stiffness * 1.1, n_starts=1
    )
    assert fit.rank == 15 + 6 + 3  # harmonics 0-2 of three rings, the registration, the marker
    words = " ".join(fit.unidentifiable)
    assert "harmonics above the 2nd" in words and "scale" not in words
    # The loads fix the absolute scale: each ring's A within 3 standard errors.
    e = np.stack([np.cos(truth.arm.spring_angles), np.sin(truth.arm.spring_angles)], -1)
    a_true = np.einsum("sv,svi,svj->sij", truth.stiffness, e, e)
    for i in range(3):
        for label, entry in (("xx", (0, 0)), ("yy", (1, 1))):
            fitted = fit.uncertainty.combination(f"A[{i}].{label}")
            assert abs(fitted.value - a_true[i][entry]) < 3 * fitted.stderr, fitted


def test_several_stiffness_settings_share_the_geometry():
    truth = bent_truth()
    other = rings(truth.arm, [1.0, 1.6, 1.2], [[-0.3, 0.1], [0.2, -0.3], [0.3, 0.3]])
    readings = sweep(cycles=2, shortest=35.0)
    rng = np.random.default_rng(5)
    first = observe(truth, readings, rng)
    second = observe(Truth(**{**truth.__dict__, "stiffness": other}), readings, rng)
    initial = np.stack([truth.stiffness, other]) * 1.15
    fit = stiffarm.calibrate(
        truth.arm, [first, second], 0.2, 4.0, free=FREE, sigma=SIGMA, initial=initial
    )
    assert fit.stiffness.shape == (2, 3, 6)
    assert fit.registration.shape == (4, 4)  # one registration for both settings
    z = []
    for setting, stiffness in enumerate((truth.stiffness, other)):
        u = bending_vectors(truth.arm, stiffness)
        for i in range(3):
            for axis, label in enumerate("xy"):
                c = fit.uncertainty.combination(f"bending_vector[{setting}, {i}].{label}")
                z.append((c.value - u[i, axis]) / c.stderr)
    # Twelve normalised errors of one noise draw: a band, not twelve 3-sigma tests.
    assert np.sqrt(np.mean(np.square(z))) < 1.6 and np.abs(z).max() < 4.0, np.round(z, 2)
    alone = stiffarm.calibrate(
        truth.arm, first, 0.2, 4.0, free=FREE, sigma=SIGMA, initial=initial[0], n_starts=1
    )
    # Sharing the registration between two settings determines it better than one does.
    assert np.all(fit.stderr["registration"] < alone.stderr["registration"])
    words = " ".join(fit.unidentifiable)
    assert "(setting 0)" in words and "(setting 1)" in words


def test_a_motive_csv_round_trip_calibrates_the_same(tmp_path):
    truth = bent_truth()
    readings = sweep(shortest=35.0)
    data = observe(truth, readings, np.random.default_rng(8))
    path = tmp_path / "take.csv"
    time = np.arange(readings.size) / 120.0
    write_motive(path, {"arm": (time, data.position / 1000.0, data.quaternion[:, [1, 2, 3, 0]])})
    take = stiffarm.io.read_motive_csv(path)
    read = stiffarm.Measurements(readings, position=take.position, quaternion=take.quaternion)
    np.testing.assert_allclose(read.position, data.position, rtol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(read.quaternion * data.quaternion, 1)), 1.0)
    options = dict(free=FREE, sigma=SIGMA, initial=truth.stiffness * 1.1, n_starts=1)
    direct = stiffarm.calibrate(truth.arm, data, 0.2, 4.0, **options)
    via_file = stiffarm.calibrate(truth.arm, read, 0.2, 4.0, **options)
    # The same calibration, to a small fraction of its own uncertainty (the file holds
    # metres and [x, y, z, w]; the round trip is exact to rounding).
    for name in BENDING + ["registration.translation_x", "marker_offset.z"]:
        a, b = (fit.uncertainty.combination(name) for fit in (direct, via_file))
        assert abs(a.value - b.value) < 1e-3 * a.stderr, (a, b)


def test_a_dataframe_round_trip_calibrates_the_same():
    # The tracker's frame is the base frame here and the marker at the plate's centre.
    truth = bent_truth(rotation=Rotation.identity(), shift=np.zeros(3), marker=np.zeros(3))
    readings = sweep(cycles=1, shortest=40.0)
    data = observe(truth, readings, np.random.default_rng(9), measure=("position", "force"))
    back = stiffarm.Measurements.from_frame(data.to_frame())
    options = dict(free=("stiffness",), sigma={"position": 0.5, "force": 0.02}, n_starts=1)
    a = stiffarm.calibrate(truth.arm, data, 0.2, 4.0, initial=truth.stiffness, **options)
    b = stiffarm.calibrate(truth.arm, back, 0.2, 4.0, initial=truth.stiffness, **options)
    np.testing.assert_array_equal(a.stiffness, b.stiffness)


def test_without_sigma_the_noise_is_estimated():
    truth = bent_truth()
    readings = sweep(shortest=35.0)
    data = observe(truth, readings, np.random.default_rng(12), 0.3, 0.8)
    fit = stiffarm.calibrate(
        truth.arm, data, 0.2, 4.0, free=FREE, initial=truth.stiffness * 1.1, n_starts=1
    )
    assert fit.sigma_estimated
    assert fit.sigma["position"] == pytest.approx(0.3, rel=0.1)
    assert fit.sigma["orientation"] == pytest.approx(np.deg2rad(0.8), rel=0.1)
    assert "estimated" in fit.summary()


def test_residuals_far_above_sigma_are_warned_about():
    truth = bent_truth()
    readings = sweep(cycles=1, shortest=40.0)
    data = observe(truth, readings, np.random.default_rng(13), 2.0, 0.5)
    with pytest.warns(UserWarning, match="position residuals are .* sigma"):
        stiffarm.calibrate(
            truth.arm, data, 0.2, 4.0, free=FREE, sigma=SIGMA, initial=truth.stiffness, n_starts=1
        )


def test_the_encoder_zero_is_fitted():
    truth = bent_truth(tendon_offset=1.5)
    readings = sweep(shortest=35.0) - 1.5
    data = observe(truth, readings, np.random.default_rng(14))
    fit = stiffarm.calibrate(
        truth.arm,
        data,
        0.2,
        4.0,
        free=FREE + ("tendon_offset",),
        sigma=SIGMA,
        initial=truth.stiffness * 1.1,
        n_starts=1,
    )
    assert abs(fit.tendon_offset - 1.5) < 3 * float(fit.stderr["tendon_offset"])
    assert float(fit.stderr["tendon_offset"]) < 0.5


def test_a_polynomial_spring_law_is_fitted_with_tip_loads():
    law = stiffarm.SpringLaw.polynomial([0.02])
    arm = stiffarm.Arm(
        3, 6, rest_length=31.0, spring_radius=25.0, plate_radius=63.0, spring_law=law
    )
    truth = Truth(arm=arm, stiffness=bent_truth().stiffness)
    readings = sweep(cycles=2, shortest=45.0, points=30)
    rng = np.random.default_rng(15)
    data = observe(truth, readings, rng, tip_force=rng.normal(0, 1.5, (readings.size, 3)))
    nominal = stiffarm.Arm(3, 6, rest_length=31.0, spring_radius=25.0, plate_radius=63.0)
    # A nonlinear law makes every spring visible in principle (its energy is no longer
    # quadratic in the ring's harmonics), but the harmonics above the 2nd only weakly: their
    # best fit to one noise draw lands on the bounds, and the fit says so.
    with pytest.warns(UserWarning, match="ended on a bound"):
        fit = stiffarm.calibrate(
            nominal,
            data,
            0.2,
            4.0,
            free=FREE + ("spring_law",),
            sigma=SIGMA,
            initial={"stiffness": truth.stiffness * 1.1, "spring_law": [0.0]},
            n_starts=1,
        )
    assert fit.rank == fit.uncertainty.n_parameters
    c = fit.uncertainty.combination("spring_law[0]")
    assert abs(c.value - 0.02) < 3 * c.stderr and c.stderr < 0.01
    assert fit.arm.spring_law[0] == stiffarm.SpringLaw.polynomial([c.value])


def test_noise_free_identification_recovers_what_is_identifiable():
    # Positions alone (no registration), a sweep that stays off the plate limits: 3
    # n_segments - 1 combinations, reproduced exactly from a blind start.
    arm = paper.hardware_arm()
    truth = np.random.default_rng(7).uniform(0.4, 2.5, (3, 6))
    readings = np.linspace(90, 60, 40)
    clean = arm.forward(truth, readings, **EXACT)
    assert not clean.at_limit.any()
    data = stiffarm.Measurements(readings, position=clean.position)
    fit = stiffarm.calibrate(arm, data, 0.1, 5.0, sigma={"position": 0.01}, seed=0)
    assert fit.rank == 8
    assert fit.rms["position_mm"] < 1e-5
    np.testing.assert_allclose(
        bending_vectors(arm, fit.stiffness), bending_vectors(arm, truth), atol=1e-5
    )
    words = " ".join(fit.unidentifiable)
    assert "overall stiffness scale" in words and "harmonics above the 2nd" in words
    # Unidentified entries say so: no spring stiffness is fixed alone.
    assert np.all(np.isinf(fit.stderr["stiffness"]))
    # With the tendon force the scale follows.
    forced = stiffarm.calibrate(
        arm,
        stiffarm.Measurements(readings, position=clean.position, tendon_force=clean.tendon_force),
        0.1,
        5.0,
        sigma={"position": 0.01, "force": 0.001},
        initial=fit.stiffness,
        n_starts=1,
    )
    assert forced.rank == 9
    np.testing.assert_allclose(forced.residuals["force_N"], 0.0, atol=1e-5)


def test_a_robust_loss_resists_outliers():
    arm = paper.hardware_segment()
    truth = np.random.default_rng(2).uniform(0.4, 2.5, (1, 6))
    readings = np.linspace(30, 12, 30)
    clean = arm.forward(truth, readings, **EXACT).position
    rng = np.random.default_rng(3)
    noisy = clean + rng.normal(0, 0.05, clean.shape)
    noisy[::7] += 5.0  # gross outliers
    data = stiffarm.Measurements(readings, position=noisy)
    options = dict(sigma={"position": 0.05}, n_starts=4, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plain fit's residuals are far above sigma
        plain = stiffarm.calibrate(arm, data, 0.1, 5.0, **options)
    robust = stiffarm.calibrate(arm, data, 0.1, 5.0, loss="soft_l1", **options)

    def error(fit):
        model = fit.arm.forward(fit.stiffness, readings, **EXACT).position
        return np.sqrt(np.mean(np.sum((model - clean) ** 2, 1)))

    assert error(robust) < 0.3 * error(plain)


def test_a_sweep_across_the_plate_limit_in_the_papers_model_and_the_exact_one():
    arm = paper.hardware_segment()
    truth = np.array([[1.93, 0.83, 0.62, 0.50, 0.60, 0.60]])
    readings = np.linspace(30.0, 9.0, 25)
    for model in (stiffarm.Model.exact(), stiffarm.Model.paper()):
        clean = arm.forward(truth, readings, model=model)
        assert clean.at_limit.sum() >= 5
        data = stiffarm.Measurements(
            readings, position=clean.position, tendon_force=clean.tendon_force
        )
        fit = stiffarm.calibrate(
            arm, data, 0.1, 5.0, sigma={"position": 0.01, "force": 0.001}, model=model, seed=0
        )
        assert fit.rms["position_mm"] < 1e-4 and fit.rms["force_N"] < 1e-5


def test_a_start_without_a_pose_does_not_stop_the_search():
    # The paper's lengths over 90 -> 21 mm with bounds 0.3-3: some starts have no pose at the
    # short end (Eq. 18 needs a negative segment length).
    arm = paper.hardware_arm()
    readings = np.linspace(90.0, 21.0, 12)
    clean = arm.forward(paper.TABLE1["II"], readings, model=stiffarm.Model.paper())
    data = stiffarm.Measurements(readings, position=clean.position)
    fit = stiffarm.calibrate(
        arm,
        data,
        0.3,
        3.0,
        sigma={"position": 0.1},
        model=stiffarm.Model.paper(),
        seed=2,
        n_starts=8,
    )
    assert fit.rms["position_mm"] < 0.5


def test_springs_with_equal_bounds_are_held():
    arm = paper.hardware_segment()
    readings = np.linspace(30.0, 15.0, 8)
    clean = arm.forward(paper.FIG3_STIFFNESS, readings, **EXACT)
    data = stiffarm.Measurements(readings, position=clean.position)
    low, high = np.full(6, 0.3), np.full(6, 3.0)
    low[0] = high[0] = paper.FIG3_STIFFNESS[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # 8 poses: an unidentified spring may drift to a bound
        fit = stiffarm.calibrate(arm, data, low, high, sigma={"position": 0.01}, n_starts=2)
    assert fit.stiffness[0, 0] == paper.FIG3_STIFFNESS[0] and fit.rms["position_mm"] < 1e-3
    assert fit.stderr["stiffness"][0, 0] == 0.0
    with pytest.raises(stiffarm.StiffarmError, match="nothing to fit"):
        stiffarm.calibrate(arm, data, 1.0, 1.0)


def test_a_missing_optional_dependency_says_how_to_install_it(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "scipy.optimize", None)  # as if SciPy were absent
    data = stiffarm.Measurements([20.0, 18.0], position=[[0.0, 0.0, 20.0], [0.0, 0.0, 18.0]])
    with pytest.raises(ImportError, match=r"calibrate needs scipy: pip install 'stiffarm\[fit\]'"):
        stiffarm.calibrate(paper.hardware_segment(), data, 0.1, 5.0)


@pytest.mark.parametrize(
    "keywords, argument",
    [
        (dict(data="not data"), "data"),
        (dict(data=[]), "data"),
        (dict(free=("stiffness", "colour")), "free"),
        (dict(free=()), "free"),
        (dict(sigma={"position": -1.0}), "sigma"),
        (dict(sigma={"temperature": 1.0}), "sigma"),
        (dict(sigma=0.5), "sigma"),
        (dict(loss="squared"), "loss"),
        (dict(n_starts=0), "n_starts"),
        (dict(n_starts=1.5), "n_starts"),
        (dict(initial={"colour": 1}), "initial"),
        (dict(initial={"registration": np.eye(3)}), "initial"),
        (dict(initial={"registration": np.diag([1.0, 1.0, -1.0, 1.0])}), "initial"),
        (dict(initial=np.ones(5)), "initial"),
        (dict(initial=-np.ones((1, 6))), "initial"),
        (dict(free=("stiffness", "spring_law")), "free"),
        # Loads need exact lengths: the model is what to change.
        (dict(model=stiffarm.Model.paper(), gravity=[0, 0, -9.81]), "model"),
        (dict(model="exact"), "model"),
        (dict(k_min=2.0, k_max=1.0), "k_max"),
        (dict(free=("registration",)), "initial"),
        (dict(free=None), "free"),
        (dict(sigma={"position": "a"}), "sigma"),
        (dict(gravity=[1.0, 2.0]), "gravity"),
        (dict(initial={"marker_offset": [1.0, 2.0]}), "initial"),
        (dict(initial={"tendon_offset": "x"}), "initial"),
        (dict(initial={"rest_length": -1.0}), "initial"),
        (dict(initial={"spring_radius": [1.0, 2.0]}), "initial"),
        (dict(seed="x", n_starts=2), "seed"),
        (dict(max_nfev=0), "max_nfev"),
        (dict(data=stiffarm.Measurements([20.0, 18.0])), "data"),
    ],
)
def test_bad_arguments_name_themselves(keywords, argument):
    arm = paper.hardware_segment()
    readings = np.linspace(30.0, 15.0, 6)
    clean = arm.forward(paper.FIG3_STIFFNESS, readings, **EXACT)
    call = dict(
        arm=arm,
        data=stiffarm.Measurements(readings, position=clean.position),
        k_min=0.3,
        k_max=3.0,
    )
    call.update(keywords)
    with pytest.raises(stiffarm.StiffarmError) as info:
        stiffarm.calibrate(**call)
    assert info.value.argument == argument, info.value
    assert isinstance(info.value, ValueError)


def test_a_plan_is_validated():
    arm = paper.hardware_segment()
    for plan, argument in (
        ({"tendon_length": [20.0], "measure": ("colour",)}, "plan"),
        ({"measure": ("position",)}, "plan"),
        ("20 mm", "plan"),
        ({"tendon_length": [20.0], "extra": 1}, "plan"),
    ):
        with pytest.raises(stiffarm.StiffarmError) as info:
            stiffarm.expected_uncertainty(arm, paper.FIG3_STIFFNESS, plan, SIGMA)
        assert info.value.argument == argument
    with pytest.raises(stiffarm.StiffarmError, match="sigma"):
        stiffarm.expected_uncertainty(arm, paper.FIG3_STIFFNESS, {"tendon_length": [20.0]}, None)
    # Orientations are planned by default: their noise must be said, not assumed.
    with pytest.raises(stiffarm.StiffarmError, match="no sigma for orientation"):
        stiffarm.expected_uncertainty(
            arm, paper.FIG3_STIFFNESS, {"tendon_length": [20.0]}, {"position": 0.5}
        )
    with pytest.raises(stiffarm.StiffarmError, match="tip_force: expected N of shape"):
        stiffarm.expected_uncertainty(
            arm, paper.FIG3_STIFFNESS, {"tendon_length": [20.0, 18.0], "tip_force": [1, 2]}, SIGMA
        )


def test_the_report_reads_like_one(study):
    fit = study[2][0]
    text = repr(fit)
    assert len(text) < 300 and "rank" in text and "position_mm" in text
    summary = fit.summary()
    for needle in ("bending_vector[0].x", "registration.translation_x", "not identifiable"):
        assert needle in summary
    assert fit.cov.shape == (len(fit.parameter_names),) * 2
    assert set(fit.stderr) == set(FREE)
    assert fit.residuals["position_mm"].shape == (135, 3)
    assert fit.residuals["orientation_deg"].shape == (135,)


def test_a_free_tracker_frame_and_marker_off_the_limits_are_named_as_a_confound():
    # Off the plate limits, a registration and a marker offset
    # both free can mimic a bend; the words say so, and fixing either (or reaching the limits,
    # or loading the tip) removes it.
    truth = bent_truth()
    readings = sweep(cycles=1, shortest=70.0, points=40)
    options = dict(registration=truth.transform(), marker_offset=truth.marker)

    def planned(free, plan):
        return stiffarm.expected_uncertainty(
            truth.arm, truth.stiffness, plan, SIGMA, free=free, **options
        )

    both = planned(FREE, {"tendon_length": readings})
    assert both.rank == 16  # not 8 + 6 + 3
    assert "trades the registration and marker against the arm" in both.unidentifiable[-1]
    assert not any(c.name.startswith("bending_vector") for c in both.identifiable)
    for free in (("stiffness", "registration"), ("stiffness", "marker_offset")):
        assert planned(free, {"tendon_length": readings}).rank == 8 + 3 * len(free[1:]) * (
            2 if free[1] == "registration" else 1
        )
    loads = np.random.default_rng(0).normal(0, 1.0, (readings.size, 3))
    assert planned(FREE, {"tendon_length": readings, "tip_force": loads}).rank == 24


def test_what_the_model_cannot_take_is_refused_or_warned_about():
    truth = bent_truth()
    readings = sweep(cycles=1, shortest=40.0)
    data = observe(truth, readings, np.random.default_rng(20))
    options = dict(free=FREE, initial=truth.stiffness, n_starts=1)
    # A lost frame written as a zero quaternion is refused, by sample.
    q = data.quaternion.copy()
    q[3] = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lost = stiffarm.Measurements(readings, position=data.position, quaternion=q)
    with pytest.raises(stiffarm.StiffarmError, match="sample 3: a quaternion of norm 0"):
        stiffarm.calibrate(truth.arm, lost, 0.2, 4.0, sigma=SIGMA, **options)
    # Rows off unit norm by a common factor are normalised, not down-weighted.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        halved = stiffarm.Measurements(
            readings, position=data.position, quaternion=data.quaternion * 0.5
        )
    a = stiffarm.calibrate(truth.arm, data, 0.2, 4.0, sigma=SIGMA, **options)
    b = stiffarm.calibrate(truth.arm, halved, 0.2, 4.0, sigma=SIGMA, **options)
    assert b.rms["orientation_deg"] == pytest.approx(a.rms["orientation_deg"], rel=1e-6)
    # [x, y, z, w] rows in a turned tracker frame: the registration guess says so.
    swapped = stiffarm.Measurements(
        readings, position=data.position, quaternion=data.quaternion[:, [1, 2, 3, 0]]
    )
    with pytest.warns(UserWarning, match=r"they look like \[x, y, z, w\]"):
        stiffarm.calibrate(truth.arm, swapped, 0.2, 4.0, sigma=None, **options)
    # Every measured kind needs its sigma; a reading that is no length is named.
    with pytest.raises(stiffarm.StiffarmError, match="no sigma for orientation"):
        stiffarm.calibrate(truth.arm, data, 0.2, 4.0, sigma={"position": 0.5}, **options)
    bad = stiffarm.Measurements(
        np.r_[readings[:-1], -10.0], position=data.position, quaternion=data.quaternion
    )
    with pytest.raises(stiffarm.StiffarmError, match="sample 44: the tendon reading -10"):
        stiffarm.calibrate(truth.arm, bad, 0.2, 4.0, sigma=SIGMA, **options)


def test_predictions_carry_the_geometry_uncertainty_too():
    # With geometry free the prediction's standard error
    # left out the differenced columns (and came out inf).
    truth = bent_truth()
    readings = sweep(shortest=35.0)
    data = observe(truth, readings, np.random.default_rng(21))
    fit = stiffarm.calibrate(
        truth.arm,
        data,
        0.2,
        4.0,
        free=FREE + ("rest_length",),
        sigma=SIGMA,
        initial=truth.stiffness,
        n_starts=1,
    )
    stderr = fit.predict([90.0, 60.0, 40.0]).position_stderr
    assert np.all(np.isfinite(stderr)) and np.all(stderr > 0) and np.all(stderr < 0.5)


def test_the_fits_jacobian_is_the_central_differences_of_its_residuals():
    # Every column: stiffness, registration and marker axes turned away from their reference
    # (the left Jacobian of SO(3)), marker offset, encoder zero (analytical, through the loaded
    # equilibrium's tip-force derivatives where the registration turns the tip loads), and the
    # differenced geometry columns; positions, orientations and tendon forces under tip loads
    # and gravity, some samples on a plate limit.
    arm = stiffarm.Arm(
        3, 6, rest_length=31.0, spring_radius=25.0, plate_radius=63.0, plate_mass=0.05
    )
    truth = bent_truth(tendon_offset=1.0)
    truth.arm = arm
    rng = np.random.default_rng(1)
    readings = sweep(cycles=1, shortest=30.0, points=12)
    data = observe(
        truth,
        readings,
        rng,
        tip_force=rng.normal(0, 0.5, (readings.size, 3)),
        measure=("position", "orientation", "force"),
    )
    free = FREE + (
        "marker_rotation",
        "tendon_offset",
        "rest_length",
        "spring_radius",
        "ring_offset",
    )
    axes = Rotation.from_rotvec([0.2, -0.1, 0.3]).as_quat()[[3, 0, 1, 2]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # one evaluation: far from a fit
        fit = stiffarm.calibrate(
            arm, data, 0.2, 4.0, free=free, sigma=dict(SIGMA, force=0.05), n_starts=1, max_nfev=1,
            gravity=[0.0, 0.0, -9.81],
            initial={"stiffness": truth.stiffness, "registration": truth.transform(),
                     "marker_offset": truth.marker, "marker_rotation": axes},
        )  # fmt: skip
    model, theta = fit._problem, fit._theta.copy()
    for column, label in enumerate(model.labels()):
        if "rotation" in label:
            theta[column] += rng.normal(0.0, 0.3)
    assert arm.forward(truth.stiffness, readings + 1.0, **EXACT).at_limit.any()
    _, analytic = model.linearise(theta)
    central = np.zeros_like(analytic)
    for column in range(theta.size):
        h = 1e-6 * max(1.0, abs(theta[column]))
        plus, minus = theta.copy(), theta.copy()
        plus[column] += h
        minus[column] -= h
        central[:, column] = (model.residuals(plus) - model.residuals(minus)) / (2 * h)
    scale = np.abs(central).max(axis=0)
    np.testing.assert_array_less(np.abs(analytic - central).max(axis=0), 1e-5 * scale + 1e-9)
