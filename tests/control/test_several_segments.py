"""The several-segment controller: a continuous-time law on the paper's three-segment
hardware arm (Table I geometry, bounds 0.3-3 N/mm).

Before: the step matched the tip velocity exactly with a tiny regulariser, so in weak
directions it asked for huge rates and every spring jumped between 0.3 and 3.0 N/mm from one
10 ms step to the next; with dt = 0.001 the same run never converged. Now: damped least
squares, a rate limit by default, bounds and plate limits approached within a fixed horizon.
"""

import numpy as np
import pytest
import stiffarm
from stiffarm import paper

K_LOW, K_HIGH = 0.3, 3.0
# The issue's target: the tip of one bent ring repeated on every segment, at 55 mm.
EXAMPLE_RING = np.array([[0.5, 0.6, 1.5, 2.5, 2.0, 1.0]] * 3)
TENDON_LIMITS = (40.0, 80.0)


@pytest.fixture(scope="module")
def arm():
    return paper.hardware_arm()


def _max_step(run):
    """Largest change of any spring from one recorded step to the next, N/mm."""
    return np.abs(np.diff(run.stiffness, axis=0)).max()


def _runs_at_two_steps(ctrl, initial, target, tendon):
    return [
        stiffarm.simulate(ctrl, initial, target, dt=dt, t_max=200.0, tendon_length=tendon)
        for dt in (0.01, 0.001)
    ]


def _check_smooth_and_dt_independent(ctrl, runs):
    coarse, fine = runs
    assert coarse.success and fine.success, (coarse.message, fine.message)
    for run, dt in zip(runs, (0.01, 0.001)):
        # Every step keeps within what the rate limit allows in dt.
        assert _max_step(run) <= ctrl.rate_limit * dt * (1 + 1e-9)
        assert run.stiffness.min() >= K_LOW and run.stiffness.max() <= K_HIGH
        if ctrl.tendon_limits is not None:
            steps = np.abs(np.diff(run.tendon_length))
            assert steps.max() <= ctrl.tendon_rate_limit * dt * (1 + 1e-9)
    # The same law at two steps: the same result, to discretisation error.
    assert abs(coarse.time - fine.time) <= 0.05 * fine.time, (coarse.time, fine.time)
    assert abs(coarse.error[-1] - fine.error[-1]) <= 0.05 * fine.error[-1]
    return coarse.time


def test_the_default_rate_limit_is_the_widest_range_per_second(arm):
    ctrl = stiffarm.StiffnessController(arm, K_LOW, K_HIGH, model=stiffarm.Model.paper())
    assert ctrl.rate_limit == pytest.approx(K_HIGH - K_LOW)  # 2.7 N/mm crossed in 1 s
    assert ctrl.damping == 0.02
    assert ctrl.tendon_rate_limit is None  # a fixed tendon
    free = stiffarm.StiffnessController(
        arm, K_LOW, K_HIGH, tendon_limits=TENDON_LIMITS, model=stiffarm.Model.paper()
    )
    assert free.tendon_rate_limit == pytest.approx(40.0)  # its range per second
    per_spring = np.full((3, 6), K_HIGH)
    per_spring[1, 2] = 5.0
    assert stiffarm.StiffnessController(
        arm, K_LOW, per_spring, model=stiffarm.Model.paper()
    ).rate_limit == pytest.approx(4.7)
    unlimited = stiffarm.StiffnessController(
        arm, K_LOW, K_HIGH, rate_limit=None, model=stiffarm.Model.paper()
    )
    assert unlimited.rate_limit is None
    # One segment: the paper's law, undamped (Eq. 27 exactly), but rate-limited as well.
    one = stiffarm.StiffnessController(
        paper.control_segment(), 0.05, 2.0, model=stiffarm.Model.paper()
    )
    assert one.damping == 0.0 and one.rate_limit == pytest.approx(1.95)


def test_rate_limit_and_damping_are_validated(arm):
    with pytest.raises(stiffarm.InvalidOptionError, match="rate_limit.*'auto'") as info:
        stiffarm.StiffnessController(
            arm, K_LOW, K_HIGH, rate_limit="fast", model=stiffarm.Model.paper()
        )
    assert info.value.argument == "rate_limit"
    for bad in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="rate_limit"):
            stiffarm.StiffnessController(
                arm, K_LOW, K_HIGH, rate_limit=bad, model=stiffarm.Model.paper()
            )
    for bad in (-0.1, np.nan, np.inf, 1e300):
        with pytest.raises(ValueError, match="damping"):
            stiffarm.StiffnessController(
                arm, K_LOW, K_HIGH, damping=bad, model=stiffarm.Model.paper()
            )


# Found by probing: the active-set solver took its tolerance from the box, so a rate limit of
# 1e300 N/mm/s (a box of 1e300) made every step "zero" and the run stalled at its start.
@pytest.mark.parametrize("rate_limit", [1e300, None])
def test_an_enormous_rate_limit_acts_as_none(arm, rate_limit):
    target = arm.forward(EXAMPLE_RING, 55.0, model=stiffarm.Model.paper()).position
    ctrl = stiffarm.StiffnessController(
        arm, K_LOW, K_HIGH, rate_limit=rate_limit, model=stiffarm.Model.paper()
    )
    run = stiffarm.simulate(ctrl, np.full((3, 6), 1.5), target, tendon_length=55.0, t_max=20.0)
    assert run.success, (run.status, run.message)


def test_the_issue_example_is_smooth_and_the_same_at_dt_0_01_and_0_001(arm):
    target = arm.forward(EXAMPLE_RING, 55.0, model=stiffarm.Model.paper()).position
    # A non-uniform start, as a fit would give, clipped to 0.3-2.9 as in the issue.
    initial = np.clip(np.random.default_rng(0).uniform(0.3, 2.9, (3, 6)), 0.3, 2.9)
    ctrl = stiffarm.StiffnessController(arm, K_LOW, K_HIGH, model=stiffarm.Model.paper())
    runs = _runs_at_two_steps(ctrl, initial, target, 55.0)
    time = _check_smooth_and_dt_independent(ctrl, runs)
    assert time < 30.0  # it was 94.8 s of bang-bang, or never at dt = 0.001


@pytest.mark.parametrize("tendon", ["fixed", "free"])
def test_twenty_random_starts_converge_to_the_issue_target(arm, tendon):
    """The issue's target needs every segment near its plate limit (its ring bends each
    segment onto it), the hardest of these cases."""
    target = arm.forward(EXAMPLE_RING, 55.0, model=stiffarm.Model.paper()).position
    limits = TENDON_LIMITS if tendon == "free" else None
    ctrl = stiffarm.StiffnessController(
        arm, K_LOW, K_HIGH, tendon_limits=limits, model=stiffarm.Model.paper()
    )
    rng = np.random.default_rng(15)
    times = []
    for _ in range(20):
        initial = rng.uniform(K_LOW, K_HIGH, (3, 6))
        start = 60.0 if tendon == "free" else 55.0
        runs = _runs_at_two_steps(ctrl, initial, target, start)
        times.append(_check_smooth_and_dt_independent(ctrl, runs))
    assert max(times) < 40.0


@pytest.mark.parametrize("tendon", ["fixed", "free"])
def test_twenty_random_starts_reach_random_targets_forward_produced(arm, tendon):
    """Every target `forward` produced from in-bound stiffness is reached."""
    limits = TENDON_LIMITS if tendon == "free" else None
    ctrl = stiffarm.StiffnessController(
        arm, K_LOW, K_HIGH, tendon_limits=limits, model=stiffarm.Model.paper()
    )
    rng = np.random.default_rng(20)
    for _ in range(20):
        length = rng.uniform(45.0, 70.0)
        target = arm.forward(
            rng.uniform(K_LOW, K_HIGH, (3, 6)), length, model=stiffarm.Model.paper()
        ).position
        initial = rng.uniform(K_LOW, K_HIGH, (3, 6))
        start = 60.0 if tendon == "free" else length
        _check_smooth_and_dt_independent(ctrl, _runs_at_two_steps(ctrl, initial, target, start))


def test_a_target_beyond_the_arm_span_is_unreachable_at_once(arm):
    ctrl = stiffarm.StiffnessController(arm, K_LOW, K_HIGH, model=stiffarm.Model.paper())
    # 58.5 mm from the base: no chain of chords summing to the 55 mm tendon gets there.
    run = stiffarm.simulate(ctrl, np.full((3, 6), 1.5), [20.0, 0.0, 55.0], tendon_length=55.0)
    assert run.status == "unreachable" and len(run.t) == 1
    assert "58.5235 mm from the base, 3.5235 mm beyond" in run.message
    free = stiffarm.StiffnessController(
        arm, K_LOW, K_HIGH, tendon_limits=TENDON_LIMITS, model=stiffarm.Model.paper()
    )
    run = stiffarm.simulate(free, np.full((3, 6), 1.5), [0.0, 0.0, 85.0], tendon_length=60.0)
    assert run.status == "unreachable" and "80 mm" in run.message
    # A straight arm at the full span is on it, not beyond (rounding).
    straight = arm.forward(np.full((3, 6), 1.5), 55.0, model=stiffarm.Model.paper()).position
    assert stiffarm.simulate(ctrl, np.full((3, 6), 1.5), straight, tendon_length=55.0).success


def test_an_unreachable_target_within_the_span_stalls_within_a_tenth_of_t_max(arm):
    # 41 mm from the base (within the 55 mm span) but 76 degrees off the axis: each segment
    # may tilt its plate by at most 2 asin(d / (2 R_o)) <= 2 asin(31 / 126) = 28 degrees
    # (Eq. 3), and the chords' heights then add up to far more than 10 mm.
    ctrl = stiffarm.StiffnessController(arm, K_LOW, K_HIGH, model=stiffarm.Model.paper())
    t_max, dt = 600.0, 0.01
    run = stiffarm.simulate(
        ctrl, np.full((3, 6), 1.5), [40.0, 0.0, 10.0], tendon_length=55.0, t_max=t_max, dt=dt
    )
    assert run.status == "stalled" and "0.1 t_max" in run.message
    assert run.error.min() > 10.0
    best = int(np.argmin(run.error))
    assert run.t[-1] - run.t[best] <= 0.1 * t_max + 2 * dt
    assert run.t[-1] < 0.2 * t_max


def test_uniformity_stays_in_the_tracking_null_space_on_three_segments(arm):
    """`qp` with uniformity=2 settled 0.8 mm from the target, the drift fighting the
    tracking. Kept in the null space of the Jacobian, it converges and evens the rings."""
    target = arm.forward(EXAMPLE_RING, 55.0, model=stiffarm.Model.paper()).position
    initial = np.random.default_rng(2).uniform(K_LOW, K_HIGH, (3, 6))
    spreads = {}
    for uniformity in (0.0, 2.0):
        ctrl = stiffarm.StiffnessController(
            arm, K_LOW, K_HIGH, uniformity=uniformity, model=stiffarm.Model.paper()
        )
        run = stiffarm.simulate(ctrl, initial, target, tendon_length=55.0, t_max=200.0)
        assert run.success, (uniformity, run.status, run.message)
        final = run.stiffness[-1]
        spreads[uniformity] = (final.std(axis=1) / final.mean(axis=1)).mean()
    assert spreads[2.0] < spreads[0.0]


def test_the_drift_does_not_change_the_predicted_tip_velocity(arm):
    # Away from every bound, the uniformity drift only moves within J's null space.
    stiffness = np.random.default_rng(4).uniform(1.0, 2.0, (3, 6))
    target = arm.forward(stiffness, 55.0, model=stiffarm.Model.paper()).position + np.array(
        [0.5, -0.3, 0.1]
    )
    jac = arm.jacobian(stiffness, 55.0, model=stiffarm.Model.paper()).position_by_stiffness.reshape(
        3, -1
    )
    rates = {}
    for uniformity in (0.0, 1.0):
        ctrl = stiffarm.StiffnessController(
            arm, 0.05, 5.0, uniformity=uniformity, model=stiffarm.Model.paper()
        )
        rates[uniformity] = ctrl.rate(stiffness, target, dt=1e-3, tendon_length=55.0).ravel()
    assert np.abs(rates[1.0] - rates[0.0]).max() > 0.1  # the drift is there
    velocity = {u: jac @ r for u, r in rates.items()}
    np.testing.assert_allclose(
        velocity[1.0], velocity[0.0], atol=1e-6 * np.abs(velocity[0.0]).max()
    )


def test_measured_feedback_absorbs_a_five_percent_model_error_on_three_segments(arm):
    """The plant's spring radius and rest length 5% off the model's, 0.1 mm noise. Measured on
    this machine: the closed loop reaches 20 of 20 targets within 0.1 mm; the model's own
    solution leaves the plant 1.2 mm off (median, up to 2.4 mm)."""
    plant = stiffarm.Arm(
        3, 6, rest_length=31.0 * 0.95, spring_radius=25.0 * 1.05, plate_radius=63.0
    )
    ctrl = stiffarm.StiffnessController(arm, K_LOW, K_HIGH, model=stiffarm.Model.paper())
    rng = np.random.default_rng(3)
    open_loop = []
    for trial in range(20):
        length = rng.uniform(45.0, 70.0)
        goal = plant.forward(
            rng.uniform(K_LOW, K_HIGH, (3, 6)), length, model=stiffarm.Model.paper()
        ).position
        start = rng.uniform(K_LOW, K_HIGH, (3, 6))
        closed = stiffarm.simulate(
            ctrl,
            start,
            goal,
            tendon_length=length,
            plant=plant,
            measurement_noise=0.1,
            seed=trial,
            tol=0.1,
            t_max=100.0,
        )
        assert closed.success, (trial, closed.status, closed.message)
        model = stiffarm.simulate(ctrl, start, goal, tendon_length=length, t_max=100.0)
        assert model.success
        open_loop.append(
            np.linalg.norm(
                plant.forward(model.stiffness[-1], length, model=stiffarm.Model.paper()).position
                - goal
            )
        )
    assert np.median(open_loop) > 0.5 and min(open_loop) > 0.1


def test_a_tendon_driven_slack_ends_with_a_status_and_the_span_stops_at_the_rest_lengths(arm):
    # The span is the rest lengths' sum (93 mm) when the tendon limit is longer: 96 mm is out.
    free = stiffarm.StiffnessController(
        arm, K_LOW, K_HIGH, tendon_limits=(40.0, 100.0), model=stiffarm.Model.paper()
    )
    run = stiffarm.simulate(free, np.full((3, 6), 1.5), [0.0, 0.0, 96.0], tendon_length=60.0)
    assert run.status == "unreachable" and "beyond the 93.0000 mm" in run.message
    # A target just short of it is reached without the tendon going slack (it used to raise
    # "no authority" mid-run and lose the trajectory).
    run = stiffarm.simulate(free, np.full((3, 6), 1.5), [0.0, 0.0, 92.0], tendon_length=60.0)
    assert run.success, (run.status, run.message)
    assert run.tendon_length.max() < 93.0


@pytest.mark.parametrize("limits", [None, (30.0, 80.0)])
def test_short_tendon_targets_are_reached_without_leaving_eq18(arm, limits):
    """Short tendons: the stiffness must keep Eq. 18's shortest tendon below the tendon, which
    the controller now keeps as a margin (it used to end `no_pose`, 1 in 50 runs)."""
    ctrl = stiffarm.StiffnessController(
        arm, K_LOW, K_HIGH, tendon_limits=limits, model=stiffarm.Model.paper()
    )
    rng = np.random.default_rng(5)
    runs = 0
    while runs < 30:
        length = rng.uniform(30.0 if limits else 35.0, 50.0)
        ring, start = rng.uniform(K_LOW, K_HIGH, (3, 6)), rng.uniform(K_LOW, K_HIGH, (3, 6))
        try:  # both must have a pose at this tendon
            target = arm.forward(ring, length, model=stiffarm.Model.paper()).position
            arm.forward(start, length, model=stiffarm.Model.paper())
        except stiffarm.TendonTooShortError:
            continue
        run = stiffarm.simulate(ctrl, start, target, tendon_length=length, t_max=200.0)
        assert run.success, (length, run.status, run.message)
        runs += 1


def test_pinv_on_three_segments_reaches_the_issue_target(arm):
    # Clipping and the plate-limit barrier left pinv's step ~1e-5 N/mm/s: it stalled at 26 mm.
    target = arm.forward(EXAMPLE_RING, 55.0, model=stiffarm.Model.paper()).position
    initial = np.clip(np.random.default_rng(0).uniform(0.3, 2.9, (3, 6)), 0.3, 2.9)
    ctrl = stiffarm.StiffnessController(
        arm, K_LOW, K_HIGH, method="pinv", model=stiffarm.Model.paper()
    )
    for start in (initial, np.full((3, 6), 1.5)):
        run = stiffarm.simulate(ctrl, start, target, tendon_length=55.0, t_max=200.0)
        assert run.success, (run.status, run.message)


def test_a_wide_tendon_range_does_not_damp_the_springs(arm):
    # The tendon column, scaled by its range, used to set the damping: (35, 5000) mm never
    # converged, (35, 500) took ~100 s. The damping is now the springs' own.
    target = arm.forward(EXAMPLE_RING, 55.0, model=stiffarm.Model.paper()).position
    rng = np.random.default_rng(1)
    starts = [rng.uniform(K_LOW, K_HIGH, (3, 6)) for _ in range(3)]
    times = {}
    for limits in ((40.0, 80.0), (35.0, 500.0)):
        ctrl = stiffarm.StiffnessController(
            arm, K_LOW, K_HIGH, tendon_limits=limits, model=stiffarm.Model.paper()
        )
        runs = [stiffarm.simulate(ctrl, s, target, tendon_length=55.0, t_max=200.0) for s in starts]
        assert all(run.success for run in runs)
        times[limits] = max(run.time for run in runs)
    assert times[(35.0, 500.0)] < 1.5 * times[(40.0, 80.0)]


def test_a_fast_uniformity_does_not_stall_the_tracking(arm):
    # uniformity = 300 at dt = 0.01 stalled 13 of 15 runs: each step of null-space drift moves
    # the tip by O(dt^2 |drift|^2). The drift rate is now capped at 0.1 / dt.
    ctrl = stiffarm.StiffnessController(
        arm, K_LOW, K_HIGH, uniformity=300.0, model=stiffarm.Model.paper()
    )
    rng = np.random.default_rng(9)
    for _ in range(8):
        length = rng.uniform(45.0, 70.0)
        target = arm.forward(
            rng.uniform(K_LOW, K_HIGH, (3, 6)), length, model=stiffarm.Model.paper()
        ).position
        run = stiffarm.simulate(
            ctrl, rng.uniform(K_LOW, K_HIGH, (3, 6)), target, tendon_length=length, t_max=200.0
        )
        assert run.success, (run.status, run.message)


def test_action_gives_the_tendon_rate_and_inputs_are_named(arm):
    free = stiffarm.StiffnessController(
        arm, K_LOW, K_HIGH, tendon_limits=TENDON_LIMITS, model=stiffarm.Model.paper()
    )
    action = free.action(np.full((3, 6), 1.5), [5.0, 0.0, 50.0], tendon_length=55.0)
    assert isinstance(action, stiffarm.ControlAction)
    assert action.stiffness_rate.shape == (3, 6) and action.tendon_rate < 0.0  # shorten to 50
    np.testing.assert_array_equal(
        action.stiffness_rate, free.rate(np.full((3, 6), 1.5), [5.0, 0.0, 50.0], tendon_length=55.0)
    )
    for bad in (
        dict(gain=None),
        dict(uniformity=None),
        dict(rate_limit=True),
        dict(damping=[1.0, 2.0]),
        dict(tendon_limits=(None, 80.0)),
        dict(tendon_limits=5.0),
    ):
        (name,) = bad
        with pytest.raises(stiffarm.StiffarmError, match=name) as info:
            stiffarm.StiffnessController(arm, K_LOW, K_HIGH, **bad)
        assert info.value.argument == name
    ctrl = stiffarm.StiffnessController(arm, K_LOW, K_HIGH, model=stiffarm.Model.paper())
    for name in ("dt", "t_max", "tol"):
        with pytest.raises(stiffarm.StiffarmError, match=name):
            stiffarm.simulate(ctrl, np.full((3, 6), 1.5), [5.0, 0.0, 50.0], **{name: None})
