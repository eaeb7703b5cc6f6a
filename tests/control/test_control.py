"""The stiffness controller (Sec. IV) and the paper's control experiments (Sec. V-B, Fig. 5).

The paper's simulated segment: R = 8 mm, l0 = 10 mm, N_v = 6 (plates of the spring radius).
Our bounds: 0.05 <= k <= 2.0 N/mm (they hold Fig. 5's initial values 0.1 and 0.9).
"""

import time

import numpy as np
import pytest
import stiffarm
from stiffarm import paper

K_MIN, K_MAX = 0.05, 2.0
FIG5_GOAL = np.array([0.9, 0.3, 4.5])
FIG5_INITIAL = {"case 1": np.array([0.9, 0.1, 0.9, 0.1, 0.9, 0.1]), "case 2": np.full(6, 0.5)}


@pytest.fixture(scope="module")
def segment():
    return stiffarm.Arm(n_segments=1, n_springs=6, rest_length=10.0, spring_radius=8.0)


def _random_reachable_goal(arm, rng):
    """The tip of a random ring within the bounds at a random compression: reachable."""
    ring = rng.uniform(K_MIN, K_MAX, 6)
    return arm.forward(ring, rng.uniform(4.0, 9.5), model=stiffarm.Model.paper()).position


def _ring_spread(stiffness):
    return stiffness.std(axis=-1) / stiffness.mean(axis=-1)


@pytest.fixture(scope="module")
def forty_trials(segment):
    """Sec. V-B: 40 trials from random stiffness to random reachable goals (qp, gain 1)."""
    rng = np.random.default_rng(40)
    ctrl = stiffarm.StiffnessController(
        segment, K_MIN, K_MAX, method="qp", model=stiffarm.Model.paper()
    )
    return [
        stiffarm.simulate(ctrl, rng.uniform(K_MIN, K_MAX, 6), _random_reachable_goal(segment, rng))
        for _ in range(40)
    ]


def test_forty_random_trials_all_converge(forty_trials):
    assert all(run.success for run in forty_trials), [run.status for run in forty_trials]
    for run in forty_trials:
        assert run.error[-1] < 0.05
        assert np.linalg.norm(run.position[-1] - run.target) < 0.05
        assert run.time == run.t[-1]


def test_twenty_trials_to_the_fig5_goal(segment):
    rng = np.random.default_rng(20)
    ctrl = stiffarm.StiffnessController(
        segment, K_MIN, K_MAX, method="qp", model=stiffarm.Model.paper()
    )
    runs = [stiffarm.simulate(ctrl, rng.uniform(K_MIN, K_MAX, 6), FIG5_GOAL) for _ in range(20)]
    assert all(run.success for run in runs)
    # One segment runs at the tendon |p_des| (Sec. IV).
    assert all(np.allclose(run.tendon_length, np.linalg.norm(FIG5_GOAL)) for run in runs)


@pytest.mark.parametrize("method", ["qp", "pinv", "lyapunov"])
@pytest.mark.parametrize("case", sorted(FIG5_INITIAL))
def test_fig5_initialisations_converge(segment, method, case):
    ctrl = stiffarm.StiffnessController(
        segment, K_MIN, K_MAX, method=method, model=stiffarm.Model.paper()
    )
    run = stiffarm.simulate(ctrl, FIG5_INITIAL[case], FIG5_GOAL)
    assert run.success and run.error[-1] < 0.05


def test_uniformity_makes_fig5_end_alike_and_pass_near_uniform(segment):
    """Fig. 5's observations need the uniformity penalty.

    Similarity metric: the largest difference between the two final rings, each divided by its
    mean (dimensionless). Near-uniform: the ring's spread std/mean.
    """

    def runs(uniformity):
        ctrl = stiffarm.StiffnessController(
            segment, K_MIN, K_MAX, uniformity=uniformity, model=stiffarm.Model.paper()
        )
        return [stiffarm.simulate(ctrl, FIG5_INITIAL[c], FIG5_GOAL) for c in sorted(FIG5_INITIAL)]

    def final_difference(pair):
        a, b = (run.stiffness[-1, 0] / run.stiffness[-1, 0].mean() for run in pair)
        return np.abs(a - b).max()

    plain, penalised = runs(0.0), runs(3.0)
    assert all(run.success for run in plain + penalised)
    # The plain controller ends at clearly different rings; with the penalty they agree.
    assert final_difference(plain) > 0.5
    assert final_difference(penalised) < 0.05
    # Case 1 starts with spread 0.8; with the penalty it passes close to uniform on the way.
    case1_plain, case1 = plain[0], penalised[0]
    assert _ring_spread(case1.stiffness[0, 0]) == pytest.approx(0.8)
    assert _ring_spread(case1.stiffness[:, 0]).min() < 0.25
    assert _ring_spread(case1_plain.stiffness[:, 0]).min() > 0.5


def test_lyapunov_function_decreases_while_no_bound_is_active(forty_trials):
    decreasing_steps = 0
    for run in forty_trials:
        v = run.lyapunov
        free = ~run.bound_active[:-1]
        change = np.diff(v)
        assert np.all(change[free] < 0), np.max(change[free])
        decreasing_steps += int(free.sum())
    assert decreasing_steps > 1000


def test_lyapunov_method_never_increases_v_under_active_bounds(segment):
    """Tight bounds and a rate limit keep bounds active; V (Eq. 22) still never increases
    (Eq. 31), up to the O(dt^2) of the step."""
    rng = np.random.default_rng(31)
    ctrl = stiffarm.StiffnessController(
        segment, 0.3, 1.2, method="lyapunov", rate_limit=0.05, model=stiffarm.Model.paper()
    )
    active = 0
    for _ in range(10):
        # Reachable within these tighter bounds: the tip of a ring drawn within them.
        goal = segment.forward(
            rng.uniform(0.3, 1.2, 6), rng.uniform(5.0, 9.0), model=stiffarm.Model.paper()
        ).position
        run = stiffarm.simulate(ctrl, rng.uniform(0.3, 1.2, 6), goal, dt=0.01, t_max=300.0)
        v = run.lyapunov
        dt = 0.01
        assert np.all(np.diff(v) <= 10 * dt**2 * v[:-1] + 1e-14)
        active += int(run.bound_active.sum())
    assert active > 100  # the bounds really were active


@pytest.mark.parametrize("method", ["qp", "pinv", "lyapunov"])
def test_bounds_and_rate_limits_hold_at_every_step(segment, method):
    rng = np.random.default_rng(7)
    rate_limit, dt = 0.3, 0.02
    ctrl = stiffarm.StiffnessController(
        segment, 0.2, 1.5, method=method, rate_limit=rate_limit, model=stiffarm.Model.paper()
    )
    for _ in range(5):
        goal = segment.forward(
            rng.uniform(0.2, 1.5, 6), rng.uniform(5.0, 9.0), model=stiffarm.Model.paper()
        ).position
        run = stiffarm.simulate(ctrl, rng.uniform(0.2, 1.5, 6), goal, dt=dt, t_max=200.0)
        assert run.stiffness.min() >= 0.2 and run.stiffness.max() <= 1.5
        rates = np.diff(run.stiffness, axis=0) / dt
        assert np.abs(rates).max() <= rate_limit * (1 + 1e-9)


def test_rate_matches_eq27_away_from_bounds(segment):
    stiffness = np.array([0.8, 0.6, 0.7, 0.9, 1.0, 0.75])
    target = np.array([0.3, -0.2, 7.0])
    pose = segment.forward(stiffness, np.linalg.norm(target), model=stiffarm.Model.paper())
    m = segment.control_matrix(stiffness, np.linalg.norm(target), model=stiffarm.Model.paper())[0]
    wanted = 0.7 * (pose.position[:2] - target[:2])
    for method, rel in [("pinv", 1e-12), ("qp", 1e-4), ("lyapunov", 1e-4)]:
        ctrl = stiffarm.StiffnessController(
            segment, K_MIN, K_MAX, method=method, gain=0.7, model=stiffarm.Model.paper()
        )
        kdot = ctrl.rate(stiffness, target, dt=1e-3)
        assert kdot.shape == (1, 6)
        np.testing.assert_allclose(m @ kdot[0], wanted, rtol=rel, atol=rel * np.abs(wanted).max())
    # The pseudo-inverse is the minimum-norm solution: orthogonal to M's null space.
    ctrl = stiffarm.StiffnessController(
        segment, K_MIN, K_MAX, method="pinv", gain=0.7, model=stiffarm.Model.paper()
    )
    kdot = ctrl.rate(stiffness, target, dt=1e-3)[0]
    null = np.linalg.svd(m)[2][2:]
    assert np.abs(null @ kdot).max() < 1e-12 * np.abs(kdot).max()


def test_unreachable_targets_are_reported_without_hanging(segment):
    ctrl = stiffarm.StiffnessController(segment, K_MIN, K_MAX, model=stiffarm.Model.paper())
    beyond_plates = stiffarm.simulate(ctrl, np.full(6, 0.5), [4.0, 0.0, 3.0])
    assert beyond_plates.status == "unreachable" and "collision" in beyond_plates.message
    assert not beyond_plates.success and np.isnan(beyond_plates.time)
    tight = stiffarm.StiffnessController(segment, 0.9, 1.1, model=stiffarm.Model.paper())
    out_of_reach = stiffarm.simulate(tight, np.full(6, 1.0), [1.0, 0.0, 6.0])
    assert out_of_reach.status == "unreachable" and "k_min, k_max" in out_of_reach.message
    at_rest = stiffarm.simulate(ctrl, np.full(6, 0.5), [0.5, 0.0, 10.0])
    assert at_rest.status == "unreachable"
    with pytest.raises(ValueError, match="no authority"):
        ctrl.rate(np.full(6, 0.5), [0.0, 0.0, 10.0])


def test_multi_segment_control_reaches_random_targets():
    """Beyond the paper: a 3-segment arm (Table I geometry) driven by the whole-arm Jacobian,
    tendon moving within (40, 93) mm. Convergence is local, but since the smooth law
    (damped, rate-limited, bounds and plate limits approached) every one of these converges."""
    arm = stiffarm.Arm(3, 6, rest_length=31.0, spring_radius=25.0, plate_radius=63.0)
    rng = np.random.default_rng(3)
    results = {}
    for method in ("qp", "pinv"):
        ctrl = stiffarm.StiffnessController(
            arm, 0.3, 3.0, method=method, tendon_limits=(40, 93), model=stiffarm.Model.paper()
        )
        converged = 0
        for _ in range(15):
            tendon = rng.uniform(45.0, 85.0)
            goal = arm.forward(
                rng.uniform(0.3, 3.0, (3, 6)), tendon, model=stiffarm.Model.paper()
            ).position
            run = stiffarm.simulate(
                ctrl,
                rng.uniform(0.3, 3.0, (3, 6)),
                goal,
                t_max=200.0,
                tendon_length=rng.uniform(45.0, 85.0),
            )
            assert run.stiffness.min() >= 0.3 and run.stiffness.max() <= 3.0
            assert run.tendon_length.min() >= 40.0 - 1e-9 and run.tendon_length.max() <= 93.0
            converged += run.success
        results[method] = converged
    assert results == {"qp": 15, "pinv": 15}, results


def test_controller_bad_input(segment):
    with pytest.raises(ValueError, match="k_max at segment 1, spring 1.*>= k_min"):
        stiffarm.StiffnessController(segment, 1.0, 0.5, model=stiffarm.Model.paper())
    with pytest.raises(ValueError, match=r"k_min.*within \[1e-100, 1e100\] N/mm"):
        stiffarm.StiffnessController(segment, 0.0, 0.5, model=stiffarm.Model.paper())
    with pytest.raises(ValueError, match="k_min: expected a scalar or an array broadcastable"):
        stiffarm.StiffnessController(segment, [0.1, 0.2], 0.5, model=stiffarm.Model.paper())
    with pytest.raises(ValueError, match="method: got 'lsqlin'"):
        stiffarm.StiffnessController(
            segment, 0.1, 1.0, method="lsqlin", model=stiffarm.Model.paper()
        )
    with pytest.raises(ValueError, match="gain"):
        stiffarm.StiffnessController(segment, 0.1, 1.0, gain=-1.0, model=stiffarm.Model.paper())
    with pytest.raises(ValueError, match="rate_limit"):
        stiffarm.StiffnessController(
            segment, 0.1, 1.0, rate_limit=0.0, model=stiffarm.Model.paper()
        )
    with pytest.raises(ValueError, match="uniformity"):
        stiffarm.StiffnessController(
            segment, 0.1, 1.0, uniformity=np.nan, model=stiffarm.Model.paper()
        )
    with pytest.raises(ValueError, match="tendon_limits"):
        stiffarm.StiffnessController(
            segment, 0.1, 1.0, tendon_limits=(5, 10), model=stiffarm.Model.paper()
        )
    ctrl = stiffarm.StiffnessController(segment, 0.1, 1.0, model=stiffarm.Model.paper())
    with pytest.raises(
        ValueError, match=r"initial_stiffness at segment 1, spring 3.*\[k_min, k_max\]"
    ):
        stiffarm.simulate(ctrl, [0.5, 0.5, 1.5, 0.5, 0.5, 0.5], FIG5_GOAL)
    with pytest.raises(ValueError, match="dt"):
        stiffarm.simulate(ctrl, np.full(6, 0.5), FIG5_GOAL, dt=0.0)
    with pytest.raises(ValueError, match="dt"):
        ctrl.rate(np.full(6, 0.5), FIG5_GOAL, dt=-1.0)
    with pytest.raises(ValueError, match="t_max"):
        stiffarm.simulate(ctrl, np.full(6, 0.5), FIG5_GOAL, t_max=np.inf)
    with pytest.raises(ValueError, match="target: expected a position of shape"):
        stiffarm.simulate(ctrl, np.full(6, 0.5), [1.0, 2.0])
    with pytest.raises(ValueError, match="target at z.*> 0 mm"):
        stiffarm.simulate(ctrl, np.full(6, 0.5), [0.1, 0.0, -4.0])
    with pytest.raises(ValueError, match="target at x"):
        ctrl.rate(np.full(6, 0.5), [np.nan, 0.0, 4.0])
    with pytest.raises(ValueError, match="stiffness: expected shape"):
        ctrl.rate(np.full(5, 0.5), FIG5_GOAL)


def test_controller_pickles(segment):
    import pickle

    ctrl = stiffarm.StiffnessController(
        segment, 0.1, 1.0, method="pinv", uniformity=2.0, model=stiffarm.Model.paper()
    )
    again = pickle.loads(pickle.dumps(ctrl))
    np.testing.assert_array_equal(
        again.rate(np.full(6, 0.5), FIG5_GOAL), ctrl.rate(np.full(6, 0.5), FIG5_GOAL)
    )


def test_one_segment_control_with_a_thick_top_plate():
    # The target is the plate's outer face: the controller runs at the chord's
    # length and brings the face there.
    arm = stiffarm.Arm(1, 6, 10.0, 8.0, 8.0, plate_thickness=2.0)
    goal_ring = np.array([0.9, 0.5, 0.3, 0.4, 0.6, 0.8])
    target = arm.forward(goal_ring, 5.0, model=stiffarm.Model.paper()).position
    run = stiffarm.simulate(
        stiffarm.StiffnessController(arm, 0.05, 2.0, model=stiffarm.Model.paper()),
        np.full(6, 0.5),
        target,
    )
    assert run.success
    assert (
        np.linalg.norm(
            arm.forward(run.stiffness[-1], 5.0, model=stiffarm.Model.paper()).position - target
        )
        < 0.05
    )


def test_a_straight_start_of_several_segments_is_controllable():
    arm = paper.hardware_arm()
    for method in ("qp", "pinv"):
        ctrl = stiffarm.StiffnessController(
            arm, 0.5, 2.5, method=method, model=stiffarm.Model.paper()
        )
        goal = arm.forward(
            np.array([[1.6] + [1.5] * 5, [1.5] * 6, [1.5] * 6]), 60.0, model=stiffarm.Model.paper()
        ).position
        run = stiffarm.simulate(ctrl, np.full((3, 6), 1.5), goal, tendon_length=60.0)
        assert run.status != "unreachable", run.message
        assert run.success


def test_a_target_at_the_rest_pose_is_already_reached():
    ctrl = stiffarm.StiffnessController(
        paper.control_segment(), 0.05, 2.0, model=stiffarm.Model.paper()
    )
    run = stiffarm.simulate(ctrl, np.full(6, 0.5), [0.0, 0.0, 10.0])
    assert run.success and run.time == 0.0


def test_a_step_into_stiffness_without_a_pose_ends_with_a_status():
    # A several-segment run whose stiffness left Eq. 18's domain raised
    # TendonTooShortError mid-run and lost the whole trajectory.
    arm = paper.hardware_arm()
    k0 = np.array(
        [
            [1.81, 1.89, 0.91, 1.27, 0.85, 1.31],
            [0.87, 0.97, 1.81, 0.69, 1.36, 0.44],
            [1.72, 1.64, 0.71, 1.79, 0.40, 0.87],
        ]
    )
    kg = np.array(
        [
            [0.93, 1.60, 0.50, 0.15, 0.84, 0.44],
            [0.23, 1.18, 0.63, 1.36, 0.44, 1.89],
            [0.76, 0.26, 1.28, 1.86, 0.91, 1.91],
        ]
    )
    goal = arm.forward(kg, 18.8, model=stiffarm.Model.paper()).position
    ctrl = stiffarm.StiffnessController(arm, 0.05, 2.0, method="pinv", model=stiffarm.Model.paper())
    run = stiffarm.simulate(ctrl, k0, goal, tendon_length=18.8, t_max=30)
    assert run.status in ("converged", "no_pose", "stalled", "time_limit")
    if run.status == "no_pose":
        assert "tendon_length" in run.message and len(run.t) >= 1


def test_a_start_outside_the_tendon_limits_is_refused():
    arm = paper.hardware_arm()
    ctrl = stiffarm.StiffnessController(
        arm, 0.3, 3.0, tendon_limits=(40.0, 80.0), model=stiffarm.Model.paper()
    )
    with pytest.raises(stiffarm.StiffarmError, match="tendon_limits"):
        stiffarm.simulate(ctrl, np.ones((3, 6)), [5.0, 0.0, 50.0], tendon_length=30.0)


# A target `forward` itself put on the plate limit from in-bound stiffness is held
# there by that very stiffness, so it is reachable. Before a rounding slack in the limit test
# (Eq. 3), 81 of 261 such targets were called "unreachable" over a 1-ulp difference.
def test_targets_forward_put_on_the_plate_limit_are_reached(segment):
    ctrl = stiffarm.StiffnessController(segment, K_MIN, K_MAX, model=stiffarm.Model.paper())
    rng = np.random.default_rng(15)
    on_limit = []
    while len(on_limit) < 40:
        pose = segment.forward(
            rng.uniform(K_MIN, K_MAX, 6), rng.uniform(1.0, 4.0), model=stiffarm.Model.paper()
        )
        if pose.at_limit.all():
            on_limit.append(pose.position)
    for target in on_limit:
        run = stiffarm.simulate(ctrl, np.full(6, 0.5), target)
        assert run.success, (target, run.status, run.message)


# On several segments "lyapunov" was silently the plain QP; its guarantee (Eq. 31)
# rests on one segment's V (Eq. 22), so it is refused there rather than promised.
def test_lyapunov_is_refused_on_several_segments():
    with pytest.raises(stiffarm.InvalidOptionError, match="'lyapunov' needs one segment") as info:
        stiffarm.StiffnessController(
            paper.hardware_arm(), 0.3, 3.0, method="lyapunov", model=stiffarm.Model.paper()
        )
    assert info.value.argument == "method"
    for method in ("qp", "pinv"):
        stiffarm.StiffnessController(
            paper.hardware_arm(), 0.3, 3.0, method=method, model=stiffarm.Model.paper()
        )


def _long_run_args():
    """A run of some 25,000 three-segment steps to a target out of reach (it stalls): far
    longer than 50 ms of computation."""
    arm = paper.hardware_arm()
    ctrl = stiffarm.StiffnessController(arm, 0.3, 3.0, model=stiffarm.Model.paper())
    return ctrl, np.full((3, 6), 1.5), [40.0, 0.0, 10.0]


# Long runs can be watched and stopped.
def test_a_callback_sees_the_state_at_a_bounded_rate_and_can_stop_the_run():
    ctrl, start, target = _long_run_args()
    seen = []
    started = time.perf_counter()
    run = stiffarm.simulate(
        ctrl, start, target, tendon_length=55.0, t_max=600.0, dt=1e-3, callback=seen.append
    )
    elapsed = time.perf_counter() - started
    assert seen, "a run of this length is watched at least once"
    assert len(seen) <= elapsed / 0.05 + 1  # at most every 50 ms of computation
    assert run.status == "stalled"  # None (a false return) never stops it
    for state in seen:  # each shown state is a recorded step
        row = int(np.searchsorted(run.t, state["t"]))
        assert run.t[row] == state["t"]
        np.testing.assert_array_equal(run.stiffness[row], state["stiffness"])
        np.testing.assert_array_equal(run.position[row], state["position"])
        assert run.error[row] == state["error"] and run.tendon_length[row] == state["tendon_length"]
    stopped_at = []

    def stop(state):
        stopped_at.append(state["t"])
        return True

    run = stiffarm.simulate(
        ctrl, start, target, tendon_length=55.0, t_max=600.0, dt=1e-3, callback=stop
    )
    assert run.status == "stopped" and "callback" in run.message and not run.success
    assert len(stopped_at) == 1 and run.t[-1] == stopped_at[0]


def test_a_callback_that_raises_or_is_not_callable():
    ctrl, start, target = _long_run_args()

    def broken(state):
        raise ZeroDivisionError("from the callback")

    with pytest.raises(ZeroDivisionError, match="from the callback"):
        stiffarm.simulate(
            ctrl, start, target, tendon_length=55.0, t_max=600.0, dt=1e-3, callback=broken
        )
    with pytest.raises(stiffarm.StiffarmError, match="callback") as info:
        stiffarm.simulate(ctrl, start, target, tendon_length=55.0, callback=3)
    assert info.value.argument == "callback"


# A long run's memory is bounded; what it keeps is the run's own steps.
def test_max_records_bounds_the_trajectory_to_a_strided_subset(segment):
    ctrl = stiffarm.StiffnessController(segment, K_MIN, K_MAX, model=stiffarm.Model.paper())
    start = FIG5_INITIAL["case 1"]
    full = stiffarm.simulate(ctrl, start, FIG5_GOAL, dt=0.001)
    kept = stiffarm.simulate(ctrl, start, FIG5_GOAL, dt=0.001, max_records=50)
    assert full.success and kept.success and kept.time == full.time
    assert len(full.t) > 50 >= len(kept.t)
    rows = np.searchsorted(full.t, kept.t)
    np.testing.assert_array_equal(full.t[rows], kept.t)
    np.testing.assert_array_equal(full.stiffness[rows], kept.stiffness)
    np.testing.assert_array_equal(full.error[rows], kept.error)
    assert kept.t[0] == 0.0 and kept.t[-1] == full.t[-1]
    for bad in (1, 0, -5, 2.5, True, None):
        with pytest.raises(stiffarm.StiffarmError, match="max_records") as info:
            stiffarm.simulate(ctrl, start, FIG5_GOAL, max_records=bad)
        assert info.value.argument == "max_records"


# Measured feedback. The paper's segment as the model; the plant's spring radius and
# rest length are off by 5%, and the tip is measured with 0.1 mm noise per coordinate.
def test_measured_feedback_absorbs_a_five_percent_model_error(segment):
    plant = stiffarm.Arm(n_segments=1, n_springs=6, rest_length=9.5, spring_radius=8.4)
    ctrl = stiffarm.StiffnessController(segment, K_MIN, K_MAX, model=stiffarm.Model.paper())
    rng = np.random.default_rng(7)
    open_loop_errors = []
    for trial in range(20):
        goal = segment.forward(
            rng.uniform(K_MIN, K_MAX, 6), rng.uniform(4.0, 9.0), model=stiffarm.Model.paper()
        ).position
        start = rng.uniform(K_MIN, K_MAX, 6)
        closed = stiffarm.simulate(
            ctrl, start, goal, plant=plant, measurement_noise=0.1, seed=trial, tol=0.1, t_max=60
        )
        # Converged means the plant's true tip (not the noisy reading) came within 0.1 mm.
        assert closed.success, (trial, closed.status, closed.message)
        true_tip = plant.forward(
            closed.stiffness[-1], np.linalg.norm(goal), model=stiffarm.Model.paper()
        ).position
        assert np.linalg.norm(true_tip - goal) == pytest.approx(closed.error[-1], abs=1e-9)
        # The open model loop: converge on the model, then look at where the plant is.
        model_only = stiffarm.simulate(ctrl, start, goal)
        assert model_only.success
        on_plant = plant.forward(
            model_only.stiffness[-1], np.linalg.norm(goal), model=stiffarm.Model.paper()
        ).position
        open_loop_errors.append(np.linalg.norm(on_plant - goal))
    # Measured on this machine: 15 of 20 open-loop runs leave the plant beyond 0.1 mm (up to
    # 0.31 mm), the closed loop none.
    assert np.sum(np.array(open_loop_errors) > 0.1) >= 10


def test_measured_feedback_inputs(segment):
    ctrl = stiffarm.StiffnessController(segment, K_MIN, K_MAX, model=stiffarm.Model.paper())
    stiffness = FIG5_INITIAL["case 1"]
    model_tip = segment.forward(
        stiffness, np.linalg.norm(FIG5_GOAL), model=stiffarm.Model.paper()
    ).position
    plain = ctrl.rate(stiffness, FIG5_GOAL)
    # The model's own tip as the measurement is the model loop.
    np.testing.assert_allclose(ctrl.rate(stiffness, FIG5_GOAL, measured_position=model_tip), plain)
    # A reading already at the target asks for no change (the residual of Eq. 21 is zero).
    at_goal = ctrl.rate(stiffness, FIG5_GOAL, measured_position=FIG5_GOAL)
    assert np.abs(at_goal).max() < 1e-9 * np.abs(plain).max()
    for bad in ([np.nan, 0.0, 4.0], [1.0, 2.0], "x"):
        with pytest.raises(stiffarm.StiffarmError, match="measured_position"):
            ctrl.rate(stiffness, FIG5_GOAL, measured_position=bad)
    # Noise is reproducible by seed; a plant must have the model's shape.
    runs = [
        stiffarm.simulate(ctrl, stiffness, FIG5_GOAL, measurement_noise=0.1, seed=3, tol=0.1)
        for _ in range(2)
    ]
    np.testing.assert_array_equal(runs[0].stiffness, runs[1].stiffness)
    # What is recorded is the true tip, not the noisy reading the controller was fed.
    true_tips = segment.forward(
        runs[0].stiffness, np.linalg.norm(FIG5_GOAL), model=stiffarm.Model.paper()
    ).position
    np.testing.assert_allclose(runs[0].position, true_tips, atol=1e-9)
    np.testing.assert_allclose(
        runs[0].error, np.linalg.norm(true_tips - FIG5_GOAL, axis=-1), atol=1e-9
    )
    assert runs[0].success and runs[0].error[-1] < 0.1
    for bad in (-0.1, np.nan, 1e308, None, [0.1, 0.2]):
        with pytest.raises(stiffarm.StiffarmError, match="measurement_noise"):
            stiffarm.simulate(ctrl, stiffness, FIG5_GOAL, measurement_noise=bad)
    with pytest.raises(stiffarm.StiffarmError, match="plant") as info:
        stiffarm.simulate(ctrl, stiffness, FIG5_GOAL, plant=stiffarm.Arm(1, 5, 10.0, 8.0))
    assert info.value.argument == "plant"


# The uniformity drift used to fight the tracking (pinv with uniformity 3 failed 10
# of 60 trials, 27 at 30: Eq. 20's componentwise clipping let the drift out of M's null
# space). Now it moves only within the null space and only with the room the tracking leaves.
@pytest.mark.parametrize("method", ["qp", "pinv"])
@pytest.mark.parametrize("uniformity", [0.0, 3.0, 30.0])
def test_sixty_random_trials_converge_with_and_without_uniformity(segment, method, uniformity):
    rng = np.random.default_rng(60)
    ctrl = stiffarm.StiffnessController(
        segment, K_MIN, K_MAX, method=method, uniformity=uniformity, model=stiffarm.Model.paper()
    )
    failed = []
    for trial in range(60):
        goal = _random_reachable_goal(segment, rng)
        run = stiffarm.simulate(ctrl, rng.uniform(K_MIN, K_MAX, 6), goal)
        if not run.success:
            failed.append((trial, run.status, run.error[-1]))
        if len(run.t) > 1:
            assert np.abs(np.diff(run.stiffness, axis=0)).max() <= ctrl.rate_limit * 0.01 * (
                1 + 1e-9
            )
    assert not failed


# How far can model error go on the paper's segment? Measured on this machine with
# 0.1 mm noise: the loop reached every target the plant can hold and the model does not refuse,
# with rest length and spring radius both off by 5% to 90% (plant shorter and wider) or by 5%
# to 50% (plant longer and narrower). What fails first is the model's reachability check (a
# target beyond the model's rest length is "unreachable" to it), never the loop.
@pytest.mark.parametrize("error", [0.3, 0.9, -0.5])
def test_measured_feedback_survives_large_model_error_on_the_paper_segment(segment, error):
    plant = stiffarm.Arm(1, 6, rest_length=10.0 * (1 - error), spring_radius=8.0 * (1 + error))
    ctrl = stiffarm.StiffnessController(segment, K_MIN, K_MAX, model=stiffarm.Model.paper())
    rng = np.random.default_rng(7)
    statuses = []
    for trial in range(20):
        # Targets the plant itself holds with in-bound stiffness, shorter than both rest lengths.
        length = rng.uniform(0.4, 0.9) * 10.0 * min(1.0, 1.0 - error)
        goal = plant.forward(
            rng.uniform(K_MIN, K_MAX, 6), length, model=stiffarm.Model.paper()
        ).position
        run = stiffarm.simulate(
            ctrl,
            rng.uniform(K_MIN, K_MAX, 6),
            goal,
            plant=plant,
            measurement_noise=0.1,
            seed=trial,
            tol=0.1,
            t_max=60,
        )
        statuses.append(run.status)
        if run.status == "unreachable":
            # Refused by the model before any step (no ring of the model holds it).
            assert len(run.t) == 1, run.message
    # Never stalled or timed out: every target the model accepts is reached. (Measured: 20,
    # 20 and 3 of 20 accepted and reached at errors 0.3, 0.9 and -0.5; a half-radius plant
    # bends beyond what the model's bounds and plates allow.)
    assert set(statuses) <= {"converged", "unreachable"}, statuses
    assert statuses.count("converged") >= 3, statuses


def test_the_controller_keeps_copies_of_what_it_is_given():
    # It kept views: changing the caller's bounds after construction changed c.k_min while the
    # core kept the old ones, and copy/pickle rebuilt a different controller.
    import copy
    import pickle

    arm = paper.hardware_arm()
    low, directions, values = np.full((3, 6), 0.3), np.array([[1.0, 0.0, 0.0]]), np.array([0.5])
    ctrl = stiffarm.StiffnessController(arm, low, 3.0, stiffness_goal=(directions, values))
    low[:] = 1.0
    directions[:] = [0.0, 1.0, 0.0]
    values[:] = 9.0
    for kept in (ctrl, copy.deepcopy(ctrl), pickle.loads(pickle.dumps(ctrl))):
        np.testing.assert_array_equal(kept.k_min, 0.3)
        np.testing.assert_array_equal(kept.stiffness_goal[0], [[1.0, 0.0, 0.0]])
        np.testing.assert_array_equal(kept.stiffness_goal[1], [0.5])
        assert not kept.k_min.flags.writeable and not kept.stiffness_goal[0].flags.writeable


@pytest.mark.parametrize(
    "options, argument",
    [
        (dict(stiffness_gain=np.nan), "stiffness_gain"),
        (dict(stiffness_gain="1"), "stiffness_gain"),
        (dict(shaping_tol=-1.0), "shaping_tol"),
        (dict(shaping_tol=None), "shaping_tol"),
        (dict(method=None), "method"),
        (dict(method="lsqlin"), "method"),
        (dict(model=3), "model"),
        (dict(model="paper"), "model"),
    ],
)
def test_every_option_is_checked_without_a_stiffness_goal(options, argument):
    with pytest.raises(stiffarm.StiffarmError) as info:
        stiffarm.StiffnessController(paper.hardware_arm(), 0.05, 2.0, **options)
    assert info.value.argument == argument


def test_a_target_at_the_base_is_named(segment):
    ctrl = stiffarm.StiffnessController(segment, K_MIN, K_MAX, model=stiffarm.Model.paper())
    for call in (
        lambda: ctrl.rate(np.full(6, 0.5), [0.0, 0.0, 0.0]),
        lambda: stiffarm.simulate(ctrl, np.full(6, 0.5), [0.0, 0.0, 0.0]),
    ):
        with pytest.raises(stiffarm.StiffarmError) as info:
            call()
        assert info.value.argument == "target", str(info.value)


def test_a_nonlinear_plant_under_the_paper_model_names_the_plant(segment):
    law_arm = stiffarm.Arm(1, 6, 10.0, 8.0, spring_law=stiffarm.SpringLaw.polynomial([0.01]))
    ctrl = stiffarm.StiffnessController(segment, K_MIN, K_MAX, model=stiffarm.Model.paper())
    with pytest.raises(stiffarm.StiffarmError) as info:
        stiffarm.simulate(ctrl, np.full(6, 0.5), FIG5_GOAL, plant=law_arm)
    assert info.value.argument == "plant" and "model=Model.exact()" in str(info.value)


def test_a_vanishing_dt_is_said_in_e_notation(segment):
    ctrl = stiffarm.StiffnessController(segment, K_MIN, K_MAX, model=stiffarm.Model.paper())
    # The caller passed dt, so dt is named (it blamed t_max, printing 1e-300 with 300 zeros).
    with pytest.raises(stiffarm.StiffarmError, match=r"dt: got 1e-300, allowed: at least") as info:
        stiffarm.simulate(ctrl, np.full(6, 0.5), FIG5_GOAL, dt=1e-300)
    assert info.value.argument == "dt" and "0000000000" not in str(info.value)


def test_a_long_run_names_t_max_when_dt_is_the_default(segment):
    # The caller changed t_max only: t_max is named (dt, never passed, was blamed).
    ctrl = stiffarm.StiffnessController(segment, K_MIN, K_MAX, model=stiffarm.Model.paper())
    with pytest.raises(stiffarm.StiffarmError) as info:
        stiffarm.simulate(ctrl, np.full(6, 0.5), FIG5_GOAL, t_max=1e300)
    assert info.value.argument == "t_max"


@pytest.mark.parametrize("seed", [2**64, 10**400, -1])
def test_seeds_beyond_64_bits_are_refused(segment, seed):
    # They wrapped: seed=2**64 ran exactly as seed=0.
    ctrl = stiffarm.StiffnessController(segment, K_MIN, K_MAX, model=stiffarm.Model.paper())
    with pytest.raises(stiffarm.StiffarmError) as info:
        stiffarm.simulate(ctrl, np.full(6, 0.5), FIG5_GOAL, measurement_noise=0.01, seed=seed)
    assert info.value.argument == "seed"


@pytest.mark.parametrize("tendon", [np.nan, np.inf, 0.0, -1.0])
def test_a_one_segment_tendon_length_is_checked(segment, tendon):
    # It was accepted and ignored (one segment runs at |target|).
    ctrl = stiffarm.StiffnessController(segment, K_MIN, K_MAX, model=stiffarm.Model.paper())
    for call in (
        lambda: ctrl.rate(np.full(6, 0.5), FIG5_GOAL, tendon_length=tendon),
        lambda: stiffarm.simulate(ctrl, np.full(6, 0.5), FIG5_GOAL, tendon_length=tendon),
    ):
        with pytest.raises(stiffarm.StiffarmError) as info:
            call()
        assert info.value.argument == "tendon_length"
