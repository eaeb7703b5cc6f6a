"""The identifiability report names the tracker frame's symmetries in a lab's words, and each
piece of advice it gives removes the direction it names: the analysis at the truth of a small
lab take without and with the advised prior (rank up by one, the words gone, what the
direction moved finite)."""

import warnings

import numpy as np
import pytest
import stiffarm
from lab_scenario import FREE, lab_take
from scipy.spatial.transform import Rotation
from stiffarm._bounds import spring_bounds
from stiffarm.calibration._inputs import _fit_problem, _settings
from stiffarm.calibration._priors import check_priors
from stiffarm.calibration._search import _factor
from stiffarm.calibration._uncertainty import analyse

TURN = "turning the tracker frame about the arm's base z axis"


def _analysed(take, data, stiffness, free=FREE, prior=None):
    """The Uncertainty at the truth (the Jacobian of noise-free data is the noisy one's)."""
    initial = {**take.truth(), "stiffness": stiffness}
    if take.arm.spring_law is not None:
        initial["spring_law"] = list(take.arm.spring_law[0].coefficients)
    settings, _ = _settings(data)
    low, high = spring_bounds(take.arm, 0.2, 4.0)
    problem = _fit_problem(
        take.arm, settings, free, dict(take.sigma), stiffarm.Model.exact(), take.gravity,
        initial, low, high, np.asarray(stiffness, float),
    )  # fmt: skip
    law_size = 1 if "spring_law" in free else 0
    problem.priors = check_priors(prior, free, law_size)[0]
    theta = problem.theta()
    _, factor, failure = _factor(problem, theta)
    assert failure is None
    return analyse(problem, theta, factor), problem


def _small(law=None, seed=1):
    return lab_take(seed, law=law, settings=1, readings_per_setting=40, mislabelled=0.0)


def _base_z_turn_stderr(uncertainty, problem):
    """The standard error of the registration's turn about the base's z axis (rad), inf
    where the data do not fix it."""
    q = problem.registration(problem.unpack(problem.theta()))[0]
    gradient = np.zeros(uncertainty.n_parameters)
    gradient[problem.index("registration")[:3]] = stiffarm._rotations.to_matrix(q)[:, 2]
    if uncertainty.null_share(gradient) > 1e-4:
        return np.inf
    return float(np.sqrt(gradient @ uncertainty.cov @ gradient))


def _priors_for(take):
    truth = take.truth()
    return {
        "registration": {"registration": stiffarm.Prior(truth["registration"], 1.0, 0.5)},
        "marker_rotation": {"marker_rotation": stiffarm.Prior(truth["marker_rotation"], sd_deg=1)},
        "marker_offset": {"marker_offset": stiffarm.Prior(truth["marker_offset"], sd=0.5)},
    }


@pytest.mark.parametrize("law", [None, (0.02,)], ids=["linear", "stiffening"])
@pytest.mark.parametrize("cure", ["registration", "marker_rotation", "marker_offset"])
def test_the_turn_about_the_base_axis_is_named_and_each_advised_prior_removes_it(law, cure):
    take = _small(law)
    free = FREE + (("spring_law",) if law else ())
    without, problem = _analysed(take, take.data, take.stiffness, free)
    words = [w for w in without.unidentifiable if w.startswith(TURN)]
    assert len(words) == 1 and "with the marker axes free (1 direction)" in words[0]
    assert "registration_from_body" in words[0] and f"prior={{'{cure}'" in words[0]
    assert np.isinf(_base_z_turn_stderr(without, problem))
    assert np.all(np.isinf(without.stderr["registration"][:3]))
    assert not any("mostly in stiffness" in w for w in without.unidentifiable)
    with_prior, problem = _analysed(take, take.data, take.stiffness, free, _priors_for(take)[cure])
    # With the law the frame also carries weak directions near the noise floor, which a prior
    # on it lifts too: the rank rises by one with linear springs, by at least one with it.
    assert with_prior.rank == without.rank + 1 if law is None else with_prior.rank > without.rank
    assert not any(w.startswith(TURN) for w in with_prior.unidentifiable)
    if law is None:
        # The turn was the frame's only hidden direction: the registration is now fixed. (With
        # the law, one sweep's weak directions below the noise floor still move the frame:
        # the report lists them apart, as trading the registration against the rings.)
        assert np.isfinite(_base_z_turn_stderr(with_prior, problem))
        assert np.all(np.isfinite(with_prior.stderr["registration"]))


def test_held_marker_axes_break_the_turn():
    take = _small()
    held = tuple(name for name in FREE if name != "marker_rotation")
    uncertainty, problem = _analysed(take, take.data, take.stiffness, held)
    assert not any(w.startswith(TURN) for w in uncertainty.unidentifiable)
    assert np.isfinite(_base_z_turn_stderr(uncertainty, problem))


def _straight_take():
    """The lab take's frames over a sweep of uniform rings: the arm never bends."""
    take = lab_take(2, law=None, settings=1, readings_per_setting=40, mislabelled=0.0, dropped=0)
    k = np.ones((1, 3, 6))
    readings = take.data[0].tendon_length
    pose = take.arm.forward(k[0], readings + take.tendon_offset, gravity=take.gravity)
    plate = Rotation.from_quat(np.asarray(pose.quaternion)[:, [1, 2, 3, 0]])
    assert np.allclose(plate.magnitude(), 0.0, atol=1e-9)
    point = take.rotation.apply(np.asarray(pose.position) + plate.apply(take.marker)) + take.shift
    body = (take.rotation * plate * take.marker_rotation).as_quat()[:, [3, 0, 1, 2]]
    return take, stiffarm.Measurements(readings, position=point, quaternion=body), k


@pytest.mark.parametrize(
    "partner, prior",
    [("marker offset's z", "marker_offset"), ("tendon offset", "tendon_offset")],
)
def test_a_straight_sweep_names_the_z_shift_and_its_cure_removes_it(partner, prior):
    take, data, k = _straight_take()
    text = f"shifting the tracker frame along the arm's base z axis against the {partner}"
    without, _ = _analysed(take, data, k)
    named = [w for w in without.unidentifiable if w.startswith(text)]
    assert len(named) == 1 and f"prior={{'{prior}'" in named[0], without.unidentifiable
    assert np.all(np.isinf(without.stderr[prior]))
    value = take.truth()[prior]
    with_prior, _ = _analysed(take, data, k, prior={prior: stiffarm.Prior(value, sd=0.5)})
    assert not any(w.startswith(text) for w in with_prior.unidentifiable)
    assert with_prior.rank > without.rank
    if prior == "tendon_offset":
        assert np.isfinite(with_prior.stderr["tendon_offset"])
    else:
        assert np.isfinite(with_prior.stderr["marker_offset"][2])


def test_the_leftover_directions_name_settings_segments_and_cures():
    # Four settings with a stiffening law: the gentle setting (3, off the plate limits) has a
    # direction too faint to fix; the words name it by setting, segment and quantity.
    take = lab_take(1, settings=4, readings_per_setting=40, mislabelled=0.0)
    uncertainty, _ = _analysed(take, take.data, take.stiffness, FREE + ("spring_law",))
    assert uncertainty.rank == uncertainty.n_parameters - 1
    (words,) = uncertainty.unidentifiable
    assert words.startswith("1 further direction the data see too faintly")
    assert "(setting 3)'s ring bending (b, A)" in words and "stiffness[" not in words
    assert "fixed by a sweep that bends segment" in words


def _write_two_bodies(path, take, base_noise, rng):
    """The take's tip body and a base-plate body (its frame the base's) in one Motive file."""
    from experiment import write_motive

    data = take.data[0]
    n = len(data)
    time = np.arange(n) / 120.0
    truth = take.truth()["registration"]
    turn = Rotation.from_rotvec(rng.normal(0.0, np.deg2rad(base_noise[1]), (n, 3)))
    base_q = (turn * Rotation.from_matrix(truth[:3, :3])).as_quat()  # [x, y, z, w]
    base_p = truth[:3, 3] + rng.normal(0.0, base_noise[0], (n, 3))
    tip_q = data.quaternion[:, [1, 2, 3, 0]]
    write_motive(
        path,
        {
            "tip": (time, data.position / 1000.0, list(tip_q)),
            "Base": (time, base_p / 1000.0, list(base_q)),
        },
    )
    return data.tendon_length


def test_a_base_plate_body_in_the_same_motive_take_removes_the_turn(tmp_path):
    take = lab_take(3, law=None, settings=1, readings_per_setting=36, mislabelled=0.0)
    path = tmp_path / "take.csv"
    readings = _write_two_bodies(path, take, (0.1, 0.05), np.random.default_rng(4))
    tip = stiffarm.io.read_motive_csv(path, rigid_body="tip")
    base = stiffarm.io.read_motive_csv(path, rigid_body="Base")
    data = stiffarm.Measurements(readings, position=tip.position, quaternion=tip.quaternion)
    prior = stiffarm.io.registration_from_body(base)
    # The body's frames scatter 0.1 mm and 0.05 deg: the floors (1 mm, 0.5 deg) dominate.
    assert 1.0 < prior.sd < 1.02 and 0.5 < prior.sd_deg < 0.51
    options = dict(
        free=FREE, sigma=take.sigma, gravity=take.gravity, n_starts=2, seed=0,
        initial={"stiffness": take.stiffness[0]},
    )  # fmt: skip
    true_rotation = take.truth()["registration"][:3, :3]

    def about_base_z(fit):
        """The fit's registration error about the base's z axis (rad) and its stderr."""
        error = Rotation.from_matrix(fit.registration[:3, :3] @ true_rotation.T).as_rotvec()
        return float(error @ true_rotation[:, 2]), _base_z_turn_stderr(
            fit.uncertainty, fit._problem
        )

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the free turn's residuals are fine; no warning asserted
        free_turn = stiffarm.calibrate(take.arm, data, 0.2, 4.0, **options)
    assert any(w.startswith(TURN) for w in free_turn.unidentifiable)
    assert np.isinf(about_base_z(free_turn)[1])
    assert np.all(np.isinf(free_turn.stderr["registration"][:3]))
    fit = stiffarm.calibrate(take.arm, data, 0.2, 4.0, prior={"registration": prior}, **options)
    assert not any(w.startswith(TURN) for w in fit.unidentifiable)
    assert fit.rank == free_turn.rank + 1
    error, stderr = about_base_z(fit)
    assert np.isfinite(stderr) and abs(error) < 3 * stderr, (error, stderr)
    assert np.all(np.isfinite(fit.stderr["registration"]))
