"""Bad input raises a ValueError naming the argument, the batch index and the allowed range."""

import numpy as np
import pytest
import stiffarm
from stiffarm import paper
from stiffarm.paper import TABLE1


def _batch(k=TABLE1["I"], n=4):
    return np.stack([k] * n).copy()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -0.5, 0.0])
def test_bad_stiffness_value_names_batch_index_segment_and_spring(table1_arm, bad):
    stiffness = _batch()
    stiffness[2, 1, 4] = bad
    with pytest.raises(ValueError) as info:
        table1_arm.forward(stiffness, 50.0, model=stiffarm.Model.paper())
    message = str(info.value)
    assert message.startswith("stiffness at batch index (2,), segment 2, spring 5")
    assert "within [1e-100, 1e100] N/mm" in message


def test_all_zero_ring(table1_arm):
    stiffness = TABLE1["I"].copy()
    stiffness[0] = 0.0
    with pytest.raises(ValueError, match="stiffness at segment 1, spring 1"):
        table1_arm.forward(stiffness, 50.0, model=stiffarm.Model.paper())


def test_first_offending_index_of_two_batch_axes(table1_arm):
    stiffness = np.broadcast_to(TABLE1["I"], (3, 5, 3, 6)).copy()
    stiffness[2, 3, 0, 0] = -1
    stiffness[1, 4, 2, 5] = np.nan
    with pytest.raises(ValueError, match=r"batch index \(1, 4\), segment 3, spring 6"):
        table1_arm.forward(stiffness, 50.0, model=stiffarm.Model.paper())


@pytest.mark.parametrize("tendon", [np.nan, np.inf, -3.0, 0.0])
def test_bad_tendon_length(table1_arm, tendon):
    lengths = np.array([60.0, 50.0, tendon])
    with pytest.raises(ValueError, match=r"tendon_length at batch index \(2,\).*> 0 mm"):
        table1_arm.forward(TABLE1["I"], lengths, model=stiffarm.Model.paper())


def test_too_short_tendon_names_the_shortest_admissible_length(table1_arm):
    k_eq = TABLE1["II"].sum(axis=1)
    minimum = 93.0 - np.min(31.0 * k_eq) * np.sum(1.0 / k_eq)  # Eq. 18 with d_i -> 0
    table1_arm.forward(
        TABLE1["II"], minimum + 1e-6, model=stiffarm.Model.paper()
    )  # just admissible
    with pytest.raises(ValueError) as info:
        table1_arm.forward(TABLE1["II"], [50.0, minimum - 0.1], model=stiffarm.Model.paper())
    message = str(info.value)
    assert "batch index (1,)" in message and "Eq. 18" in message
    stated = float(message.split("tendon_length > ")[1].split(" mm")[0])
    assert stated == pytest.approx(minimum, rel=1e-12)


@pytest.mark.parametrize(
    "kwargs, argument",
    [
        (dict(n_springs=2), "n_springs"),
        (dict(n_springs=-1), "n_springs"),
        (dict(n_segments=0), "n_segments"),
        (dict(rest_length=0.0), "rest_length"),
        (dict(rest_length=-31.0), "rest_length"),
        (dict(rest_length=np.nan), "rest_length"),
        (dict(spring_radius=0.0), "spring_radius"),
        (dict(spring_radius=np.inf), "spring_radius"),
        (dict(plate_radius=-1.0), "plate_radius"),
        (dict(plate_radius=10.0), "plate_radius"),  # smaller than spring_radius = 25
        (dict(n_segments=3, rest_length=[31.0, 31.0]), "rest_length"),
        (dict(rest_length=[[31.0]]), "rest_length"),
        (dict(rest_length="long"), "rest_length"),
    ],
)
def test_bad_geometry(kwargs, argument):
    with pytest.raises(ValueError, match=argument):
        stiffarm.Arm(**kwargs)


def test_non_integer_counts_are_named():
    # A count is an integer: 6.5 springs is refused naming the argument (a bare TypeError
    # once; every bad input is a StiffarmError, a ValueError).
    with pytest.raises(stiffarm.StiffarmError) as info:
        stiffarm.Arm(n_springs=6.5)
    assert info.value.argument == "n_springs"


@pytest.mark.parametrize("shape", [(3, 5), (2, 6), (6,), (3, 6, 1), ()])
def test_wrong_trailing_shape(table1_arm, shape):
    with pytest.raises(ValueError, match=r"stiffness: got shape .*expected \(\.\.\., 3, 6\)"):
        table1_arm.forward(np.ones(shape), 50.0, model=stiffarm.Model.paper())


def test_batch_shapes_that_do_not_broadcast(table1_arm):
    with pytest.raises(
        ValueError, match=r"do not broadcast.*stiffness \(4,\).*tendon_length \(3,\)"
    ):
        table1_arm.forward(_batch(), np.full(3, 50.0), model=stiffarm.Model.paper())


@pytest.mark.parametrize(
    "value", [np.array([1 + 1j] * 18).reshape(3, 6), np.array([["a"] * 6] * 3)]
)
def test_non_real_dtypes(table1_arm, value):
    with pytest.raises(ValueError, match="stiffness: expected real numbers"):
        table1_arm.forward(value, 50.0, model=stiffarm.Model.paper())


def test_none_is_reported_as_none(table1_arm):
    # None inside an array used to become NaN ("got NaN").
    with pytest.raises(ValueError, match="stiffness: got None among the values"):
        table1_arm.forward(np.array([[None] * 6] * 3), 50.0, model=stiffarm.Model.paper())


def test_object_arrays_of_numbers_are_accepted(table1_arm):
    objects = TABLE1["I"].astype(object)
    np.testing.assert_array_equal(
        table1_arm.forward(objects, 50.0, model=stiffarm.Model.paper()).position,
        table1_arm.forward(TABLE1["I"], 50.0, model=stiffarm.Model.paper()).position,
    )


def test_unknown_and_incompatible_modes(table1_arm):
    with pytest.raises(ValueError, match="lengths: got 'fast'"):
        table1_arm.forward(
            TABLE1["I"], 50.0, model=stiffarm.Model(lengths="fast", collisions="project")
        )
    with pytest.raises(ValueError, match="collisions: got 'clip'"):
        table1_arm.forward(
            TABLE1["I"], 50.0, model=stiffarm.Model(lengths="paper", collisions="clip")
        )
    # The true energy minimum does not combine with the paper's projection rule.
    with pytest.raises(ValueError, match="collisions: lengths='exact' is the true energy minimum"):
        table1_arm.forward(
            TABLE1["I"], 50.0, model=stiffarm.Model(lengths="exact", collisions="project")
        )


def test_workspace_none_without_a_pose_is_an_error():
    arm = stiffarm.Arm(1, 3, rest_length=10.0, spring_radius=1.0)
    with pytest.raises(ValueError, match=r"batch index \(1,\).*segment 1.*\|xi\|/d"):
        arm.forward(
            [[1.0, 1.0, 1.0], [1.0, 1.0, 1e-3]],
            5.0,
            model=stiffarm.Model(lengths="paper", collisions="none"),
        )
    # The paper's projection keeps it on the plate limit instead.
    pose = arm.forward([1.0, 1.0, 1e-3], 5.0, model=stiffarm.Model.paper())
    assert pose.at_limit[0] and np.all(np.isfinite(pose.position))


def test_absurd_counts_are_value_errors_not_aborts():
    with pytest.raises(ValueError, match="n_springs: got 1000000000000, allowed"):
        stiffarm.Arm(n_segments=1, n_springs=10**12)
    with pytest.raises(ValueError, match="n_segments"):
        stiffarm.Arm(n_segments=10**12)
    with pytest.raises(stiffarm.StiffarmError, match="n_segments: expected an integer"):
        stiffarm.Arm(n_segments=True)  # a bool is no count


def test_messages_blame_the_right_argument_and_stay_readable():
    ctrl = stiffarm.StiffnessController(
        paper.control_segment(), 0.05, 2.0, model=stiffarm.Model.paper()
    )
    # A target 1e300 mm away is finite (it said "got inf"): out of reach, blaming the target.
    with pytest.raises(stiffarm.UnreachableError, match="target") as info:
        ctrl.rate(np.full(6, 0.5), [1e300, 0.0, 1e300])
    assert info.value.argument == "target"
    with pytest.raises(ValueError) as info:
        paper.hardware_arm().forward(paper.TABLE1["I"], 1e-300, model=stiffarm.Model.paper())
    assert "1e-300" in str(info.value) and len(str(info.value)) < 200


def test_none_is_named_as_none(table1_arm):
    # None used to say "got NaN" or "got shape ()".
    for call in (
        lambda: table1_arm.forward(None, 50.0, model=stiffarm.Model.paper()),
        lambda: table1_arm.forward(TABLE1["I"], None, model=stiffarm.Model.paper()),
        lambda: table1_arm.forward(TABLE1["I"], [50.0, None], model=stiffarm.Model.paper()),
        lambda: stiffarm.StiffnessController(table1_arm, None, 2.0, model=stiffarm.Model.paper()),
    ):
        with pytest.raises(stiffarm.StiffarmError, match="None"):
            call()


def test_masked_arrays_are_refused(table1_arm):
    masked = np.ma.masked_array(np.full(3, 50.0), mask=[False, True, False])
    with pytest.raises(stiffarm.StiffarmError, match="masked array"):
        table1_arm.forward(TABLE1["I"], masked, model=stiffarm.Model.paper())


def test_extreme_targets_keep_their_size():
    segment = paper.control_segment()
    ctrl = stiffarm.StiffnessController(segment, 0.05, 2.0, model=stiffarm.Model.paper())
    # 1e300 mm is finite: not "got inf", but a target out of reach.
    with pytest.raises(stiffarm.UnreachableError):
        ctrl.rate(np.full(6, 0.5), [1e300, 0.0, 1e300])
    # 1e-300 mm above the base is a positive tendon length (it said "got 0"), far below what
    # Eq. 18 resolves next to a 10 mm rest length: too short, and the message says both.
    with pytest.raises(
        stiffarm.TendonTooShortError,
        match=r"got 1.00498756\d*e-300 mm.*tendon_length > 8.88\d*e-15",
    ) as info:
        ctrl.rate(np.full(6, 0.5), [1e-301, 0.0, 1e-300])
    assert info.value.minimum > 0


def test_a_no_pose_message_is_readable():
    arm = stiffarm.Arm(1, 3, rest_length=10.0, spring_radius=1.0, plate_radius=1.0)
    with pytest.raises(stiffarm.NoPoseError) as info:
        arm.forward([1.0, 1.0, 1e-3], 5.0, model=stiffarm.Model(lengths="paper", collisions="none"))
    assert len(str(info.value)) < 400


def test_threads_are_bounded_and_named():
    with pytest.raises(stiffarm.StiffarmError, match="got -1"):
        stiffarm.set_threads(-1)
    started = __import__("time").perf_counter()
    with pytest.raises(stiffarm.StiffarmError, match="from 1 to 256"):
        stiffarm.set_threads(10000)
    assert __import__("time").perf_counter() - started < 1.0


def test_an_unusable_threads_variable_warns():
    import os
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-W", "always", "-c", "import stiffarm"],
        env={**os.environ, "STIFFARM_THREADS": "many"},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0 and "STIFFARM_THREADS" in done.stderr


def test_solver_boxes_are_bounded_and_work_at_the_extremes():
    segment = paper.control_segment()
    # Anywhere in the accepted stiffness range, within eight orders of magnitude: an answer.
    for low, high in ((1e-100, 1e-92), (1e92, 1e100)):
        solution = stiffarm.solve_stiffness(
            segment, paper.FIG5_GOAL, low, high, model=stiffarm.Model.paper(), seed=0
        )
        assert solution.residual < 1e-9
        pose = segment.forward(
            solution.stiffness, solution.tendon_length, model=stiffarm.Model.paper()
        )
        np.testing.assert_allclose(pose.position, paper.FIG5_GOAL, atol=1e-9)
    with pytest.raises(stiffarm.StiffarmError, match="at most 1e8 times"):
        stiffarm.solve_stiffness(
            segment, paper.FIG5_GOAL, 1e-100, 1e100, model=stiffarm.Model.paper(), seed=0
        )


def test_a_far_target_of_several_segments_ends_with_a_status():
    arm = paper.hardware_arm()
    ctrl = stiffarm.StiffnessController(arm, 0.3, 3.0, model=stiffarm.Model.paper())
    run = stiffarm.simulate(ctrl, np.ones((3, 6)), [60.0, 0.0, 10.0], t_max=2.0, tendon_length=60.0)
    # 60.8 mm from the base, beyond the 60 mm tendon: known out of reach before any step.
    assert not run.success and run.status == "unreachable" and "beyond" in run.message


def test_simulate_caps_its_steps():
    ctrl = stiffarm.StiffnessController(
        paper.control_segment(), 0.05, 2.0, model=stiffarm.Model.paper()
    )
    with pytest.raises(stiffarm.StiffarmError, match="t_max"):
        stiffarm.simulate(ctrl, np.full(6, 0.5), paper.FIG5_GOAL, dt=1e-6, t_max=1e6)


@pytest.mark.parametrize("method", ["forward", "frames", "jacobian"])
def test_33_dimensions_is_a_stiffarm_error_not_a_panic(method):
    arm = paper.hardware_arm()
    with pytest.raises(stiffarm.StiffarmError, match="33 dimensions"):
        getattr(arm, method)(TABLE1["II"], np.ones((1,) * 33) * 40)


def test_validation_gaps_of_the_inverse_problems():
    segment = paper.control_segment()
    for bad in ("4.6", np.array([4.6, 3.0]), np.nan):
        with pytest.raises(stiffarm.StiffarmError, match="tendon_length"):
            stiffarm.solve_stiffness(
                segment,
                paper.FIG5_GOAL,
                0.05,
                2.0,
                tendon_length=bad,
                model=stiffarm.Model.paper(),
                seed=0,
            )
    with pytest.raises(stiffarm.StiffarmError, match="tendon_length"):
        stiffarm.reachable(
            segment, 0.05, 2.0, np.array([4.6, 3.0]), model=stiffarm.Model.paper(), seed=0
        )
    sweep = np.linspace(9.0, 5.0, 4)
    data = stiffarm.Measurements(
        sweep,
        position=segment.forward(np.full(6, 0.5), sweep, model=stiffarm.Model.paper()).position,
    )
    for keywords, argument in (
        (dict(initial=np.full(6, np.nan)), "initial"),
        (dict(loss="foo"), "loss"),
        (dict(sigma={"position": 0.0}), "sigma"),
    ):
        with pytest.raises(stiffarm.StiffarmError, match=argument):
            stiffarm.calibrate(segment, data, 0.05, 2.0, **keywords)


def test_a_huge_ring_offset_keeps_the_ring_distinct():
    # The offset used to be added after the angles were checked: 1e16 rad collapsed springs.
    arm = stiffarm.Arm(1, 6, ring_offset=1e16)
    pose = arm.forward(np.ones(6), 20.0, model=stiffarm.Model.paper())
    np.testing.assert_allclose(pose.position[:2], 0.0, atol=1e-9)  # a uniform ring: straight


def test_a_closed_segment_without_plates_is_a_no_pose_error():
    with pytest.raises(stiffarm.NoPoseError, match="closes segment 1 to zero length"):
        paper.hardware_arm().forward(
            TABLE1["II"], 15.0, model=stiffarm.Model(lengths="exact", collisions="none")
        )


def test_a_tiny_tendon_on_one_segment_is_its_length():
    pose = paper.hardware_segment().forward(
        paper.FIG3_STIFFNESS, 1e-6, model=stiffarm.Model.paper()
    )
    assert pose.segment_lengths[0] == pytest.approx(1e-6, rel=1e-6)


@pytest.mark.parametrize(
    "call, argument",
    [
        (lambda: stiffarm.Arm(3.0, 6), "n_segments"),
        (lambda: stiffarm.Arm("3", 6), "n_segments"),
        (lambda: stiffarm.Arm(None, 6), "n_segments"),
        (lambda: stiffarm.Arm(2**63, 6), "n_segments"),
        (lambda: stiffarm.Arm(True, 6), "n_segments"),
        (lambda: stiffarm.Arm(3, 6.0), "n_springs"),
        (lambda: stiffarm.set_threads(2.0), "threads"),
        (lambda: stiffarm.set_threads("2"), "threads"),
        (lambda: stiffarm.set_threads(2**70), "threads"),
        (lambda: stiffarm.set_threads(True), "threads"),
        (lambda: stiffarm.set_threads(None), "threads"),
        (
            lambda: paper.hardware_arm().forward(
                [[1.0, 2.0], [3.0]], 60.0, model=stiffarm.Model.paper()
            ),
            "stiffness",
        ),
        (
            lambda: paper.hardware_arm().forward(
                TABLE1["I"], 10**400, model=stiffarm.Model.paper()
            ),
            "tendon_length",
        ),
        (
            lambda: paper.hardware_arm().forward(
                TABLE1["I"], 60.0, model=stiffarm.Model(lengths=3, collisions="project")
            ),
            "lengths",
        ),
        (lambda: stiffarm.SpringLaw.linear().check_stiffening("a", 1), "low"),
    ],
)
def test_python_arguments_are_named(call, argument):
    # These escaped as bare TypeError, OverflowError or NumPy's ValueError, or (threads=True)
    # silently meant 1.
    threads = stiffarm.get_threads() if hasattr(stiffarm, "get_threads") else None
    try:
        with pytest.raises(stiffarm.StiffarmError) as info:
            call()
        assert info.value.argument == argument, str(info.value)
    finally:
        if threads is not None:
            stiffarm.set_threads(threads)


@pytest.mark.parametrize(
    "call, argument",
    [
        (lambda: stiffarm.Arm(3, 6, spring_law=3), "spring_law"),
        (
            lambda: stiffarm.solve_stiffness(
                None, [0.0, 0.0, 5.0], 0.05, 2.0, model=stiffarm.Model.paper(), seed=0
            ),
            "arm",
        ),
        (
            lambda: stiffarm.StiffnessController(None, 0.05, 2.0, model=stiffarm.Model.paper()),
            "arm",
        ),
        (lambda: stiffarm.simulate(None, np.full(6, 0.5), [0.0, 0.0, 5.0]), "controller"),
        (
            lambda: stiffarm.solve_stiffness(
                paper.control_segment(),
                [0.5, 0, 5],
                0.05,
                2,
                tol=0,
                model=stiffarm.Model.paper(),
                seed=0,
            ),
            "tol",
        ),
        (lambda: stiffarm.Arm(stiffarm._core.MAX_SEGMENTS + 1), "n_segments"),
    ],
)
def test_objects_and_tolerances_are_named(call, argument):
    # Raw AttributeError/TypeError once; a tol below float64's resolution of a position was
    # met by a hidden floor (success with a residual above it).
    with pytest.raises(stiffarm.StiffarmError) as info:
        call()
    assert info.value.argument == argument, str(info.value)
