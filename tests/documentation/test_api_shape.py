"""The shape of the public API: outputs declared once, result objects in scipy's
style, read-only settings."""

import copy

import numpy as np
import pytest
import stiffarm
from stiffarm import paper


def test_pose_fields_are_the_core_s_declared_outputs(table1_arm):
    paper_model = stiffarm.Model.paper()
    fields = table1_arm._core.evaluate(
        "forward", np.ones((3, 6)), np.array(60.0), model=paper_model
    )
    assert list(fields) == list(stiffarm.Pose.field_names())
    jacobian = table1_arm._core.evaluate(
        "jacobian", np.ones((3, 6)), np.array(60.0), model=paper_model
    )
    # The unloaded kernel has every field but the compliance, which the loaded one adds.
    assert set(jacobian) == set(stiffarm.Jacobian.field_names()) - {
        "position_by_tip_force",
        "quaternion_by_tip_force",
        "tendon_force_by_tip_force",
    }
    # Under loads the core differentiates the loaded equilibrium (its engine chosen there).
    loaded = table1_arm._core.evaluate(
        "jacobian", np.ones((3, 6)), np.array(60.0), model=stiffarm.Model.exact(),
        tip_force=np.zeros(3), gravity=np.zeros(3),
    )  # fmt: skip
    assert set(loaded) == set(stiffarm.Jacobian.field_names())
    with pytest.raises(stiffarm.InvalidOptionError, match="quantity"):
        table1_arm._core.evaluate("everything", np.ones((3, 6)), np.array(60.0), model=paper_model)


def test_solve_stiffness_returns_a_result_object():
    segment = paper.control_segment()
    solution = stiffarm.solve_stiffness(
        segment, paper.FIG5_GOAL, 0.05, 2.0, model=stiffarm.Model.paper(), seed=0
    )
    assert isinstance(solution, stiffarm.StiffnessSolution)
    assert solution.success and solution["stiffness"] is solution.stiffness
    assert solution.tendon_length == pytest.approx(np.linalg.norm(paper.FIG5_GOAL))
    np.testing.assert_allclose(
        segment.forward(
            solution.stiffness, solution.tendon_length, model=stiffarm.Model.paper()
        ).position,
        paper.FIG5_GOAL,
        atol=1e-9,
    )
    assert "residual" in solution.keys() and "StiffnessSolution(success=True" in repr(solution)


def test_reachable_is_split_by_what_it_holds():
    one = stiffarm.reachable(
        paper.control_segment(),
        0.05,
        2.0,
        5.0,
        n_directions=12,
        model=stiffarm.Model.paper(),
        seed=0,
    )
    several = stiffarm.reachable(
        paper.hardware_arm(), 0.5, 2.0, 60.0, n_samples=50, model=stiffarm.Model.paper(), seed=0
    )
    assert isinstance(one, stiffarm.ReachableBoundary) and one.boundary.shape == (12, 3)
    assert isinstance(several, stiffarm.ReachableSample) and several.samples.shape == (50, 3)


def test_a_calibration_names_its_parts():
    arm = paper.hardware_segment()
    tendon = np.linspace(30.0, 15.0, 6)
    positions = arm.forward(paper.FIG3_STIFFNESS, tendon, model=stiffarm.Model.exact()).position
    data = stiffarm.Measurements(tendon, position=positions)
    fit = stiffarm.calibrate(arm, data, 0.3, 3.0, sigma={"position": 0.01}, n_starts=1)
    assert repr(fit).startswith(f"Calibration(1 segment, 1 setting, rank {fit.rank} of 6, rms ")
    assert fit.stiffness.shape == (1, 6) and set(fit.rms) == {"position_mm"}
    np.testing.assert_array_equal(fit.registration, np.eye(4))  # not free: the base frame
    with pytest.raises(AttributeError, match="no attribute 'colour'"):
        getattr(fit, "colour")  # noqa: B009


def test_controller_settings_are_read_only():
    ctrl = stiffarm.StiffnessController(
        paper.control_segment(), 0.05, 2.0, gain=2.0, model=stiffarm.Model.paper()
    )
    with pytest.raises(AttributeError):
        ctrl.gain = 100.0
    with pytest.raises(ValueError):
        ctrl.k_min[0, 0] = 1.0  # a read-only array
    assert ctrl.gain == 2.0 and copy.deepcopy(ctrl).gain == 2.0


RESULT_TYPES = (
    "Pose", "Jacobian", "Hessian", "Stability", "EquilibriumMatrices", "ControlAction",
    "ControlResult", "StiffnessSolution", "StiffnessRange", "ReachableBoundary",
    "ReachableSample", "Calibration", "Prediction", "Uncertainty", "Combination",
)  # fmt: skip


@pytest.mark.parametrize("name", RESULT_TYPES)
def test_every_result_is_one_idiom(name):
    import dataclasses

    cls = getattr(stiffarm, name)
    # A frozen dataclass with the shared display and item access, read by name only.
    assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen
    assert issubclass(cls, stiffarm._results.Result)
    assert cls.field_names() and all(not n.startswith("_") for n in cls.field_names())


def test_results_are_read_by_name_not_by_position(table1_arm):
    pose = table1_arm.forward(paper.TABLE1["II"], 60.0)
    assert pose["position"] is pose.position and pose.keys()[0] == "position"
    with pytest.raises(TypeError, match="not iterable: read its fields by name"):
        position, *rest = pose
    with pytest.raises(KeyError):
        pose[0]
    matrices = table1_arm.equilibrium_matrices(paper.TABLE1["II"], 60.0)
    assert matrices.A.shape == (3, 2, 2) and matrices["B"].shape == (3, 2)
    stability = table1_arm.stability(paper.TABLE1["II"], 60.0)
    assert stability["torque"].shape == (3,) and "Stability(" in repr(stability)


@pytest.mark.parametrize(
    "name", ["ControlResult", "StiffnessSolution", "Calibration"]
)  # fmt: skip
def test_what_can_fail_to_converge_says_so_as_scipy_does(name):
    names = getattr(stiffarm, name).field_names()
    assert {"success", "status", "message"} <= set(names)


def test_no_positional_tuple_crosses_the_boundary():
    # Settings cross as named arguments or settings objects, results as named dicts: the
    # extension's declared signatures (stubtest holds them to the runtime) hold no tuple but
    # the pickle protocol's and NumPy's own index tuple.
    import ast
    import pathlib

    stub = pathlib.Path(stiffarm.__file__).with_name("_core.pyi")
    tree = ast.parse(stub.read_text())
    allowed = {"__getnewargs_ex__", "batch_index"}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and node.name not in allowed:
            annotations = [a.annotation for a in node.args.args + node.args.kwonlyargs]
            for annotation in annotations + [node.returns]:
                if annotation is not None and "Tuple" in ast.unparse(annotation):
                    found.append(f"{node.name}: {ast.unparse(annotation)}")
        if isinstance(node, ast.AnnAssign) and node.target.id not in allowed:
            if "Tuple" in ast.unparse(node.annotation):
                found.append(f"{node.target.id}: {ast.unparse(node.annotation)}")
    assert not found, found
