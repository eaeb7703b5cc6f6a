"""The one exception hierarchy: created in the Rust core, re-exported by stiffarm,
with the argument and batch index attached."""

import numpy as np
import pytest
import stiffarm
from stiffarm import paper


def test_the_hierarchy():
    for name in (
        "InvalidOptionError",
        "NoPoseError",
        "TendonTooShortError",
        "UnreachableError",
        "NotDifferentiableError",
    ):
        error = getattr(stiffarm, name)
        assert issubclass(error, stiffarm.StiffarmError) and issubclass(error, ValueError)
    assert issubclass(stiffarm.SolverError, RuntimeError)
    assert not issubclass(stiffarm.SolverError, ValueError)
    assert stiffarm.StiffarmError.__module__ == "stiffarm"


def test_bad_values_name_the_argument_and_the_batch_index(table1_arm):
    stiffness = np.ones((2, 4, 3, 6))
    stiffness[1, 2, 0, 3] = -1.0
    with pytest.raises(stiffarm.StiffarmError) as info:
        table1_arm.forward(stiffness, 60.0, model=stiffarm.Model.paper())
    assert info.value.argument == "stiffness" and info.value.batch_index == (1, 2)
    assert "batch index (1, 2), segment 1, spring 4" in str(info.value)


def test_a_too_short_tendon_carries_the_shortest_admissible_one(table1_arm):
    with pytest.raises(stiffarm.TendonTooShortError) as info:
        table1_arm.forward(paper.TABLE1["II"], [60.0, 15.0], model=stiffarm.Model.paper())
    assert info.value.argument == "tendon_length" and info.value.batch_index == (1,)
    assert 15.0 < info.value.minimum < 60.0
    # The shortest admissible tendon is what it says it is.
    table1_arm.forward(
        paper.TABLE1["II"], info.value.minimum * 1.0001, model=stiffarm.Model.paper()
    )


def test_no_pose_and_not_differentiable():
    arm = stiffarm.Arm(1, 3, rest_length=10.0, spring_radius=1.0, plate_radius=1.0)
    with pytest.raises(stiffarm.NoPoseError):
        arm.forward([1.0, 1.0, 1e-3], 5.0, model=stiffarm.Model(lengths="paper", collisions="none"))
    folded = stiffarm.Arm(1, 3, rest_length=100.0, spring_radius=1.0, plate_radius=1.0)
    with pytest.raises(stiffarm.NotDifferentiableError, match="folded flat"):
        folded.jacobian([1.0, 1.0, 1e-3], 60.0, model=stiffarm.Model.paper())


def test_options_are_checked_once_per_call_not_per_configuration(table1_arm):
    # A bad combination blames the option, not "collisions at batch index (0,)".
    with pytest.raises(stiffarm.InvalidOptionError) as info:
        table1_arm.forward(
            paper.TABLE1["I"],
            [60.0, 50.0],
            model=stiffarm.Model(lengths="exact", collisions="project"),
        )
    assert info.value.argument == "collisions" and info.value.batch_index is None
    assert "batch index" not in str(info.value)
    with pytest.raises(stiffarm.InvalidOptionError, match="lengths: got 'fast'"):
        table1_arm.jacobian(
            paper.TABLE1["I"], 60.0, model=stiffarm.Model(lengths="fast", collisions="project")
        )
    with pytest.raises(stiffarm.InvalidOptionError, match="method: got 'lsqlin'"):
        stiffarm.StiffnessController(
            table1_arm, 0.5, 2.0, method="lsqlin", model=stiffarm.Model.paper()
        )


def test_the_core_s_unreachable_error_is_the_public_one():
    # At the rest length stiffness has no authority: the core says unreachable, and it
    # arrives as stiffarm.UnreachableError (it used to be a plain ValueError).
    segment = paper.control_segment()
    ctrl = stiffarm.StiffnessController(segment, 0.05, 2.0, model=stiffarm.Model.paper())
    with pytest.raises(stiffarm.UnreachableError):
        ctrl.rate(np.full(6, 0.5), [0.5, 0.0, 10.0])
    with pytest.raises(stiffarm.UnreachableError) as info:
        stiffarm.solve_stiffness(
            segment, [4.0, 0.0, 3.0], 0.05, 2.0, model=stiffarm.Model.paper(), seed=0
        )
    assert info.value.distance > 0 and info.value.argument == "target"


def test_solver_failures_are_runtime_errors():
    # A pose the floating-point range cannot hold: not a bad value of any one argument.
    arm = stiffarm.Arm(2, 6, 31.0, 25.0, 63.0, plate_thickness=1e308)  # sum: 2e308 = inf
    with pytest.raises(stiffarm.SolverError, match="not representable"):
        arm.forward(np.ones((2, 6)), 40.0, model=stiffarm.Model.paper())


def test_python_side_errors_join_the_hierarchy(table1_arm):
    with pytest.raises(stiffarm.StiffarmError) as info:
        table1_arm.forward(np.ones((3, 6)) + 1j, 60.0, model=stiffarm.Model.paper())
    assert info.value.argument == "stiffness"
    with pytest.raises(stiffarm.StiffarmError) as info:
        stiffarm.solve_stiffness(
            table1_arm, [0.0, 0.0], 0.5, 2.0, model=stiffarm.Model.paper(), seed=0
        )
    assert info.value.argument == "target"


def test_calibrate_checks_its_options_before_fitting():
    arm = paper.hardware_segment()
    data = stiffarm.Measurements([20.0], position=[[0.0, 0.0, 20.0]])
    with pytest.raises(stiffarm.InvalidOptionError):
        stiffarm.calibrate(
            arm, data, 0.5, 2.0, model=stiffarm.Model(lengths="approx", collisions="project")
        )
