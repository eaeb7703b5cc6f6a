"""Plots show what they claim: spring counts, tips, minima, histories."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import stiffarm  # noqa: E402
from stiffarm import paper, plotting  # noqa: E402


def _by_gid(ax, gid):
    artists = list(ax.lines) + list(ax.collections)
    return [a for a in artists if a.get_gid() == gid]


def test_plotting_is_reachable_lazily():
    assert stiffarm.plotting is plotting


def test_plot_arm_draws_every_spring_plate_and_the_tip():
    arm = paper.hardware_arm()
    k = paper.TABLE1["II"]
    tendons = np.array([93.0, 60.0, 28.0])
    ax = plotting.plot_arm(arm, k, tendons, frames=True)
    assert len(_by_gid(ax, "spring")) == 3 * arm.n_segments * arm.n_springs
    assert len(_by_gid(ax, "plate")) == 3 * (arm.n_segments + 1)
    assert len(_by_gid(ax, "tendon")) == 3
    tips = [np.asarray(t._offsets3d).ravel() for t in _by_gid(ax, "tip")]
    np.testing.assert_allclose(tips, arm.forward(k, tendons).position, atol=1e-12)
    # Springs run between the attachment points of consecutive plates (Eq. 2).
    frames = arm.frames(k, 28.0)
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
    model = arm.forward(paper.FIG3_STIFFNESS, sweep).position
    measured = model + 0.1
    ax = plotting.plot_trajectory(arm, paper.FIG3_STIFFNESS, sweep, measured=measured, view="xz")
    (line,) = _by_gid(ax, "trajectory")
    np.testing.assert_allclose(line.get_xdata(), model[:, 0])
    np.testing.assert_allclose(line.get_ydata(), model[:, 2])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(f"RMSE {np.sqrt(3 * 0.01):.3f} mm" in label for label in labels)
    with pytest.raises(ValueError, match="view"):
        plotting.plot_trajectory(arm, paper.FIG3_STIFFNESS, sweep, view="side")


def test_energy_landscape_minimum_sits_at_the_closed_form_tip():
    arm = paper.hardware_segment()
    ax = plotting.plot_energy_landscape(
        arm, paper.FIG3_STIFFNESS, 20.0, resolution=301, path_lengths=np.linspace(31, 11, 21)
    )
    (minimum,) = _by_gid(ax, "minimum")
    grid_min = np.array([minimum.get_xdata()[0], minimum.get_ydata()[0]])
    free = arm.forward(paper.FIG3_STIFFNESS, 20.0, workspace="none").position[:2]
    extent = ax.get_xlim()[1]
    cell = 2 * extent / 300
    assert np.all(np.abs(grid_min - free) <= cell)
    (path,) = _by_gid(ax, "path")
    tips = arm.forward(paper.FIG3_STIFFNESS, np.linspace(31, 11, 21)).position
    np.testing.assert_allclose(path.get_xdata(), tips[:, 0])
    (limit,) = _by_gid(ax, "limit")
    np.testing.assert_allclose(np.hypot(limit.get_xdata(), limit.get_ydata()), 400 / 126)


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
    region = stiffarm.reachable(segment, 0.3, 1.2, 6.0, n_directions=36)
    ax = plotting.plot_reachable(region)
    (line,) = _by_gid(ax, "reachable")
    np.testing.assert_allclose(line.get_xdata()[:-1], region.boundary[:, 0])
    assert line.get_xdata()[-1] == line.get_xdata()[0]  # closed
    samples = stiffarm.reachable(paper.hardware_arm(), 0.3, 3.0, 60.0, n_samples=500)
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
    options = dict(lengths="exact", workspace="exact", gravity=gravity)
    heavy = arm.forward(paper.TABLE1["II"], 80.0, **options, tip_force=0.4 * gravity)
    empty = arm.forward(paper.TABLE1["II"], 80.0, **options)
    assert sag_mm[-1] == pytest.approx(empty.position[0] - heavy.position[0], rel=1e-12)


def test_plotting_without_matplotlib_says_how_to_install_it(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match=r"needs matplotlib: pip install 'stiffarm\[plot\]'"):
        plotting.plot_arm(paper.hardware_segment(), paper.FIG3_STIFFNESS, 20.0)


def test_a_payload_sweep_needs_gravity():
    arm = stiffarm.Arm(1, plate_radius=63.0)
    with pytest.raises(stiffarm.StiffarmError, match="gravity"):
        plotting.plot_payload_sweep(arm, np.ones(6), 20.0, [0.0, 0.1], gravity=(0.0, 0.0, 0.0))
