"""Results print short and read as tables in Jupyter: every result type's ``repr``
is under 2,000 characters however large its arrays, names every field with its unit, and has a
``_repr_html_``; the table forms hold exactly the fields' values."""

import numpy as np
import pandas
import pytest
import stiffarm
from stiffarm import paper
from stiffarm.io import MotiveTake

SHORT = 2000


def _results():
    """One of every result type, from real calls, several with large arrays."""
    segment, arm = paper.control_segment(), paper.hardware_arm()
    rng = np.random.default_rng(0)
    big = arm.forward(rng.uniform(0.5, 2.0, (5000, 3, 6)), 60.0, model=stiffarm.Model.paper())
    controller = stiffarm.StiffnessController(segment, 0.05, 2.0, model=stiffarm.Model.paper())
    # A run that records many steps: the 21k-character repr.
    run = stiffarm.simulate(controller, np.full(6, 0.5), [0.9, 0.3, 4.5], dt=0.001, t_max=20.0)
    tendon = np.linspace(30.0, 15.0, 6)
    hardware = paper.hardware_segment()
    data = stiffarm.Measurements(
        tendon,
        position=hardware.forward(
            paper.FIG3_STIFFNESS, tendon, model=stiffarm.Model.exact()
        ).position,
    )
    fit = stiffarm.calibrate(hardware, data, 0.3, 3.0, sigma={"position": 0.01}, n_starts=1)
    take = MotiveTake(
        np.arange(300), np.arange(300) / 120.0, rng.normal(size=(300, 3)),
        np.tile([1.0, 0, 0, 0], (300, 1)), "tip", "Meters",
    )  # fmt: skip
    return {
        "Pose": big,
        "Pose (outputs=)": arm.forward(
            np.ones((40, 3, 6)), 60.0, outputs="position", model=stiffarm.Model.paper()
        ),
        "Jacobian": arm.jacobian(
            rng.uniform(0.5, 2.0, (300, 3, 6)), 60.0, model=stiffarm.Model.paper()
        ),
        "ControlAction": controller.action(np.full(6, 0.5), [0.9, 0.3, 4.5]),
        "ControlResult": run,
        "StiffnessSolution": stiffarm.solve_stiffness(
            segment, [0.9, 0.3, 4.5], 0.05, 2.0, model=stiffarm.Model.paper(), seed=0
        ),
        "ReachableBoundary": stiffarm.reachable(
            segment, 0.05, 2.0, 5.0, n_directions=720, model=stiffarm.Model.paper(), seed=0
        ),
        "ReachableSample": stiffarm.reachable(
            arm, 0.5, 2.0, 60.0, n_samples=2000, model=stiffarm.Model.paper(), seed=0
        ),
        "Calibration": fit,
        "Uncertainty": fit.uncertainty,
        "Combination": fit.uncertainty.identifiable[0],
        "Measurements": data,
        "Prediction": fit.predict(np.linspace(30.0, 15.0, 500)),
        "MotiveTake": take,
        "Hessian": arm.hessian(
            rng.uniform(0.5, 2.0, (50, 3, 6)), 60.0, model=stiffarm.Model.paper()
        ),
    }


@pytest.fixture(scope="module")
def results():
    return _results()


NAMES = [
    "Pose", "Pose (outputs=)", "Jacobian", "ControlAction", "ControlResult",
    "StiffnessSolution", "ReachableBoundary", "ReachableSample", "Calibration", "Uncertainty",
    "Combination", "Measurements", "Prediction", "MotiveTake", "Hessian",
]  # fmt: skip


def _field_names(result):
    names = getattr(result, "_fields", None) or result.__dataclass_fields__
    return [name for name in names if not name.startswith("_")]


def test_every_result_type_is_covered(results):
    assert list(results) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_every_result_prints_short_with_an_html_table(results, name):
    result = results[name]
    text = repr(result)
    assert len(text) < SHORT, text
    # A Combination reads as the equation it is: "name = value +- stderr unit".
    assert text.startswith(type(result).__name__ + "(") or " +- " in text
    table = result._repr_html_()
    assert table.startswith("<table") and len(table) < 4 * SHORT
    for field in _field_names(result):
        assert f"<code>{field}</code>" in table


def test_a_long_run_is_summarised_not_dumped(results):
    run = results["ControlResult"]
    assert len(run.t) > 1000  # the arrays are long ...
    text = repr(run)
    assert f"{len(run.t)} steps recorded" in text and run.status in text  # ... the text is not
    assert f"({len(run.t)}x1x6)" in text and "N/mm" in text


def test_field_lines_give_shape_range_and_unit(results):
    pose = results["Pose"]
    line = next(line for line in repr(pose).splitlines() if line.strip().startswith("energy"))
    low, high = float(pose.energy.min()), float(pose.energy.max())
    assert line.split()[1:] == ["(5000)", f"{low:.4g}", "..", f"{high:.4g}", "N*mm"]
    only = repr(results["Pose (outputs=)"])
    assert "batch 40" in only and "energy           None" in only


def test_non_finite_entries_are_counted():
    from stiffarm._display import describe

    assert describe(np.array([[1.0, np.nan], [np.inf, 3.0]])) == "(2x2) 1 .. 3, 2 not finite"
    assert describe(np.array([True, False, True])) == "(3) 2 of 3 true"


def test_pose_table_has_a_row_per_configuration_and_the_values(results):
    pose = results["Pose"]
    frame = pose.to_dataframe()
    assert len(frame) == 5000
    np.testing.assert_array_equal(frame["x"], pose.position[:, 0])
    np.testing.assert_array_equal(frame["qz"], pose.quaternion[:, 3])
    np.testing.assert_array_equal(frame["spring_forces[2,5]"], pose.spring_forces[:, 2, 5])
    np.testing.assert_array_equal(frame["at_limit[1]"], pose.at_limit[:, 1])
    # Every value of every field, once.
    assert frame.shape[1] == sum(
        np.asarray(v)[0].size for v in (pose[name] for name in pose.keys())
    )
    grid = paper.hardware_arm().forward(
        np.ones((2, 3, 3, 6)), [[55.0], [60.0]], model=stiffarm.Model.paper()
    )
    table = grid.to_dataframe()
    assert isinstance(table.index, pandas.MultiIndex) and len(table) == 6
    assert table.loc[(1, 2), "z"] == grid.position[1, 2, 2]


def test_empty_results_make_empty_tables_with_every_column():
    arm = paper.hardware_arm()
    empty = arm.forward(np.ones((0, 3, 6)), 40.0, model=stiffarm.Model.paper())
    assert "batch 0" in repr(empty)
    frame = empty.to_dataframe()
    full = arm.forward(np.ones((1, 3, 6)), 40.0, model=stiffarm.Model.paper()).to_dataframe()
    assert len(frame) == 0 and list(frame.columns) == list(full.columns)


def test_other_tables(results):
    run = results["ControlResult"]
    frame = run.to_dataframe()
    assert len(frame) == len(run.t)
    np.testing.assert_array_equal(frame["error"], run.error)
    np.testing.assert_array_equal(frame["stiffness[0,3]"], run.stiffness[:, 0, 3])
    boundary = results["ReachableBoundary"].to_dataframe()
    assert list(boundary.columns) == ["x", "y", "z", "angles", "radius"]
    assert len(results["ReachableSample"].to_dataframe()) == 2000
    prediction = results["Prediction"].to_dataframe()
    assert {"x", "qw", "tendon_force", "z_stderr"} <= set(prediction.columns)
    take = results["MotiveTake"].to_dataframe()
    np.testing.assert_array_equal(take["y"], results["MotiveTake"].position[:, 1])
    # Measurements' table reads back as the same measurements.
    data = results["Measurements"]
    again = stiffarm.Measurements.from_frame(data.to_dataframe())
    np.testing.assert_array_equal(again.position, data.position)
