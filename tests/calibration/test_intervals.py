"""Calibration intervals beyond the linearised ones: the named quantities' gradients, the
profile-likelihood interval (its definition checked by an independent constrained
minimisation with SciPy, and against the linearised interval where the cost is nearly
quadratic), the parametric bootstrap, and what ``summary`` says of the linearised errors.
The profile's ends in a curved valley are checked the same way; the coverage study over
noise realisations of that valley is ``benches/calibration_intervals.py``."""

import warnings

import numpy as np
import pytest
import stiffarm
from experiment import Truth, bent_truth, observe, sweep
from scipy.optimize import minimize
from scipy.stats import chi2
from stiffarm.calibration._intervals import WIDER
from stiffarm.calibration._quantities import quantities_at

SIGMA = {"position": 0.5, "orientation": np.deg2rad(0.5)}


def _ring(arm, level, bending):
    e = np.stack([np.cos(arm.spring_angles[0]), np.sin(arm.spring_angles[0])], axis=-1)
    return level * (1 + e @ np.asarray(bending))[None, :]


@pytest.fixture(scope="module")
def loaded():
    """A nearly quadratic design: one segment swept to its plate limit, under known tip
    loads (which reveal every harmonic of the ring), positions and orientations measured
    through a free registration."""
    arm = stiffarm.Arm(1, 6, rest_length=31.0, spring_radius=25.0, plate_radius=63.0)
    truth = Truth(arm=arm, stiffness=_ring(arm, 1.2, [0.3, -0.2]), marker=np.zeros(3))
    readings = np.tile(sweep(cycles=1, shortest=12.0, longest=31.0, points=30), 2)
    loads = np.zeros((readings.size, 3))
    loads[: readings.size // 2] = [1.0, 0.0, 0.0]
    loads[readings.size // 2 :] = [0.0, 0.0, -1.0]
    data = observe(truth, readings, np.random.default_rng(7), tip_force=loads)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = stiffarm.calibrate(
            arm, data, 0.05, 5.0, free=("stiffness", "registration"), sigma=SIGMA, seed=7,
            n_starts=4,
        )  # fmt: skip
    return fit


def test_the_named_quantities_gradients_match_finite_differences(loaded):
    problem, theta = loaded._problem, loaded._theta
    quantities = quantities_at(problem, theta)
    assert {"bending_vector[0].x", "A[0].xy", "b[0].y", "axial_stiffness[0]"} <= {
        q.name for q in quantities
    }
    scale = problem.vector("scale")
    for column in range(theta.size):
        step = 1e-6 * scale[column]
        plus, minus = theta.copy(), theta.copy()
        plus[column] += step
        minus[column] -= step
        high, low = quantities_at(problem, plus), quantities_at(problem, minus)
        for q, h, lo in zip(quantities, high, low):
            difference = (h.value - lo.value) / (2 * step)
            assert abs(q.gradient[column] - difference) <= 1e-6 * (1 + abs(difference)), (
                q.name,
                column,
            )


def test_profile_ends_are_where_the_constrained_cost_crosses_chi2(loaded):
    # An independent check of the definition: SciPy's SLSQP minimises the whitened cost with
    # g(theta) = c held, at each end the profile found; 2 delta cost must be chi2_1(0.95).
    name = "bending_vector[0].x"
    interval = loaded.interval(name)
    assert interval.status == "closed" and interval.success
    for end in (interval.lower, interval.upper):
        rise = _constrained_rise(loaded, name, end)
        assert abs(rise - chi2.ppf(0.95, 1)) < 0.1 * chi2.ppf(0.95, 1), (end, rise)


@pytest.fixture(scope="module")
def valley():
    """A curved valley: three segments, one sweep off the plate limits, no loads, the
    registration free (the coverage study's scenario, one realisation), where the profile of
    ``bending_vector[0].y`` is about 1.5x the linearised interval on a side and springs sit
    on their bounds."""
    truth = bent_truth(marker=np.zeros(3))
    data = observe(truth, sweep(cycles=1, shortest=45.0, longest=92.0), np.random.default_rng(0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return stiffarm.calibrate(
            truth.arm, data, 0.2, 4.0, free=("stiffness", "registration"), sigma=SIGMA, seed=0
        )


def _constrained_rise(fit, name, value):
    """``2 (min {cost : g = value} - min cost)`` by SciPy's SLSQP from the fit and from the
    linear predictor's start (the lower of the two), on the whitened residuals."""
    problem, theta = fit._problem, fit._theta

    def cost(x):
        r, j = problem.linearise(x)
        return 0.5 * float(r @ r), j.T @ r

    def g(x):
        return next(q for q in quantities_at(problem, x) if q.name == name)

    scale = problem.vector("scale")
    bounds = list(zip(problem.vector("lower") / scale, problem.vector("upper") / scale))
    objective = dict(fun=lambda y: cost(y * scale)[0], jac=lambda y: cost(y * scale)[1] * scale)
    options = dict(ftol=1e-14, maxiter=1000)
    best = minimize(x0=theta / scale, bounds=bounds, method="SLSQP", options=options, **objective)
    floor = min(best.fun, cost(theta)[0])
    quantity = g(theta)
    shift = fit.cov @ quantity.gradient / (quantity.gradient @ fit.cov @ quantity.gradient)
    rises = []
    for start in (theta, theta + (value - quantity.value) * shift):
        found = minimize(
            x0=np.clip(start, problem.vector("lower"), problem.vector("upper")) / scale,
            bounds=bounds, method="SLSQP", options=options,
            constraints=[dict(type="eq", fun=lambda y: (g(y * scale).value - value) * 100,
                              jac=lambda y: g(y * scale).gradient * scale * 100)],
            **objective,
        )  # fmt: skip
        if found.success and abs(g(found.x * scale).value - value) < 1e-6:
            rises.append(2 * (found.fun - floor))
    assert rises, "SLSQP met the constraint from neither start"
    return min(rises)


def test_profile_ends_in_a_curved_valley_meet_chi2_by_an_independent_minimisation(valley):
    # The constrained refits used to stop short of the constrained minimum here (the ends too
    # near, 2 delta cost there 0.2-3 by SLSQP where it should be 3.84); each end must now be
    # where an independent constrained minimisation's 2 delta cost is chi2_1(0.95).
    name = "bending_vector[0].y"
    interval = valley.interval(name)
    assert interval.status == "closed" and interval.success, interval.message
    assert interval.widening > 1.2  # the valley is curved: the linearised interval is off
    target = chi2.ppf(0.95, 1)
    for end in (interval.lower, interval.upper):
        rise = _constrained_rise(valley, name, end)
        assert abs(rise - target) < 0.03 * target, (end, rise)


def test_a_profile_point_still_falling_after_its_refits_is_reported(loaded, monkeypatch):
    from stiffarm.calibration import _profile

    # A threshold below any cost change: no refit counts as settled.
    monkeypatch.setattr(_profile, "_SETTLED", -1.0)
    interval = loaded.interval("bending_vector[0].x")
    assert interval.status == "unconverged" and not interval.success
    assert "still lowering its cost" in interval.message


def test_a_profile_about_a_fit_that_stopped_short_is_about_the_refitted_optimum(loaded):
    from stiffarm.calibration._profile import profile_interval

    # The fit moved one standard error along the quantity's predictor (2 delta cost about 1):
    # the profile refits the optimum and is about it: the same interval as from the optimum
    # itself (to the ends' 1% tolerance), reported as recentred with both values.
    name = "bending_vector[0].x"
    problem, theta, cov = loaded._problem, loaded._theta, loaded.cov
    fitted = next(q for q in quantities_at(problem, theta) if q.name == name)
    stderr = np.sqrt(fitted.gradient @ cov @ fitted.gradient)
    moved = np.clip(
        theta + cov @ fitted.gradient / stderr, problem.vector("lower"), problem.vector("upper")
    )
    stopped = next(q for q in quantities_at(problem, moved) if q.name == name).value
    limit = chi2.ppf(0.95, 1)
    about = profile_interval(problem, theta, cov, name, 0.95, loaded._options, limit)
    interval = profile_interval(problem, moved, cov, name, 0.95, loaded._options, limit)
    assert about.status == "closed"
    assert interval.status == "recentred" and interval.success, interval.message
    assert "stopped short of the optimum" in interval.message
    assert f"not the fit's {stopped:.6g}" in interval.message
    assert abs(stopped - fitted.value) > 0.5 * stderr
    assert abs(interval.value - fitted.value) < 0.05 * stderr
    half = about.upper - about.lower
    assert abs(interval.lower - about.lower) < 0.03 * half
    assert abs(interval.upper - about.upper) < 0.03 * half
    # The linearised interval is the optimum's own, not the moved point's.
    assert interval.linearised == pytest.approx(about.linearised, rel=1e-3)


def test_profile_points_of_one_distance_and_cost_are_told_apart():
    from stiffarm.calibration._profile import _Point

    # Two fits can reach one value at one cost from different parameters; the bracket's
    # point is then found in the list by identity (comparing parameter arrays raised).
    one, two = (_Point(1.0, 1.0, np.array([0.0, k]), 1.5, True) for k in (1.0, 2.0))
    assert [one, two].index(two) == 1 and one != two


def _determined(fit):
    """The stiffness combinations the data fix to 10% of their value (a poorly determined one,
    the axial stiffness here at 180%, reaches the stiffness bounds within its interval)."""
    return [
        c.name
        for c in fit.identifiable
        if not c.name.startswith(("registration", "stiffness")) and c.stderr < 0.1 * abs(c.value)
    ]


def test_profile_and_linearised_intervals_agree_where_the_cost_is_nearly_quadratic(loaded):
    names = _determined(loaded)
    assert {"bending_vector[0].x", "bending_vector[0].y"} <= set(names)
    for name in names:
        interval = loaded.interval(name)
        assert interval.success, interval
        below = (interval.value - interval.lower) / (interval.value - interval.linearised[0])
        above = (interval.upper - interval.value) / (interval.linearised[1] - interval.value)
        assert 0.8 <= below <= 1.2 and 0.8 <= above <= 1.2, (name, below, above)
        assert interval.trusted
    text = loaded.summary()
    assert "the linearised standard errors hold" in text and "not to be trusted" not in text


@pytest.fixture(scope="module")
def loaded_three():
    """A nearly quadratic three-segment design: the paper's hardware arm swept to its plate
    limits (28 -> 92 mm, 25 readings) under each of four known 3 N tip loads (+-x, +-y), 100
    poses, positions and orientations at 0.2 mm / 0.2 deg through a free registration. At
    0.5 mm / 0.5 deg (or 1.5 N) the same arm's cost is still a curved valley along the top
    segment's axial stiffness (its profile 1.4-1.9x the linearised interval on one side over
    seeds, no pose changing its plate contact there): see the documentation's table."""
    truth = bent_truth(marker=np.zeros(3))
    one = sweep(cycles=1, shortest=28.0, longest=92.0, points=25)
    directions = [[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]]
    loads = np.concatenate([np.tile(3.0 * np.array(d), (one.size, 1)) for d in directions])
    readings = np.tile(one, len(directions))
    rng = np.random.default_rng(5)
    data = observe(truth, readings, rng, position_mm=0.2, orientation_deg=0.2, tip_force=loads)
    sigma = {"position": 0.2, "orientation": np.deg2rad(0.2)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return stiffarm.calibrate(
            truth.arm, data, 0.2, 4.0, free=("stiffness", "registration"), sigma=sigma, seed=5
        )


def test_three_segment_profile_and_linearised_intervals_agree_within_20_percent(loaded_three):
    # Every segment's bending vector and axial stiffness: each side's half-width within 20%
    # of the linearised one (0.8-1.25), both ends closed, and the summary trusts the errors.
    assert loaded_three.at_bound == []
    names = [f"bending_vector[{i}].{a}" for i in range(3) for a in "xy"]
    names += [f"axial_stiffness[{i}]" for i in range(3)]
    ratios = {}
    for name in names:
        interval = loaded_three.interval(name)
        assert interval.status == "closed", interval
        below = (interval.value - interval.lower) / (interval.value - interval.linearised[0])
        above = (interval.upper - interval.value) / (interval.linearised[1] - interval.value)
        ratios[name] = (below, above)
    assert all(0.8 <= r <= 1.25 for pair in ratios.values() for r in pair), ratios
    text = loaded_three.summary()
    assert "the linearised standard errors hold" in text and "not to be trusted" not in text
    # The end farthest from its linearised one is where an independent constrained
    # minimisation's 2 delta cost is chi2_1(0.95).
    name, pair = max(ratios.items(), key=lambda item: max(abs(np.log(r)) for r in item[1]))
    interval = loaded_three.interval(name)
    end = interval.lower if abs(np.log(pair[0])) > abs(np.log(pair[1])) else interval.upper
    rise = _constrained_rise(loaded_three, name, end)
    assert abs(rise - chi2.ppf(0.95, 1)) < 0.05 * chi2.ppf(0.95, 1), (name, end, rise)


def test_the_bootstrap_is_the_same_in_threads_and_its_intervals_are_its_percentiles(loaded):
    one = loaded.bootstrap(6, seed=3, workers=1)
    two = loaded.bootstrap(6, seed=3, workers=2)
    name = "bending_vector[0].x"
    assert np.array_equal(one.samples[name], two.samples[name])
    assert one.status == "thin_tails" and not one.success  # 6 refits leave no tail
    ends = np.quantile(one.samples[name], [0.025, 0.975])
    assert (one.intervals[name].lower, one.intervals[name].upper) == pytest.approx(ends)
    assert one.intervals[name].method == "bootstrap"
    # The refits scatter as the noise does: a different seed gives other values.
    other = loaded.bootstrap(6, seed=4, workers=1)
    assert not np.array_equal(one.samples[name], other.samples[name])


def test_the_bootstrap_spread_matches_the_linearised_error_where_the_cost_is_quadratic(loaded):
    result = loaded.bootstrap(60, seed=11, workers=2)
    assert result.n_failed == 0
    ratios = []
    for name in _determined(loaded):
        spread = np.std(result.samples[name], ddof=1)
        ratios.append(spread / loaded.uncertainty.combination(name).stderr)
    # 60 refits: a standard deviation's relative error is about 1 / sqrt(2 * 59) = 9%;
    # 0.7-1.3 is over three of them.
    assert np.all((np.array(ratios) > 0.7) & (np.array(ratios) < 1.3)), ratios


def test_summary_flags_exactly_the_intervals_wider_than_the_factor(loaded):
    interval = loaded.interval("b[0].x")
    fake = type(interval)(**{**{k: interval[k] for k in interval.keys()}, "widening": 2.0,
                             "trusted": False, "name": "b[0].y"})  # fmt: skip
    loaded._intervals["b[0].y", "profile"] = fake
    try:
        flagged = [line for line in loaded.summary().splitlines() if "not to be trusted" in line]
        assert len(flagged) == 1 and f"over {WIDER:g}x as wide" in flagged[0]
        named = flagged[0].split("trusted for ")[1].split(":")[0].split(", ")
        doubtful = {i.name for i in loaded._intervals.values() if i.widening > WIDER}
        assert "b[0].y" in named and set(named) == doubtful
    finally:
        del loaded._intervals["b[0].y", "profile"]
