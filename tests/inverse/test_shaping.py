"""Position and tip stiffness together: the achievable stiffness along a direction
at a fixed tip (`stiffness_range`) and the rings that shape it (`solve_stiffness` with a
`stiffness_goal`), checked independently of the optimiser that found them: every ring is
re-solved here with `forward`, and the range is compared with rings found by SciPy's own
bounded least squares on the position alone."""

import numpy as np
import pytest
import stiffarm

EXACT = dict(model=stiffarm.Model.exact())
BOUNDS = (0.05, 2.0)  # the paper's (Sec. V-B)
TENDON = 60.0


@pytest.fixture(scope="module")
def hardware():
    """The paper's three-segment hardware arm and a reachable tip: Table I's configuration I
    (within the bounds once its two stiffest springs are capped) at a 60 mm tendon."""
    arm = stiffarm.paper.hardware_arm()
    ring = np.minimum(stiffarm.paper.TABLE1["I"], BOUNDS[1])
    return arm, arm.forward(ring, TENDON, **EXACT).position, ring


def _rings_holding(arm, target, count, seed):
    """Rings within the bounds that hold the tip at ``target`` (exact model, 60 mm tendon),
    found by SciPy's bounded least squares on the position from random log-uniform starts,
    independently of stiffarm's solvers."""
    from scipy.optimize import least_squares

    rng = np.random.default_rng(seed)
    low, high = np.log(BOUNDS)
    rings = []
    while len(rings) < count:
        start = rng.uniform(low, high, 18)

        def residual(x):
            return arm.forward(np.exp(x).reshape(3, 6), TENDON, **EXACT).position - target

        fit = least_squares(residual, start, bounds=(low, high), xtol=1e-14, ftol=1e-14)
        if np.linalg.norm(residual(fit.x)) < 1e-6:
            rings.append(np.exp(fit.x).reshape(3, 6))
    return rings


def _along(arm, ring, u, hold):
    return float(u @ arm.tip_stiffness(ring, TENDON, **EXACT, hold=hold) @ u)


@pytest.mark.parametrize("hold", ["force", "length"])
def test_the_stiffness_along_x_at_a_fixed_tip_varies_by_a_large_factor(hardware, hold, capsys):
    arm, target, _ = hardware
    x = np.array([1.0, 0.0, 0.0])
    result = stiffarm.stiffness_range(
        arm, target, *BOUNDS, x, tendon_length=TENDON, hold=hold, seed=0
    )
    with capsys.disabled():
        print(f"\nhardware arm, tip {np.round(target, 3).tolist()} mm, hold={hold}: {result}")
    # Both rings hold the tip (re-solved here), lie within the bounds, and give the reported
    # stiffness along x.
    for ring, value in ((result.least_stiffness, result.least), (result.greatest_stiffness,
                                                                 result.greatest)):  # fmt: skip
        assert np.linalg.norm(arm.forward(ring, TENDON, **EXACT).position - target) < 0.05
        assert np.all((ring >= BOUNDS[0] * (1 - 1e-12)) & (ring <= BOUNDS[1] * (1 + 1e-12)))
        assert _along(arm, ring, x, hold) == pytest.approx(value, rel=1e-12)
    # Every ring SciPy finds holding the tip lies within the range, and the range is wider
    # than the spread of those rings and than the bounds' own ratio (which a common factor of
    # every spring gives without moving the tip).
    sampled = [_along(arm, ring, x, hold) for ring in _rings_holding(arm, target, 8, 3)]
    assert result.least <= min(sampled) * (1 + 1e-9)
    assert result.greatest >= max(sampled) * (1 - 1e-9)
    assert result.factor > BOUNDS[1] / BOUNDS[0]
    assert result.factor > 2 * max(sampled) / min(sampled)
    assert np.all(result.residual < 1e-6) and result.n_starts >= 1


def test_solve_stiffness_reaches_a_stiffness_along_one_direction(hardware):
    arm, target, _ = hardware
    u = np.array([0.0, 1.0, 0.0])
    span = stiffarm.stiffness_range(
        arm, target, *BOUNDS, u, tendon_length=TENDON, hold="force", n_starts=2, seed=0
    )
    wanted = float(np.sqrt(span.least * span.greatest))  # between the ends: reachable
    solution = stiffarm.solve_stiffness(
        arm,
        target,
        *BOUNDS,
        tendon_length=TENDON,
        stiffness_goal=(u, [wanted]),
        hold="force",
        seed=0,
    )
    assert _along(arm, solution.stiffness, u, "force") == pytest.approx(wanted, rel=1e-6)
    assert np.linalg.norm(arm.forward(solution.stiffness, TENDON, **EXACT).position - target) < 1e-6
    assert abs(solution.stiffness_residuals[0]) < 1e-6
    np.testing.assert_allclose(
        solution.tip_stiffness, arm.tip_stiffness(solution.stiffness, TENDON, **EXACT, hold="force")
    )


def test_a_reachable_matrix_goal_is_met(hardware):
    # The tip stiffness of a known ring holding the target is a goal some ring meets exactly;
    # the solve starts elsewhere and must find one (not necessarily the same ring).
    arm, target, ring = hardware
    goal = arm.tip_stiffness(ring, TENDON, **EXACT, hold="force")
    solution = stiffarm.solve_stiffness(
        arm, target, *BOUNDS, tendon_length=TENDON, stiffness_goal=goal, hold="force", seed=0
    )
    achieved = arm.tip_stiffness(solution.stiffness, TENDON, **EXACT, hold="force")
    np.testing.assert_allclose(achieved, goal, rtol=0, atol=1e-3 * np.abs(goal).max())
    assert np.abs(solution.stiffness_residuals).max() < 1e-3
    # Weights choose what matters: an unreachable goal along z weighted out leaves x met.
    directions = np.eye(3)[[0, 2]]
    values = [float(goal[0, 0]), 1e6]
    weighted = stiffarm.solve_stiffness(
        arm, target, *BOUNDS, tendon_length=TENDON, stiffness_goal=(directions, values),
        stiffness_weights=[1.0, 0.0], hold="force", seed=0,
    )  # fmt: skip
    assert abs(weighted.stiffness_residuals[0]) < 1e-6
    assert weighted.stiffness_residuals[1] < -5  # z is nowhere near 1e6 N/mm


def test_shaping_inputs_are_checked(hardware):
    arm, target, _ = hardware
    solve = lambda **kw: stiffarm.solve_stiffness(arm, target, *BOUNDS, tendon_length=TENDON, **kw)
    bad = [
        (dict(stiffness_goal=np.ones((2, 2))), "stiffness_goal", "(3, 3)"),
        (
            dict(stiffness_goal=np.array([[1.0, 2, 0], [0, 1, 0], [0, 0, 1]])),
            "stiffness_goal",
            "symmetric",
        ),
        (dict(stiffness_goal=-np.eye(3)), "stiffness_goal", "positive definite"),
        (dict(stiffness_goal=([1, 0, 0], [-1.0])), "stiffness_goal", "> 0"),
        (dict(stiffness_goal=([[0, 0, 0]], [1.0])), "stiffness_goal", "nonzero"),
        (dict(stiffness_goal=([[1, 0, 0]], [1.0, 2.0])), "stiffness_goal", "1 directions and"),
        (dict(stiffness_goal=(np.zeros((0, 3)), [])), "stiffness_goal", r"\(3,\) or \(k, 3\)"),
        (dict(stiffness_goal=np.eye(3) * 1e308), "stiffness_goal", "within 1e\\+100"),
        (dict(stiffness_goal=np.eye(3), tol=None), "tol", "one finite number"),
        (dict(stiffness_goal=np.eye(3), tol="x"), "tol", "one finite number"),
        (dict(stiffness_goal=np.eye(3), tol=True), "tol", "one finite number"),
        (dict(stiffness_goal=np.eye(3), tol=[1e-6, 1e-6]), "tol", "one finite number"),
        (dict(hold=np.array("force")), "hold", "'length', 'force'"),
        (dict(hold="winch"), "hold", "'length', 'force'"),
        (
            dict(stiffness_goal=np.eye(3), stiffness_weights=[1.0, 2.0]),
            "stiffness_weights",
            "x, y, z, xy",
        ),
        (
            dict(stiffness_goal=np.eye(3), stiffness_weights=np.zeros(6)),
            "stiffness_weights",
            "at least one",
        ),
        (dict(stiffness_weights=[1.0]), "stiffness_weights", "pass stiffness_goal"),
        (dict(stiffness_goal=np.eye(3), hold="winch"), "hold", "'length', 'force'"),
    ]
    for kwargs, argument, words in bad:
        with pytest.raises(stiffarm.StiffarmError, match=words) as error:
            solve(**kwargs)
        assert error.value.argument == argument, kwargs
    for direction in ([0, 0, 0], [1, 0], [np.nan, 0, 1]):
        with pytest.raises(stiffarm.StiffarmError, match="direction"):
            stiffarm.stiffness_range(arm, target, *BOUNDS, direction, tendon_length=TENDON, seed=0)
    with pytest.raises(stiffarm.StiffarmError, match="n_starts"):
        stiffarm.stiffness_range(
            arm, target, *BOUNDS, [1, 0, 0], tendon_length=TENDON, n_starts=0, seed=0
        )
    with pytest.raises(stiffarm.StiffarmError, match="at most 1000"):  # was a hang
        stiffarm.stiffness_range(
            arm, target, *BOUNDS, [1, 0, 0], tendon_length=TENDON, n_starts=10**9, seed=0
        )
    for bad in (True, "60", -1.0):
        with pytest.raises(stiffarm.StiffarmError) as error:
            stiffarm.stiffness_range(arm, target, *BOUNDS, [1, 0, 0], tendon_length=bad, seed=0)
        assert error.value.argument == "tendon_length"
    with pytest.raises(stiffarm.StiffarmError) as error:
        stiffarm.stiffness_range(
            arm, target, *BOUNDS, [1, 0, 0], tendon_length=TENDON, initial=np.ones(5), seed=0
        )
    assert error.value.argument == "initial"
    stiffening = stiffarm.Arm(
        3, plate_radius=63.0, spring_law=stiffarm.SpringLaw.polynomial([0.03])
    )
    with pytest.raises(stiffarm.StiffarmError, match="linear springs so far") as error:
        stiffarm.stiffness_range(
            stiffening, target, *BOUNDS, [1, 0, 0], tendon_length=TENDON, seed=0
        )
    assert error.value.argument == "spring_law"
    with pytest.raises(stiffarm.UnreachableError):
        stiffarm.stiffness_range(
            arm, [0.0, 0.0, 200.0], *BOUNDS, [1, 0, 0], tendon_length=TENDON, seed=0
        )
    one = stiffarm.paper.control_segment()
    tip = one.forward(np.ones(6) + np.eye(6)[0], 4.7, **EXACT).position
    with pytest.raises(stiffarm.NotDifferentiableError, match="rigid along a direction"):
        stiffarm.stiffness_range(one, tip, *BOUNDS, [1, 0, 0], seed=0)
    single = stiffarm.stiffness_range(
        one, tip, *BOUNDS, [1, 0, 0], hold="force", n_starts=2, seed=0
    )
    assert single.factor > 1 and single.tendon_length == pytest.approx(np.linalg.norm(tip))


def test_the_range_prints_and_tabulates(hardware):
    arm, target, _ = hardware
    result = stiffarm.stiffness_range(arm, target, *BOUNDS, [1, 1, 0], tendon_length=TENDON,
                                      hold="force", n_starts=1, seed=0)  # fmt: skip
    assert repr(result).startswith("StiffnessRange(along [0.707, 0.707, 0]:")
    assert "greatest_stiffness" in result._repr_html_() and result["factor"] == result.factor


def test_goals_and_starts_in_every_accepted_form(hardware):
    # A goal as a list pair, one initial ring as a bare array, a huge
    # direction and huge weights each failed or overflowed.
    arm, target, ring = hardware
    u = [0.0, 1.0, 0.0]
    as_tuple = stiffarm.solve_stiffness(
        arm, target, *BOUNDS, tendon_length=TENDON, stiffness_goal=(u, [0.5]), hold="force", seed=0
    )
    as_list = stiffarm.solve_stiffness(
        arm, target, *BOUNDS, tendon_length=TENDON, stiffness_goal=[u, [0.5]], hold="force", seed=0
    )
    np.testing.assert_array_equal(as_tuple.stiffness, as_list.stiffness)
    heavy = stiffarm.solve_stiffness(
        arm,
        target,
        *BOUNDS,
        tendon_length=TENDON,
        hold="force",
        stiffness_goal=(u, [0.5]),
        stiffness_weights=[1e308],
        seed=0,
    )
    np.testing.assert_array_equal(heavy.stiffness, as_tuple.stiffness)  # only ratios matter
    one = stiffarm.stiffness_range(arm, target, *BOUNDS, [1e200, 1e200, 0.0],
                                   tendon_length=TENDON, hold="force", n_starts=0,
                                   initial=ring, seed=0)  # fmt: skip
    np.testing.assert_allclose(one.direction, [2**-0.5, 2**-0.5, 0.0], rtol=1e-15)
    assert one.n_starts == 1
    both = stiffarm.stiffness_range(arm, target, *BOUNDS, [1.0, 1.0, 0.0],
                                    tendon_length=TENDON, hold="force", n_starts=0,
                                    initial=[ring, one.greatest_stiffness], seed=0)  # fmt: skip
    assert both.greatest >= one.greatest * (1 - 1e-9)


@pytest.mark.parametrize(
    "goal",
    [([1.0, 0.0, 0.0], [1e6]), np.eye(3) * 1e-300],
    ids=["far too stiff", "far too soft"],
)
def test_a_goal_the_bounds_cannot_meet_is_no_success(hardware, goal):
    # Goals the whole range along x cannot reach (its least and greatest are 0.3 and 624
    # N/mm with the length held): the ring found is the closest, with success False and the
    # residuals saying by how much; these once came back success=True.
    arm, tip, _ = hardware
    solution = stiffarm.solve_stiffness(
        arm, tip, *BOUNDS, tendon_length=TENDON, stiffness_goal=goal, seed=0
    )
    assert not solution.success
    assert np.max(np.abs(solution.stiffness_residuals)) > 1.0
    assert "the goal is not met" in solution.message
    assert np.linalg.norm(arm.forward(solution.stiffness, TENDON, **EXACT).position - tip) < 1e-6


def test_a_goal_within_the_range_is_met(hardware):
    arm, tip, ring = hardware
    along_x = float(arm.tip_stiffness(ring, TENDON, **EXACT)[0, 0])  # u^T K u, u = x
    solution = stiffarm.solve_stiffness(
        arm, tip, *BOUNDS, tendon_length=TENDON, stiffness_goal=([1, 0, 0], [0.8 * along_x]), seed=0
    )
    assert solution.success and abs(solution.stiffness_residuals[0]) <= 0.01
