"""Plots show what they claim: spring counts, tips, minima, histories."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import stiffarm  # noqa: E402
from stiffarm import paper, plotting  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    # Figures made through pyplot live until closed.
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


def _by_gid(ax, gid):
    artists = list(ax.lines) + list(ax.collections)
    return [a for a in artists if a.get_gid() == gid]


def test_plotting_is_reachable_lazily():
    assert stiffarm.plotting is plotting


def test_plot_arm_draws_every_spring_plate_and_the_tip():
    arm = paper.hardware_arm()
    k = paper.TABLE1["II"]
    tendons = np.array([93.0, 60.0, 28.0])
    ax = plotting.plot_arm(arm, k, tendons, frames=True, model=stiffarm.Model.paper())
    assert len(_by_gid(ax, "spring")) == 3 * arm.n_segments * arm.n_springs
    assert len(_by_gid(ax, "plate")) == 3 * (arm.n_segments + 1)
    assert len(_by_gid(ax, "tendon")) == 3
    tips = [np.asarray(t._offsets3d).ravel() for t in _by_gid(ax, "tip")]
    np.testing.assert_allclose(
        tips, arm.forward(k, tendons, model=stiffarm.Model.paper()).position, atol=1e-12
    )
    # Springs run between the attachment points of consecutive plates (Eq. 2).
    frames = arm.frames(k, 28.0, model=stiffarm.Model.paper())
    first_spring = _by_gid(ax, "spring")[2 * arm.n_segments * arm.n_springs]
    x, y, z = first_spring.get_data_3d()
    theta = arm.spring_angles[0, 0]
    attach = np.array([25.0 * np.cos(theta), 25.0 * np.sin(theta), 0.0, 1.0])
    np.testing.assert_allclose([x[0], y[0], z[0]], (frames[0] @ attach)[:3], atol=1e-12)
    np.testing.assert_allclose([x[1], y[1], z[1]], (frames[1] @ attach)[:3], atol=1e-12)
    # Equal scaling on all three axes.
    spans = [np.diff(limits)[0] for limits in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    np.testing.assert_allclose(spans, spans[0])
    assert ax.get_xlabel() == "x [mm]" and ax.get_zlabel() == "z [mm]"


def test_plot_trajectory_follows_the_pose_and_reports_rmse():
    arm = paper.hardware_segment()
    sweep = np.linspace(31, 11, 41)
    model = arm.forward(paper.FIG3_STIFFNESS, sweep, model=stiffarm.Model.paper()).position
    measured = model + 0.1
    ax = plotting.plot_trajectory(
        arm, paper.FIG3_STIFFNESS, sweep, measured=measured, view="xz", model=stiffarm.Model.paper()
    )
    (line,) = _by_gid(ax, "trajectory")
    np.testing.assert_allclose(line.get_xdata(), model[:, 0])
    np.testing.assert_allclose(line.get_ydata(), model[:, 2])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(f"RMSE {np.sqrt(3 * 0.01):.3f} mm" in label for label in labels)
    with pytest.raises(stiffarm.StiffarmError, match="view"):
        plotting.plot_trajectory(
            arm, paper.FIG3_STIFFNESS, sweep, view="side", model=stiffarm.Model.paper()
        )


def test_energy_landscape_marks_its_own_minimum_and_the_equilibria():
    arm = paper.hardware_segment()
    k = paper.FIG3_STIFFNESS
    ax = plotting.plot_energy_landscape(
        arm, k, 20.0, resolution=301, path_lengths=np.linspace(31, 11, 21)
    )
    (minimum,) = _by_gid(ax, "minimum")
    marked = np.array([minimum.get_xdata()[0], minimum.get_ydata()[0]])
    # The star is the lowest point of the plotted landscape itself (Eq. 13 on a fine grid
    # around it never goes lower), and at 20 mm it lies inside the limit: a filled star.
    around = marked[:, None] + np.linspace(-0.05, 0.05, 41)[None, :]
    x, y = np.meshgrid(*around)
    lowest = arm.energy_landscape(k, 0, 20.0, *marked)
    assert lowest <= np.min(arm.energy_landscape(k, 0, 20.0, x, y)) + 1e-9
    assert minimum.get_markerfacecolor() != "none" and "beyond" not in minimum.get_label()
    (path,) = _by_gid(ax, "path")
    tips = arm.forward(k, np.linspace(31, 11, 21), model=stiffarm.Model.paper()).position
    np.testing.assert_allclose(path.get_xdata(), tips[:, 0])
    (limit,) = _by_gid(ax, "limit")
    np.testing.assert_allclose(np.hypot(limit.get_xdata(), limit.get_ydata()), 400 / 126)


def test_a_free_minimum_beyond_the_limit_is_hollow_and_the_equilibrium_is_on_it():
    # The star read as the equilibrium where it lies beyond the plate limit.
    arm = paper.hardware_segment()
    ax = plotting.plot_energy_landscape(arm, paper.FIG3_STIFFNESS, 14.0)
    (minimum,) = _by_gid(ax, "minimum")
    limit = 14.0**2 / (2 * 63.0)
    assert np.hypot(minimum.get_xdata()[0], minimum.get_ydata()[0]) > limit
    assert minimum.get_markerfacecolor() == "none" and "no pose" in minimum.get_label()
    paper_tip, exact_tip = _by_gid(ax, "equilibrium")
    for marker in (paper_tip, exact_tip):
        radius = np.hypot(marker.get_xdata()[0], marker.get_ydata()[0])
        assert radius == pytest.approx(limit, rel=1e-9)  # both on the collision circle
    exact = arm.forward(
        paper.FIG3_STIFFNESS, 14.0, model=stiffarm.Model(lengths="paper", collisions="exact")
    ).position
    assert exact_tip.get_xdata()[0] == pytest.approx(exact[0], abs=1e-12)


def test_the_trajectory_slice_contains_the_path():
    arm = paper.hardware_segment()
    sweep = np.linspace(31, 11, 41)
    ax = plotting.plot_energy_landscape(
        arm, paper.FIG3_STIFFNESS, 11.0, path_lengths=sweep, plane="trajectory"
    )
    paper_path, exact_path = _by_gid(ax, "path")
    tips = arm.forward(paper.FIG3_STIFFNESS, sweep, model=stiffarm.Model.paper()).position
    lean = tips[np.argmax(np.hypot(tips[:, 0], tips[:, 1])), :2]
    direction = lean / np.linalg.norm(lean)
    np.testing.assert_allclose(paper_path.get_xdata(), tips[:, :2] @ direction, atol=1e-12)
    np.testing.assert_allclose(paper_path.get_ydata(), tips[:, 2])
    # The paper's path is a plane curve: the slice holds all of it (no sideways residue).
    sideways = tips[:, :2] @ np.array([-direction[1], direction[0]])
    assert np.max(np.abs(sideways)) < 1e-9
    assert "= paper here" in exact_path.get_label()
    for lengths in ([20.0], [20.0, 20.0], [np.nan, 20.0]):
        with pytest.raises(stiffarm.StiffarmError, match="path_lengths"):
            plotting.plot_energy_landscape(
                arm, paper.FIG3_STIFFNESS, 11.0, path_lengths=lengths, plane="trajectory"
            )
    with pytest.raises(stiffarm.StiffarmError, match="length"):
        plotting.plot_energy_landscape(arm, paper.FIG3_STIFFNESS, 31.0, plane="trajectory")
    with pytest.raises(stiffarm.StiffarmError, match="plane"):
        plotting.plot_energy_landscape(arm, paper.FIG3_STIFFNESS, 11.0, plane="diagonal")


def test_plates_can_be_outlined_or_left_out():
    arm = paper.hardware_arm()
    k = paper.TABLE1["II"]
    full = plotting.plot_arm(arm, k, 60.0, model=stiffarm.Model.paper())
    outline = plotting.plot_arm(arm, k, 60.0, plates="outline", model=stiffarm.Model.paper())
    none = plotting.plot_arm(arm, k, 60.0, plates="none", model=stiffarm.Model.paper())
    assert len([c for c in full.collections if c.get_gid() == "plate"]) == 4
    assert len([c for c in outline.collections if c.get_gid() == "plate"]) == 0
    assert len([line for line in outline.lines if line.get_gid() == "plate"]) == 4
    assert _by_gid(none, "plate") == [] and len(_by_gid(none, "spring")) == 18
    with pytest.raises(stiffarm.StiffarmError, match="plates"):
        plotting.plot_arm(arm, k, 60.0, plates="glass", model=stiffarm.Model.paper())


def test_an_exaggerated_bend_is_scaled_and_labelled():
    arm = paper.hardware_segment()
    k = paper.FIG3_STIFFNESS
    true = plotting.plot_arm(arm, k, 20.0, model=stiffarm.Model.paper())
    tip = arm.forward(k, 20.0, model=stiffarm.Model.paper()).position
    drawn = np.asarray(_by_gid(true, "tip")[0]._offsets3d).ravel()
    np.testing.assert_allclose(drawn, tip, atol=1e-12)
    assert not [t for t in true.texts if t.get_gid() == "exaggeration"]
    big = plotting.plot_arm(arm, k, 20.0, exaggerate=4, model=stiffarm.Model.paper())
    drawn = np.asarray(_by_gid(big, "tip")[0]._offsets3d).ravel()
    # One thin-plate segment: the tip is its chord, sideways four times as far, same height.
    np.testing.assert_allclose(drawn[:2], 4 * tip[:2], atol=1e-12)
    assert drawn[2] == pytest.approx(tip[2], abs=1e-12)
    (note,) = [t for t in big.texts if t.get_gid() == "exaggeration"]
    assert "x4" in note.get_text()
    # In the pose the top plate tilts by twice the chord's inclination (Eq. 32-33); drawn
    # exaggerated it tilts by twice the drawn chord's, its springs' ends still on a circle of
    # R = 25 mm around the drawn tip.
    tilt = np.arccos(arm.frames(k, 20.0, model=stiffarm.Model.paper())[1][2, 2])
    assert tilt == pytest.approx(2 * np.arctan2(np.hypot(*tip[:2]), tip[2]), rel=1e-9)
    ends = np.array([np.array(line.get_data_3d())[:, 1] for line in _by_gid(big, "spring")])
    np.testing.assert_allclose(np.linalg.norm(ends - drawn, axis=1), 25.0, rtol=1e-9)
    normal = np.linalg.svd(ends - drawn)[2][-1]
    drawn_tilt = np.arccos(abs(normal[2]))
    assert drawn_tilt == pytest.approx(2 * np.arctan2(np.hypot(*drawn[:2]), drawn[2]), rel=1e-9)
    assert "axial lengths true" in note.get_text()  # the spring lengths are not
    for bad in (0.5, np.nan, [2, 3], True, "2"):
        with pytest.raises(stiffarm.StiffarmError, match="exaggerate"):
            plotting.plot_arm(arm, k, 20.0, exaggerate=bad, model=stiffarm.Model.paper())


def test_the_view_turns_to_see_the_bend_side_on():
    arm = paper.hardware_arm()
    k = paper.TABLE1["II"]
    ax = plotting.plot_arm(arm, k, 40.0, model=stiffarm.Model.paper())
    tip = arm.forward(k, 40.0, model=stiffarm.Model.paper()).position
    assert ax.azim == pytest.approx(np.degrees(np.arctan2(tip[1], tip[0])) - 90.0)
    fixed = plotting.plot_arm(arm, k, 40.0, view=(30.0, 10.0), model=stiffarm.Model.paper())
    assert (fixed.elev, fixed.azim) == (30.0, 10.0)
    as_array = plotting.plot_arm(
        arm, k, 40.0, view=np.array([20.0, 30.0]), model=stiffarm.Model.paper()
    )
    assert (as_array.elev, as_array.azim) == (20.0, 30.0)
    for bad in (("a", "b"), (1.0, np.inf), "side", (1.0, 2.0, 3.0)):
        with pytest.raises(stiffarm.StiffarmError, match="view"):
            plotting.plot_arm(arm, k, 40.0, view=bad, model=stiffarm.Model.paper())


def test_a_cleared_axes_forgets_earlier_overlays():
    arm = paper.hardware_arm()
    k = paper.TABLE1["II"]
    ax = plotting.plot_arm(arm, k, 93.0, model=stiffarm.Model.paper())
    tall = ax.get_zlim()
    ax.cla()
    plotting.plot_arm(arm, k, 30.0, ax, plates="none", model=stiffarm.Model.paper())
    assert ax.get_zlim()[1] < tall[1]  # the limits fit the new drawing alone
    paths = plotting.plot_trajectory(
        arm, k, np.linspace(93, 30, 21), view="bend", model=stiffarm.Model.paper()
    )
    paths.cla()
    plotting.plot_trajectory(
        arm,
        np.ones((3, 6)) + np.eye(3, 6),
        np.linspace(93, 30, 21),
        paths,
        view="bend",
        model=stiffarm.Model.paper(),
    )
    assert "azimuth" in paths.get_xlabel()


def test_coinciding_paths_are_drawn_apart_and_say_so():
    arm = paper.hardware_segment()
    sweep = np.linspace(31, 11, 41)
    k = paper.FIG3_STIFFNESS
    ax = plotting.plot_trajectory(
        arm, k, sweep, view="bend", label="paper", model=stiffarm.Model.paper()
    )
    plotting.plot_trajectory(
        arm,
        k,
        sweep,
        ax,
        view="bend",
        model=stiffarm.Model(lengths="paper", collisions="exact"),
        label="exact",
    )
    first, second = _by_gid(ax, "trajectory")
    apart = np.max(
        np.linalg.norm(
            arm.forward(k, sweep, model=stiffarm.Model.paper()).position
            - arm.forward(
                k, sweep, model=stiffarm.Model(lengths="paper", collisions="exact")
            ).position,
            axis=1,
        )
    )
    assert first.get_linestyle() == "-" and second.get_linestyle() == "--"
    assert second.get_label() == f"exact (= paper here, at most {apart:.2g} mm apart)"
    # A path far from the first keeps its own style and label.
    other = plotting.plot_trajectory(
        arm, np.ones(6), sweep, ax, view="bend", label="uniform", model=stiffarm.Model.paper()
    )
    third = _by_gid(other, "trajectory")[2]
    assert third.get_linestyle() == "-" and third.get_label() == "uniform"


def test_the_bend_view_is_the_plane_of_the_lean():
    arm = paper.hardware_arm()
    k = paper.TABLE1["II"]
    sweep = np.linspace(93, 28, 31)
    ax = plotting.plot_trajectory(arm, k, sweep, view="bend", model=stiffarm.Model.paper())
    (line,) = _by_gid(ax, "trajectory")
    tips = arm.forward(k, sweep, model=stiffarm.Model.paper()).position
    lean = tips[np.argmax(np.hypot(tips[:, 0], tips[:, 1])), :2]
    np.testing.assert_allclose(line.get_xdata(), tips[:, :2] @ (lean / np.linalg.norm(lean)))
    np.testing.assert_allclose(line.get_ydata(), tips[:, 2])
    assert "azimuth" in ax.get_xlabel()


def test_stiffness_history_and_error_plots_show_the_run():
    segment = paper.control_segment()
    ctrl = stiffarm.StiffnessController(segment, *paper.CONTROL_BOUNDS)
    run = stiffarm.simulate(ctrl, paper.FIG5_INITIAL["case 1"], paper.FIG5_GOAL)
    ax = plotting.plot_stiffness_history(run)
    lines = _by_gid(ax, "stiffness")
    assert len(lines) == 6
    np.testing.assert_allclose(lines[3].get_ydata(), run.stiffness[:, 0, 3])
    ax = plotting.plot_control_error([run, run], tol=0.05, labels=["a", "b"])
    assert len(_by_gid(ax, "error")) == 2 and ax.get_yscale() == "log"
    (tol,) = _by_gid(ax, "tolerance")
    assert tol.get_ydata()[0] == 0.05


def test_plot_reachable_draws_the_boundary_and_samples():
    segment = paper.control_segment()
    region = stiffarm.reachable(
        segment, 0.3, 1.2, 6.0, n_directions=36, model=stiffarm.Model.paper(), seed=0
    )
    ax = plotting.plot_reachable(region)
    (line,) = _by_gid(ax, "reachable")
    np.testing.assert_allclose(line.get_xdata()[:-1], region.boundary[:, 0])
    assert line.get_xdata()[-1] == line.get_xdata()[0]  # closed
    samples = stiffarm.reachable(
        paper.hardware_arm(), 0.3, 3.0, 60.0, n_samples=500, model=stiffarm.Model.paper(), seed=0
    )
    ax = plotting.plot_reachable(samples)
    (points,) = _by_gid(ax, "reachable")
    assert len(points.get_xdata()) == 500


def test_the_payload_sweep_starts_on_its_tangent_and_sags_towards_gravity():
    arm = stiffarm.Arm(3, plate_radius=63.0, plate_mass=paper.PLATE_MASS_KG)
    payloads = np.linspace(0.0, 0.4, 9)
    ax = plotting.plot_payload_sweep(
        arm, paper.TABLE1["II"], 80.0, payloads, gravity=(-9.81, 0.0, 0.0)
    )
    (sag,) = _by_gid(ax, "payload")
    (tangent,) = _by_gid(ax, "tangent")
    np.testing.assert_allclose(sag.get_xdata(), payloads * 1e3)
    sag_mm, tangent_mm = sag.get_ydata(), tangent.get_ydata()
    assert sag_mm[0] == 0.0 and np.all(np.diff(sag_mm) > 0)  # a heavier payload sags further
    # The linearisation is the tangent: 50 g off it by under 1 %.
    assert sag_mm[1] == pytest.approx(tangent_mm[1], rel=1e-2)
    # An independent point: the sag of the heaviest payload, solved directly.
    gravity = np.array([-9.81, 0.0, 0.0])
    options = dict(model=stiffarm.Model.exact(), gravity=gravity)
    heavy = arm.forward(paper.TABLE1["II"], 80.0, **options, tip_force=0.4 * gravity)
    empty = arm.forward(paper.TABLE1["II"], 80.0, **options)
    assert sag_mm[-1] == pytest.approx(empty.position[0] - heavy.position[0], rel=1e-12)


def test_plotting_without_matplotlib_says_how_to_install_it(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match=r"needs matplotlib: pip install 'stiffarm\[plot\]'"):
        plotting.plot_arm(
            paper.hardware_segment(), paper.FIG3_STIFFNESS, 20.0, model=stiffarm.Model.paper()
        )


def test_a_payload_sweep_needs_gravity():
    arm = stiffarm.Arm(1, plate_radius=63.0)
    with pytest.raises(stiffarm.StiffarmError, match="gravity"):
        plotting.plot_payload_sweep(arm, np.ones(6), 20.0, [0.0, 0.1], gravity=(0.0, 0.0, 0.0))


def test_titles_print_numbers_for_people():
    # Fig. 5's titles printed "[np.float64(0.9), ...]".
    from stiffarm._reproduce import _vector

    assert _vector(paper.FIG5_GOAL) == "[0.9, 0.3, 4.5]"
    assert _vector(np.array([1e-7, 2.5])) == "[1e-07, 2.5]"


def test_the_stiffness_ellipsoid_has_the_tip_stiffness_principal_axes():
    arm = stiffarm.Arm(3, plate_radius=63.0)
    k = paper.TABLE1["II"]
    ax = plotting.plot_stiffness_ellipsoid(arm, k, 80.0, scale=4.0)
    values, vectors = np.linalg.eigh(arm.tip_stiffness(k, 80.0, hold="force"))
    tip = arm.forward(k, 80.0, model=stiffarm.Model.exact()).position
    axes = _by_gid(ax, "principal")
    for index, line in enumerate(axes):
        ends = np.array(line.get_data_3d()).T
        np.testing.assert_allclose(ends.mean(axis=0), tip, atol=1e-9)  # centred on the tip
        half = (ends[1] - ends[0]) / 2
        np.testing.assert_allclose(half, 4.0 * values[index] * vectors[:, index], atol=1e-9)
    # Every point of the wireframe lies on the ellipsoid of those semi-axes.
    (mesh,) = [c for c in ax.collections if c.get_gid() == "ellipsoid"]
    points = np.concatenate([np.asarray(segment) for segment in mesh._segments3d])
    local = (points - tip) @ vectors / (4.0 * values)
    np.testing.assert_allclose(np.sum(local**2, axis=1), 1.0, atol=1e-9)
    label = axes[2].get_label()
    assert all(f"{v:.3g}" in label for v in values) and "hold=force" in label
    with pytest.raises(stiffarm.StiffarmError, match="one configuration"):
        plotting.plot_stiffness_ellipsoid(arm, np.stack([k, k]), 80.0)
