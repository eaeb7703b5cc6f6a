"""Priors on calibration parameters (``calibrate(prior=...)``): their rows against finite
differences and an independent rotation distance, the covariance against the rank-one
update a prior is, the fit pulled to a tight prior, the bootstrap drawing the prior's value,
and bad priors refused."""

import warnings

import numpy as np
import pytest
import stiffarm
from lab_scenario import FREE, lab_take
from scipy.spatial.transform import Rotation
from stiffarm.calibration._priors import check_priors
from stiffarm.calibration._search import _factor
from stiffarm.calibration._uncertainty import analyse


@pytest.fixture(scope="module")
def small():
    """A one-setting lab take with linear springs, calibrated with the marker axes held (so
    that the registration is identifiable) and its fit."""
    take = lab_take(6, law=None, settings=1, readings_per_setting=40, mislabelled=0.0)
    free = ("stiffness", "registration", "marker_offset", "tendon_offset")
    initial = {**take.truth(), "stiffness": take.stiffness[0]}
    fit = stiffarm.calibrate(
        take.arm, take.data[0], 0.2, 4.0, free=free, sigma=take.sigma, gravity=take.gravity,
        initial=initial, n_starts=1,
    )  # fmt: skip
    return take, free, initial, fit


def _all_priors(problem, rng):
    values = problem.unpack(problem.theta())
    q, t = problem.registration(values)
    transform = np.eye(4)
    turn = Rotation.from_rotvec(rng.normal(0.0, 0.1, 3))
    transform[:3, :3] = (turn * Rotation.from_quat(q[[1, 2, 3, 0]])).as_matrix()
    transform[:3, 3] = t + rng.normal(0.0, 2.0, 3)
    marker = Rotation.from_rotvec(rng.normal(0.0, 0.3, 3)).as_quat()[[3, 0, 1, 2]]
    return {
        "registration": stiffarm.Prior(transform, sd=[1.0, 2.0, 0.5], sd_deg=0.7),
        "marker_offset": stiffarm.Prior(values["marker_offset"] + 1.0, sd=0.3),
        "marker_rotation": stiffarm.Prior(marker, sd_deg=2.0),
        "tendon_offset": stiffarm.Prior(0.4, sd=0.2),
    }


def test_the_prior_rows_match_finite_differences_and_the_rotation_angle(small):
    take, _, initial, _ = small
    free = FREE
    fit = stiffarm.calibrate(
        take.arm, take.data[0], 0.2, 4.0, free=free, sigma=take.sigma, gravity=take.gravity,
        initial=initial, n_starts=1, max_nfev=3,
    )  # fmt: skip
    problem = fit._problem
    rng = np.random.default_rng(0)
    prior = _all_priors(problem, rng)
    problem.priors = check_priors(prior, free, 0)[0]
    theta = problem.theta() + rng.normal(0.0, 0.05, problem.theta().size)
    r, jacobian = problem.prior_rows(theta, True)
    assert r.size == 6 + 3 + 3 + 1
    numeric = np.empty_like(jacobian)
    for j in range(theta.size):
        step = np.zeros(theta.size)
        step[j] = 1e-6
        numeric[:, j] = (
            problem.prior_rows(theta + step, False)[0] - problem.prior_rows(theta - step, False)[0]
        ) / 2e-6
    np.testing.assert_allclose(jacobian, numeric, atol=1e-6 * np.abs(numeric).max())
    # The rotation rows' length is the angle between the rotation and the prior's, over sd.
    values = problem.unpack(theta)
    q = problem.registration(values)[0]
    fitted = Rotation.from_quat(q[[1, 2, 3, 0]])
    angle = (Rotation.from_matrix(prior["registration"].value[:3, :3]).inv() * fitted).magnitude()
    assert np.isclose(np.linalg.norm(r[:3]) * np.deg2rad(0.7), angle, rtol=1e-9)
    t = problem.registration(values)[1]
    np.testing.assert_allclose(r[3:6], (t - prior["registration"].value[:3, 3]) / [1.0, 2.0, 0.5])
    assert np.isclose(r[-1], (values["tendon_offset"] - 0.4) / 0.2)


def test_a_prior_adds_its_information_to_the_covariance(small):
    # One prior on one parameter is a rank-one update of the information: the parameter's
    # variance becomes v sd^2 / (v + sd^2) (Sherman-Morrison), at the same point.
    _, _, _, fit = small
    problem, theta = fit._problem, fit._theta
    before = analyse(problem, theta, _factor(problem, theta)[1])
    v = float(before.stderr["tendon_offset"]) ** 2
    for sd in (0.1 * np.sqrt(v), np.sqrt(v), 10 * np.sqrt(v)):
        problem.priors = check_priors({"tendon_offset": stiffarm.Prior(0.0, sd=sd)}, fit.free, 0)[0]
        after = analyse(problem, theta, _factor(problem, theta)[1])
        expected = v * sd**2 / (v + sd**2)
        assert np.isclose(float(after.stderr["tendon_offset"]) ** 2, expected, rtol=1e-6)
        assert after.rank == before.rank
    problem.priors = []


def test_a_tight_prior_holds_its_parameter_and_a_loose_one_leaves_the_fit(small):
    take, free, initial, fit = small
    options = dict(free=free, sigma=take.sigma, gravity=take.gravity, initial=initial, n_starts=1)
    wrong = take.tendon_offset + 2.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # residuals far above sigma, as they should be
        tight = stiffarm.calibrate(
            take.arm, take.data[0], 0.2, 4.0,
            prior={"tendon_offset": stiffarm.Prior(wrong, sd=1e-3)}, **options,
        )  # fmt: skip
    assert abs(tight.tendon_offset - wrong) < 0.01
    # The cost holds the prior's term: half its whitened square.
    assert tight.cost >= 0.5 * ((tight.tendon_offset - wrong) / 1e-3) ** 2
    stderr = float(fit.stderr["tendon_offset"])
    loose = stiffarm.calibrate(
        take.arm, take.data[0], 0.2, 4.0,
        prior={"tendon_offset": stiffarm.Prior(wrong, sd=1e3 * stderr)}, **options,
    )  # fmt: skip
    # A prior a thousand standard errors wide moves the fit by a millionth of its distance.
    assert abs(loose.tendon_offset - fit.tendon_offset) < 1e-3 * stderr
    np.testing.assert_allclose(loose.stderr["tendon_offset"], stderr, rtol=1e-4)


def test_the_fit_starts_at_the_prior_unless_initial_gives_a_value(small):
    take, free, initial, _ = small
    start = dict(initial)
    start.pop("tendon_offset")
    options = dict(free=free, sigma=take.sigma, gravity=take.gravity, n_starts=1, max_nfev=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = stiffarm.calibrate(
            take.arm, take.data[0], 0.2, 4.0, initial=start,
            prior={"tendon_offset": stiffarm.Prior(1.25, sd=5.0)}, **options,
        )  # fmt: skip
        given = stiffarm.calibrate(
            take.arm, take.data[0], 0.2, 4.0, initial={**start, "tendon_offset": -0.5},
            prior={"tendon_offset": stiffarm.Prior(1.25, sd=5.0)}, **options,
        )  # fmt: skip
    assert fit.status == "max_evaluations" and fit.tendon_offset == 1.25
    assert given.tendon_offset == -0.5


def test_the_bootstrap_draws_the_prior_like_data(small):
    # A prior far tighter than the data: the tendon offset's spread over the refits is the
    # prior's (the linearised stderr). Holding the prior's value fixed would shrink it to
    # a 250th of that.
    take, free, initial, fit = small
    sd = 0.05  # mm, against the data's 13 mm
    tight = stiffarm.calibrate(
        take.arm, take.data[0], 0.2, 4.0, free=free, sigma=take.sigma, gravity=take.gravity,
        initial=initial, n_starts=1,
        prior={"tendon_offset": stiffarm.Prior(take.tendon_offset, sd=sd)},
    )  # fmt: skip
    stderr = float(tight.stderr["tendon_offset"])
    assert 0.99 * sd < stderr < sd
    result = tight.bootstrap(40, seed=1, workers=2)
    spread = float(np.std(result.samples["tendon_offset"], ddof=1))
    # 40 refits read a standard deviation to about 11%: a band of over three of those.
    assert 0.6 * stderr < spread < 1.4 * stderr, (spread, stderr)


def test_the_drawn_priors_scatter_by_their_sd_about_the_fit(small):
    _, _, _, fit = small
    problem, theta = fit._problem, fit._theta
    rng = np.random.default_rng(2)
    prior = _all_priors(problem, rng)
    free = problem.free + ("marker_rotation",)
    problem.priors = check_priors(
        {k: v for k, v in prior.items() if k != "marker_rotation"}, free, 0
    )[0]
    values = problem.unpack(theta)
    q = problem.registration(values)[0]
    draws = [problem.drawn_priors(theta, rng) for _ in range(4000)]
    problem.priors = []
    shifts = np.array([d[0].target for d in draws]) - values["registration"][3:]
    np.testing.assert_allclose(shifts.std(axis=0), [1.0, 2.0, 0.5], rtol=0.05)
    assert np.all(np.abs(shifts.mean(axis=0)) < 4 * np.array([1.0, 2.0, 0.5]) / np.sqrt(4000))
    turns = np.array(
        [
            (
                Rotation.from_quat(d[0].turn[[1, 2, 3, 0]])
                * Rotation.from_quat(q[[1, 2, 3, 0]]).inv()
            ).as_rotvec()
            for d in draws
        ]
    )
    np.testing.assert_allclose(turns.std(axis=0), np.deg2rad(0.7), rtol=0.05)


BAD = [
    ({"stiffness": stiffarm.Prior(1.0, sd=1.0)}, "'stiffness' takes no prior"),
    ({"marker_rotation": stiffarm.Prior([1, 0, 0, 0], sd_deg=1.0)}, "which is held"),
    ({"tendon_offset": 0.5}, "expected a stiffarm.Prior"),
    ({"tendon_offset": stiffarm.Prior(0.5, sd=0.0)}, r"tendon_offset: sd 0.0, allowed: finite"),
    ({"tendon_offset": stiffarm.Prior(0.5, sd=np.nan)}, "allowed: finite"),
    ({"tendon_offset": stiffarm.Prior(0.5, sd=-1.0)}, "allowed: finite"),
    ({"tendon_offset": stiffarm.Prior(0.5)}, "tendon_offset: sd is missing"),
    ({"registration": stiffarm.Prior(np.eye(4), sd=1.0)}, "registration: sd_deg is missing"),
    ({"registration": stiffarm.Prior(np.eye(4), sd=1.0, sd_deg=0.0)}, "sd_deg got 0"),
    ({"registration": stiffarm.Prior(2 * np.eye(4), sd=1.0, sd_deg=1.0)}, "not a rotation"),
    ({"marker_offset": stiffarm.Prior([1.0, 2.0], sd=1.0)}, "expected 3 finite numbers"),
    ({"marker_offset": stiffarm.Prior([1.0, 2.0, 3.0], sd=[1.0, 2.0])}, "sd of shape"),
    ([("tendon_offset", 1.0)], "expected a dict"),
]


@pytest.mark.parametrize("prior, message", BAD)
def test_bad_priors_are_refused_naming_the_argument(small, prior, message):
    take, free, initial, _ = small
    with pytest.raises(stiffarm.StiffarmError, match=message) as info:
        stiffarm.calibrate(
            take.arm, take.data[0], 0.2, 4.0, free=free, sigma=take.sigma, initial=initial,
            gravity=take.gravity, prior=prior,
        )  # fmt: skip
    assert info.value.argument == "prior"


def test_a_rotation_sd_that_looks_like_radians_is_warned_about(small):
    take, free, initial, _ = small
    truth = take.truth()["registration"]
    with pytest.warns(UserWarning, match=r"sd_deg is in degrees; if you meant 0.005 rad"):
        stiffarm.calibrate(
            take.arm, take.data[0], 0.2, 4.0, free=free, sigma=take.sigma, initial=initial,
            gravity=take.gravity, n_starts=1, max_nfev=1,
            prior={"registration": stiffarm.Prior(truth, sd=1.0, sd_deg=0.005)},
        )  # fmt: skip


def test_a_base_body_that_moved_is_warned_about_and_its_scatter_widens_the_prior():
    rng = np.random.default_rng(3)
    n = 50
    placed = np.eye(4)
    placed[:3, :3] = Rotation.from_rotvec([0.0, 0.0, 0.3]).as_matrix()
    placed[:3, 3] = [0.0, 0.0, -12.0]
    registration = np.eye(4)
    registration[:3, :3] = Rotation.from_rotvec([0.4, -0.2, 1.0]).as_matrix()
    registration[:3, 3] = [100.0, -50.0, 300.0]
    body = registration @ placed
    turns = Rotation.from_rotvec(rng.normal(0.0, np.deg2rad(2.0), (n, 3)))
    q = (turns * Rotation.from_matrix(body[:3, :3])).as_quat()[:, [3, 0, 1, 2]]
    p = body[:3, 3] + rng.normal(0.0, 0.2, (n, 3))
    take = stiffarm.io.MotiveTake(
        frame=np.arange(n), time=np.arange(n) / 120.0, position=p, quaternion=q,
        rigid_body="Base", length_unit="Millimeters",
    )  # fmt: skip
    with pytest.warns(UserWarning, match="the base moved"):
        prior = stiffarm.io.registration_from_body(take, placed)
    angle = Rotation.from_matrix(prior.value[:3, :3] @ registration[:3, :3].T).magnitude()
    assert np.rad2deg(angle) < 3 * 2.0 / np.sqrt(n) * np.sqrt(3)
    assert 1.8 < prior.sd_deg < 2.4 and prior.sd > 1.0
    with pytest.raises(stiffarm.StiffarmError, match="body_in_base"):
        stiffarm.io.registration_from_body(take, np.eye(3))
    with pytest.raises(stiffarm.StiffarmError, match="floor_deg"):
        stiffarm.io.registration_from_body(take, floor_deg=0.0)
